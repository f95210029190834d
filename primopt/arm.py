"""The arm model: one URDF loaded by pinocchio, numeric and CasADi-symbolic kinematics and dynamics.

pinocchio is the single source of truth for the model (joint placements, axes, inertias,
limits). Its pip wheels have no CasADi bindings, so the symbolic functions are generated here
by a recursive Newton-Euler pass in CasADi SX over the same ``pin.Model`` data (see
:mod:`primopt.dynamics`); tests check them against pinocchio's numeric algorithms.

Any serial arm of any URDF (a Panda, a UR5, one arm of a humanoid) is selected by an
:class:`ArmSpec`: the URDF text, the tip (hand) frame, optionally the actuated joints, the base
frame and the values of the locked joints. The arm is the chain of movable joints from the base
frame to the tip; every other joint is locked. Positions (hand, targets, grids) and gravity are
expressed in the base frame. The spec is plain data that databases and primitives files carry
(:meth:`ArmSpec.to_dict`), so the arm a file was made for is rebuilt from the file itself.
May use: pinocchio, casadi, numpy, :mod:`primopt.dynamics`, :mod:`primopt.errors`,
:mod:`primopt.movement`; :mod:`primopt.workspace` (the automatic rest posture, inside a method).
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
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


@dataclass(frozen=True)
class BundledModel:
    """A model shipped with primopt: its URDF, tip frame and rest posture (rad)."""

    urdf: str
    tip_frame: str
    rest_posture: tuple[float, ...]


#: Bundled models by name. HRP-2's rest posture: upper arm slightly forward (shoulder pitch
#: -0.2) and abducted (roll -0.1), elbow flexed by 0.9 rad, wrist straight; the palm is at about
#: (0.361, -0.047, -0.401) m, in front of the body between the two planes of the ``paper`` grid
#: and 0.10 m below its bottom row; every joint is at least 0.27 rad from its limits.
BUNDLED = {
    "hrp2": BundledModel("hrp2_right_arm.urdf", "palm", (-0.2, -0.1, 0.0, -0.9, 0.0, 0.0)),
}

#: The chains ``--chain`` names: the arm alone (the default rule of :func:`_chain`), or the
#: torso and the arm from the URDF's root link (a humanoid's pelvis, fixed to its feet).
CHAINS = ("arm", "torso+arm")

#: Time constant tau_D of the default damping of joints whose URDF damping is zero, s:
#: D_h = sqrt(M_hh M_max) / tau_D (:func:`default_damping`; measured in ``docs/model.md``).
DAMPING_TIME = 0.3

#: Limits written into the URDF for continuous joints before pinocchio reads it (rad); the
#: arm's limits of such joints are then -inf and +inf (no limit rows anywhere).
_UNBOUNDED = 1e6


@dataclass(frozen=True)
class ArmSpec:
    """What selects an arm in a URDF: plain, hashable data that files carry.

    Parameters
    ----------
    urdf
        The URDF text.
    tip_frame
        The hand frame whose position is the task variable.
    name
        Model name recorded in files (default: the URDF's robot name).
    joints
        The actuated joints, in chain order; default: every movable joint on the chain from
        ``base_frame`` to ``tip_frame``.
    base_frame
        The frame of positions and gravity; default: the parent link of the first actuated
        joint (without ``joints``: the link where the tip's chain meets another movable
        branch, e.g. the torso of a humanoid arm, else the URDF's root).
    locked
        Values (rad or m) of locked joints as (name, value) pairs; other locked joints are at
        0 clipped into their limits.
    damping
        Viscous joint damping, N*m*s/rad, one per actuated joint (default: the URDF's, and
        :func:`default_damping` for the joints whose URDF damping is zero).
    rest_posture
        Rest posture, rad (default: the bundled model's, else :mod:`primopt.workspace`'s
        automatic rule).
    gravity
        Whether the dynamics include gravity (default False, the separation principle).
    default_damping
        Whether joints whose URDF damping is zero get :func:`default_damping` when
        ``damping`` is None (default True; False for files written before that default,
        so that their arm keeps the dynamics they were made with).
    source
        Where the URDF came from (a path or a bundled name), for messages only.
    """

    urdf: str
    tip_frame: str
    name: str | None = None
    joints: tuple[str, ...] | None = None
    base_frame: str | None = None
    locked: tuple[tuple[str, float], ...] = ()
    damping: tuple[float, ...] | None = None
    rest_posture: tuple[float, ...] | None = None
    gravity: bool = False
    default_damping: bool = True
    source: str = field(default="<urdf>", compare=False)

    @property
    def sha256(self) -> str:
        """SHA-256 of the URDF text (UTF-8): the model identity files record."""
        return hashlib.sha256(self.urdf.encode()).hexdigest()

    def load(self) -> ArmModel:
        """Build the arm model."""
        return ArmModel.from_spec(self)

    def to_dict(self) -> dict[str, object]:
        """Plain data (JSON) for file attributes; :meth:`from_dict` gives it back."""
        return {
            "urdf": self.urdf,
            "urdf_sha256": self.sha256,
            "name": self.name,
            "tip_frame": self.tip_frame,
            "joints": None if self.joints is None else list(self.joints),
            "base_frame": self.base_frame,
            "locked": {k: v for k, v in self.locked},
            "damping": None if self.damping is None else list(self.damping),
            "rest_posture": None if self.rest_posture is None else list(self.rest_posture),
            "gravity": self.gravity,
            "default_damping": self.default_damping,
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: dict[str, object], *, where: str = "file") -> ArmSpec:
        """The spec recorded by :meth:`to_dict` (DatabaseError-free: ModelError if broken)."""
        try:
            spec = cls(
                urdf=str(d["urdf"]),
                tip_frame=str(d["tip_frame"]),
                name=d.get("name"),
                joints=None if d.get("joints") is None else tuple(map(str, d["joints"])),
                base_frame=d.get("base_frame"),
                locked=tuple((str(k), float(v)) for k, v in dict(d.get("locked") or {}).items()),
                damping=None if d.get("damping") is None else tuple(map(float, d["damping"])),
                rest_posture=None
                if d.get("rest_posture") is None
                else tuple(map(float, d["rest_posture"])),
                gravity=bool(d.get("gravity", False)),
                default_damping=bool(d.get("default_damping", False)),  # absent: made before it
                source=str(d.get("source", where)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"{where}: the recorded arm model is incomplete ({exc})") from exc
        if d.get("urdf_sha256") not in (None, spec.sha256):
            raise ModelError(f"{where}: the recorded URDF does not match its recorded sha256")
        return spec

    @classmethod
    def resolve(
        cls,
        model: str,
        *,
        tip_frame: str | None = None,
        joints: tuple[str, ...] | None = None,
        base_frame: str | None = None,
        locked: tuple[tuple[str, float], ...] = (),
        damping: tuple[float, ...] | None = None,
        rest_posture: tuple[float, ...] | None = None,
        gravity: bool = False,
        chain: str = "arm",
    ) -> ArmSpec:
        """The spec of ``model``: a bundled name (``hrp2``) or a URDF path (then ``tip_frame``).

        ``chain`` one of :data:`CHAINS`: ``torso+arm`` makes the URDF's root link (a
        humanoid's pelvis) the base frame, so that every movable joint from it to the tip (the
        torso's and the arm's) is actuated; the legs, off that chain, stay locked.
        """
        if chain not in CHAINS:
            raise InputError("--chain", chain, f"one of {', '.join(CHAINS)}")
        if chain != "arm" and base_frame is not None:
            raise InputError("--base-frame", base_frame, f"none with --chain {chain}")
        if model in BUNDLED:
            entry = BUNDLED[model]
            path = MODELS_DIR / entry.urdf
            default_rest = entry.rest_posture if joints is None else None
            name: str | None = model
            tip = tip_frame or entry.tip_frame
        else:
            if not model.endswith(".urdf"):
                raise InputError("model", model, f"one of {sorted(BUNDLED)} or a .urdf path")
            path = Path(model)
            if not path.is_file():
                raise ModelError(f"URDF file not found: {path}")
            if tip_frame is None:
                raise InputError("tip_frame", None, "the name of the hand frame of the URDF")
            default_rest, name, tip = None, None, tip_frame
        try:
            text = path.read_bytes().decode()
        except FileNotFoundError:
            # no cause to keep: the message names the missing file
            raise ModelError(f"URDF file not found: {path}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelError(f"cannot read URDF {path}: {exc}") from exc
        if chain == "torso+arm":
            base_frame = root_link(text, path.name)
        return cls(
            urdf=text,
            tip_frame=tip,
            name=name,
            joints=joints,
            base_frame=base_frame,
            locked=tuple(locked),
            damping=damping,
            rest_posture=rest_posture if rest_posture is not None else default_rest,
            gravity=gravity,
            source=str(model),
        )


class ArmModel:
    """A serial arm from a URDF, with its numeric (pinocchio) and symbolic (CasADi) functions.

    Parameters
    ----------
    urdf
        Path of the URDF file.
    tip_frame
        Name of the hand frame whose position is the task variable.
    joints, base_frame, locked, damping, rest_posture, gravity, name
        As in :class:`ArmSpec`.
    """

    def __init__(
        self,
        urdf: str | Path,
        tip_frame: str,
        *,
        joints: list[str] | tuple[str, ...] | None = None,
        base_frame: str | None = None,
        locked: dict[str, float] | None = None,
        damping: tuple[float, ...] | None = None,
        rest_posture: tuple[float, ...] | None = None,
        gravity: bool = False,
        name: str | None = None,
    ) -> None:
        path = Path(urdf)
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        spec = ArmSpec(
            urdf=path.read_bytes().decode(),
            tip_frame=tip_frame,
            name=name,
            joints=None if joints is None else tuple(joints),
            base_frame=base_frame,
            locked=tuple((locked or {}).items()),
            damping=damping,
            rest_posture=rest_posture,
            gravity=gravity,
            source=str(path),
        )
        self._build(spec)
        self.urdf_path: Path | None = path

    @classmethod
    def from_spec(cls, spec: ArmSpec | str, *, tip_frame: str | None = None, **kw) -> ArmModel:
        """Build from an :class:`ArmSpec`, or from a bundled name or URDF path (see resolve)."""
        if isinstance(spec, str):
            spec = ArmSpec.resolve(spec, tip_frame=tip_frame, **kw)
        arm = cls.__new__(cls)
        arm._build(spec)
        source = Path(spec.source)
        if spec.name in BUNDLED and spec.source == spec.name:
            source = MODELS_DIR / BUNDLED[spec.name].urdf
        arm.urdf_path = source if _holds(source, spec.sha256) else None
        return arm

    @classmethod
    def bundled(cls, name: str = "hrp2", *, gravity: bool = False) -> ArmModel:
        """Load a bundled model by name (``hrp2``: HRP-2's right arm, tip frame ``palm``)."""
        if name not in BUNDLED:
            raise InputError("model", name, f"one of {sorted(BUNDLED)} or a URDF path")
        return cls.from_spec(name, gravity=gravity)

    def _build(self, spec: ArmSpec) -> None:
        label = Path(spec.source).name
        text, unbounded = _unbound_continuous(spec.urdf, label)
        try:
            with _parser_output() as said:  # urdfdom's multi-line complaints, kept apart
                full = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"cannot load URDF {label}: {exc}") from exc
        if not full.existFrame(spec.tip_frame):
            frames = sorted({f.name for f in full.frames if f.type == pin.FrameType.BODY})
            raise ModelError(f"tip frame {spec.tip_frame!r} not in {label}; links: {frames}")
        frame_id(full, spec.tip_frame, label)  # a name no link carries and several frames do
        if spec.joints is not None and len(set(spec.joints)) != len(spec.joints):
            twice = sorted({j for j in spec.joints if spec.joints.count(j) > 1})
            raise InputError("joints", list(spec.joints), f"distinct joint names ({twice} twice)")
        chain, base = _chain(full, spec, label)
        locked = _locked_posture(full, chain, dict(spec.locked), label)
        others = [j for j in range(1, full.njoints) if j not in chain]
        model = _reduced(full, others, locked) if others else pin.Model(full)
        #: Rotation from the URDF world's coordinates to the base frame's (3, 3).
        self.base_rotation = _reroot(model, base, label)
        self.spec = spec
        self.model = model
        self.urdf_sha256 = spec.sha256
        self.name = spec.name or full.name
        self.tip_frame = spec.tip_frame
        self.tip_id = frame_id(model, spec.tip_frame, label)
        self.base_frame = base
        #: Whether no movable joint lies above the base frame (a fixed-base arm).
        self.fixed_base = full.frames[frame_id(full, base, label)].parentJoint == 0
        self.gravity = bool(spec.gravity)
        if not self.gravity:
            model.gravity = pin.Motion.Zero()
        self.data = model.createData()
        self.joint_names = [str(n) for n in model.names[1:]]
        self.locked = {str(full.names[j]): float(locked[full.joints[j].idx_q]) for j in others}
        hand = set(full.subtrees[full.frames[frame_id(full, spec.tip_frame, label)].parentJoint])
        #: The locked joints not downstream of the tip (a torso, other limbs, a mobile base:
        #: links the arm can hit that are not its own hand), by name.
        self.locked_body = tuple(str(full.names[j]) for j in others if j not in hand)
        lower = np.array(model.lowerPositionLimit, dtype=float)
        upper = np.array(model.upperPositionLimit, dtype=float)
        self.unbounded = [n in unbounded for n in self.joint_names]
        lower[self.unbounded], upper[self.unbounded] = -np.inf, np.inf
        model.lowerPositionLimit[:] = np.where(self.unbounded, -_UNBOUNDED, lower)
        model.upperPositionLimit[:] = np.where(self.unbounded, _UNBOUNDED, upper)
        bad = ~(lower < upper)
        if np.any(bad):
            h = int(np.argmax(bad))
            raise ModelError(
                f"{label}: joint {self.joint_names[h]!r} has lower limit {lower[h]} >= upper "
                f"limit {upper[h]} rad"
            )
        self.lower, self.upper = lower, upper
        velocity = np.array(model.velocityLimit, dtype=float)
        velocity[~(velocity > 0)] = np.inf
        #: The URDF's joint velocity limits (n,), rad/s; inf where it gives none (0 or missing).
        self.velocity_limit = velocity
        _check_inertials(text, set(self.joint_names), label)
        _check_joint_inertia(model, np.clip(0.0, lower, upper), self.joint_names, label)
        if said:  # about links the arm does not move (the checks above passed): one line
            message = f"{label}: the URDF parser says: {' '.join(said)}"
            warnings.warn(message, RuntimeWarning, stacklevel=3)
        if spec.damping is not None:
            damping = as_vector("damping", spec.damping, self.n)
            if np.any(damping < 0):
                raise InputError("damping", spec.damping, f"{self.n} values >= 0 N*m*s/rad")
            model.damping[:] = damping
        #: The URDF's ``<dynamics damping>`` of the actuated joints (or the override), (n,).
        self.urdf_damping = np.array(model.damping, dtype=float)
        #: The CasADi SX Newton-Euler chain.
        self.symbolic = SymbolicChain(self.model, self.tip_id)
        self._rest = spec.rest_posture

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return int(self.model.nq)

    @cached_property
    def damping(self) -> np.ndarray:
        """Viscous joint damping D (n,), N*m*s/rad: the URDF's, zeros replaced by the default.

        ``--damping`` (``ArmSpec.damping``) is taken as given, zeros included. Without it, a
        joint whose URDF ``<dynamics damping>`` is zero gets :func:`default_damping` at the
        rest posture (a light joint that barely moves the hand would otherwise swing freely);
        the others keep the URDF's. Read-only; the pinocchio model carries the same values.
        """
        damping = self.urdf_damping.copy()
        zero = damping == 0
        if self.spec.damping is None and self.spec.default_damping and np.any(zero):
            mass = pin.crba(self.model, self.model.createData(), self.rest_posture)
            damping[zero] = default_damping(np.diag(mass))[zero]
            self.model.damping[:] = damping
        damping.setflags(write=False)
        return damping

    @cached_property
    def rest_posture(self) -> np.ndarray:
        """Rest posture (n,), rad: the spec's (bundled models have theirs), else automatic.

        The automatic rule is :func:`primopt.workspace.automatic_rest_posture`. Read-only.
        """
        if self._rest is not None:
            q = self.check_posture("rest_posture", self._rest)
        else:
            from primopt.workspace import automatic_rest_posture

            q = automatic_rest_posture(self)
        q = np.array(q)
        q.setflags(write=False)
        return q

    def record(self) -> dict[str, object]:
        """The spec as plain data, with the rest posture resolved (what files carry)."""
        d = self.spec.to_dict()
        d["rest_posture"] = self.rest_posture.tolist()
        d["joints_resolved"] = self.joint_names
        d["damping_resolved"] = self.damping.tolist()
        d["base_frame_resolved"] = self.base_frame
        return d

    def identity(self) -> dict[str, object]:
        """What names this arm without its URDF text (reach results record it)."""
        return {
            "name": self.name,
            "source": self.spec.source,
            "urdf_sha256": self.urdf_sha256,
            "tip_frame": self.tip_frame,
            "base_frame": self.base_frame,
            "joints": self.joint_names,
            "locked": self.locked,
        }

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
    def fk_rotation(self) -> ca.Function:
        """CasADi function ``fk_rotation(q) -> R``: the tip frame's rotation (3, 3) in the base."""
        q = ca.SX.sym("q", self.n)
        return ca.Function("fk_rotation", [q], [self.symbolic.tip_pose(q)[0]], ["q"], ["R"])

    def tip_rotation(self, q: np.ndarray) -> np.ndarray:
        """The tip frame's rotation (3, 3) in the base frame at ``q`` (n,) rad, by pinocchio."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return np.array(self.data.oMf[self.tip_id].rotation)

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
        the viscous joint damping D.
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

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """g(q) (n,), N*m: the torques that hold posture ``q`` (zero without gravity)."""
        if not self.gravity:
            return np.zeros(self.n)
        return np.asarray(pin.computeGeneralizedGravity(self.model, self.data, q)).copy()


def default_damping(inertia: np.ndarray, time: float = DAMPING_TIME) -> np.ndarray:
    """The damping of joints without URDF damping: D_h = sqrt(M_hh * max_k M_kk) / tau_D.

    Parameters
    ----------
    inertia
        Diagonal of the mass matrix at the rest posture, M_hh, shape (n,), kg*m^2.
    time
        The time constant tau_D, s (:data:`DAMPING_TIME`).

    Returns
    -------
    numpy.ndarray
        Viscous damping per joint, shape (n,), N*m*s/rad.

    Notes
    -----
    The numerator is the default muscle gain G_h (:meth:`MuscleParams.with_inertia_gains`),
    so a joint turning at qd costs the muscle command qd / tau_D, the same for every joint
    whatever its inertia: a light joint that barely moves the hand (a wrist on the hand's
    axis) is no longer free to swing. The heaviest joint's velocity decays in
    M_max / D = tau_D. tau_D was chosen by measuring joint travel and limit contact on
    damping-free arms (``docs/model.md``).
    """
    inertia = np.asarray(inertia, dtype=float)
    if not (np.isfinite(time) and time > 0):
        raise InputError("time", time, "a positive time constant, s")
    return np.sqrt(np.clip(inertia, 0.0, None) * max(float(inertia.max(initial=0.0)), 0.0)) / time


@contextmanager
def _parser_output() -> Iterator[list[str]]:
    """Catch what C++ code writes to the process's stderr (file descriptor 2) in the block.

    Yields a list that holds the lines written, stripped, once the block ends: urdfdom prints
    several lines per inertial it cannot parse, which the checks of :class:`ArmModel` turn
    into one error naming the link (or a one-line warning for a link the arm does not move).
    """
    said: list[str] = []
    with tempfile.TemporaryFile() as sink:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield said
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read(1 << 16).decode("utf-8", "replace")
            said += [" ".join(line.split()) for line in text.splitlines() if line.strip()]


def frame_id(model: pin.Model, name: str, label: str = "<urdf>") -> int:
    """The index of frame ``name`` in ``model``: the link of that name if there is one.

    A URDF's joint and its child link often share a name, and a fixed joint names a frame
    too; pinocchio's ``getFrameId`` then refuses ("Several frames match the filter"). The
    link (a ``BODY`` frame) is what a tip or base frame means; a name that no link carries
    but several other frames do is a :class:`ModelError` listing them.
    """
    matches = [i for i, f in enumerate(model.frames) if f.name == name]
    links = [i for i in matches if model.frames[i].type == pin.FrameType.BODY]
    if len(links) == 1 or (not links and len(matches) == 1):
        return links[0] if links else matches[0]
    if not matches:
        raise ModelError(f"frame {name!r} not in {label}")
    kinds = ", ".join(f"{model.frames[i].type.name.lower()} (frame {i})" for i in matches)
    raise ModelError(f"{label}: several frames are named {name!r}: {kinds}; name a link")


def _unbound_continuous(text: str, label: str) -> tuple[str, set[str]]:
    """The URDF with continuous joints turned revolute (wide limits), and their names.

    pinocchio models a continuous joint by (cos, sin) coordinates; primopt's arms have one
    angle per joint, so such a joint becomes a revolute one whose limits the arm drops.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"cannot load URDF {label}: {exc}") from exc
    names = set()
    for joint in root.iter("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", str(-_UNBOUNDED))
            limit.set("upper", str(_UNBOUNDED))
            names.add(joint.get("name"))
    return (ET.tostring(root, encoding="unicode") if names else text), names


