"""Balance of a standing humanoid: the whole-body chain, the CoM rows, the support polygon.

Every number is checked against an independent reference: pinocchio's ``centerOfMass`` and
``rnea`` on the full URDF (free-flyer root), finite differences, the sole boxes of the URDF.
The reaches on a whole-body database are in test_balance_reach.py.
"""

from __future__ import annotations

import importlib.metadata
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from clirun import primopt
from fullbody import reference_com

from primopt.arm import ArmSpec
from primopt.balance.check import (
    FullRobot,
    balance_report,
    executed_path,
    zmp,
    zmp_path,
)
from primopt.balance.rows import BalanceRows
from primopt.balance.standing import StandingBalance
from primopt.balance.support import DEFAULT_MARGIN_M, support_polygon
from primopt.cli.options import DEFAULT_BALANCE_MARGIN_M
from primopt.errors import InputError
from primopt.ik import solve_ik
from primopt.jointpath import JointPath
from primopt.movement import Task
from primopt.synthesis.ocp import end_posture

ROBOTS = Path(
    importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots"
    )
)
TALOS = ROBOTS / "talos_data/robots/talos_full_v2.urdf"
TALOS_BOX = ROBOTS / "talos_data/robots/talos_full_v2_box.urdf"
G1 = ROBOTS / "g1_description/urdf/g1_29dof_rev_1_0.urdf"
TORSO_AND_ARM = ["torso_1_joint", "torso_2_joint"] + [f"arm_right_{i}_joint" for i in range(1, 8)]


def whole_body(urdf: Path = TALOS, tip: str = "gripper_right_base_link", **kw):
    return ArmSpec.resolve(str(urdf), tip_frame=tip, chain="torso+arm", **kw).load()


@pytest.fixture(scope="module")
def talos():
    return whole_body()


def test_the_torso_and_arm_chain_starts_at_the_pelvis(talos):
    assert talos.joint_names == TORSO_AND_ARM and talos.base_frame == "base_link"
    assert any(name.startswith("leg_") for name in talos.locked)
    with pytest.raises(InputError, match="--base-frame"):
        ArmSpec.resolve(
            str(TALOS),
            tip_frame="gripper_right_base_link",
            chain="torso+arm",
            base_frame="torso_2_link",
        )
    with pytest.raises(InputError, match="--chain"):
        ArmSpec.resolve(str(TALOS), tip_frame="gripper_right_base_link", chain="legs")


@pytest.mark.parametrize(
    "urdf, tip, bent",
    [
        (TALOS, "gripper_right_base_link", {}),
        (TALOS, "gripper_right_base_link", {"leg_left_4_joint": 0.6, "head_1_joint": 0.5}),
        (G1, "right_wrist_yaw_link", {}),
    ],
    ids=["talos", "talos-bent-knee", "g1"],
)
def test_the_com_expression_is_the_full_models(urdf, tip, bent):
    arm = whole_body(urdf, tip, locked=tuple(bent.items()))
    rows = BalanceRows(arm, support_polygon(arm))
    robot = FullRobot(arm)
    rng = np.random.default_rng(7)
    for q in rng.uniform(arm.lower, arm.upper, (5, arm.n)):
        reference = reference_com(urdf, arm, q)
        np.testing.assert_allclose(np.array(rows.centre_of_mass(q)).ravel(), reference, atol=1e-12)
        np.testing.assert_allclose(robot.centre_of_mass(q), reference, atol=1e-12)


def test_the_com_of_an_arm_only_chain_is_the_whole_robots_too():
    arm = ArmSpec.resolve(str(TALOS), tip_frame="gripper_right_base_link").load()
    assert arm.base_frame == "torso_2_link"  # the base moved away from the URDF's root
    rows = BalanceRows(arm, support_polygon(arm))
    q = np.random.default_rng(2).uniform(arm.lower, arm.upper)
    reference = reference_com(TALOS, arm, q)
    np.testing.assert_allclose(np.array(rows.centre_of_mass(q)).ravel(), reference, atol=1e-12)


