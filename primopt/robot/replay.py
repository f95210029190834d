"""Replaying exported trajectories under real physics: the arm's URDF simulated in MuJoCo.

:func:`mujoco_model` loads the arm's own URDF text into MuJoCo (an independent parser and
physics engine: pinocchio is not involved): visual and collision geometry dropped (the
inertias are what matter), every locked joint turned into a fixed joint at its locked value
(a humanoid's legs, a gripper's fingers), the joint damping the arm uses, and one torque
motor per actuated joint limited to the URDF's effort (a limit of 0 means none).

:func:`replay` tracks a :class:`primopt.robot.export.Trajectory` with a controller running at the
trajectory's rate (zero-order hold; the physics steps at 1 kHz or faster):

- ``computed-torque``: tau = M(q) (qdd_ref + Kp e + Kd de) + h(q, qd) + D qd, from the
  arm's pinocchio model with gravity, Kp = w^2, Kd = 2 w (critically damped error dynamics
  of bandwidth w = 2 pi f);
- ``pd``: tau = Kp_h e_h + Kd_h de_h + g(q) (PD with gravity compensation), gains
  Kp_h = w^2 M_hh(q_ref(0)), Kd_h = 2 w M_hh(q_ref(0)) (the same bandwidth on the
  diagonal inertia of the start posture: a rule for any arm, no per-robot constant). It
  runs like a joint drive's servo loop, at every physics step on the set point interpolated
  linearly between control samples: at the control rate (100 Hz) these decoupled gains make
  the coupled arm unstable (HRP-2: M^-1 diag(M) has eigenvalues up to 7.6).

The physics step follows a rule (:func:`physics_step`): h w lambda_max <= 1/2, lambda_max
the largest eigenvalue of M^-1 diag(M(q_ref(0))) along the plan, at most 1 ms, a whole
number of steps per control period; or at most the ``timestep`` asked for.

A command beyond an effort limit is clipped by the motor (MuJoCo's ``ctrlrange``) and the
time spent so is reported (``saturation_s``). The errors are measured on the state at each
control time, after the period's last physics step, MuJoCo's kinematics updated to it
(``mj_kinematics``: ``mj_step`` leaves the body poses of the state before the step). The
simulated hand is MuJoCo's tip body in the base body's frame; the planned hand is
pinocchio's forward kinematics of the plan. A replay fails (``ok`` False, ``failure`` the
reason) if it diverges (a state not finite, a joint farther than ``DIVERGENCE_BOUND_RAD``
from its plan) or saturates longer than ``SATURATION_BOUND`` of its duration.

Inertias MuJoCo refuses (not positive definite, or A + B < C) on links the arm does not
move are set to zero for the replay with a warning (those links are welded to the world:
no effect on the simulated arm); on a link the arm moves they are a :class:`ModelError`.

May use: numpy, pinocchio, mujoco (inside the functions, through :mod:`primopt.extras`),
:mod:`primopt.arm`, :mod:`primopt.robot.export`, :mod:`primopt.store`, :mod:`primopt.errors`;
rerun, matplotlib and :mod:`primopt.viz` (the entity names, the arm drawing, the layout and
the recording file) for
:func:`log_replay`, :func:`save_rerun` and :func:`plot_replay`, imported inside them.
"""

from __future__ import annotations

import math
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from primopt.errors import InputError, ModelError, SimulatorError
from primopt.extras import require

if TYPE_CHECKING:
    import mujoco
    import rerun as rr

    from primopt.arm import ArmModel
    from primopt.robot.export import Trajectory

#: Controllers of :func:`replay`.
CONTROLLERS = ("computed-torque", "pd")
#: Default closed-loop bandwidth, Hz.
BANDWIDTH_HZ = 5.0
#: Lowest physics rate, Hz (the control period is split into this many steps or more).
PHYSICS_RATE_HZ = 1000.0
#: Largest physics step, s.
MAX_TIMESTEP_S = 1.0 / PHYSICS_RATE_HZ
#: The time step rule: h * w * lambda_max <= STEP_MARGIN (see :func:`physics_step`).
STEP_MARGIN = 0.5
#: A replay fails if the motors clip the command longer than this fraction of its duration,
SATURATION_BOUND = 0.01
#: or if a joint strays farther than this from its plan, rad (the controller lost the arm).
DIVERGENCE_BOUND_RAD = 0.5
#: Entity root of the replays in a Rerun recording.
ROOT = "/replay"


def mujoco_module() -> Any:
    """MuJoCo, or one line naming the ``robot`` extra that brings it."""
    return require("mujoco", "robot", "replay needs MuJoCo")


def _floats(text: str | None, count: int, default: str) -> np.ndarray:
    values = np.array([float(v) for v in (text or default).split()])
    if values.shape != (count,):
        raise ModelError(f"URDF attribute {text!r}: expected {count} numbers")
    return values


