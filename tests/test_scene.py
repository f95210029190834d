"""The scene room: the scene file, the closed-form distances (against coal) and the capsules."""

import json

import coal
import numpy as np
import pinocchio as pin
import pytest

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.scene import ArmBodies, capsule_capsule, capsule_obstacle, load_scene
from primopt.scene.bodies import disabled_pairs, fit_capsule
from primopt.scene.distance import box_signed_distance, exit_distance

SCENE = {
    "spheres": [{"center": [0.3, 0.1, 0.2], "radius": 0.05}],
    "boxes": [
        {
            "center": [0.2, -0.3, 0.1],
            "size": [0.2, 0.1, 0.3],
            "quat": [0.92338, 0.1026, 0.30779, 0.20519],
        }
    ],
    "capsules": [{"a": [0.0, 0.4, 0.0], "b": [0.1, 0.4, 0.5], "radius": 0.03}],
    "planes": [{"normal": [0.0, 0.0, 2.0], "offset": -0.8}],
}


def test_a_scene_file_is_read_kind_by_kind(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(SCENE))
    scene = load_scene(str(path))
    assert [ob.name for ob in scene.obstacles] == [
        "spheres[0]",
        "boxes[0]",
        "capsules[0]",
        "planes[0]",
    ]
    plane = scene.obstacles[3].data
    assert np.allclose(plane["normal"], [0, 0, 1]) and plane["offset"] == pytest.approx(-0.4)
    assert np.allclose(
        scene.obstacles[1].data["rotation"].T @ scene.obstacles[1].data["rotation"], np.eye(3)
    )
    assert load_scene(scene.to_dict()).to_dict() == scene.to_dict()


@pytest.mark.parametrize(
    "bad, says",
    [
        ({"cylinders": []}, "one of spheres, boxes, capsules, planes"),
        ({"spheres": [{"center": [0, 0, 0], "radius": 0.1, "colour": 1}]}, "one of center, radius"),
        ({"spheres": [{"center": [0, 0, 0], "radius": -0.1}]}, "a radius in (0.0, 100.0] m"),
        ({"spheres": [{"center": [0, 0], "radius": 0.1}]}, "3 finite numbers"),
        (
            {"boxes": [{"center": [0, 0, 0], "size": [0.1, 0, 0.1]}]},
            "3 edge lengths in (0.0, 100.0] m",
        ),
        (
            {"boxes": [{"center": [0, 0, 0], "size": [0.1] * 3, "quat": [1, 1, 0, 0]}]},
            "unit quaternion",
        ),
        ({"planes": [{"normal": [0, 0, 0], "offset": 0}]}, "non-zero direction"),
        ({"capsules": [{"a": [0, 0, 0], "radius": 0.1}]}, "the keys a, b, radius"),
    ],
)
def test_a_bad_scene_is_refused_with_the_valid_range(bad, says):
    with pytest.raises(InputError, match="--obstacles") as err:
        load_scene(bad)
    assert says in str(err.value) and "\n" not in str(err.value)


def _coal_shape(ob):
    d = ob.data
    if ob.kind == "sphere":
        return coal.Sphere(d["radius"]), pin.SE3(np.eye(3), d["center"])
    if ob.kind == "box":
        return coal.Box(*(2 * d["half"])), pin.SE3(d["rotation"], d["center"])
    if ob.kind == "capsule":
        return _capsule(d["a"], d["b"], d["radius"])
    n = d["normal"]
    return coal.Halfspace(n, d["offset"]), pin.SE3.Identity()  # the solid n'p <= offset


def _capsule(a, b, r):
    axis = b - a
    length = np.linalg.norm(axis)
    z = axis / length
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    rot = np.column_stack([x, np.cross(z, x), z])
    return coal.Capsule(r, length), pin.SE3(rot, 0.5 * (a + b))


def coal_distance(shape1, place1, shape2, place2):
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    return coal.distance(
        shape1, coal.Transform3s(place1), shape2, coal.Transform3s(place2), req, res
    )


def test_an_endless_scene_or_srdf_file_is_refused_not_read_to_its_end(tmp_path):
    """A device (``/dev/zero``) is read only up to the input bound, then refused."""
    with pytest.raises(InputError, match="readable JSON scene file .*more than"):
        load_scene("/dev/zero")
    with pytest.raises(InputError, match="readable SRDF .*more than"):
        disabled_pairs("/dev/zero")
    with pytest.raises(InputError, match="an existing scene file"):
        load_scene(tmp_path / "missing.json")


