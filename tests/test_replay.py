"""primopt replay: the exported trajectories tracked in MuJoCo, on every arm.

MuJoCo parses the URDF itself, so its mass matrix, gravity torques and hand position are an
independent reference for pinocchio's (the arm's) at random postures.
"""

from __future__ import annotations

import json
import warnings
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import rerun as rr
from clirun import primopt
from test_own_arm import ROBOTS, robot

from primopt.arm import ArmModel
from primopt.errors import InputError, ModelError
from primopt.robot.export import Timing, Trajectory, export, gravity_arm, torques
from primopt.robot.replay import (
    DIVERGENCE_BOUND_RAD,
    hand_position,
    mass_matrix,
    mujoco_model,
    physics_step,
    replay,
    stiffest_mode,
)
from primopt.viz.entities import part


def arms() -> dict[str, ArmModel]:
    out = {"hrp2": ArmModel.bundled()}
    out.update({name: robot(name) for name in ROBOTS})
    # the Panda's fingers locked half open: locked joints at a value other than 0
    out["panda_fingers"] = robot(
        "panda", locked={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.03}
    )
    return out


ARMS = arms()


def postures(arm: ArmModel, rng: np.random.Generator, count: int) -> np.ndarray:
    low = np.maximum(arm.lower, -np.pi)
    high = np.minimum(arm.upper, np.pi)
    return rng.uniform(low, high, size=(count, arm.n))


