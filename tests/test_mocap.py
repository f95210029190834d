"""Tests of primopt.mocap on real UE-ADL trials, checked against values read with csv."""

from __future__ import annotations

import csv
import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import UE_ADL

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import DatabaseError, InputError, TrialRejected
from primopt.human import importer, readers, signals
from primopt.human.convention import OFFSET_JOINTS
from primopt.human.importer import import_mocap
from primopt.human.model import fit_base_placement, human_arm
from primopt.human.readers import read_angle_csv, read_c3d, read_marker_csv, write_c3d
from primopt.human.static import read_static_pose
from primopt.human.trials import ANGLE_COLUMNS, map_trial
from primopt.recorded import JOINT_CONVENTION


@pytest.fixture(scope="module")
def dataset() -> Path:
    if not (UE_ADL / "subjects.csv").is_file():
        pytest.skip(f"UE-ADL dataset not found at {UE_ADL}")
    return UE_ADL


@pytest.fixture(scope="module")
def full(dataset, tmp_path_factory):
    """The whole dataset imported once, calibrated (about 30 s)."""
    out = tmp_path_factory.mktemp("full") / "human.h5"
    return import_mocap(dataset, out), read_database(out)


def _rows(path: Path) -> list[list[str]]:
    with path.open(newline="", encoding="utf-8-sig") as f:
        return list(csv.reader(f))


def _record(db, trial: str) -> int:
    return int(np.flatnonzero(db.labels["trial"] == trial)[0])


@pytest.mark.dataset
def test_marker_reader_matches_the_csv_cells(dataset):
    path = dataset / "ADL001" / "ADL001FR1.csv"
    rows = _rows(path)
    trial = read_marker_csv(path)
    column = rows[2].index("ADL001:RFTP")
    frames = [row for row in rows[5:] if row and row[0]]
    assert trial.rate == 100.0 and trial.positions.shape[0] == len(frames) == 339
    expected = [float(rows[5 + 10][column + d]) / 1000.0 for d in range(3)]
    np.testing.assert_allclose(trial.marker("RFTP")[10], expected)
    assert np.isnan(trial.marker("RLEP")).all()  # an empty column stays missing


@pytest.mark.dataset
def test_imported_angles_and_target_match_the_csv(full, dataset):
    report, db = full
    for name in ("ADL001FR1", "ADL005AR3", "ADL010FL2"):
        k = _record(db, name)
        rows = _rows(dataset / name[:6] / f"{name}angles.csv")
        header, values = rows[0], np.array(rows[1:], dtype=float)
        n = values.shape[0]
        # stored: the file's angles converted into the joint convention by the model's offsets
        offsets = db.params["angle_offsets_rad"][db.labels["model_name"][k]]
        assert [h for h in range(6) if offsets[h] != 0.0] == list(OFFSET_JOINTS)
        for h, column in enumerate(ANGLE_COLUMNS):
            deg = values[:, header.index(column)]
            c = offsets[h]
            assert db.q[k, h, 0] == pytest.approx(np.radians(deg[0]) + c)
            assert db.q[k, h, -1] == pytest.approx(np.radians(deg[-1]) + c)
            at = 37 * (n - 1) / 99  # normalised sample 37 of 100
            expected = np.radians(np.interp(at, np.arange(n), deg)) + c
            assert db.q[k, h, 37] == pytest.approx(expected)
        assert db.labels["true_duration_s"][k] == pytest.approx((n - 1) / 100.0)
        np.testing.assert_allclose(db.target[k], db.hand[k, :, -1])
        np.testing.assert_allclose(db.t[k], np.linspace(0.0, 1.0, 100))
        assert db.status[k] == "recorded" and db.converged[k]
        assert np.isnan(db.u[k]).all() and np.isnan(db.cost[k])


def _arm_axes(right: np.ndarray, left: np.ndarray) -> np.ndarray:
    lateral = (left - right).reshape(-1, 3).mean(axis=0)
    y = np.array([lateral[0], lateral[1], 0.0]) / np.hypot(lateral[0], lateral[1])
    return np.stack([np.cross(y, [0, 0, 1.0]), y, [0, 0, 1.0]])


