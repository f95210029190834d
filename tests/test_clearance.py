"""Obstacles and the arm's own body in the reach: the rows, the check, the answers.

Every answer is checked independently of the reacher: the arm's capsules placed by
pinocchio's forward kinematics of the joint path resampled 10 times denser, and their
distances to the obstacles by coal (not the closed forms of the rows, nor the reacher's
own check).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
from pathlib import Path
from types import SimpleNamespace

import coal
import numpy as np
import pinocchio as pin
import pytest
from clirun import primopt
from scriptfiles import load_script

import primopt.reach.clearance as clearance
from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import InputError
from primopt.primitives import extract, load_primitives
from primopt.reach.capsules import CapsuleKinematics
from primopt.reach.clearance import (
    AskedClearance,
    ClearanceRows,
    asked_clearance,
    default_self_collision,
    feasible_fraction,
    resampling,
)
from primopt.reach.reacher import Reacher, ReachResult, ReachSettings, _better
from primopt.scene import ArmBodies, load_scene

HRP2 = ArmModel.bundled()


def _capsule(a, b, r):
    axis = b - a
    length = max(np.linalg.norm(axis), 1e-12)
    z = axis / length if np.linalg.norm(axis) > 1e-12 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return coal.Capsule(r, length), coal.Transform3s(
        np.column_stack([x, np.cross(z, x), z]), 0.5 * (a + b)
    )


def _shape(ob):
    d = ob.data
    if ob.kind == "sphere":
        return coal.Sphere(d["radius"]), coal.Transform3s(np.eye(3), d["center"])
    if ob.kind == "box":
        return coal.Box(*(2 * d["half"])), coal.Transform3s(d["rotation"], d["center"])
    if ob.kind == "capsule":
        return _capsule(d["a"], d["b"], d["radius"])
    return coal.Halfspace(d["normal"], d["offset"]), coal.Transform3s.Identity()


def least_distance(
    arm: ArmModel, bodies: ArmBodies, scene, q: np.ndarray, dense: int = 10
) -> float:
    """The least coal distance (m) of the arm's moving capsules to the scene along q (J, n)."""
    model, data = arm.model, arm.model.createData()
    w = np.linspace(0.0, 1.0, (len(q) - 1) * dense + 1) * (len(q) - 1)
    path = np.array([np.interp(w, np.arange(len(q)), q[:, h]) for h in range(arm.n)]).T
    shapes = [_shape(ob) for ob in scene.obstacles]
    least = np.inf
    for posture in path:
        pin.forwardKinematics(model, data, posture)
        for cap in bodies.capsules:
            if cap.joint == 0:
                continue
            place = data.oMi[cap.joint]
            a = place.rotation @ cap.a + place.translation
            b = place.rotation @ cap.b + place.translation
            shape, where = _capsule(a, b, cap.radius)
            for other, at in shapes:
                res = coal.DistanceResult()
                d = coal.distance(shape, where, other, at, coal.DistanceRequest(), res)
                least = min(least, d)
    return least


@pytest.fixture(scope="module")
def hrp2_source(small_grid):
    """The HRP-2 ``small`` database (J = 30) and its primitives."""
    out = small_grid(30)
    return read_database(out), extract([out], k_max=15)


