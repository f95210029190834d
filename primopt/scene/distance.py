"""Distances between the arm's capsules and the scene's obstacles, closed forms in NumPy.

Every function takes N segments at once (the link capsules' axes, (N, 3) endpoints ``a``,
``b``, m) and returns a :class:`Contact`: the signed distance (m; negative inside an obstacle
where that is defined), the witness point on each segment and the unit normal ``n`` from the
obstacle to the segment. The distance's derivative along a rigid motion of the segment is
``n . dp`` with ``dp`` the witness point's velocity (the envelope theorem: the witness is a
minimiser), which is how :mod:`primopt.scene.bodies` gives its Jacobian.

- sphere and capsule obstacles: the closest points of a segment to a point and to a segment
  (Ericson, *Real-Time Collision Detection*, 5.1.9), minus the radii;
- a box: the box's signed distance function is convex and piecewise smooth along the
  segment, so its minimum is one of a few closed-form candidates (ends, kinks, the outside
  pieces' stationary points), all evaluated;
- a half-space ``normal . p >= offset``: the lower endpoint's height above the plane.

Segment pairs that cross have distance -(r1 + r2) there at most: a capsule's distance is
signed only down to its axis.

May use: numpy, :mod:`primopt.scene.scene`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from primopt.scene.scene import Obstacle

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
    o0, o1, o2 = outside.T  # one coordinate at a time: reductions over an axis of 3 are slow
    out_norm = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    q0, q1, q2 = q.T
    top = np.maximum(q0, q1)
    inside = np.minimum(np.maximum(top, q2), 0.0)
    sign = np.where(local < 0.0, -1.0, 1.0)
    nearest = np.where(q2 > top, 2, np.where(q1 > q0, 1, 0))  # the first largest, as argmax
    face = np.eye(3)[nearest] * sign
    grad_local = np.where(
        (out_norm > _EPS)[:, None], sign * outside / np.maximum(out_norm, _EPS)[:, None], face
    )
    return out_norm + inside, grad_local @ rotation.T


def _segment_box(lo_a: np.ndarray, step: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The parameter t (N,) of the segments' point of least signed distance to a box.

    ``lo_a`` (N, 3) m the segments' starts and ``step`` (N, 3) m their directions in the box's
    axes (its centre the origin), ``half`` (3,) m its half sizes.

    Along a segment x(t) = a + t (b - a) (box axes, centred) the signed distance is convex and
    piecewise smooth, so its least value is at an end, a kink or a stationary point of a
    piece: the ends; where a coordinate crosses a face (x_i = +-h_i) or the centre plane
    (x_i = 0); where two coordinates' face distances cross (|x_i| - h_i = |x_j| - h_j, inside);
    and, between the face crossings, the least of the outside piece's quadratic. All these
    candidates are evaluated and the least kept (the middle of the least ones' stretch). A
    segment whose outside candidates (the ends, face crossings and quadratics' least) are all
    outside the box does not enter it (it would cross a face there, at distance 0): the
    inside candidates are evaluated only for the others.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        faces = [(sign * half - lo_a) / step for sign in (-1.0, 1.0)]
    n = len(lo_a)
    kinks = np.hstack([np.zeros((n, 1)), np.ones((n, 1)), *faces])
    kinks = np.sort(np.clip(np.nan_to_num(kinks, nan=0.0, posinf=0.0, neginf=0.0), 0, 1), axis=1)
    # the outside piece between two face crossings: sum over the outside coordinates of
    # (s_i x_i(t) - h_i)^2, least at t = -sum d_i (a_i - s_i h_i) / sum d_i^2 (one coordinate
    # at a time: numpy's reductions over a last axis of 3 are slow)
    mid = 0.5 * (kinks[:, 1:] + kinks[:, :-1])  # (N, 7)
    num, den = np.zeros_like(mid), np.zeros_like(mid)
    for i in range(3):
        x = lo_a[:, i, None] + mid * step[:, i, None]  # (N, 7)
        out = np.abs(x) > half[i]
        target = lo_a[:, i, None] - np.sign(x) * half[i]
        num -= out * step[:, i, None] * target
        den += out * step[:, i, None] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        least = np.where(den > _EPS, num / den, mid)
    least = np.clip(least, kinks[:, :-1], kinks[:, 1:])
    candidates = np.hstack([kinks, least])  # (N, 15)
    sdf = _box_sdf(lo_a, step, candidates, half)
    enters = sdf.min(axis=1) <= _EPS
    if enters.any():
        inner = _inside_candidates(lo_a[enters], step[enters], half)
        candidates = np.hstack([candidates, np.zeros((n, inner.shape[1]))])
        sdf = np.hstack([sdf, np.full((n, inner.shape[1]), np.inf)])
        candidates[enters, -inner.shape[1] :] = inner
        sdf[enters, -inner.shape[1] :] = _box_sdf(lo_a[enters], step[enters], inner, half)
    # the minimisers of a convex function are an interval: its middle (a flat inside stretch's,
    # away from the kinks where a face's normal would point along the segment)
    tie = sdf <= sdf.min(axis=1, keepdims=True) + 1e-12
    return 0.5 * (
        np.where(tie, candidates, 2.0).min(axis=1) + np.where(tie, candidates, -1.0).max(axis=1)
    )


def _inside_candidates(lo_a: np.ndarray, step: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The inside kinks (N, 15) in [0, 1]: centre-plane crossings, face distances crossing.

    ``lo_a`` (N, 3) the segments' starts and ``step`` (N, 3) their directions in box axes.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        crossings = [-lo_a / step]
        for i, j in ((0, 1), (0, 2), (1, 2)):
            for si in (-1.0, 1.0):
                for sj in (-1.0, 1.0):
                    crossings.append(
                        (
                            (half[i] - half[j] - si * lo_a[:, i] + sj * lo_a[:, j])
                            / (si * step[:, i] - sj * step[:, j])
                        )[:, None]
                    )
    extra = np.nan_to_num(np.hstack(crossings), nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(extra, 0.0, 1.0)


def _box_sdf(lo_a: np.ndarray, step: np.ndarray, t: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The box's signed distance (N, M) at the segments' points of parameters t (N, M)."""
    outside, inside = np.zeros(t.shape), np.full(t.shape, -np.inf)
    for i in range(3):  # one coordinate at a time (as _segment_box)
        q = np.abs(lo_a[:, i, None] + t * step[:, i, None]) - half[i]
        outside += np.maximum(q, 0.0) ** 2
        np.maximum(inside, q, out=inside)
    return np.sqrt(outside) + np.minimum(inside, 0.0)


