"""Tests of primopt.human.calibration and primopt.human.static.

References: pinocchio's FK of the written URDF (for the chain's points), scipy's Kabsch
(``Rotation.align_vectors``, for the cluster motion), synthetic arms of known parameters
(the calibration recovers them), and the UE-ADL trials held back from the fit.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from conftest import UE_ADL
from scipy.spatial.transform import Rotation

from primopt.errors import InputError, TrialRejected
from primopt.human.calibration import (
    FULL_PARAMETERS,
    ArmCalibration,
    calibration_from_vector,
    calibration_vector,
    chain_points,
    fit_arm,
    fk_rms,
    held_back_errors,
)
from primopt.human.convention import AngleConversion
from primopt.human.model import ArmGeometry, BasePlacement, human_arm, new_person, write_human_urdf
from primopt.human.signals import cluster_motion
from primopt.human.trials import HALF_TURN_SIGNS, RecordedTrial, facing_signs

PERSON = new_person(1.75, 70.0, "M", code="synthetic")


def _known_arm(rng: np.random.Generator) -> ArmCalibration:
    """The nominal chain of PERSON with every parameter moved (~0.3 rad, ~3-5 cm, ~0.4 rad)."""
    nominal = ArmCalibration(ArmGeometry.nominal(PERSON, "right"), AngleConversion.identity())
    step = np.repeat([0.3, 0.05, 0.03, 0.4], 3)
    return calibration_from_vector(
        calibration_vector(nominal) + step * rng.uniform(-1.0, 1.0, FULL_PARAMETERS)
    )


def _pinocchio_points(path, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Elbow and wrist joint origins and the fingertip by pinocchio, base frame."""
    arm = human_arm(path)
    data = arm.model.createData()
    ids = [arm.model.getJointId(name) for name in ("elbow_flexion", "wrist_flexion")]
    elbow, wrist = [], []
    for row in q:
        pin.forwardKinematics(arm.model, data, row)
        elbow.append(data.oMi[ids[0]].translation.copy())
        wrist.append(data.oMi[ids[1]].translation.copy())
    return np.array(elbow), np.array(wrist), arm.hand(q)


def _trials(q: np.ndarray, points: tuple[np.ndarray, ...], per: int = 100) -> list:
    elbow, wrist, tip = points
    return [
        RecordedTrial(
            "synthetic",
            f"syntheticFR{i + 1}",
            "forward",
            "right",
            q[s : s + per],
            tip[s : s + per],
            1.0,
            0,
            0.0,
            elbow[s : s + per],
            wrist[s : s + per],
        )
        for i, s in enumerate(range(0, len(q), per))
    ]


def test_chain_points_are_pinocchio_fk_of_the_written_urdf(tmp_path):
    rng = np.random.default_rng(0)
    for k in range(3):
        geometry = _known_arm(rng).geometry
        (tmp_path / str(k)).mkdir()
        path, _ = write_human_urdf(PERSON, "right", geometry, tmp_path / str(k))
        q = rng.uniform(-2.0, 2.0, (40, 6))
        for ours, theirs in zip(chain_points(geometry, q), _pinocchio_points(path, q), strict=True):
            np.testing.assert_allclose(ours, theirs, atol=1e-12)


def test_calibration_vector_round_trip():
    known = _known_arm(np.random.default_rng(1))
    back = calibration_from_vector(calibration_vector(known))
    np.testing.assert_allclose(calibration_vector(back), calibration_vector(known), atol=1e-12)
    rotation = back.geometry.placement.rotation
    np.testing.assert_allclose(rotation, known.geometry.placement.rotation, atol=1e-12)
    offsets = back.conversion.offsets_rad
    np.testing.assert_array_equal(offsets, known.conversion.offsets_rad)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3])
def test_full_calibration_recovers_a_known_arm(tmp_path, seed):
    """Markers made by pinocchio from a known chain and file angles: the fit finds both again."""
    rng = np.random.default_rng(seed)
    truth = _known_arm(rng)
    (tmp_path / "truth").mkdir()
    path, _ = write_human_urdf(PERSON, "right", truth.geometry, tmp_path / "truth")
    file_q = rng.uniform(-1.0, 1.0, (300, 6))  # the angles of the files: converted by truth
    points = _pinocchio_points(path, truth.conversion.apply(file_q))
    fitted = fit_arm(_trials(file_q, points), PERSON, "right", "full")
    np.testing.assert_allclose(fitted.geometry.lengths(), truth.geometry.lengths(), atol=1e-6)
    offsets = fitted.conversion.offsets_rad
    np.testing.assert_allclose(offsets, truth.conversion.offsets_rad, atol=1e-6)
    fresh = rng.uniform(-1.5, 1.5, (50, 6))
    ours, theirs = chain_points(fitted.geometry, fresh), chain_points(truth.geometry, fresh)
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)
    # the rigid calibration cannot: the chain's lengths stay the tape's, the angles the files'
    rigid = fit_arm(_trials(file_q, points), PERSON, "right", "rigid")
    assert rigid.geometry.lengths() == pytest.approx(ArmGeometry.nominal(PERSON, "right").lengths())
    np.testing.assert_array_equal(rigid.conversion.offsets_rad, np.zeros(6))
    assert fk_rms(rigid, _trials(file_q, points)[0]) > 0.01


