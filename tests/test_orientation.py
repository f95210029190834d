"""A hand orientation in the reach: its rows, their derivatives, the pre-check, the answers.

Every answer is checked against independent references: the tip frame's orientation from the
full URDF loaded by pinocchio (the locked joints at their values, seen from the base frame),
the asked quaternion turned into a rotation by scipy, and the angle between them by scipy.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pinocchio as pin
import pytest
from clirun import primopt
from conftest import ROBOTS_DIR
from scipy.spatial.transform import Rotation

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import InputError
from primopt.handpose import (
    HandOrientation,
    asked_orientation,
    precheck_seeds,
    reach_bound,
    require_pose,
)
from primopt.ik import reachable_pose
from primopt.primitives import extract
from primopt.reach.orientation import OrientationRows
from primopt.reach.reacher import Reacher, ReachSettings

HRP2 = ArmModel.bundled()
#: The example-robot-data arms of the suite: (URDF under ROBOTS_DIR, tip frame).
ROBOTS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand"),
    "talos_left_arm": ("talos_data/robots/talos_left_arm.urdf", "gripper_left_base_link"),
}


def robot(name: str) -> ArmModel:
    if name == "hrp2":
        return HRP2
    urdf, tip = ROBOTS[name]
    return ArmModel(ROBOTS_DIR / urdf, tip)


def full_model_rotation(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """The tip frame's rotation (3, 3) in the base frame, from the full URDF (pinocchio)."""
    full = pin.buildModelFromUrdf(str(arm.urdf_path))
    data = full.createData()
    qf = pin.neutral(full)
    for name, value in [*arm.locked.items(), *zip(arm.joint_names, q, strict=True)]:
        qf[full.joints[full.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(full, data, qf)
    base = data.oMf[full.getFrameId(arm.base_frame)]
    return base.rotation.T @ data.oMf[full.getFrameId(arm.tip_frame)].rotation


def quaternion_of(rotation: np.ndarray) -> list[float]:
    """(w, x, y, z) of a rotation, by scipy."""
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return [float(w), float(x), float(y), float(z)]


def angle_from(quaternion: list[float], rotation: np.ndarray) -> float:
    """The angle (rad) between the rotation of ``quaternion`` (w, x, y, z) and ``rotation``."""
    w, x, y, z = quaternion
    asked = Rotation.from_quat([x, y, z, w])
    return float((asked.inv() * Rotation.from_matrix(rotation)).magnitude())


def axis_angle(direction: np.ndarray, rotation: np.ndarray) -> float:
    """The angle (rad) between the tip's z axis and ``direction``: from their chord (numpy)."""
    z, d = rotation[:, 2], np.asarray(direction) / np.linalg.norm(direction)
    return float(2 * np.arcsin(min(np.linalg.norm(z - d) / 2, 1.0)))


def gibbs(asked: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The rotation rows written with numpy: 2 vee(E - E') / (1 + tr E), E = R_t' R."""
    e = asked.T @ rotation
    skew = np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])
    return 2 * skew / (1 + np.trace(e))


# ------------------------------------------------------------------------ the rows, alone
@pytest.mark.parametrize("name", ["hrp2", "skew"])
def test_the_symbolic_tip_rotation_is_pinocchios(name, skew_urdf):
    arm = HRP2 if name == "hrp2" else ArmModel(skew_urdf, "tool")
    rng = np.random.default_rng(2)
    for q in rng.uniform(arm.lower, arm.upper, (5, arm.n)):
        np.testing.assert_allclose(np.array(arm.fk_rotation(q)), arm.tip_rotation(q), atol=1e-12)
        if name == "hrp2":
            np.testing.assert_allclose(arm.tip_rotation(q), full_model_rotation(arm, q), atol=1e-12)


@pytest.mark.parametrize("kind", ["orientation", "approach"])
def test_the_rows_vanish_only_on_the_asked_orientation_and_measure_its_angle(kind):
    rows = OrientationRows(HRP2, kind)
    rng = np.random.default_rng(4)
    q = rng.uniform(HRP2.lower, HRP2.upper)
    rotation = HRP2.tip_rotation(q)
    for angle in (0.0, 0.3, 1.5, 3.0):  # up to nearly half a turn: no antipodal root
        axis = rng.normal(size=3)
        axis -= (axis @ rotation[:, 2]) * rotation[:, 2] if kind == "approach" else 0.0
        turn = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()
        asked_rotation = turn @ rotation
        if kind == "orientation":
            asked = HandOrientation(quaternion=quaternion_of(asked_rotation))
        else:
            asked = HandOrientation(approach=asked_rotation[:, 2])
        c, _ = rows.values(q, asked.parameters)
        assert len(c) == asked.rows == (3 if kind == "orientation" else 2)
        np.testing.assert_allclose(np.linalg.norm(c), 2 * np.tan(angle / 2), rtol=1e-9, atol=1e-12)
        independent = angle_from(quaternion_of(asked_rotation), rotation)
        if kind == "approach":
            independent = axis_angle(asked_rotation[:, 2], rotation)
        assert asked.error(rotation) == pytest.approx(independent, abs=1e-9)
        assert independent == pytest.approx(angle, abs=1e-9)


@pytest.mark.parametrize("name", ["hrp2", "skew"])
@pytest.mark.parametrize("kind", ["orientation", "approach"])
def test_the_rows_derivatives_match_finite_differences(name, kind, skew_urdf):
    """Jacobian and the Hessian of lam'c_o against central differences of numpy rows."""
    arm = HRP2 if name == "hrp2" else ArmModel(skew_urdf, "tool")
    rows = OrientationRows(arm, kind)
    rng = np.random.default_rng(5)
    q = rng.uniform(arm.lower, arm.upper)
    asked_rotation = Rotation.from_rotvec([0.4, -0.3, 0.5]).as_matrix() @ arm.tip_rotation(q)
    if kind == "orientation":
        asked = HandOrientation(quaternion=quaternion_of(asked_rotation))
    else:
        asked = HandOrientation(approach=asked_rotation[:, 2])
    frame = asked.parameters.reshape(3, 3, order="F")

    def numeric(y):  # pinocchio's rotation and numpy's rows
        rotation = arm.tip_rotation(y)
        if kind == "orientation":
            return gibbs(frame, rotation)
        z = rotation[:, 2]
        return 2 * np.array([frame[:, 0] @ z, frame[:, 1] @ z]) / (1 + frame[:, 2] @ z)

    c, jac = rows.values(q, asked.parameters)
    np.testing.assert_allclose(c, numeric(q), atol=1e-12)
    h = 1e-6
    fd = np.array([(numeric(q + h * e) - numeric(q - h * e)) / (2 * h) for e in np.eye(arm.n)]).T
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-8)
    lam = rng.normal(size=asked.rows)
    hess = np.array(rows.hessian(q, lam, asked.parameters))
    fd_h = np.array(
        [
            (lam @ rows.values(q + h * e, asked.parameters)[1])
            - (lam @ rows.values(q - h * e, asked.parameters)[1])
            for e in np.eye(arm.n)
        ]
    ) / (2 * h)
    np.testing.assert_allclose(hess, fd_h, rtol=1e-5, atol=1e-7)


def test_bad_orientations_are_refused_with_their_name():
    with pytest.raises(InputError, match="--orientation: .*unit quaternion"):
        asked_orientation([1, 1, 0, 0])
    with pytest.raises(InputError, match="--orientation: .*4 finite numbers"):
        asked_orientation([1, 0, 0])
    with pytest.raises(InputError, match="--approach: .*non-zero"):
        asked_orientation(approach=[0, 0, 0], name="--approach")
    with pytest.raises(InputError, match="one of them"):
        asked_orientation([1, 0, 0, 0], [0, 0, 1])
    for bad in (0, -1, 91, math.nan, True):
        with pytest.raises(InputError, match="--orientation-tolerance"):
            asked_orientation([1, 0, 0, 0], tolerance_deg=bad)
    assert asked_orientation() is None
    near = asked_orientation([1.0005, 0, 0, 0], tolerance_deg=2)
    np.testing.assert_allclose(near.quaternion, [1, 0, 0, 0])
    assert near.tolerance_rad == pytest.approx(math.radians(2))


# ------------------------------------------------------------------------ the pre-check
@pytest.mark.parametrize("name", ["hrp2", *sorted(ROBOTS)])
def test_the_pose_ik_finds_reachable_poses(name):
    """Poses of postures drawn inside the limits: found, and right by the full model."""
    arm = robot(name)
    rng = np.random.default_rng(6)
    seeds = precheck_seeds(arm)
    for q in rng.uniform(np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi), (12, arm.n)):
        rotation = arm.tip_rotation(q)
        for kw in ({"rotation": rotation}, {"axis": rotation[:, 2]}):
            found = reachable_pose(
                arm.model, arm.tip_id, arm.hand(q), seeds, tol=1e-4, angle_tol=1e-4, **kw
            )
            assert found.converged, (found.error_m, found.angle_error_rad)
            assert np.all(found.q >= arm.lower) and np.all(found.q <= arm.upper)
            reached = full_model_rotation(arm, found.q)
            if "rotation" in kw:
                assert angle_from(quaternion_of(rotation), reached) <= 1e-4
            else:
                assert axis_angle(rotation[:, 2], reached) <= 1e-4
            assert np.linalg.norm(arm.hand(found.q) - arm.hand(q)) <= 1e-4


def hrp2_unreachable_orientation() -> tuple[np.ndarray, list[float], float]:
    """A reachable HRP-2 palm position and an orientation no posture near it comes close to.

    Returns the target (m), the quaternion and the smallest angle (rad) to it over the
    postures drawn inside the limits whose palm is within 2 cm of the target (sampling).
    """
    q = np.array([-0.6, -0.3, 0.2, -1.2, 0.3, 0.2])
    target = HRP2.hand(q)
    flipped = HRP2.tip_rotation(q) @ Rotation.from_rotvec([math.pi, 0, 0]).as_matrix()
    quat = quaternion_of(flipped)
    rng = np.random.default_rng(7)
    best = math.pi
    for posture in rng.uniform(HRP2.lower, HRP2.upper, (60000, HRP2.n)):
        if np.linalg.norm(HRP2.hand(posture) - target) < 0.02:
            best = min(best, angle_from(quat, HRP2.tip_rotation(posture)))
    return target, quat, best


@pytest.mark.slow
def test_a_pose_the_wrist_cannot_take_is_refused_by_the_precheck():
    target, quat, nearest = hrp2_unreachable_orientation()
    assert nearest > math.radians(20)  # the sampling's evidence: no posture comes near it
    asked = asked_orientation(quat, tolerance_deg=5)
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"--target with --orientation: .*hand pose the arm"):
        require_pose(HRP2, target, asked, "--target")
    assert time.perf_counter() - start < 5.0
    # the position alone is reachable, and so is the pose's own orientation
    same = HandOrientation(quaternion=quaternion_of(HRP2.tip_rotation(HRP2.rest_posture)))
    require_pose(HRP2, HRP2.hand(HRP2.rest_posture), same)


def test_a_position_beyond_reach_is_refused_with_an_orientation():
    """Beyond the chain's length at once; within it but out of the limits' reach by IK."""
    asked = HandOrientation(approach=[0, 0, -1])
    start = time.perf_counter()
    with pytest.raises(InputError, match="beyond the 0.600 m of its chain"):
        require_pose(HRP2, np.array([2.0, 0.0, 0.0]), asked)
    assert time.perf_counter() - start < 0.05
    rng = np.random.default_rng(11)
    centre, radius = reach_bound(HRP2)  # an upper bound: no drawn posture's palm is beyond it
    hands = [HRP2.hand(q) for q in rng.uniform(HRP2.lower, HRP2.upper, (2000, HRP2.n))]
    assert max(np.linalg.norm(np.array(hands) - centre, axis=1)) <= radius
    behind = np.array([-0.55, 0.0, 0.0])  # behind the shoulder: the limits keep the palm off
    with pytest.raises(InputError, match="closest found"):
        require_pose(HRP2, behind, asked)


# ------------------------------------------------------------------------ the reach
@pytest.fixture(scope="module")
def hrp2_source(small_grid):
    """The HRP-2 ``small`` database (J = 30) and its primitives."""
    out = small_grid(30)
    return HRP2, read_database(out), extract([out], k_max=15)


def inside(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """``q`` (n,) rad clipped 0.05 rad inside the limits: its hand pose is one the arm takes."""
    return np.clip(q, arm.lower + 0.05, arm.upper - 0.05)


def grasp_tasks(arm: ArmModel, db, rng: np.random.Generator, spread: float = 0.3):
    """(q0, target, end posture) per database task: its end posture moved by +-spread rad.

    The end posture is kept 0.05 rad inside the limits; its hand is the target, its tip
    rotation the asked orientation (a pose the arm takes, by construction).
    """
    tasks = []
    for i in range(db.movements):
        end = inside(arm, db.q[i][:, -1] + rng.uniform(-spread, spread, arm.n))
        tasks.append((db.q0[i], arm.hand(end), end))
    return tasks


def check_answers(arm, reacher, tasks, kind: str, tolerance_deg: float = 0.5) -> list:
    """Solve each task with its asked orientation; check each answer independently."""
    results = []
    for q0, target, end in tasks:
        rotation = full_model_rotation(arm, end) if arm.urdf_path else arm.tip_rotation(end)
        if kind == "orientation":
            quat = quaternion_of(rotation)
            asked = asked_orientation(quat, tolerance_deg=tolerance_deg)
        else:
            asked = asked_orientation(None, rotation[:, 2], tolerance_deg, "--approach")
        result = reacher.solve(q0, target, orientation=asked)
        assert result.status == "ok", (result.status, result.solver_status)
        reached = full_model_rotation(arm, result.q[-1])
        if kind == "orientation":
            error = angle_from(quat, reached)
        else:
            error = axis_angle(rotation[:, 2], reached)
        assert error <= math.radians(tolerance_deg)
        assert result.final_orientation_error_rad == pytest.approx(error, abs=1e-9)
        assert result.final_error_m <= 1e-4 and result.joint_limit_margin_rad >= 0
        answer = result.to_dict()
        assert answer["final_orientation_error_rad"] == result.final_orientation_error_rad
        assert (kind in answer) and ("final_approach_error_rad" in answer) == (kind == "approach")
        results.append(result)
    return results


@pytest.mark.parametrize("kind", ["orientation", "approach"])
def test_hrp2_reaches_the_asked_orientation_exactly(hrp2_source, kind):
    arm, db, p = hrp2_source
    reacher = Reacher(arm, p, ReachSettings(k=15))
    tasks = grasp_tasks(arm, db, np.random.default_rng(8))
    results = check_answers(arm, reacher, tasks, kind)
    assert all(r.solver == "gn" for r in results)
    if kind == "orientation":  # 6 joints, 6 end rows: the end posture is the IK's
        ends = [np.abs(r.q[-1] - end).max() for r, (_, _, end) in zip(results, tasks, strict=True)]
        assert np.median(ends) < 1e-6, ends


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["orientation", "approach"])
def test_the_ipopt_path_reaches_the_asked_orientation(hrp2_source, kind):
    arm, db, p = hrp2_source
    # uncompiled: the same iterates, without a gcc run for each of the orientation NLPs
    reacher = Reacher(arm, p, ReachSettings(k=15, solver="ipopt", ipopt_compile=False))
    tasks = grasp_tasks(arm, db, np.random.default_rng(9))[:6]
    results = check_answers(arm, reacher, tasks, kind)
    assert all(r.solver == "ipopt" for r in results)


def test_gn_problem_rows_match_finite_differences(hrp2_source):
    """c and its Jacobian with the orientation rows: compiled, assembled, differences."""
    from primopt.solvers import gauss_newton_model

    arm, db, p = hrp2_source
    reacher = Reacher(arm, p, ReachSettings(k=8))
    end = inside(arm, db.q[5][:, -1] + 0.1)
    asked = HandOrientation(quaternion=quaternion_of(arm.tip_rotation(end)))
    q0, target = db.q0[5], arm.hand(end)
    gn = reacher.problem(q0, target, orientation=asked)
    assert gn.equalities == 6
    x = np.array(p.coefficients[5, :8]) + 0.05
    compiled, assembled = gn.model(x), gauss_newton_model(gn, x)
    np.testing.assert_allclose(compiled.c, assembled.c, atol=1e-14)
    np.testing.assert_allclose(compiled.cjac, assembled.cjac, atol=1e-12)

    def c_numeric(y):  # pinocchio and numpy
        q_end = gn.postures(y)[-1]
        return np.concatenate(
            [arm.hand(q_end) - target, gibbs(asked.rotation, arm.tip_rotation(q_end))]
        )

    np.testing.assert_allclose(compiled.c, c_numeric(x), atol=1e-12)
    h = 1e-6
    fd = np.array([(c_numeric(x + h * e) - c_numeric(x - h * e)) / (2 * h) for e in np.eye(8)]).T
    np.testing.assert_allclose(compiled.cjac, fd, rtol=1e-6, atol=1e-8)


def test_an_ok_answer_is_within_the_asked_tolerance(hrp2_source):
    """The status reads the end orientation: 1 deg off a 0.5 deg tolerance is not ok."""
    arm, db, p = hrp2_source
    reacher = Reacher(arm, p, ReachSettings(k=15))
    end = inside(arm, db.q[2][:, -1] + 0.1)
    rotation = arm.tip_rotation(end)
    asked = HandOrientation(quaternion=quaternion_of(rotation))
    result = reacher.solve(db.q0[2], arm.hand(end), orientation=asked)
    assert result.status == "ok"
    turned = Rotation.from_rotvec([0, 0, math.radians(1.0)]).as_matrix() @ rotation
    other = HandOrientation(quaternion=quaternion_of(turned))
    out = type("Out", (), {"x": result.alpha, "status": "converged", "iterations": 1})()
    paths = (result.q, result.hand, result.reference)
    again = reacher._result(db.q0[2], result.target, None, out, (True, False), paths, "gn", other)
    assert again.final_orientation_error_rad == pytest.approx(math.radians(1.0), abs=1e-9)
    assert again.status == "infeasible"


def test_a_refused_pose_never_reaches_the_solver(hrp2_source, monkeypatch):
    arm, _, p = hrp2_source
    reacher = Reacher(arm, p, ReachSettings(k=15))
    calls = []
    monkeypatch.setattr(reacher.gauss_newton, "solve", lambda *a, **k: calls.append(a))
    asked = HandOrientation(approach=[0, 0, -1])
    with pytest.raises(InputError, match="target with orientation"):
        reacher.solve(arm.rest_posture, np.array([2.0, 0.0, 0.0]), orientation=asked)
    assert calls == []


# ------------------------------------------------------------------------ other arms
@pytest.fixture(scope="module", params=sorted(ROBOTS))
def robot_source(request, arm_grid):
    """The session's ``small`` database of an example-robot-data arm and its primitives."""
    name = request.param
    out, _ = arm_grid(*ROBOTS[name])
    return robot(name), read_database(out), extract([out], k_max=15)


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.parametrize("kind", ["orientation", "approach"])
def test_example_robot_data_arms_reach_the_asked_orientation(robot_source, kind):
    arm, db, p = robot_source
    reacher = Reacher(arm, p, ReachSettings(k=15))
    check_answers(arm, reacher, grasp_tasks(arm, db, np.random.default_rng(10)), kind)


# ------------------------------------------------------------------------ the command
@pytest.mark.e2e
def test_cli_single_query_refusal_and_tasks(hrp2_source, small_grid, tmp_path):
    arm, db, p = hrp2_source
    prims = tmp_path / "p.h5"
    run = primopt("extract", small_grid(30), prims, "--k-max", 15)
    assert run.returncode == 0, run.stderr
    end = inside(arm, db.q[3][:, -1] + 0.1)
    quat = quaternion_of(full_model_rotation(arm, end))
    q0, target = ",".join(map(str, db.q0[3])), ",".join(map(str, arm.hand(end)))
    base = ["reach", "--primitives", prims, f"--q0={q0}", f"--target={target}"]
    run = primopt(*base, f"--orientation={','.join(map(str, quat))}", "--json")
    assert run.returncode == 0, run.stderr
    answer = json.loads(run.stdout)
    assert answer["status"] == "ok" and answer["orientation"] == pytest.approx(quat)
    reached = full_model_rotation(arm, np.array(answer["q"][-1]))
    assert angle_from(quat, reached) <= math.radians(0.5)
    assert answer["final_orientation_error_rad"] == pytest.approx(
        angle_from(quat, reached), abs=1e-9
    )
    # a pose the wrist cannot take: one line, exit 2, before any solve
    far_target, far_quat, _ = hrp2_unreachable_orientation()
    run = primopt(
        "reach",
        "--primitives",
        prims,
        f"--q0={q0}",
        f"--target={','.join(map(str, far_target))}",
        f"--orientation={','.join(map(str, far_quat))}",
    )
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.count("\n") == 1 and "--orientation" in run.stderr, run.stderr
    # a tasks file: per-task keys, a bad task and a refused pose are error lines
    tasks = [
        {"q0": db.q0[3].tolist(), "target": arm.hand(end).tolist(), "orientation": quat},
        {"q0": db.q0[3].tolist(), "target": far_target.tolist(), "orientation": far_quat},
        {
            "q0": db.q0[3].tolist(),
            "target": arm.hand(end).tolist(),
            "approach": full_model_rotation(arm, end)[:, 2].tolist(),
            "orientation_tolerance_deg": 2.0,
        },
        {"q0": db.q0[3].tolist(), "target": arm.hand(end).tolist(), "orientation": [1, 1, 0, 0]},
    ]
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(tasks))
    run = primopt("reach", "--primitives", prims, "--tasks", path)
    assert run.returncode == 1
    lines = [json.loads(line) for line in run.stdout.splitlines()]
    assert [line["status"] for line in lines] == ["ok", "error", "ok", "error"]
    assert "--tasks[1].orientation" in lines[1]["error"] and "hand pose" in lines[1]["error"]
    assert lines[2]["orientation_tolerance_rad"] == pytest.approx(math.radians(2.0))
    assert "final_approach_error_rad" in lines[2]
    assert "--tasks[3].orientation" in lines[3]["error"]
    run = primopt(*base, "--orientation-tolerance", "2")
    assert run.returncode == 2 and "--orientation too" in run.stderr


