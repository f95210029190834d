"""Your own robot: the arms of example-robot-data (pinocchio's models), end to end.

Every arm is checked against an independent reference: the full URDF model loaded by
pinocchio, with the locked joints at their values, seen from the base frame.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from clirun import primopt
from conftest import ROBOTS_DIR, SKEW_URDF

from primopt.arm import ArmModel, ArmSpec
from primopt.errors import InputError, ModelError
from primopt.tasks.grids import grid
from primopt.tasks.placement import task_grid, unreachable
from primopt.workspace import measure_workspace

#: name: (URDF under ROBOTS_DIR, tip frame, expected actuated joints, expected base frame)
ROBOTS = {
    "panda": (
        "panda_description/urdf/panda.urdf",
        "panda_hand",
        [f"panda_joint{i}" for i in range(1, 8)],
        "panda_link0",
    ),
    "ur5": (
        "ur_description/urdf/ur5_robot.urdf",
        "tool0",
        ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
        + ["wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
        "base_link",
    ),
    "talos_left_arm": (
        "talos_data/robots/talos_left_arm.urdf",
        "gripper_left_base_link",
        [f"arm_left_{i}_joint" for i in range(2, 8)],
        "arm_left_1_link",
    ),
    "talos_right_arm": (
        "talos_data/robots/talos_full_v2.urdf",
        "gripper_right_base_link",
        [f"arm_right_{i}_joint" for i in range(1, 8)],
        "torso_2_link",
    ),
}


#: More arms, checked without a database build (chain, full-model match, placement).
MORE = {
    "romeo_right_arm": (
        "romeo_description/urdf/romeo.urdf",
        "r_wrist",
        ["RShoulderPitch", "RShoulderYaw", "RElbowRoll", "RElbowYaw"]
        + ["RWristRoll", "RWristYaw", "RWristPitch"],
        "torso",
    ),
    "g1_right_arm": (
        "g1_description/urdf/g1_29dof_rev_1_0.urdf",
        "right_wrist_yaw_link",
        ["right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint"]
        + ["right_elbow_joint", "right_wrist_roll_joint", "right_wrist_pitch_joint"]
        + ["right_wrist_yaw_joint"],
        "torso_link",
    ),
}
ROBOTS_AND_MORE = {**ROBOTS, **MORE}


def robot(name: str, **kw) -> ArmModel:
    urdf, tip, _, _ = ROBOTS_AND_MORE[name]
    return ArmModel(ROBOTS_DIR / urdf, tip, **kw)


def full_model_view(arm: ArmModel, q: np.ndarray):
    """(hand in the base frame, gravity torques of the arm's joints) from the full URDF."""
    full = pin.buildModelFromUrdf(str(arm.urdf_path))
    data = full.createData()
    qf = pin.neutral(full)
    for name, value in arm.locked.items():
        qf[full.joints[full.getJointId(name)].idx_q] = value
    for name, value in zip(arm.joint_names, q, strict=True):
        qf[full.joints[full.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(full, data, qf)
    base = data.oMf[full.getFrameId(arm.base_frame)]
    hand = base.actInv(data.oMf[full.getFrameId(arm.tip_frame)].translation)
    gravity = pin.computeGeneralizedGravity(full, data, qf)
    index = [full.joints[full.getJointId(n)].idx_v for n in arm.joint_names]
    return hand, np.asarray(gravity)[index]


@pytest.mark.parametrize("name", sorted(ROBOTS_AND_MORE))
def test_the_chain_and_base_are_found_and_match_the_full_model(name):
    _, _, joints, base = ROBOTS_AND_MORE[name]
    arm = robot(name, gravity=True)
    assert arm.joint_names == joints and arm.base_frame == base
    rng = np.random.default_rng(3)
    for q in rng.uniform(arm.lower, arm.upper, (5, arm.n)):
        hand, gravity = full_model_view(arm, q)
        np.testing.assert_allclose(arm.hand(q), hand, atol=1e-12)
        np.testing.assert_allclose(np.array(arm.fk(q)).ravel(), hand, atol=1e-12)
        # gravity along the base frame's real direction, the locked links' masses carried
        np.testing.assert_allclose(arm.gravity_torque(q), gravity, atol=1e-9)
        tau = np.array(arm.inverse_dynamics(q, np.zeros(arm.n), np.zeros(arm.n))).ravel()
        np.testing.assert_allclose(tau, gravity, atol=1e-9)


def test_a_humanoid_arm_locks_legs_torso_head_and_other_arm():
    arm = robot("talos_right_arm")
    assert len(arm.locked) == 37 and "torso_1_joint" in arm.locked
    assert "arm_left_1_joint" in arm.locked and "leg_left_1_joint" in arm.locked
    bent = robot("talos_right_arm", locked={"torso_1_joint": 0.4})
    q = arm.rest_posture
    assert arm.locked["torso_1_joint"] == 0.0 and bent.locked["torso_1_joint"] == 0.4
    # the torso is upstream of the base frame: the hand in the base frame does not change
    np.testing.assert_allclose(bent.hand(q), arm.hand(q), atol=1e-12)
    hand, _ = full_model_view(bent, q)
    np.testing.assert_allclose(bent.hand(q), hand, atol=1e-12)


def test_the_base_frame_and_joints_can_be_chosen():
    urdf, tip, _, _ = ROBOTS["talos_right_arm"]
    arm = ArmModel(ROBOTS_DIR / urdf, tip, base_frame="base_link")
    assert arm.joint_names[:2] == ["torso_1_joint", "torso_2_joint"] and arm.n == 9
    hand, _ = full_model_view(arm, np.zeros(9))
    np.testing.assert_allclose(arm.hand(np.zeros(9)), hand, atol=1e-12)
    few = ArmModel(ROBOTS_DIR / urdf, tip, joints=["arm_right_1_joint", "arm_right_4_joint"])
    assert few.n == 2 and few.base_frame == "torso_2_link"
    with pytest.raises(ModelError, match="chain order"):
        ArmModel(ROBOTS_DIR / urdf, tip, joints=["arm_right_4_joint", "arm_right_1_joint"])
    with pytest.raises(ModelError, match="not on the chain"):
        ArmModel(ROBOTS_DIR / urdf, tip, joints=["arm_left_1_joint"])
    with pytest.raises(ModelError, match="not on the chain"):
        ArmModel(ROBOTS_DIR / urdf, tip, base_frame="arm_left_1_link")


def test_locked_values_are_checked():
    with pytest.raises(InputError, match=r"locked panda_finger_joint1.*\[0.0000, 0.0400\]"):
        robot("panda", locked={"panda_finger_joint1": 0.5})
    with pytest.raises(ModelError, match="actuated"):
        robot("panda", locked={"panda_joint2": 0.1})
    with pytest.raises(ModelError, match="not in the URDF"):
        robot("panda", locked={"nope": 0.1})


def test_damping_can_be_overridden():
    arm = robot("talos_left_arm")
    assert np.all(arm.damping == 1.0)  # the URDF's
    soft = robot("talos_left_arm", damping=tuple(np.full(6, 0.05)))
    np.testing.assert_allclose(soft.damping, 0.05)
    qd = np.ones(6)
    tau = np.array(soft.inverse_dynamics(np.zeros(6), qd, np.zeros(6))).ravel()
    bare = np.array(
        robot("talos_left_arm", damping=(0.0,) * 6).inverse_dynamics(np.zeros(6), qd, np.zeros(6))
    ).ravel()
    np.testing.assert_allclose(tau - bare, 0.05 * qd, atol=1e-12)
    with pytest.raises(InputError, match="damping"):
        robot("talos_left_arm", damping=(0.1,) * 5)


def test_continuous_joints_have_no_limits_and_match_pinocchio(tmp_path):
    urdf = tmp_path / "cont.urdf"
    urdf.write_text(
        SKEW_URDF.replace('name="j3" type="revolute"', 'name="j3" type="continuous"').replace(
            '<limit lower="-1.0" upper="1.0" effort="10" velocity="5"/>', ""
        )
    )
    arm = ArmModel(urdf, "tool")
    assert np.isneginf(arm.lower[2]) and np.isposinf(arm.upper[2]) and arm.n == 3
    q = np.array([0.3, -0.4, 5.0])  # far past any revolute limit
    arm.check_posture("q", q)
    full = pin.buildModelFromUrdf(str(urdf))  # j3: RevoluteUnbounded, (cos, sin)
    data = full.createData()
    pin.framesForwardKinematics(full, data, np.array([0.3, -0.4, np.cos(5.0), np.sin(5.0)]))
    np.testing.assert_allclose(arm.hand(q), data.oMf[full.getFrameId("tool")].translation)


def test_a_prismatic_joint_on_the_chain_is_a_clear_error(tmp_path):
    urdf = tmp_path / "prism.urdf"
    urdf.write_text(SKEW_URDF.replace('name="j2" type="revolute"', 'name="j2" type="prismatic"'))
    with pytest.raises(ModelError, match="'j2' on the arm's chain is prismatic"):
        ArmModel(urdf, "tool")


@pytest.mark.parametrize("name", ["panda", "talos_right_arm"])
def test_the_spec_travels_as_plain_data(name):
    arm = robot(name, locked={"panda_finger_joint1": 0.02} if name == "panda" else None)
    record = json.loads(json.dumps(arm.record()))
    again = ArmSpec.from_dict(record).load()
    assert again.joint_names == arm.joint_names and again.urdf_sha256 == arm.urdf_sha256
    assert again.locked == arm.locked and again.base_frame == arm.base_frame
    np.testing.assert_allclose(again.rest_posture, arm.rest_posture)
    q = arm.rest_posture
    np.testing.assert_allclose(again.hand(q), arm.hand(q), atol=1e-14)
    record["urdf"] = record["urdf"].replace("<robot", "<robot ", 1)
    with pytest.raises(ModelError, match="sha256"):
        ArmSpec.from_dict(record)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ROBOTS_AND_MORE))
def test_rest_posture_and_small_grid_are_placed_for_each_arm(name):
    arm = robot(name)
    geo = measure_workspace(arm)
    rest = arm.rest_posture
    finite = np.isfinite(arm.lower)
    margin = np.minimum(rest - arm.lower, arm.upper - rest)[finite]
    assert np.all(margin >= 0.2)  # away from the limits
    hand = arm.hand(rest) - geo.shoulder
    assert hand @ geo.forward > 0.3 * geo.reach  # in front of the shoulder
    small = task_grid(arm, "small")
    assert unreachable(arm, small.points) == []
    if geo.mounted:  # a Panda or a UR5 on a table: nothing under the mount
        assert np.all(small.points @ geo.up >= 0.15 * geo.reach - 1e-9)
        assert arm.hand(rest) @ geo.up >= 0.15 * geo.reach - 1e-3
    else:
        assert hand @ geo.up < 0  # below the shoulder
    spread = np.linalg.norm(small.points[:, None] - small.points[None], axis=-1).max()
    assert 0.1 * geo.reach < spread < geo.reach


def test_hrp2_keeps_its_own_rest_posture_and_grids():
    arm = ArmModel.bundled()
    np.testing.assert_array_equal(arm.rest_posture, [-0.2, -0.1, 0.0, -0.9, 0.0, 0.0])
    for name in ("paper", "small"):
        np.testing.assert_array_equal(task_grid(arm, name).points, grid(name).points)
    assert measure_workspace(arm).reach == pytest.approx(0.60, abs=1e-3)


def test_ur5_gains_come_from_its_own_mass_matrix():
    from primopt.synthesis.ocp import SynthesisConfig

    urdf, tip, _, _ = ROBOTS["ur5"]
    config = SynthesisConfig(model=str(ROBOTS_DIR / urdf), tip_frame=tip)
    arm = config.arm()
    gains = np.array(config.resolved_muscles(arm).gains)
    m = np.diag(np.array(arm.mass_matrix(arm.rest_posture)))
    np.testing.assert_allclose(gains, np.sqrt(m * m.max()), rtol=1e-12)
    hrp2 = np.array(SynthesisConfig().resolved_muscles(ArmModel.bundled()).gains)
    assert not np.allclose(gains, hrp2)


@pytest.mark.slow
def test_with_gravity_the_arm_starts_held_in_equilibrium():
    from primopt.movement import Task
    from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer

    urdf, tip, _, _ = ROBOTS["ur5"]
    config = SynthesisConfig(
        model=str(ROBOTS_DIR / urdf),
        tip_frame=tip,
        gravity=True,
        settings=OCPSettings(samples=20),
    )
    arm = config.arm()
    syn = Synthesizer(arm, config.resolved_muscles(arm), config.settings)
    q0 = arm.rest_posture
    force = syn.holding_forces(q0)
    np.testing.assert_allclose(
        syn.muscles.torque_matrix() @ force, arm.gravity_torque(q0), atol=1e-9
    )
    assert np.all(force >= 0) and np.all(force[0::2] * force[1::2] < 1e-5)  # no co-contraction
    target = task_grid(arm, "small").points[0]
    movement, _ = syn.solve(Task(q0, target, 1.0))
    assert movement.converged, movement.status
    np.testing.assert_allclose(movement.force[0], force, atol=1e-8)
    # no fall at t = 0: the hand leaves q0 towards the target, never below both ends
    z = movement.hand[:, 2]
    assert z.min() >= min(z[0], target[2]) - 0.01


# ------------------------------------------------------------------------ through the CLI
def model_args(name: str) -> list[str]:
    urdf, tip, _, _ = ROBOTS[name]
    return ["--model", str(ROBOTS_DIR / urdf), "--tip-frame", tip]


@pytest.mark.e2e
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_end_to_end_from_the_command_line(name, arm_grid, tmp_path):
    from primopt.database import read_database

    urdf, tip, _, _ = ROBOTS[name]
    db_path, summary = arm_grid(urdf, tip)  # primopt build-db --model, shared with others
    prims = tmp_path / "p.h5"
    assert summary["complete"] and summary["failed"] == 0
    db = read_database(db_path)
    assert bool(np.all(db.converged)) and db.params["arm"]["joints_resolved"] == ROBOTS[name][2]
    run = primopt("extract", str(db_path), str(prims), "--k-max", "8")
    assert run.returncode == 0, run.stderr
    # a reach near a database task, without --model: the arm comes from the file
    i = 7
    q0 = ",".join(map(str, db.q0[i]))
    target = ",".join(map(str, db.target[i] + 0.005))
    rrd = tmp_path / "r.rrd"
    reach = primopt(
        "reach",
        "--primitives",
        str(prims),
        f"--q0={q0}",
        f"--target={target}",
        "--k",
        "8",
        "--json",
        "--rerun",
        str(rrd),
    )
    assert reach.returncode == 0, reach.stderr
    result = json.loads(reach.stdout)
    assert result["status"] == "ok" and result["final_error_m"] < 1e-4
    assert result["model"]["joints"] == ROBOTS[name][2]
    # view draws that robot: its joint names and links are in the recording
    saved = tmp_path / "v.rrd"
    view = primopt("view", str(db_path), "--movements", "0-1", "--save", str(saved))
    assert view.returncode == 0, view.stderr
    for recording in (saved, rrd):
        entities = recorded_entities(recording)
        assert any(ROBOTS[name][2][-1] in e for e in entities), sorted(entities)[:20]
    # an unreachable target: exit 2, one line, fast
    start = time.perf_counter()
    far = primopt("reach", "--primitives", str(prims), f"--q0={q0}", "--target=5,0,0")
    assert far.returncode == 2 and far.stderr.count("\n") == 1 and "Traceback" not in far.stderr
    assert "reaches inside its joint limits" in far.stderr
    assert time.perf_counter() - start < 10.0  # measured ~1 s, most of it Python's start-up


def recorded_entities(path: Path) -> set[str]:
    """Entity paths in an .rrd file, read back with Rerun's own reader."""
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    (store,) = reader.recordings()
    return {str(chunk.entity_path) for chunk in reader.stream(store=store)}


@pytest.fixture(scope="module")
def hrp2_primitives(hrp2_db, tmp_path_factory):
    """Primitives (K <= 6) of the session's small HRP-2 database, by ``primopt extract``."""
    prims = tmp_path_factory.mktemp("hrp2_primitives") / "p.h5"
    assert primopt("extract", str(hrp2_db), str(prims), "--k-max", "6").returncode == 0
    return prims


@pytest.mark.e2e
def test_a_model_that_does_not_fit_the_primitives_is_refused(hrp2_primitives):
    prims = hrp2_primitives
    run = primopt(
        "reach",
        "--primitives",
        str(prims),
        *model_args("ur5"),
        "--q0=0,0,0,0,0,0",
        "--target=0.4,0,0.3",
    )
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "R_SHOULDER_P" in run.stderr and "shoulder_pan_joint" in run.stderr


@pytest.mark.e2e
def test_build_db_refuses_unreachable_targets_at_once(tmp_path):
    targets = tmp_path / "t.json"
    targets.write_text(json.dumps([[0.5, 0.1, 0.3], [3.0, 0.0, 0.0], [0.45, -0.1, 0.35]]))
    start = time.perf_counter()
    run = primopt(
        "build-db", str(tmp_path / "db.h5"), *model_args("ur5"), "--targets", str(targets)
    )
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "1: [3.0, 0.0, 0.0]" in run.stderr
    assert time.perf_counter() - start < 10.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.json"]
    with pytest.raises(InputError, match="targets"):
        from primopt.tasks.grids import read_targets

        bad = tmp_path / "bad.csv"
        bad.write_text("x,y,z\n1,2\n")
        read_targets(bad)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--locked", "nope=1"], "locked joint 'nope' not in the URDF"),
        (["--locked", "shoulder_pan_joint"], "NAME=VALUE"),
        (["--joints", "nope"], "joint 'nope' not in the URDF"),
        (["--damping", "-1,0,0,0,0,0"], "values >= 0"),
        (["--damping", "1,2"], "6 finite numbers"),
        (["--rest-posture", "9,9,9,9,9,9"], "rest_posture[0] (shoulder_pan_joint)"),
        (["--forward", "0,0,1"], "not along up"),
        (["--base-frame", "nope"], "base frame 'nope'"),
        (["--soft-limits", "-1"], "outside [0, 1e6]"),
        (["--tip-frame", "nope"], "tip frame 'nope'"),
    ],
)
@pytest.mark.e2e
def test_bad_arm_options_are_one_line_and_write_nothing(extra, needle, tmp_path):
    urdf, tip, _, _ = ROBOTS["ur5"]
    args = ["--model", str(ROBOTS_DIR / urdf), "--tip-frame", tip, *extra]
    run = primopt("build-db", str(tmp_path / "db.h5"), *args)
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert needle in run.stderr and "Traceback" not in run.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.e2e
def test_arm_options_without_a_model_are_refused_not_ignored(hrp2_primitives):
    prims = hrp2_primitives
    run = primopt(
        "reach",
        "--primitives",
        str(prims),
        "--q0=-0.2,-0.1,0,-0.9,0,0",
        "--target=0.35,0,-0.1",
        "--locked",
        "R_WRIST_P=0",
    )
    assert run.returncode == 2 and "--locked" in run.stderr and "--model too" in run.stderr