def _rpy(r: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw of rotation ``r`` (R = Rz(y) Ry(p) Rx(r))."""
    import pinocchio as pin

    return np.asarray(pin.rpy.matrixToRpy(r), dtype=float)


def mujoco_urdf(arm: ArmModel, kept: frozenset[str] = frozenset(), floating: bool = False) -> str:
    """The arm's URDF text as MuJoCo loads it for a replay (see the module docstring).

    Locked joints become fixed joints whose origin includes the locked rotation (revolute)
    or translation (prismatic), except those named in ``kept`` (a standing robot's legs,
    held by servos); the actuated joints are kept; the static bodies are not fused
    (``<mujoco><compiler fusestatic="false"/>``) so the tip and base links exist.
    ``floating``: the root link will be on a free joint, so every link moves (no inertia is
    repaired, :func:`_repair_inertias`).
    """
    import pinocchio as pin

    try:
        root = ET.fromstring(arm.spec.urdf)
    except ET.ParseError as error:
        raise ModelError(f"cannot parse the URDF of {arm.name}: {error}") from error
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    actuated = set(arm.joint_names)
    for joint in root.findall("joint"):
        name, kind = joint.get("name"), joint.get("type")
        if name in actuated or name in kept or kind == "fixed":
            continue
        if kind not in ("revolute", "continuous", "prismatic"):
            raise ModelError(f"{arm.name}: joint {name!r} of type {kind!r} cannot be locked")
        value = float(arm.locked.get(name, 0.0))
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        xyz = _floats(origin.get("xyz"), 3, "0 0 0")
        rpy = _floats(origin.get("rpy"), 3, "0 0 0")
        axis_element = joint.find("axis")
        axis = _floats(None if axis_element is None else axis_element.get("xyz"), 3, "1 0 0")
        axis = axis / np.linalg.norm(axis)
        rot = np.asarray(pin.rpy.rpyToMatrix(*rpy))
        if kind == "prismatic":
            xyz = xyz + rot @ (axis * value)
        else:
            rot = rot @ pin.exp3(axis * value)  # Rodrigues: value rad about axis
        origin.set("xyz", " ".join(f"{v:.17g}" for v in xyz))
        origin.set("rpy", " ".join(f"{v:.17g}" for v in _rpy(rot)))
        joint.set("type", "fixed")
        for tag in ("axis", "limit", "dynamics", "mimic", "calibration", "safety_controller"):
            for element in joint.findall(tag):
                joint.remove(element)
    _repair_inertias(root, arm, floating)
    for element in root.findall("mujoco"):
        root.remove(element)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(
        extension, "compiler", fusestatic="false", discardvisual="true", balanceinertia="false"
    )
    return ET.tostring(root, encoding="unicode")


def moving_links(root: ET.Element, actuated: set[str]) -> set[str]:
    """The links of URDF tree ``root`` that an ``actuated`` joint moves (the arm's links)."""
    children: dict[str, list[str]] = {}
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            children.setdefault(parent.get("link", ""), []).append(child.get("link", ""))
    stack = [
        child.get("link", "")
        for joint in root.findall("joint")
        if joint.get("name") in actuated and (child := joint.find("child")) is not None
    ]
    moving: set[str] = set()
    while stack:
        link = stack.pop()
        if link not in moving:
            moving.add(link)
            stack.extend(children.get(link, []))
    return moving


def refused_inertia(inertia: ET.Element) -> str | None:
    """Why MuJoCo refuses a URDF ``<inertia>`` element, or None if it accepts it.

    MuJoCo accepts an all-zero tensor (no rotational inertia) and a tensor whose eigenvalues
    (principal moments A <= B <= C, kg*m^2) are all positive and satisfy A + B >= C; it
    refuses any other (``inertia must have positive eigenvalues``, ``A + B >= C``).
    """
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    xx, xy, xz, yy, yz, zz = (float(inertia.get(k, "0")) for k in names)
    tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    if not np.all(np.isfinite(tensor)):
        return "not finite"
    if not np.any(tensor):
        return None
    a, b, c = np.linalg.eigvalsh(tensor)
    moments = f"principal moments {a:.3g}, {b:.3g}, {c:.3g} kg*m^2"
    if a <= 0:
        return f"not positive definite ({moments})"
    if a + b < c - 1e-12 * c:
        return f"breaks A + B >= C ({moments})"
    return None


def _repair_inertias(root: ET.Element, arm: ArmModel, floating: bool = False) -> None:
    """Zero the inertia tensors MuJoCo refuses on links off the arm, with a warning.

    A link that no actuated joint moves is welded to the world in the replay (the base is
    fixed): its inertia plays no part in the simulated dynamics, so its tensor is set to zero
    (its mass kept), which MuJoCo accepts. A refused tensor on a link the arm moves (on a
    ``floating`` base: any link) is an error naming it: the arm's own dynamics are never
    changed.
    """
    links = {str(link.get("name")) for link in root.findall("link")}
    moving = links if floating else moving_links(root, set(arm.joint_names))
    repaired = []
    for link in root.findall("link"):
        inertia = link.find("inertial/inertia")
        if inertia is None or (why := refused_inertia(inertia)) is None:
            continue
        name = link.get("name")
        if name in moving:
            raise ModelError(
                f"{arm.name}: MuJoCo refuses the inertia of link {name!r}, which the arm "
                f"moves: {why}; fix it in the URDF"
            )
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            inertia.set(key, "0")
        repaired.append(f"{name} ({why})")
    if repaired:
        warnings.warn(
            f"{arm.name}: inertias MuJoCo refuses on links off the arm set to zero for the "
            f"replay (masses kept; these links do not move): {'; '.join(repaired)}",
            RuntimeWarning,
            stacklevel=4,
        )


def mujoco_model(arm: ArmModel, timestep: float = MAX_TIMESTEP_S) -> mujoco.MjModel:
    """The MuJoCo model of ``arm``: its URDF, locked joints fixed, effort-limited motors.

    One ``motor`` actuator per actuated joint (named like it), ``ctrlrange`` +-effort
    (unlimited for an effort of 0); joint damping ``arm.damping``; no armature; gravity
    -9.81 m/s^2 along the URDF world's z (pinocchio's default).
    """
    spec = mujoco_spec(arm)
    joints = {j.name: j for j in spec.joints}
    if sorted(joints) != sorted(arm.joint_names):
        raise SimulatorError(
            f"MuJoCo's joints of {arm.name} are {sorted(joints)}, expected {arm.joint_names}"
        )
    add_motors(spec, arm)
    model = compile_spec(spec, arm, timestep)
    order = [model.joint(i).name for i in range(model.njnt)]
    if order != list(arm.joint_names):
        raise SimulatorError(f"MuJoCo orders the joints {order}, the arm {arm.joint_names}")
    return model


def mujoco_spec(arm: ArmModel, kept: frozenset[str] = frozenset(), floating: bool = False) -> Any:
    """MuJoCo's ``MjSpec`` of :func:`mujoco_urdf`'s text (a SimulatorError if it refuses it)."""
    mujoco = mujoco_module()
    try:
        return mujoco.MjSpec.from_string(mujoco_urdf(arm, kept, floating))
    except ValueError as error:
        raise SimulatorError(f"MuJoCo cannot load the URDF of {arm.name}: {error}") from error


def add_motors(spec: Any, arm: ArmModel) -> None:
    """One torque motor per actuated joint of ``arm`` in ``spec`` (see :func:`mujoco_model`)."""
    mujoco = mujoco_module()
    joints = {j.name: j for j in spec.joints}
    effort = np.asarray(arm.model.effortLimit, dtype=float)
    for h, name in enumerate(arm.joint_names):
        damping = float(arm.damping[h])
        if np.ndim(joints[name].damping):  # mujoco >= 4: polynomial coefficients
            damping = [damping] + [0.0] * (np.size(joints[name].damping) - 1)
        joints[name].damping = damping
        joints[name].armature = 0.0
        joints[name].frictionloss = 0.0
        motor = spec.add_actuator(name=name, target=name)
        motor.trntype = mujoco.mjtTrn.mjTRN_JOINT
        motor.gainprm[0] = 1.0
        if effort[h] > 0:
            motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            motor.ctrlrange = [-effort[h], effort[h]]
        else:
            motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def compile_spec(spec: Any, arm: ArmModel, timestep: float) -> mujoco.MjModel:
    """``spec`` compiled with physics step ``timestep`` s and gravity -9.81 m/s^2 along z."""
    spec.option.timestep = timestep
    spec.option.gravity = [0.0, 0.0, -9.81]
    try:
        return spec.compile()
    except ValueError as error:
        raise SimulatorError(f"MuJoCo cannot compile the model of {arm.name}: {error}") from error


def mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """MuJoCo's dense joint-space inertia matrix (nv, nv) at ``data``'s state (after forward)."""
    mujoco = mujoco_module()
    out = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, out)  # mujoco >= 4
    except TypeError:
        mujoco.mj_fullM(model, out, data.qM)
    return out


def hand_position(model: mujoco.MjModel, data: mujoco.MjData, arm: ArmModel) -> np.ndarray:
    """The tip link's origin in the base link's frame (3,), m, from MuJoCo's kinematics."""
    tip = model.body(arm.tip_frame).id
    base = model.body(arm.base_frame).id
    rotation = data.xmat[base].reshape(3, 3)
    return rotation.T @ (data.xpos[tip] - data.xpos[base])


def stiffest_mode(arm: ArmModel, q: np.ndarray, samples: int = 101) -> float:
    """lambda_max: the largest eigenvalue of M(q)^-1 diag(M(q_0)) over the postures ``q``.

    ``q``: planned joint angles (N + 1, n), rad, ``q_0`` its first row; at most ``samples``
    rows, evenly spaced, are used. ``arm``'s mass matrix M (pinocchio's CRBA) does not
    depend on gravity. lambda_max >= 1 (the trace of M^-1 diag(M) is at least n).
    """
    import pinocchio as pin

    rows = np.unique(np.linspace(0, len(q) - 1, min(samples, len(q))).round().astype(int))
    model, data = arm.model, arm.data
    root = np.sqrt(np.diag(pin.crba(model, data, q[0])).copy())
    largest = 1.0
    for k in rows:
        m = pin.crba(model, data, q[k])
        m = np.triu(m) + np.triu(m, 1).T
        scaled = root[:, None] * np.linalg.inv(m) * root[None, :]  # similar to M^-1 diag(M0)
        largest = max(largest, float(np.linalg.eigvalsh(scaled)[-1]))
    return largest


def physics_step(period: float, bandwidth: float, stiffness: float) -> float:
    """The physics step the time step rule gives, s: h = min(1 ms, STEP_MARGIN / (w lambda_max)).

    PD's gains Kp = w^2 D, Kd = 2 w D (D = diag M(q_0), w = 2 pi ``bandwidth``) give the
    error dynamics e'' = -M^-1 D (w^2 e + 2 w e'): one mode s^2 + 2 w l s + w^2 l = 0 per
    eigenvalue l of M^-1 D. MuJoCo's semi-implicit Euler step h keeps it stable if and only
    if l ((h w)^2 + 4 h w) < 4, i.e. about h w l < 1 for l >> 1; the rule keeps
    h w lambda_max <= 1/2, half that limit (``stiffness`` = lambda_max from
    :func:`stiffest_mode`). The step is then shortened so that the control ``period`` (s)
    is a whole number of steps.
    """
    w = 2 * math.pi * bandwidth
    bound = min(MAX_TIMESTEP_S, STEP_MARGIN / (w * stiffness))
    return period / max(1, math.ceil(period / bound - 1e-9))


@dataclass(frozen=True, eq=False)
class Replay:
    """A trajectory tracked in MuJoCo.

    Attributes
    ----------
    movement
        The movement (as in the trajectory).
    controller, bandwidth_hz
        The controller and its bandwidth.
    t
        Control times (N + 1,), s.
    q_planned, q
        Planned and simulated joint angles (N + 1, n), rad.
    command, applied
        Commanded and applied (clipped) torques (N + 1, n), N*m (the last row repeats the
        one before: no command is applied at the end).
    effort
        Effort limits (n,), N*m (inf: none).
    hand_planned, hand
        Planned (pinocchio) and simulated (MuJoCo) hand positions (N + 1, 3), m.
    joint_names
        The n joint names.
    metrics
        :meth:`summary`'s numbers.
    timestep
        The physics step, s (a whole number of them per control period).
    """

    movement: int
    controller: str
    bandwidth_hz: float
    t: np.ndarray
    q_planned: np.ndarray
    q: np.ndarray
    command: np.ndarray
    applied: np.ndarray
    effort: np.ndarray
    hand_planned: np.ndarray
    hand: np.ndarray
    joint_names: tuple[str, ...]
    metrics: dict[str, Any] = field(default_factory=dict)
    timestep: float = MAX_TIMESTEP_S


def tracking_metrics(
    t: np.ndarray,
    q_ref: np.ndarray,
    q: np.ndarray,
    hand_ref: np.ndarray,
    hand: np.ndarray,
    saturated: np.ndarray,
    names: tuple[str, ...],
) -> dict[str, Any]:
    """The errors over the simulated samples (the first ``len(q)`` control times)."""
    done = len(q)
    error = q - q_ref[:done]
    hand_error = np.linalg.norm(hand - hand_ref[:done], axis=1)
    period = float(t[1] - t[0])
    return {
        "joint_rms_error_rad": float(np.sqrt(np.mean(error**2))),
        "joint_max_error_rad": float(np.max(np.abs(error))),
        "joint_max_error_by_joint_rad": dict(
            zip(names, np.max(np.abs(error), axis=0).tolist(), strict=True)
        ),
        "final_joint_error_rad": float(np.max(np.abs(error[-1]))),
        "hand_rms_error_m": float(np.sqrt(np.mean(hand_error**2))),
        "hand_max_error_m": float(np.max(hand_error)),
        "final_hand_error_m": float(hand_error[-1]),
        "saturation_s": float(np.count_nonzero(saturated[: done - 1]) * period),
        "simulated_s": float(t[done - 1] - t[0]),
    }


def tracking_failure(metrics: dict[str, Any], duration: float, diverged: str | None) -> str | None:
    """Why a replay failed (one line), or None: diverged, or saturated beyond the bound."""
    if diverged is not None:
        return diverged
    if metrics["saturation_s"] > SATURATION_BOUND * duration + 1e-12:
        return (
            f"the motors clipped the command during {metrics['saturation_s']:.3g} s "
            f"(more than {100 * SATURATION_BOUND:g} % of {duration:.4g} s)"
        )
    return None


def not_finite(data: mujoco.MjData, when: float) -> str | None:
    """Why the state at ``when`` s diverged (one line), or None: not finite, or flagged by MuJoCo.

    MuJoCo resets a state whose acceleration blew up and flags it (``mjWARN_BADQACC``).
    """
    mujoco = mujoco_module()
    blown = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
    if blown or not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
        return f"the simulation diverged at t = {when:.4g} s (state not finite)"
    return None


def step_note(failure: str | None, h: float, rule: float) -> str | None:
    """A failure with the physics step ``h`` s when it was longer than the rule's ``rule`` s."""
    if failure is not None and h > rule * (1 + 1e-9):
        failure += f" at a physics step of {h:.3g} s (the time step rule gives {rule:.3g} s)"
    return failure


def replay_step(
    arm: ArmModel, trajectory: Trajectory, bandwidth: float, timestep: float | None
) -> tuple[float, float, float, float]:
    """The checked control period, physics step, the rule's step (s) and lambda_max of a replay.

    Raises InputError for a trajectory of another arm or not at a constant rate, a bandwidth
    outside (0, rate / 4] Hz, a time step not > 0 s (see :func:`replay`).
    """
    from primopt.robot.export import gravity_arm

    if tuple(trajectory.joint_names) != tuple(arm.joint_names):
        raise InputError("trajectory", list(trajectory.joint_names), f"joints {arm.joint_names}")
    t = np.asarray(trajectory.t, dtype=float)
    if len(t) < 2:
        raise InputError("trajectory", len(t), "at least 2 samples")
    period = float(t[1] - t[0])
    if not np.allclose(np.diff(t), period, rtol=1e-6, atol=1e-9):
        raise InputError("trajectory.t", t[:4].tolist(), "times at a constant rate")
    rate = 1.0 / period
    if not (math.isfinite(bandwidth) and 0 < bandwidth <= rate / 4):
        raise InputError("--bandwidth", bandwidth, f"a bandwidth in (0, {rate / 4:g}] Hz")
    if timestep is not None and not (math.isfinite(timestep) and timestep > 0):
        raise InputError("--timestep", timestep, "a physics step > 0 s")
    stiffness = stiffest_mode(gravity_arm(arm), np.asarray(trajectory.q))
    rule = physics_step(period, bandwidth, stiffness)
    if timestep is None:
        h = rule
    else:
        h = period / max(1, math.ceil(period / timestep - 1e-9))
    return period, h, rule, stiffness


def replay(
    arm: ArmModel,
    trajectory: Trajectory,
    *,
    controller: str = "computed-torque",
    bandwidth: float = BANDWIDTH_HZ,
    model: mujoco.MjModel | None = None,
    timestep: float | None = None,
) -> Replay:
    """Track ``trajectory`` with ``controller`` in MuJoCo (see the module docstring).

    Parameters
    ----------
    arm
        The arm the trajectory was made for (its dynamics with gravity are the controller's
        model; built with gravity if it has none).
    trajectory
        Times (N + 1,) at a constant rate, angles, velocities, accelerations (N + 1, n).
    controller
        ``computed-torque`` or ``pd``.
    bandwidth
        Closed-loop bandwidth f, Hz, in (0, rate / 4].
    model
        A model from :func:`mujoco_model` (built here if None; its timestep is replaced).
    timestep
        The largest physics step, s (the control period is split into whole steps of at
        most this); None: the time step rule (:func:`physics_step`).

    Returns
    -------
    Replay
        Errors measured on the state after each control period's last physics step, with
        MuJoCo's kinematics updated to it. ``metrics["ok"]`` is False, with the reason in
        ``metrics["failure"]``, if the simulation diverged (a state that is not finite, or
        a joint farther than ``DIVERGENCE_BOUND_RAD`` from its plan) or the motors clipped
        the command longer than ``SATURATION_BOUND`` of the duration. A simulation that
        diverged stops there: the later rows of ``q`` and ``hand`` are NaN and the metrics
        cover the simulated samples (``simulated_s``).

    Raises
    ------
    InputError
        An unknown controller, a bandwidth or time step out of range, a trajectory of
        another arm.
    SimulatorError
        MuJoCo missing or unable to load the arm.
    """
    import pinocchio as pin

    from primopt.robot.export import gravity_arm

    mujoco = mujoco_module()
    if controller not in CONTROLLERS:
        raise InputError("--controller", controller, f"one of {', '.join(CONTROLLERS)}")
    period, h, rule, stiffness = replay_step(arm, trajectory, bandwidth, timestep)
    gravity = gravity_arm(arm)
    pm, pd_ = gravity.model, gravity.data
    t = np.asarray(trajectory.t, dtype=float)
    q_ref, qd_ref, qdd_ref = trajectory.q, trajectory.qd, trajectory.qdd
    substeps = round(period / h)
    if model is None:
        model = mujoco_model(arm, timestep=h)
    else:
        model.opt.timestep = h
    data = mujoco.MjData(model)
    data.qpos[:] = q_ref[0]
    data.qvel[:] = qd_ref[0]
    mujoco.mj_forward(model, data)
    w = 2 * math.pi * bandwidth
    inertia = np.diag(pin.crba(pm, pd_, q_ref[0])).copy()
    kp, kd = w**2 * inertia, 2 * w * inertia
    effort = np.asarray(arm.model.effortLimit, dtype=float).copy()
    effort[~(effort > 0)] = np.inf
    count, n = len(t), arm.n
    q = np.empty((count, n))
    command = np.zeros((count, n))
    applied = np.zeros((count, n))
    hand = np.empty((count, 3))
    saturated = np.zeros(count, dtype=bool)
    diverged: str | None = None
    done = count  # the samples simulated
    for k in range(count):
        q[k] = data.qpos  # the state at t[k], its kinematics up to date (mj_kinematics)
        hand[k] = hand_position(model, data, arm)
        if k == count - 1:
            break
        if controller == "pd":  # set points interpolated linearly over the period
            x = np.arange(substeps)[:, None] / substeps
            targets = (1 - x) * q_ref[k] + x * q_ref[k + 1]
            speeds = (1 - x) * qd_ref[k] + x * qd_ref[k + 1]
        for i in range(substeps):
            qk, vk = data.qpos, data.qvel
            if controller == "computed-torque":
                if i == 0:  # once per control period, held (zero-order hold)
                    e, de = q_ref[k] - qk, qd_ref[k] - vk
                    acc = qdd_ref[k] + w**2 * e + 2 * w * de
                    tau = pin.rnea(pm, pd_, qk, vk, acc) + gravity.damping * vk
            else:  # the drive's servo loop: every physics step, on the interpolated set point
                tau = kp * (targets[i] - qk) + kd * (speeds[i] - vk)
                tau += pin.computeGeneralizedGravity(pm, pd_, qk)
            if i == 0:
                command[k] = tau
                applied[k] = np.clip(tau, -effort, effort)
            if not saturated[k]:
                saturated[k] = (np.abs(tau) > effort).any()
            data.ctrl[:] = tau
            mujoco.mj_step(model, data)
        diverged = not_finite(data, t[k + 1])
        if diverged is not None:
            done = k + 1
            break
        # mj_step leaves the body poses of the state before the step: update them
        mujoco.mj_kinematics(model, data)
        stray = float(np.max(np.abs(data.qpos - q_ref[k + 1])))
        if stray > DIVERGENCE_BOUND_RAD:  # lost: stop before MuJoCo blows up
            q[k + 1], hand[k + 1] = data.qpos, hand_position(model, data, arm)
            diverged = (
                f"the simulation diverged at t = {t[k + 1]:.4g} s (joint error {stray:.3g} rad "
                f"> {DIVERGENCE_BOUND_RAD:g} rad)"
            )
            done = k + 2
            break
    command[-1], applied[-1] = command[-2], applied[-2]
    hand_ref = arm.hand(q_ref)
    names = tuple(arm.joint_names)
    metrics = tracking_metrics(t, q_ref, q[:done], hand_ref, hand[:done], saturated, names)
    q[done:], hand[done:] = np.nan, np.nan
    failure = step_note(tracking_failure(metrics, float(t[-1] - t[0]), diverged), h, rule)
    metrics.update(
        ok=failure is None,
        failure=failure,
        timestep_s=h,
        stiffest_mode=stiffness,
    )
    return Replay(
        trajectory.movement,
        controller,
        float(bandwidth),
        t,
        np.asarray(q_ref),
        q,
        command,
        applied,
        effort,
        hand_ref,
        hand,
        names,
        metrics,
        h,
    )


def summary(result: Replay, trajectory: Trajectory | None = None) -> dict[str, Any]:
    """The JSON summary of a replay: the metrics, the controller and the trajectory's timing."""
    out: dict[str, Any] = {
        "movement": result.movement,
        "controller": result.controller,
        "bandwidth_hz": result.bandwidth_hz,
        "duration_s": float(result.t[-1] - result.t[0]),
        "rate_hz": 1.0 / float(result.t[1] - result.t[0]),
        **result.metrics,
    }
    if trajectory is not None and trajectory.report:
        out["within_limits"] = trajectory.report.get("within_limits")
        out["violations"] = trajectory.report.get("violations")
    return out


# ------------------------------------------------------------------------------ output
def log_replay(rec: rr.RecordingStream, results: list[Replay], arm: ArmModel | None = None) -> None:
    """Log planned vs simulated replays into ``rec`` under ``/replay/{movement}``.

    Per joint: ``joints/{name}/planned`` and ``/simulated`` (rad), ``effort/{name}/command``,
    ``/applied`` and ``/limit`` (N*m); ``effort_use_pct/joints`` (|applied| / limit per joint,
    %, one series per joint in chain order; none for a joint without a limit) and
    ``effort_use_pct/limit`` (100 %); ``hand_error_mm``; the hand paths ``hand/planned``
    and ``hand/simulated`` (3D line strips), ``hand/now`` (points over time) and
    ``hand/target`` (the planned end). With ``arm``, the arm drawn at the planned angles
    (``arm/planned``, a faded ghost) and at the simulated ones (``arm/simulated``, solid; the
    samples before a divergence). Timeline ``time`` (a duration, s).
    """
    import rerun as rr

    from primopt.viz import style
    from primopt.viz.entities import part
    from primopt.viz.robot import log_arm, log_hand

    simulated_rgb = (230, 85, 13)
    for r in results:
        root = f"{ROOT}/{r.movement}"
        times = [rr.TimeColumn("time", duration=r.t)]

        def series(entity: str, values: np.ndarray, line: Any, times: list[Any] = times) -> None:
            rec.log(entity, line, static=True)
            rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values))

        def line(name: str, rgb: style.Rgb, width: float = style.LINE_WIDTH) -> Any:
            return rr.SeriesLines(names=name, colors=[rgb], widths=width)

        limited = np.isfinite(r.effort) & (r.effort > 0)
        for h, name in enumerate(r.joint_names):
            joint, hue = part(name), style.joint_colour(h)
            light = style.tint(hue)
            series(f"{root}/joints/{joint}/planned", r.q_planned[:, h], line("planned", light, 4))
            series(f"{root}/joints/{joint}/simulated", r.q[:, h], line("simulated", hue))
            effort = f"{root}/effort/{joint}"
            series(f"{effort}/command", r.command[:, h], line(f"{name} command", light))
            series(f"{effort}/applied", r.applied[:, h], line(f"{name} applied", hue))
            if limited[h]:
                limit = np.full(len(r.t), r.effort[h])
                series(f"{effort}/limit", limit, line(f"{name} limit", style.LIMIT))
        use = np.full(r.applied.shape, np.nan)
        use[:, limited] = 100 * np.abs(r.applied[:, limited]) / r.effort[limited]
        names = [f"{h + 1} {name}" for h, name in enumerate(r.joint_names)]
        colours = [style.joint_colour(h) for h in range(len(names))]
        rec.log(
            f"{root}/effort_use_pct/joints",
            rr.SeriesLines(names=names, colors=colours, widths=[style.LINE_WIDTH] * len(names)),
            static=True,
        )
        rec.send_columns(
            f"{root}/effort_use_pct/joints",
            indexes=times,
            columns=rr.Scalars.columns(scalars=use.reshape(-1)).partition(
                np.full(len(r.t), len(names))
            ),
        )
        hundred = np.full(len(r.t), 100.0)
        series(f"{root}/effort_use_pct/limit", hundred, line("limit (100 %)", style.LIMIT))
        error = 1e3 * np.linalg.norm(r.hand - r.hand_planned, axis=1)
        series(f"{root}/hand_error_mm", error, line("hand error (mm)", simulated_rgb))
        rec.log(
            f"{root}/hand/planned",
            rr.LineStrips3D([r.hand_planned], colors=[style.REFERENCE], radii=0.003),
            static=True,
        )
        rec.log(
            f"{root}/hand/simulated",
            rr.LineStrips3D([r.hand], colors=[simulated_rgb], radii=style.PATH_RADIUS_M),
            static=True,
        )
        log_hand(rec, f"{root}/hand/now", r.hand, times, simulated_rgb)
        rec.log(
            f"{root}/hand/target",
            rr.Points3D(
                [r.hand_planned[-1]], colors=[(240, 240, 240)], radii=style.TARGET_RADIUS_M
            ),
            static=True,
        )
        if arm is not None and arm.n == r.q.shape[1]:
            ghost = style.REFERENCE
            log_arm(rec, f"{root}/arm/planned", arm, r.q_planned, times, ghost, faded=True)
            done = np.all(np.isfinite(r.q), axis=1)
            simulated_times = [rr.TimeColumn("time", duration=r.t[done])]
            log_arm(rec, f"{root}/arm/simulated", arm, r.q[done], simulated_times, simulated_rgb)
        lines = [f"# replay of movement {r.movement} ({r.controller}, {r.bandwidth_hz:g} Hz)", ""]
        lines += [f"- **{k}**: {v:.6g}" for k, v in r.metrics.items() if isinstance(v, float)]
        free = [name for name, ok in zip(r.joint_names, limited, strict=True) if not ok]
        if free:
            lines += ["", f"> no effort limit (not in the effort plot): {', '.join(free)}"]
        rec.log(
            f"{root}/info",
            rr.TextDocument("\n".join(lines), media_type="text/markdown"),
            static=True,
        )


