"""Replaying a standing robot's movements on a floating base: feet on the ground, in MuJoCo.

A whole-body chain (``--chain torso+arm``) is planned with the pelvis fixed to the feet; this
replay lets the robot stand for itself. The URDF in MuJoCo (:func:`floating_model`):

- the root link (the pelvis) on a free joint: nothing holds the robot but its feet;
- the legs' joints (every joint from the root to a foot of the support polygon) held at
  their locked values by stiff position servos (MuJoCo ``position`` actuators of stiffness
  ``LEG_STIFFNESS`` N*m/rad, limited to the URDF's effort) and joint damping that makes the
  whole robot's sway on one such servo critical (:func:`leg_damping`), integrated
  implicitly (``implicitfast``); every other locked joint fixed;
- the soles as spheres of radius ``SOLE_RADIUS_M`` on the support polygon's contact points of
  each foot (:func:`primopt.balance.support.contact_points`: the corners of TALOS's sole
  boxes, G1's contact spheres), touching a ground plane with friction ``FRICTION`` and
  stiffness ``CONTACT_STIFFNESS``, MuJoCo's no-slip pass removing the soft contacts' creep
  (``NOSLIP_ITERATIONS``);
- the whole robot's inverse dynamics with the feet fixed as feed-forward, plus PD. The
  chain's joints are driven by torque motors, ``tau = tau_ff + Kp e + Kd de``: ``tau_ff``
  is pinocchio's ``rnea`` on the whole URDF with the pelvis still (the plan's own
  assumption, :class:`primopt.balance.check.FullRobot`); the gains are the ``pd`` replay's
  (:mod:`primopt.robot.replay`: bandwidth w on the diagonal of the chain's inertia),
  evaluated every physics step on set points interpolated between the control samples.
  The legs' servos add the legs' torques of the same inverse dynamics
  (:func:`leg_feedforward`: the ground's wrench on the soles' contact points,
  :func:`contact_forces`), their set points shifted by it.

The physics step is the ``pd`` replay's rule, shortened so that the stiffest leg servo is
integrated stably (:func:`standing_step`).

The robot is placed standing at the plan's first posture, the soles' plane on the ground
(the ground frame of the support polygon is the world's), and settles for ``SETTLE_S`` s,
its chain held there, before the movement starts. Per control sample, after the period's
last physics step: the pelvis's drift from its settled position and its tilt (the angle of
its planned up axis to the world's), each foot's slip (the horizontal displacement of its
soles' centre from the settled one) and tilt (the angle of its up axis to the settled one),
the feet's contact forces (``mj_contactForce``) and the measured ZMP (the centre of
pressure of those forces on the ground, the formula of :func:`primopt.balance.check.zmp`),
against the planned ZMP (:func:`primopt.balance.check.zmp_path` of the exported time law:
the spline the balance check judges, at the replay's duration).

The replay is ``ok`` only if it is by the fixed-base rules (no divergence, no saturation
beyond the bound) and the robot stayed upright (pelvis tilt <= ``UPRIGHT_BOUND_RAD``), its
feet in place (slip <= ``SLIP_BOUND_M``, tilt <= ``FOOT_TILT_BOUND_RAD``) and the measured
ZMP inside the support polygon (margin >= ``ZMP_INSIDE_M``); otherwise ``failure`` names
the first broken one.

May use: numpy, pinocchio, mujoco (inside the functions, through :mod:`primopt.extras`),
:mod:`primopt.arm`, :mod:`primopt.balance` (support, check), :mod:`primopt.robot.replay`,
:mod:`primopt.robot.export`, :mod:`primopt.store`, :mod:`primopt.errors`; matplotlib for
:func:`plot_standing`, imported inside it.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from primopt.arm import root_link
from primopt.balance.check import FullRobot, zmp, zmp_path
from primopt.balance.support import FLAT_TOL_M, SupportPolygon, contact_points, support_polygon
from primopt.errors import ModelError
from primopt.robot.replay import (
    BANDWIDTH_HZ,
    DIVERGENCE_BOUND_RAD,
    Replay,
    add_motors,
    compile_spec,
    hand_position,
    mass_matrix,
    mujoco_module,
    mujoco_spec,
    not_finite,
    replay_step,
    step_note,
    tracking_failure,
    tracking_metrics,
)

if TYPE_CHECKING:
    import mujoco

    from primopt.arm import ArmModel
    from primopt.robot.export import Trajectory

#: The legs' position servos: stiffness, N*m/rad, and damping, N*m*s/rad.
#: The legs' position servos' stiffness, N*m/rad (their damping: :func:`leg_damping`).
LEG_STIFFNESS = 2.0e4
#: The physics step keeps h * sqrt(LEG_STIFFNESS / I) <= LEG_STEP_MARGIN, I the lightest leg
#: joint's inertia (:func:`standing_step`).
LEG_STEP_MARGIN = 0.35
#: The soles' contact spheres, m, and their friction coefficient with the ground.
SOLE_RADIUS_M = 0.005
FRICTION = 1.0
#: MuJoCo's no-slip iterations: without them the soft contacts creep under a sideways load
#: inside the friction cone (docs/balance.md, "Replayed on a floating base").
NOSLIP_ITERATIONS = 10
#: The contacts' stiffness: MuJoCo's direct ``solref`` (-k, -2 sqrt(k)), k in 1/s^2 (the
#: reference acceleration per metre of penetration), critically damped.
CONTACT_STIFFNESS = 3.0e5
#: Time the robot stands still before the movement, s.
SETTLE_S = 0.5
#: Feet in place: slip at most this, m, tilt at most this, rad.
SLIP_BOUND_M = 1e-3
FOOT_TILT_BOUND_RAD = 0.01
#: Inside: the measured ZMP at least this far inside the support polygon, m. The centre of
#: pressure of contact forces cannot leave the hull of the contact points (the polygon's
#: corners): on its edge it is the robot pivoting about that edge, the far soles unloaded.
ZMP_INSIDE_M = 1e-3
#: Upright: the pelvis's tilt from its planned orientation at most this, rad.
UPRIGHT_BOUND_RAD = 0.02
#: The controller's name in a floating-base replay's summary.
FLOATING_CONTROLLER = "pd+feedforward"
#: The ground geom's name in the model.
GROUND = "ground"


def standing_support(arm: ArmModel) -> SupportPolygon | None:
    """The support polygon if ``arm`` is a chain of a robot standing on legs, else None.

    Standing: the chain starts at the URDF's root link (``--chain torso+arm``) and the
    support polygon's feet hang from it through joints (legs), none of them the root itself.
    """
    if arm.base_frame != root_link(arm.spec.urdf, arm.name):
        return None
    try:
        support = support_polygon(arm)
    except ModelError:
        return None
    if arm.base_frame in support.feet or not legs(FullRobot(arm), support.feet):
        return None
    return support


def legs(robot: FullRobot, feet: tuple[str, ...]) -> tuple[str, ...]:
    """The joints from the root to the ``feet`` links, root first, foot by foot."""
    model = robot.model
    out: list[str] = []
    for foot in feet:
        joint = model.frames[model.getFrameId(foot)].parentJoint
        chain = []
        while joint > 1:  # joint 1: the free flyer
            chain.append(str(model.names[joint]))
            joint = model.parents[joint]
        out += [name for name in reversed(chain) if name not in out]
    return tuple(out)


def sole_points(arm: ArmModel, robot: FullRobot, support: SupportPolygon) -> dict[str, np.ndarray]:
    """Foot link -> its points on the ground (P, 3) m in the link's frame (the locked posture)."""
    up = support.axes[:, 2]
    q_full = robot.configuration(arm.rest_posture)
    base = robot.base_placement(q_full)
    lowest = float(support.origin @ up)
    out = {}
    for foot, points in contact_points(arm).items():
        if foot not in support.feet:
            continue
        on = points[points @ up <= lowest + FLAT_TOL_M]
        link = robot.data.oMf[robot.model.getFrameId(foot)]  # after base_placement's FK
        in_root = on @ np.array(base.rotation).T + np.array(base.translation)
        out[foot] = (in_root - np.array(link.translation)) @ np.array(link.rotation)
    return out


