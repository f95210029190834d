"""The energy optimum among obstacles: the CasADi distances, the rows, the movement, the check.

The CasADi distances are compared with the NumPy closed forms of :mod:`primopt.scene.distance`
at random segments, the capsules' CasADi placements with pinocchio's; a solved movement's
clearance is checked here on the joint path resampled 20 times denser with those closed forms
(not the NLP's rows, nor the synthesizer's coal check).
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import casadi as ca
import numpy as np
import pytest
from clirun import primopt
from scriptfiles import load_script

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import InputError
from primopt.movement import Task
from primopt.primitives import extract
from primopt.reach.clearance import SUBSTEPS, AskedClearance, PathCheck, resampling
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.scene import ArmBodies, load_scene
from primopt.scene.distance import capsule_capsule, capsule_obstacle
from primopt.scene.symbolic import (
    BOX_STEP_M,
    NORM_FLOOR_M,
    box_steps,
    capsule_ends,
    segment_segment,
)
from primopt.scene.symbolic import capsule_obstacle as capsule_obstacle_expr
from primopt.synthesis.clearance import MISSED, OptimumClearance, SceneClearance
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer
from primopt.tasks.grids import REST_POSTURE

HRP2 = ArmModel.bundled()
SETTINGS = OCPSettings(samples=11, max_iter=300)
SCENE = {
    "spheres": [{"center": [0.1, 0.2, 0.3], "radius": 0.05}],
    "boxes": [{"center": [0.0, 0.1, 0.2], "size": [0.1, 0.2, 0.05], "quat": [0.5, 0.5, -0.5, 0.5]}],
    "capsules": [{"a": [0.0, 0.0, 0.0], "b": [0.2, 0.1, 0.0], "radius": 0.03}],
    "planes": [{"normal": [0.1, 0.2, 1.0], "offset": -0.1}],
}


def test_the_casadi_distances_are_the_closed_forms():
    """Sphere, capsule, plane: equal; box: never above, short by at most half a step."""
    rng = np.random.default_rng(3)
    a, b = ca.SX.sym("a", 3), ca.SX.sym("b", 3)
    length = 0.25
    ends = rng.normal(0.0, 0.2, (300, 3))
    way = rng.normal(0.0, 1.0, (300, 3))
    seconds = ends + length * way / np.linalg.norm(way, axis=1, keepdims=True)
    seconds[:20] = ends[:20]  # points
    for ob in load_scene(SCENE).obstacles:
        expected = capsule_obstacle(ends, seconds, np.full(300, 0.04), ob).distance
        f = ca.Function("d", [a, b], [capsule_obstacle_expr(a, b, 0.04, ob, length)])
        got = np.array(f.map(300)(ends.T, seconds.T)).ravel()
        if ob.kind == "box":
            assert np.all(got <= expected + NORM_FLOOR_M)
            assert np.all(expected - got <= BOX_STEP_M / 2 + 2 * NORM_FLOOR_M)
        else:
            assert np.allclose(got, expected, atol=1e-8), ob.kind


def test_the_casadi_segment_distance_is_the_closed_form():
    rng = np.random.default_rng(4)
    ends = [ca.SX.sym(name, 3) for name in ("a1", "b1", "a2", "b2")]
    f = ca.Function("d", ends, [segment_segment(*ends)])
    points = rng.normal(0.0, 0.2, (4, 300, 3))
    points[3, :50] = points[2, :50] + 0.3 * (points[1, :50] - points[0, :50])  # parallel
    expected = capsule_capsule(points[0], points[1], 0.0, points[2], points[3], 0.0).distance
    got = np.array([float(f(*(p[i] for p in points))) for i in range(300)])
    assert np.allclose(got, expected, atol=1e-9)


def test_the_casadi_capsules_are_placed_as_pinocchio_places_them():
    bodies = ArmBodies.of(HRP2)
    q = ca.SX.sym("q", HRP2.n)
    ends = ca.Function(
        "ends", [q], [ca.vertcat(*[ca.vertcat(*e) for e in capsule_ends(bodies, q)])]
    )
    for posture in np.random.default_rng(5).uniform(-1.0, 1.0, (5, HRP2.n)):
        got = np.array(ends(posture)).reshape(-1, 2, 3)
        assert np.allclose(got, bodies.ends(posture), atol=1e-12)


def test_the_rows_are_the_margin_rule_of_the_closed_forms():
    """Each row: a pair's distance at a point less half its interval's reach margin."""
    rng = np.random.default_rng(6)
    scene = load_scene({k: v for k, v in SCENE.items() if k != "boxes"})
    keep = OptimumClearance(HRP2, AskedClearance(scene, 0.02))
    q = np.array(REST_POSTURE) + rng.normal(0.0, 0.3, (4, HRP2.n))
    rows = ca.Function("rows", [x := ca.MX.sym("q", HRP2.n, 4)], [keep.rows(x)])
    got = np.array(rows(q.T)).ravel()
    assert len(got) == keep.row_count(4)
    path = resampling(4, SUBSTEPS) @ q
    ends = keep.bodies.path_ends(path)
    moving = keep.bodies.moving
    dist = np.array(
        [
            capsule_obstacle(ends[:, c, 0], ends[:, c, 1], keep.bodies.radius[c], ob).distance
            for ob in scene.obstacles
            for c in moving
        ]
    )  # (Q, R)
    reach = np.array([keep.bodies.reach[c] for _ in scene.obstacles for c in moving])
    half = 0.5 * reach @ np.abs(np.diff(path, axis=0)).T  # (Q, R - 1)
    expected = np.concatenate(
        [(dist[:, 1:] - half).T.ravel(), (dist[:, 1:-1] - half[:, 1:]).T.ravel()]
    )
    smoothing = 0.5 * reach.sum(axis=1).max() * 1e-3  # |dq| smoothed from above, per joint
    assert np.allclose(got, expected, atol=smoothing)
    assert np.all(got <= expected + NORM_FLOOR_M)  # the rows are never looser


def test_a_box_has_a_row_per_point_whose_least_is_the_closed_form():
    """Per capsule, the least of its points' rows: never above, at most half a step short."""
    scene = load_scene({"boxes": SCENE["boxes"]})
    keep = OptimumClearance(HRP2, AskedClearance(scene, 0.02))
    bodies = keep.bodies
    sizes = [
        box_steps(float(np.linalg.norm(bodies.capsules[c].b - bodies.capsules[c].a))) + 1
        for c in bodies.moving
    ]
    assert keep.count == sum(sizes)
    for posture in np.random.default_rng(7).uniform(-1.0, 1.0, (5, HRP2.n)):
        rows = np.array(keep.distances(posture)).ravel()
        least = [part.min() for part in np.split(rows, np.cumsum(sizes)[:-1])]
        ends = bodies.ends(posture)[bodies.moving]
        expected = capsule_obstacle(
            ends[:, 0], ends[:, 1], bodies.radius[bodies.moving], scene.obstacles[0]
        ).distance
        assert np.all(least <= expected + NORM_FLOOR_M)
        assert np.all(expected - least <= BOX_STEP_M / 2 + 2 * NORM_FLOOR_M)