def _holds(path: Path, sha256: str) -> bool:
    """Whether ``path`` is a URDF file whose text has this SHA-256 (the spec's own file)."""
    try:
        if path.suffix != ".urdf" or not path.is_file():  # a regular file: never a device
            return False
        return hashlib.sha256(path.read_bytes()).hexdigest() == sha256
    except OSError:
        return False


def _moving_links(root: ET.Element, joints: set[str]) -> dict[str, str]:
    """Links the actuated ``joints`` move (their descendants in the URDF tree), by the joint."""
    children: dict[str, list[tuple[str, str]]] = {}
    for joint in root.iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            item = (str(joint.get("name")), str(child.get("link")))
            children.setdefault(str(parent.get("link")), []).append(item)
    moving: dict[str, str] = {}
    stack = [(child, name) for kids in children.values() for name, child in kids if name in joints]
    while stack:
        link, joint = stack.pop()
        if link not in moving:
            moving[link] = joint
            stack += [(child, joint) for _, child in children.get(link, [])]
    return moving


def _check_inertials(text: str, joints: set[str], label: str) -> None:
    """Refuse a link the arm moves whose ``<inertial>`` is not a rigid body's (ModelError).

    A moved link's mass must be a finite number >= 0 and its six inertia values finite; a
    massless link has zero inertia, any link a positive semi-definite one, kg*m^2 (zero: a
    point mass). urdfdom drops an inertial it cannot parse (``nan``) and pinocchio would take
    the link as massless; a joint that moves no inertia at all is :func:`_check_joint_inertia`'s.
    Links no actuated joint moves are not checked (replay repairs those, with a warning).
    """
    root = ET.fromstring(text)
    moving = _moving_links(root, joints)
    for link in root.iter("link"):
        name = str(link.get("name"))
        inertial = link.find("inertial")
        if name not in moving or inertial is None:
            continue
        where = f"{label}: link {name!r}, which the arm moves (joint {moving[name]!r})"
        mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        try:
            mass = float(mass_el.get("value", "")) if mass_el is not None else float("nan")
            given = inertia_el.attrib if inertia_el is not None else {}
            values = [float(given.get(k, "0")) for k in keys]
        except ValueError as exc:
            raise ModelError(f"{where}: the inertial cannot be read ({exc})") from exc
        if not np.isfinite(mass) or mass < 0:
            raise ModelError(f"{where}: mass {mass} kg, expected a finite number >= 0")
        if not np.all(np.isfinite(values)):
            raise ModelError(f"{where}: inertia {values} kg*m^2 is not finite")
        ixx, ixy, ixz, iyy, iyz, izz = values
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        lowest = float(np.linalg.eigvalsh(inertia)[0])
        if mass == 0 and np.any(inertia != 0):
            raise ModelError(f"{where}: mass 0 kg with a non-zero inertia {values} kg*m^2")
        if lowest < -1e-12 * max(1.0, float(np.abs(inertia).max())):  # a point mass: 0 is fine
            raise ModelError(
                f"{where}: inertia {values} kg*m^2 is not positive semi-definite "
                f"(smallest eigenvalue {lowest:.3g})"
            )