@dataclass(frozen=True, eq=False)
class StandingModel:
    """The floating-base MuJoCo model of a standing robot and what its replay reads.

    Attributes
    ----------
    model
        The MuJoCo model (:func:`floating_model`).
    root
        The root link (the pelvis): the free joint's body.
    legs
        The legs' joints held by servos, their locked values (rad).
    soles
        Foot link -> the ids of its contact spheres.
    """

    model: mujoco.MjModel
    root: str
    legs: dict[str, float]
    soles: dict[str, list[int]]


def leg_damping(robot: FullRobot, support: SupportPolygon, q: np.ndarray) -> float:
    """The legs' joint damping, N*m*s/rad: the whole robot swaying on one leg servo, critical.

    The robot's mass m (kg) at its CoM height l (m) above the ground at posture ``q`` (n,)
    rad, rotating about the feet on a joint of stiffness ``LEG_STIFFNESS`` k: 2 sqrt(k m l^2).
    """
    mass = float(pin.computeTotalMass(robot.model))
    height = float(support.ground(robot.centre_of_mass(q))[2])
    return 2.0 * math.sqrt(LEG_STIFFNESS * mass) * height


def standing_step(
    model: mujoco.MjModel, data: mujoco.MjData, legs: list[int], step: float
) -> float:
    """The physics step, s: at most ``step``, and h sqrt(k / I) <= ``LEG_STEP_MARGIN``.

    I (kg*m^2): the smallest diagonal entry of MuJoCo's mass matrix at the dofs ``legs`` at
    ``data``'s state (the lightest leg joint: a foot's roll), k = ``LEG_STIFFNESS``. The leg
    servos' stiffness is integrated explicitly (their damping implicitly): a mode of
    frequency sqrt(k / I) needs h sqrt(k / I) < 2 to be stable, and the margin is the one
    under which a still robot's centre of pressure stays still (docs/balance.md).
    """
    lightest = float(np.min(np.diag(mass_matrix(model, data))[legs]))
    return min(step, LEG_STEP_MARGIN / math.sqrt(LEG_STIFFNESS / lightest))


