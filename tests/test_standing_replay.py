"""The floating-base replay of a standing robot: TALOS on its feet in MuJoCo.

The independent reference is static equilibrium: a robot standing still is pushed by the
ground at its centre of mass's projection, so the centre of pressure MuJoCo's contact forces
give must be the CoM MuJoCo's bodies give, and their sum the robot's weight.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from clirun import primopt
from test_balance import whole_body

from primopt.balance.check import FullRobot
from primopt.robot.export import Trajectory, gravity_arm, torques
from primopt.robot.standing import (
    SLIP_BOUND_M,
    UPRIGHT_BOUND_RAD,
    replay_standing,
    standing_failure,
    standing_support,
)


@pytest.fixture(scope="module")
def talos():
    return whole_body()


def tiny_reach(arm, amplitude: float, duration: float, hold: float, rate: float = 100.0):
    """A rest-to-rest minimum-jerk move of every joint by ``amplitude`` rad, then ``hold`` s."""
    t = np.arange(round((duration + hold) * rate) + 1) / rate
    s = np.clip(t / duration, 0.0, 1.0)
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    d1 = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    d2 = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    step = np.full(arm.n, amplitude)
    q = arm.rest_posture + shape[:, None] * step
    qd, qdd = d1[:, None] * step, d2[:, None] * step
    tau = torques(gravity_arm(arm), q, qd, qdd)
    return Trajectory(0, t, q, qd, qdd, tau, tuple(arm.joint_names))


@pytest.mark.slow
def test_a_standing_robot_stays_up_and_presses_at_its_com(talos):
    support = standing_support(talos)
    assert support is not None and support.feet == ("leg_left_6_link", "leg_right_6_link")
    result = replay_standing(talos, tiny_reach(talos, 0.02, 1.0, 0.5), support=support)
    m = result.replay.metrics
    assert m["ok"] is True and m["failure"] is None, m
    assert m["upright"] and m["max_base_tilt_rad"] <= UPRIGHT_BOUND_RAD
    assert m["feet_in_place"] and m["max_foot_slip_m"] <= SLIP_BOUND_M
    assert m["zmp_inside"] and m["measured_zmp_margin_m"] > 0.03
    # the last samples stand still: the centre of pressure is the CoM's projection
    np.testing.assert_allclose(result.zmp[-5:], result.com[-5:], atol=3e-4)
    weight = pin.computeTotalMass(FullRobot(talos).model) * 9.81  # pinocchio's masses
    np.testing.assert_allclose(result.foot_force[-1].sum(), weight, rtol=1e-3)
    # against the plan (rigid legs): the legs' servos carry the whole robot's inverse
    # dynamics (feet fixed), so they hardly deflect (without it: the pelvis tilted 2.9 mrad
    # under the weight, the ZMP 1.8 mm off)
    assert m["max_base_tilt_rad"] < 5e-4 and m["zmp_max_error_m"] < 1e-3, m


def test_the_legs_feedforward_is_the_whole_bodys_inverse_dynamics(talos):
    """The legs' torques and the soles' forces make pinocchio's forward dynamics (``aba``,
    free-flyer root) move the chain as planned with the pelvis still."""
    from primopt.robot.standing import contact_forces, leg_feedforward, legs, sole_points

    support, robot = standing_support(talos), FullRobot(talos)
    names, soles = legs(robot, support.feet), sole_points(talos, robot, support)
    move = tiny_reach(talos, 0.15, 0.4, 0.0, rate=10.0)
    k = 1  # a quarter in: moving and accelerating, every sole pressed
    tau_legs = leg_feedforward(robot, talos, soles, names, move)[k]
    model, data = robot.model, robot.data
    index = {n: model.joints[model.getJointId(n)].idx_v for n in (*names, *talos.joint_names)}
    rows, legs_v = [index[n] for n in talos.joint_names], [index[n] for n in names]
    q_full = robot.configuration(move.q[k])
    v, a = np.zeros(model.nv), np.zeros(model.nv)
    v[rows], a[rows] = move.qd[k], move.qdd[k]
    assert np.abs(move.qdd[k]).max() > 1.0
    # the chain's own feed-forward and the locked joints' holding torques are rnea's (no
    # foot hangs from them), the legs' the tested ones, the free flyer unactuated
    tau = np.array(pin.rnea(model, data, q_full, v, a))
    base_wrench = tau[:6].copy()
    tau[:6], tau[legs_v] = 0.0, tau_legs
    external = [pin.Force.Zero() for _ in range(model.njoints)]
    forces = contact_forces(robot, soles, q_full, base_wrench)
    points = [(foot, p) for foot, pts in soles.items() for p in pts]
    pin.framesForwardKinematics(model, data, q_full)
    for (foot, p), (_, force) in zip(points, forces, strict=True):
        frame = model.frames[model.getFrameId(foot)]
        world = data.oMf[model.getFrameId(foot)].act(p)
        at_origin = pin.Force(force, np.cross(world, force))  # world frame, about its origin
        external[frame.parentJoint] += data.oMi[frame.parentJoint].actInv(at_origin)
    assert min(f[2] for _, f in forces) >= 0 and max(f[2] for _, f in forces) > 0
    accel = pin.aba(model, data, q_full, v, tau, external)
    np.testing.assert_allclose(accel, a, atol=1e-8)  # the pelvis still, the legs held


def test_a_replay_fails_naming_what_broke():
    base = {
        "upright": True,
        "feet_in_place": True,
        "zmp_inside": True,
        "max_base_tilt_rad": 0.001,
        "max_foot_slip_m": 0.0001,
        "max_foot_tilt_rad": 0.001,
        "measured_zmp_margin_m": 0.05,
    }
    assert standing_failure(base) is None
    fallen = standing_failure({**base, "upright": False, "max_base_tilt_rad": 0.3})
    assert fallen is not None and "pelvis tilted 0.3 rad" in fallen
    slid = standing_failure({**base, "feet_in_place": False, "max_foot_slip_m": 0.004})
    assert slid is not None and "slip 4 mm" in slid
    out = standing_failure({**base, "zmp_inside": False, "measured_zmp_margin_m": -0.002})
    assert out is not None and "reached the support polygon's edge" in out
    edge = standing_failure({**base, "zmp_inside": False, "measured_zmp_margin_m": 0.0})
    assert edge is not None and "pivots" in edge


def test_only_a_chain_from_the_root_of_a_robot_on_legs_is_standing():
    from test_balance import TALOS

    from primopt.arm import ArmModel, ArmSpec

    assert standing_support(ArmModel.bundled()) is None  # HRP-2's arm: no feet in the model
    arm_only = ArmSpec.resolve(str(TALOS), tip_frame="gripper_right_base_link").load()
    assert standing_support(arm_only) is None  # its base is the torso, not the pelvis


@pytest.mark.e2e
def test_a_floating_base_needs_a_robot_on_legs(hrp2_db):
    run = primopt("replay", hrp2_db, "--movements", "0", "--rate", "100", "--base", "floating")
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert "--base" in run.stderr and "--chain torso+arm" in run.stderr


@pytest.mark.slow
@pytest.mark.e2e
def test_a_reach_answer_of_a_whole_body_chain_is_replayed_standing(talos, tmp_path):
    """A reach answer (its JSON keys) of TALOS's torso+arm: on the floating base, its duration."""
    move = tiny_reach(talos, 0.02, 1.2, 0.0, rate=20 / 1.2)  # 21 samples over 1.2 s
    hand = talos.hand(move.q)
    answer = {
        "status": "ok",
        "q": move.q.tolist(),
        "hand": hand.tolist(),
        "reference": hand.tolist(),
        "duration": 1.2,
        "model": talos.identity(),
    }
    path = tmp_path / "answer.json"
    path.write_text(json.dumps(answer))
    run = primopt("replay", path, "--rate", "100", "--json")
    assert run.returncode == 0, run.stderr
    line = json.loads(run.stdout)
    assert line["floating_base"] is True and line["controller"] == "pd+feedforward"
    assert line["duration_s"] == pytest.approx(1.2)  # the answer's, not the 1 s default
    assert line["ok"] is True and line["zmp_inside"] and line["feet_in_place"], line
    assert line["measured_zmp_margin_m"] > 0.03 and line["zmp_max_error_m"] < 0.01, line
