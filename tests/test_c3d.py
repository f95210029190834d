"""C3D import: UE-ADL trials written as C3D (ezc3d), read back, imported through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from c3dwriter import RIGHT_MAP, read_analogs, write_trial_c3d
from clirun import primopt
from conftest import UE_ADL

from primopt.database import read_database
from primopt.errors import DatabaseError, InputError
from primopt.human.markers import angles_from_points
from primopt.human.readers import read_angle_csv, read_c3d, read_marker_csv

TRIALS = [f"ADL001FR{i}" for i in range(1, 6)]


@pytest.fixture(scope="module")
def c3d_dir(tmp_path_factory) -> Path:
    """Five right forward reaches of ADL001 as marker-only C3D files, with subjects.csv."""
    if not (UE_ADL / "subjects.csv").is_file():
        pytest.skip(f"UE-ADL dataset not found at {UE_ADL}")
    folder = tmp_path_factory.mktemp("c3d")
    for name in TRIALS:
        write_trial_c3d(
            read_marker_csv(UE_ADL / "ADL001" / f"{name}.csv"), None, folder / f"{name}.c3d"
        )
    (folder / "subjects.csv").write_text((UE_ADL / "subjects.csv").read_text())
    (folder / "map.json").write_text(json.dumps(RIGHT_MAP))
    return folder


@pytest.mark.dataset
def test_written_c3d_reads_back_the_csv_values(tmp_path):
    if not (UE_ADL / "subjects.csv").is_file():
        pytest.skip(f"UE-ADL dataset not found at {UE_ADL}")
    for name in ("ADL001FR1", "ADL004AL3"):
        folder = UE_ADL / name[:6]
        markers, angles = (
            read_marker_csv(folder / f"{name}.csv"),
            read_angle_csv(folder / f"{name}angles.csv"),
        )
        write_trial_c3d(markers, angles, tmp_path / f"{name}.c3d")
        back = read_c3d(tmp_path / f"{name}.c3d")
        assert back.rate == markers.rate and back.markers == markers.markers
        # the file holds float32 mm: equal to the CSV's mm rounded to float32
        mm32 = (markers.positions * 1000.0).astype(np.float32).astype(float)
        np.testing.assert_allclose(back.positions, mm32 / 1000.0, rtol=1e-15, atol=0)
        assert np.array_equal(np.isnan(back.positions), np.isnan(markers.positions))
        labels, analogs = read_analogs(tmp_path / f"{name}.c3d")
        n = angles.values.shape[0]
        assert labels == list(angles.columns)
        np.testing.assert_array_equal(analogs[:, :n].T, angles.values.astype(np.float32))
        assert np.isnan(analogs[:, n:]).all()


def test_angles_from_points_invert_the_arm_convention():
    """Points placed by the convention's forward kinematics give back their angles."""
    from primopt.human.markers import _rx, _ry, _rz

    rng = np.random.default_rng(3)
    q = np.column_stack(
        [
            rng.uniform(-1, 1, 50),
            rng.uniform(-1, 1, 50),
            rng.uniform(-1.5, 1.5, 50),
            rng.uniform(0.2, 2.0, 50),
            np.zeros(50),
            rng.uniform(-1, 1, 50),
        ]
    )
    pts = np.zeros((4, 50, 3))
    for k, (a, b, c, d, e, f) in enumerate(q):
        rs = _rz(a) @ _ry(-b) @ _rx(c)
        re = rs @ _ry(-d)
        pts[1, k] = rs @ [0.3, 0, 0]
        pts[2, k] = pts[1, k] + re @ [0.25, 0, 0]
        pts[3, k] = pts[2, k] + re @ _rx(e) @ _rz(f) @ [0.18, 0, 0]
    np.testing.assert_allclose(angles_from_points(*pts), q, atol=1e-9)