def standing_placement(robot: FullRobot, support: SupportPolygon, q0: np.ndarray) -> pin.SE3:
    """The root's pose in the world that puts the support polygon's ground frame on the world's.

    ``q0`` (n,) rad: the arm's posture (the base frame's pose in the root's depends on it only
    when the chain does not start at the root).
    """
    base = robot.base_placement(robot.configuration(q0))
    ground = base * pin.SE3(support.axes, support.origin)  # the ground frame in the root's
    return ground.inverse()


def floating_model(
    arm: ArmModel, support: SupportPolygon | None = None, timestep: float = 1e-3
) -> StandingModel:
    """The standing robot on a free root, legs on servos, soles on the ground (module doc)."""
    mujoco = mujoco_module()
    support = support_polygon(arm) if support is None else support
    robot = FullRobot(arm)
    leg_names = legs(robot, support.feet)
    on_chain = set(leg_names) & set(arm.joint_names)
    if on_chain:
        raise ModelError(f"{arm.name}: the joints {sorted(on_chain)} move the arm and a foot")
    spec = mujoco_spec(arm, kept=frozenset(leg_names), floating=True)
    root = root_link(arm.spec.urdf, arm.name)
    spec.body(root).add_freejoint(name="root")
    add_motors(spec, arm)
    joints = {j.name: j for j in spec.joints}
    locked = {name: float(arm.locked.get(name, 0.0)) for name in leg_names}
    leg_d = leg_damping(robot, support, arm.rest_posture)
    for name in leg_names:
        joints[name].armature = 0.0
        damping: float | list[float] = leg_d
        if np.ndim(joints[name].damping):  # mujoco >= 4: polynomial coefficients
            damping = [damping] + [0.0] * (np.size(joints[name].damping) - 1)
        joints[name].damping = damping
        servo = spec.add_actuator(name=name, target=name)
        servo.trntype = mujoco.mjtTrn.mjTRN_JOINT
        servo.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        servo.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        servo.gainprm[0] = LEG_STIFFNESS
        servo.biasprm[:3] = [0.0, -LEG_STIFFNESS, 0.0]
        joint = robot.model.joints[robot.model.getJointId(name)]
        limit = float(robot.model.effortLimit[joint.idx_v])
        if limit > 0:
            servo.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            servo.forcerange = [-limit, limit]
    pose = standing_placement(robot, support, arm.rest_posture)
    soles: dict[str, list[str]] = {}
    for foot, points in sole_points(arm, robot, support).items():
        body = spec.body(foot)
        up_local = np.array(robot.data.oMf[robot.model.getFrameId(foot)].rotation).T
        up_local = up_local @ (np.array(pose.rotation).T @ np.array([0.0, 0.0, 1.0]))
        for i, p in enumerate(points):
            geom = body.add_geom(name=f"{foot}_sole_{i}")
            geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
            geom.size = [SOLE_RADIUS_M, 0, 0]
            geom.pos = p + SOLE_RADIUS_M * up_local
            geom.friction = [FRICTION, 0.005, 0.0001]
            geom.solref = [-CONTACT_STIFFNESS, -2.0 * math.sqrt(CONTACT_STIFFNESS)]
            soles.setdefault(foot, []).append(geom.name)
    ground = spec.worldbody.add_geom(name=GROUND)
    ground.type = mujoco.mjtGeom.mjGEOM_PLANE
    ground.size = [0, 0, 1]
    ground.friction = [FRICTION, 0.005, 0.0001]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.noslip_iterations = NOSLIP_ITERATIONS
    model = compile_spec(spec, arm, timestep)
    ids = {foot: [model.geom(g).id for g in names] for foot, names in soles.items()}
    return StandingModel(model, root, locked, ids)


