"""The capsules' batched kinematics and distances against pinocchio's, one posture at a time.

The references are pinocchio's forward kinematics and joint Jacobians of each posture
(:meth:`primopt.scene.ArmBodies.path_ends`, :meth:`~primopt.scene.ArmBodies.point_jacobians`),
the closed forms called for one posture and one pair at a time, and coal through pinocchio's
geometry at every point and pair of the check's resampling.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from primopt.arm import ArmModel
from primopt.reach.capsules import BATCH, CapsuleKinematics
from primopt.reach.clearance import (
    CHECK_SUBSTEPS,
    AskedClearance,
    ClearanceRows,
    PairColumns,
    PathCheck,
    resampling,
)
from primopt.scene import ArmBodies, capsule_capsule, capsule_obstacle, load_scene

HRP2 = ArmModel.bundled()
SCENE = {
    "spheres": [{"center": [0.3, -0.15, -0.3], "radius": 0.05}],
    "boxes": [
        {
            "center": [0.25, -0.3, -0.35],
            "size": [0.1, 0.2, 0.1],
            "quat": [0.92338, 0.1026, 0.30779, 0.20519],
        }
    ],
    "capsules": [{"a": [0.35, -0.1, -0.5], "b": [0.35, -0.1, -0.3], "radius": 0.02}],
    "planes": [{"normal": [0.0, 0.0, 1.0], "offset": -0.6}],
}

#: Obstacles beside the arm's rest posture (which the paths start from).
CHECK_SCENE = {
    "spheres": [{"center": [0.36, -0.25, -0.4], "radius": 0.05}],
    "boxes": [{"center": [0.2, 0.15, -0.35], "size": [0.1, 0.1, 0.1]}],
    "planes": [{"normal": [0.0, 0.0, 1.0], "offset": -0.7}],
}


@pytest.fixture(scope="module")
def kinematics():
    return CapsuleKinematics(ArmBodies.of(HRP2))


def _postures(rng, count: int) -> np.ndarray:
    return rng.uniform(HRP2.lower, HRP2.upper, (count, HRP2.n))


def test_the_batched_ends_and_jacobians_are_pinocchio_s(kinematics):
    """Ends and witness-point Jacobians of more postures than a batch, posture by posture."""
    rng = np.random.default_rng(0)
    bodies = kinematics.bodies
    path = _postures(rng, BATCH + 7)
    ends = bodies.path_ends(path)
    assert np.allclose(kinematics.path_ends(path), ends, atol=1e-12)
    capsule = rng.choice(bodies.moving, len(path))
    t = rng.uniform(0.0, 1.0, (len(path), 1))
    rows = np.arange(len(path))
    points = (1 - t) * ends[rows, capsule, 0] + t * ends[rows, capsule, 1]
    batched = kinematics.point_jacobians(path, capsule, points)
    one_by_one = [
        bodies.point_jacobians(q, capsule[i : i + 1], points[i : i + 1])[0]
        for i, q in enumerate(path)
    ]
    assert np.allclose(batched, one_by_one, atol=1e-12)


def test_the_batched_distances_are_the_per_point_ones(kinematics):
    """Every pair at every posture at once equals one closed-form call per posture and pair."""
    rng = np.random.default_rng(1)
    bodies = kinematics.bodies
    pairs = bodies.self_pairs(HRP2.rest_posture, 0.0)
    assert pairs  # the self pairs are in the batch too
    asked = AskedClearance(load_scene(SCENE), 0.02, True)
    columns = PairColumns(kinematics, asked, pairs)
    path = HRP2.rest_posture + rng.normal(0.0, 0.6, (9, HRP2.n))
    batched = columns.contacts(path)
    for p, q in enumerate(path):
        ends = bodies.ends(q)  # pinocchio
        expected = []
        for ob in asked.scene.obstacles:
            for c in bodies.moving:
                one = capsule_obstacle(ends[c, :1], ends[c, 1:], bodies.radius[c], ob)
                expected.append(one.distance[0])
        for i, j in pairs:
            one = capsule_capsule(
                ends[i, :1],
                ends[i, 1:],
                bodies.radius[i],
                ends[j, :1],
                ends[j, 1:],
                bodies.radius[j],
            )
            expected.append(one.distance[0])
        assert np.allclose(batched.distance[p], expected, atol=1e-12)


def test_the_culled_check_finds_coal_s_least_distance(kinematics):
    """The check's least distance is coal's over every point and pair of its resampling.

    On paths that come through an obstacle and on paths that pass it clear (within 6 cm of
    the clearance: the culling leaves most points and pairs to the closed forms there).
    """
    rng = np.random.default_rng(2)
    asked = AskedClearance(load_scene(CHECK_SCENE), 0.02)
    check = PathCheck(kinematics, asked, [])
    model, data = HRP2.model, HRP2.model.createData()
    geom_data = check.geom.createData()
    seen = {"through": 0, "clear": 0}
    for _ in range(12):
        path = HRP2.rest_posture + np.linspace(0, 1, 30)[:, None] * rng.normal(0, 0.3, HRP2.n)
        least = np.inf
        for q in resampling(len(path), CHECK_SUBSTEPS) @ path:
            pin.computeDistances(model, data, check.geom, geom_data, q)
            least = min(least, min(r.min_distance for r in geom_data.distanceResults))
        kind = "through" if least < 0 else "clear" if 0.02 < least < 0.08 else None
        if kind is None or seen[kind] == 2:
            continue
        seen[kind] += 1
        found, _ = check.nearest(path)
        assert found.distance_m == pytest.approx(least, abs=1e-9)
        # given the rows' closed forms of the same path (exact up to the clearance and
        # ACTIVE_M, lower bounds beyond), as the reacher gives them
        rows = ClearanceRows(kinematics, asked, [], path, np.zeros((len(path), HRP2.n, 1)))
        found, _ = check.nearest(path, rows.at(np.zeros(1))[1])
        assert found.distance_m == pytest.approx(least, abs=1e-9)
    assert seen == {"through": 2, "clear": 2}
