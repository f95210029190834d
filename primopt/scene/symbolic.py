"""The arm's capsules and their distances to the obstacles as CasADi expressions of q.

The optimum's clearance rows (:mod:`primopt.synthesis.clearance`) need the distances of
:mod:`primopt.scene.distance` as expressions Ipopt can differentiate. Each is written here
from the same closed forms, with CasADi's ``fmin``/``fmax`` for the clamps and the case
choices (piecewise smooth: the distance of two convex sets is differentiable wherever they do
not touch, so the pieces meet with matching values and gradients):

- a sphere: the segment's point nearest the centre by the clamped projection, minus the radii;
- a capsule (an obstacle's, or another link's for a self pair): the least of the four
  end-to-segment distances and, when the two lines' closest points both lie inside their
  segments, the distance between those (the segment-segment distance exactly);
- a half-space: the lower end's height above the plane, minus the radius;
- a box: not in closed form along a segment here (the NumPy form picks among candidates that
  do not write as one smooth expression), so the box's exact signed distance of a point
  (``|max(|x| - h, 0)| + min(max_i(|x_i| - h_i), 0)``) at points spaced at most
  :data:`BOX_STEP_M` along the segment, the least of them minus half the spacing: the signed
  distance is 1-Lipschitz, so this never exceeds the segment's true distance (it is short of
  it by at most half the spacing). :func:`box_points` gives each point's bound apart, so that
  rows can ask each of them (their least kinks where the nearest point changes).

Norms have a tiny floor (:data:`NORM_FLOOR_M`) so that their derivatives stay finite at 0.

May use: casadi, :mod:`primopt.scene.scene`, :mod:`primopt.scene.bodies`.
"""

from __future__ import annotations

import math

import casadi as ca

from primopt.scene.bodies import ArmBodies
from primopt.scene.scene import Obstacle

#: Largest spacing of the points at which a segment's distance to a box is taken, m.
BOX_STEP_M = 0.01
#: Floor of the squared norms under a square root, m (finite derivatives at 0).
NORM_FLOOR_M = 1e-9
#: Below this squared length a segment counts as a point, m^2.
_EPS = 1e-12
#: A distance beyond any scene's, m: the interior candidate when it does not apply.
_FAR_M = 1e4


def _norm(v: ca.SX) -> ca.SX:
    return ca.sqrt(ca.dot(v, v) + NORM_FLOOR_M**2)


def point_segment(a: ca.SX, b: ca.SX, p: ca.SX) -> ca.SX:
    """The distance (m) of point p (3,) to the segment a-b (3,) each, by clamped projection."""
    d = b - a
    t = ca.fmin(ca.fmax(ca.dot(p - a, d) / ca.fmax(ca.dot(d, d), _EPS), 0.0), 1.0)
    return _norm(a + t * d - p)


def segment_segment(a1: ca.SX, b1: ca.SX, a2: ca.SX, b2: ca.SX) -> ca.SX:
    """The distance (m) of segments a1-b1 and a2-b2 (3,) each.

    The least of the four end-to-segment distances and of the lines' closest points' distance
    when both lie inside their segments (non-parallel lines).
    """
    d1, d2, r = b1 - a1, b2 - a2, a1 - a2
    a, e, b = ca.dot(d1, d1), ca.dot(d2, d2), ca.dot(d1, d2)
    c, f = ca.dot(d1, r), ca.dot(d2, r)
    denom = a * e - b * b
    safe = ca.fmax(denom, _EPS)
    s, t = (b * f - c * e) / safe, (a * f - b * c) / safe
    inside = ca.logic_and(
        denom > _EPS * ca.fmax(a * e, 1.0),
        ca.logic_and(ca.logic_and(s >= 0, s <= 1), ca.logic_and(t >= 0, t <= 1)),
    )
    interior = ca.if_else(inside, _norm(a1 + s * d1 - a2 - t * d2), _FAR_M)
    ends = [
        point_segment(a2, b2, a1),
        point_segment(a2, b2, b1),
        point_segment(a1, b1, a2),
        point_segment(a1, b1, b2),
    ]
    return ca.fmin(interior, ca.fmin(ca.fmin(ends[0], ends[1]), ca.fmin(ends[2], ends[3])))


def box_point(p: ca.SX, ob: Obstacle) -> ca.SX:
    """The signed distance (m) of point p (3,) to box ``ob`` (negative inside)."""
    d = ob.data
    local = ca.DM(d["rotation"]).T @ (p - ca.DM(d["center"]))
    q = ca.fabs(local) - ca.DM(d["half"])
    outside = _norm(ca.fmax(q, 0.0)) - NORM_FLOOR_M
    return outside + ca.fmin(ca.fmax(ca.fmax(q[0], q[1]), q[2]), 0.0)


def box_steps(length_m: float) -> int:
    """The number of intervals of a segment of ``length_m`` m for the box distance."""
    return max(1, math.ceil(length_m / BOX_STEP_M))


def box_points(a: ca.SX, b: ca.SX, ob: Obstacle, length_m: float) -> list[ca.SX]:
    """Lower bounds (m) of the segment a-b's distance to box ``ob`` near each of its points.

    The signed distance at points at most :data:`BOX_STEP_M` apart (``length_m`` the
    segment's length), each less half the spacing: each bounds the segment's distance from
    below on its stretch, and their least bounds it everywhere.
    """
    steps = box_steps(length_m)
    half = 0.5 * length_m / steps
    return [box_point(a + (i / steps) * (b - a), ob) - half for i in range(steps + 1)]


def capsule_obstacle(a: ca.SX, b: ca.SX, radius: float, ob: Obstacle, length_m: float) -> ca.SX:
    """The signed distance (m) of the capsule a-b (3,) of ``radius`` m to obstacle ``ob``.

    ``length_m`` the segment's length (fixed on its link), for the box's points.
    """
    d = ob.data
    if ob.kind == "sphere":
        return point_segment(a, b, ca.DM(d["center"])) - radius - d["radius"]
    if ob.kind == "capsule":
        return segment_segment(a, b, ca.DM(d["a"]), ca.DM(d["b"])) - radius - d["radius"]
    if ob.kind == "box":
        least = None
        for d_i in box_points(a, b, ob, length_m):
            least = d_i if least is None else ca.fmin(least, d_i)
        return least - radius
    normal = ca.DM(d["normal"])
    return ca.fmin(ca.dot(normal, a), ca.dot(normal, b)) - d["offset"] - radius


def capsule_ends(bodies: ArmBodies, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
    """The ends (a, b) (3,) m in the base frame of every capsule at joint angles q (n,) rad.

    From the arm's CasADi chain (:class:`primopt.dynamics.SymbolicChain`), the same
    placements as :meth:`primopt.scene.ArmBodies.path_ends` (pinocchio's).
    """
    poses = bodies.arm.symbolic.world_poses(q)
    out = []
    for cap in bodies.capsules:
        rot, pos = poses[cap.joint]
        out.append((pos + rot @ ca.DM(cap.a), pos + rot @ ca.DM(cap.b)))
    return out