def _check_joint_inertia(model: pin.Model, q: np.ndarray, names: list[str], label: str) -> None:
    """Refuse an actuated joint that moves no mass (M_hh <= 0 at ``q``: singular dynamics)."""
    diagonal = np.diag(pin.crba(model, model.createData(), q))
    bad = ~(diagonal > 0)
    if np.any(bad):
        h = int(np.argmax(bad))
        raise ModelError(
            f"{label}: joint {names[h]!r} moves no inertia about its axis (M_hh = "
            f"{diagonal[h]:.3g} kg*m^2 at q = 0 clipped into the limits): the masses and "
            "inertias of the links it moves are zero or on its axis"
        )


def _ancestors(model: pin.Model, joint: int) -> list[int]:
    """Joints from ``joint`` up to (not including) the universe, tip first."""
    out = []
    while joint > 0:
        out.append(joint)
        joint = int(model.parents[joint])
    return out


def _kind(model: pin.Model, j: int) -> str:
    return model.joints[j].shortname()


def _is_revolute(model: pin.Model, j: int) -> bool:
    return model.joints[j].nq == 1 and _kind(model, j).startswith("JointModelR")


def _chain(full: pin.Model, spec: ArmSpec, label: str) -> tuple[list[int], str]:
    """The actuated joints (chain order) and the base frame's name."""
    tip_joint = int(full.frames[frame_id(full, spec.tip_frame, label)].parentJoint)
    up = _ancestors(full, tip_joint)  # tip first
    if spec.base_frame is not None:
        if not full.existFrame(spec.base_frame):
            raise ModelError(f"base frame {spec.base_frame!r} not in {label}")
        base_joint = int(full.frames[frame_id(full, spec.base_frame, label)].parentJoint)
        above = set(_ancestors(full, base_joint)) | {0}
        if base_joint != 0 and base_joint not in up:
            raise ModelError(
                f"{label}: base frame {spec.base_frame!r} is not on the chain of "
                f"{spec.tip_frame!r} (it must be upstream of the hand)"
            )
        up = [j for j in up if j not in above]
    if spec.joints is not None:
        names = [str(n) for n in full.names]
        ids = []
        for name in spec.joints:
            if name not in names:
                movable = names[1:]
                raise ModelError(f"{label}: joint {name!r} not in the URDF; joints: {movable}")
            j = names.index(name)
            if j not in up:
                raise ModelError(
                    f"{label}: joint {name!r} is not on the chain from the base to "
                    f"{spec.tip_frame!r}; chain: {[names[i] for i in reversed(up)]}"
                )
            ids.append(j)
        if ids != sorted(ids, key=lambda j: -up.index(j)):
            order = [names[j] for j in reversed(up) if j in ids]
            raise ModelError(f"{label}: joints must be listed in chain order {order}")
        chain = ids
    else:
        chain = []
        for j in up:  # from the tip up (fixed joints are frames): stop at another branch
            chain.append(j)
            if spec.base_frame is None and _branches(full, int(full.parents[j]), j):
                break
        chain.reverse()
    if not chain:
        raise ModelError(f"{label}: no movable joint between the base and {spec.tip_frame!r}")
    for j in chain:
        if not _is_revolute(full, j):
            kind = _kind(full, j)
            prismatic = kind.startswith("JointModelP") and "Planar" not in kind
            what = "prismatic" if prismatic else f"not revolute ({kind})"
            raise ModelError(
                f"{label}: joint {full.names[j]!r} on the arm's chain is {what}; only revolute "
                f"and continuous joints can be actuated (lock it with --locked, or choose "
                f"--joints / --base-frame to leave it out)"
            )
    base = spec.base_frame or _parent_link(spec.urdf, str(full.names[chain[0]]), label)
    return chain, base


