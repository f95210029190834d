"""Tests of primopt.human: subjects.csv, de Leva segments, the URDF and its placement."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import UE_ADL

from primopt.errors import DatabaseError, InputError
from primopt.human import (
    DE_LEVA,
    BasePlacement,
    arm_segments,
    fit_base_placement,
    human_arm,
    read_subjects,
    write_human_urdf,
)

pytestmark = pytest.mark.dataset  # subjects.csv of the recordings, every test


@pytest.fixture(scope="module")
def subjects():
    if not (UE_ADL / "subjects.csv").is_file():
        pytest.skip(f"UE-ADL dataset not found at {UE_ADL}")
    return read_subjects(UE_ADL)


def _csv_rows() -> dict[str, dict[str, str]]:
    import csv

    with (UE_ADL / "subjects.csv").open(newline="") as f:
        return {row["participant"]: row for row in csv.DictReader(f)}


def _rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_urdf_loads_and_its_segment_lengths_are_subjects_csv(subjects, tmp_path):
    rows = _csv_rows()
    for participant, subject in subjects.items():
        for side in ("right", "left"):
            path, sha = write_human_urdf(subject, side, BasePlacement.identity(), tmp_path)
            arm = human_arm(path)
            assert arm.n == 6 and len(sha) == 64
            # no velocity limit, neither in the file (0: none) nor on the arm (no path rows)
            assert not np.any(pin.buildModelFromUrdf(str(path)).velocityLimit)
            assert np.all(np.isinf(arm.velocity_limit))
            placements = [arm.model.jointPlacements[j].translation for j in range(1, 7)]
            assert placements[3][0] == pytest.approx(
                float(rows[participant][f"{side}_upper_arm_mm"]) / 1000
            )
            assert placements[5][0] == pytest.approx(
                float(rows[participant][f"{side}_forearm_mm"]) / 1000
            )
            hand = DE_LEVA[subject.sex]["hand_mm"] / DE_LEVA[subject.sex]["stature_mm"]
            tip = arm.model.frames[arm.tip_id].placement.translation[0]
            assert tip == pytest.approx(subject.height_m * hand)
            # q = 0: the straight arm points forward along +x
            total = placements[3][0] + placements[5][0] + tip
            np.testing.assert_allclose(arm.hand(np.zeros(6)), [total, 0.0, 0.0], atol=1e-12)


def test_de_leva_masses_and_inertias(subjects):
    subject = subjects["ADL001"]  # F, 96 kg, 1.702 m, right upper arm 325 mm
    upper, fore, hand = arm_segments(subject, "right")
    assert upper.mass_kg == pytest.approx(96.0 * 0.0255)
    assert upper.com_m == pytest.approx(0.5754 * 0.325)
    assert upper.inertia[0] == pytest.approx(96.0 * 0.0255 * (0.148 * 0.325) ** 2)
    assert fore.mass_kg == pytest.approx(96.0 * 0.0138) and hand.mass_kg == pytest.approx(0.5376)
    assert hand.length_m == pytest.approx(1.702 * 170.1 / 1735.0)


def test_joint_axes_follow_the_documented_signs(subjects, tmp_path):
    path, _ = write_human_urdf(subjects["ADL005"], "right", BasePlacement.identity(), tmp_path)
    arm = human_arm(path)
    up = np.zeros(6)
    up[1] = 0.5  # flexion: arm up
    assert arm.hand(up)[2] > 0.0
    medial = np.zeros(6)
    medial[0] = 0.5  # horizontal adduction: toward +y (the midline of a right arm)
    assert arm.hand(medial)[1] > 0.0
    elbow = np.zeros(6)
    elbow[3] = 0.5  # elbow flexion: forearm up
    assert arm.hand(elbow)[2] > 0.0
    # each joint turns the hand about its own axis, the recorded joint table's (name, axis in
    # its joint frame), through the joint's centre, by the angle, right-handed
    from primopt.recorded import JOINTS as RECORDED

    pin.forwardKinematics(arm.model, arm.data, np.zeros(6))
    frames = [arm.data.oMi[j].copy() for j in range(1, 7)]
    rest = arm.hand(np.zeros(6))
    for h, (name, axis) in enumerate(RECORDED):
        assert arm.model.names[h + 1].endswith(name) or name in arm.model.names[h + 1], name
        q = np.zeros(6)
        q[h] = 0.5
        centre, rotation = frames[h].translation, frames[h].rotation
        turn = pin.exp3(0.5 * rotation @ np.array(axis))
        np.testing.assert_allclose(arm.hand(q), centre + turn @ (rest - centre), atol=1e-12)


def test_placement_in_the_urdf_is_the_fitted_rigid_transform(subjects, tmp_path):
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, (40, 6))
    path, _ = write_human_urdf(subjects["ADL002"], "left", BasePlacement.identity(), tmp_path)
    raw = human_arm(path).hand(q)
    placement = BasePlacement(_rotation(7), [0.03, -0.05, 0.1])
    measured = raw @ placement.rotation.T + placement.offset
    fitted = fit_base_placement(raw, measured)
    np.testing.assert_allclose(fitted.rotation, placement.rotation, atol=1e-10)
    path, _ = write_human_urdf(subjects["ADL002"], "left", fitted, tmp_path)
    np.testing.assert_allclose(human_arm(path).hand(q), measured, atol=1e-10)
    assert pin.buildModelFromUrdf(str(path)).nq == 6


def test_bad_inputs(subjects, tmp_path):
    with pytest.raises(DatabaseError, match="subjects.csv"):
        read_subjects(tmp_path)
    with pytest.raises(InputError, match="side"):
        arm_segments(subjects["ADL001"], "middle")
    with pytest.raises(InputError):
        BasePlacement(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    (tmp_path / "subjects.csv").write_text("participant,sex\nX,M\n")
    with pytest.raises(DatabaseError, match="malformed"):
        read_subjects(tmp_path)