@dataclass(frozen=True, eq=False)
class StandingReplay:
    """A floating-base replay: the tracking (a :class:`Replay`) and what the feet felt.

    Attributes
    ----------
    replay
        The chain's tracking; its ``metrics`` include :func:`standing_metrics`' keys.
    zmp_planned, zmp
        The planned and the measured ZMP (N + 1, 2), m, in the ground frame (the world's).
    support
        The support polygon (its ground frame the world's at the start).
    foot_slip, foot_tilt
        Each foot's slip (N + 1, F), m, and tilt (N + 1, F), rad, from the settled state.
    foot_force
        Each foot's normal force (N + 1, F), N.
    feet
        The F foot links.
    base_drift, base_tilt
        The pelvis's displacement from its settled position (N + 1,), m, and its tilt (N + 1,)
        rad.
    com
        The simulated robot's centre of mass projected on the ground (N + 1, 2), m (MuJoCo's).
    """

    replay: Replay
    zmp_planned: np.ndarray
    zmp: np.ndarray
    support: SupportPolygon
    foot_slip: np.ndarray
    foot_tilt: np.ndarray
    foot_force: np.ndarray
    feet: tuple[str, ...]
    base_drift: np.ndarray
    base_tilt: np.ndarray
    com: np.ndarray


def feedforward(robot: FullRobot, arm: ArmModel, trajectory: Trajectory) -> np.ndarray:
    """The plan's inverse dynamics (N + 1, n) N*m: the whole robot's, the pelvis still.

    pinocchio's ``rnea`` on the whole URDF (the chain's rows), plus the joints' damping.
    """
    rows = _velocity_rows(robot, arm.joint_names)
    taus = [tau[rows] for _, tau in whole_body_torques(robot, arm, trajectory)]
    return np.array(taus) + np.asarray(trajectory.qd) * arm.damping


def _velocity_rows(robot: FullRobot, names: tuple[str, ...] | list[str]) -> list[int]:
    """The rows of the joints ``names`` in the whole robot's velocity vector."""
    return [robot.model.joints[robot.model.getJointId(name)].idx_v for name in names]


