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
  is 1-Lipschitz in the capsule's points; for a self pair the two capsules' L add up). Each
  point asks ``d >= c + max(L_before, L_after) / 2`` (+ :data:`INSIDE_M`);
- **rows**: a point and pair nearer than :data:`ACTIVE_M` beyond its bound joins the working
  set; each round linearises every pair of the set at the current weights,
  ``d + g (alpha - alpha_k) >= c + margin`` with ``g = n' J_p(q) d q / d alpha`` (the
  witness point's Jacobian, :mod:`primopt.scene.distance`), at most :data:`MAX_ROWS` (the
  nearest), and the solver solves again from the current weights; the rounds end when every
  distance meets its bound (at most :data:`ROUNDS`).

The answer is then checked independently (:func:`check_path`): coal's distances (through
pinocchio's geometry placements, not the closed forms of the rows) between the same
capsules and the obstacles, on a resampling of the movement :data:`CHECK_SUBSTEPS` times
denser than its samples; an answer is ``ok`` only when that clearance is at least the asked
one (``min_clearance_m``, ``min_self_clearance_m``).

May use: numpy, pinocchio, coal, :mod:`primopt.solvers` (DAQP), :mod:`primopt.arm`,
:mod:`primopt.errors`,
:mod:`primopt.scene`, :mod:`primopt.reach.defaults`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.reach.defaults import CLEARANCE_M
from primopt.scene.bodies import ArmBodies, disabled_pairs
from primopt.scene.distance import capsule_capsule, capsule_obstacle
from primopt.scene.scene import Obstacle, Scene, load_scene
from primopt.solvers.qp import DenseDAQP

#: Points per sample interval where the rows hold (the samples and SUBSTEPS - 1 between).
SUBSTEPS = 2
#: Rows ask this much more than the clearance and its margin, m (an ``ok`` needs the rest).
INSIDE_M = 5e-4
#: A point and pair this near its bound (m), or nearer, joins the working rows.
ACTIVE_M = 0.03
#: The largest number of clearance rows of one solve (the nearest kept).
MAX_ROWS = 96
#: Rounds of re-linearised rows at most.
ROUNDS = 8
#: The check's resampling: points per sample interval.
CHECK_SUBSTEPS = 8
#: The least fraction of their missing distances the rows of a round ask.
LEAST_FRACTION = 1e-3
#: The closed-form distances and coal's agree to this, m (a margin before trusting either).
AGREE_M = 1e-5
#: Largest clearance asked, m.
MAX_CLEARANCE_M = 1.0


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


def resampling(samples: int, substeps: int) -> np.ndarray:
    """The weights W (P, J) of the points ``j + s / substeps`` of a J-sample linear path."""
    points = (samples - 1) * substeps + 1
    w = np.zeros((points, samples))
    for p in range(points):
        j, s = divmod(p, substeps)
        if j == samples - 1:
            w[p, j] = 1.0
        else:
            w[p, j], w[p, j + 1] = 1.0 - s / substeps, s / substeps
    return w