def side_sphere(result, radius: float = 0.04, offset: float = 0.07) -> dict:
    """A sphere beside the middle of an answer's hand path (the path passes within reach)."""
    hand = result.hand
    mid = hand[len(hand) // 2]
    side = np.cross(hand[-1] - hand[0], [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    return {"spheres": [{"center": (mid + offset * side).tolist(), "radius": radius}]}


def test_the_rows_are_the_distances_linearised(monkeypatch):
    """A alpha - lower is d - bound at alpha, and A its derivative (finite differences)."""
    rng = np.random.default_rng(5)
    bodies = ArmBodies.of(HRP2)
    scene = load_scene(
        {
            "spheres": [{"center": [0.35, -0.1, -0.25], "radius": 0.05}],
            "boxes": [{"center": [0.3, -0.25, -0.35], "size": [0.1, 0.2, 0.1]}],
            "planes": [{"normal": [0, 0, 1], "offset": -0.55}],
        }
    )
    pairs = bodies.self_pairs(HRP2.rest_posture, 0.0)
    asked = AskedClearance(scene, 0.02, True)
    j, k = 6, 4
    start = HRP2.rest_posture + rng.normal(0, 0.05, (j, HRP2.n))
    phi = rng.normal(0, 0.2, (j, HRP2.n, k))
    phi[0] = 0.0
    rows = ClearanceRows(CapsuleKinematics(bodies), asked, pairs, start, phi)
    alpha = rng.normal(0, 0.3, k)
    monkeypatch.setattr(clearance, "ACTIVE_M", np.inf)  # every point and pair a row
    monkeypatch.setattr(clearance, "feasible_fraction", lambda *a: 1.0)  # the whole distances
    a_rows, lower = rows.rows(alpha, (np.zeros((0, k)), np.zeros(0), np.zeros(0)))
    _, dist, bound, _ = rows.at(alpha)
    keys = [tuple(key) for key in rows.working(dist - bound)]
    assert len(keys) == len(lower)
    # out of the obstacles the linearised distance; inside, at least that much is asked
    value, want = a_rows @ alpha - lower, np.array([dist[key] - bound[key] for key in keys])
    out = np.array([dist[key] >= 0 for key in keys])
    assert out.sum() > 10 and (~out).sum() > 10
    assert np.allclose(value[out], want[out], atol=1e-12)
    assert np.all(value[~out] <= want[~out] + 1e-12)
    h = 1e-6
    for m in range(k):
        step = np.zeros(k)
        step[m] = h
        plus = rows.distances(rows.postures(alpha + step))[0]
        minus = rows.distances(rows.postures(alpha - step))[0]
        numeric = np.array([(plus[key] - minus[key]) / (2 * h) for key in keys])
        smooth = np.array([min(plus[key], minus[key]) > 1e-3 for key in keys])
        assert np.allclose(a_rows[smooth, m], numeric[smooth], atol=1e-5)


def test_the_first_rows_only_for_a_start_path_outside_every_obstacle():
    """A start path near a table gets rows in the first solve; one through a sphere none."""
    bodies = ArmBodies.of(HRP2)
    rng = np.random.default_rng(3)
    j, k = 6, 4
    start = HRP2.rest_posture + rng.normal(0, 0.05, (j, HRP2.n))
    phi = rng.normal(0, 0.2, (j, HRP2.n, k))
    phi[0] = 0.0
    alpha = np.zeros(k)
    low = min(
        float((bodies.ends(q)[bodies.moving, :, 2] - bodies.radius[bodies.moving, None]).min())
        for q in start
    )
    limits = (np.zeros((0, k)), np.zeros(0), np.zeros(0))
    kinematics = CapsuleKinematics(bodies)
    table = load_scene({"planes": [{"normal": [0, 0, 1], "offset": low - 0.025}]})
    rows = ClearanceRows(kinematics, AskedClearance(table, 0.02), [], start, phi)
    first = rows.first(alpha, limits)
    _, dist, bound, _ = rows.at(alpha)
    assert dist[1:].min() >= 0 and (dist - bound)[1:].min() < 0  # near: within its bound
    assert first is not None and len(first[1]) > 0
    inside = bodies.ends(start[-1])[bodies.moving[-1]].mean(axis=0)
    sphere = load_scene({"spheres": [{"center": inside.tolist(), "radius": 0.05}]})
    rows = ClearanceRows(kinematics, AskedClearance(sphere, 0.02), [], start, phi)
    assert rows.at(alpha)[1][1:].min() < 0 and rows.first(alpha, limits) is None


def test_a_scene_asked_again_reuses_its_check(hrp2_source, monkeypatch):
    """Queries on equal scenes (equal keys) make the self pairs and the check once."""
    scene = {"planes": [{"normal": [0, 0, 1], "offset": -1.0}]}
    one, other = (AskedClearance(load_scene(scene), 0.02) for _ in range(2))
    assert one.key == other.key != AskedClearance(load_scene(scene), 0.03).key
    db, p = hrp2_source
    reacher = Reacher(HRP2, p, ReachSettings(k=15))
    made = []
    real = clearance.PathCheck.__init__
    monkeypatch.setattr(
        clearance.PathCheck, "__init__", lambda self, *a: made.append(1) or real(self, *a)
    )
    q0, target = db.q0[0], HRP2.hand(db.q[0][:, -1])
    first, again = (reacher.solve(q0, target, clearance=asked) for asked in (one, other))
    assert len(made) == 1
    assert first.status == again.status == "ok"
    assert first.clearance["min_clearance_m"] == again.clearance["min_clearance_m"]


def test_the_rows_ask_the_share_a_step_can_give():
    limits = (np.eye(2), -np.ones(2), np.ones(2))  # |alpha_k| <= 1
    rows = np.array([[1.0, 0.0], [0.0, 1.0]])
    assert feasible_fraction(rows, np.array([0.5, 0.5]), limits, np.zeros(2)) == 1.0
    assert feasible_fraction(rows, np.array([4.0, 0.5]), limits, np.zeros(2)) == 0.25
    against = np.array([[1.0, 0.0], [-1.0, 0.0]])  # normals that disagree: no step helps
    assert feasible_fraction(against, np.array([0.5, 0.5]), limits, np.zeros(2)) is None


def test_resampling_keeps_the_samples():
    w = resampling(4, 3)
    assert w.shape == (10, 4) and np.allclose(w.sum(axis=1), 1.0)
    assert np.allclose(w[::3], np.eye(4))


@pytest.mark.parametrize("solver", ["gn", "ipopt"])
def test_a_reach_keeps_the_clearance_around_an_obstacle(hrp2_source, solver):
    db, p = hrp2_source
    reacher = Reacher(HRP2, p, ReachSettings(k=15, solver=solver))
    bodies = ArmBodies.of(HRP2)
    answered = 0
    for i in (0, 1, 3, 4):
        q0, target = db.q0[i], HRP2.hand(db.q[i][:, -1])
        free = reacher.solve(q0, target)
        scene = load_scene(side_sphere(free))
        before = least_distance(HRP2, bodies, scene, free.q)
        assert before < 0.02  # the unconstrained answer comes nearer: the scene matters
        result = reacher.solve(q0, target, clearance=AskedClearance(scene, 0.02))
        checked = least_distance(HRP2, bodies, scene, result.q)
        assert result.status == "ok", (i, result.status, result.solver_status)
        assert checked >= 0.02 - 1e-9, (i, checked)
        assert result.clearance["min_clearance_m"] == pytest.approx(checked, abs=2e-3)
        assert result.final_error_m <= 1e-4
        answered += 1
    assert answered == 4


@pytest.mark.slow  # about 4.5 s on the shared machine: the reacher's set-up and its rounds
def test_a_path_through_a_box_is_pushed_around_it(hrp2_source):
    """A 5 cm box in the middle of a straight reach: GN alone goes around it from the free path.

    One start (the free answer's weights: no second start, no Ipopt fallback) through the
    box's middle, where rows of the distances' own normals disagree with the target (GN's
    elastic mode, ``infeasible``); checked by coal, 10x dense.
    """
    db, p = hrp2_source
    reacher = Reacher(HRP2, p, ReachSettings(k=15, fallback=False))
    q0, target = db.q0[0], HRP2.hand(db.q[0][:, -1])
    middle = 0.5 * (HRP2.hand(q0) + target)
    scene = load_scene({"boxes": [{"center": middle.tolist(), "size": [0.05] * 3}]})
    bodies = ArmBodies.of(HRP2)
    free = reacher.solve(q0, target)
    assert least_distance(HRP2, bodies, scene, free.q) < 0  # through it
    result = reacher.solve(q0, target, free.alpha, clearance=AskedClearance(scene, 0.02))
    assert result.status == "ok" and result.solver == "gn", (result.status, result.solver)
    assert least_distance(HRP2, bodies, scene, result.q) >= 0.02 - 1e-9
    assert result.final_error_m <= 1e-4


@pytest.mark.slow  # two reachers' set-up and four solves: seconds on the shared machine
def test_a_clear_source_movement_is_a_detour_start(hrp2_source, monkeypatch):
    """Rounds cut to none: from the free path the answer is not ok; from a clear source, ok.

    The detour starts are source movements whose own path from the start keeps the
    clearance (checked here by coal, 10x dense); one solve from one, its rows holding every
    point on its side of the sphere, is ``ok`` and clear by coal.
    """
    import primopt.reach.rounds as rounds_module

    monkeypatch.setattr(rounds_module, "CLEARANCE_ROUNDS", 0)
    db, p = hrp2_source
    q0, target = db.q0[11], HRP2.hand(db.q[11][:, -1])
    plain = Reacher(HRP2, p, ReachSettings(k=15, fallback=False, detour_starts=0))
    scene = load_scene(side_sphere(plain.solve(q0, target)))
    asked = AskedClearance(scene, 0.02)
    assert plain.solve(q0, target, clearance=asked).status != "ok"
    reacher = Reacher(HRP2, p, ReachSettings(k=15, fallback=False))
    starts = reacher.detour_starts(q0, target, asked)
    bodies = ArmBodies.of(HRP2)
    assert 1 <= len(starts) <= reacher.settings.detour_starts
    for alpha in starts:
        assert least_distance(HRP2, bodies, scene, reacher.postures(q0, alpha)) >= 0.02
    result = reacher.solve(q0, target, clearance=asked)
    assert result.status == "ok" and result.solver == "gn (detour)", result.solver
    assert least_distance(HRP2, bodies, scene, result.q) >= 0.02 - 1e-9
    assert result.final_error_m <= 1e-4


def test_an_answer_that_comes_too_near_is_never_ok(hrp2_source, monkeypatch):
    """Without the rows (as if they were missing), the reacher's check still says no."""
    db, p = hrp2_source
    reacher = Reacher(HRP2, p, ReachSettings(k=15))
    q0, target = db.q0[0], HRP2.hand(db.q[0][:, -1])
    scene = load_scene(side_sphere(reacher.solve(q0, target)))
    monkeypatch.setattr(ClearanceRows, "rows", lambda self, alpha, limits: None)
    result = reacher.solve(q0, target, clearance=AskedClearance(scene, 0.02))
    assert least_distance(HRP2, ArmBodies.of(HRP2), scene, result.q) < 0.02
    assert result.status != "ok" and result.clearance["min_clearance_m"] < 0.02


def test_an_ok_answer_needs_the_independent_check(hrp2_source, monkeypatch):
    """Rows met by the closed forms are not enough: a check that says near makes it not ok."""
    db, p = hrp2_source
    reacher = Reacher(HRP2, p, ReachSettings(k=15))
    q0, target = db.q0[0], HRP2.hand(db.q[0][:, -1])
    asked = AskedClearance(load_scene(side_sphere(reacher.solve(q0, target))), 0.02)
    assert reacher.solve(q0, target, clearance=asked).status == "ok"
    near = clearance.Nearest(0.01, 1.0, 0.1, "link", "sphere0")
    monkeypatch.setattr(
        clearance.PathCheck, "nearest", lambda self, path, closed=None: (near, None)
    )
    result = reacher.solve(q0, target, clearance=asked)
    assert result.status != "ok" and result.clearance["min_clearance_m"] == 0.01


def test_a_target_or_start_inside_an_obstacle_is_refused(hrp2_source):
    db, p = hrp2_source
    reacher = Reacher(HRP2, p, ReachSettings(k=15))
    q0, target = db.q0[0], HRP2.hand(db.q[0][:, -1])
    scene = load_scene({"spheres": [{"center": target.tolist(), "radius": 0.03}]})
    with pytest.raises(InputError, match="inside"):
        reacher.solve(q0, target, clearance=AskedClearance(scene, 0.02))
    start = load_scene({"spheres": [{"center": HRP2.hand(q0).tolist(), "radius": 0.03}]})
    with pytest.raises(InputError, match="q0"):
        reacher.solve(q0, target, clearance=AskedClearance(start, 0.02))


def test_what_a_query_asks():
    assert asked_clearance(HRP2) is None  # a bare arm: no self-collision by default
    assert not default_self_collision(HRP2)
    with pytest.raises(InputError, match="--clearance"):
        asked_clearance(HRP2, clearance=0.05)
    asked = asked_clearance(HRP2, {"planes": [{"normal": [0, 0, 1], "offset": -1}]}, 0.01)
    assert asked.clearance_m == 0.01 and not asked.self_collision
    with pytest.raises(InputError, match=r"--tasks\[2\].clearance"):
        asked_clearance(HRP2, {"planes": []}, -0.1, where="--tasks[2].")
    with pytest.raises(InputError, match="self_collision"):
        asked_clearance(HRP2, None, None, "yes", where="--tasks[2].")


@pytest.mark.e2e
def test_reach_command_obstacles_and_tasks(hrp2_source, small_grid, tmp_path):
    db, p = hrp2_source
    prims = tmp_path / "p.h5"
    assert primopt("extract", small_grid(30), prims, "--k-max", 15).returncode == 0
    reacher = Reacher(HRP2, p, ReachSettings(k=15))
    q0, target = db.q0[0], HRP2.hand(db.q[0][:, -1])
    scene = side_sphere(reacher.solve(q0, target))
    (tmp_path / "scene.json").write_text(json.dumps(scene))
    args = ["reach", "--primitives", prims, "--k", 15, "--json"]
    where = ["--q0=" + ",".join(map(str, q0)), "--target", ",".join(map(str, target))]
    run = primopt(*args, *where, "--obstacles", tmp_path / "scene.json")
    assert run.returncode == 0, run.stderr
    answer = json.loads(run.stdout)
    assert answer["status"] == "ok" and answer["min_clearance_m"] >= 0.02
    assert set(answer["min_clearance_at"]) == {"sample", "time", "link", "obstacle"}
    tasks = [
        {"q0": q0.tolist(), "target": target.tolist(), "obstacles": "scene.json"},
        {"q0": q0.tolist(), "target": target.tolist(), "obstacles": scene, "clearance": 0.01},
        {"q0": q0.tolist(), "target": target.tolist(), "obstacles": {"cones": []}},
    ]
    (tmp_path / "tasks.json").write_text(json.dumps(tasks))
    run = primopt(*args, "--tasks", tmp_path / "tasks.json")
    lines = [json.loads(line) for line in run.stdout.splitlines()]
    assert [line["status"] for line in lines] == ["ok", "ok", "error"]
    assert lines[1]["clearance_m"] == 0.01 and "cones" in lines[2]["error"]
    bad = primopt(*args, *where, "--obstacles", tmp_path / "tasks.json")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------------ humanoid arms
ROBOTS_DIR = Path(
    importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots"
    )
)
#: Humanoid arms (URDF, tip frame) and a target across the torso in their base frames, m.
HUMANOIDS = {
    "talos": ("talos_data/robots/talos_full_v2.urdf", "gripper_left_base_link", [0.35, -0.15, 0.1]),
    "g1": ("g1_description/urdf/g1_29dof_rev_1_0.urdf", "left_rubber_hand", [0.3, -0.1, 0.0]),
}


def mesh_contacts(arm: ArmModel, urdf: Path, q: np.ndarray, dense: int = 10) -> int:
    """How many postures of q (J, n) rad, resampled ``dense`` times, touch the robot's body.

    The full URDF's collision meshes (pinocchio + coal collision tests), the locked joints at
    the arm's values: the links moved by the arm's third joint on against every link it does
    not move.
    """
    full = pin.buildModelFromUrdf(str(urdf))
    geom = pin.buildGeomFromUrdf(full, str(urdf), pin.COLLISION, str(ROBOTS_DIR.parent.parent))
    moved = {f.name for f in arm.model.frames if f.parentJoint >= 3}
    still = {f.name for f in arm.model.frames if f.parentJoint == 0}
    objects = geom.geometryObjects
    arm_side = [i for i, g in enumerate(objects) if full.frames[g.parentFrame].name in moved]
    body = [i for i, g in enumerate(objects) if full.frames[g.parentFrame].name in still]
    for i in arm_side:
        for j in body:
            geom.addCollisionPair(pin.CollisionPair(i, j))
    data, gdata = full.createData(), geom.createData()
    w = np.linspace(0.0, len(q) - 1.0, (len(q) - 1) * dense + 1)
    path = np.array([np.interp(w, np.arange(len(q)), q[:, h]) for h in range(arm.n)]).T
    qf = pin.neutral(full)
    for name, value in arm.locked.items():
        qf[full.joints[full.getJointId(name)].idx_q] = value
    touching = 0
    for posture in path:
        for name, value in zip(arm.joint_names, posture, strict=True):
            qf[full.joints[full.getJointId(name)].idx_q] = value
        touching += bool(pin.computeCollisions(full, data, geom, gdata, qf, True))
    return touching


def test_the_mesh_check_sees_a_contact():
    """The humanoid test's check: TALOS's left arm raised is clear, lowered onto its side not."""
    urdf, tip, _ = HUMANOIDS["talos"]
    arm = ArmModel(ROBOTS_DIR / urdf, tip)
    raised = np.zeros(arm.n)
    raised[1] = 1.5  # arm_left_2_joint, rad: the arm away from the torso
    lowered = raised.copy()
    lowered[1] = arm.model.lowerPositionLimit[1]  # the arm down along the torso
    assert mesh_contacts(arm, ROBOTS_DIR / urdf, np.array([raised, raised])) == 0
    assert mesh_contacts(arm, ROBOTS_DIR / urdf, np.array([raised, lowered])) > 0


@pytest.mark.slow
@pytest.mark.e2e
@pytest.mark.parametrize("name", sorted(HUMANOIDS))
def test_a_humanoid_arm_goes_around_its_body_or_not_at_all(name, tmp_path):
    """A target across the torso: ``ok`` only around the body (its meshes), else not ``ok``."""
    urdf, tip, target = HUMANOIDS[name]
    db_path, prims = tmp_path / "db.h5", tmp_path / "p.h5"
    args = ["--model", ROBOTS_DIR / urdf, "--tip-frame", tip, "--grid", "small"]
    build = ["--samples", 12, "--workers", 1, "--no-compile", "--quiet"]
    run = primopt("build-db", db_path, *args, *build)
    assert run.returncode == 0, run.stderr
    assert primopt("extract", db_path, prims, "--k-max", 8).returncode == 0
    arm = ArmModel(ROBOTS_DIR / urdf, tip)
    asked = asked_clearance(arm)
    assert asked is not None and asked.self_collision  # on by default for a humanoid's arm
    reacher = Reacher(arm, load_primitives(prims), ReachSettings(k=8))
    q0 = read_database(db_path).q0[0]
    try:
        result = reacher.solve(q0, np.array(target), clearance=asked)
    except InputError:
        return  # refused: fine
    if result.status == "ok":
        assert result.clearance["min_self_clearance_m"] >= asked.clearance_m
        assert mesh_contacts(arm, ROBOTS_DIR / urdf, result.q) == 0, target


def test_self_collision_is_on_by_default_for_a_body_not_for_a_hand():
    """On when locked links lie off the tip's subtree (TALOS's torso), not for a gripper's."""
    panda = ArmModel(ROBOTS_DIR / "panda_description/urdf/panda.urdf", "panda_hand")
    assert panda.locked and not panda.locked_body  # its fingers, below the hand
    assert not default_self_collision(panda) and asked_clearance(panda) is None
    urdf, tip, _ = HUMANOIDS["talos"]
    talos = ArmModel(ROBOTS_DIR / urdf, tip)
    assert "torso_1_joint" in talos.locked_body
    assert not any(name.startswith("gripper_left") for name in talos.locked_body)
    assert default_self_collision(talos) and asked_clearance(talos).self_collision
    assert asked_clearance(talos, self_collision=False) is None


def test_bench_scenes_tiny(hrp2_source):
    """The benchmark's rows on two tasks: counts that add up, no colliding ok answer."""
    db, p = hrp2_source
    load_script("scene_reachability")  # the script it imports the reachability rule from
    bench = load_script("bench_scenes")
    reacher = Reacher(HRP2, p, ReachSettings(k=15))
    tasks = [(db.q0[i], HRP2.hand(db.q[i][:, -1])) for i in (0, 4)]
    args = argparse.Namespace(
        clearance=0.02,
        drop=0.005,
        box=0.05,
        pole=0.02,
        side=0.08,
        repeat=1,
        cpu=True,
        reachable={},
    )
    rows = bench.bench_scenes(reacher, tasks, args)
    assert set(rows) == set(bench.SCENES)
    for row in rows.values():
        assert row["answered"] + row["refused"] == 2
        assert row["colliding_ok"] == 0
        assert sum(row.get("statuses", {}).values()) == row["answered"]
        if row["answered"]:  # every answer here ok: each shows its task reachable itself
            assert row["shown_reachable"] == row["ok_of_reachable"] == row["ok"]
            assert row["not_shown_reachable"] == row["answered"] - row["shown_reachable"]


@pytest.mark.slow  # a reacher's set-up and one SLSQP
def test_an_end_posture_with_the_clearance(hrp2_source):
    """The reachability rule's end postures: the hand on the target, the arm clear (coal)."""
    db, p = hrp2_source
    reach = load_script("scene_reachability")
    reacher = Reacher(HRP2, p, ReachSettings(k=15))
    q0, target = db.q0[0], HRP2.hand(db.q[0][:, -1])
    free = reacher.solve(q0, target)
    bodies = ArmBodies.of(HRP2)
    forearm = [c.link for c in bodies.capsules].index("forearm_link")
    centre = bodies.ends(free.q[-1])[forearm].mean(axis=0)  # on the free end's forearm
    scene = load_scene({"spheres": [{"center": centre.tolist(), "radius": 0.02}]})
    assert least_distance(HRP2, bodies, scene, free.q[-1:]) < 0
    asked = AskedClearance(scene, 0.02)
    ends = reach.clear_end_postures(reacher, asked, target, [free.q[-1]], uniform=0, most=1)
    assert len(ends) == 1
    for q in ends:
        assert np.linalg.norm(HRP2.hand(q) - target) <= 1e-6
        assert np.all(q >= HRP2.lower) and np.all(q <= HRP2.upper)
        assert least_distance(HRP2, ArmBodies.of(HRP2), scene, q[None]) >= 0.02


@pytest.mark.slow
def test_bench_scenes_baselines_tiny(hrp2_source):
    """The baselines' rows on one task: ok split into colliding and success, a time each."""
    db, p = hrp2_source
    load_script("scene_reachability")
    bench = load_script("bench_scenes")
    reacher = Reacher(HRP2, p, ReachSettings(k=15))
    promp = bench.ProMPBaseline.from_database(db)
    tasks = [(db.q0[0], HRP2.hand(db.q[0][:, -1]))]
    args = argparse.Namespace(clearance=0.02, drop=0.005, box=0.05, pole=0.02, side=0.08)
    rows = bench.bench_baselines(reacher, promp, ["promp", "pink"], tasks, args)
    assert set(rows) == {"promp", "pink"}
    assert rows["promp"]["table"]["answered"] == 1  # the table never refuses a task
    for by_scene in rows.values():
        for row in by_scene.values():
            assert row["ok"] <= row["answered"] <= 1
            assert row["colliding_ok"] + row["success"] == row["ok"]
            if row["answered"]:
                assert row["median_ms"] > 0 and row["median_free_ms"] > 0


def test_a_scene_is_drawn_in_rerun():
    """Every kind of obstacle logs under /scene/obstacles (a recording in memory)."""
    import rerun as rr

    from primopt.viz.robot import log_obstacles

    rec = rr.RecordingStream("primopt-test")
    memory = rec.memory_recording()
    scene = load_scene(
        {
            "spheres": [{"center": [0.3, 0, 0], "radius": 0.05}],
            "boxes": [{"center": [0.2, 0, 0], "size": [0.1, 0.1, 0.1]}],
            "capsules": [{"a": [0, 0, 0], "b": [0, 0, 0.3], "radius": 0.02}],
            "planes": [{"normal": [0, 0, -1], "offset": 0.5}],
        }
    ).to_dict()
    log_obstacles(rec, scene)
    rec.flush()
    data = memory.drain_as_bytes()
    for kind in ("spheres", "boxes", "capsules", "planes"):
        assert f"scene/obstacles/{kind}".encode() in data


def _mesh_distances(arm: ArmModel, links: tuple[str, str], postures: np.ndarray) -> np.ndarray:
    """The least distance (P,) m of two links' collision meshes at postures (P, n) rad.

    pinocchio's GeometryModel of the URDF on the arm's model and coal's distance of every
    pair of the two links' shapes: independent of the capsules and of the bisection.
    """
    geom = pin.buildGeomFromUrdf(
        arm.model, str(arm.urdf_path), pin.COLLISION, str(ROBOTS_DIR.parent.parent)
    )
    objects = geom.geometryObjects
    side = [
        [k for k, g in enumerate(objects) if arm.model.frames[g.parentFrame].name == link]
        for link in links
    ]
    for a in side[0]:
        for b in side[1]:
            geom.addCollisionPair(pin.CollisionPair(a, b))
    data, gdata = arm.model.createData(), geom.createData()
    out = []
    for q in postures:
        pin.computeDistances(arm.model, data, geom, gdata, q)
        out.append(min(r.min_distance for r in gdata.distanceResults))
    return np.array(out)


@pytest.mark.slow
def test_a_pair_the_joint_limits_keep_apart_is_left_out_and_a_real_contact_is_not(tmp_path):
    """TALOS's forearm and gripper motor: capsules near 20 mm, meshes proved apart; not the torso.

    The bisection's verdicts are checked against coal on the meshes at random postures
    within the limits: the pair proved apart never comes nearer than the clearance, the pair
    refuted does at some posture. ``self_pairs`` leaves out the first only with the proof.
    """
    from primopt.scene import apart

    urdf, _, _ = HUMANOIDS["talos"]
    arm = ArmModel(ROBOTS_DIR / urdf, "gripper_right_base_link")  # the arm, torso locked
    bodies = ArmBodies.of(arm)
    links = [c.link for c in bodies.capsules]
    index = {name: k for k, name in enumerate(links)}
    forearm = (index["arm_right_5_link"], index["gripper_right_motor_single_link"])
    torso = (index["arm_right_3_link"], index["torso_2_link"])
    meshes = apart.MeshDistance(bodies)
    assert apart.proved_apart(bodies, *forearm, 0.02, meshes)
    assert not apart.proved_apart(bodies, *torso, 0.02, meshes)
    postures = np.random.default_rng(0).uniform(arm.lower, arm.upper, (300, arm.n))
    assert _mesh_distances(arm, ("arm_right_5_link", links[forearm[1]]), postures).min() >= 0.02
    assert _mesh_distances(arm, ("arm_right_3_link", "torso_2_link"), postures).min() < 0.02
    lower_arm = (index["arm_right_4_link"], index["torso_2_link"])  # 4 joints: not tried
    without = bodies.self_pairs(arm.rest_posture, 0.02, prove_apart=False)
    assert forearm in without and lower_arm in without  # the capsules alone check both
    with_proof = bodies.self_pairs(arm.rest_posture, 0.02)
    assert forearm not in with_proof and lower_arm in with_proof


def _answer(status: str, final_m: float, least_m: float | None) -> ReachResult:
    """A reach answer with a final error and (when not None) a checked least self distance."""
    path = np.zeros((2, 3))
    checked = None
    if least_m is not None:
        checked = {"clearance_m": 0.02, "min_clearance_m": None, "min_self_clearance_m": least_m}
    numbers = dict(final_error_m=final_m, max_path_error_m=final_m, solve_ms=0.0, iterations=1)
    paths = dict(alpha=np.zeros(1), q=path, hand=path, reference=path)
    return ReachResult(
        status,
        1,
        **numbers,
        **paths,
        joint_limit_margin_rad=0.1,
        solver_status="x",
        clearance=checked,
    )


def test_a_colliding_answer_is_not_kept_over_a_clear_one():
    through = _answer("failed", 1e-10, -0.0508)  # the hand on the target, through the torso
    short = _answer("failed", 1e-9, 0.0195)  # the hand on the target, 0.5 mm short
    clear = _answer("infeasible", 0.03, 0.021)  # 3 cm short of the target, clear
    assert _better(short, through) and not _better(through, short)
    assert _better(clear, short) and _better(clear, through)
    assert _better(_answer("ok", 0.0, 0.02), clear)
    assert _better(_answer("ok", 1e-6, 0.02), _answer("ok", 2e-6, 0.03))  # the final error
    assert _better(_answer("infeasible", 0.01, 0.025), clear)  # both clear: the final error
    # nothing asked: the status, then the final error, as before
    assert _better(_answer("infeasible", 0.1, None), _answer("failed", 0.0, None))
    assert _better(_answer("failed", 0.0, None), _answer("infeasible", 0.1, None), False)
    # the second start's answer is kept only when better by that rule
    reacher = SimpleNamespace(_nearest=lambda q0, target: np.zeros(1))
    answers = iter([short, through])
    kept = Reacher._starts(reacher, lambda *a, **k: next(answers), 0, 0, 0, 0, 0, True, {})
    assert kept is short and kept.iterations == 2


@pytest.mark.slow
def test_a_self_pair_moves_apart_only_by_the_joints_between_its_links():
    """G1's torso+arm: a pair's distance changes by at most its pair reach along a motion.

    Along random linear joint motions, the closed-form distance of every self pair changes by
    at most ``|dq| @ pair_reach`` (the joints between the two links; those that carry both do
    not move them apart), which is smaller than the two capsules' reaches added (the former
    margin) for the torso and the shoulder, the waist's joints carrying both.
    """
    from primopt.arm import ArmSpec
    from primopt.scene.distance import capsule_capsule

    urdf = ROBOTS_DIR / "g1_description/urdf/g1_29dof_rev_1_0.urdf"
    arm = ArmSpec.resolve(str(urdf), tip_frame="right_wrist_yaw_link", chain="torso+arm").load()
    bodies = ArmBodies.of(arm)
    pairs = bodies.self_pairs(arm.rest_posture, 0.02, prove_apart=False)
    rng = np.random.default_rng(1)
    start = rng.uniform(arm.lower, arm.upper, (40, arm.n))
    step = rng.normal(0.0, 0.3, (40, arm.n))
    along = np.linspace(0.0, 1.0, 6)
    path = (start[:, None] + along[None, :, None] * step[:, None]).reshape(-1, arm.n)
    ends = bodies.path_ends(path).reshape(40, len(along), -1, 2, 3)
    for i, j in pairs:
        d = capsule_capsule(
            ends[:, :, i, 0].reshape(-1, 3),
            ends[:, :, i, 1].reshape(-1, 3),
            bodies.radius[i],
            ends[:, :, j, 0].reshape(-1, 3),
            ends[:, :, j, 1].reshape(-1, 3),
            bodies.radius[j],
        ).distance.reshape(40, len(along))
        bound = np.abs(step) @ bodies.pair_reach(i, j)  # (40,) over the whole motion
        assert np.all(np.abs(d - d[:, :1]) <= along * bound[:, None] + 1e-9)
        assert np.all(bodies.pair_reach(i, j) <= bodies.reach[i] + bodies.reach[j])
    links = [c.link for c in bodies.capsules]
    pair = (links.index("torso_link"), links.index("right_shoulder_roll_link"))
    assert pair in pairs
    waist = [arm.joint_names.index(n) for n in arm.joint_names if n.startswith("waist")]
    assert np.all(bodies.pair_reach(*pair)[waist] == 0) and np.all(bodies.reach[pair[1], waist] > 0)


def test_the_kept_distances_are_those_made_anew(monkeypatch):
    """After the working set grows, the distances kept of other weights are made again.

    Beyond its bound and :data:`ACTIVE_M` a box's distance may be a lower bound only; once its
    point and pair join the working set (rows at a path near the box) it is exact, and the
    distances kept of a path far from the box before then must not be its bounds.
    """
    bodies = ArmBodies.of(HRP2)
    kinematics = CapsuleKinematics(bodies)
    rng = np.random.default_rng(3)
    j, k = 6, 4
    start = HRP2.rest_posture + rng.normal(0, 0.05, (j, HRP2.n))
    phi = rng.normal(0, 0.02, (j, HRP2.n, k))
    phi[0] = 0.0
    near, away = np.zeros(k), np.full(k, 2.0)
    hand = bodies.ends(start[-1])[bodies.moving[-1]].mean(axis=0)
    box = {"boxes": [{"center": (hand + [0.0, 0.0, 0.08]).tolist(), "size": [0.04] * 3}]}
    asked = AskedClearance(load_scene(box), 0.02)
    limits = (np.zeros((0, k)), np.zeros(0), np.zeros(0))
    monkeypatch.setattr(clearance, "feasible_fraction", lambda *a: 1.0)  # the whole distances
    rows = ClearanceRows(kinematics, asked, [], start, phi)
    bounds = rows.at(away)[1].copy()  # kept, beyond ACTIVE_M: lower bounds
    assert rows.rows(near, limits) is not None
    fresh = ClearanceRows(kinematics, asked, [], start, phi)
    fresh._working[:] = rows._working
    made = fresh.at(away)[1]
    assert np.any(made != bounds)  # the working set's distances are exact now, not bounds
    assert np.array_equal(rows.at(away)[1], made)


@pytest.mark.parametrize("ok_at", [None, ("first", 1), ("every", 0)])
def test_the_detour_starts_are_tried_with_each_hold_in_turn(ok_at):
    """Every start with only its first solve holding all rows, then with every round holding.

    The first ``ok`` answer ends the detours; with none, every start is tried both ways and
    the better answer kept (here the nearest the target).
    """
    import primopt.reach.rounds as rounds_module

    starts = np.zeros((3, 1))
    tried = []

    def attempt(q0, target, par, m, x0, hold="", **asked):
        tried.append((hold, len(tried) % len(starts)))
        status = "ok" if (hold, tried[-1][1]) == ok_at else "infeasible"
        return _answer(status, 0.0 if status == "ok" else 0.01 * len(tried), 0.03)

    reacher = SimpleNamespace(detour_starts=lambda *a: starts, _attempt=attempt)
    query = SimpleNamespace(asked=None, pairs=[], check=SimpleNamespace(columns=None))
    first = _answer("infeasible", 1.0, 0.03)
    result = rounds_module.detours(reacher, first, None, None, None, None, {"clearance": query})
    holds = [(hold, i) for hold in rounds_module.HOLDS for i in range(len(starts))]
    assert rounds_module.HOLDS == ("first", "every")
    if ok_at is None:
        assert tried == holds and result.status == "infeasible"
        assert result.final_error_m == 0.01 and result.solver.endswith("(detour)")
    else:
        assert tried == holds[: holds.index(ok_at) + 1] and result.status == "ok"
    assert result.iterations == 1 + len(tried)
