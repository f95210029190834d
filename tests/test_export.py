"""primopt export: timed joint trajectories with torques, their limits and their files."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from clirun import primopt

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import DatabaseError, InputError
from primopt.robot.export import (
    Timing,
    arm_limits,
    export,
    read_movements,
    read_trajectories,
    torques,
    write_trajectories,
)
from primopt.robot.replay import mujoco_model


def test_hrp2_limits_come_from_the_urdf():
    arm = ArmModel.bundled()
    limits = arm_limits(arm, [20.0])
    np.testing.assert_array_equal(limits.velocity, 3.0)
    np.testing.assert_array_equal(limits.effort, [100, 100, 100, 100, 50, 50])
    np.testing.assert_array_equal(limits.acceleration, 20.0)
    np.testing.assert_array_equal(limits.lower, arm.lower)
    assert np.all(np.isinf(arm_limits(arm).acceleration))
    with pytest.raises(InputError, match="max-acc"):
        arm_limits(arm, [1.0, 2.0])


def test_torques_with_gravity_match_mujocos_inverse_dynamics(hrp2_db):
    """pinocchio's RNEA + damping on the arm with gravity vs MuJoCo's mj_inverse of the URDF."""
    arm, (tr,) = export(hrp2_db, Timing(rate=100, duration=2.0), movements="3")
    assert arm.gravity
    model = mujoco_model(arm)
    data = mujoco.MjData(model)
    for k in range(0, len(tr.t), 20):
        data.qpos[:], data.qvel[:], data.qacc[:] = tr.q[k], tr.qd[k], tr.qdd[k]
        mujoco.mj_inverse(model, data)
        np.testing.assert_allclose(tr.tau[k], data.qfrc_inverse, atol=1e-9)
    # the gravity part is most of it when slow: not a zero-gravity torque
    still = torques(arm, tr.q[:1], 0 * tr.qd[:1], 0 * tr.qdd[:1])
    assert np.abs(still).max() > 1.0


def test_export_keeps_the_path_and_the_duration(hrp2_db):
    db = read_database(hrp2_db)
    _, (tr,) = export(hrp2_db, Timing(rate=100, duration=2.0), movements="5")
    k = int(np.flatnonzero(db.index == 5)[0])
    assert tr.t[-1] == 2.0 and len(tr.t) == 201
    np.testing.assert_allclose(tr.q[0], db.q[k][:, 0], atol=1e-12)
    np.testing.assert_allclose(tr.q[-1], db.q[k][:, -1], atol=1e-12)
    np.testing.assert_allclose(tr.qd[[0, -1]], 0.0, atol=1e-12)
    # the samples of the database at 2x their time: the spline goes through them
    s = np.interp(2 * db.t[k], tr.t, np.arange(len(tr.t)))
    on_grid = np.isclose(s, np.round(s), atol=1e-9)
    idx = np.round(s[on_grid]).astype(int)
    np.testing.assert_allclose(tr.q[idx], db.q[k][:, on_grid].T, atol=1e-12)
    assert tr.report["time_scale"] == 2.0 and tr.within_limits


def test_fit_limits_gives_the_shortest_duration_within_them(hrp2_db):
    _, trs = export(hrp2_db, Timing(rate=100, fit_limits=True, max_acc=(20.0,)), "0-3")
    for tr in trs:
        r = tr.report
        assert r["within_limits"] and r["duration_s"] == r["fit_duration_s"]
        assert np.abs(tr.qd).max() <= 3.0 and np.abs(tr.qdd).max() <= 20.0
        _, (faster,) = export(
            hrp2_db,
            Timing(rate=100, duration=r["duration_s"] - 0.01, max_acc=(20.0,)),
            str(tr.movement),
        )
        assert not faster.within_limits


@pytest.mark.e2e
@pytest.mark.parametrize("fmt", ["csv", "json", "npz"])
def test_the_exported_files_read_back_equal(hrp2_db, tmp_path, fmt):
    out = tmp_path / f"traj.{fmt}"
    run = primopt(
        "export",
        str(hrp2_db),
        "--movements",
        "2,7",
        "--rate",
        "100",
        "--duration",
        "2",
        str(out),
        "--quiet",
    )
    assert run.returncode == 0, run.stderr
    _, expected = export(hrp2_db, Timing(rate=100, duration=2.0), "2,7")
    back = read_trajectories(out)
    assert [tr.movement for tr in back] == [2, 7]
    for a, b in zip(expected, back, strict=True):
        assert a.joint_names == b.joint_names
        np.testing.assert_array_equal(a.t, b.t)  # 100 Hz: times exact to the nanosecond too
        for name in ("q", "qd", "qdd", "tau"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    if fmt == "csv":
        header = out.read_text().splitlines()[0].split(",")
        assert header[:3] == ["movement", "time", "position_R_SHOULDER_P"]
        assert header[-1] == "effort_R_WRIST_P"
    if fmt == "json":
        body = json.loads(out.read_text())
        message = body["trajectories"][0]["joint_trajectory"]
        assert message["joint_names"][0] == "R_SHOULDER_P"
        assert set(message["points"][1]) == {
            "positions",
            "velocities",
            "accelerations",
            "effort",
            "time_from_start",
        }
        assert message["points"][1]["time_from_start"] == {"sec": 0, "nanosec": 10_000_000}
        assert body["model"]["name"] == "hrp2"
        assert body["trajectories"][0]["report"]["within_limits"] is True


@pytest.mark.e2e
def test_a_velocity_violation_is_reported_and_nothing_written(hrp2_db, tmp_path):
    out = tmp_path / "fast.csv"
    fast = ["export", hrp2_db, "--movements", 0, "--rate", 100, "--time-scale", 0.3, out]
    run = primopt(*fast, "--json")
    assert run.returncode == 1
    assert run.stderr.count("\n") == 1 and "velocity of R_ELBOW_P" in run.stderr
    report = json.loads(run.stdout.splitlines()[0])
    assert report["within_limits"] is False and report["velocity"]["ok"] is False
    assert report["velocity"]["min_margin"] < 0
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # written on request, and not clipped: the file's velocities break the limit
    run = primopt(*fast, "--allow-violations")
    assert run.returncode == 1 and "VIOLATED velocity of R_ELBOW_P" in run.stdout
    (tr,) = read_trajectories(out)
    assert np.abs(tr.qd).max() > 6.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rate", "0"], "--rate"),
        (["--rate", "abc"], "--rate"),
        (["--rate", "20000"], "--rate"),
        (["--rate", "100", "--movements", "99"], "selection"),
        (["--rate", "100", "--movements", "1-"], "selection"),
        (["--rate", "100", "--duration", "1", "--fit-limits"], "not allowed with"),
        (["--rate", "100", "--max-acc", "1,2"], "--max-acc"),
        (["--rate", "100", "--max-acc", "-1"], "--max-acc"),
        (["--rate", "100", "--duration", "100"], "--duration"),
        (["--rate", "100", "--format", "xml"], "--format"),
    ],
)
@pytest.mark.e2e
def test_bad_input_is_one_line_exit_2_and_no_file(hrp2_db, tmp_path, args, message):
    out = tmp_path / "out.csv"
    run = primopt("export", str(hrp2_db), *args, str(out))
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and message in run.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.e2e
def test_bad_files_are_one_line_exit_2(hrp2_db, tmp_path):
    for source, out in [
        (tmp_path / "missing.h5", tmp_path / "a.csv"),
        (hrp2_db, tmp_path / "no" / "a.csv"),
        (hrp2_db, tmp_path / "a.txt"),
    ]:
        run = primopt("export", str(source), "--rate", "100", str(out))
        assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
        assert run.stderr.startswith("primopt: error: ") or "error:" in run.stderr
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(DatabaseError):
        read_trajectories(tmp_path / "missing.json")


def reach_file(db, arm: ArmModel, path):
    """A reach-result JSON holding movement 4 of ``db`` as made on ``arm`` (its identity)."""
    result = {
        "status": "ok",
        "q": db.q[4].T.tolist(),
        "hand": db.hand[4].T.tolist(),
        "reference": db.hand[4].T.tolist(),
        "duration": 1.0,
        "model": arm.identity(),
    }
    path.write_text(json.dumps(result))
    return path


def test_reach_results_export_with_their_arm(hrp2_db, tmp_path):
    """A reach-result JSON (its ``model`` key names the arm) exports like a database movement."""
    db = read_database(hrp2_db)
    source = reach_file(db, ArmModel.bundled(), tmp_path / "reach.json")
    _, (from_reach,) = export(source, Timing(rate=200, time_scale=2.0))
    _, (from_db,) = export(hrp2_db, Timing(rate=200, time_scale=2.0), str(int(db.index[4])))
    assert from_reach.movement == 0
    np.testing.assert_allclose(from_reach.q, from_db.q, atol=1e-12)
    np.testing.assert_allclose(from_reach.tau, from_db.tau, atol=1e-9)


def test_write_refuses_joint_names_that_break_a_csv(tmp_path, hrp2_db):
    arm, (tr,) = export(hrp2_db, Timing(rate=100), "0")
    bad = type(tr)(tr.movement, tr.t, tr.q, tr.qd, tr.qdd, tr.tau, ("a,b",) * arm.n)
    with pytest.raises(InputError, match="joint name"):
        write_trajectories([bad], tmp_path / "x.csv", "csv", arm)
    assert list(tmp_path.iterdir()) == []


def placeholder_ur5(folder):
    """A UR5 whose URDF velocity limits are placeholders (100 rad/s), and a 1 s movement on it.

    The movement is a rest-to-rest minimum-jerk path of 100 samples (a reach result file).
    """
    import importlib.metadata
    import re
    from pathlib import Path

    robots = Path(
        importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"
        )
    )
    urdf = folder / "ur5_placeholders.urdf"
    text = (robots / "ur_description/urdf/ur5_robot.urdf").read_text()
    urdf.write_text(re.sub(r'velocity="[0-9.]+"', 'velocity="100"', text))
    arm = ArmModel(urdf, "tool0")
    s = np.linspace(0.0, 1.0, 100)
    start = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])
    goal = np.array([0.24, -1.02, 0.82, -0.71, 0.51, 0.15])
    q = start + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, goal - start)
    hand = [np.asarray(arm.hand(x)).ravel()[:3].tolist() for x in q]
    result = {"status": "ok", "q": q.tolist(), "hand": hand, "reference": hand, "duration": 1.0}
    source = folder / "reach.json"
    source.write_text(json.dumps({**result, "model": arm.identity()}))
    return arm, source


def test_only_the_ok_answers_of_reach_results_are_movements_to_run(tmp_path):
    """An ``infeasible`` or ``failed`` answer is left out, refused when named, never run."""
    arm, source = placeholder_ur5(tmp_path)
    good = json.loads(source.read_text())
    answers = [{**good, "status": status} for status in ("infeasible", "ok", "failed")]
    source.write_text("\n".join(json.dumps(a) for a in answers))
    _, chosen = read_movements(source)
    assert [m.index for m in chosen] == [1] and chosen[0].status == "ok"
    with pytest.raises(InputError, match="--movements"):
        read_movements(source, "0")
    source.write_text(json.dumps(answers[2]))
    with pytest.raises(DatabaseError, match="no reach answer `ok`"):
        read_movements(source)


def test_fit_limits_on_placeholder_velocity_limits_keeps_effort_at_10_khz(tmp_path):
    """The issue's case: a fit at the samples gave one period, two samples at rest."""
    arm, source = placeholder_ur5(tmp_path)
    effort = np.asarray(arm.model.effortLimit)
    durations = {}
    for rate in (100, 500, 2000):
        _, (tr,) = export(source, Timing(rate=rate, fit_limits=True))
        r = tr.report
        assert r["within_limits"] and r["fit_limited_by"] == "effort", r["violations"]
        assert r["placeholder_limits"] == list(arm.joint_names)
        durations[rate] = r["duration_s"]
        # the same timed path at 10 kHz: every sample within the effort limits
        _, (dense,) = export(source, Timing(rate=10_000, duration=r["duration_s"]))
        assert np.all(np.abs(dense.tau) <= effort * (1 + 1e-9))
        # one period shorter breaks them, at the dense samples themselves
        _, (faster,) = export(source, Timing(rate=10_000, duration=r["duration_s"] - 1 / rate))
        assert np.any(np.abs(faster.tau) > effort)
    assert durations[100] > 0.05  # not one period: the effort limits set it
    assert max(durations.values()) - min(durations.values()) <= 1 / 100 + 1e-12
    assert durations[2000] <= durations[500] + 1 / 2000 + 1e-12


