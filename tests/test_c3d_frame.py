"""C3D files from other labs (tests/data/c3d, README there): the body's frame, the hand point,
the person and the static trial, on the real recordings and on copies turned in the lab."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from clirun import primopt

from primopt.database import read_database
from primopt.errors import InputError
from primopt.human.bodyframe import parse_axis, start_posture_problems
from primopt.human.importer import import_c3d

DATA = Path(__file__).resolve().parent / "data" / "c3d"

#: Plausible tape measures for the three people of the files (not measured on them: the
#: files carry no anthropometry), mm.
SUBJECTS = """participant,sex,height_m,mass_kg,right_upper_arm_mm,left_upper_arm_mm,\
right_forearm_mm,left_forearm_mm
SLT_RD,M,1.75,70,310,310,260,260
Daphnee,F,1.65,60,300,300,255,255
Martin,M,1.80,75,300,300,270,270
"""
#: pyomeca's trial (right arm, prefix Daphnee:, lab forward -x): acromion, epicondyles,
#: radial styloid, index metacarpal; the trunk from T1/T10 (back) and sternum/xiphoid.
PYOMECA_MAP = {
    "side": "right",
    "task": "reach",
    "shoulder": "ACRO_tip",
    "elbow": ["EPICl", "EPICm"],
    "wrist": "STYLr",
    "hand": "INDEX",
    "trunk": {
        "top": ["T1", "STER"],
        "bottom": ["T10", "XIPH"],
        "front": ["STER", "XIPH"],
        "back": ["T1", "T10"],
    },
}
#: bioptim_exo's marker set (right arm): acromio-clavicular joint, epicondyles, styloids
#: (ULNA, RADIUS) and the metacarpal heads MET2/MET5; thorax C7, T10, manubrium, xiphoid.
BIOPTIM_MAP = {
    "side": "right",
    "task": "drink",
    "shoulder": "CLAV_AC",
    "elbow": ["EPI_lat", "EPI_med"],
    "wrist": ["ULNA", "RADIUS"],
    "hand": ["MET2", "MET5"],
    "trunk": {
        "top": ["C7", "MAN"],
        "bottom": ["T10", "XYP"],
        "front": ["MAN", "XYP"],
        "back": ["C7", "T10"],
    },
}
#: z-up to y-up (the OpenSim convention): (x, y, z) -> (x, z, -y).
Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _rz(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def turned_copy(src: Path, dst: Path, rotation: np.ndarray, y_screen: str | None) -> None:
    """``src`` with every point turned by ``rotation`` (lab -> new lab), written with ezc3d;
    ``POINT:Y_SCREEN`` set to ``y_screen`` (and ``X_SCREEN`` kept), or both removed (None)."""
    import ezc3d

    c3d = ezc3d.c3d(str(src))
    points = np.array(c3d["data"]["points"])
    points[:3] = np.einsum("ij,jmf->imf", rotation, points[:3])
    c3d["data"]["points"] = points
    point = c3d["parameters"]["POINT"]
    if y_screen is None:
        del point["X_SCREEN"], point["Y_SCREEN"]
    else:
        point["Y_SCREEN"]["value"] = [y_screen]
    c3d.write(str(dst))


def folder(tmp_path: Path, files: dict[str, Path], marker_map: dict, name: str = "lab") -> Path:
    """A C3D folder: ``files`` (name -> source path), the subjects table and the map."""
    out = tmp_path / name
    out.mkdir()
    for target, source in files.items():
        shutil.copy(source, out / target)
    (out / "subjects.csv").write_text(SUBJECTS)
    (out / "map.json").write_text(json.dumps(marker_map))
    return out


def run_import(lab: Path, out: Path, **kwargs: object):
    """:func:`import_c3d` of ``lab`` with its map; the report and the database."""
    report = import_c3d(lab, out, lab / "map.json", **kwargs)
    return report, read_database(out)


def test_a_lab_whose_forward_is_minus_x_gives_targets_in_front_of_the_person(tmp_path):
    """pyomeca's trial: the lab's -x is the person's forward; the reach ends in front."""
    lab = folder(tmp_path, {"markers_analogs.c3d": DATA / "markers_analogs.c3d"}, PYOMECA_MAP)
    report, db = run_import(lab, tmp_path / "db.h5")
    facts = report.trials["markers_analogs"]
    assert facts["forward"][0] < -0.9 and facts["up"] == [0.0, 0.0, 1.0]
    assert facts["up_from"] == "POINT:Y_SCREEN +Z"
    assert facts["forward_from"].startswith("trunk")
    target = db.hand[0, :, -1]
    # the hand in front of the shoulder by more than half a metre (in the lab's axes the
    # same target is 0.6 m *behind* it: x < 0), and not above the head
    assert target[0] > 0.5 and abs(target[2]) < 0.3
    # the person from the C3D's label prefix (the file name names no one)
    assert facts["participant"] == "Daphnee" and facts["participant_from"] == "C3D subject Daphnee"
    assert set(db.labels["participant"]) == {"Daphnee"}