@pytest.mark.dataset
def test_target_is_the_fingertip_at_the_aligned_end(full, dataset):
    """Full calibration: the fingertip in the shoulder frame (moving with the acromion
    cluster, axes of the static pose's arm frame), rebuilt with scipy's Kabsch."""
    from scipy.spatial.transform import Rotation

    report, db = full
    for name in ("ADL001FR1", "ADL003FL2", "ADL009AR4"):
        k = _record(db, name)
        trial = read_marker_csv(dataset / name[:6] / f"{name}.csv")
        static = read_marker_csv(dataset / name[:6] / f"{name[:6]}_static.csv")
        side = name[7]
        end = int(db.labels["onset_frame"][k]) + round(db.labels["true_duration_s"][k] * 100)

        def cluster(t, s, frame=None):
            points = np.array([t.marker(f"{s}SHO{i}") for i in range(1, 5)])
            return np.nanmean(points, axis=1) if frame is None else points[:, frame]

        ref, now = cluster(static, side), cluster(trial, side, end)
        turn, _ = Rotation.align_vectors(now - now.mean(0), ref - ref.mean(0))
        axes = _arm_axes(cluster(static, "R").mean(0), cluster(static, "L").mean(0))
        raw = axes @ turn.inv().apply(trial.marker(f"{side}FTP")[end] - now.mean(0))
        if side == "L":
            raw[1] = -raw[1]
        # the stored path is low-pass filtered (10 Hz): a few mm from the raw end sample
        assert np.linalg.norm(db.target[k] - raw) < 0.005


@pytest.mark.dataset
def test_rigid_hand_path_is_the_fingertip_in_the_trial_arm_frame(dataset):
    for name in ("ADL001FR1", "ADL003FL2"):
        folder, side = dataset / name[:6], {"R": "right", "L": "left"}[name[7]]
        trial = read_marker_csv(folder / f"{name}.csv")
        mapped = map_trial(
            trial,
            read_angle_csv(folder / f"{name}angles.csv"),
            participant=name[:6],
            name=name,
            task="forward",
            side=side,
        )
        end = mapped.onset_frame + round(mapped.duration_s * 100)
        centre = {
            s: np.mean([trial.marker(f"{s}SHO{i}") for i in range(1, 5)], axis=0) for s in "RL"
        }
        raw = (trial.marker(f"{name[7]}FTP")[end] - centre[name[7]][end]) @ _arm_axes(
            centre["R"], centre["L"]
        ).T
        if side == "left":
            raw[1] = -raw[1]
        assert np.linalg.norm(mapped.hand[-1] - raw) < 0.005


@pytest.mark.dataset
def test_alignment_matches_the_finger_velocity_column(full):
    _, db = full
    # measured: residual median 0.031, max 0.061 over the 180 trials
    assert np.median(db.labels["speed_fit_residual"]) < 0.05
    assert db.labels["speed_fit_residual"].max() < 0.08


@pytest.mark.dataset
def test_whole_dataset_counts_and_fk_error_per_participant(full):
    report, db = full
    assert len(report.imported) == 200 and db.movements == 200 and report.rejected == {}
    assert report.calibration == "full" and db.params["calibration"] == "full"
    # measured RMS FK error (cm) per model, calibrated on all its trials (in-sample), in the
    # one joint convention: 1.5-4.0, median 2.9 (the former 21-parameter chain: 0.9-2.4,
    # median 1.6; held-back trials: tests/test_calibration.py)
    assert len(report.fk_error_cm) == 20
    assert max(report.fk_error_cm.values()) < 4.1
    assert np.median(list(report.fk_error_cm.values())) < 3.0
    assert db.params["joint_convention"] == JOINT_CONVENTION
    # each movement records its model; the model file's sha256 matches
    k = _record(db, "ADL004FL3")
    name = db.labels["model_name"][k]
    assert name == "human_ADL004_left"
    urdf = report.models_dir / f"{name}.urdf"
    assert hashlib.sha256(urdf.read_bytes()).hexdigest() == db.labels["model_sha256"][k]
    arm = human_arm(urdf)
    err = np.linalg.norm(arm.hand(db.q[k].T) - db.hand[k].T, axis=1)
    assert np.sqrt(np.mean(err**2)) == pytest.approx(db.labels["fk_rms_error_m"][k])


@pytest.mark.dataset
def test_calibrated_lengths_are_near_the_measured_ones(full, dataset):
    """Fitted segments vs the tape (subjects.csv) and de Leva's hand (docs/mocap.md table)."""
    from primopt.human.model import arm_segments, read_subjects

    report, _ = full
    # measured in the joint convention: upper arm -34..+45 mm, forearm -6..+42 mm, hand
    # -42..+2 mm (the former 21-parameter chain: -35..+63, -20..+35, -27..+10 mm)
    for participant, subject in read_subjects(dataset).items():
        for side in ("right", "left"):
            arm = human_arm(report.models_dir / f"human_{participant}_{side}.urdf")
            joints = arm.model.jointPlacements
            fitted = (
                np.linalg.norm(joints[arm.model.getJointId("elbow_flexion")].translation),
                np.linalg.norm(joints[arm.model.getJointId("wrist_flexion")].translation),
                np.linalg.norm(arm.model.frames[arm.tip_id].placement.translation),
            )
            nominal = [segment.length_m for segment in arm_segments(subject, side)]
            for length, reference, bound in zip(fitted, nominal, (0.07, 0.045, 0.045), strict=True):
                assert abs(length - reference) < bound, (participant, side, length, reference)


