"""The one joint convention of every human arm model: the nominal joint coordinate systems.

Every human model (calibrated by the import, de Leva's of ``human-model``, left and right)
is the chain of :data:`primopt.recorded.JOINTS` with its segments along the links' x axes and
no fixed rotation in any joint frame (``docs/mocap.md``, "One joint convention", and the
figure ``docs/figures/joint_convention.png``). So the same six angles are the same
anatomical posture on every model, scaled by its segment lengths; a left arm is mirrored
onto the right one (y -> -y). A recorded person's angles reach this convention through
their :class:`AngleConversion` (fitted by the calibration): the files' zero of internal
rotation, elbow and wrist flexion moved to the chain's. :func:`convention_errors` checks a
URDF's chain.
May use: numpy, pinocchio, :mod:`primopt.recorded`, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from primopt.errors import InputError
from primopt.recorded import JOINT_CONVENTION, JOINTS

__all__ = ["JOINT_CONVENTION", "OFFSET_JOINTS", "AngleConversion", "convention_errors"]

#: The joints whose zero a person's conversion moves (chain indices): internal rotation,
#: elbow flexion, wrist flexion. The other zeros are the placement's (the shoulder's) or
#: were not worth a parameter (pronation, ``docs/mocap.md``).
OFFSET_JOINTS = (2, 3, 5)
#: Slack of the chain check: a URDF writes its numbers with ``repr`` (exact), 1e-9 m / rad.
_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class AngleConversion:
    """A person's recorded angles into the convention: q = q_file + ``offsets_rad``.

    Parameters
    ----------
    offsets_rad
        Shape (6,), rad, zero but at :data:`OFFSET_JOINTS`.
    """

    offsets_rad: np.ndarray

    def __post_init__(self) -> None:
        offsets = np.array(self.offsets_rad, dtype=float).reshape(-1)
        others = np.delete(offsets, OFFSET_JOINTS) if offsets.shape == (len(JOINTS),) else None
        if others is None or np.any(others != 0.0) or not np.all(np.abs(offsets) <= np.pi):
            raise InputError(
                "offsets_rad",
                self.offsets_rad,
                f"6 offsets in [-pi, pi], nonzero only at {OFFSET_JOINTS}",
            )
        object.__setattr__(self, "offsets_rad", offsets)

    @classmethod
    def identity(cls) -> AngleConversion:
        """No conversion: angles already in the convention (the rigid calibration's)."""
        return cls(np.zeros(len(JOINTS)))

    def apply(self, q: np.ndarray) -> np.ndarray:
        """The convention's angles of file angles ``q`` (..., 6) rad."""
        return np.asarray(q, dtype=float) + self.offsets_rad


def convention_errors(model: pin.Model, tip_frame: str) -> list[str]:
    """How the chain of a human arm's pinocchio ``model`` departs from the convention.

    Empty when the six joints of :data:`JOINTS` come in order, each turning about its axis
    in an unrotated joint frame, the elbow and wrist joints and the ``tip_frame`` along the
    x axis of the segment before them (the shoulder calibration's placement of the first
    joint is free).
    """
    names = [name for name, _ in JOINTS]
    if list(model.names)[1:] != names or not model.existFrame(tip_frame):
        return [f"joints {list(model.names)[1:]} and tip {tip_frame!r}, expected {names}"]
    data, errors = model.createData(), []
    for i, (name, axis) in enumerate(JOINTS, start=1):
        q = np.zeros(model.nq)
        q[i - 1] = 0.5
        pin.forwardKinematics(model, data, q)
        turn = pin.exp3(0.5 * np.asarray(axis))
        if i > 1 and not np.allclose(data.liMi[i].rotation, turn, atol=_TOLERANCE):
            errors.append(f"{name}: not a turn about {axis} in an unrotated joint frame")
        if i > 1 and not np.allclose(
            model.jointPlacements[i].translation[1:], 0.0, atol=_TOLERANCE
        ):
            errors.append(f"{name}: not on the x axis of the segment before it")
    tip = model.frames[model.getFrameId(tip_frame)].placement
    if not np.allclose(tip.translation[1:], 0.0, atol=_TOLERANCE):
        errors.append(f"{tip_frame}: not on the x axis of the hand")
    return errors