@pytest.mark.dataset
@pytest.mark.e2e
def test_import_c3d_folder_through_the_cli(c3d_dir, tmp_path):
    out = tmp_path / "c3d.h5"
    run = primopt(
        "import-mocap",
        str(c3d_dir),
        str(out),
        "--markers",
        str(c3d_dir / "map.json"),
        "--quiet",
        "--json",
    )
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["imported"] == 5 and summary["rejected"] == 0
    db = read_database(out)
    assert db.movements == 5 and db.attrs["source"] == "recorded"
    assert sorted(db.labels["trial"]) == TRIALS
    assert set(db.labels["participant"]) == {"ADL001"} and set(db.labels["arm"]) == {"right"}
    assert db.q.shape == (5, 6, 100) and np.isfinite(db.q).all()
    assert summary["calibration"] == db.params["calibration"] == "rigid"
    # the hand path is the fingertip relative to the shoulder centre, as in the CSV import
    # with the rigid calibration (the full one needs a static trial, which C3D folders lack)
    csv_out = tmp_path / "csv.h5"
    csv_run = primopt(
        "import-mocap",
        str(UE_ADL),
        str(csv_out),
        "--subjects",
        "ADL001",
        "--tasks",
        "forward",
        "--arm",
        "right",
        "--calibration",
        "rigid",
        "--quiet",
        "--json",
    )
    assert csv_run.returncode == 0 and json.loads(csv_run.stdout)["calibration"] == "rigid"
    full = primopt(
        "import-mocap",
        str(c3d_dir),
        str(tmp_path / "no.h5"),
        "--markers",
        str(c3d_dir / "map.json"),
        "--calibration",
        "full",
    )
    assert full.returncode == 2 and "--calibration" in full.stderr
    assert not (tmp_path / "no.h5").exists()
    ref = read_database(csv_out)
    for k, trial in enumerate(db.labels["trial"]):
        j = int(np.flatnonzero(ref.labels["trial"] == trial)[0])
        reach, ref_reach = np.linalg.norm(db.hand[k, :, -1]), np.linalg.norm(ref.hand[j, :, -1])
        assert abs(reach - ref_reach) < 0.02  # the same end of reach within 2 cm


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda m: {**m, "elbow": ["RUAR1", "NOPE"]}, "NOPE"),
        (lambda m: {k: v for k, v in m.items() if k != "wrist"}, "wrist"),
        (lambda m: {**m, "side": "middle"}, "middle"),
        (lambda m: {**m, "angles": {"elbow_flexion": "RElbow"}}, "shoulder_flexion"),
        (lambda m: {**m, "angle_unit": "grad"}, "grad"),
        (None, "JSON"),
    ],
)
@pytest.mark.dataset
@pytest.mark.e2e
def test_bad_marker_map_is_one_line_exit_2_nothing_written(c3d_dir, tmp_path, edit, needle):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json" if edit is None else json.dumps(edit(RIGHT_MAP)))
    out = tmp_path / "out.h5"
    run = primopt("import-mocap", str(c3d_dir), str(out), "--markers", str(bad), "--quiet")
    assert run.returncode == 2 and needle in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


@pytest.mark.dataset
@pytest.mark.e2e
@pytest.mark.parametrize("flag", [["--arm", "left"], ["--tasks", "across"]])
def test_arm_or_tasks_with_a_marker_map_is_a_usage_error(c3d_dir, tmp_path, flag):
    """The map sets the side and the task: a second, ignored choice is refused, not dropped."""
    out = tmp_path / "out.h5"
    run = primopt(
        "import-mocap", str(c3d_dir), str(out), "--markers", str(c3d_dir / "map.json"), *flag
    )
    assert run.returncode == 2 and flag[0] in run.stderr and "MAP.json" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert not out.exists()