def _registered_rms(arm: ArmModel, q: np.ndarray, hand: np.ndarray) -> float:
    """RMS fingertip error after the best rigid placement of the model's FK onto ``hand``."""
    p = arm.hand(q)
    placement = fit_base_placement(p, hand)
    return float(
        np.sqrt(np.mean(np.sum((p @ placement.rotation.T + placement.offset - hand) ** 2, 1)))
    )


@pytest.mark.dataset
def test_left_angles_need_no_sign_flip(full):
    """Flipping the joints whose axis lies in the sagittal plane makes left-arm FK worse."""
    report, db = full
    left = db.labels["arm"] == "left"
    for participant in ("ADL001", "ADL006"):
        pick = np.flatnonzero(left & (db.labels["participant"] == participant))
        q = np.concatenate([db.q[k].T for k in pick])
        hand = np.concatenate([db.hand[k].T for k in pick])
        arm = human_arm(report.models_dir / f"human_{participant}_left.urdf")
        kept = _registered_rms(arm, q, hand)
        for flips in ([-1, 1, 1, 1, 1, 1], [1, 1, -1, 1, 1, 1], [1, 1, 1, 1, -1, 1]):
            assert _registered_rms(arm, q * np.array(flips, dtype=float), hand) > kept


def _mirror(trial: readers.MarkerTrial) -> readers.MarkerTrial:
    """Mirror a trial in the lab's sagittal plane (x -> -x) and swap the R/L marker names."""
    swap = {"R": "L", "L": "R"}
    names = tuple(swap.get(n[0], n[0]) + n[1:] if n[:1] in swap else n for n in trial.markers)
    return readers.MarkerTrial(trial.rate, names, trial.positions * np.array([-1.0, 1.0, 1.0]))


@pytest.mark.dataset
def test_mirrored_right_trial_maps_onto_the_right_arm(dataset):
    folder = dataset / "ADL001"
    markers, angles = (
        read_marker_csv(folder / "ADL001FR2.csv"),
        read_angle_csv(folder / "ADL001FR2angles.csv"),
    )
    kwargs = {"participant": "ADL001", "name": "ADL001FR2", "task": "forward"}
    right = map_trial(markers, angles, side="right", **kwargs)
    left = map_trial(_mirror(markers), angles, side="left", **kwargs)
    np.testing.assert_allclose(left.hand, right.hand, atol=1e-9)
    np.testing.assert_allclose(left.q, right.q)
    assert right.hand[-1, 0] > 0.3  # forward reach: the fingertip ends well in front
    # the same in the shoulder frame of the (mirrored) static pose, joint centres included
    static = read_marker_csv(folder / "ADL001_static.csv")
    right = map_trial(
        markers, angles, side="right", static=read_static_pose(static, "right"), **kwargs
    )
    left = map_trial(
        _mirror(markers),
        angles,
        side="left",
        static=read_static_pose(_mirror(static), "left"),
        **kwargs,
    )
    for point in ("hand", "elbow", "wrist"):
        np.testing.assert_allclose(getattr(left, point), getattr(right, point), atol=1e-9)
    assert right.hand[-1, 0] > 0.3


def _blank(src: Path, dst: Path, marker: str, first: int, count: int) -> None:
    rows = _rows(src)
    column = next(i for i, name in enumerate(rows[2]) if name.endswith(f":{marker}"))
    for row in rows[5 + first : 5 + first + count]:
        row[column : column + 3] = ["", "", ""]
    with dst.open("w", newline="") as f:
        csv.writer(f).writerows(rows)


@pytest.mark.dataset
def test_short_gaps_are_interpolated_long_ones_reject(dataset, tmp_path):
    src = dataset / "ADL001" / "ADL001FR1.csv"
    angles = read_angle_csv(dataset / "ADL001" / "ADL001FR1angles.csv")
    kwargs = {"participant": "ADL001", "name": "ADL001FR1", "task": "forward", "side": "right"}
    whole = map_trial(read_marker_csv(src), angles, **kwargs)
    _blank(src, tmp_path / "short.csv", "RFTP", 100, 5)
    short = map_trial(read_marker_csv(tmp_path / "short.csv"), angles, **kwargs)
    assert np.abs(short.hand - whole.hand).max() < 0.003
    _blank(src, tmp_path / "long.csv", "RSHO2", 100, 6)
    with pytest.raises(TrialRejected, match="RSHO2: gap of 6 frames from frame 100"):
        map_trial(read_marker_csv(tmp_path / "long.csv"), angles, **kwargs)