def replay_shown(results: list[Replay], arm: ArmModel | None = None) -> Any:
    """The :class:`primopt.viz.layout.Shown` of replays: their movements, joints and camera."""
    from primopt.viz.entities import part
    from primopt.viz.layout import Shown
    from primopt.viz.robot import ground_height, skeleton
    from primopt.viz.show import camera

    points = [np.zeros((1, 3))]
    for r in results:
        points += [r.hand_planned, r.hand[np.all(np.isfinite(r.hand), axis=1)]]
        if arm is not None and arm.n == r.q.shape[1]:
            points.append(skeleton(arm, r.q_planned[[0, len(r.t) // 2, -1]]).reshape(-1, 3))
    cloud = np.vstack(points)
    return Shown(
        kind="replay",
        movements=tuple(r.movement for r in results),
        joints=tuple(part(name) for name in results[0].joint_names),
        ground_z=ground_height(arm.name if arm is not None else None, float(cloud[:, 2].min())),
        eye=camera(cloud),
    )


def save_rerun(
    results: list[Replay], out: str | os.PathLike[str], arm: ArmModel | None = None
) -> Path:
    """Write the replays to the Rerun file ``out`` (``.rrd``) atomically, with their layout.

    ``arm`` (the replayed arm) draws the arm moving; without it the 3D view shows the hand
    paths only.
    """
    import uuid

    import rerun as rr

    from primopt.viz.layout import blueprint
    from primopt.viz.robot import log_scenery
    from primopt.viz.show import APPLICATION_ID, save_recording

    out = Path(out)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))

    def fill() -> None:
        rec.send_recording_name(f"replay {out.stem}")
        log_scenery(rec, arm.name if arm is not None else None)
        log_replay(rec, results, arm)
        shown = replay_shown(results, arm)
        rec.send_blueprint(blueprint(shown), make_active=True, make_default=True)

    return save_recording(rec, out, fill)


def plot_replay(result: Replay, out: str | os.PathLike[str]) -> Path:
    """A PNG of one replay: joint angles planned vs simulated, torques, hand error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from primopt.store import atomic

    r = result
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True, constrained_layout=True)
    colours = plt.cm.tab10(np.arange(len(r.joint_names)) % 10)
    for h, name in enumerate(r.joint_names):
        axes[0].plot(r.t, r.q_planned[:, h], "--", color=colours[h], lw=1.2)
        axes[0].plot(r.t, r.q[:, h], "-", color=colours[h], lw=1.0, label=name)
        axes[1].plot(r.t, r.applied[:, h], "-", color=colours[h], lw=1.0)
        if np.isfinite(r.effort[h]):
            axes[1].axhline(r.effort[h], color=colours[h], lw=0.6, ls=":")
            axes[1].axhline(-r.effort[h], color=colours[h], lw=0.6, ls=":")
    axes[0].set_ylabel("joint angle (rad)\n-- planned, - simulated")
    axes[0].legend(fontsize=7, ncol=3, loc="best")
    low, high = float(r.applied.min()), float(r.applied.max())
    pad = 0.2 * max(high - low, 1e-3)
    axes[1].set_ylim(low - pad, high + pad)
    axes[1].set_ylabel("applied torque (N*m)")
    finite = sorted({float(v) for v in r.effort if np.isfinite(v)}, reverse=True)
    if finite:
        shown = ", ".join(f"+-{v:g}" for v in finite)
        axes[1].text(
            0.01,
            0.97,
            f"effort limits {shown} N*m (dotted when in view)",
            transform=axes[1].transAxes,
            va="top",
            fontsize=8,
        )
    error = 1e3 * np.linalg.norm(r.hand - r.hand_planned, axis=1)
    axes[2].plot(r.t, error, color="black", lw=1.0)
    axes[2].set_ylabel("hand error (mm)")
    axes[2].set_xlabel("time (s)")
    m = r.metrics
    fig.suptitle(
        f"movement {r.movement}, {r.controller}, {r.bandwidth_hz:g} Hz bandwidth: final hand error "
        f"{1e3 * m['final_hand_error_m']:.3g} mm, joint RMS {m['joint_rms_error_rad']:.2g} rad, "
        f"saturated {m['saturation_s']:.3g} s",
        fontsize=9,
    )
    out = Path(out)
    with atomic(out) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return out
