"""The energy-optimal movement with an asked end orientation (the reach's terminal rows).

A small transcription (J = 15 samples, Hermite-Simpson) of HRP-2 from its rest posture to the
pose of a posture apart from rest: the end orientation is checked by a pinocchio model built
here from the URDF (not ArmModel's), against the asked rotation or approach direction.
"""

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import HRP2_URDF

from primopt.errors import InputError
from primopt.handpose import HandOrientation, matrix_quaternion
from primopt.movement import Task
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer
from primopt.tasks.grids import REST_POSTURE

SETTINGS = OCPSettings(samples=15, scheme="hermite-simpson")


@pytest.fixture(scope="module")
def arm():
    return SynthesisConfig().arm()


@pytest.fixture(scope="module")
def muscles(arm):
    return SynthesisConfig().resolved_muscles(arm)


@pytest.fixture(scope="module")
def ref() -> tuple[pin.Model, pin.Data, int]:
    model = pin.buildModelFromUrdf(str(HRP2_URDF))
    return model, model.createData(), model.getFrameId("palm")


def tip_pose(ref, q: np.ndarray) -> pin.SE3:
    model, data, frame = ref
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    return data.oMf[frame]


@pytest.fixture(scope="module")
def goal(arm, ref) -> tuple[Task, np.ndarray]:
    """A task to the hand position of a posture apart from rest, and that posture's rotation."""
    q_end = np.array(REST_POSTURE) + np.array([-0.6, -0.3, 0.4, -0.5, 0.5, 0.4])
    pose = tip_pose(ref, q_end)
    return Task(np.array(REST_POSTURE), np.array(pose.translation), 1.0), np.array(pose.rotation)


def test_the_reference_model_has_the_bundled_tip(arm, ref):
    q = np.array(REST_POSTURE) + 0.1
    assert np.allclose(tip_pose(ref, q).translation, arm.hand(q[None])[0], atol=1e-9)


@pytest.mark.parametrize("kind", ["orientation", "approach"])
def test_the_optimum_reaches_the_asked_orientation(kind, arm, muscles, ref, goal):
    task, rotation = goal
    free, _ = Synthesizer(arm, muscles, SETTINGS).solve(task)
    free_angle = np.linalg.norm(pin.log3(rotation.T @ tip_pose(ref, free.q[-1]).rotation))
    assert free_angle > math.radians(10)  # the position alone leaves it elsewhere
    if kind == "orientation":
        asked = HandOrientation(matrix_quaternion(rotation))
    else:
        asked = HandOrientation(approach=rotation[:, 2])
    synth = Synthesizer(arm, muscles, SETTINGS, orientation=kind)
    movement, _ = synth.solve(task, orientation=asked)
    assert movement.converged, movement.status
    end = tip_pose(ref, movement.q[-1])
    assert np.linalg.norm(end.translation - task.target) < 1e-4
    if kind == "orientation":
        angle = np.linalg.norm(pin.log3(rotation.T @ end.rotation))
    else:
        angle = math.acos(np.clip(end.rotation[:, 2] @ rotation[:, 2], -1, 1))
    assert angle <= math.radians(0.5)
    assert movement.cost >= free.cost * (1 - 1e-6)  # a constraint more: not cheaper here


def test_a_pose_the_arm_cannot_take_is_refused_at_once(arm, muscles, goal):
    task, rotation = goal
    synth = Synthesizer(arm, muscles, SETTINGS, orientation="orientation")
    far = Task(task.q0, task.target + np.array([0.0, 0.0, 2.0]), 1.0)
    with pytest.raises(InputError, match="reach"):
        synth.solve(far, orientation=HandOrientation(matrix_quaternion(rotation)))


def test_the_asked_kind_must_be_the_synthesizers(arm, muscles, goal):
    task, rotation = goal
    with pytest.raises(InputError, match="orientation"):
        Synthesizer(arm, muscles, SETTINGS).solve(
            task, orientation=HandOrientation(approach=rotation[:, 2])
        )
    with pytest.raises(InputError, match="orientation"):
        Synthesizer(arm, muscles, SETTINGS, orientation="twist")


@pytest.mark.e2e
def test_cli_synthesize_with_an_orientation(arm, ref, goal):
    from clirun import primopt

    task, rotation = goal
    quat = ",".join(f"{v:.9f}" for v in matrix_quaternion(rotation))
    base = ["synthesize", f"--q0={','.join(map(str, task.q0))}", "--samples", 15]
    base += [f"--target={','.join(f'{v:.9f}' for v in task.target)}"]
    run = primopt(*base, f"--orientation={quat}", "--json")
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    end = tip_pose(ref, out["q"][-1])
    assert out["final_orientation_error_rad"] == pytest.approx(
        np.linalg.norm(pin.log3(rotation.T @ end.rotation)), abs=1e-9
    )
    assert out["final_orientation_error_rad"] <= out["orientation_tolerance_rad"]
    run = primopt(*base, "--orientation-tolerance", "2")  # a tolerance alone: usage error
    assert run.returncode == 2 and "--orientation too" in run.stderr and not run.stdout