def test_bench_orientation_tiny(hrp2_source):
    """The benchmark script on 3 tasks: every mode answered, ok within the tolerance."""
    from scriptfiles import load_script

    bench = load_script("bench_orientation")
    arm, db, p = hrp2_source
    reacher = Reacher(arm, p, ReachSettings(k=15))
    tasks = bench.grasp_tasks(arm, db, 1, 0.3, np.random.default_rng(0))[:3]
    rows = bench.bench_orientation(arm, reacher, tasks)
    assert set(rows) == {"position", "orientation", "approach"}
    for mode, row in rows.items():
        assert row["tasks"] == 3 and row["ok"] == 3, (mode, row)
        assert row["ratio_median"] > 0
    assert rows["orientation"]["max_angle_ok_deg"] <= 0.5
    assert rows["orientation"]["slerp_gap_deg_median"] >= 0


@pytest.mark.slow
def test_bench_orientation_optimum_tiny(hrp2_source):
    """The reach-against-optimum script on 2 tasks: both ok, the effort of an answer no less."""
    from scriptfiles import load_script

    from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer

    load_script("bench_orientation")  # the script it imports its tasks from
    bench = load_script("bench_orientation_optimum")
    arm, db, p = hrp2_source
    settings = OCPSettings(samples=db.q.shape[2])
    muscles = SynthesisConfig(settings=settings).resolved_muscles(arm)
    solvers = {
        "position": Synthesizer(arm, muscles, settings),
        "orientation": Synthesizer(arm, muscles, settings, orientation="orientation"),
    }
    tracker = Synthesizer(arm, muscles, settings, track_weight=1e6)
    tasks = bench.grasp_tasks(arm, db, 1, 0.3, np.random.default_rng(0))[:2]
    rows = bench.compare(Reacher(arm, p, ReachSettings(k=15)), solvers, tracker, tasks, 1.0)
    for mode, row in rows.items():
        assert row["tasks"] == 2 and row["both_ok"] == 2, (mode, row)
        assert row["joint_rmse_rad_median"] >= 0
        assert row["effort_ratio_median"] >= 0.99  # the optimum's effort is the least
    assert rows["orientation"]["max_orientation_error_deg"] <= 0.5


