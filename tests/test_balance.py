"""Balance of a standing humanoid: the whole-body chain, the CoM rows, the support polygon.

Every number is checked against an independent reference: pinocchio's ``centerOfMass`` and
``rnea`` on the full URDF (free-flyer root), finite differences, the sole boxes of the URDF.
"""

from __future__ import annotations

import importlib.metadata
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from clirun import primopt

from primopt.arm import ArmSpec
from primopt.balance.check import FullRobot, balance_report, executed_path, zmp, zmp_path
from primopt.balance.rows import BalanceRows
from primopt.balance.standing import StandingBalance
from primopt.balance.support import DEFAULT_MARGIN_M, support_polygon
from primopt.cli.options import DEFAULT_BALANCE_MARGIN_M
from primopt.errors import InputError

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


def reference_com(urdf: Path, arm, q: np.ndarray) -> np.ndarray:
    """The CoM (3,) m of the full URDF (free-flyer root at the origin) in the base frame."""
    full = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = full.createData()
    qf = pin.neutral(full)
    for name, value in [*arm.locked.items(), *zip(arm.joint_names, q, strict=True)]:
        qf[full.joints[full.getJointId(name)].idx_q] = value
    com = pin.centerOfMass(full, data, qf)
    pin.framesForwardKinematics(full, data, qf)
    return data.oMf[full.getFrameId(arm.base_frame)].actInv(com)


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
    # in 0.3 s the ZMP rows keep the samples' finite-difference ZMP (pinocchio's) at the
    # margin, but the spline export executes between them leaves the feet: Unbalanced
    rushed = synthesizer(
        SynthesisConfig(model=spec, settings=settings, balance_margin=margin)
    ).solve(Task(task.q0, task.target, 0.3))[0]
    t = np.linspace(0, 0.3, 11)
    qd = np.gradient(rushed.q, t, axis=0, edge_order=2)
    qdd = np.gradient(qd, t, axis=0, edge_order=2)
    sampled = zmp_path(balance.robot, balance.support, rushed.q, qd, qdd)
    assert balance.support.margin(sampled).min() >= margin - 1e-6
    check = balance.report(t, rushed.q)
    assert check.com_margin_m >= margin - 1e-6 and check.zmp_margin_m < 0.0
    assert rushed.status == "Unbalanced" and rushed.balance == check.to_dict()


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


@pytest.fixture(scope="module")
def whole_body_primitives(tmp_path_factory):
    """Primitives of a small TALOS torso+arm database (3 targets, J = 11), built by the CLI."""
    folder = tmp_path_factory.mktemp("whole_body")
    targets = folder / "targets.json"
    targets.write_text(json.dumps([[0.6, -0.17, 0.36], [0.6, 0.17, 0.36], [0.6, -0.17, 0.15]]))
    db, prims = folder / "wb.h5", folder / "wb_p.h5"
    arm = ["--model", TALOS, "--tip-frame", "gripper_right_base_link", "--chain", "torso+arm"]
    build = primopt(
        "build-db", db, *arm, "--targets", targets, "--samples", "11", "--workers", "1",
        "--no-compile", "--quiet", "--json",
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    summary = json.loads(build.stdout)
    assert summary["complete"] and summary["failed"] == 0
    run = primopt("extract", db, prims, "--k-max", "6")
    assert run.returncode == 0, run.stderr
    return prims


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.parametrize("solver", ["gn", "ipopt"])
def test_a_reach_keeps_the_asked_margin(whole_body_primitives, talos, solver):
    """Both solvers keep the CoM margin the unbalanced answer does not (pinocchio's check)."""
    from primopt.primitives import load_primitives
    from primopt.reach.reacher import Reacher, ReachSettings

    primitives = load_primitives(whole_body_primitives)
    q0, target, margin = talos.rest_posture, np.array([0.7, -0.15, 0.2]), 0.06
    free = Reacher(talos, primitives, ReachSettings(k=6, solver=solver)).solve(q0, target)
    reacher = Reacher(talos, primitives, ReachSettings(k=6, solver=solver, balance_margin=margin))
    kept = reacher.solve(q0, target)
    assert free.status == "ok" and kept.status == "ok", (free.status, kept.status)

    def lowest(q):
        com = np.array([reference_com(TALOS, talos, qj) for qj in q])
        return float(
            reacher.balance.support.margin(com[:, :2] - reacher.balance.support.origin[:2]).min()
        )

    assert lowest(free.q) < margin - 0.002  # the rows have work to do
    assert lowest(kept.q) >= margin - 1e-6
    assert kept.balance["com_margin_m"] == pytest.approx(lowest(kept.q), abs=1e-12)
    assert kept.final_error_m <= 1e-4
    rushed = replace(kept, balance=dict(kept.balance))
    reacher.check_balance(kept, 1.0)
    assert kept.balance["zmp_margin_m"] > 0 and kept.status == "ok"
    reacher.check_balance(rushed, 0.1)  # the same path in 0.1 s: the ZMP leaves the feet
    assert rushed.balance["zmp_margin_m"] < 0 and rushed.status == "failed"
    with pytest.raises(InputError, match="CoM margin"):
        Reacher(talos, primitives, ReachSettings(k=6, solver=solver, balance_margin=0.08)).solve(
            q0, target
        )


@pytest.mark.e2e
@pytest.mark.slow
def test_the_reach_command_reports_the_margins(whole_body_primitives, talos):
    q0 = ",".join(map(str, np.round(talos.rest_posture, 4)))
    query = ["reach", "--primitives", whole_body_primitives, "--q0", q0, "--k", "6"]
    run = primopt(*query, "--target", "0.7,-0.15,0.2", "--balance-margin", "0.06", "--json")
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["status"] == "ok" and out["balance_margin_m"] == 0.06
    assert out["com_margin_m"] >= 0.06 - 1e-6 and out["zmp_margin_m"] > 0
    bad = primopt(*query, "--target", "0.7,-0.15,0.2", "--balance-margin", "-1")
    assert bad.returncode == 2 and "[0, 0.1050) m" in bad.stderr and not bad.stdout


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
