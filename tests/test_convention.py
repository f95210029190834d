"""The one joint convention of the human arm models (primopt.human.convention).

References: a closed-form forward kinematics of the nominal chain written here with scipy's
rotations (independent of the package's FK and of pinocchio), pinocchio's FK of the written
URDFs, and files of the former convention (refused with one line, or read as they are).
"""

from __future__ import annotations

import json
from dataclasses import replace

import h5py
import numpy as np
import pytest
from clirun import primopt
from scipy.spatial.transform import Rotation
from toydb import write_db

from primopt.database import read_database
from primopt.errors import DatabaseError
from primopt.human.calibration import chain_points
from primopt.human.convention import AngleConversion, convention_errors
from primopt.human.model import (
    TIP_FRAME,
    ArmGeometry,
    BasePlacement,
    arm_segments,
    human_arm,
    human_urdf,
    new_person,
    subject_model,
    write_human_urdf,
)
from primopt.primitives import extract, load_primitives, save_primitives
from primopt.recorded import JOINT_CONVENTION, RECORDED_HUMAN_MODEL

#: FK of arms under 1 m in double precision: errors ~1e-15 m; 1e-12 m leaves a margin of
#: 1000 for the few products of rotations, far below any difference of posture (a change of
#: 1e-9 rad in one angle moves the hand ~1e-10 m).
TOLERANCE_M = 1e-12


def _closed_form(lengths: tuple[float, float, float], q: np.ndarray) -> np.ndarray:
    """Fingertip of the nominal chain in the shoulder frame, (N, 3) m, from the docs' formula.

    R = Rz(q0) Ry(-q1) Rx(q2) at the shoulder, Ry(-q3) at the elbow, Rx(q4) pronation,
    Rz(q5) at the wrist, each segment along x (docs/mocap.md, "One joint convention").
    """
    upper, fore, hand = (np.array([length, 0.0, 0.0]) for length in lengths)

    def turn(axis: str, angles: np.ndarray) -> Rotation:
        return Rotation.from_euler(axis, angles[:, None])

    shoulder = turn("z", q[:, 0]) * turn("y", -q[:, 1]) * turn("x", q[:, 2])
    forearm = shoulder * turn("y", -q[:, 3]) * turn("x", q[:, 4])
    return shoulder.apply(upper) + forearm.apply(fore) + (forearm * turn("z", q[:, 5])).apply(hand)


def _shoulder_frame_hand(urdf, placement: BasePlacement, q: np.ndarray) -> np.ndarray:
    """Pinocchio's fingertip of ``urdf`` at ``q``, in its shoulder frame (placement undone), m."""
    hand = human_arm(urdf).hand(q)
    return (hand - placement.offset) @ placement.rotation


def _calibrated(tmp_path, lengths=(0.377, 0.251, 0.184)):
    """A calibrated-like model: a turned, shifted placement and fitted lengths (ADL005's)."""
    person = new_person(1.80, 80.0, "M", code="ADL005")
    placement = BasePlacement(
        Rotation.from_euler("xyz", [-8.7, 10.4, -5.9], degrees=True).as_matrix(),
        [0.01, -0.04, -0.06],
    )
    geometry = ArmGeometry(placement, *lengths)
    path, _ = write_human_urdf(person, "right", geometry, tmp_path)
    return path, geometry


def test_the_same_angles_are_the_same_posture_on_calibrated_and_de_leva_models(tmp_path):
    rng = np.random.default_rng(24)
    calibrated, geometry = _calibrated(tmp_path)
    new = new_person(1.58, 52.0, "F")
    de_leva = tmp_path / "f158.urdf"
    de_leva.write_text(subject_model(new, "right"))
    lower, upper = human_arm(de_leva).lower, human_arm(de_leva).upper
    q = rng.uniform(lower, upper, (200, 6))
    ours = _shoulder_frame_hand(calibrated, geometry.placement, q)
    theirs = _shoulder_frame_hand(de_leva, BasePlacement.identity(), q)
    np.testing.assert_allclose(ours, _closed_form(geometry.lengths(), q), atol=TOLERANCE_M)
    lengths = tuple(s.length_m for s in arm_segments(new, "right"))
    np.testing.assert_allclose(theirs, _closed_form(lengths, q), atol=TOLERANCE_M)
    # a de Leva model of the calibrated arm's lengths puts the hand where the calibrated does
    same = replace(
        new,
        upper_arm_m={"right": geometry.upper_arm_m, "left": geometry.upper_arm_m},
        forearm_m={"right": geometry.forearm_m, "left": geometry.forearm_m},
        hand_m={"right": geometry.hand_m, "left": geometry.hand_m},
    )
    twin = tmp_path / "twin.urdf"
    twin.write_text(human_urdf(same, "right", BasePlacement.identity()))
    np.testing.assert_allclose(
        _shoulder_frame_hand(twin, BasePlacement.identity(), q), ours, atol=TOLERANCE_M
    )
    # the package's own FK (the calibration's) is the same chain
    np.testing.assert_allclose(
        chain_points(geometry, q)[2], human_arm(calibrated).hand(q), atol=TOLERANCE_M
    )