@pytest.mark.parametrize(
    "source, marker_map",
    [("markers_analogs.c3d", PYOMECA_MAP), ("F0_boire_05.c3d", BIOPTIM_MAP)],
)
@pytest.mark.parametrize(
    "rotation, y_screen",
    [
        (Y_UP, "+Y"),  # a y-up lab that says so
        (Y_UP, None),  # a y-up lab that says nothing: the trunk says which axis is up
        (_rz(130.0), "+Z"),  # the person turned about the vertical
        (_rz(-70.0), None),
        (Y_UP @ _rz(35.0), None),  # turned about the vertical, then written y-up
    ],
)
def test_the_same_points_in_another_lab_orientation_give_the_same_movement(
    tmp_path, source, marker_map, rotation, y_screen
):
    lab = folder(tmp_path, {source: DATA / source}, marker_map, "original")
    turned = tmp_path / "turned"
    shutil.copytree(lab, turned)
    turned_copy(DATA / source, turned / source, rotation, y_screen)
    _, ref = run_import(lab, tmp_path / "ref.h5")
    report, db = run_import(turned, tmp_path / "turned.h5")
    assert db.movements == ref.movements >= 1  # the same reaches found
    target_gap = np.linalg.norm(db.hand[:, :, -1] - ref.hand[:, :, -1], axis=1)
    assert np.all(target_gap <= 0.02), f"targets {100 * target_gap.max():.1f} cm apart"
    assert np.max(np.abs(db.q[:, :, 0] - ref.q[:, :, 0])) <= 0.1  # start postures, rad
    facts = next(iter(report.trials.values()))
    assert np.allclose(facts["up"], rotation @ [0.0, 0.0, 1.0], atol=1e-3)


def test_an_ambiguous_vertical_is_refused_with_one_line(tmp_path):
    """Turned 45 deg about a horizontal axis, no metadata: no lab axis is the vertical."""
    source = "F0_boire_05.c3d"
    lab = folder(tmp_path, {}, BIOPTIM_MAP)
    turned_copy(DATA / source, lab / source, _rx(45.0), None)
    with pytest.raises(InputError, match="deg from the nearest lab axis") as error:
        import_c3d(lab, tmp_path / "db.h5", lab / "map.json")
    assert "--up" in str(error.value) and "\n" not in str(error.value)
    assert not (tmp_path / "db.h5").exists()
    # the user's word fixes it: the vertical given, the rest from the trunk
    up = ",".join(f"{v:.6f}" for v in _rx(45.0) @ [0.0, 0.0, 1.0])
    report, db = run_import(lab, tmp_path / "forced.h5", up=up)
    reference = folder(tmp_path, {source: DATA / source}, BIOPTIM_MAP, "ref")
    _, ref = run_import(reference, tmp_path / "r.h5")
    assert np.linalg.norm(db.hand[0, :, -1] - ref.hand[0, :, -1]) <= 0.02