def test_a_tasks_orientation_keys():
    from primopt.reach.queries import task_orientation

    base = {"q0": [0.0] * 6, "target": [0.3, 0.0, -0.3]}
    assert task_orientation(0, base) is None
    asked = task_orientation(1, {**base, "approach": [0, 0, -2], "orientation_tolerance_deg": 3})
    assert asked.kind == "approach" and asked.name == "--tasks[1].approach"
    np.testing.assert_allclose(asked.approach, [0, 0, -1])
    assert asked.tolerance_rad == pytest.approx(math.radians(3))
    assert asked.target_name == "--tasks[1].target"
    whole = task_orientation(2, {**base, "orientation": [0, 1, 0, 0]})
    assert whole.tolerance_rad == pytest.approx(math.radians(0.5))
    with pytest.raises(InputError, match=r"--tasks\[3\].orientation_tolerance_deg: .*too"):
        task_orientation(3, {**base, "orientation_tolerance_deg": 1})
    with pytest.raises(InputError, match=r"--tasks\[4\].orientation_tolerance_deg"):
        task_orientation(4, {**base, "orientation": [1, 0, 0, 0], "orientation_tolerance_deg": "x"})
    with pytest.raises(InputError, match=r"--tasks\[5\].orientation: .*one of them"):
        task_orientation(5, {**base, "orientation": [1, 0, 0, 0], "approach": [0, 0, 1]})


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["orientation", "approach"])
def test_ipopt_hessian_with_orientation_rows_is_the_lagrangian_hessian(hrp2_source, kind):
    """The Hessian Ipopt is given, against CasADi's of the whole Lagrangian with the rows."""
    import casadi as ca

    from primopt.handpose import residual_expr

    arm, db, p = hrp2_source
    settings = ReachSettings(k=15, solver="ipopt")
    reacher = Reacher(arm, p, settings)
    end = inside(arm, db.q[4][:, -1] + 0.1)
    rotation = arm.tip_rotation(end)
    asked = HandOrientation(quaternion=quaternion_of(rotation))
    if kind == "approach":
        asked = HandOrientation(approach=rotation[:, 2])
    nlp = reacher._nlp_for(asked, settings.fallback_max_iter)
    m = asked.rows
    x = ca.MX.sym("x", 15)
    par = ca.MX.sym("p", len(reacher.parameters(db.q0[0], db.target[0])))
    pose = ca.MX.sym("pose", 9)
    q, ref = reacher._path(x, par)
    f = ca.sum2(ca.sqrt(ca.sum1((arm.fk.map(q.shape[1])(q) - ref) ** 2) + settings.eps**2))
    f += ca.dot(ca.DM(reacher.prior_scale), (x - par[-15:]) ** 2)
    lam_f, lam_c = ca.MX.sym("lam_f"), ca.MX.sym("lam_c", 3 + m)
    rows = residual_expr(kind, arm.fk_rotation(q[:, -1]), ca.reshape(pose, 3, 3))
    terminal = ca.vertcat(arm.fk(q[:, -1]) - par[arm.n : arm.n + 3], rows)
    lagrangian = lam_f * f + ca.dot(lam_c, terminal)
    whole = ca.Function("whole", [x, par, pose, lam_f, lam_c], [ca.hessian(lagrangian, x)[0]])
    rng = np.random.default_rng(12)
    size = min(nlp._solvers)
    given = nlp._solvers[size].get_function("nlp_hess_l")
    alpha = np.array(p.coefficients[4, :15]) + rng.normal(0, 0.3, 15)
    values = [alpha, reacher.parameters(db.q0[4], arm.hand(end)), asked.parameters]
    lam = [rng.uniform(0.5, 2.0), rng.normal(0, 1, 3 + m)]
    rows_data = rng.normal(0, 1, size * 15)
    lam_g = np.concatenate([rng.normal(0, 1, size), lam[1]])
    p_all = np.concatenate([values[1], values[2], rows_data])
    h = np.array(ca.densify(given(alpha, p_all, lam[0], lam_g)))
    expected = np.array(whole(*values, *lam))
    np.testing.assert_allclose(
        np.triu(h), np.triu(expected), rtol=1e-9, atol=1e-9 * np.abs(expected).max()
    )
