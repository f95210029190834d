"""Obstacles and the arm's own body in a reach: the clearance rows and the answer's check.

A query may ask the whole arm (its capsules, :class:`primopt.scene.ArmBodies`) to stay at
least a clearance c (m) away from a scene's obstacles and, for a humanoid's or a mobile
manipulator's arm, from the robot's own body (the self-collision pairs,
:meth:`primopt.scene.ArmBodies.self_pairs`) over the whole movement. :class:`AskedClearance`
holds what is asked; :class:`ClearanceRows` states it for both solvers as linear rows on the
weights, re-linearised in rounds (sequential convex programming, as TrajOpt):

- the distances are taken at the J samples and :data:`SUBSTEPS` - 1 points between each two
  (the joint path is linear in between), except the start (it does not move);
- **the margin between points**: a point of capsule C moves, along a linear joint motion
  dq, by at most ``L = sum_h |dq_h| rho_Ch`` (rho_Ch the chain's length from joint h to the
  capsule, :attr:`primopt.scene.ArmBodies.reach`), so it stays within L / 2 of one of the
  interval's two ends; a distance of c + L / 2 at both ends keeps c all along (the distance
  is 1-Lipschitz in the capsule's points; for a self pair, L of the deeper capsule relative
  to the other: the joints between them only, :meth:`primopt.scene.ArmBodies.pair_reach`,
  since the joints that carry both do not change their distance). Each
  point asks ``d >= c + max(L_before, L_after) / 2`` (+ :data:`INSIDE_M`);
- **rows**: a point and pair nearer than :data:`ACTIVE_M` beyond its bound joins the working
  set; each round linearises every pair of the set at the current weights,
  ``d + g (alpha - alpha_k) >= c + margin`` with ``g = n' J_p(q) d q / d alpha`` (the
  witness point's Jacobian, :mod:`primopt.scene.distance`), at most :data:`MAX_ROWS` (the
  nearest), and the solver solves again from the current weights; the rounds end when every
  distance meets its bound (at most :data:`ROUNDS`). Inside an obstacle the points' normals
  disagree along the path; there a pair's rows take one sideways direction instead
  (:meth:`ClearanceRows._detour`), which pushes the path around the obstacle.

The capsules are placed by :class:`primopt.reach.capsules.CapsuleKinematics` (one compiled
call for every point of a path) and every point and pair's distance is one vectorised closed
form (:class:`PairColumns`).

The answer is then checked independently (:class:`PathCheck`): coal's distances (through
pinocchio's geometry placements, not the closed forms of the rows) between the same
capsules and the obstacles, on a resampling of the movement :data:`CHECK_SUBSTEPS` times
denser than its samples, asked of the points and pairs the closed forms cannot put beyond
:data:`CHECK_BAND_M` of the clearance and of the least distance; an answer is ``ok`` only
when that clearance is at least the asked one (``min_clearance_m``, ``min_self_clearance_m``).

May use: numpy, pinocchio, coal, :mod:`primopt.solvers` (DAQP), :mod:`primopt.arm`,
:mod:`primopt.errors`, :mod:`primopt.reach.capsules`,
:mod:`primopt.scene`, :mod:`primopt.reach.defaults`.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.reach.capsules import CapsuleKinematics
from primopt.reach.defaults import CLEARANCE_M
from primopt.scene.bodies import ArmBodies, disabled_pairs
from primopt.scene.distance import capsule_capsule, capsule_obstacle, exit_distance
from primopt.scene.scene import Obstacle, Scene, load_scene
from primopt.solvers.qp import DenseDAQP

#: Points per sample interval where the rows hold (the samples and SUBSTEPS - 1 between).
SUBSTEPS = 2
#: Rows ask this much more than the clearance and its margin, m (an ``ok`` needs the rest).
INSIDE_M = 5e-4
#: A point and pair this near its bound (m), or nearer, joins the working rows.
ACTIVE_M = 0.03
#: The largest number of clearance rows of one solve (the nearest kept).
MAX_ROWS = 256
#: Rounds of re-linearised rows at most.
ROUNDS = 8
#: The check's resampling: points per sample interval.
CHECK_SUBSTEPS = 8
#: The least fraction of their missing distances the rows of a round ask.
LEAST_FRACTION = 1e-3
#: The closed-form distances and coal's agree to this, m (a margin before trusting either).
AGREE_M = 1e-5
#: The check asks coal of the points and pairs the closed forms put this near (m) the
#: clearance or their kind's least distance; the others are farther by this.
CHECK_BAND_M = 1e-3
#: Largest clearance asked, m.
MAX_CLEARANCE_M = 1.0
#: A point inside an obstacle is asked out along its detour direction by the distance that
#: takes it out along it, at most this many times its depth (:meth:`ClearanceRows._detour`).
EXIT_DEPTHS = 1.5
#: Weights whose distances :meth:`ClearanceRows.at` keeps (a round's answer and the best's).
KEPT_AT = 4


@dataclass(frozen=True, eq=False)
class AskedClearance:
    """What a query asks of the arm's distances: obstacles, clearance, its own body.

    ``scene`` the obstacles (None or empty: none); ``clearance_m`` in [0, 1] m;
    ``self_collision`` whether the self-collision pairs count; ``disabled`` link pairs an
    SRDF disables.
    """

    scene: Scene | None = None
    clearance_m: float = CLEARANCE_M
    self_collision: bool = False
    disabled: frozenset = field(default_factory=frozenset)
    name: str = "--clearance"

    def __post_init__(self) -> None:
        c = self.clearance_m
        if not (
            isinstance(c, int | float)
            and not isinstance(c, bool)
            and math.isfinite(c)
            and 0 <= c <= MAX_CLEARANCE_M
        ):
            raise InputError(self.name, c, f"a clearance in [0, {MAX_CLEARANCE_M}] m")
        object.__setattr__(self, "clearance_m", float(c))

    @property
    def active(self) -> bool:
        """Whether anything is asked (obstacles or the self-collision pairs)."""
        return bool(self.scene) or self.self_collision

    @property
    def key(self) -> str:
        """What is asked as one string (the scene, clearance, self pairs, disabled pairs).

        Equal for two queries on one scene: what depends only on it is made once
        (:meth:`primopt.reach.reacher.Reacher.solve`).
        """
        disabled = sorted(sorted(pair) for pair in self.disabled)
        return json.dumps([self.to_dict(), disabled], sort_keys=True)

    def to_dict(self) -> dict[str, object]:
        """What was asked, for the answer's JSON (``obstacles`` the scene's dict, or None)."""
        return {
            "clearance_m": self.clearance_m,
            "self_collision": self.self_collision,
            "obstacles": None if not self.scene else self.scene.to_dict(),
        }


@dataclass(frozen=True)
class Nearest:
    """The least distance (m) of a path and where: fractional sample, time in [0, 1], names."""

    distance_m: float
    sample: float
    time: float
    link: str
    other: str

    def to_dict(self) -> dict[str, object]:
        """``{"sample", "time", "link", "obstacle"}`` (the other link for a self pair)."""
        return {"sample": self.sample, "time": self.time, "link": self.link, "obstacle": self.other}


@functools.lru_cache(maxsize=16)
def resampling(samples: int, substeps: int) -> np.ndarray:
    """The weights W (P, J) of the points ``j + s / substeps`` of a J-sample linear path.

    Made once per size (read-only).
    """
    if samples == 1:
        w = np.ones((1, 1))
        w.flags.writeable = False
        return w
    t = np.arange((samples - 1) * substeps + 1) / substeps  # fractional samples
    j = np.minimum(t.astype(int), samples - 2)
    rows = np.arange(len(t))
    w = np.zeros((len(t), samples))
    w[rows, j], w[rows, j + 1] = 1.0 - (t - j), t - j
    w.flags.writeable = False
    return w


class Contacts(NamedTuple):
    """The closed-form distances of a path's points to every pair, and where they touch.

    ``distance`` (P, Q) m (Q pairs, :class:`PairColumns`); ``point`` (P, Q, 3) m the witness
    point on the first capsule's axis; ``axis_other`` (P, Q, 3) m the witness on the other
    capsule's axis for a self pair (the obstacle's surface point otherwise); ``normal``
    (P, Q, 3) unit, from the other to the first.
    """

    distance: np.ndarray
    point: np.ndarray
    axis_other: np.ndarray
    normal: np.ndarray


class PairColumns:
    """The pairs of a clearance: each moving capsule with each obstacle, then the self pairs.

    ``first`` (Q,) the capsule of each pair column, ``second`` (Q,) the other capsule of a
    self pair (-1 for an obstacle); :meth:`contacts` the closed-form distances of all of them
    at every posture of a path in one go (the capsules placed by ``kinematics``).
    """

    def __init__(self, kinematics: CapsuleKinematics, asked: AskedClearance, self_pairs) -> None:
        self.kinematics, self.bodies = kinematics, kinematics.bodies
        self.obstacles = () if asked.scene is None else asked.scene.obstacles
        self.pairs = np.array(self_pairs, dtype=int).reshape(-1, 2)
        moving = self.bodies.moving
        self.first = np.concatenate([np.tile(moving, len(self.obstacles)), self.pairs[:, 0]])
        self.second = np.concatenate(
            [np.full(len(moving) * len(self.obstacles), -1), self.pairs[:, 1]]
        )
        #: whether a distance beyond its ``far`` may be a lower bound (a box's, :meth:`contacts`)
        self.bounded = any(ob.kind == "box" for ob in self.obstacles)
        #: (Q,) whether a pair's obstacle can be gone around (not a half-space nor a self pair)
        self.around = np.concatenate(
            [
                np.repeat([ob.kind != "plane" for ob in self.obstacles], len(moving)),
                np.zeros(len(self.pairs), dtype=bool),
            ]
        ).astype(bool)

    def names(self, q: int) -> tuple[str, str]:
        """The link and the obstacle (or other link) of pair column q."""
        link = self.bodies.capsules[self.first[q]].link
        if self.second[q] >= 0:
            return link, self.bodies.capsules[self.second[q]].link
        return link, self.obstacles[q // len(self.bodies.moving)].name

    def motion(self, path: np.ndarray) -> np.ndarray:
        """How far (P-1, Q) m each pair's points move at most along each interval of ``path``.

        ``L = sum_h |dq_h| rho_Ch`` of the moving capsule for an obstacle
        (:attr:`primopt.scene.ArmBodies.reach`), of one capsule relative to the other for a
        self pair (:meth:`primopt.scene.ArmBodies.pair_reach`: the joints between them only);
        the joint path linear in between.
        """
        return np.abs(np.diff(path, axis=0)) @ self.reach.T

    @functools.cached_property
    def reach(self) -> np.ndarray:
        """(Q, n) m: each pair's reach from each joint (:meth:`motion`'s rho)."""
        bodies = self.bodies
        own = [bodies.pair_reach(i, j) for i, j in self.pairs]
        return np.vstack([bodies.reach[self.first[: len(self.first) - len(own)]], *own])

    def contacts(self, path: np.ndarray, far: np.ndarray | None = None) -> Contacts:
        """The :class:`Contacts` of every pair at postures ``path`` (P, n) rad.

        ``far`` (P, Q) m or None: beyond it, a distance may be a lower bound only
        (:func:`primopt.scene.capsule_obstacle`; a box's exact search left out there).
        """
        bodies = self.bodies
        ends = self.kinematics.path_ends(path)  # (P, C, 2, 3)
        p, moving = len(path), bodies.moving
        found: list[tuple[np.ndarray, ...]] = []  # (distance, point, axis_other, normal)
        a, b = ends[:, moving, 0].reshape(-1, 3), ends[:, moving, 1].reshape(-1, 3)
        radius = np.tile(bodies.radius[moving], p)
        width = len(moving)
        for o, ob in enumerate(self.obstacles):
            beyond = None if far is None else far[:, o * width : (o + 1) * width].reshape(-1)
            contact = capsule_obstacle(a, b, radius, ob, beyond)
            found.append((contact.distance, contact.point, contact.other, contact.normal))
        if len(self.pairs):
            i, j = self.pairs[:, 0], self.pairs[:, 1]
            r2 = np.tile(bodies.radius[j], p)
            contact = capsule_capsule(
                ends[:, i, 0].reshape(-1, 3),
                ends[:, i, 1].reshape(-1, 3),
                np.tile(bodies.radius[i], p),
                ends[:, j, 0].reshape(-1, 3),
                ends[:, j, 1].reshape(-1, 3),
                r2,
            )
            axis = contact.other - r2[:, None] * contact.normal
            found.append((contact.distance, contact.point, axis, contact.normal))
        if not found or not p:
            empty = np.zeros((p, len(self.first), 3))
            return Contacts(np.zeros((p, len(self.first))), empty, empty, empty)
        distance = np.hstack([f[0].reshape(p, -1) for f in found])
        return Contacts(
            distance, *(np.hstack([f[k].reshape(p, -1, 3) for f in found]) for k in (1, 2, 3))
        )


class ClearanceRows:
    """The clearance rows of one query's path, linearised at the current weights.

    Parameters
    ----------
    kinematics
        The arm's capsules and their batched kinematics.
    asked
        The asked clearance (its scene and whether the self pairs count).
    self_pairs
        The capsule pairs of the self-collision check (empty without).
    start
        The path's constant part (J, n) rad: the postures at weights 0.
    phi
        d q_j / d alpha, (J, n, K).
    columns
        The :class:`PairColumns` of these (made once per scene: a check's), or None.
    """

    def __init__(
        self,
        kinematics: CapsuleKinematics,
        asked: AskedClearance,
        self_pairs: list[tuple[int, int]],
        start: np.ndarray,
        phi: np.ndarray,
        columns: PairColumns | None = None,
    ) -> None:
        self.bodies, self.asked = kinematics.bodies, asked
        self.columns = columns or PairColumns(kinematics, asked, self_pairs)
        w = resampling(len(start), SUBSTEPS)
        self._start = w @ start  # (P, n)
        self._dphi = np.einsum("pj,jnk->pnk", w, phi)  # (P, n, K)
        #: (P, Q) the points and pairs of the working rows
        self._working = np.zeros((len(self._start), len(self.columns.first)), dtype=bool)
        self._kept: dict[bytes, tuple] = {}

    def postures(self, alpha: np.ndarray) -> np.ndarray:
        """The postures (P, n) rad at the rows' points for weights alpha (K,)."""
        return self._start + self._dphi @ alpha

    def at(self, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, Contacts]:
        """The postures (P, n) and :meth:`distances` at weights alpha (K,).

        Those of the last :data:`KEPT_AT` weights are kept (the rounds ask of each answer,
        of the best one so far and of the next round's start), while the working set stays
        the same (:meth:`rows`).
        """
        key = alpha.tobytes()
        found = self._kept.pop(key, None)
        if found is None:
            path = self.postures(alpha)
            found = (path, *self.distances(path))
            while len(self._kept) >= KEPT_AT:
                self._kept.pop(next(iter(self._kept)))
        self._kept[key] = found  # the most recent last
        return found

    def distances(self, path: np.ndarray) -> tuple[np.ndarray, np.ndarray, Contacts]:
        """Distances (P, Q) m and bounds (P, Q) m of every point and pair, and the contacts.

        Pairs: each moving capsule with each obstacle, then the self pairs
        (:class:`PairColumns`). The bound is the clearance plus the margin between points
        (the module docstring) plus :data:`INSIDE_M`.
        """
        moves = self.columns.motion(path)  # (P-1, Q)
        half = 0.5 * np.maximum(np.vstack([moves[:1], moves]), np.vstack([moves, moves[-1:]]))
        bound = self.asked.clearance_m + half + INSIDE_M
        far = bound + ACTIVE_M  # beyond, no row: a lower bound does (but the set's are exact)
        far[self._working] = np.inf
        contacts = self.columns.contacts(path, far)
        return contacts.distance, bound, contacts

    def hold_all(self) -> None:
        """Put every point (the start's excepted) and pair in the working set.

        The next rows then linearise all of them (the :data:`MAX_ROWS` nearest), not only
        those within :data:`ACTIVE_M`: a clear path is held on its side of every obstacle
        (each row a supporting plane of it at the path's witness point), as a start for a
        detour (:meth:`primopt.reach.reacher.Reacher.solve`).
        """
        self._working[1:] = True
        self._kept.clear()

    def met(self, alpha: np.ndarray) -> bool:
        """Whether every point and pair meets its bound at weights alpha (K,)."""
        _, dist, bound, _ = self.at(alpha)
        return bool(np.all(dist[1:] >= bound[1:] - INSIDE_M))

    def first(
        self, alpha: np.ndarray, limits: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The rows of a first solve from weights alpha (K,): :meth:`rows`, or None.

        The rows of the start's path where it comes within :data:`ACTIVE_M` of its bounds
        but enters no obstacle (every distance >= 0): a path the answer stays near (a
        table under it, a pole beside it) is held off from the first solve on, instead of
        being solved free and then again in a round. None for a path through an obstacle
        (its rows' normals disagree with the target: the first solve is free and the
        rounds push its answer out).
        """
        _, dist, _, _ = self.at(alpha)
        if dist.size == 0 or dist[1:].min() < 0:
            return None
        return self.rows(alpha, limits)

    def working(self, slack: np.ndarray) -> np.ndarray:
        """The (point, pair) keys (R, 2) of the working rows, least ``slack`` (P, Q) m first.

        At most :data:`MAX_ROWS`.
        """
        keys = np.argwhere(self._working)
        order = np.argsort(slack[self._working], kind="stable")[:MAX_ROWS]
        return keys[order]

    def _detour(
        self, path: np.ndarray, dist: np.ndarray, contacts: Contacts
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rows' normals (P, Q, 3) and distances: one sideways push inside an obstacle.

        The points of a path through an obstacle have normals toward its nearest faces, which
        disagree along the path (back on the entry side, forward on the exit side) and with
        the target. Inside a bounded obstacle (distance < 0; a half-space's normals agree)
        a pair's points all take one direction:
        the sum of their normals less its component along the capsule's travel (its middle
        from the path's first point to its last), unit; the path is pushed out around the
        obstacle, and its rows linearise the distances again once out. Moved along that
        direction a point deep inside leaves a box or a sphere only after its exit distance
        along it, not its depth (the nearest face's distance, which the linearised distance
        would ask): the distances returned (P, Q) m ask that (:meth:`_exit`), so a round's
        answer ends less short of it.
        """
        normal = contacts.normal
        inside = (dist < 0) & self.columns.around
        if not inside.any():
            return normal, dist
        normal, dist = normal.copy(), dist.copy()
        middles = self.columns.kinematics.path_ends(path[[0, -1]]).mean(axis=2)  # (2, C, 3)
        for q in np.flatnonzero(inside.any(axis=0)):
            travel = middles[1, self.columns.first[q]] - middles[0, self.columns.first[q]]
            travel /= max(float(np.linalg.norm(travel)), 1e-12)
            side = normal[inside[:, q], q].sum(axis=0)
            side -= (side @ travel) * travel
            if np.linalg.norm(side) > 1e-9:
                side /= np.linalg.norm(side)
                normal[inside[:, q], q] = side
                dist[:, q] = self._exit(q, dist[:, q], contacts.point[:, q], inside[:, q], side)
        return normal, dist

    def _exit(
        self, q: int, dist: np.ndarray, point: np.ndarray, inside: np.ndarray, side: np.ndarray
    ) -> np.ndarray:
        """Pair q's distances (P,) m, a point's whose axis is inside: its exit along ``side``.

        A witness ``point`` (P, 3) m on the capsule's axis inside the obstacle (its depth
        ``-(dist + radius)`` > 0) leaves it along ``side`` (3,) unit after the exit distance
        (:func:`primopt.scene.distance.exit_distance`; >= the depth), the motion the rows ask of
        it, at most :data:`EXIT_DEPTHS` times the depth; the others' distances as they are.
        """
        ob = self.columns.obstacles[q // len(self.columns.bodies.moving)]
        radius = self.columns.bodies.radius[self.columns.first[q]]
        deep = inside & (-dist - radius > 0)
        out = exit_distance(ob, point[deep], side) if deep.any() else None
        if out is None:
            return dist
        depth = -dist[deep] - radius
        dist = dist.copy()
        dist[deep] = -np.clip(out, depth, EXIT_DEPTHS * depth) - radius
        return dist

    def rows(
        self, alpha: np.ndarray, limits: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The working rows (A (R, K), lower (R,)) m at weights alpha (K,), or None if none.

        New points and pairs within :data:`ACTIVE_M` of their bound join the working set
        (the start's point never: it does not move); every row of the set is linearised at
        alpha, the :data:`MAX_ROWS` nearest kept. ``limits`` the joint limit rows (A, lower,
        upper) rad: the linearised rows of a path deep in an obstacle may admit no step inside
        them (their normals disagree), so the rows ask only the largest common fraction of
        their missing distance that a step can give (:func:`feasible_fraction`).
        """
        path, dist, bound, contacts = self.at(alpha)
        if dist.size == 0:
            return None
        slack = dist - bound
        slack[0] = np.inf
        joining = (slack < ACTIVE_M) & ~self._working
        if joining.any():  # other weights' distances of these may be lower bounds: not kept
            self._working |= joining
            self._kept = {alpha.tobytes(): self._kept[alpha.tobytes()]}
        if not self._working.any():
            return None
        points, pairs = self.working(slack).T
        kin, columns = self.columns.kinematics, self.columns
        normal, dist = self._detour(path, dist, contacts)
        normal = normal[points, pairs]  # (R, 3)
        unique, at = np.unique(points, return_inverse=True)
        jac = kin.point_jacobians(
            path[unique], columns.first[pairs], contacts.point[points, pairs], at
        )
        second = columns.second[pairs]
        own = second >= 0
        if np.any(own):
            jac[own] -= kin.point_jacobians(
                path[unique], second[own], contacts.axis_other[points[own], pairs[own]], at[own]
            )
        grad_q = np.einsum("ri,rin->rn", normal, jac)  # (R, n)
        a_rows = np.einsum("rn,rnk->rk", grad_q, self._dphi[points])  # (R, K)
        lower = bound[points, pairs] - dist[points, pairs]
        share = feasible_fraction(a_rows, lower, limits, alpha)
        if share is None:
            return None
        return a_rows, np.where(lower > 0, share * lower, lower) + a_rows @ alpha


def feasible_fraction(
    rows: np.ndarray,
    missing: np.ndarray,
    limits: tuple[np.ndarray, np.ndarray, np.ndarray],
    alpha: np.ndarray,
) -> float | None:
    """The largest share of the rows' missing distances a step can give, of 1, 1/2, 1/4...

    Down to :data:`LEAST_FRACTION`: the first s for which a step d has ``rows d >= s
    missing`` where missing > 0 (``>= missing`` elsewhere) inside the joint limit rows at
    alpha + d; None if none has.

    Each s a feasibility QP (the least step, DAQP): s = 0 always has d = 0, and a step of s
    scaled down serves every smaller s (the rows and limits are convex), so the first s that
    has one is the largest of the series. 1 without a QP when no row misses any distance.
    """
    if not np.any(missing > 0):
        return 1.0  # no share to take: nothing is missing
    lim, lo, hi = limits
    at = lim @ alpha
    stacked = np.vstack([rows, lim])
    upper = np.concatenate([np.full(len(rows), np.inf), hi - at])
    qp = DenseDAQP(rows.shape[1], len(stacked))
    eye, zero = np.eye(rows.shape[1]), np.zeros(rows.shape[1])
    share = 1.0
    while share >= LEAST_FRACTION:
        need = np.where(missing > 0, share * missing, missing)
        if qp.solve(eye, zero, stacked, None, None, (np.concatenate([need, lo - at]), upper)):
            return share
        share /= 2.0
    return None


def _interval_points(intervals: np.ndarray, every: int) -> np.ndarray:
    """The dense points (D, Q) of the asked intervals (P - 1, Q), both ends of each.

    Interval i of the coarse points holds the dense points ``i every .. (i + 1) every``.
    """
    count, width = intervals.shape
    if count == 0:
        return np.zeros((1, width), dtype=bool)
    index = np.arange(count * every + 1)
    asked = intervals[np.minimum(index // every, count - 1)]
    shared = index[every:-every:every]  # the ends of two intervals: also the one before
    asked[shared] |= intervals[shared // every - 1]
    return asked


def _coal_shape(ob: Obstacle) -> tuple[coal.ShapeBase, pin.SE3]:
    """The obstacle as a coal shape and its placement in the base frame."""
    d = ob.data
    if ob.kind == "sphere":
        return coal.Sphere(d["radius"]), pin.SE3(np.eye(3), d["center"])
    if ob.kind == "box":
        return coal.Box(*(2.0 * d["half"])), pin.SE3(d["rotation"], d["center"])
    if ob.kind == "capsule":
        return _capsule_shape(d["a"], d["b"], d["radius"])
    return coal.Halfspace(d["normal"], d["offset"]), pin.SE3.Identity()  # the solid n'p <= d


def _capsule_shape(a: np.ndarray, b: np.ndarray, radius: float) -> tuple[coal.ShapeBase, pin.SE3]:
    """A coal capsule (its axis z) from a to b and its placement."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return coal.Capsule(radius, length), pin.SE3(
        np.column_stack([x, np.cross(z, x), z]), 0.5 * (a + b)
    )


@functools.lru_cache(maxsize=8)
def _arm_shapes(bodies: ArmBodies) -> tuple[tuple[coal.ShapeBase, pin.SE3], ...]:
    """The arm's capsules as coal shapes and their placements on their joints (made once)."""
    return tuple(_capsule_shape(cap.a, cap.b, cap.radius) for cap in bodies.capsules)


class PathCheck:
    """The independent check of a movement's clearance: coal through pinocchio's geometry.

    The arm's capsules and the obstacles as a pinocchio GeometryModel of coal shapes, the
    pairs those of :class:`PairColumns` in its order; :meth:`nearest` the least distance of
    the obstacle pairs and of the self pairs over a dense resampling of a joint path.

    Coal is asked only where it can matter: the closed forms (the batched kinematics, not
    pinocchio's) at the rows' points (a subset of the resampling) and the motion bound
    between them (:meth:`PairColumns.motion`: a pair's distance along an interval is at
    least the lesser of its ends' less half the motion) pick the intervals and pairs that
    may come within :data:`CHECK_BAND_M` of the asked clearance or of their kind's least
    distance; the closed forms at every point of those, and coal at the points and pairs
    they put that near; the others are farther than that by the closed forms. Where coal
    and the closed forms then disagree by more than :data:`AGREE_M` on a pair both find
    clear, every point and pair is asked of coal.
    """

    def __init__(self, kinematics: CapsuleKinematics, asked: AskedClearance, self_pairs) -> None:
        bodies = kinematics.bodies
        geom = pin.GeometryModel()
        self._names = []
        for c, (shape, place) in enumerate(_arm_shapes(bodies)):
            cap = bodies.capsules[c]
            geom.addGeometryObject(pin.GeometryObject(f"capsule{c}", cap.joint, place, shape))
            self._names.append(cap.link)
        self.columns = PairColumns(kinematics, asked, self_pairs)
        first = len(bodies.capsules)
        for ob in self.columns.obstacles:
            shape, place = _coal_shape(ob)
            geom.addGeometryObject(pin.GeometryObject(ob.name, 0, place, shape))
            self._names.append(ob.name)
        per_obstacle = len(bodies.moving)
        for q, (i, j) in enumerate(zip(self.columns.first, self.columns.second, strict=True)):
            other = first + q // per_obstacle if j < 0 else j
            geom.addCollisionPair(pin.CollisionPair(int(i), int(other)))
        self._kinds = (self.columns.second < 0, self.columns.second >= 0)
        self._clearance = asked.clearance_m
        self.arm, self.geom = bodies.arm, geom
        self._data, self._geom_data = bodies.arm.model.createData(), geom.createData()

    def _coal(self, dense: np.ndarray, asked: np.ndarray) -> np.ndarray:
        """Coal's distances (D, Q) m of the asked points and pairs (D, Q) bool, inf elsewhere."""
        model, data, geom, geom_data = self.arm.model, self._data, self.geom, self._geom_data
        found = np.full(asked.shape, np.inf)
        placed = -1  # the point the geometry placements are at
        for p, q in zip(*(index.tolist() for index in np.nonzero(asked)), strict=True):
            if p != placed:
                pin.forwardKinematics(model, data, dense[p])
                pin.updateGeometryPlacements(model, data, geom, geom_data)
                placed = p
            found[p, q] = pin.computeDistance(geom, geom_data, q).min_distance
        return found

    def nearest(
        self, path: np.ndarray, closed: np.ndarray | None = None
    ) -> tuple[Nearest | None, Nearest | None]:
        """The least obstacle and self distances over ``path`` (J, n) rad, resampled densely.

        None for a kind without pairs. A pair in contact counts as its (negative) depth
        when coal gives one, else 0. ``closed`` (P, Q) m or None: the closed forms at the
        rows' points of ``path`` already found (:meth:`ClearanceRows.at`: exact up to the
        clearance and :data:`ACTIVE_M`, lower bounds beyond), which pick where coal is asked.
        """
        dense = resampling(len(path), CHECK_SUBSTEPS) @ path
        every = CHECK_SUBSTEPS // SUBSTEPS  # dense points per interval of the coarse points
        coarse = dense[::every]
        c = self._clearance
        exact = c + ACTIVE_M  # the closed forms given are exact up to here at least
        if closed is None:
            exact = c + CHECK_BAND_M
            closed = self.columns.contacts(
                coarse, np.full((len(coarse), len(self.columns.first)), exact)
            ).distance
        if self.columns.bounded and any(
            kind.any() and closed[:, kind].min() > exact for kind in self._kinds
        ):
            closed = self.columns.contacts(coarse).distance  # all far: the least one exact
        lowest = np.minimum(closed[1:], closed[:-1]) - 0.5 * self.columns.motion(coarse)
        near = np.full(closed.shape[1], -np.inf)  # (Q,) the distance up to which coal is asked
        for kind in self._kinds:
            if kind.any():
                near[kind] = max(c, float(closed[:, kind].min())) + CHECK_BAND_M
        asked = _interval_points(lowest <= near, every)
        points = np.flatnonzero(asked.any(axis=1))
        at = self.columns.contacts(dense[points], np.where(asked[points], near, -np.inf)).distance
        asked[points] &= at <= near
        found = self._coal(dense, asked)
        sure = asked[points] & (found[points] > 0) & (at > 0)
        if np.any(np.abs(found[points][sure] - at[sure]) > AGREE_M):
            found = self._coal(dense, np.ones(asked.shape, dtype=bool))
        out: list[Nearest | None] = []
        for kind in self._kinds:
            if not kind.any():
                out.append(None)
                continue
            of_kind = np.where(kind, found, np.inf)
            p, q = np.unravel_index(int(np.argmin(of_kind)), of_kind.shape)
            sample = p / CHECK_SUBSTEPS
            pair = self.geom.collisionPairs[int(q)]
            out.append(
                Nearest(
                    float(of_kind[p, q]),
                    float(sample),
                    float(sample / (len(path) - 1)),
                    self._names[pair.first],
                    self._names[pair.second],
                )
            )
        return out[0], out[1]

    def report(
        self, asked: AskedClearance, path: np.ndarray, closed: np.ndarray | None = None
    ) -> tuple[dict[str, object], bool]:
        """The clearance keys of a movement ``path`` (J, n) rad and whether it keeps ``asked``.

        The keys: what was asked (:meth:`AskedClearance.to_dict`), ``min_clearance_m`` and
        ``min_clearance_at``, ``min_self_clearance_m`` and ``min_self_clearance_at`` (None for a
        kind without pairs), by :meth:`nearest` (``closed`` its rows' closed forms or None).
        """
        keys: dict[str, object] = asked.to_dict()
        clear = True
        kinds = ("min_clearance", "min_self_clearance")
        for name, found in zip(kinds, self.nearest(path, closed), strict=True):
            keys[f"{name}_m"] = None if found is None else found.distance_m
            keys[f"{name}_at"] = None if found is None else found.to_dict()
            clear = clear and (found is None or found.distance_m >= asked.clearance_m)
        return keys, clear


def require_clear(
    kinematics: CapsuleKinematics,
    asked: AskedClearance,
    self_pairs: list[tuple[int, int]],
    q0: np.ndarray,
    target: np.ndarray,
    what: str = "target",
    columns: PairColumns | None = None,
) -> None:
    """Refuse at once a target or a start nearer than the clearance to an obstacle.

    The target point (the tip frame's, which its capsules hold) nearer than the clearance to
    an obstacle, or inside it, cannot be reached with it; neither can a start posture ``q0``
    (n,) rad whose capsules come nearer (to an obstacle or, by a self pair, to the body).
    ``columns`` the :class:`PairColumns` of these (made once per scene), or None.

    Raises
    ------
    InputError
        Naming the obstacle (or link) and its distance.
    """
    c = asked.clearance_m
    point = np.asarray(target, dtype=float)[None, :]
    for ob in () if asked.scene is None else asked.scene.obstacles:
        d = float(capsule_obstacle(point, point, 0.0, ob).distance[0])
        if d < c:
            raise InputError(
                what,
                np.round(target, 4).tolist(),
                f"a target at least the clearance {c} m from every obstacle ({ob.name} is "
                f"{d:.4f} m away{', it is inside' if d < 0 else ''})",
            )
    columns = columns or PairColumns(kinematics, asked, self_pairs)
    dist = columns.contacts(np.asarray(q0, dtype=float)[None, :]).distance[0]
    if dist.size and dist.min() < c:
        link, other = columns.names(int(np.argmin(dist)))
        raise InputError(
            "q0",
            np.round(q0, 4).tolist(),
            f"a start posture at least the clearance {c} m from the obstacles and the body "
            f"({link} is {dist.min():.4f} m from {other})",
        )


def default_self_collision(arm: ArmModel) -> bool:
    """Whether the self-collision pairs count by default: for an arm of a bigger robot.

    On when locked links exist that are not downstream of the tip
    (:attr:`primopt.arm.ArmModel.locked_body`: a humanoid's torso and other limbs, a mobile
    manipulator's base), off otherwise (a bare arm, or one whose only locked joints are its
    gripper's fingers below the tip).
    """
    return bool(arm.locked_body)


def asked_clearance(
    arm: ArmModel,
    obstacles: object = None,
    clearance: object = None,
    self_collision: bool | None = None,
    srdf: object = None,
    where: str = "",
) -> AskedClearance | None:
    """The asked clearance of a query's values, or None when nothing is asked.

    ``obstacles`` a scene file's path or its dict (:func:`primopt.scene.load_scene`) or None;
    ``clearance`` m (default :data:`CLEARANCE_M`); ``self_collision`` None for
    :func:`default_self_collision`; ``srdf`` an SRDF file whose disabled pairs are left out.
    ``where`` prefixes the names in messages (``--tasks[3].``; empty: the options).
    """
    option = (lambda name: f"--{name.replace('_', '-')}") if not where else (lambda n: where + n)
    scene = None if obstacles is None else load_scene(obstacles, option("obstacles"))
    if self_collision is not None and not isinstance(self_collision, bool):
        raise InputError(option("self_collision"), self_collision, "true or false")
    on = default_self_collision(arm) if self_collision is None else self_collision
    if scene is None and not on:
        if clearance is not None:
            raise InputError(option("clearance"), clearance, "obstacles or the self-collision too")
        return None
    disabled = frozenset() if srdf is None else frozenset(disabled_pairs(srdf, option("srdf")))
    value = CLEARANCE_M if clearance is None else clearance
    return AskedClearance(scene, value, on, disabled, option("clearance"))