def whole_body_torques(
    robot: FullRobot, arm: ArmModel, trajectory: Trajectory
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Per sample, the whole robot's configuration and its ``rnea`` (nv,), the pelvis still.

    The chain's joints move as ``trajectory`` says; every other joint is still.
    """
    rows = _velocity_rows(robot, arm.joint_names)
    v, a = np.zeros(robot.model.nv), np.zeros(robot.model.nv)
    for q, qd, qdd in zip(trajectory.q, trajectory.qd, trajectory.qdd, strict=True):
        v[rows], a[rows] = qd, qdd
        q_full = robot.configuration(q)
        yield q_full, np.array(pin.rnea(robot.model, robot.data, q_full, v, a))


def contact_forces(
    robot: FullRobot, soles: dict[str, np.ndarray], q_full: np.ndarray, base_wrench: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ground's forces on the sole points that make ``base_wrench``: (J_p, f_p) per point.

    ``soles`` foot link -> its points on the ground (P, 3) m in the link's frame
    (:func:`sole_points`); ``base_wrench`` (6,) the free flyer's generalised force of
    ``rnea`` at ``q_full`` (the pelvis still, its frame the world's). The forces f_p (3,) N,
    world axes, are the smallest (least squares) with ``sum_p J_p,base' f_p`` that wrench:
    the distribution of equal stiff springs under a rigid robot (the soles' contacts); a
    point that would pull (a negative normal force, the ground's normal the world's z)
    lifts off, and the others carry the wrench without it (one at a time, the most
    pulling first). J_p (3, nv) is the point's translation Jacobian (world axes).
    """
    model, data = robot.model, robot.data
    pin.computeJointJacobians(model, data, q_full)
    pin.updateFramePlacements(model, data)
    jacobians = []
    for foot, points in soles.items():
        frame = model.getFrameId(foot)
        placement = data.oMf[frame]
        jac = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        for p in points:
            arm_ = np.asarray(placement.rotation) @ p  # the point from the frame's origin
            jacobians.append(jac[:3] - pin.skew(arm_) @ jac[3:])
    on = np.ones(len(jacobians), dtype=bool)
    forces = np.zeros((len(jacobians), 3))
    while True:  # a point the least squares would pull on lifts off: solve without it
        stacked = np.vstack([jacobians[i][:, :6] for i in np.flatnonzero(on)])  # (3 P', 6)
        forces[on] = np.linalg.lstsq(stacked.T, base_wrench, rcond=None)[0].reshape(-1, 3)
        pulled = on & (forces[:, 2] < 0)
        if not pulled.any() or on.sum() <= 3:
            break
        lowest = np.flatnonzero(pulled)[np.argmin(forces[pulled, 2])]
        on[lowest], forces[lowest] = False, 0.0
    return list(zip(jacobians, forces, strict=True))


def leg_feedforward(
    robot: FullRobot,
    arm: ArmModel,
    soles: dict[str, np.ndarray],
    leg_names: tuple[str, ...],
    trajectory: Trajectory,
) -> np.ndarray:
    """The legs' torques (N + 1, L) N*m of the whole robot's inverse dynamics, feet fixed.

    The floating base's equations with the pelvis still, ``M a + h = S' tau + sum_p J_p' f_p``:
    ``rnea`` on the whole URDF gives M a + h; its free-flyer rows are met by the ground's
    forces on the sole points (:func:`contact_forces`), and the legs' joints ``leg_names``
    carry the rest, ``tau_legs = (M a + h)_legs - sum_p J_p,legs' f_p``. (The chain's rows
    need no contact term: no foot hangs from them; they are :func:`feedforward`'s.)
    """
    legs_v = _velocity_rows(robot, leg_names)
    out = []
    for q_full, tau in whole_body_torques(robot, arm, trajectory):
        for jac, force in contact_forces(robot, soles, q_full, tau[:6]):
            tau -= jac.T @ force
        out.append(tau[legs_v])
    return np.array(out)


def ground_reaction(
    model: mujoco.MjModel, data: mujoco.MjData, soles: dict[str, list[int]]
) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """The ground's force (3,) N and moment (3,) N*m about the world origin on the soles.

    From MuJoCo's contacts between the ground and the sole spheres (``mj_contactForce``, in
    the world frame); and each foot's normal (z) force, N.
    """
    mujoco = mujoco_module()
    ground = model.geom(GROUND).id
    owner = {g: foot for foot, ids in soles.items() for g in ids}
    force, moment = np.zeros(3), np.zeros(3)
    normal = dict.fromkeys(soles, 0.0)
    local = np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        pair = (int(contact.geom1), int(contact.geom2))
        if ground not in pair:
            continue
        other = pair[1] if pair[0] == ground else pair[0]
        if other not in owner:
            continue
        mujoco.mj_contactForce(model, data, i, local)
        world = contact.frame.reshape(3, 3).T @ local[:3]  # on geom2, from geom1
        if other == pair[0]:
            world = -world
        force += world
        moment += np.cross(contact.pos, world)
        normal[owner[other]] += float(world[2])
    return force, moment, normal


def _tilt(up: np.ndarray, reference: np.ndarray) -> float:
    """The angle between unit vectors ``up`` and ``reference`` (3,), rad."""
    return float(math.atan2(np.linalg.norm(np.cross(up, reference)), float(up @ reference)))


def replay_standing(
    arm: ArmModel,
    trajectory: Trajectory,
    *,
    bandwidth: float = BANDWIDTH_HZ,
    timestep: float | None = None,
    standing: StandingModel | None = None,
    support: SupportPolygon | None = None,
) -> StandingReplay:
    """Track ``trajectory`` on a floating base, the feet on the ground (the module docstring).

    Parameters
    ----------
    arm
        The arm (a chain of a standing robot: its support polygon from its feet).
    trajectory
        Times at a constant rate, angles, velocities, accelerations (N + 1, n).
    bandwidth
        The PD's bandwidth, Hz, in (0, rate / 4].
    timestep
        The largest physics step, s; None: the time step rule
        (:func:`primopt.robot.replay.physics_step`).
    standing
        A model from :func:`floating_model` (built here if None; its timestep is replaced).
    support
        The support polygon (:func:`primopt.balance.support.support_polygon` if None).

    Raises
    ------
    InputError
        As :func:`primopt.robot.replay.replay`.
    ModelError
        A robot without feet (no support polygon).
    """
    from primopt.robot.export import gravity_arm

    mujoco = mujoco_module()
    period, h, rule, stiffness = replay_step(arm, trajectory, bandwidth, timestep)
    support = support_polygon(arm) if support is None else support
    robot = FullRobot(arm)
    if standing is None:
        standing = floating_model(arm, support, h)
    model = standing.model
    t = np.asarray(trajectory.t, dtype=float)
    q_ref, qd_ref = np.asarray(trajectory.q), np.asarray(trajectory.qd)
    tau_ff = feedforward(robot, arm, trajectory)
    leg_names = tuple(standing.legs)
    soles = sole_points(arm, robot, support)
    leg_ff = leg_feedforward(robot, arm, soles, leg_names, trajectory)
    hold = np.array(list(standing.legs.values()))
    leg_effort = np.array(
        [
            robot.model.effortLimit[robot.model.joints[robot.model.getJointId(j)].idx_v]
            for j in leg_names
        ]
    )
    leg_effort[~(leg_effort > 0)] = np.inf
    world = dataclasses.replace(support, origin=np.zeros(3), axes=np.eye(3))
    gravity = gravity_arm(arm)
    w = 2 * math.pi * bandwidth
    inertia = np.diag(pin.crba(gravity.model, gravity.data, q_ref[0])).copy()
    kp, kd = w**2 * inertia, 2 * w * inertia
    effort = np.asarray(arm.model.effortLimit, dtype=float).copy()
    effort[~(effort > 0)] = np.inf
    qa = np.array([model.joint(name).qposadr[0] for name in arm.joint_names])
    va = np.array([model.joint(name).dofadr[0] for name in arm.joint_names])
    motors = np.array([model.actuator(name).id for name in arm.joint_names])
    servos = np.array([model.actuator(name).id for name in standing.legs])
    root_body = model.body(standing.root).id
    feet = tuple(standing.soles)
    data = mujoco.MjData(model)
    pose = standing_placement(robot, support, q_ref[0])
    rotation, position = np.array(pose.rotation), np.array(pose.translation)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.reshape(-1))
    data.qpos[:3], data.qpos[3:7] = position, quat
    for name, value in standing.legs.items():
        data.qpos[model.joint(name).qposadr[0]] = value
    data.qpos[qa] = q_ref[0]
    data.ctrl[servos] = hold + leg_ff[0] / LEG_STIFFNESS
    up_pelvis = rotation.T @ np.array([0.0, 0.0, 1.0])  # the planned up, in the pelvis
    mujoco.mj_forward(model, data)
    legs_v = [int(model.joint(name).dofadr[0]) for name in standing.legs]
    h = period / max(1, math.ceil(period / standing_step(model, data, legs_v, h) - 1e-9))
    model.opt.timestep = h
    substeps = round(period / h)

    legs_q = np.array([model.joint(name).qposadr[0] for name in leg_names])

    def step(target: np.ndarray, speed: np.ndarray, ff: np.ndarray, leg: np.ndarray) -> bool:
        """One physics step; whether a motor or a leg servo clipped its command."""
        tau = ff + kp * (target - data.qpos[qa]) + kd * (speed - data.qvel[va])
        data.ctrl[motors] = tau
        # the legs' servos hold their posture plus the inverse dynamics' torque (the set
        # point shifted by it: k (hold + leg / k - q) = leg + k (hold - q), clipped)
        data.ctrl[servos] = hold + leg / LEG_STIFFNESS
        servo = LEG_STIFFNESS * (data.ctrl[servos] - data.qpos[legs_q])
        mujoco.mj_step(model, data)
        return bool((np.abs(tau) > effort).any() or (np.abs(servo) > leg_effort).any())

    settle = max(1, math.ceil(SETTLE_S / h - 1e-9))
    for _ in range(settle):
        step(q_ref[0], np.zeros(arm.n), tau_ff[0], leg_ff[0])
    mujoco.mj_forward(model, data)
    sole_centre = {f: data.geom_xpos[standing.soles[f]].mean(axis=0).copy() for f in feet}
    foot_ups = {f: data.xmat[model.body(f).id].reshape(3, 3).T[:, 2].copy() for f in feet}
    base_start = data.xpos[root_body].copy()

    count, n, nf = len(t), arm.n, len(feet)
    q, hand = np.full((count, n), np.nan), np.full((count, 3), np.nan)
    command, applied = np.zeros((count, n)), np.zeros((count, n))
    saturated = np.zeros(count, dtype=bool)
    measured = np.full((count, 2), np.nan)
    slip, tilt, normal = (np.full((count, nf), np.nan) for _ in range(3))
    drift, lean = np.full(count, np.nan), np.full(count, np.nan)
    com = np.full((count, 2), np.nan)
    diverged: str | None = None
    done = count
    for k in range(count):
        mujoco.mj_forward(model, data)  # the contact forces of the state at t[k]
        q[k], hand[k] = data.qpos[qa], hand_position(model, data, arm)
        force, moment, per_foot = ground_reaction(model, data, standing.soles)
        if force[2] > 0:
            measured[k] = zmp(world, force, moment)
        for j, f in enumerate(feet):
            offset = data.geom_xpos[standing.soles[f]].mean(axis=0) - sole_centre[f]
            slip[k, j] = float(np.linalg.norm(offset[:2]))
            up = data.xmat[model.body(f).id].reshape(3, 3) @ foot_ups[f]
            tilt[k, j] = _tilt(up, np.array([0.0, 0.0, 1.0]))
            normal[k, j] = per_foot[f]
        drift[k] = float(np.linalg.norm(data.xpos[root_body] - base_start))
        up = data.xmat[root_body].reshape(3, 3) @ up_pelvis
        lean[k] = _tilt(up, np.array([0.0, 0.0, 1.0]))
        com[k] = data.subtree_com[root_body][:2]
        if k == count - 1:
            break
        x = np.arange(substeps)[:, None] / substeps
        targets = (1 - x) * q_ref[k] + x * q_ref[k + 1]
        speeds = (1 - x) * qd_ref[k] + x * qd_ref[k + 1]
        ffs = (1 - x) * tau_ff[k] + x * tau_ff[k + 1]
        legs_ff = (1 - x) * leg_ff[k] + x * leg_ff[k + 1]
        for i in range(substeps):
            saturated[k] |= step(targets[i], speeds[i], ffs[i], legs_ff[i])
            if i == 0:
                command[k] = data.ctrl[motors]
                applied[k] = np.clip(command[k], -effort, effort)
        diverged = not_finite(data, t[k + 1])
        if diverged is not None:
            done = k + 1
            break
        stray = float(np.max(np.abs(data.qpos[qa] - q_ref[k + 1])))
        if stray > DIVERGENCE_BOUND_RAD or lean[k] > math.pi / 4:
            diverged = (
                f"the simulation diverged at t = {t[k + 1]:.4g} s (joint error {stray:.3g} rad, "
                f"pelvis tilt {lean[k]:.3g} rad)"
            )
            done = k + 1
            break
    command[-1], applied[-1] = command[-2], applied[-2]
    hand_ref = arm.hand(q_ref)
    names = tuple(arm.joint_names)
    metrics = tracking_metrics(t, q_ref, q[:done], hand_ref, hand[:done], saturated, names)
    planned = zmp_path(robot, support, trajectory.q, trajectory.qd, trajectory.qdd)
    metrics.update(
        standing_metrics(
            world,
            planned[:done],
            measured[:done],
            slip[:done],
            tilt[:done],
            drift[:done],
            lean[:done],
            normal[:done],
            feet,
        )
    )
    failure = tracking_failure(metrics, float(t[-1] - t[0]), diverged) or standing_failure(metrics)
    failure = step_note(failure, h, rule)
    metrics.update(
        ok=failure is None,
        failure=failure,
        timestep_s=h,
        stiffest_mode=stiffness,
        floating_base=True,
        settle_s=settle * h,
    )
    result = Replay(
        trajectory.movement,
        FLOATING_CONTROLLER,
        float(bandwidth),
        t,
        q_ref,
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
    return StandingReplay(
        result, planned, measured, support, slip, tilt, normal, feet, drift, lean, com
    )


def standing_metrics(
    world: SupportPolygon,
    planned: np.ndarray,
    measured: np.ndarray,
    slip: np.ndarray,
    tilt: np.ndarray,
    drift: np.ndarray,
    lean: np.ndarray,
    normal: np.ndarray,
    feet: tuple[str, ...],
) -> dict[str, Any]:
    """The JSON keys of a floating-base replay over its simulated samples (m, rad, N)."""
    finite = np.all(np.isfinite(measured), axis=1)
    margin = world.margin(measured[finite]) if finite.any() else np.array([-np.inf])
    gap = np.linalg.norm(measured[finite] - planned[finite], axis=1)
    return {
        "zmp_max_error_m": float(gap.max()) if gap.size else math.inf,
        "zmp_rms_error_m": float(np.sqrt(np.mean(gap**2))) if gap.size else math.inf,
        "measured_zmp_margin_m": float(margin.min()) if finite.all() else -math.inf,
        "planned_zmp_margin_m": float(world.margin(planned).min()),
        "max_foot_slip_m": float(np.max(slip)),
        "max_foot_tilt_rad": float(np.max(tilt)),
        "max_base_drift_m": float(np.max(drift)),
        "max_base_tilt_rad": float(np.max(lean)),
        "min_foot_force_n": dict(zip(feet, np.min(normal, axis=0).tolist(), strict=True)),
        "upright": bool(np.max(lean) <= UPRIGHT_BOUND_RAD),
        "feet_in_place": bool(np.max(slip) <= SLIP_BOUND_M and np.max(tilt) <= FOOT_TILT_BOUND_RAD),
        "zmp_inside": bool(finite.all() and margin.min() >= ZMP_INSIDE_M),
    }


def standing_failure(metrics: dict[str, Any]) -> str | None:
    """Why a floating-base replay failed: not upright, feet moved, ZMP outside; or None."""
    if not metrics["upright"]:
        return (
            f"the pelvis tilted {metrics['max_base_tilt_rad']:.3g} rad "
            f"(upright: at most {UPRIGHT_BOUND_RAD:g} rad)"
        )
    if not metrics["feet_in_place"]:
        return (
            f"a foot moved: slip {1e3 * metrics['max_foot_slip_m']:.3g} mm, tilt "
            f"{metrics['max_foot_tilt_rad']:.3g} rad (in place: at most "
            f"{1e3 * SLIP_BOUND_M:g} mm, {FOOT_TILT_BOUND_RAD:g} rad)"
        )
    if not metrics["zmp_inside"]:
        return (
            f"the measured ZMP reached the support polygon's edge (margin "
            f"{1e3 * metrics['measured_zmp_margin_m']:.3g} mm < {1e3 * ZMP_INSIDE_M:g} mm: "
            "the robot pivots on it)"
        )
    return None


def plot_standing(result: StandingReplay, out: str | os.PathLike[str]) -> Path:
    """A PNG of a floating-base replay: the ZMP in the support polygon, the feet, the pelvis.

    Left: the planned and the measured ZMP in the support polygon; right, over time: each
    foot's slip and tilt, the pelvis's tilt and |ZMP measured - planned|.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from primopt.store import atomic

    r, m = result, result.replay.metrics
    t = r.replay.t
    fig = plt.figure(figsize=(10, 6.5), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, width_ratios=(1.1, 1))
    top = fig.add_subplot(grid[:, 0])
    polygon = np.vstack([r.support.vertices, r.support.vertices[:1]])
    top.plot(polygon[:, 0], polygon[:, 1], "k-", lw=1.0, label="support polygon")
    top.plot(
        r.zmp_planned[:, 0],
        r.zmp_planned[:, 1],
        "--",
        color="tab:blue",
        lw=1.5,
        label="planned ZMP",
    )
    top.plot(r.zmp[:, 0], r.zmp[:, 1], "-", color="tab:orange", lw=1.0, label="measured ZMP")
    top.plot(*r.zmp_planned[0], "o", color="tab:blue", ms=4)
    top.plot(*r.zmp[0], "o", color="tab:orange", ms=4)
    top.set_aspect("equal")
    top.set_xlabel("x (m, ground frame)")
    top.set_ylabel("y (m)")
    top.legend(fontsize=8, loc="upper right")
    axes = [fig.add_subplot(grid[i, 1]) for i in range(3)]
    for j, foot in enumerate(r.feet):
        axes[0].plot(t, 1e3 * r.foot_slip[:, j], lw=1.0, label=foot)
        axes[1].plot(t, 1e3 * r.foot_tilt[:, j], lw=1.0, label=foot)
    axes[0].axhline(1e3 * SLIP_BOUND_M, color="red", lw=0.8, ls=":", label="bound")
    axes[0].set_ylabel("foot slip (mm)")
    axes[0].legend(fontsize=7)
    axes[1].axhline(1e3 * FOOT_TILT_BOUND_RAD, color="red", lw=0.8, ls=":")
    axes[1].set_ylabel("foot tilt (mrad)")
    axes[2].plot(t, 1e3 * r.base_tilt, color="black", lw=1.0, label="pelvis tilt")
    axes[2].plot(
        t,
        1e3 * np.linalg.norm(r.zmp - r.zmp_planned, axis=1),
        color="tab:orange",
        lw=1.0,
        label="|ZMP measured - planned| (mm)",
    )
    axes[2].set_ylabel("mrad / mm")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(fontsize=7)
    fig.suptitle(
        f"movement {r.replay.movement} on a floating base: ZMP error max "
        f"{1e3 * m['zmp_max_error_m']:.3g} mm, measured ZMP margin "
        f"{1e3 * m['measured_zmp_margin_m']:.3g} mm, slip {1e3 * m['max_foot_slip_m']:.2g} mm, "
        f"pelvis tilt {m['max_base_tilt_rad']:.2g} rad: {'ok' if m['ok'] else 'FAILED'}",
        fontsize=9,
    )
    out = Path(out)
    with atomic(out) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return out