@pytest.mark.parametrize(
    "urdf, tip, chain, bent",
    [
        (TALOS, "gripper_right_base_link", "torso+arm", {}),
        (TALOS, "gripper_right_base_link", "torso+arm", {"leg_left_4_joint": 0.6}),
        (TALOS, "gripper_right_base_link", "arm", {"torso_2_joint": 0.3}),
        (G1, "right_wrist_yaw_link", "torso+arm", {}),
    ],
    ids=["talos", "talos-bent-knee", "talos-arm-leaning-torso", "g1"],
)
def test_the_zmp_expression_is_the_full_models(urdf, tip, chain, bent):
    """The CasADi multibody ZMP against pinocchio's rnea on the full model (check.py)."""
    arm = ArmSpec.resolve(str(urdf), tip_frame=tip, chain=chain, locked=tuple(bent.items())).load()
    support = support_polygon(arm)
    rows, robot = BalanceRows(arm, support), FullRobot(arm)
    rng = np.random.default_rng(11)
    for _ in range(4):
        q = rng.uniform(arm.lower, arm.upper)
        qd, qdd = rng.uniform(-2, 2, arm.n), rng.uniform(-10, 10, arm.n)
        reference = zmp(support, *robot.ground_wrench(q, qd, qdd))
        assert (
            np.linalg.norm(reference - zmp(support, *robot.ground_wrench(q, 0 * q, 0 * q))) > 1e-3
        )
        np.testing.assert_allclose(np.array(rows.zmp(q, qd, qdd)).ravel(), reference, atol=1e-10)
        margins = np.array(rows.zmp_margins(q, qd, qdd)).ravel()
        assert margins.min() == pytest.approx(float(support.margin(reference)), abs=1e-10)


def test_the_margins_jacobian_is_the_finite_differences(talos):
    rows = BalanceRows(talos, support_polygon(talos))
    q = np.random.default_rng(4).uniform(talos.lower, talos.upper, (3, talos.n))
    values, jac = rows.values(q)
    assert values.shape == (3, rows.rows) and jac.shape == (3, rows.rows, talos.n)
    step = 1e-6
    for j, qj in enumerate(q):
        numeric = np.column_stack(
            [
                (rows.values(qj + step * e)[0][0] - rows.values(qj - step * e)[0][0]) / (2 * step)
                for e in np.eye(talos.n)
            ]
        )
        np.testing.assert_allclose(jac[j], numeric, atol=1e-8)