@pytest.mark.parametrize("name", sorted(ARMS))
def test_mujoco_loads_the_same_arm(name):
    arm = ARMS[name]
    g = gravity_arm(arm)
    model = mujoco_model(arm)
    data = mujoco.MjData(model)
    assert model.nu == arm.n and model.nv == arm.n
    assert [model.joint(i).name for i in range(model.njnt)] == arm.joint_names
    np.testing.assert_allclose(model.dof_damping, arm.damping)
    effort = np.asarray(arm.model.effortLimit)
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], effort)
    rng = np.random.default_rng(7)
    for q in postures(arm, rng, 4):
        data.qpos[:], data.qvel[:] = q, 0.0
        mujoco.mj_forward(model, data)
        m_pin = pin.crba(g.model, g.data, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        np.testing.assert_allclose(mass_matrix(model, data), m_pin, atol=1e-10)
        np.testing.assert_allclose(data.qfrc_bias, g.gravity_torque(q), atol=1e-9)
        np.testing.assert_allclose(hand_position(model, data, arm), arm.hand(q), atol=1e-12)


def test_locked_joints_are_fixed_in_mujoco():
    arm = ARMS["panda_fingers"]
    model = mujoco_model(arm)
    names = [model.joint(i).name for i in range(model.njnt)]
    assert "panda_finger_joint1" not in names
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    # the finger's body sits at its locked opening: 0.02 m from the hand along its axis
    f1 = data.xpos[model.body("panda_leftfinger").id]
    f2 = data.xpos[model.body("panda_rightfinger").id]
    assert abs(np.linalg.norm(f1 - f2) - 0.05) < 1e-9


def min_jerk_trajectory(arm: ArmModel, duration: float, rate: float) -> Trajectory:
    """A rest-to-rest minimum-jerk joint move of 0.3 rad (inward from the nearer limit)."""
    q0 = arm.rest_posture
    step = np.where(np.isfinite(arm.upper) & (arm.upper - q0 < 0.35), -0.3, 0.3)
    t = np.arange(round(duration * rate) + 1) / rate
    s = t / duration
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    d1 = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    d2 = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    q = q0 + shape[:, None] * step
    qd, qdd = d1[:, None] * step, d2[:, None] * step
    tau = torques(gravity_arm(arm), q, qd, qdd)
    return Trajectory(0, t, q, qd, qdd, tau, tuple(arm.joint_names))


@pytest.mark.parametrize("name", sorted(ARMS))
def test_computed_torque_tracks_on_every_arm(name):
    arm = ARMS[name]
    tr = min_jerk_trajectory(arm, 2.0, 100.0)
    result = replay(arm, tr, controller="computed-torque")
    m = result.metrics
    assert m["final_hand_error_m"] <= 5e-3, m
    assert m["joint_max_error_rad"] <= 0.01, m
    assert m["saturation_s"] == 0.0


def test_hrp2_database_movement_slowed_to_2s_tracks_within_5mm(hrp2_db):
    """The issue's acceptance: computed torque, final hand error <= 5 mm (measured ~0.01 mm)."""
    arm, trs = export(hrp2_db, Timing(rate=100, duration=2.0), movements="0-3")
    for tr in trs:
        assert tr.within_limits
        ct = replay(arm, tr, controller="computed-torque").metrics
        assert ct["final_hand_error_m"] <= 5e-3, ct
        assert ct["hand_rms_error_m"] <= 5e-3 and ct["saturation_s"] == 0.0
        pd = replay(arm, tr, controller="pd").metrics
        assert pd["final_hand_error_m"] <= 5e-3, pd
        # the model-based controller tracks better than PD with gravity compensation
        assert ct["joint_rms_error_rad"] < pd["joint_rms_error_rad"]


def test_saturation_is_measured_when_the_plan_needs_more_than_the_effort_limits():
    arm = ARMS["hrp2"]
    # an HRP-2 whose shoulder and elbow motors give 2 N*m: gravity alone needs more
    text = arm.spec.urdf.replace('effort="100"', 'effort="2"')
    from dataclasses import replace as dc_replace

    weak = dc_replace(arm.spec, urdf=text).load()
    tr = min_jerk_trajectory(weak, 2.0, 100.0)
    assert np.abs(tr.tau[:, :4]).max() > 2.0
    result = replay(weak, tr, controller="computed-torque")
    m = result.metrics
    # the arm falls: saturated all the while, until it strays 0.5 rad and the replay stops
    assert m["saturation_s"] >= m["simulated_s"] - 0.01 and m["saturation_s"] > 0.05
    assert not m["ok"] and "joint error" in m["failure"] and m["simulated_s"] < 2.0
    assert np.all(np.abs(result.applied[:, :4]) <= 2.0 + 1e-12)
    assert m["final_hand_error_m"] > 5e-3


def test_bad_controller_and_bandwidth_are_refused():
    arm = ARMS["hrp2"]
    tr = min_jerk_trajectory(arm, 1.0, 100.0)
    with pytest.raises(InputError, match="controller"):
        replay(arm, tr, controller="lqr")
    with pytest.raises(InputError, match="bandwidth"):
        replay(arm, tr, bandwidth=30.0)
    with pytest.raises(InputError, match="timestep"):
        replay(arm, tr, timestep=0.0)


def rrd_scalars(path) -> dict[str, np.ndarray]:
    """Each entity's ``Scalars`` of the .rrd file's recording, in time order."""
    reader = rr.chunk.RrdReader(path)
    (store,) = reader.recordings()
    assert store.application_id == "primopt"
    found: dict[str, list] = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names and "time" in batch.schema.names:
            times = batch.column("time").cast("int64").to_pylist()
            values = [v[0] for v in batch.column("Scalars:scalars").to_pylist()]
            found.setdefault(chunk.entity_path, []).extend(zip(times, values, strict=True))
    return {e: np.array([v for _, v in sorted(rows)]) for e, rows in found.items()}


@pytest.mark.e2e
def test_replay_command_line(hrp2_db, tmp_path):
    rrd, png = tmp_path / "r.rrd", tmp_path / "r.png"
    run = primopt(
        "replay",
        str(hrp2_db),
        "--movements",
        "3",
        "--rate",
        "100",
        "--duration",
        "2",
        "--json",
        "--rerun",
        str(rrd),
        "--plot",
        str(png),
    )
    assert run.returncode == 0, run.stderr
    info = json.loads(run.stdout)
    assert info["final_hand_error_m"] <= 5e-3 and info["controller"] == "computed-torque"
    # the numbers are those of movement 3 timed at 100 Hz over 2 s and tracked in MuJoCo ...
    arm, (tr,) = export(hrp2_db, Timing(rate=100.0, duration=2.0), movements="3")
    result = replay(arm, tr, model=mujoco_model(arm))
    assert tr.movement == 3 and tr.t[-1] == pytest.approx(2.0) and len(tr.t) == 201
    # ... recomputed here from the simulated and planned paths: the planned hand by pinocchio,
    # the simulated one MuJoCo's tip body (the hand of the simulated angles: the test below)
    error = result.q - result.q_planned
    hand_planned = np.array([arm.hand(q) for q in result.q_planned])
    np.testing.assert_allclose(result.hand_planned, hand_planned, atol=1e-9)
    hand_error = np.linalg.norm(result.hand - hand_planned, axis=1)
    saturated = np.any(np.abs(result.command) > result.effort, axis=1)
    expected = {
        "joint_rms_error_rad": np.sqrt(np.mean(error**2)),
        "joint_max_error_rad": np.abs(error).max(),
        "hand_rms_error_m": np.sqrt(np.mean(hand_error**2)),
        "final_hand_error_m": hand_error[-1],
        "saturation_s": np.count_nonzero(saturated[:-1]) * 0.01,
    }
    for key, value in expected.items():
        assert info[key] == pytest.approx(value, rel=1e-6, abs=1e-6), key
    np.testing.assert_allclose(result.q_planned, tr.q)
    assert 0 < info["joint_rms_error_rad"] <= info["joint_max_error_rad"]
    # the .rrd holds the same replay: each joint's simulated angle and the hand error over time
    logged = rrd_scalars(rrd)
    for h, name in enumerate(arm.joint_names):
        simulated = logged[f"/replay/3/joints/{part(name)}/simulated"]
        np.testing.assert_allclose(simulated, result.q[:, h])
    np.testing.assert_allclose(logged["/replay/3/hand_error_mm"], 1e3 * hand_error, atol=1e-3)
    assert info["ok"] is True and info["failure"] is None and 0 < info["timestep_s"] <= 1e-3
    assert png.read_bytes()[:4] == b"\x89PNG"
    bad = primopt("replay", str(hrp2_db), "--rate", "100", "--rerun", str(tmp_path / "x.txt"))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.png", "r.rrd"]


def test_the_simulated_hand_is_the_hand_of_the_simulated_angles():
    """No one-step lag: the hand is pinocchio's hand of the simulated angles, at every sample."""
    arm = ARMS["hrp2"]
    result = replay(arm, min_jerk_trajectory(arm, 1.0, 100.0))
    np.testing.assert_allclose(result.hand, [arm.hand(q) for q in result.q], atol=1e-6)


@pytest.mark.e2e
def test_a_replay_of_a_plan_that_breaks_the_limits_is_a_failure(hrp2_db):
    import json

    args = ["--movements", 0, "--rate", 100, "--duration", 0.1, "--json"]
    run = primopt("replay", hrp2_db, *args, timeout=300)
    assert run.returncode == 1 and run.stderr.count("\n") == 1 and "[0]" in run.stderr
    info = json.loads(run.stdout)
    assert info["within_limits"] is False and info["violations"]


# ------------------------------------------------------------- what the replay measures
def resimulate(arm: ArmModel, tr: Trajectory, command: np.ndarray, timestep: float, late=False):
    """An independent loop: ``command[k]`` held over period k, mj_step, then mj_forward.

    Returns the joint angles (N + 1, n) and the hand in the base frame (N + 1, 3) at the
    control times; ``late``: the hand read right after mj_step (the old, one-step-late way).
    """
    model = mujoco_model(arm, timestep=timestep)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = tr.q[0], tr.qd[0]
    mujoco.mj_forward(model, data)
    substeps = round(float(tr.t[1] - tr.t[0]) / timestep)
    tip, base = model.body(arm.tip_frame).id, model.body(arm.base_frame).id
    q, hand = [], []
    for k in range(len(tr.t)):
        q.append(data.qpos.copy())
        rotation = data.xmat[base].reshape(3, 3)
        hand.append(rotation.T @ (data.xpos[tip] - data.xpos[base]))
        if k == len(tr.t) - 1:
            break
        data.ctrl[:] = command[k]
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        if not late:
            mujoco.mj_forward(model, data)
    return np.array(q), np.array(hand)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_replay_errors_equal_an_independent_resimulation(name):
    arm = ARMS[name]
    tr = min_jerk_trajectory(arm, 2.0, 100.0)
    result = replay(arm, tr, controller="computed-torque")
    q, hand = resimulate(arm, tr, result.command, result.timestep)
    np.testing.assert_allclose(result.q, q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.hand, hand, rtol=0, atol=1e-12)
    error = np.linalg.norm(hand - arm.hand(tr.q), axis=1)
    m = result.metrics
    assert m["hand_rms_error_m"] == pytest.approx(np.sqrt(np.mean(error**2)), rel=1e-9)
    assert m["final_hand_error_m"] == pytest.approx(error[-1], rel=1e-9, abs=1e-15)
    assert m["joint_max_error_rad"] == pytest.approx(np.abs(q - tr.q).max(), rel=1e-9)
    # the hand one physics step late (read right after mj_step) is measurably different
    _, late = resimulate(arm, tr, result.command, result.timestep, late=True)
    assert np.abs(late - hand).max() > 1e-5


def suite_arms() -> dict[str, ArmModel]:
    """Every example-robot-data arm the suite uses, and TIAGo's (the stiffest, 7-DOF)."""
    out = dict(ARMS)
    out.update({name: robot(name) for name in ("romeo_right_arm", "g1_right_arm")})
    out["tiago"] = tiago()
    return out


def tiago(**kw) -> ArmModel:
    """TIAGo's arm (7-DOF): its base antennas' inertias are not positive definite."""
    from test_own_arm import ROBOTS_DIR

    return ArmModel(ROBOTS_DIR / "tiago_description/robots/tiago.urdf", "arm_7_link", **kw)


SUITE = suite_arms()


@pytest.mark.parametrize("name", sorted(SUITE))
def test_pd_at_the_defaults_is_stable_on_every_arm(name):
    """Saturation 0 s on a rest-to-rest move at 2 s, and the step converged: a 4x finer one
    gives the same errors; the hand is the forward kinematics of the simulated angles."""
    arm = SUITE[name]
    tr = min_jerk_trajectory(arm, 2.0, 100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # TIAGo's antennas (tested below)
        model = mujoco_model(arm)
    result = replay(arm, tr, controller="pd", model=model)
    m = result.metrics
    assert m["ok"] and m["failure"] is None, m
    assert m["saturation_s"] == 0.0 and m["joint_max_error_rad"] < 0.1, m
    assert result.timestep == m["timestep_s"] <= 1e-3
    rule = physics_step(0.01, 5.0, stiffest_mode(gravity_arm(arm), tr.q))
    assert result.timestep == pytest.approx(rule, rel=1e-12)
    fine = replay(arm, tr, controller="pd", model=model, timestep=result.timestep / 4).metrics
    for key in ("joint_rms_error_rad", "joint_max_error_rad", "hand_rms_error_m"):
        assert m[key] == pytest.approx(fine[key], rel=0.05), (key, m[key], fine[key])
    np.testing.assert_allclose(arm.hand(result.q), result.hand, atol=1e-9)


def test_pd_at_a_1ms_step_on_tiago_is_reported_as_a_failure():
    """The issue's case: TIAGo's lambda_max ~ 160 makes PD at 1 ms unstable."""
    arm = SUITE["tiago"]
    tr = min_jerk_trajectory(arm, 2.0, 100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        m = replay(arm, tr, controller="pd", timestep=1e-3).metrics
    assert m["stiffest_mode"] > 100 and m["timestep_s"] == 1e-3
    assert not m["ok"] and m["saturation_s"] > 0.1
    assert "clipped" in m["failure"] and "time step rule" in m["failure"]


def test_a_divergence_without_effort_limits_is_reported():
    arm = ARMS["ur5"]  # unlimited motors: an unstable PD grows until the bound stops it
    text = arm.spec.urdf
    import re
    from dataclasses import replace as dc_replace

    free = dc_replace(arm.spec, urdf=re.sub(r'effort="[^"]*"', 'effort="0"', text)).load()
    tr = min_jerk_trajectory(free, 1.0, 100.0)
    m = replay(free, tr, controller="pd", bandwidth=20.0, timestep=0.01).metrics
    assert not m["ok"] and "diverged" in m["failure"], m
    assert m["joint_max_error_rad"] > DIVERGENCE_BOUND_RAD or "not finite" in m["failure"]
    assert all(np.isfinite(v) for v in m.values() if isinstance(v, float))


def test_a_locked_link_with_a_bad_inertia_replays_and_one_on_the_arm_is_an_error():
    from dataclasses import replace as dc_replace

    arm = ARMS["talos_right_arm"]
    root = ET.fromstring(arm.spec.urdf)

    def with_inertia(link: str, **values: str) -> ArmModel:
        tree = ET.fromstring(arm.spec.urdf)
        inertia = tree.find(f"link[@name='{link}']/inertial/inertia")
        for key, value in values.items():
            inertia.set(key, value)
        return dc_replace(arm.spec, urdf=ET.tostring(tree, encoding="unicode")).load()

    mass = float(root.find("link[@name='leg_left_6_link']/inertial/mass").get("value"))
    bad = {"ixx": "0.01", "iyy": "0.01", "izz": "0.01", "ixy": "0.02"}  # eigenvalue -0.01
    legged = with_inertia("leg_left_6_link", **bad)  # a locked leg, far from the arm
    with pytest.warns(RuntimeWarning, match="leg_left_6_link.*not positive definite"):
        model = mujoco_model(legged)
    assert model.body("leg_left_6_link").mass[0] == pytest.approx(mass)
    tr = min_jerk_trajectory(legged, 2.0, 100.0)
    for controller in ("computed-torque", "pd"):
        m = replay(legged, tr, controller=controller, model=model).metrics
        same = replay(arm, tr, controller=controller).metrics  # the leg plays no part
        assert m["ok"] and m["hand_rms_error_m"] == pytest.approx(same["hand_rms_error_m"])
    with pytest.raises(ModelError, match=r"arm_right_4_link.*the arm moves"):
        mujoco_model(with_inertia("arm_right_4_link", **bad))  # refused at model load
    triangle = with_inertia("leg_left_6_link", ixx="0.01", iyy="0.01", izz="0.05", ixy="0")
    with pytest.warns(RuntimeWarning, match=r"leg_left_6_link.*A \+ B >= C"):
        mujoco_model(triangle)


def test_tiago_replays_with_its_antennas_named_in_a_warning():
    with pytest.warns(RuntimeWarning, match="base_antenna_left_link.*base_antenna_right_link"):
        model = mujoco_model(SUITE["tiago"])
    assert model.nu == 7


def test_an_unstable_replay_exits_1_with_one_line(hrp2_db):
    args = ["--movements", 3, "--rate", 100, "--duration", 2, "--controller", "pd"]
    run = primopt("replay", hrp2_db, *args, "--timestep", 0.01, "--json", timeout=300)
    assert run.returncode == 1 and run.stderr.count("\n") == 1, run.stderr
    assert "pd replay failed on movements [3]" in run.stderr
    info = json.loads(run.stdout)
    assert (
        info["ok"] is False and info["timestep_s"] == 0.01 and "time step rule" in info["failure"]
    )
    good = primopt("replay", hrp2_db, *args, "--json", timeout=300)
    assert good.returncode == 0, good.stderr
    assert json.loads(good.stdout)["ok"] is True


def test_bench_replay_tiny(capsys):
    from test_scripts import load

    script = load("bench_replay")
    script.main(["--arms", "ur10", "--duration", "0.5"])
    lines = capsys.readouterr().out.splitlines()
    rows = json.loads(lines[-1])["rows"]
    assert [r["controller"] for r in rows] == ["computed-torque", "pd", "pd"]
    assert all(r["ok"] and r["arm"] == "ur10" for r in rows)
    assert lines[0].startswith("| arm") and len(lines) == 2 + 3 + 1


def rrd_rows(path, entity: str, name: str) -> tuple[np.ndarray, list]:
    """Times (s) and values of component ``name`` of one entity of the .rrd file, in time order."""
    reader = rr.chunk.RrdReader(path)
    (store,) = reader.recordings()
    rows = []
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if chunk.entity_path == entity and {name, "time"} <= set(batch.schema.names):
            times = batch.column("time").cast("int64").to_pylist()
            rows += zip(times, batch.column(name).to_pylist(), strict=True)
    rows.sort(key=lambda row: row[0])
    return np.array([t for t, _ in rows]) * 1e-9, [v for _, v in rows]


def test_replay_recording_has_its_layout_and_the_arm_moving(tmp_path):
    """replay --rerun: the arm, planned vs simulated per joint, hand error, effort vs its limit."""
    from dataclasses import replace as dc_replace

    from test_viz import read_blueprint, share, views

    from primopt.robot.replay import save_rerun
    from primopt.viz.robot import skeleton

    # an HRP-2 whose shoulder and elbow motors give 2 N*m: it saturates, then diverges
    weak = dc_replace(
        ARMS["hrp2"].spec, urdf=ARMS["hrp2"].spec.urdf.replace('effort="100"', 'effort="2"')
    ).load()
    result = replay(weak, min_jerk_trajectory(weak, 2.0, 100.0))
    assert not result.metrics["ok"]
    out = save_rerun([result], tmp_path / "replay.rrd", weak)
    parts = read_blueprint(out)
    for panel in ("blueprint_panel", "selection_panel", "time_panel"):
        assert parts[panel]["state"] == [2], panel  # collapsed
    ((space_path, space),) = views(parts, "3D").items()
    query = space["ViewContents"]["query"]
    assert {"+ /replay/0/arm/**", "+ /replay/0/hand/**"} <= set(query)
    assert "- /replay/0/arm/planned/links/**" in query  # the planned arm is a ghost skeleton
    assert share(parts, space_path) >= 1 / 3
    plots = {v["space_origin"][0]: v for v in views(parts, "TimeSeries").values()}
    for name in weak.joint_names:  # one plot per joint: planned and simulated together
        plot = plots[f"/replay/0/joints/{part(name)}"]
        assert "planned vs simulated" in plot["display_name"][0]
        assert plot["PlotLegend"]["visible"] == [False]  # the title says which line is which
    assert "hand error" in plots["/replay/0/hand_error_mm"]["display_name"][0]
    assert "limit" in plots["/replay/0/effort_use_pct"]["display_name"][0]
    # the effort used, per joint in chain order, is |applied| / limit: the weak joints reach
    # their limit (100 %) while the motors clip the command
    t, use = rrd_rows(out, "/replay/0/effort_use_pct/joints", "Scalars:scalars")
    np.testing.assert_allclose(t, result.t)
    expected = 100 * np.abs(result.applied) / result.effort
    np.testing.assert_allclose(np.array(use, dtype=float), expected, rtol=1e-6)
    assert np.nanmax(np.array(use, dtype=float)[:, :4]) == pytest.approx(100.0)
    # the simulated arm stops where the simulation stopped; the planned arm goes on
    done = np.all(np.isfinite(result.q), axis=1)
    t_sim, joints_sim = rrd_rows(out, "/replay/0/arm/simulated/joints", "Points3D:positions")
    np.testing.assert_allclose(t_sim, result.t[done])
    last = np.flatnonzero(done)[-1]
    np.testing.assert_allclose(joints_sim[-1], skeleton(weak, result.q[[last]])[0], atol=1e-6)
    t_plan, _ = rrd_rows(out, "/replay/0/arm/planned/segments", "LineStrips3D:strips")
    np.testing.assert_allclose(t_plan, result.t)
    assert t_sim[-1] < t_plan[-1]