def _branches(model: pin.Model, joint: int, child: int) -> bool:
    """Whether joint ``joint``'s body carries another joint (a movable branch) than ``child``.

    pinocchio's joints are all movable (fixed URDF joints become frames).
    """
    return any(int(model.parents[j]) == joint and j != child for j in range(1, model.njoints))


def root_link(text: str, label: str = "<urdf>") -> str:
    """The root link of a URDF (the one link that is no joint's child): a humanoid's pelvis."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"cannot load URDF {label}: {exc}") from exc
    children = {str(c.get("link")) for c in root.iter("child")}
    roots = [
        str(link.get("name")) for link in root.iter("link") if link.get("name") not in children
    ]
    if len(roots) != 1:
        raise ModelError(f"{label}: {len(roots)} root links {roots}, expected one")
    return roots[0]


def _parent_link(text: str, joint: str, label: str) -> str:
    """The parent link of URDF joint ``joint``."""
    for element in ET.fromstring(text).iter("joint"):
        if element.get("name") == joint:
            parent = element.find("parent")
            if parent is not None and parent.get("link"):
                return str(parent.get("link"))
    raise ModelError(f"{label}: joint {joint!r} has no parent link")


def _locked_posture(
    full: pin.Model, chain: list[int], values: dict[str, float], label: str
) -> np.ndarray:
    """The configuration of the full model at which the other joints are locked."""
    q = pin.neutral(full)
    names = [str(n) for n in full.names]
    for name in values:
        if name not in names:
            raise ModelError(f"{label}: locked joint {name!r} not in the URDF")
        if names.index(name) in chain:
            raise ModelError(f"{label}: joint {name!r} is actuated; it cannot be locked")
    for j in range(1, full.njoints):
        if j in chain or full.joints[j].nq != 1:
            continue
        i = full.joints[j].idx_q
        lo, hi = full.lowerPositionLimit[i], full.upperPositionLimit[i]
        value = values.get(names[j], 0.0)
        if names[j] in values and not lo - 1e-9 <= value <= hi + 1e-9:
            raise InputError(f"locked {names[j]}", value, f"a value in [{lo:.4f}, {hi:.4f}]")
        q[i] = float(np.clip(value, lo, hi)) if lo <= hi else value
    return q


def _reduced(full: pin.Model, locked: list[int], q: np.ndarray) -> pin.Model:
    """``pin.buildReducedModel(full, locked, q)``, also when a link shares a joint's name.

    pinocchio looks the joints' frames up by name alone, which fails ("Several frames match
    the filter") when a link carries a joint's name; those links are renamed for the call and
    get their names back after it.
    """
    names = {str(n) for n in full.names}
    shared = [
        i for i, f in enumerate(full.frames) if f.name in names and f.type != pin.FrameType.JOINT
    ]
    if not shared:
        return pin.buildReducedModel(full, locked, q)
    model, renamed = pin.Model(full), {}
    for i in shared:
        f = model.frames[i]
        renamed[f"{f.name}#{i}"], f.name = f.name, f"{f.name}#{i}"
        model.frames[i] = f
    reduced = pin.buildReducedModel(model, locked, q)
    for i, f in enumerate(reduced.frames):
        if f.name in renamed:
            f.name = renamed[f.name]
            reduced.frames[i] = f
    return reduced


def _reroot(model: pin.Model, base: str, label: str) -> np.ndarray:
    """Express ``model`` in frame ``base``: every placement on the universe, and gravity.

    ``base`` is upstream of every joint left (the others are locked), so its placement in the
    world is constant; pre-multiplying the universe's children by its inverse makes it the
    world frame of the model. Returns the rotation from world to base coordinates (3, 3).
    """
    if not model.existFrame(base):
        raise ModelError(f"{label}: base frame {base!r} not in the model")
    frame = model.frames[frame_id(model, base, label)]
    if frame.parentJoint != 0:
        raise ModelError(f"{label}: base frame {base!r} moves with the arm's joints")
    inv = frame.placement.inverse()
    if inv.isIdentity():
        return np.eye(3)
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = inv * model.jointPlacements[j]
    for i, f in enumerate(model.frames):
        if f.parentJoint == 0:
            f.placement = inv * f.placement
            model.frames[i] = f
    model.inertias[0] = inv.act(model.inertias[0])  # what is fixed to the base, in its frame
    gravity = model.gravity
    gravity.linear = inv.rotation @ np.array(gravity.linear)
    model.gravity = gravity
    return np.array(inv.rotation)


def check_layout(arm: ArmModel, joints: list[str], where: str) -> None:
    """Refuse ``arm`` for a file whose movements have the joint layout ``joints``.

    The rule of :func:`layouts_agree` (names or roles, order, count).
    """
    if not layouts_agree(list(joints), list(arm.joint_names)):
        raise ModelError(
            f"{where} was made for joints {list(joints)}; the arm model {arm.name} has "
            f"{arm.joint_names} (the layouts must agree in names or roles, order and count)"
        )


#: Name tokens that say which side a joint is on, not what it does (dropped from its role).
_SIDE_TOKENS = frozenset({"l", "r", "left", "right"})


def joint_role(name: str) -> str:
    """What a joint does, from its name without the side: ``R_SHOULDER_P`` -> ``shoulder_p``.

    Lower case, split on non-alphanumerics, the side tokens (``l``, ``r``, ``left``,
    ``right``) dropped: the left and right arms of a robot, or two people's arm models, give
    their homologous joints the same role.
    """
    tokens = [t for t in re.split(r"[^0-9a-z]+", name.lower()) if t]
    return "_".join(t for t in tokens if t not in _SIDE_TOKENS)


def layouts_agree(joints: list[str], other: list[str]) -> bool:
    """Whether two joint layouts agree: same count, and the same name or role in order.

    Joint by joint in order, the same name or the same :func:`joint_role`. This, not the
    URDF's hash, is what makes primitives usable on an arm: a movement is a trajectory of
    each joint in turn, whatever the segment lengths and masses.
    """
    joints, other = list(joints), list(other)
    return len(joints) == len(other) and all(
        a == b or joint_role(a) == joint_role(b) for a, b in zip(joints, other, strict=True)
    )
