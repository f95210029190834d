"""Distances between the arm's capsules and the scene's obstacles, closed forms in NumPy.

Every function takes N segments at once (the link capsules' axes, (N, 3) endpoints ``a``,
``b``, m) and returns a :class:`Contact`: the signed distance (m; negative inside an obstacle
where that is defined), the witness point on each segment and the unit normal ``n`` from the
obstacle to the segment. The distance's derivative along a rigid motion of the segment is
``n . dp`` with ``dp`` the witness point's velocity (the envelope theorem: the witness is a
minimiser), which is how :mod:`primopt.scene.bodies` gives its Jacobian.

- sphere and capsule obstacles: the closest points of a segment to a point and to a segment
  (Ericson, *Real-Time Collision Detection*, 5.1.9), minus the radii;
- a box: the box's signed distance function is convex, so along the segment it has one
  minimum, found by ternary search (:data:`SEARCH_STEPS`);
- a half-space ``normal . p >= offset``: the lower endpoint's height above the plane.

Segment pairs that cross have distance -(r1 + r2) there at most: a capsule's distance is
signed only down to its axis.

May use: numpy, :mod:`primopt.scene.scene`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from primopt.scene.scene import Obstacle

#: Steps of the ternary search of a segment against a box: the bracket ends (2/3)^50, about
#: 2e-9 of the segment's length.
SEARCH_STEPS = 50
_EPS = 1e-12


class Contact(NamedTuple):
    """Distances of N segments (N,) m, their witness points (N, 3) and unit normals (N, 3).

    ``other`` (N, 3): the witness point on the obstacle's surface (or the other capsule's):
    ``point - (distance + radius) normal``, radius the segment's capsule's.
    """

    distance: np.ndarray
    point: np.ndarray
    other: np.ndarray
    normal: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of v made unit; a zero row becomes +z (any direction is a normal there)."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    fallback = np.broadcast_to([0.0, 0.0, 1.0], v.shape)
    return np.where(norm > _EPS, v / np.maximum(norm, _EPS), fallback)


def closest_to_point(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The parameter t (N,) in [0, 1] of the point of segments a-b nearest to p (N or 1, 3)."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    t = np.einsum("ij,ij->i", p - a, d) / np.maximum(dd, _EPS)
    return np.clip(np.where(dd > _EPS, t, 0.0), 0.0, 1.0)


def closest_segments(
    a1: np.ndarray, b1: np.ndarray, a2: np.ndarray, b2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The parameters (s, t) (N,) of the closest points of segments a1-b1 and a2-b2."""
    d1, d2, r = b1 - a1, b2 - a2, a1 - a2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e - b * b
    safe_a, safe_e = np.maximum(a, _EPS), np.maximum(e, _EPS)
    s = np.where(
        denom > _EPS * np.maximum(a * e, 1.0),
        np.clip((b * f - c * e) / np.maximum(denom, _EPS), 0.0, 1.0),
        0.0,
    )
    t = (b * s + f) / safe_e
    low, high = t < 0.0, t > 1.0
    s = np.where(
        low, np.clip(-c / safe_a, 0.0, 1.0), np.where(high, np.clip((b - c) / safe_a, 0.0, 1.0), s)
    )
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments (points)
    point1, point2 = a <= _EPS, e <= _EPS
    t = np.where(point1, np.clip(f / safe_e, 0.0, 1.0), t)
    s = np.where(point1, 0.0, s)
    s = np.where(point2 & ~point1, np.clip(-c / safe_a, 0.0, 1.0), s)
    t = np.where(point2, 0.0, t)
    return s, t


def capsule_capsule(
    a1: np.ndarray, b1: np.ndarray, r1: float, a2: np.ndarray, b2: np.ndarray, r2: float
) -> Contact:
    """Distances of capsules (a1, b1, r1) to capsules (a2, b2, r2), N pairs, m.

    The radii one each or (N,) each.
    """
    r1, r2 = np.asarray(r1, dtype=float), np.asarray(r2, dtype=float)
    s, t = closest_segments(a1, b1, a2, b2)
    p1 = a1 + s[:, None] * (b1 - a1)
    p2 = a2 + t[:, None] * (b2 - a2)
    gap = p1 - p2
    normal = _unit(gap)
    return Contact(np.linalg.norm(gap, axis=1) - r1 - r2, p1, p2 + r2[..., None] * normal, normal)


def box_signed_distance(
    p: np.ndarray, center: np.ndarray, half: np.ndarray, rotation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The signed distance (N,) m of points p (N, 3) to a box and its gradient (N, 3), unit."""
    local = (p - center) @ rotation
    q = np.abs(local) - half
    outside = np.maximum(q, 0.0)
    out_norm = np.linalg.norm(outside, axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    sign = np.where(local < 0.0, -1.0, 1.0)
    face = np.eye(3)[np.argmax(q, axis=1)] * sign
    grad_local = np.where(
        (out_norm > _EPS)[:, None], sign * outside / np.maximum(out_norm, _EPS)[:, None], face
    )
    return out_norm + inside, grad_local @ rotation.T


def _segment_box(a: np.ndarray, b: np.ndarray, ob: Obstacle) -> np.ndarray:
    """The parameter t (N,) of the segments' point of least signed distance to box ``ob``.

    Ternary search of the convex signed distance along each segment, kept to the better of
    the result and the two endpoints.
    """
    d = ob.data

    def f(t: np.ndarray) -> np.ndarray:
        p = a + t[:, None] * (b - a)
        return box_signed_distance(p, d["center"], d["half"], d["rotation"])[0]

    lo, hi = np.zeros(len(a)), np.ones(len(a))
    for _ in range(SEARCH_STEPS):
        m1, m2 = lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0
        left = f(m1) <= f(m2)  # a minimum lies in [lo, m2]
        lo, hi = np.where(left, lo, m1), np.where(left, m2, hi)
    ends = np.stack([np.zeros(len(a)), np.ones(len(a)), 0.5 * (lo + hi)], axis=1)
    values = np.stack([f(ends[:, k]) for k in range(3)], axis=1)
    return ends[np.arange(len(a)), np.argmin(values, axis=1)]


def capsule_obstacle(a: np.ndarray, b: np.ndarray, radius: np.ndarray, ob: Obstacle) -> Contact:
    """Distances (N,) m of capsules (a, b (N, 3), ``radius`` (N,) or one) to one obstacle."""
    d = ob.data
    if ob.kind == "sphere":
        t = closest_to_point(a, b, d["center"][None, :])
        p = a + t[:, None] * (b - a)
        gap = p - d["center"]
        dist = np.linalg.norm(gap, axis=1) - radius - d["radius"]
        normal = _unit(gap)
        return Contact(dist, p, d["center"] + d["radius"] * normal, normal)
    if ob.kind == "capsule":
        n = len(a)
        return capsule_capsule(
            a, b, radius, np.tile(d["a"], (n, 1)), np.tile(d["b"], (n, 1)), d["radius"]
        )
    if ob.kind == "box":
        t = _segment_box(a, b, ob)
        p = a + t[:, None] * (b - a)
        sdf, normal = box_signed_distance(p, d["center"], d["half"], d["rotation"])
        return Contact(sdf - radius, p, p - sdf[:, None] * normal, normal)
    height_a = a @ d["normal"] - d["offset"]
    height_b = b @ d["normal"] - d["offset"]
    p = np.where((height_a <= height_b)[:, None], a, b)
    height = np.minimum(height_a, height_b)
    normal = np.broadcast_to(d["normal"], p.shape).copy()
    return Contact(height - radius, p, p - height[:, None] * normal, normal)