# ------------------------------------------------------------------------------ arm info


@pytest.mark.e2e
@pytest.mark.parametrize("name", ["talos_right_arm", "ur5"])
def test_arm_info_lists_what_a_new_user_needs(name):
    """``arm info`` against pinocchio's model of the URDF and the arms this file expects."""
    urdf, tip, joints, base = ROBOTS[name]
    run = primopt("arm", "info", ROBOTS_DIR / urdf, "--json")
    assert run.returncode == 0, run.stderr
    info = json.loads(run.stdout)
    full = pin.buildModelFromUrdf(str(ROBOTS_DIR / urdf))
    assert [j["name"] for j in info["joints"]] == list(full.names)[1:]
    for j in info["joints"]:
        joint = full.joints[full.getJointId(j["name"])]
        assert j["damping"] == full.damping[joint.idx_v]
        assert j["effort"] == full.effortLimit[joint.idx_v]
        assert j["velocity"] == full.velocityLimit[joint.idx_v]
        if j["type"] == "revolute":
            assert (j["lower"], j["upper"]) == (
                full.lowerPositionLimit[joint.idx_q],
                full.upperPositionLimit[joint.idx_q],
            )
        else:  # continuous: no limits; nothing else on these arms
            assert j["type"] == "continuous" and j["lower"] is None and joint.nq == 2
    links = {str(f.name) for f in full.frames if f.type == pin.FrameType.BODY}
    assert links == {f["name"] for f in info["frames"] if f["type"] == "body"}
    # every link that moves is offered as a tip frame exactly once
    offered = [t for row in info["tips"] for t in row["tip_frames"]]
    moving = {str(f.name) for f in full.frames if f.type == pin.FrameType.BODY and f.parentJoint}
    assert sorted(offered) == sorted(moving)
    (row,) = [r for r in info["tips"] if tip in r["tip_frames"]]
    assert row["joints"] == joints and row["base_frame"] == base
    assert len(row["locked"]) == full.njoints - 1 - len(joints)
    # the text says the same in lines a user can grep
    text = primopt("arm", "info", ROBOTS_DIR / urdf)
    assert text.returncode == 0 and tip in text.stdout and base in text.stdout
    line = next(s for s in text.stdout.splitlines() if f" {tip}" in s or s.lstrip().startswith(tip))
    assert f"{len(joints)} joints" in line and f"base frame {base}" in line