class ClearanceRows:
    """The clearance rows of one query's path, linearised at the current weights.

    Parameters
    ----------
    bodies
        The arm's capsules.
    asked
        The asked clearance (its scene and whether the self pairs count).
    self_pairs
        The capsule pairs of the self-collision check (empty without).
    start
        The path's constant part (J, n) rad: the postures at weights 0.
    phi
        d q_j / d alpha, (J, n, K).
    """

    def __init__(
        self,
        bodies: ArmBodies,
        asked: AskedClearance,
        self_pairs: list[tuple[int, int]],
        start: np.ndarray,
        phi: np.ndarray,
    ) -> None:
        self.bodies, self.asked = bodies, asked
        self.obstacles = () if asked.scene is None else asked.scene.obstacles
        self.pairs = np.array(self_pairs, dtype=int).reshape(-1, 2)
        w = resampling(len(start), SUBSTEPS)
        self._start = w @ start  # (P, n)
        self._dphi = np.einsum("pj,jnk->pnk", w, phi)  # (P, n, K)
        self._set: set[tuple[int, int]] = set()  # (point, pair) keys of the working rows
        self._last: tuple[bytes, tuple] | None = None

    def postures(self, alpha: np.ndarray) -> np.ndarray:
        """The postures (P, n) rad at the rows' points for weights alpha (K,)."""
        return self._start + self._dphi @ alpha

    def at(self, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """The postures (P, n) and :meth:`distances` at weights alpha (K,), the last kept."""
        key = alpha.tobytes()
        if self._last is None or self._last[0] != key:
            path = self.postures(alpha)
            self._last = (key, (path, *self.distances(path)))
        return self._last[1]

    def distances(self, path: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        """Distances (P, Q) m and bounds (P, Q) m of every point and pair, and the contacts.

        Pairs: each moving capsule with each obstacle, then the self pairs. The bound is
        the clearance plus the margin between points (the module docstring) plus
        :data:`INSIDE_M`.
        """
        bodies, c = self.bodies, self.asked.clearance_m
        ends = bodies.path_ends(path)  # (P, C, 2, 3)
        moving = bodies.moving
        p = len(path)
        steps = np.abs(np.diff(path, axis=0)) @ bodies.reach.T  # (P-1, C): L of each interval
        half = 0.5 * np.maximum(np.vstack([steps[:1], steps]), np.vstack([steps, steps[-1:]]))
        dist, bound, contacts = [], [], []
        a, b = ends[:, moving, 0].reshape(-1, 3), ends[:, moving, 1].reshape(-1, 3)
        radius = np.tile(bodies.radius[moving], p)
        for ob in self.obstacles:
            contact = capsule_obstacle(a, b, radius, ob)
            dist.append(contact.distance.reshape(p, -1))
            bound.append(c + half[:, moving])
            contacts.append(("obstacle", ob, contact))
        if len(self.pairs):
            i, j = self.pairs[:, 0], self.pairs[:, 1]
            r1, r2 = np.tile(bodies.radius[i], p), np.tile(bodies.radius[j], p)
            contact = capsule_capsule(
                ends[:, i, 0].reshape(-1, 3),
                ends[:, i, 1].reshape(-1, 3),
                r1,
                ends[:, j, 0].reshape(-1, 3),
                ends[:, j, 1].reshape(-1, 3),
                r2,
            )
            dist.append(contact.distance.reshape(p, -1))
            bound.append(c + half[:, i] + half[:, j])
            contacts.append(("self", None, contact))
        if not dist:
            return np.zeros((p, 0)), np.zeros((p, 0)), {"contacts": contacts}
        return np.hstack(dist), np.hstack(bound) + INSIDE_M, {"contacts": contacts}

    def _capsules(self, q: int) -> tuple[np.ndarray, np.ndarray]:
        """The capsules (first, second; -1 for an obstacle) of pair column q."""
        moving = self.bodies.moving
        per_obstacle = len(moving)
        if q < per_obstacle * len(self.obstacles):
            return moving[q % per_obstacle], -1
        i, j = self.pairs[q - per_obstacle * len(self.obstacles)]
        return i, j

    def met(self, alpha: np.ndarray) -> bool:
        """Whether every point and pair meets its bound at weights alpha (K,)."""
        _, dist, bound, _ = self.at(alpha)
        return bool(np.all(dist[1:] >= bound[1:] - INSIDE_M))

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
        path, dist, bound, info = self.at(alpha)
        if dist.size == 0:
            return None
        slack = dist - bound
        slack[0] = np.inf
        for point, pair in zip(*np.nonzero(slack < ACTIVE_M), strict=True):
            self._set.add((int(point), int(pair)))
        if not self._set:
            return None
        keys = sorted(self._set, key=lambda key: slack[key])[:MAX_ROWS]
        # the contacts of each kind, flattened (P x pairs of that kind)
        columns, flat = [], []
        for kind, _, contact in info["contacts"]:
            width = contact.distance.size // len(path)
            columns.append(width)
            flat.append((kind, contact, width))
        offsets = np.concatenate([[0], np.cumsum(columns)])
        a_rows, lower = np.zeros((len(keys), self._dphi.shape[2])), np.zeros(len(keys))
        by_point: dict[int, list[int]] = {}
        for r, (point, _) in enumerate(keys):
            by_point.setdefault(point, []).append(r)
        for point, rows in by_point.items():
            q = path[point]
            caps, witness, normals, seconds, others = [], [], [], [], []
            for r in rows:
                pair = keys[r][1]
                block = int(np.searchsorted(offsets, pair, side="right") - 1)
                kind, contact, width = flat[block]
                at = point * width + (pair - offsets[block])
                first, second = self._capsules(pair)
                caps.append(first)
                witness.append(contact.point[at])
                normals.append(contact.normal[at])
                if kind == "self":
                    seconds.append(second)
                    others.append(
                        contact.other[at] - self.bodies.radius[second] * contact.normal[at]
                    )
                else:
                    seconds.append(-1)
                    others.append(contact.other[at])
            jac = self.bodies.point_jacobians(q, np.array(caps), np.array(witness))
            self_rows = [i for i, s in enumerate(seconds) if s >= 0]
            if self_rows:
                jac2 = self.bodies.point_jacobians(
                    q,
                    np.array([seconds[i] for i in self_rows]),
                    np.array([others[i] for i in self_rows]),
                )
                jac[self_rows] -= jac2
            grad_q = np.einsum("ri,rin->rn", np.array(normals), jac)  # (R_p, n)
            grad = grad_q @ self._dphi[point]  # (R_p, K)
            for g, r in zip(grad, rows, strict=True):
                key = keys[r]
                a_rows[r] = g
                lower[r] = bound[key] - dist[key]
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
    has one is the largest of the series.
    """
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


class PathCheck:
    """The independent check of a movement's clearance: coal through pinocchio's geometry.

    The arm's capsules and the obstacles as a pinocchio GeometryModel of coal shapes, the
    pairs those of :class:`ClearanceRows`; :meth:`nearest` the least distance of the
    obstacle pairs and of the self pairs over a dense resampling of a joint path.
    """

    def __init__(self, arm: ArmModel, bodies: ArmBodies, asked: AskedClearance, self_pairs) -> None:
        geom = pin.GeometryModel()
        self._names = []
        for c, cap in enumerate(bodies.capsules):
            shape, place = _capsule_shape(cap.a, cap.b, cap.radius)
            geom.addGeometryObject(pin.GeometryObject(f"capsule{c}", cap.joint, place, shape))
            self._names.append(cap.link)
        obstacles = () if asked.scene is None else asked.scene.obstacles
        first = len(bodies.capsules)
        for ob in obstacles:
            shape, place = _coal_shape(ob)
            geom.addGeometryObject(pin.GeometryObject(ob.name, 0, place, shape))
            self._names.append(ob.name)
        self._obstacle_pairs = []
        for c in bodies.moving:
            for o in range(len(obstacles)):
                geom.addCollisionPair(pin.CollisionPair(int(c), first + o))
                self._obstacle_pairs.append(len(geom.collisionPairs) - 1)
        self._self_pairs = []
        for i, j in self_pairs:
            geom.addCollisionPair(pin.CollisionPair(int(i), int(j)))
            self._self_pairs.append(len(geom.collisionPairs) - 1)
        self.arm, self.geom = arm, geom
        self._data, self._geom_data = arm.model.createData(), geom.createData()

    def nearest(self, path: np.ndarray) -> tuple[Nearest | None, Nearest | None]:
        """The least obstacle and self distances over ``path`` (J, n) rad, resampled densely.

        None for a kind without pairs. A pair in contact counts as its (negative) depth
        when coal gives one, else 0.
        """
        w = resampling(len(path), CHECK_SUBSTEPS)
        dense = w @ path
        kinds = (self._obstacle_pairs, self._self_pairs)
        model, data, geom, geom_data = self.arm.model, self._data, self.geom, self._geom_data
        results = geom_data.distanceResults
        found = np.empty((len(dense), len(geom.collisionPairs)))
        for p, q in enumerate(dense):
            pin.computeDistances(model, data, geom, geom_data, q)
            found[p] = [r.min_distance for r in results]
        best: list[tuple[float, int, int]] = []
        for pairs in kinds:
            if not pairs:
                best.append((np.inf, 0, -1))
                continue
            of_kind = found[:, pairs]
            p, at = np.unravel_index(int(np.argmin(of_kind)), of_kind.shape)
            best.append((float(of_kind[p, at]), int(p), int(pairs[at])))
        out = []
        for k, pairs in enumerate(kinds):
            d, p, i = best[k]
            if not pairs:
                out.append(None)
                continue
            pair = self.geom.collisionPairs[i]
            sample = p / CHECK_SUBSTEPS
            out.append(
                Nearest(
                    float(d),
                    float(sample),
                    float(sample / (len(path) - 1)),
                    self._names[pair.first],
                    self._names[pair.second],
                )
            )
        return out[0], out[1]

    def report(self, asked: AskedClearance, path: np.ndarray) -> tuple[dict[str, object], bool]:
        """The clearance keys of a movement ``path`` (J, n) rad and whether it keeps ``asked``.

        The keys: what was asked (:meth:`AskedClearance.to_dict`), ``min_clearance_m`` and
        ``min_clearance_at``, ``min_self_clearance_m`` and ``min_self_clearance_at`` (None for a
        kind without pairs), by :meth:`nearest`.
        """
        keys: dict[str, object] = asked.to_dict()
        clear = True
        kinds = ("min_clearance", "min_self_clearance")
        for name, found in zip(kinds, self.nearest(path), strict=True):
            keys[f"{name}_m"] = None if found is None else found.distance_m
            keys[f"{name}_at"] = None if found is None else found.to_dict()
            clear = clear and (found is None or found.distance_m >= asked.clearance_m)
        return keys, clear


def require_clear(
    bodies: ArmBodies,
    asked: AskedClearance,
    self_pairs: list[tuple[int, int]],
    q0: np.ndarray,
    target: np.ndarray,
    what: str = "target",
) -> None:
    """Refuse at once a target or a start nearer than the clearance to an obstacle.

    The target point (the tip frame's, which its capsules hold) nearer than the clearance to
    an obstacle, or inside it, cannot be reached with it; neither can a start posture ``q0``
    (n,) rad whose capsules come nearer (to an obstacle or, by a self pair, to the body).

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
    rows = ClearanceRows(
        bodies, asked, self_pairs, np.asarray(q0)[None, :], np.zeros((1, len(q0), 1))
    )
    dist, _, _ = rows.distances(np.asarray(q0, dtype=float)[None, :].repeat(2, axis=0))
    if dist.size and dist[0].min() < c:
        column = int(np.argmin(dist[0]))
        first, second = rows._capsules(column)
        other = (
            bodies.capsules[second].link
            if second >= 0
            else rows.obstacles[column // len(bodies.moving)].name
        )
        raise InputError(
            "q0",
            np.round(q0, 4).tolist(),
            f"a start posture at least the clearance {c} m from the obstacles and the body "
            f"({bodies.capsules[first].link} is {dist[0].min():.4f} m from {other})",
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