def test_capsule_distances_match_coal():
    rng = np.random.default_rng(4)
    scene = load_scene(SCENE)
    a = rng.uniform(-0.5, 0.5, (40, 3))
    b = a + rng.uniform(-0.3, 0.3, (40, 3))
    radius = 0.02
    for ob in scene.obstacles:
        contact = capsule_obstacle(a, b, radius, ob)
        shape, place = _coal_shape(ob)
        for i in range(len(a)):
            cap, cap_place = _capsule(a[i], b[i], radius)
            expected = coal_distance(cap, cap_place, shape, place)
            if expected > 1e-6:  # coal's distance is unsigned in contact (0 or a depth)
                assert contact.distance[i] == pytest.approx(expected, abs=1e-6), ob.name
                assert np.linalg.norm(contact.point[i] - contact.other[i]) == pytest.approx(
                    contact.distance[i] + radius, abs=1e-6
                )
            else:
                assert contact.distance[i] < 1e-6, ob.name


def test_a_segments_least_box_distance_is_the_least_of_a_dense_sampling():
    """The closed-form candidates find the least signed distance, inside the box too."""
    rng = np.random.default_rng(11)
    box = load_scene(
        {"boxes": [{"center": [0.1, 0, 0], "size": [0.3, 0.1, 0.2], "quat": [0.9, 0.3, 0.3, 0.1]}]}
    ).obstacles[0]
    a = rng.uniform(-0.4, 0.4, (300, 3))
    b = a + rng.uniform(-0.5, 0.5, (300, 3))
    b[:20] = a[:20]  # points
    b[20:40, 1:] = a[20:40, 1:]  # along a base axis (the box is turned: not along its own)
    d = box.data
    found = capsule_obstacle(a, b, 0.0, box).distance
    t = np.linspace(0.0, 1.0, 4001)
    dense = (a[:, None] + t[None, :, None] * (b - a)[:, None]).reshape(-1, 3)
    sdf = box_signed_distance(dense, d["center"], d["half"], d["rotation"])[0]
    least = sdf.reshape(len(a), -1).min(axis=1)
    assert np.all(found <= least + 1e-12)
    assert np.all(found >= least - np.linalg.norm(b - a, axis=1) / 8000 - 1e-12)  # 1-Lipschitz
    assert (found < 0).sum() > 10  # some segments go through the box


def test_a_box_distance_beyond_far_is_a_lower_bound_and_exact_within():
    """Beyond ``far`` a box's distance may be a bound from below; within it, the exact one."""
    rng = np.random.default_rng(12)
    box = load_scene({"boxes": [{"center": [0.1, 0, 0], "size": [0.3, 0.1, 0.2]}]}).obstacles[0]
    a = rng.uniform(-0.6, 0.6, (300, 3))
    b = a + rng.uniform(-0.3, 0.3, (300, 3))
    radius = rng.uniform(0.0, 0.05, 300)
    exact = capsule_obstacle(a, b, radius, box).distance
    far = np.full(300, 0.25)
    bounded = capsule_obstacle(a, b, radius, box, far).distance
    assert np.all(bounded <= exact + 1e-12)
    near = exact <= far
    assert near.sum() > 30 and (~near).sum() > 30
    assert np.allclose(bounded[near], exact[near], atol=1e-12)
    assert np.all(bounded[~near & (bounded != exact)] > far[~near & (bounded != exact)])


@pytest.mark.parametrize("kind", ["sphere", "box"])
def test_the_exit_distance_is_where_the_ray_leaves_the_obstacle(kind):
    """From inside, along a direction: the surface at the exit, inside all the way before it.

    Against the obstacle's closed-form signed distance (checked against coal above) sampled
    along the ray; at least the depth.
    """
    rng = np.random.default_rng(4)
    ob = next(ob for ob in load_scene(SCENE).obstacles if ob.kind == kind)
    d = ob.data
    if kind == "sphere":
        way = rng.normal(size=(50, 3))
        way /= np.linalg.norm(way, axis=1, keepdims=True)
        inside = d["center"] + 0.9 * d["radius"] * rng.uniform(0, 1, (50, 1)) * way
    else:
        inside = d["center"] + (rng.uniform(-0.9, 0.9, (50, 3)) * d["half"]) @ d["rotation"].T
    zero = np.zeros(1)
    for p in inside:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        out = exit_distance(ob, p[None, :], direction)[0]
        ray = p + np.linspace(0.0, out, 200)[:, None] * direction
        sdf = capsule_obstacle(ray, ray, zero, ob).distance
        assert abs(sdf[-1]) <= 1e-12 and np.all(sdf[:-1] < 1e-12)
        assert out >= -sdf[0] - 1e-12  # at least the depth
    plane = next(ob for ob in load_scene(SCENE).obstacles if ob.kind == "plane")
    assert exit_distance(plane, inside[:1], direction) is None