def test_a_frame_that_cannot_be_found_names_the_markers_that_would_fix_it(tmp_path):
    source = "F0_boire_05.c3d"
    no_trunk = {k: v for k, v in BIOPTIM_MAP.items() if k != "trunk"}
    lab = folder(tmp_path, {}, no_trunk)
    turned_copy(DATA / source, lab / source, np.eye(3), None)
    with pytest.raises(InputError, match="vertical") as error:
        import_c3d(lab, tmp_path / "db.h5", lab / "map.json")
    message = str(error.value)
    assert '"trunk"' in message and "C7" in message and "T10" in message and "--up" in message
    # the vertical from the metadata, but nothing gives forward: the shoulders or the trunk
    lab2 = folder(tmp_path, {source: DATA / source}, no_trunk, "lab2")
    with pytest.raises(InputError, match="forward direction") as error:
        import_c3d(lab2, tmp_path / "db.h5", lab2 / "map.json")
    assert "opposite_shoulder" in str(error.value) and "--forward" in str(error.value)
    assert not (tmp_path / "db.h5").exists()


def test_metadata_and_markers_that_disagree_or_a_wrong_side_are_refused(tmp_path):
    source = "F0_boire_05.c3d"
    lab = folder(tmp_path, {}, BIOPTIM_MAP)
    turned_copy(DATA / source, lab / source, np.eye(3), "+Y")  # says y-up, the body is z-up
    with pytest.raises(InputError, match="POINT:Y_SCREEN"):
        import_c3d(lab, tmp_path / "db.h5", lab / "map.json")
    swapped = {**BIOPTIM_MAP, "side": "left"}  # the markers are a right arm's
    lab2 = folder(tmp_path, {source: DATA / source}, swapped, "lab2")
    with pytest.raises(InputError, match="shoulder markers are .* m to the right"):
        import_c3d(lab2, tmp_path / "db.h5", lab2 / "map.json")


def test_start_posture_checks_name_a_reversed_frame():
    shoulder, elbow = np.zeros(3), np.array([0.0, -0.05, -0.3])
    wrist, hand = elbow + [0.25, 0.0, 0.0], elbow + [0.33, 0.0, 0.0]
    assert start_posture_problems(shoulder, elbow, wrist, hand) == []
    turned = np.diag([-1.0, -1.0, 1.0])  # forward reversed: the hand 0.33 m behind
    (problem,) = start_posture_problems(*(turned @ p for p in (shoulder, elbow, wrist, hand)))
    assert "0.33 m behind" in problem and "0.25 m" in problem
    flipped = np.diag([1.0, -1.0, -1.0])  # up reversed: the hanging arm points up
    (problem,) = start_posture_problems(*(flipped @ p for p in (shoulder, elbow, wrist, hand)))
    assert "above the horizontal" in problem and "81 deg" in problem


def test_a_start_hand_behind_the_person_rejects_or_warns_if_the_frame_was_forced(tmp_path):
    """F0_boire starts with the hand on the table, 0.33 m in front of the shoulder.

    The reach from the table to the mouth is a return by the segmentation's distance rule
    (docs/mocap.md, Segments): it is the reach that starts there.
    """
    source = "F0_boire_05.c3d"
    # a map that says left with the right shoulder as the other one: forward comes out
    # reversed (no trunk markers to check the side), and the start hand is behind
    wrong = {k: v for k, v in BIOPTIM_MAP.items() if k != "trunk"}
    wrong = {**wrong, "side": "left", "opposite_shoulder": ["MAN"]}
    lab = folder(tmp_path, {source: DATA / source}, wrong)
    with pytest.raises(Exception, match="no usable trial") as error:
        import_c3d(lab, tmp_path / "db.h5", lab / "map.json", phases=["return"])
    assert "m behind the shoulder plane, more than the forearm" in str(error.value)
    assert not (tmp_path / "db.h5").exists()
    # --forward against the person: their word stands, the problem is a warning
    no_trunk = {k: v for k, v in BIOPTIM_MAP.items() if k != "trunk"}
    lab2 = folder(tmp_path, {source: DATA / source}, no_trunk, "lab2")
    with pytest.warns(UserWarning, match=r"F0_boire_05: the start hand is 0\.\d\d m behind"):
        report = import_c3d(
            lab2, tmp_path / "db2.h5", lab2 / "map.json", forward="-1,0,0", phases=["return"]
        )
    assert report.trials["F0_boire_05"]["forward_from"] == "--forward"
    assert report.imported == ("F0_boire_05",)