@pytest.mark.e2e
def test_placeholder_limits_are_named_in_one_warning_line(tmp_path):
    _, source = placeholder_ur5(tmp_path)
    run = primopt("export", source, "--rate", 500, "--fit-limits", tmp_path / "out.csv")
    assert run.returncode == 0, run.stderr
    assert run.stderr.count("\n") == 1 and "warning" in run.stderr
    assert "shoulder_pan_joint" in run.stderr and "placeholders" in run.stderr


def test_a_reach_answer_on_a_position_limit_exports(hrp2_db, tmp_path):
    """A real reach answer held by R_SHOULDER_R's upper limit: its spline keeps the limit.

    The reach's rows keep the spline between samples inside the limits; with the sample
    rows alone, the same query's spline overshoots, and export repairs it.
    """
    from dataclasses import replace

    from primopt.arm import ArmModel as Arm
    from primopt.primitives import load_primitives
    from primopt.reach.reacher import Reacher, ReachSettings
    from primopt.robot.timing import POSITION_ATOL, JointPath

    primitives = tmp_path / "p.h5"
    assert primopt("extract", hrp2_db, primitives, "--k-max", 8).returncode == 0
    answer = tmp_path / "reach.json"
    q0, target = "-0.1882,0.1645,-0.3558,-0.4514,-0.1882,-0.0767", "0.2582,-0.0303,-0.3244"
    run = primopt("reach", "--primitives", primitives, "--q0", q0, "--target", target, "--json")
    assert run.returncode == 0, run.stderr
    reached = json.loads(run.stdout)
    q = np.array(reached["q"])
    arm = Arm.bundled()
    plain = JointPath(np.linspace(0, 1, len(q)), q).peaks()
    assert q[:, 1].max() > arm.upper[1] - 1e-4  # the case: it presses against the limit
    assert plain["max"][1] <= arm.upper[1] + POSITION_ATOL  # and its spline keeps it
    assert reached["path_repaired_joints"] == [] and reached["path_limit_margin_rad"] >= 0
    answer.write_text(run.stdout)
    _, (kept,) = export(answer, Timing(rate=100))
    assert kept.report["within_limits"] and kept.report["repaired_joints"] == {}
    # the sample rows alone (the reach before its spline rows): the spline overshoots
    reacher = Reacher(arm, load_primitives(primitives), ReachSettings(k=8))
    reacher.data = replace(reacher.data, path=None)
    start, goal = (np.array(v.split(","), dtype=float) for v in (q0, target))
    bare = reacher.solve(start, goal)
    q = bare.q
    plain = JointPath(np.linspace(0, 1, len(q)), q).peaks()
    assert bare.status == "ok" and plain["max"][1] > arm.upper[1] + POSITION_ATOL
    answer.write_text(json.dumps({**bare.to_dict(), "duration": 1.0, "model": arm.identity()}))
    out = tmp_path / "out.csv"
    run = primopt("export", answer, "--rate", 100, out, "--json")
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["within_limits"] and "R_SHOULDER_R" in report["repaired_joints"]
    (tr,) = read_trajectories(out)
    assert tr.q[:, 1].max() <= arm.upper[1] + POSITION_ATOL
    # the path still passes through the answer's samples (1 s, 100 samples: every 1/99 s)
    _, (again,) = export(answer, Timing(rate=99, duration=1.0))
    np.testing.assert_allclose(again.q, q, atol=1e-12)