def test_distance_derivatives_match_finite_differences():
    """n . dp is the derivative of the distance along a rigid motion of the segment."""
    rng = np.random.default_rng(7)
    scene = load_scene(SCENE)
    a = rng.uniform(-0.5, 0.5, (20, 3))
    b = a + rng.uniform(-0.3, 0.3, (20, 3))
    move = rng.normal(size=(20, 3))  # a translation and a rotation about the segment's a
    spin = rng.normal(size=(20, 3))
    h = 1e-6
    for ob in scene.obstacles:
        c0 = capsule_obstacle(a, b, 0.02, ob)
        ok = c0.distance > 1e-3  # away from the crossings, where the distance has a kink

        def moved(s):
            rot = np.stack([pin.exp3(s * w) for w in spin])
            return a + s * move, a + s * move + np.einsum("nij,nj->ni", rot, b - a)

        plus, minus = capsule_obstacle(*moved(h), 0.02, ob), capsule_obstacle(*moved(-h), 0.02, ob)
        numeric = (plus.distance - minus.distance) / (2 * h)
        velocity = move + np.cross(spin, c0.point - a)
        analytic = np.einsum("ni,ni->n", c0.normal, velocity)
        assert np.allclose(numeric[ok], analytic[ok], atol=1e-5), ob.name


def test_capsule_pairs_match_coal():
    rng = np.random.default_rng(9)
    a1, a2 = rng.uniform(-0.3, 0.3, (2, 30, 3))
    b1, b2 = a1 + rng.normal(0, 0.2, (30, 3)), a2 + rng.normal(0, 0.2, (30, 3))
    contact = capsule_capsule(a1, b1, 0.01, a2, b2, 0.02)
    for i in range(30):
        expected = coal_distance(*_capsule(a1[i], b1[i], 0.01), *_capsule(a2[i], b2[i], 0.02))
        if expected > 1e-6:
            assert contact.distance[i] == pytest.approx(expected, abs=1e-6)


def test_a_fitted_capsule_holds_every_point():
    rng = np.random.default_rng(2)
    points = rng.normal(size=(300, 3)) * [0.02, 0.05, 0.2] + [0.1, 0.0, 0.3]
    a, b, r = fit_capsule(points)
    contact = capsule_capsule(points, points, 0.0, np.tile(a, (300, 1)), np.tile(b, (300, 1)), r)
    assert contact.distance.max() <= 1e-9
    assert r < 0.2  # the long axis is the segment's, not the radius


def test_the_point_jacobians_match_finite_differences():
    arm = ArmModel.bundled()
    bodies = ArmBodies.of(arm)
    q = arm.rest_posture + 0.2
    ends = bodies.ends(q)
    capsule = np.arange(len(bodies.capsules))
    points = 0.3 * ends[:, 0] + 0.7 * ends[:, 1]
    jac = bodies.point_jacobians(q, capsule, points)
    h = 1e-6
    for k in range(arm.n):
        dq = np.zeros(arm.n)
        dq[k] = h
        e1, e0 = bodies.ends(q + dq), bodies.ends(q - dq)
        numeric = (0.3 * (e1[:, 0] - e0[:, 0]) + 0.7 * (e1[:, 1] - e0[:, 1])) / (2 * h)
        assert np.allclose(jac[:, :, k], numeric, atol=1e-6)


def test_the_reach_bounds_each_capsule_s_speed():
    """|dp/dq_h| <= reach[c, h] at random postures: the margin between samples holds."""
    arm = ArmModel.bundled()
    bodies = ArmBodies.of(arm)
    rng = np.random.default_rng(3)
    for q in rng.uniform(arm.lower, arm.upper, (20, arm.n)):
        ends = bodies.ends(q)
        for end in (0, 1):
            jac = bodies.point_jacobians(q, np.arange(len(ends)), ends[:, end])
            assert np.all(np.linalg.norm(jac, axis=1) <= bodies.reach + 1e-9)


def test_self_pairs_leave_out_neighbours_and_the_srdf_s(tmp_path):
    arm = ArmModel.bundled()
    bodies = ArmBodies.of(arm)
    links = [c.link for c in bodies.capsules]
    pairs = {(links[i], links[j]) for i, j in bodies.self_pairs(arm.rest_posture, 0.0)}
    assert ("upper_arm_link", "hand_link") in pairs
    assert ("upper_arm_link", "forearm_link") not in pairs  # adjacent
    srdf = tmp_path / "arm.srdf"
    srdf.write_text(
        '<robot name="x"><disable_collisions link1="hand_link" link2="upper_arm_link"/></robot>'
    )
    disabled = disabled_pairs(srdf)
    pairs = {(links[i], links[j]) for i, j in bodies.self_pairs(arm.rest_posture, 0.0, disabled)}
    assert ("upper_arm_link", "hand_link") not in pairs
    with pytest.raises(InputError, match="--srdf"):
        disabled_pairs(tmp_path / "missing.srdf")