def test_a_metacarpal_hand_offset_is_the_model_hand_and_shrinks_the_fk_error(tmp_path):
    files = {f"{n}.c3d": DATA / f"{n}.c3d" for n in ("F0_boire_05", "F3_boire_01", "F3_dents_01")}
    before, _ = run_import(folder(tmp_path, files, BIOPTIM_MAP, "a"), tmp_path / "a.h5")
    offset = {**BIOPTIM_MAP, "hand_offset_m": 0.08}
    after, db = run_import(folder(tmp_path, files, offset, "b"), tmp_path / "b.h5")
    (fk_before,), (fk_after,) = before.fk_error_cm.values(), after.fk_error_cm.values()
    assert fk_after < 2.0 and fk_before > 3.0 * fk_after, (fk_before, fk_after)
    assert set(after.trial_fk_error_cm) == set(after.trials) == {n[:-4] for n in files}
    for name, facts in after.trials.items():
        assert facts["fk_rms_error_cm"] == after.trial_fk_error_cm[name] < 2.5
        assert facts["participant"] == "SLT_RD" and facts["participant_from"].startswith("C3D")
    import re

    def tip(models: str) -> float:
        urdf = (tmp_path / models / "human_SLT_RD_right.urdf").read_text()
        joint = urdf[urdf.index('<joint name="fingertip_fixed"') :]
        return float(re.search(r'xyz="([-\d.e]+) ', joint).group(1))

    assert tip("b_models") == pytest.approx(0.08, abs=1e-9)  # the map's hand point
    assert tip("a_models") > 0.18  # de Leva's fingertip, scaled by stature


def test_subject_flag_forces_the_person_and_unknown_subjects_are_named(tmp_path):
    lab = folder(tmp_path, {"markers_analogs.c3d": DATA / "markers_analogs.c3d"}, PYOMECA_MAP)
    report, db = run_import(lab, tmp_path / "a.h5", subject="Martin")
    assert report.trials["markers_analogs"]["participant_from"] == "--subject"
    assert set(db.labels["participant"]) == {"Martin"}
    (lab / "subjects.csv").write_text("\n".join(SUBJECTS.splitlines()[:2]) + "\n")  # SLT_RD only
    with pytest.raises(Exception, match="no usable trial") as error:
        import_c3d(lab, tmp_path / "b.h5", lab / "map.json")
    assert "'Daphnee' is not in the table" in str(error.value)


def test_a_missing_marker_lists_the_labels_the_file_has(tmp_path):
    bad = {**PYOMECA_MAP, "hand": "RFIN"}
    lab = folder(tmp_path, {"markers_analogs.c3d": DATA / "markers_analogs.c3d"}, bad)
    with pytest.raises(InputError, match="RFIN") as error:
        import_c3d(lab, tmp_path / "db.h5", lab / "map.json")
    assert "INDEX" in str(error.value) and "STYLr" in str(error.value)


def _median_length(path: Path, a: list[str], b: list[str]) -> float:
    """Median distance between two marker means of a C3D file, read with ezc3d alone, m."""
    import ezc3d

    c3d = ezc3d.c3d(str(path))
    labels = [x.split(":")[-1] for x in c3d["parameters"]["POINT"]["LABELS"]["value"]]
    points = np.asarray(c3d["data"]["points"])[:3] / 1000.0

    def mean(names: list[str]) -> np.ndarray:
        return np.mean([points[:, labels.index(n)] for n in names], axis=0)

    return float(np.median(np.linalg.norm(mean(a) - mean(b), axis=0)))