def test_rigid_calibration_is_the_kabsch_placement_of_the_measured_chain(tmp_path):
    rng = np.random.default_rng(4)
    placement = BasePlacement(Rotation.random(random_state=5).as_matrix(), [0.02, -0.06, 0.1])
    truth = ArmGeometry.nominal(PERSON, "right", placement)
    q = rng.uniform(-1.0, 1.0, (200, 6))
    fitted = fit_arm(_trials(q, chain_points(truth, q)), PERSON, "right", "rigid").geometry
    np.testing.assert_allclose(fitted.placement.rotation, placement.rotation, atol=1e-10)
    np.testing.assert_allclose(fitted.placement.offset, placement.offset, atol=1e-10)


def test_cluster_motion_is_scipy_kabsch():
    rng = np.random.default_rng(6)
    reference = rng.normal(scale=0.05, size=(4, 3))
    turns = Rotation.random(10, random_state=7)
    shift = rng.normal(size=(10, 3))
    points = np.stack([turns[f].apply(reference) + shift[f] for f in range(10)])
    points += rng.normal(scale=1e-3, size=points.shape)  # skin motion
    rotation, centre = cluster_motion(reference, points)
    for f in range(10):
        theirs, _ = Rotation.align_vectors(
            points[f] - points[f].mean(0), reference - reference.mean(0)
        )
        np.testing.assert_allclose(rotation[f], theirs.as_matrix(), atol=1e-10)
        np.testing.assert_allclose(centre[f], points[f].mean(0))
    assert np.allclose(np.linalg.det(rotation), 1.0)


def test_facing_rule():
    forward = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # faces +y
    np.testing.assert_array_equal(facing_signs(forward), np.ones(6))
    back = forward * np.array([[-1.0], [-1.0], [1.0]])  # a half-turn: faces -y
    np.testing.assert_array_equal(facing_signs(back), HALF_TURN_SIGNS)
    turn = Rotation.from_euler("z", 60, degrees=True).as_matrix()
    with pytest.raises(TrialRejected, match="60 deg from the lab's forward axis"):
        facing_signs(forward @ turn.T)


def test_bad_inputs():
    nominal = ArmGeometry.nominal(PERSON, "right")
    with pytest.raises(InputError, match="upper_arm"):
        ArmGeometry(nominal.placement, 1.2, 0.25, 0.2)
    with pytest.raises(InputError, match="hand_m"):
        ArmGeometry(nominal.placement, 0.3, 0.25, -0.2)
    with pytest.raises(InputError, match="offsets_rad"):
        AngleConversion(np.array([0.1, 0, 0, 0, 0, 0]))  # the shoulder's zero is the placement's
    with pytest.raises(InputError, match="full, rigid"):
        fit_arm([], PERSON, "right", "elastic")
    with pytest.raises(InputError, match="trials"):
        fit_arm([], PERSON, "right", "full")
    q = np.zeros((100, 6))
    bare = replace(_trials(q, chain_points(nominal, q))[0], elbow=None, wrist=None)
    with pytest.raises(InputError, match="joint centres"):
        fit_arm([bare], PERSON, "right", "full")


@pytest.fixture(scope="module")
def recorded():
    """Every UE-ADL trial mapped with its participant's static pose (about 25 s)."""
    if not (UE_ADL / "subjects.csv").is_file():
        pytest.skip(f"UE-ADL dataset not found at {UE_ADL}")
    from primopt.human.importer import TASKS
    from primopt.human.model import read_subjects
    from primopt.human.readers import read_angle_csv, read_marker_csv
    from primopt.human.static import read_static_pose
    from primopt.human.trials import map_trial

    subjects, trials = read_subjects(UE_ADL), []
    for p in subjects:
        static = read_marker_csv(UE_ADL / p / f"{p}_static.csv")
        for side in ("right", "left"):
            pose = read_static_pose(static, side)
            for task, letter in TASKS.items():
                for i in range(1, 6):
                    name = f"{p}{letter}{side[0].upper()}{i}"
                    trials.append(
                        map_trial(
                            read_marker_csv(UE_ADL / p / f"{name}.csv"),
                            read_angle_csv(UE_ADL / p / f"{name}angles.csv"),
                            participant=p,
                            name=name,
                            task=task,
                            side=side,
                            static=pose,
                        )
                    )
    return subjects, trials


@pytest.mark.dataset
def test_held_back_trials_in_the_joint_convention(recorded):
    """Calibrated on repetitions 1-3 of each task, tested on 4-5 (80 movements).

    The one joint convention costs accuracy: the former 21-parameter chain (fitted elbow and
    wrist frame rotations, 3-D segments) met the <= 2 cm median (1.72 cm); the 12-parameter
    chain in the convention does not (docs/mocap.md has both tables).
    """
    subjects, trials = recorded
    errors = held_back_errors(trials, subjects, "full")
    assert len(errors) == 20 and all(len(v) == 4 for v in errors.values())
    every = np.concatenate(list(errors.values()))
    # measured: median 2.53 cm per movement; per arm medians 1.5-4.0 cm; ADL009 4.0 / 2.9
    assert np.median(every) < 0.026
    assert max(np.median(v) for v in errors.values()) < 0.041
    # the rigid placement of the tape-measured chain on the same hand paths: 4-5x worse
    rigid = np.concatenate(list(held_back_errors(trials, subjects, "rigid").values()))
    assert np.median(rigid) > 3.0 * np.median(every)
