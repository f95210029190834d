"""The arm model: one URDF loaded by pinocchio, numeric and CasADi-symbolic kinematics and dynamics.

pinocchio is the single source of truth for the model (joint placements, axes, inertias,
limits). Its pip wheels have no CasADi bindings, so the symbolic functions are generated here
by a recursive Newton-Euler pass in CasADi SX over the same ``pin.Model`` data (see
:mod:`primopt.dynamics`); tests check them against pinocchio's numeric algorithms.
"""

from __future__ import annotations

import hashlib
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from primopt.dynamics import SymbolicChain
from primopt.errors import InputError, ModelError
from primopt.movement import as_vector

#: Folder of the bundled models (``models/`` at the project root).
MODELS_DIR = Path(__file__).resolve().parent / "models"

#: Bundled models by name: (URDF file, tip frame).
BUNDLED = {"hrp2": ("hrp2_right_arm.urdf", "palm")}


class ArmModel:
    """A serial arm from a URDF, with its numeric (pinocchio) and symbolic (CasADi) functions.

    Parameters
    ----------
    urdf
        Path of the URDF file.
    tip_frame
        Name of the hand frame whose position is the task variable.
    joints
        Names of the actuated joints, in order; the others are locked at 0. Default: every
        joint of the URDF.
    gravity
        Whether the dynamics include gravity (default False, the separation principle).
    name
        Model name recorded in databases (default: the URDF's robot name).
    """

    def __init__(
        self,
        urdf: str | Path,
        tip_frame: str,
        *,
        joints: list[str] | None = None,
        gravity: bool = False,
        name: str | None = None,
    ) -> None:
        path = Path(urdf)
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        self.urdf_path = path
        self.urdf_sha256 = hashlib.sha256(path.read_bytes()).hexdigest()
        try:
            full = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"cannot load URDF {path}: {exc}") from None
        self.model = _reduce(full, joints, path)
        if not self.model.existFrame(tip_frame):
            frames = sorted({f.name for f in self.model.frames})
            raise ModelError(f"tip frame {tip_frame!r} not in {path.name}; frames: {frames}")
        self.tip_frame = tip_frame
        self.tip_id = self.model.getFrameId(tip_frame)
        self.gravity = bool(gravity)
        if not gravity:
            self.model.gravity.linear[:] = 0.0
        self.name = name or full.name
        self.data = self.model.createData()
        self.joint_names = [str(n) for n in self.model.names[1:]]
        self.lower = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.model.upperPositionLimit, dtype=float)
        inverted = np.flatnonzero(~(self.lower <= self.upper))
        if inverted.size:
            h = int(inverted[0])
            raise ModelError(
                f"{path}: joint {self.joint_names[h]!r} has lower limit {self.lower[h]:g} > "
                f"upper limit {self.upper[h]:g} rad; expected lower <= upper"
            )
        #: Viscous joint damping D (URDF ``<dynamics damping>``), shape (n,), N*m*s/rad.
        self.damping = np.array(self.model.damping, dtype=float)
        #: The CasADi SX Newton-Euler chain (refuses non-revolute joints at load time).
        self.symbolic = SymbolicChain(self.model, self.tip_id)

    @classmethod
    def bundled(cls, name: str = "hrp2", *, gravity: bool = False) -> ArmModel:
        """Load a bundled model by name (``hrp2``: HRP-2's right arm, tip frame ``palm``)."""
        if name not in BUNDLED:
            raise InputError("model", name, f"one of {sorted(BUNDLED)} or a URDF path")
        urdf, tip = BUNDLED[name]
        return cls(MODELS_DIR / urdf, tip, gravity=gravity, name=name)

    @classmethod
    def from_spec(
        cls, spec: str, *, tip_frame: str | None = None, gravity: bool = False
    ) -> ArmModel:
        """Load ``spec``: a bundled model name, or a URDF path (then ``tip_frame`` is required)."""
        if spec in BUNDLED:
            return cls.bundled(spec, gravity=gravity)
        if not spec.endswith(".urdf"):
            raise InputError("model", spec, f"one of {sorted(BUNDLED)} or a path ending in .urdf")
        if not Path(spec).is_file():
            raise ModelError(f"URDF file not found: {spec}")
        if tip_frame is None:
            raise InputError("tip_frame", None, "the name of the hand frame of the URDF")
        return cls(spec, tip_frame, gravity=gravity)

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return int(self.model.nq)

    # ---------------------------------------------------------------- numeric (pinocchio)
    def check_posture(self, name: str, q: object, margin: float = 0.0) -> np.ndarray:
        """Return posture ``q`` (n,) rad as an array, or raise if not finite and within limits."""
        arr = as_vector(name, q, self.n, finite=False)
        # an optimiser's bounds are met to ~1e-8: clip such round-off, refuse anything more
        inside = (arr >= self.lower - 1e-6) & (arr <= self.upper + 1e-6)
        arr = np.where(inside, np.clip(arr, self.lower, self.upper), arr)
        bad = ~np.isfinite(arr)
        bad |= (arr < self.lower + margin - 1e-12) | (arr > self.upper - margin + 1e-12)
        if np.any(bad):
            h = int(np.argmax(bad))
            lo, hi = self.lower[h] + margin, self.upper[h] - margin
            raise InputError(
                f"{name}[{h}] ({self.joint_names[h]})",
                float(arr[h]),
                f"a finite value in [{lo:.4f}, {hi:.4f}] rad",
            )
        return arr

    def hand(self, q: np.ndarray) -> np.ndarray:
        """Hand positions for postures ``q`` of shape (n,) or (J, n), rad -> (3,) or (J, 3), m."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            pin.framesForwardKinematics(self.model, self.data, q)
            return self.data.oMf[self.tip_id].translation.copy()
        return np.array([self.hand(qj) for qj in q])

    # ---------------------------------------------------------------- symbolic (CasADi)
    @cached_property
    def fk(self) -> ca.Function:
        """CasADi function ``fk(q) -> hand``: hand position (3,), m."""
        q = ca.SX.sym("q", self.n)
        return ca.Function("fk", [q], [self.symbolic.tip_position(q)], ["q"], ["hand"])

    @cached_property
    def jacobian(self) -> ca.Function:
        """CasADi function ``jacobian(q) -> J``: d hand / d q, shape (3, n), m/rad."""
        q = ca.SX.sym("q", self.n)
        return ca.Function(
            "jacobian", [q], [ca.jacobian(self.symbolic.tip_position(q), q)], ["q"], ["J"]
        )

    @cached_property
    def inverse_dynamics(self) -> ca.Function:
        """CasADi function ``inverse_dynamics(q, qd, qdd) -> tau`` (N*m).

        ``tau = M(q) qdd + C(q, qd) qd + g(q) + D qd``: the RNEA torques (``pin.rnea``) plus
        the viscous joint damping D of the URDF.
        """
        q, qd, qdd = (ca.SX.sym(s, self.n) for s in ("q", "qd", "qdd"))
        tau = self.symbolic.rnea(q, qd, qdd) + ca.DM(self.damping) * qd
        return ca.Function("inverse_dynamics", [q, qd, qdd], [tau], ["q", "qd", "qdd"], ["tau"])

    @cached_property
    def mass_matrix(self) -> ca.Function:
        """CasADi function ``mass_matrix(q) -> M``, shape (n, n), kg*m^2."""
        q, qdd = ca.SX.sym("q", self.n), ca.SX.sym("qdd", self.n)
        zero = ca.SX.zeros(self.n)
        tau = self.symbolic.rnea(q, zero, qdd, gravity=False)
        return ca.Function("mass_matrix", [q], [ca.jacobian(tau, qdd)], ["q"], ["M"])

    @cached_property
    def nonlinear_effects(self) -> ca.Function:
        """CasADi function ``nonlinear_effects(q, qd) -> h = C(q, qd) qd + g(q)``, N*m."""
        q, qd = ca.SX.sym("q", self.n), ca.SX.sym("qd", self.n)
        h = self.symbolic.rnea(q, qd, ca.SX.zeros(self.n))
        return ca.Function("nonlinear_effects", [q, qd], [h], ["q", "qd"], ["h"])


def _reduce(full: pin.Model, joints: list[str] | None, path: Path) -> pin.Model:
    """Lock every joint of ``full`` not in ``joints`` at 0 (keep all when ``joints`` is None)."""
    for j in range(1, full.njoints):
        if full.joints[j].nq != 1 or full.joints[j].nv != 1:
            raise ModelError(
                f"{path.name}: joint {full.names[j]!r} is not a 1-DOF joint "
                f"(only revolute joints are supported)"
            )
    if joints is None:
        return full
    names = [str(n) for n in full.names[1:]]
    unknown = [j for j in joints if j not in names]
    if unknown:
        raise ModelError(f"{path.name}: joints {unknown} not in the URDF; joints: {names}")
    locked = [full.getJointId(n) for n in names if n not in joints]
    reduced = pin.buildReducedModel(full, locked, np.zeros(full.nq))
    order = [str(n) for n in reduced.names[1:]]
    if order != list(joints):
        raise ModelError(f"{path.name}: joints must be listed in chain order {order}")
    return reduced