def test_a_static_trial_sets_the_persons_segments(tmp_path):
    files = {
        "martin_statique.c3d": DATA / "martin_statique.c3d",
        "kinova_martin_boire_f3_1.c3d": DATA / "kinova_martin_boire_f3_1.c3d",
    }
    with_static = {**BIOPTIM_MAP, "static": "*statique*.c3d"}
    tape, _ = run_import(folder(tmp_path, files, BIOPTIM_MAP, "tape"), tmp_path / "tape.h5")
    # without the pattern it is one more trial, and it holds no reach
    assert "no reach" in tape.rejected["martin_statique"]
    report, db = run_import(folder(tmp_path, files, with_static, "static"), tmp_path / "s.h5")
    assert report.imported == ("kinova_martin_boire_f3_1",)
    static = DATA / "martin_statique.c3d"
    expected = {
        "upper_arm": _median_length(static, ["CLAV_AC"], ["EPI_lat", "EPI_med"]),
        "forearm": _median_length(static, ["EPI_lat", "EPI_med"], ["ULNA", "RADIUS"]),
        "hand": _median_length(static, ["ULNA", "RADIUS"], ["MET2", "MET5"]),
    }
    assert report.static_segments_m.keys() == {"Martin"}
    for k, v in expected.items():
        assert report.static_segments_m["Martin"][k] == pytest.approx(v, abs=1e-6)
    assert db.params["static_segments_m"]["Martin"]["forearm"] == pytest.approx(
        expected["forearm"], abs=1e-6
    )
    # the person's measured chain fits their movement better than the tape's
    trial = "kinova_martin_boire_f3_1"
    assert report.trial_fk_error_cm[trial] < tape.trial_fk_error_cm[trial]
    assert report.trials[trial]["participant"] == "Martin"


def test_parse_axis_takes_numbers_or_a_signed_axis():
    assert np.allclose(parse_axis("+z", "--up"), [0, 0, 1])
    assert np.allclose(parse_axis("0,-2,0", "--up"), [0, -1, 0])
    for bad in ("0,0,0", "up", "1,2", "nan,0,1"):
        with pytest.raises(InputError, match="--up"):
            parse_axis(bad, "--up")


@pytest.mark.e2e
def test_the_command_states_frame_and_person_and_refuses_in_one_line(tmp_path):
    lab = folder(tmp_path, {"markers_analogs.c3d": DATA / "markers_analogs.c3d"}, PYOMECA_MAP)
    run = primopt("import-mocap", lab, tmp_path / "db.h5", "--markers", lab / "map.json", "--json")
    assert run.returncode == 0, run.stderr
    facts = json.loads(run.stdout)["trials"]["markers_analogs"]
    assert facts["participant"] == "Daphnee" and facts["forward"][0] < -0.9
    text = primopt("import-mocap", lab, tmp_path / "t.h5", "--markers", lab / "map.json", "--quiet")
    assert "Daphnee (C3D subject Daphnee)" in text.stdout and "POINT:Y_SCREEN +Z" in text.stdout
    source = "F0_boire_05.c3d"
    tilted = folder(tmp_path, {}, BIOPTIM_MAP, "tilted")
    turned_copy(DATA / source, tilted / source, _rx(45.0), None)
    bad = primopt("import-mocap", tilted, tmp_path / "no.h5", "--markers", tilted / "map.json")
    assert bad.returncode == 2 and "--up" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert not (tmp_path / "no.h5").exists()
    flag = primopt("import-mocap", lab, tmp_path / "f.h5", "--up", "0,0,1")
    assert flag.returncode == 2 and "--markers" in flag.stderr