def test_the_scene_survives_the_plain_form():
    asked = AskedClearance(load_scene(SCENE), 0.03, False, frozenset({frozenset(("a", "b"))}))
    plain = SceneClearance.of(asked)
    again = plain.asked()
    assert isinstance(hash(plain), int) and again.clearance_m == 0.03
    assert again.disabled == asked.disabled and not again.self_collision
    for ob, back in zip(asked.scene.obstacles, again.scene.obstacles, strict=True):
        assert (ob.kind, ob.name) == (back.kind, back.name)
        for key, value in ob.data.items():
            assert np.allclose(back.data[key], value, atol=1e-12), (ob.kind, key)


def least_distance(bodies: ArmBodies, scene, q: np.ndarray, dense: int = 20) -> float:
    """The least closed-form distance (m) of the moving capsules along q (J, n), resampled."""
    ends = bodies.path_ends(resampling(len(q), dense) @ q)
    return min(
        float(capsule_obstacle(ends[:, c, 0], ends[:, c, 1], bodies.radius[c], ob).distance.min())
        for ob in scene.obstacles
        for c in bodies.moving
    )


@pytest.fixture(scope="module")
def reach_task():
    """A task from rest and its free optimum (J = 11)."""
    muscles = SynthesisConfig().resolved_muscles(HRP2)
    q0 = np.array(REST_POSTURE)
    target = HRP2.hand((q0 + np.array([-0.6, -0.3, 0.4, -0.5, 0.5, 0.4]))[None])[0]
    task = Task(q0, target, 1.0)
    free = Synthesizer(HRP2, muscles, SETTINGS).solve(task)[0]
    assert free.converged
    return muscles, task, free