def test_talos_support_polygon_is_its_two_sole_boxes(talos):
    """The hull of both feet's sole rectangles (0.21 m x 0.13 m, the box URDF's) on the ground."""
    support = support_polygon(talos)
    assert support.feet == ("leg_left_6_link", "leg_right_6_link")
    boxed = support_polygon(whole_body(TALOS_BOX))  # the same robot, boxes in its URDF
    np.testing.assert_allclose(boxed.vertices, support.vertices, atol=1e-12)
    full = pin.buildModelFromUrdf(str(TALOS))
    data = full.createData()
    pin.framesForwardKinematics(full, data, pin.neutral(full))
    corners = []
    for foot in support.feet:
        ankle = data.oMf[full.getFrameId(foot)]
        for dx in (-0.105, 0.105):
            for dy in (-0.065, 0.065):
                corners.append(ankle.act(np.array([dx, dy, -0.11])))
    corners = np.array(corners)
    # the ground: the soles' plane, z up; x, y the pelvis's
    np.testing.assert_allclose(support.axes, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(support.origin[2], corners[:, 2].min(), atol=1e-12)
    xs, ys = corners[:, 0], corners[:, 1]
    expected = {(x, y) for x in (xs.min(), xs.max()) for y in (ys.min(), ys.max())}
    assert len(support.vertices) == 4
    for vertex in support.vertices:
        assert min(np.hypot(vertex[0] - x, vertex[1] - y) for x, y in expected) < 1e-12
    # the largest margin: half the narrower side of the rectangle the two feet span
    half = 0.5 * min(xs.max() - xs.min(), ys.max() - ys.min())
    assert support.largest_margin == pytest.approx(half, abs=1e-9)
    inside = np.array([xs.mean(), ys.mean()])
    assert support.margin(inside) == pytest.approx(half, abs=1e-12)
    assert support.margin(np.array([xs.max() + 0.01, ys.mean()])) == pytest.approx(-0.01)


def test_the_zmp_of_a_still_robot_is_its_com(talos):
    """At rest the ZMP is the CoM's projection: the two margins agree."""
    balance = StandingBalance(talos, 0.02)
    q = np.tile(talos.rest_posture, (5, 1))
    report = balance_report(balance.robot, balance.support, np.linspace(0, 1, 5), q, 0.02)
    assert report.zmp_margin_m == pytest.approx(report.com_margin_m, abs=1e-9)
    assert report.ok


def test_a_bad_balance_margin_is_refused_with_its_range(talos):
    top = support_polygon(talos).largest_margin
    for bad in (-0.01, top, 1.0, float("nan")):
        with pytest.raises(InputError, match=r"a margin in \[0, 0\.1050\) m"):
            StandingBalance(talos, bad)
    assert DEFAULT_BALANCE_MARGIN_M == DEFAULT_MARGIN_M


@pytest.mark.slow
def test_a_synthesized_movement_keeps_the_asked_margin(talos):
    """The rows bind: without them the same reach leans the CoM nearer the edge."""
    from primopt.movement import Task
    from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, synthesizer

    spec = talos.spec
    settings = OCPSettings(samples=11)
    task = Task(talos.rest_posture, np.array([0.7, -0.3, -0.2]), 1.0)
    free = synthesizer(SynthesisConfig(model=spec, settings=settings)).solve(task)[0]
    margin = 0.05
    kept = synthesizer(SynthesisConfig(model=spec, settings=settings, balance_margin=margin)).solve(
        task
    )[0]
    assert free.converged and kept.converged, (free.status, kept.status)
    balance = StandingBalance(talos, margin)
    t = np.linspace(0, 1, 11)
    assert balance.report(t, free.q).com_margin_m < margin - 0.005  # the rows have work to do
    report = balance.report(t, kept.q)
    assert report.com_margin_m >= margin - 1e-6 and report.ok
    assert kept.balance == report.to_dict()
    assert kept.final_error_m < 1e-4
    # the rows saw the spline export executes: not repaired, its ZMP at the margin
    # (pinocchio's, on the check's denser grid, between the rows' points)
    assert JointPath(t, kept.q, talos.lower, talos.upper).repaired == {}
    assert report.zmp_margin_m >= margin - 1e-3


def test_the_ocp_spline_is_the_executed_one(talos):
    """The OCP rows' spline (linear maps of the samples) is JointPath's at its dense points."""
    import casadi as ca

    from primopt.balance.standing import SPLINE_ROWS_PER_INTERVAL

    rng = np.random.default_rng(11)
    samples, duration = 7, 0.8
    t = np.linspace(0.0, duration, samples)
    q = talos.rest_posture + rng.uniform(-0.3, 0.3, (samples, talos.n))
    q[[0, -1]] = q[[0, -1]] + 0.1
    symbols, time_ = ca.MX.sym("q", talos.n, samples), ca.MX.sym("T")
    path = ca.Function("path", [symbols, time_], list(StandingBalance.spline_path(symbols, time_)))
    ours = [np.array(x).T for x in path(q.T, duration)]
    reference = JointPath(t, q)  # no limits: not repaired
    s, *theirs = reference.dense(SPLINE_ROWS_PER_INTERVAL)
    for d, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        assert np.abs(b).max() > 1e-2
        np.testing.assert_allclose(a, b / duration**d, atol=1e-9 * np.abs(b).max() / duration**d)


@pytest.mark.e2e
def test_the_command_refuses_a_bad_margin_and_reports_the_margins():
    arm = ["--model", TALOS, "--tip-frame", "gripper_right_base_link", "--chain", "torso+arm"]
    q0 = ",".join(map(str, np.round(whole_body().rest_posture, 4)))
    bad = primopt(
        "synthesize",
        *arm,
        "--q0",
        q0,
        "--target",
        "0.6,-0.3,-0.2",
        "--balance-margin",
        "0.2",
        "--json",
    )
    assert bad.returncode == 2 and "[0, 0.1050) m" in bad.stderr and not bad.stdout
    assert "Traceback" not in bad.stderr
    run = primopt(
        "synthesize", *arm, "--q0", q0, "--target", "0.6,-0.3,-0.2", "--samples", "11", "--json"
    )
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["balance_margin_m"] == DEFAULT_BALANCE_MARGIN_M  # the default of the chain
    assert out["com_margin_m"] >= DEFAULT_BALANCE_MARGIN_M - 1e-6 and out["zmp_margin_m"] > 0


#: A start of TALOS's whole-body database that ended ``Infeasible_Problem_Detected`` before
#: the guess's end posture had other IK seeds: the torso turned, the arm far across
#: (``arm_right_4`` at -1.81 rad), rad; and its low far-side target, m in the pelvis frame.
ARM_ACROSS = [0.9746, -0.0515, -0.7062, -1.8109, -1.6591, -0.5657, 0.0143, -0.0413, 0.0453]
LOW_FAR_SIDE = [0.2582, -0.5995, -0.2466]


def test_the_guess_ends_balanced_at_the_target_where_the_ik_from_the_start_stalls(talos):
    balance = StandingBalance(talos, 0.02)
    task = Task(q0=np.array(ARM_ACROSS), target=np.array(LOW_FAR_SIDE), duration=1.0)
    stalled = solve_ik(talos.model, talos.tip_id, task.target, task.q0, margin=0.05)
    assert not stalled.converged and stalled.error_m > 0.05  # the former guess's end
    q = end_posture(talos, task, balance)
    data = talos.model.createData()
    pin.framesForwardKinematics(talos.model, data, q)
    assert np.linalg.norm(data.oMf[talos.tip_id].translation - task.target) < 1e-5
    assert np.all(q >= talos.lower + 0.05 - 1e-9) and np.all(q <= talos.upper - 0.05 + 1e-9)
    com = reference_com(TALOS, talos, q)  # pinocchio's centerOfMass on the full URDF
    margin = balance.support.margin(balance.support.ground(com)[:2])
    assert margin >= 0.02


@pytest.fixture(scope="module")
def talos_balance(talos):
    return StandingBalance(talos, 0.02)


def test_the_zmp_rows_jacobian_is_the_finite_differences(talos, talos_balance):
    """The ZMP rows linear in the weights: their A against central differences of the margins.

    At the check's points of the spline through the samples (its angles and rates linear in
    the samples, so in the weights)."""
    rng = np.random.default_rng(5)
    samples, k, duration = 7, 3, 0.8
    start = talos.rest_posture + rng.uniform(-0.1, 0.1, (samples, talos.n))
    phi = rng.uniform(-0.2, 0.2, (samples, talos.n, k))
    x = rng.uniform(-1, 1, k)

    def margins(w):
        return talos_balance.zmp_values(start + phi @ w, duration).reshape(-1)

    a, lower, upper = talos_balance.zmp_linear_rows(start + phi @ x, phi, x, duration)
    step = 1e-6
    numeric = np.column_stack(
        [(margins(x + step * e) - margins(x - step * e)) / (2 * step) for e in np.eye(k)]
    )
    points = 32 * (samples - 1) + 1  # the check's grid on the spline through the samples
    assert a.shape == (points * talos_balance.rows.rows, k) and np.abs(numeric).max() > 1e-2
    np.testing.assert_allclose(a, numeric, atol=1e-6 * np.abs(numeric).max())
    # rows met exactly at x where the margins are the asked one: lower = A x - (m(x) - M)
    np.testing.assert_allclose(a @ x - lower, margins(x) - 0.02, atol=1e-12)
    assert np.all(np.isinf(upper))


def test_the_zmp_rows_values_are_the_checks(talos, talos_balance):
    """The rows' ZMP of a sampled movement is check.py's (pinocchio's rnea) on its spline.

    Rows at the points of the spline export executes (linear maps of the samples): where
    export does not repair it, the check's own grid, so the rows' least margin is its.
    """
    rng = np.random.default_rng(6)
    t = np.linspace(0.0, 0.6, 9)
    q = talos.rest_posture + 0.4 * np.sin(3 * t)[:, None] * rng.uniform(-1, 1, talos.n)
    assert JointPath(t, q, talos.lower, talos.upper).repaired == {}
    robot, support = talos_balance.robot, talos_balance.support
    _, *executed = executed_path(talos, t, q)
    margins = support.margin(zmp_path(robot, support, *executed))
    rows = talos_balance.zmp_values(q, 0.6)
    np.testing.assert_allclose(rows.min(axis=1), margins, atol=1e-9)
    report = talos_balance.report(t, q)
    assert rows.min() == pytest.approx(report.zmp_margin_m, abs=1e-12)
    assert report.zmp_margin_m != pytest.approx(report.com_margin_m, abs=1e-3)  # it moves


def test_the_ipopt_zmp_rows_hessian_is_casadis(talos, talos_balance):
    """The reach NLP's structured Hessian of the ZMP rows against CasADi's own of the rows."""
    import casadi as ca

    from primopt.reach.ipopt import _zmp_hessian

    rng = np.random.default_rng(7)
    samples, k = 5, 3
    phi = rng.uniform(-0.2, 0.2, (k, talos.n, samples))  # the NLP's layout (K, n, J)
    start = ca.DM(talos.rest_posture[:, None] + rng.uniform(-0.1, 0.1, (talos.n, samples)))
    x, duration = ca.MX.sym("x", k), ca.MX.sym("T")
    points = talos_balance.reach_maps(samples).shape[1]
    lam = ca.MX.sym("lam", talos_balance.rows.rows * points)
    q = start + ca.horzcat(*[ca.DM(phi[:, :, j].T) @ x for j in range(samples)])
    rows = ca.vec(talos_balance.reach_zmp_margins(q, duration))
    structured = _zmp_hessian(talos_balance, q, duration, phi, lam)
    ours = ca.Function("ours", [x, duration, lam], [structured])
    theirs = ca.Function("theirs", [x, duration, lam], [ca.hessian(ca.dot(lam, rows), x)[0]])
    for _ in range(2):
        args = rng.uniform(-1, 1, k), rng.uniform(0.4, 1.5), rng.uniform(0, 1, lam.shape[0])
        expected = np.array(theirs(*args))
        assert np.abs(expected).max() > 1e-3
        tol = 1e-9 * np.abs(expected).max()
        np.testing.assert_allclose(np.array(ours(*args)), expected, atol=tol)


def test_the_balanced_pre_check_refuses_a_target_reached_only_off_balance(talos, talos_balance):
    """The plain IK reaches the target, not with the CoM 0.06 m inside; a near one passes."""
    from primopt.balance.reachable import BalancedReach
    from primopt.ik import reachable

    margin = 0.06
    check = BalancedReach(talos, talos_balance.rows, talos_balance.robot, margin)
    seeds = talos.rest_posture[None]
    far, near = np.array([0.9, -0.2, 0.0]), np.array([0.7, -0.15, 0.2])
    plain = reachable(talos.model, talos.tip_id, far, seeds, tol=1e-4)
    assert plain.converged  # out of balance only
    with pytest.raises(InputError, match=r"\[0.9, -0.2, 0.0\].*0.06 m inside the feet"):
        check.require(far, seeds)
    q = check.posture(near, seeds)
    com = reference_com(TALOS, talos, q)
    support = talos_balance.support
    assert float(support.margin(support.ground(com[None])[:, :2]).min()) >= margin - 1e-6
    assert np.linalg.norm(talos.hand(q) - near) <= 1e-4
    assert np.all(q >= talos.lower) and np.all(q <= talos.upper)


def test_the_zmp_is_judged_on_the_executed_spline_between_samples(talos):
    """A ramp of the torso's pitch: the samples' finite differences see no acceleration (ZMP
    inside), the spline export executes starts and stops it between samples (ZMP outside)."""
    from primopt.jointpath import JointPath

    robot, support = FullRobot(talos), support_polygon(talos)
    t = np.linspace(0.0, 0.5, 5)
    q = np.tile(talos.rest_posture, (5, 1))
    q[:, 1] += np.linspace(0.0, 0.3, 5)  # torso_2_joint, rad
    qd = np.gradient(q, t, axis=0, edge_order=2)
    at_samples = support.margin(zmp_path(robot, support, q, qd, np.gradient(qd, t, axis=0)))
    report = balance_report(robot, support, t, q, 0.02)
    assert at_samples.min() > 0.02 and report.com_margin_m > 0.02
    assert report.zmp_margin_m < -0.02 and not report.ok
    # the spline's rates by central differences in time, at the check's own points
    times, q_dense, _, _ = executed_path(talos, t, q)
    spline, h = JointPath(t, q, talos.lower, talos.upper).spline, 1e-4
    phase = np.clip(times / 0.5, h, 1.0 - h)
    rate = (spline(phase + h) - spline(phase - h)) / (2 * h * 0.5)
    accel = (spline(phase + h) - 2 * spline(phase) + spline(phase - h)) / (h * 0.5) ** 2
    reference = support.margin(zmp_path(robot, support, spline(phase), rate, accel)).min()
    assert np.allclose(q_dense, spline(times / 0.5))
    assert report.zmp_margin_m == pytest.approx(reference, abs=1e-5)


def test_the_fast_pre_check_gives_the_thorough_verdict(talos, talos_balance):
    """Accepted and refused targets (off balance, beyond the reach sphere): same verdicts."""
    from primopt.balance.reachable import BalancedReach

    margin = 0.06
    check = BalancedReach(talos, talos_balance.rows, talos_balance.robot, margin)
    seeds = talos.rest_posture[None]
    beyond = check.centre + np.array([0.0, -1.0, 0.0]) * (check.radius + 0.01)
    targets = [np.array([0.7, -0.15, 0.2]), np.array([0.9, -0.2, 0.0]), beyond]
    verdicts = [check.posture(t, seeds) is not None for t in targets]
    assert verdicts == [check.posture(t, seeds, thorough=True) is not None for t in targets]
    assert verdicts == [True, False, False]
