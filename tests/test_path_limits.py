"""The joint limits on the spline a robot runs: velocity limits at the asked duration, angles
between samples, both solvers; checked on the exported trajectory by finite differences."""

from __future__ import annotations

import copy
import json
import re
from dataclasses import replace

import numpy as np
import pytest
from clirun import primopt
from test_orientation import ROBOTS

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.files import database_arm
from primopt.jointpath import POSITION_ATOL, JointPath, hull_maps
from primopt.primitives import extract
from primopt.reach.path_limits import path_check
from primopt.reach.queries import answer
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.robot.export import Timing, export

#: The Panda query (database task 10, shifted) and a duration its free answer is too fast for.
TASK, SHIFT, DURATION = 10, np.array([0.03, -0.02, 0.01]), 0.8
#: Control rate of the exported trajectories the finite differences read, Hz.
RATE = 1000.0


@pytest.fixture(scope="module")
def panda(arm_grid):
    """The Panda (URDF velocity limits 2.175-2.61 rad/s), its small-grid database, primitives."""
    out, _ = arm_grid(*ROBOTS["panda"])
    db = read_database(out)
    return database_arm(db, str(out), None), db, extract([out], k_max=15)


def reacher_of(arm, p, solver: str) -> Reacher:
    return Reacher(arm, p, ReachSettings(k=8, solver=solver, ipopt_compile=False, fallback=False))


def exported_speeds(arm: ArmModel, reply: dict, tmp_path) -> tuple[np.ndarray, dict]:
    """The largest |finite difference| per joint (n,) rad/s of the answer exported at RATE.

    A difference quotient over one period is the mean velocity there, so it never exceeds the
    peak speed: it keeps a limit the path keeps, and comes within O(1/RATE^2) of a peak.
    """
    path = tmp_path / "answer.json"
    path.write_text(json.dumps(reply) + "\n")
    _, (trajectory,) = export(path, Timing(rate=RATE))
    return np.abs(np.diff(trajectory.q, axis=0)).max(axis=0) * RATE, trajectory.report


def test_the_hull_bounds_the_spline_and_is_tight_on_smooth_paths_from_rest_to_rest():
    rng = np.random.default_rng(0)
    position, velocity = hull_maps(21, 2)
    s = np.linspace(0.0, 1.0, 21)
    rest = 10 * s**3 - 15 * s**4 + 6 * s**5  # from rest to rest, as the executed paths
    smooth = np.stack([rest, 0.5 - rest**2, np.sin(2.0 * rest)], axis=1)
    for q in (np.cumsum(rng.normal(size=(21, 3)), axis=0), smooth):
        path = JointPath(s, q)  # no limits: the unrepaired spline
        fine = np.linspace(0.0, 1.0, 20001)
        values, speeds = path.spline(fine), np.abs(path.spline(fine, nu=1))
        top = np.maximum((position @ q).max(axis=0), q.max(axis=0))
        bottom = np.minimum((position @ q).min(axis=0), q.min(axis=0))
        assert np.all(values.max(axis=0) <= top + 1e-12)
        assert np.all(values.min(axis=0) >= bottom - 1e-12)
        assert np.all(speeds.max(axis=0) <= np.abs(velocity @ q).max(axis=0) + 1e-12)
    peaks = JointPath(s, smooth).peaks()
    np.testing.assert_allclose(np.abs(velocity @ smooth).max(axis=0), peaks["velocity"], rtol=5e-3)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["gn", "ipopt"])
def test_velocity_rows_keep_the_limits_an_answer_without_them_breaks(panda, solver, tmp_path):
    arm, db, p = panda
    reacher = reacher_of(arm, p, solver)
    q0, target = db.q0[TASK], db.target[TASK] + SHIFT
    free = reacher.solve(q0, target)  # no duration: no velocity rows
    reply = {**free.to_dict(), "duration": DURATION, "model": arm.identity()}
    speeds, report = exported_speeds(arm, reply, tmp_path)
    assert free.status == "ok" and np.any(speeds > arm.velocity_limit)  # the case is real
    assert not report["within_limits"]

    task = {"q0": q0.tolist(), "target": target.tolist(), "duration": DURATION}
    reply = answer(reacher, 0, task, arm.identity())
    assert reply["status"] == "ok", reply.get("limits_failure")
    speeds, report = exported_speeds(arm, reply, tmp_path)
    assert np.all(speeds <= arm.velocity_limit), speeds / arm.velocity_limit
    assert report["within_limits"], report["violations"]
    ratio = speeds / arm.velocity_limit
    assert reply["velocity_ratio"] <= 1.0
    assert reply["velocity_ratio"] == pytest.approx(ratio.max(), abs=1e-3)  # the check's peak
    assert reply["velocity_worst_joint"] == arm.joint_names[int(np.argmax(ratio))]
    assert reply["limits_failure"] is None and reply["path_repaired_joints"] == []


