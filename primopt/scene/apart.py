"""Self pairs the joint limits keep apart: proved on the URDF's collision meshes, cached.

A robot's neighbouring links (two or three joints apart: a forearm and the gripper on its
wrist) often have fitted capsules nearer to each other than their real shapes ever come:
the capsule is a loose bound, and the joints between the two links cannot bring them
together within their limits. MoveIt's setup assistant leaves such pairs out of the
self-collision check ("never in collision", found by sampling the whole robot's joints);
here a pair is left out only when its meshes are **proved** at least the clearance apart
over the whole box of the limits of the joints between them, by bisection with a Lipschitz
bound:

- the two links' relative placement depends only on the joints between them on the chain
  (at most :data:`MAX_SPAN` of them, else the pair is not tried);
- along any joint motion inside a cell (the box's half-widths ``h``), a point of the moving
  link's shape moves relative to the other by at most ``L = sum h_k (rho_k + r)`` (rho_k its
  capsule's reach from joint k, :attr:`primopt.scene.ArmBodies.reach`, r its radius: the
  capsule holds the shape), so the meshes' distance there is at least the distance d at the
  cell's centre less L (the distance is 1-Lipschitz in the points);
- a cell with ``d - L >= clearance`` is proved; one whose centre is nearer than the
  clearance refutes the pair (it stays checked); the others are halved along their largest
  term of L, at most :data:`MAX_CELLS` cells per pair (beyond, the pair stays checked). The
  capsules' closed-form distance, a lower bound of the meshes', proves a cell first when it
  can, then coal's distance of the shapes' convex hulls (also a lower bound), then coal's
  distance of the meshes themselves (through pinocchio's placements).

The pairs proved for an arm and a clearance are kept in the private cache folder of
:mod:`primopt.codegen` (a JSON file named by the digest of the arm's URDF, joints, limits,
locked values, the clearance and this rule), so a command pays for the proof once.

May use: numpy, pinocchio, coal, the standard library, :mod:`primopt.codegen` (its private
cache folder), :mod:`primopt.store` (atomic writes), :mod:`primopt.scene.distance`,
:mod:`primopt.scene.bodies` (the type of the capsules only).
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from primopt.codegen import ready_folder
from primopt.scene.distance import capsule_capsule
from primopt.store import write_text

if TYPE_CHECKING:
    from primopt.scene.bodies import ArmBodies

#: The most joints between two links for which a pair is tried.
MAX_SPAN = 3
#: The most cells of one pair's bisection (beyond, the pair stays checked).
MAX_CELLS = 1000
#: The version of the rule, part of the cache's key.
RULE = "apart-1"


def joints_between(bodies: ArmBodies, i: int, j: int) -> list[int] | None:
    """The joints' q indices between capsules i and j on the chain, or None if not a chain.

    The relative placement of the two links depends on these joints only: from the deeper
    capsule's joint up to (not including) the other's (0: a locked link, the base).
    """
    model = bodies.arm.model
    deep, other = bodies.capsules[i].joint, bodies.capsules[j].joint
    if deep < other:
        deep, other = other, deep
    out = []
    while deep != other:
        if deep == 0:
            return None  # not an ancestor: two branches
        out.append(int(model.joints[deep].idx_q))
        deep = int(model.parents[deep])
    return out


class MeshDistance:
    """Distances (m) between two links' collision shapes at a posture (coal).

    :meth:`hull` the least distance of the shapes' convex hulls (a lower bound of the
    meshes', fast: GJK), :meth:`__call__` the meshes' own (their triangles).
    """

    def __init__(self, bodies: ArmBodies) -> None:
        self.arm, self.geometry = bodies.arm, bodies.geometry
        self._data = self.arm.model.createData()
        self.shapes: dict[str, list[tuple[pin.GeometryObject, coal.CollisionGeometry]]] = {}
        if self.geometry is not None:
            for g in self.geometry.geometryObjects:
                link = str(self.arm.model.frames[g.parentFrame].name)
                self.shapes.setdefault(link, []).append((g, _hull(g.geometry)))
        self._request = coal.DistanceRequest()

    def _least(self, q: np.ndarray, link: str, other: str, hulls: bool) -> float:
        pin.forwardKinematics(self.arm.model, self._data, q)
        oMi = self._data.oMi
        best = np.inf
        for a, hull_a in self.shapes[link]:
            ta = oMi[a.parentJoint] * a.placement
            for b, hull_b in self.shapes[other]:
                tb = oMi[b.parentJoint] * b.placement
                found = coal.distance(
                    hull_a if hulls else a.geometry,
                    coal.Transform3s(ta.rotation, ta.translation),
                    hull_b if hulls else b.geometry,
                    coal.Transform3s(tb.rotation, tb.translation),
                    self._request,
                    coal.DistanceResult(),
                )
                best = min(best, float(found))
        return best

    def hull(self, q: np.ndarray, link: str, other: str) -> float:
        """The least distance of ``link``'s hulls to ``other``'s at q (n,) rad (a lower bound)."""
        return self._least(q, link, other, True)

    def __call__(self, q: np.ndarray, link: str, other: str) -> float:
        """The least distance of ``link``'s shapes to ``other``'s at posture q (n,) rad."""
        return self._least(q, link, other, False)


def _hull(shape: coal.CollisionGeometry) -> coal.CollisionGeometry:
    """A mesh's convex hull (coal's qhull), or the shape itself when it is convex."""
    if not hasattr(shape, "buildConvexHull"):
        return shape  # a sphere, box, cylinder, capsule: convex already
    if shape.convex is None:
        shape.buildConvexHull(False, "Qt")
    return shape.convex


def proved_apart(bodies: ArmBodies, i: int, j: int, clearance: float, meshes: MeshDistance) -> bool:
    """Whether capsules i and j's meshes stay ``clearance`` m apart at every posture.

    The bisection of the module docstring over the joints between them; False when the
    pair spans more than :data:`MAX_SPAN` joints, a centre comes nearer, or the cells run out.
    """
    span = joints_between(bodies, i, j)
    if not span or len(span) > MAX_SPAN:
        return False
    if bodies.capsules[i].joint < bodies.capsules[j].joint:
        i, j = j, i  # i the deeper: it moves relative to j
    links = bodies.capsules[i].link, bodies.capsules[j].link
    rho = bodies.reach[i, span] + bodies.radius[i]
    arm = bodies.arm
    lower = np.where(np.isfinite(arm.lower[span]), arm.lower[span], -np.pi)
    upper = np.where(np.isfinite(arm.upper[span]), arm.upper[span], np.pi)
    q = np.array(arm.rest_posture, dtype=float)
    cells, stack = 0, [(lower, upper)]
    while stack:
        lo, hi = stack.pop()
        cells += 1
        if cells > MAX_CELLS:
            return False
        half = 0.5 * (hi - lo)
        q[span] = 0.5 * (lo + hi)
        bound = clearance + float(half @ rho)
        ends = bodies.ends(q)
        capsules = capsule_capsule(
            ends[i, :1], ends[i, 1:], bodies.radius[i], ends[j, :1], ends[j, 1:], bodies.radius[j]
        ).distance[0]
        if capsules >= bound or meshes.hull(q, *links) >= bound:
            continue
        d = meshes(q, *links)
        if d < clearance:
            return False
        if d >= bound:
            continue
        k = int(np.argmax(half * rho))
        middle = 0.5 * (lo[k] + hi[k])
        first_hi, second_lo = hi.copy(), lo.copy()
        first_hi[k], second_lo[k] = middle, middle
        stack += [(lo, first_hi), (second_lo, hi)]
    return True


def _key(bodies: ArmBodies, clearance: float) -> str:
    """The cache key: the arm (URDF, joints, limits, locked values), the clearance, the rule."""
    arm = bodies.arm
    described = {
        "urdf": arm.urdf_sha256,
        "joints": arm.joint_names,
        "lower": [float(v) for v in arm.lower],
        "upper": [float(v) for v in arm.upper],
        "locked": sorted(arm.locked.items()),
        "clearance": float(clearance),
        "rule": [RULE, MAX_SPAN, MAX_CELLS],
    }
    return hashlib.sha256(json.dumps(described, sort_keys=True).encode()).hexdigest()[:32]


def kept_apart(
    bodies: ArmBodies, candidates: list[tuple[int, int]], clearance: float
) -> set[tuple[int, int]]:
    """The candidate capsule pairs whose meshes are proved ``clearance`` m apart (cached).

    Only pairs of two links with collision geometry are tried (:func:`proved_apart`); the
    answer is read from the cache when the same arm, clearance and rule were proved before.
    """
    if bodies.geometry is None:
        return set()
    meshes = MeshDistance(bodies)
    tried = [
        (i, j)
        for i, j in candidates
        if bodies.capsules[i].link in meshes.shapes and bodies.capsules[j].link in meshes.shapes
    ]
    folder, _ = ready_folder()
    path = None if folder is None else folder / f"apart-{_key(bodies, clearance)}.json"
    names = {(bodies.capsules[i].link, bodies.capsules[j].link): (i, j) for i, j in tried}
    if path is not None and path.is_file():
        try:
            record = json.loads(path.read_text())
            known = {tuple(pair) for pair in record["tried"]}
            proved = [tuple(pair) for pair in record["apart"]]
        except (OSError, ValueError, KeyError, TypeError):
            known, proved = set(), []
        if set(names) <= known:
            return {names[pair] for pair in proved if pair in names}
    apart = {(i, j) for i, j in tried if proved_apart(bodies, i, j, clearance, meshes)}
    if path is not None:
        record = {
            "tried": sorted(names),
            "apart": sorted((bodies.capsules[i].link, bodies.capsules[j].link) for i, j in apart),
        }
        try:
            write_text(path, json.dumps(record))
        except OSError:
            pass  # a cache that cannot be written: proved again next time
    return apart