def _box_contact(
    a: np.ndarray, b: np.ndarray, radius: np.ndarray, ob: Obstacle, far: np.ndarray | None
) -> Contact:
    """Capsules (N) to a box: exact, or a lower bound where that is beyond ``far`` (N,) m.

    Two lower bounds of the box's signed distance along a segment: it is 1-Lipschitz, so at
    least its value at the middle less half the segment's length; and at least the distance
    to the centre less the half diagonal |h| (the box inside that ball, and inside the box
    ``max_i (|x_i| - h_i) >= |x| - |h|``), least at the segment's point nearest the centre.
    Where the greater bound (less the radius) is beyond ``far``, it is the distance, at the
    middle (the witness) with the gradient there (the normal); elsewhere the least distance
    of :func:`_segment_box`.
    """
    d = ob.data
    lo_a = (a - d["center"]) @ d["rotation"]  # (N, 3) in the box's axes, its centre at 0
    step = (b - a) @ d["rotation"]
    t = np.full(len(a), 0.5)
    exact = np.ones(len(a), dtype=bool)
    slack = np.zeros(len(a))
    if far is not None:
        half = 0.5 * np.linalg.norm(b - a, axis=1)
        sdf = _box_sdf(lo_a, step, t[:, None], d["half"])[:, 0]  # at the middle
        near = a + closest_to_point(a, b, d["center"][None, :])[:, None] * (b - a)
        ball = np.linalg.norm(near - d["center"], axis=1) - np.linalg.norm(d["half"])
        lower = np.maximum(sdf - half, ball)
        exact = lower - radius <= far
        slack = np.where(exact, 0.0, sdf - lower)
    if exact.any():
        t[exact] = _segment_box(lo_a[exact], step[exact], d["half"])
    p = a + t[:, None] * (b - a)
    sdf, normal = box_signed_distance(p, d["center"], d["half"], d["rotation"])
    return Contact(sdf - slack - radius, p, p - sdf[:, None] * normal, normal)


def capsule_obstacle(
    a: np.ndarray, b: np.ndarray, radius: np.ndarray, ob: Obstacle, far: np.ndarray | None = None
) -> Contact:
    """Distances (N,) m of capsules (a, b (N, 3), ``radius`` (N,) or one) to one obstacle.

    ``far`` (N,) m or None: a box's distance beyond it may be a lower bound only (its
    least-distance search is left out there, :func:`_box_contact`).
    """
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
        return _box_contact(a, b, np.broadcast_to(np.asarray(radius, dtype=float), len(a)), ob, far)
    height_a = a @ d["normal"] - d["offset"]
    height_b = b @ d["normal"] - d["offset"]
    p = np.where((height_a <= height_b)[:, None], a, b)
    height = np.minimum(height_a, height_b)
    normal = np.empty_like(p)
    normal[:] = d["normal"]
    return Contact(height - radius, p, p - height[:, None] * normal, normal)


def exit_distance(ob: Obstacle, p: np.ndarray, direction: np.ndarray) -> np.ndarray | None:
    """How far (N,) m points p (N, 3) inside obstacle ``ob`` travel along ``direction`` to leave it.

    ``direction`` (3,) unit. A box: the least slab exit ``(s_i h_i - x_i) / d_i`` over its axes
    (x, d in its axes, s_i the sign of d_i); a sphere: the ray's far root. At least the
    points' depth (the distance to the nearest face or the surface). None for a capsule or a
    half-space (not computed here).
    """
    d = ob.data
    if ob.kind == "box":
        x = (p - d["center"]) @ d["rotation"]
        u = direction @ d["rotation"]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.sign(u) * d["half"] - x) / u
        t = np.where(np.abs(u) > _EPS, t, np.inf)
        return np.maximum(t.min(axis=1), 0.0)
    if ob.kind == "sphere":
        rel = p - d["center"]
        b = rel @ direction
        c = np.einsum("ij,ij->i", rel, rel) - d["radius"] ** 2
        return np.maximum(-b + np.sqrt(np.maximum(b * b - c, 0.0)), 0.0)
    return None