@pytest.mark.e2e
def test_arm_info_shows_shared_names_and_refusals(tmp_path):
    from test_arm import CLASH_URDF

    path = tmp_path / "clash.urdf"
    path.write_text(CLASH_URDF)
    info = json.loads(primopt("arm", "info", path, "--json").stdout)
    assert info["shared_names"] == ["l1", "l2", "tip"]
    (row,) = [r for r in info["tips"] if "tip" in r["tip_frames"]]
    assert row["joints"] == ["l1", "l2"] and row["base_frame"] == "base"
    panda = json.loads(primopt("arm", "info", ROBOTS_DIR / ROBOTS["panda"][0], "--json").stdout)
    finger = [r for r in panda["tips"] if "panda_leftfinger" in r["tip_frames"]]
    assert "prismatic" in finger[0]["error"]
    for bad, needle in (
        (tmp_path / "nope.urdf", "not found"),
        (tmp_path / "x.urdf", "cannot load"),
    ):
        if bad.name == "x.urdf":
            bad.write_text("<robot")
        run = primopt("arm", "info", bad)
        assert run.returncode == 2 and run.stderr.count("\n") == 1 and needle in run.stderr


def test_bench_damping_script_measures_travel_and_contact(small_grid):
    """scripts/bench_damping.py on a real small database, against numpy on its trajectories."""
    from scriptfiles import load_script

    from primopt.database import read_database

    path = small_grid(30)  # the suite's shared J = 30 build
    module = load_script("bench_damping")
    row = module.measure(str(path))
    db, arm = read_database(path), ArmModel.bundled()
    ok = np.flatnonzero(db.converged)
    travel = np.array([[np.sum(np.abs(np.diff(db.q[k][h]))) for h in range(6)] for k in ok])
    assert row["converged"] == len(ok) == 16 and row["damping_used"] == [0.05] * 4 + [0.02] * 2
    np.testing.assert_allclose(row["travel_median_rad"], np.median(travel, axis=0), rtol=1e-12)
    np.testing.assert_allclose(row["travel_max_rad"], travel.max(axis=0), rtol=1e-12)
    near = [np.any((db.q[k].T < arm.lower + 0.01) | (db.q[k].T > arm.upper - 0.01)) for k in ok]
    assert row["limit_contact_fraction"] == np.mean(near)
    assert row["path"] in module.table([row])