@pytest.mark.dataset
def test_import_reports_every_rejected_trial(dataset, tmp_path):
    data = tmp_path / "ue-adl"
    (data / "ADL001").mkdir(parents=True)
    shutil.copy(dataset / "subjects.csv", data)
    with pytest.raises(DatabaseError, match="no static trial ADL001_static.csv"):
        import_mocap(data, tmp_path / "db.h5", subjects="ADL001", tasks="forward", arm="right")
    shutil.copy(dataset / "ADL001" / "ADL001_static.csv", data / "ADL001")
    for name in ("ADL001FR1", "ADL001FR2"):
        shutil.copy(dataset / "ADL001" / f"{name}angles.csv", data / "ADL001")
    shutil.copy(dataset / "ADL001" / "ADL001FR2.csv", data / "ADL001")
    _blank(dataset / "ADL001" / "ADL001FR1.csv", data / "ADL001" / "ADL001FR1.csv", "RFTP", 90, 12)
    report = import_mocap(data, tmp_path / "db.h5", subjects="ADL001", tasks="forward", arm="right")
    assert report.imported == ("ADL001FR2",)
    assert "gap of 12 frames" in report.rejected["ADL001FR1"]
    assert set(report.rejected) == {f"ADL001FR{i}" for i in (1, 3, 4, 5)}
    assert "missing file" in report.rejected["ADL001FR3"]
    db = read_database(tmp_path / "db.h5")
    assert db.attrs["source"] == "recorded" and db.plan.sequence == "recorded"
    assert list(db.labels["trial"]) == ["ADL001FR2"] and db.labels["arm"][0] == "right"


@pytest.mark.dataset
def test_c3d_round_trip(dataset, tmp_path):
    trial = read_marker_csv(dataset / "ADL002" / "ADL002AL1.csv")
    write_c3d(trial, tmp_path / "t.c3d")
    back = read_c3d(tmp_path / "t.c3d")
    assert back.markers == trial.markers and back.rate == trial.rate
    assert np.array_equal(np.isnan(back.positions), np.isnan(trial.positions))
    np.testing.assert_allclose(back.positions, trial.positions, atol=1e-6, equal_nan=True)


@pytest.mark.dataset
def test_bad_input(dataset, tmp_path):
    with pytest.raises(DatabaseError, match="no subjects.csv"):
        import_mocap(tmp_path, tmp_path / "x.h5")
    with pytest.raises(InputError, match="ADL001"):
        import_mocap(dataset, tmp_path / "x.h5", subjects=["ADL099"])
    with pytest.raises(InputError, match="forward"):
        import_mocap(dataset, tmp_path / "x.h5", tasks=("sideways",))
    with pytest.raises(InputError, match="subjects"):
        import_mocap(dataset, tmp_path / "x.h5", subjects=[])
    with pytest.raises(InputError, match="both"):
        import_mocap(dataset, tmp_path / "x.h5", arm="up")
    with pytest.raises(InputError, match="full, rigid"):
        import_mocap(dataset, tmp_path / "x.h5", calibration="elastic")
    empty = tmp_path / "empty"
    empty.mkdir()
    shutil.copy(dataset / "subjects.csv", empty)
    for calibration in ("full", "rigid"):
        with pytest.raises(DatabaseError, match="participant folder missing"):
            import_mocap(empty, tmp_path / "x.h5", subjects="ADL001", calibration=calibration)
    shutil.rmtree(empty)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.dataset
def test_no_partial_output_on_error(dataset, tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(importer.DatabaseWriter, "write", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        import_mocap(dataset, tmp_path / "x.h5", subjects="ADL001", tasks="forward", arm="right")
    assert list(tmp_path.iterdir()) == []


def test_a_rejected_trial_is_a_primopt_error_with_its_reason():
    from primopt.errors import PrimoptError

    path = np.zeros((20, 3))
    path[5:9] = np.nan  # a gap of 4 frames
    np.testing.assert_array_equal(signals.fill_gaps(path, max_gap=4), np.zeros((20, 3)))
    with pytest.raises(TrialRejected) as caught:
        signals.fill_gaps(path, max_gap=3)
    assert isinstance(caught.value, PrimoptError) and caught.value.exit_code == 2
    assert caught.value.reason == "gap of 4 frames from frame 5 (at most 3 are interpolated)"
    assert str(caught.value) == caught.value.reason


def test_the_human_package_serves_its_models_names_lazily():
    import subprocess
    import sys

    from primopt import human
    from primopt.human import model

    for name in human.__all__:
        assert getattr(human, name) is getattr(model, name)
    with pytest.raises(AttributeError, match="nope"):
        human.nope  # noqa: B018
    # the CLI parser reads the benchmark's methods: that import stays light
    code = (
        "import sys, primopt.human.bench; "
        "print([m for m in ('casadi', 'pinocchio', 'numpy') if m in sys.modules])"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.strip() == "[]", run.stderr