def test_left_and_right_models_are_one_chain_mirrored_by_the_user(tmp_path):
    """The same angles on a left model: the right arm's posture; the mirror is y -> -y."""
    person = new_person(1.92, 95.0, "M")
    right, left = tmp_path / "r.urdf", tmp_path / "l.urdf"
    right.write_text(subject_model(person, "right"))
    left.write_text(subject_model(person, "left"))
    q = np.random.default_rng(5).uniform(-1.0, 1.0, (50, 6))
    np.testing.assert_allclose(human_arm(left).hand(q), human_arm(right).hand(q), atol=TOLERANCE_M)


def test_a_model_of_the_former_convention_is_refused(tmp_path):
    path, _ = _calibrated(tmp_path)
    text = path.read_text()
    # the former full calibration: a fixed rotation in the elbow's joint frame
    old = text.replace(
        '<origin xyz="0.377 0.0 0.0" rpy="0 0 0"/>',
        '<origin xyz="0.377 0.0 0.0" rpy="0.9 0.1 0.2"/>',
    )
    assert old != text
    path.write_text(old)
    with pytest.raises(DatabaseError, match="not in the joint convention") as error:
        human_arm(path)
    assert "\n" not in str(error.value) and "elbow_flexion" in str(error.value)
    # a segment off the x axis (the former 3-D vectors) too
    path.write_text(text.replace('<origin xyz="0.377 0.0 0.0"', '<origin xyz="0.377 0.02 0.0"'))
    with pytest.raises(DatabaseError, match="elbow_flexion: not on the x axis"):
        human_arm(path)
    path.write_text(text)
    assert convention_errors(human_arm(path).model, TIP_FRAME) == []


def test_the_conversion_moves_only_the_three_zeros():
    offsets = np.array([0.0, 0.0, -0.6, 0.3, 0.0, 0.4])
    q = np.random.default_rng(2).uniform(-1.0, 1.0, (4, 6))
    np.testing.assert_array_equal(AngleConversion(offsets).apply(q), q + offsets)
    np.testing.assert_array_equal(AngleConversion.identity().apply(q), q)


def _recorded_toy(path, **params):
    """A toy database marked recorded (the human model name), with ``params`` merged in."""
    write_db(path, 12, 3, participants=3)
    with h5py.File(path, "r+") as f:
        f.attrs["source"] = "recorded"
        f.attrs["model_name"] = RECORDED_HUMAN_MODEL
        stored = json.loads(f.attrs["params"])
        stored.update(params)
        stored = {k: v for k, v in stored.items() if v is not None}
        f.attrs["params"] = json.dumps(stored)


def test_older_recorded_databases_are_converted_or_refused(tmp_path):
    full = tmp_path / "full.h5"
    _recorded_toy(full, calibration="full")  # the former default import: no convention
    with pytest.raises(DatabaseError, match="no joint convention") as error:
        read_database(full)
    assert "\n" not in str(error.value) and "re-import" in str(error.value)
    rigid = tmp_path / "rigid.h5"
    _recorded_toy(rigid, calibration="rigid")  # the nominal chain already: read as it is
    assert read_database(rigid).params["calibration"] == "rigid"
    current = tmp_path / "now.h5"
    _recorded_toy(current, calibration="full", joint_convention=JOINT_CONVENTION)
    assert read_database(current).params["joint_convention"] == JOINT_CONVENTION
    other = tmp_path / "other.h5"
    _recorded_toy(other, calibration="full", joint_convention="nominal-jcs-0")
    with pytest.raises(DatabaseError, match="'nominal-jcs-0'"):
        read_database(other)


def test_older_primitives_of_recorded_people_are_refused(tmp_path):
    db = tmp_path / "now.h5"
    _recorded_toy(db, calibration="full", joint_convention=JOINT_CONVENTION)
    new = tmp_path / "p.h5"
    save_primitives(extract([db], k_max=3), new)
    assert load_primitives(new).sources[0]["joint_convention"] == JOINT_CONVENTION
    old = tmp_path / "old_p.h5"
    save_primitives(extract([db], k_max=3), old)
    with h5py.File(old, "r+") as f:  # as written before the convention: no such keys
        sources = json.loads(f.attrs["sources"])
        for source in sources:
            del source["joint_convention"], source["calibration"]
        f.attrs["sources"] = json.dumps(sources)
    with pytest.raises(DatabaseError, match="no joint convention") as error:
        load_primitives(old)
    assert "\n" not in str(error.value)


@pytest.mark.e2e
def test_the_cli_refuses_an_older_database_in_one_line(tmp_path):
    full = tmp_path / "full.h5"
    _recorded_toy(full, calibration="full")
    run = primopt("extract", full, tmp_path / "p.h5")
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert "joint convention" in run.stderr and not (tmp_path / "p.h5").exists()


@pytest.mark.e2e
def test_human_model_help_states_the_mirrored_convention():
    run = primopt("human-model", "--help")
    assert run.returncode == 0
    text = " ".join(run.stdout.split())
    assert "mirrored onto the right arm" in text and "y -> -y" in text