def sphere_on_the_path(free, offset: float = 0.03) -> dict:
    """A sphere of radius 0.03 m just beside the middle of the free optimum's hand path."""
    hand = free.hand
    side = np.cross(hand[-1] - hand[0], [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    centre = hand[len(hand) // 2] + offset * side
    return {"spheres": [{"center": centre.tolist(), "radius": 0.03}]}


@pytest.mark.slow
def test_the_constrained_optimum_goes_around_a_sphere_the_free_one_goes_through(reach_task):
    muscles, task, free = reach_task
    scene = load_scene(sphere_on_the_path(free))
    bodies = ArmBodies.of(HRP2)
    assert least_distance(bodies, scene, free.q) < 0  # the free optimum runs through it
    keep = OptimumClearance(HRP2, AskedClearance(scene, 0.02))
    movement = Synthesizer(HRP2, muscles, SETTINGS, clearance=keep).solve(task)[0]
    assert movement.converged, movement.status
    assert movement.final_error_m <= 1e-4
    checked = least_distance(bodies, scene, movement.q)
    assert checked >= 0.02, checked
    assert movement.clearance["min_clearance_m"] == pytest.approx(checked, abs=1e-3)
    assert movement.cost > free.cost  # going around costs effort


@pytest.mark.slow
def test_a_movement_the_check_finds_too_near_is_not_converged(reach_task, monkeypatch):
    """Rows met are not enough: coal's check saying near makes the movement Clearance_Missed."""
    muscles, task, free = reach_task
    far = load_scene({"planes": [{"normal": [0.0, 0.0, 1.0], "offset": -5.0}]})
    keep = OptimumClearance(HRP2, AskedClearance(far, 0.02))
    real = PathCheck.nearest

    def near(self, path, closed=None):
        found, own = real(self, path, closed)
        assert found.distance_m > 4.0  # the plane is far: the rows held, the check says near
        return dataclasses.replace(found, distance_m=0.01), own

    monkeypatch.setattr(PathCheck, "nearest", near)
    movement = Synthesizer(HRP2, muscles, SETTINGS, clearance=keep).solve(task)[0]
    assert movement.status == MISSED and not movement.converged
    assert movement.clearance["min_clearance_m"] == 0.01
    assert movement.final_error_m <= 1e-4  # Ipopt converged: the check alone says no


@pytest.mark.slow
def test_a_target_or_start_inside_an_obstacle_is_refused(reach_task):
    muscles, task, _ = reach_task
    scene = load_scene({"spheres": [{"center": task.target.tolist(), "radius": 0.03}]})
    keep = OptimumClearance(HRP2, AskedClearance(scene, 0.02))
    with pytest.raises(InputError, match="inside"):
        Synthesizer(HRP2, muscles, SETTINGS, clearance=keep).solve(task)
    start = load_scene({"spheres": [{"center": HRP2.hand(task.q0).tolist(), "radius": 0.03}]})
    with pytest.raises(InputError, match="q0"):
        OptimumClearance(HRP2, AskedClearance(start, 0.02)).check_start(task.q0, task.target)


@pytest.mark.slow
@pytest.mark.e2e
def test_synthesize_command_obstacles(reach_task, tmp_path):
    """The reach's JSON keys, coal's clearance kept; a bad scene or clearance: exit 2, one line."""
    _, task, free = reach_task
    (tmp_path / "scene.json").write_text(json.dumps(sphere_on_the_path(free)))
    where = ["--q0=" + ",".join(map(str, task.q0)), "--target=" + ",".join(map(str, task.target))]
    args = ["synthesize", *where, "--samples", 11, "--obstacles", tmp_path / "scene.json"]
    run = primopt(*args, "--json")
    assert run.returncode == 0, run.stderr
    answer = json.loads(run.stdout)
    assert answer["converged"] and answer["min_clearance_m"] >= 0.02
    assert answer["clearance_m"] == 0.02 and answer["min_self_clearance_m"] is None
    assert set(answer["min_clearance_at"]) == {"sample", "time", "link", "obstacle"}
    scene = load_scene(answer["obstacles"])
    assert least_distance(ArmBodies.of(HRP2), scene, np.array(answer["q"])) >= 0.02
    (tmp_path / "bad.json").write_text(json.dumps({"cones": []}))
    for bad in (
        ["--obstacles", tmp_path / "bad.json"],
        ["--obstacles", tmp_path / "scene.json", "--clearance", "-0.1"],
        ["--clearance", "0.03"],
    ):
        run = primopt("synthesize", *where, "--samples", 11, *bad)
        assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
        assert "Traceback" not in run.stderr


@pytest.mark.slow
def test_bench_optimum_tiny(small_grid, monkeypatch):
    """The optimum's rows on one task and one scene: counts that add up, an effort >= 1."""
    out = small_grid(30)  # the suite's shared J = 30 build
    db = read_database(out)
    load_script("scene_reachability")  # the script it imports the reachability rule from
    bench = load_script("bench_scenes")
    far = {"planes": [{"normal": [0.0, 0.0, 1.0], "offset": -5.0}]}
    monkeypatch.setattr(bench, "SCENES", ("table",))
    monkeypatch.setattr(bench, "scenes_of", lambda *_: {"table": far})
    reacher = Reacher(HRP2, extract([out], k_max=15), ReachSettings(k=15))
    tasks = [(db.q0[0], HRP2.hand(db.q[0][:, -1]))]
    args = argparse.Namespace(clearance=0.02)
    row = bench.bench_optimum(reacher, tasks, args, db.q.shape[2], float(db.t[0][-1]))["table"]
    assert row["solved"] == row["optimum_ok"] == row["both_ok"] == 1, row
    assert row["optimum_least_clearance_m"] > 4.0 and row["colliding_optimum_ok"] == 0
    # the optimum is the least effort to the target: the reach answer's is no less
    assert row["effort_ratio_median"] >= 1.0 - 1e-3
    assert 0.0 < row["joint_rmse_rad_median"] < 0.5