@pytest.mark.dataset
@pytest.mark.e2e
def test_c3d_angles_of_the_file_are_imported_as_recorded(adl001_forward, tmp_path):
    """C3D files with the CSV angles at their marker frames (analog channels at twice the
    point rate, and Vicon-style angle points): the database holds the CSV's angles over the
    cut the import reports, not angles computed from the markers."""
    from c3dwriter import write_aligned_angles_c3d

    from primopt.human.trials import ANGLE_COLUMNS
    from primopt.recorded import JOINTS

    csv_db = read_database(adl001_forward[0])
    folder = tmp_path / "c3d"
    folder.mkdir()
    analog_columns, point_columns = ANGLE_COLUMNS[:4], ANGLE_COLUMNS[4:]
    written = {}
    for name in TRIALS[:3]:
        onset = int(csv_db.labels["onset_frame"][list(csv_db.labels["trial"]).index(name)])
        written[name] = write_aligned_angles_c3d(
            read_marker_csv(UE_ADL / "ADL001" / f"{name}.csv"),
            read_angle_csv(UE_ADL / "ADL001" / f"{name}angles.csv"),
            onset,
            folder / f"{name}.c3d",
            analog_columns=analog_columns,
            point_columns=point_columns,
        )
    (folder / "subjects.csv").write_text((UE_ADL / "subjects.csv").read_text())
    channels = [*analog_columns, *([c, 0] for c in point_columns)]
    angle_map = {**RIGHT_MAP, "angles": dict(zip([j for j, _ in JOINTS], channels, strict=True))}
    (folder / "map.json").write_text(json.dumps(angle_map))
    out = tmp_path / "angles.h5"
    run = primopt("import-mocap", folder, out, "--markers", folder / "map.json", "--quiet")
    assert run.returncode == 0, run.stderr
    db = read_database(out)
    assert db.params["angles"].startswith("from the file")
    for k, name in enumerate(db.labels["trial"]):
        start = int(db.labels["onset_frame"][k])
        n = round(float(db.labels["true_duration_s"][k]) * 100.0) + 1
        cut = np.deg2rad(written[name][start : start + n].astype(np.float32).astype(float))
        at = np.linspace(0.0, n - 1.0, db.q.shape[2])
        expected = np.array([np.interp(at, np.arange(n), col) for col in cut.T])
        np.testing.assert_allclose(db.q[k], expected, rtol=0, atol=1e-12)
    # a channel the files lack: one line, exit 2, nothing written
    bad = {**angle_map, "angles": {**angle_map["angles"], "wrist_flexion": "NOPE"}}
    (folder / "bad.json").write_text(json.dumps(bad))
    missing = primopt("import-mocap", folder, tmp_path / "no.h5", "--markers", folder / "bad.json")
    assert missing.returncode == 2 and "NOPE" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1 and not (tmp_path / "no.h5").exists()


def test_a_vicon_marker_csv_reads_in_metres_with_gaps_as_nan(tmp_path):
    """A two-marker 'Trajectories' export written by hand, as Nexus writes it (mm)."""
    text = "\n".join(
        [
            "Trajectories",
            "100",
            ",,ADL001:RSHO1,,,ADL001:RFTP,,",
            "Frame,Sub Frame,X,Y,Z,X,Y,Z",
            ",,mm,mm,mm,mm,mm,mm",
            "1,0,100,200,300,400,500,600",
            "2,0,110,210,310,,,",
            "",
        ]
    )
    (tmp_path / "trial.csv").write_text(text)
    trial = read_marker_csv(tmp_path / "trial.csv")
    assert trial.rate == 100.0 and trial.markers == ("RSHO1", "RFTP")
    np.testing.assert_allclose(trial.marker("RSHO1"), [[0.1, 0.2, 0.3], [0.11, 0.21, 0.31]])
    np.testing.assert_allclose(trial.marker("RFTP")[0], [0.4, 0.5, 0.6])
    assert np.all(np.isnan(trial.marker("RFTP")[1]))
    (tmp_path / "angles.csv").write_text("Trajectories\n")
    with pytest.raises(DatabaseError, match="not a Vicon marker CSV"):
        read_marker_csv(tmp_path / "angles.csv")
    with pytest.raises(InputError, match="marker"):
        trial.marker("LSHO1")
