"""The rotations viz.robot and robot.replay take from pinocchio, against the formulas they
replaced (written out here as the references), on random angles."""

import math

import numpy as np
import pinocchio as pin
import pytest


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF ``rpy`` written out: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (np.cos, np.sin))
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation of ``angle`` rad about unit ``axis``: I + sin K + (1 - cos) K^2."""
    x, y, z = axis
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


@pytest.mark.parametrize("seed", range(5))
def test_rpy_to_matrix_is_the_urdf_convention(seed):
    rng = np.random.default_rng(seed)
    for rpy in rng.uniform(-2 * np.pi, 2 * np.pi, size=(200, 3)):
        np.testing.assert_allclose(pin.rpy.rpyToMatrix(*rpy), _rpy_matrix(*rpy), atol=1e-14)


@pytest.mark.parametrize("seed", range(5))
def test_exp3_is_rodrigues_about_a_unit_axis(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-2 * np.pi, 2 * np.pi)
        np.testing.assert_allclose(pin.exp3(axis * angle), _rodrigues(axis, angle), atol=1e-14)