def test_position_advice_says_timing_cannot_help(hrp2_db, tmp_path):
    """A path whose samples leave a limit: the advice does not say 'slow down'."""
    db = read_database(hrp2_db)
    arm = ArmModel.bundled()
    q = db.q[0].T.copy()
    q[:, 3] += arm.upper[3] + 0.01 - q[:, 3].max()  # R_ELBOW_P 0.01 rad beyond its upper limit
    hand = [np.asarray(arm.hand(x)).ravel()[:3].tolist() for x in q]
    source = tmp_path / "reach.json"
    body = {"status": "ok", "q": q.tolist(), "hand": hand, "reference": hand, "duration": 1.0}
    source.write_text(json.dumps({**body, "model": arm.identity()}))
    for extra in ([], ["--fit-limits"]):
        run = primopt("export", source, "--rate", 100, *extra, tmp_path / "o.csv")
        assert run.returncode == 1
        assert "VIOLATED position of R_ELBOW_P" in run.stdout
        assert "no timing changes the path" in run.stderr and "slow down" not in run.stderr
        run = primopt("replay", source, "--rate", 100, *extra)
        assert run.returncode == 1 and "no timing changes the path" in run.stderr
        assert "--fit-limits gives" not in run.stderr


def test_an_acceleration_fit_beyond_60_s_names_acceleration(hrp2_db, tmp_path):
    run = primopt(
        "export",
        hrp2_db,
        "--movements",
        0,
        "--rate",
        100,
        "--fit-limits",
        "--max-acc",
        1e-5,
        tmp_path / "o.csv",
        "--json",
    )
    assert run.returncode == 1
    report = json.loads(run.stdout.splitlines()[0])
    assert report["violations"][0].startswith("acceleration: ")
    assert report["fit_limited_by"] == "acceleration" and "effort" not in run.stderr