@pytest.mark.slow
def test_a_duration_no_answer_keeps_is_not_ok_and_names_the_joint_and_the_shortest(panda):
    arm, db, p = panda
    reacher = reacher_of(arm, p, "gn")
    q0, target = db.q0[TASK], db.target[TASK] + SHIFT
    result = reacher.solve(q0, target, duration=0.2)
    assert result.status != "ok"
    failure = result.path_limits["limits_failure"]
    # the answer without the velocity rows is the free one (no balance: nothing else moves)
    free = path_check(arm, reacher.solve(q0, target).q, 0.2)
    name = arm.joint_names[free.worst]
    assert failure.startswith("no answer keeps the joint velocity limits")
    assert f"velocity of {name}: " in failure
    assert f"limit {arm.velocity_limit[free.worst]:.4g} rad/s" in failure
    said = re.search(r"the shortest duration within the velocity limits: ([0-9.]+) s", failure)
    shortest = float(said[1])
    assert shortest == pytest.approx(free.shortest_s, rel=1e-3) and shortest > 0.2
    # at that duration the free answer keeps every velocity limit (export's rule)
    assert path_check(arm, reacher.solve(q0, target).q, free.shortest_s * 1.0001).velocity_ok


@pytest.fixture(scope="module")
def hrp2(small_grid):
    out = small_grid(30)
    return read_database(out), extract([out], k_max=15)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["gn", "ipopt"])
def test_position_rows_keep_the_spline_inside_the_limits_between_samples(hrp2, solver):
    """A start on a joint limit: without the rows the spline crosses it between samples.

    The query: the first of test_reach's pressing queries (a start put on a joint's lower
    limit) whose answer without the rows crosses a limit between samples (the sixth for both
    solvers when this was written; GN's curvature term moved that one's answer without the
    rows off the limit, and the second crosses by 0.2 mrad)."""
    arm, (db, p) = ArmModel.bundled(), hrp2
    rng = np.random.default_rng(3)
    reacher = Reacher(arm, p, ReachSettings(k=8, solver=solver, ipopt_compile=False))
    bare = copy.copy(reacher)
    bare.data = replace(reacher.data, path=None)  # the sample rows alone

    def crossing(result) -> float:
        peaks = JointPath(np.linspace(0.0, 1.0, len(result.q)), result.q).peaks()  # unrepaired
        return float(max(np.max(arm.lower - peaks["min"]), np.max(peaks["max"] - arm.upper)))

    slow = 5.0  # s: a duration the velocity limits do not bind
    for _ in range(12):
        k, h = int(rng.integers(len(db.q0))), int(rng.integers(arm.n))
        target = db.target[k] + rng.uniform(-0.05, 0.05, 3)
        q0 = db.q0[k].copy()
        q0[h] = arm.lower[h]
        without = bare.solve(q0, target, duration=slow)
        if without.status == "ok" and crossing(without) > POSITION_ATOL:
            break  # export would repair its spline
    else:
        pytest.fail("none of the queries crosses a limit between samples without the rows")
    within = reacher.solve(q0, target, duration=slow)
    assert within.status == "ok"
    assert without.path_limits["path_repaired_joints"]
    assert crossing(within) <= POSITION_ATOL
    assert within.path_limits["path_repaired_joints"] == []
    assert within.path_limits["path_limit_margin_rad"] >= -POSITION_ATOL


@pytest.mark.slow
def test_the_command_says_why_in_one_line_and_exits_1(arm_grid, tmp_path):
    out, _ = arm_grid(*ROBOTS["panda"])
    db, prims = read_database(out), tmp_path / "p.h5"
    primopt("extract", out, prims, "--k-max", "15", check=True)
    q0 = ",".join(str(v) for v in db.q0[TASK])
    target = ",".join(str(v) for v in db.target[TASK] + SHIFT)
    query = ["reach", "--primitives", prims, "--q0", q0, "--target", target, "--k", "8"]
    run = primopt(*query, "--duration", "0.2", "--json")
    assert run.returncode == 1
    reply = json.loads(run.stdout)
    assert reply["status"] != "ok" and reply["limits_failure"]
    assert run.stderr.strip().splitlines()[-1] == f"primopt: error: {reply['limits_failure']}"
    slow = primopt(*query, "--duration", "2", "--json")  # the same query, slow enough
    assert slow.returncode == 0, slow.stderr
    kept = json.loads(slow.stdout)
    assert kept["status"] == "ok" and kept["velocity_ratio"] <= 1.0 and not kept["limits_failure"]