def test_a_reach_result_whose_urdf_moved_exports_and_replays_with_model(hrp2_db, tmp_path):
    """``--model`` on export and replay: the file's arm elsewhere, checked against its joints."""
    db = read_database(hrp2_db)
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(ArmModel.bundled().urdf_path.read_text())
    source = reach_file(db, ArmModel.from_spec(str(urdf), tip_frame="palm"), tmp_path / "r.json")
    moved = tmp_path / "moved.urdf"
    urdf.rename(moved)
    lost = primopt("export", source, "--rate", 100, tmp_path / "lost.csv")
    assert lost.returncode == 2 and "pass --model" in lost.stderr
    assert len(lost.stderr.strip().splitlines()) == 1
    out = tmp_path / "found.csv"
    found = primopt("export", source, "--rate", 100, "--model", moved, "--tip-frame", "palm", out)
    assert found.returncode == 0, found.stderr
    (written,) = read_trajectories(out)
    _, (reference,) = export(hrp2_db, Timing(rate=100, duration=1.0), str(int(db.index[4])))
    np.testing.assert_allclose(written.q, reference.q, atol=1e-12)
    replayed = primopt(
        "replay", source, "--rate", 100, "--model", moved, "--tip-frame", "palm", "--json"
    )
    assert replayed.returncode == 0, replayed.stderr
    assert json.loads(replayed.stdout)["ok"] is True
    short = primopt(  # a five-joint chain of the same URDF: not the results' layout
        "export",
        source,
        "--rate",
        100,
        "--model",
        moved,
        "--tip-frame",
        "wrist_yaw_link",
        tmp_path / "short.csv",
    )
    assert short.returncode == 2 and "was made for joints" in short.stderr
    assert not (tmp_path / "short.csv").exists()
