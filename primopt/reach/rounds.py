"""The clearance rounds of a reach query: its answers kept clear of obstacles and the body.

A query that asks a clearance (m, :class:`primopt.reach.clearance.AskedClearance`) is solved
in rounds (:func:`cleared`): each answer is judged by :class:`QueryClearance` (the rows'
closed-form distances at their points, then coal's check of the whole movement,
:class:`primopt.reach.clearance.PathCheck`), and while it is not ``ok`` the clearance rows
(:class:`primopt.reach.clearance.ClearanceRows`) are linearised at its weights (K) and the
query solved again from them, at most :data:`primopt.reach.clearance.ROUNDS` times; the best
answer is kept. A query whose rounds end not ``ok`` is tried again from detour starts
(:func:`detours`): the weights (K) of source movements whose own path from the query's start
keeps the clearance (:func:`detour_starts`). What depends only on the scene (its self pairs,
the check's geometry) is made once for the last :data:`SCENES_KEPT` scenes
(:func:`query_clearance`). The functions take the :class:`~primopt.reach.reacher.Reacher`
that asks (its data, capsules, limit rows and attempts), or the parts they need.

May use: numpy, :mod:`primopt.arm` (its type), :mod:`primopt.reach.capsules` (its type),
:mod:`primopt.reach.clearance`, :mod:`primopt.reach.result`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np

from primopt.arm import ArmModel
from primopt.reach.capsules import CapsuleKinematics
from primopt.reach.clearance import (
    AGREE_M,
    AskedClearance,
    ClearanceRows,
    PairColumns,
    PathCheck,
    require_clear,
)
from primopt.reach.clearance import ROUNDS as CLEARANCE_ROUNDS
from primopt.reach.result import RANK, ReachResult, better

#: Asked scenes whose self pairs and check are kept (the most recent ones).
SCENES_KEPT = 4
#: Source movements looked at (nearest task first) for detour starts at most.
DETOUR_CANDIDATES = 64
#: A detour's rounds go on from an answer short of the target while each ends nearer it
#: than this share of the round before's final error.
DETOUR_PROGRESS = 0.9
#: How a detour start's rounds hold the path on its side of the obstacles, tried in turn:
#: ``first`` its first solve holds every point and pair, its rounds only those near each
#: answer; ``every`` every round holds them all (:func:`cleared`).
HOLDS = ("first", "every")


@dataclass(frozen=True, eq=False)
class QueryClearance:
    """One query's asked clearance, its self-collision pairs and the check of its answers."""

    asked: AskedClearance
    pairs: list[tuple[int, int]]
    check: PathCheck

    def nearest(self, result: ReachResult, rows: ClearanceRows) -> float:
        """The least distance (m) of a judged result, obstacles and body alike.

        Coal's of a checked result, else the rows' closed forms at their points.
        """
        if result.clearance is None:
            _, dist, _, _ = rows.at(result.alpha)
            return float(dist[1:].min())
        found = [result.clearance[k] for k in ("min_clearance_m", "min_self_clearance_m")]
        return min((d for d in found if d is not None), default=np.inf)

    def judged(self, result: ReachResult, rows: ClearanceRows) -> ReachResult:
        """``result`` :meth:`checked`, unless the rows' points already come too near.

        The rows' closed-form distances at their points (a subset of the check's
        resampling) nearer than the clearance (by more than :data:`AGREE_M`) mean the check
        could not find it clear: an ``ok`` is ``failed``, its ``clearance`` None, and the
        check is left to the end (:meth:`checked` on the answer kept).
        """
        _, dist, _, _ = rows.at(result.alpha)
        if dist.size == 0 or dist[1:].min() >= self.asked.clearance_m - AGREE_M:
            return self.checked(result, dist)
        if result.status == "ok":
            result.status = "failed"
        result.clearance = None  # not checked yet
        return result

    def checked(self, result: ReachResult, closed: np.ndarray | None = None) -> ReachResult:
        """``result`` with its checked clearances; an ``ok`` that comes nearer is ``failed``.

        ``closed`` the rows' closed forms at its weights (:meth:`ClearanceRows.at`) or None.
        """
        result.clearance, clear = self.check.report(self.asked, result.q, closed)
        if result.status == "ok" and not clear:
            result.status = "failed"
        return result


def query_clearance(
    scenes: dict[str, QueryClearance],
    capsules: CapsuleKinematics,
    arm: ArmModel,
    asked: AskedClearance,
    q0,
    target,
) -> QueryClearance:
    """The clearance of one query: its pre-check, self pairs and the answer's check.

    The pairs and the check are the scene's (made on its first query, the last
    :data:`SCENES_KEPT` scenes kept); the pre-check is the query's.
    """
    key = asked.key
    scene = scenes.pop(key, None)
    if scene is None:
        pairs = []
        if asked.self_collision:
            rest = arm.rest_posture
            pairs = capsules.bodies.self_pairs(rest, asked.clearance_m, asked.disabled)
        scene = QueryClearance(asked, pairs, PathCheck(capsules, asked, pairs))
        while len(scenes) >= SCENES_KEPT:
            scenes.pop(next(iter(scenes)))
    scenes[key] = scene  # the most recent last
    columns = scene.check.columns
    require_clear(capsules, asked, scene.pairs, q0, target, columns=columns)
    return replace(scene, asked=asked)


def cleared(
    reacher, once, q0, target, par, m, x0, orientation, clearance, duration=None, hold=""
) -> ReachResult:
    """``once`` from ``x0``, then again with clearance rows until an answer is ``ok``.

    ``reacher`` the :class:`~primopt.reach.reacher.Reacher` asking, ``once`` one of its
    solves (the signature of its ``_gn_attempt``), ``clearance`` the query's
    :class:`QueryClearance` or None (``once`` alone).

    A first GN solve already has the rows of the path at ``x0`` where it comes near its
    bounds without entering an obstacle (:meth:`ClearanceRows.first`; else none; Ipopt's
    first solve is free: its NLP with rows costs several free solves); if those rows end
    ``infeasible``, the first solve is made again free. With ``hold`` (a
    detour start, one of :data:`HOLDS`; "" none), the first solve already has the rows of
    every point and pair linearised at ``x0`` (:meth:`ClearanceRows.hold_all`): a plane of
    each obstacle at every point keeps the clear start's path on its side; with ``every``
    every round has them too (linearised again at its start), with ``first`` a round has the
    rows near its start only (:data:`primopt.reach.clearance.ACTIVE_M`), which leave the
    points far from the obstacles free to move on to the target.

    Each answer is judged (:meth:`QueryClearance.judged`: checked by
    :class:`primopt.reach.clearance.PathCheck`, not ``ok`` if it comes nearer than the
    clearance, unless the rows' closed forms already say so; the answer kept is always
    checked); while it is not ``ok`` (nor ``infeasible``, unless its hand is on the
    target: a solver that found its linearised rows infeasible, Ipopt's restoration, may
    still end on a point that meets them), a
    round linearises the rows at its weights and solves from them
    (:class:`primopt.reach.clearance.ClearanceRows`). The best answer of the rounds is
    kept (``ok``, else the least infringing).
    """
    if clearance is None:
        return once(q0, target, par, m, x0, orientation, duration=duration)
    start, columns = reacher.data.mean + q0, clearance.check.columns

    def fresh() -> ClearanceRows:
        return ClearanceRows(
            reacher.capsules, clearance.asked, clearance.pairs, start, reacher.data.phi, columns
        )

    rows, first = fresh(), None
    if hold:
        rows.hold_all()
        first = rows.rows(x0, reacher.limit_rows(q0))
    elif getattr(once, "__wrapped__", once) == reacher._gn_attempt:  # floored or not
        first = rows.first(x0, reacher.limit_rows(q0))
    result = once(q0, target, par, m, x0, orientation, first, duration)
    iterations = result.iterations
    if first is not None and not hold and result.status == "infeasible":
        # the start path's rows held the answer off its target (a self pair near at the
        # start, with the balance rows): solved free, then in rounds, as without them
        rows = fresh()
        result = once(q0, target, par, m, x0, orientation, None, duration)
        iterations += result.iterations
    best = result = clearance.judged(result, rows)
    if hold == "first":
        rows = fresh()  # the rounds: the rows near each answer only
    before = np.inf  # the final error of the round before, m
    for _ in range(CLEARANCE_ROUNDS):
        if not _another_round(result, rows, before, hold, reacher.settings.final_tol_m):
            break
        extra = rows.rows(result.alpha, reacher.limit_rows(q0))
        if extra is None:
            break
        before = result.final_error_m
        trial = once(q0, target, par, m, result.alpha, orientation, extra, duration)
        result = clearance.judged(trial, rows)
        iterations += result.iterations
        if RANK[result.status] < RANK[best.status] or (
            result.status == best.status
            and clearance.nearest(result, rows) > clearance.nearest(best, rows)
        ):
            best = result
    best.iterations = iterations
    return best if best.clearance is not None else clearance.checked(best)


def _another_round(
    result: ReachResult, rows: ClearanceRows, before: float, hold: bool, final_tol_m: float
) -> bool:
    """Whether the rounds of :func:`cleared` go on from a judged ``result``.

    Not after an ``ok``. After an ``infeasible`` answer whose hand is on the target (its
    solver found the linearised rows infeasible, as Ipopt's restoration does, yet ended on
    a point that meets them), yes. After another ``infeasible`` one, or one whose points
    all meet their bounds: only on a detour (``hold``) whose answer came nearer the
    target than the round before (``before``, m), by a factor :data:`DETOUR_PROGRESS`:
    rows linearised at a path far from the target hold only near it, and each round
    moves the path on. Else yes. ``final_tol_m`` (m) the settings' largest final error of
    an ``ok``.
    """
    if result.status == "ok":
        return False
    if result.status == "infeasible" and result.final_error_m <= final_tol_m:
        return True
    if result.status == "infeasible" or rows.met(result.alpha):
        return hold and result.final_error_m < DETOUR_PROGRESS * before
    return True


def detour_starts(
    reacher,
    q0: np.ndarray,
    target: np.ndarray,
    asked: AskedClearance,
    self_pairs: list[tuple[int, int]] = (),
    columns: PairColumns | None = None,
) -> np.ndarray:
    """Weights (S, K) of source movements whose own path from ``q0`` keeps the clearance.

    The source movements of ``reacher``'s primitives (their weights, from the query's start
    ``q0`` (n,) rad) nearest the query's task (to ``target`` (3,) m) first (the distance of
    :meth:`primopt.reach.reacher.Reacher.warm_start`), at most :data:`DETOUR_CANDIDATES`
    looked at and :attr:`primopt.reach.settings.ReachSettings.detour_starts` kept: those
    whose every point and pair (the ``asked`` clearance's obstacles and ``self_pairs``)
    meets its clearance bound by the closed forms
    (:meth:`primopt.reach.clearance.ClearanceRows.met`). The database's clear movements are
    real ways around the scene's obstacles, which the rounds from the free answer (pushed
    out from inside them) may not find. ``columns`` the scene's
    :class:`primopt.reach.clearance.PairColumns` when already made (else made here).
    """
    p, k = reacher.primitives, reacher.settings.k
    if reacher.settings.detour_starts == 0:
        return np.zeros((0, k))
    rows = ClearanceRows(
        reacher.capsules, asked, list(self_pairs), reacher.data.mean + q0, reacher.data.phi, columns
    )
    d = reacher._task_distances(q0, target)
    order = np.argsort(np.where(np.isfinite(d), d, np.inf), kind="stable")
    found = []
    for i in order[:DETOUR_CANDIDATES]:
        alpha = np.array(p.coefficients[i, :k], dtype=float)
        if np.all(np.isfinite(alpha)) and rows.met(alpha):
            found.append(alpha)
            if len(found) == reacher.settings.detour_starts:
                break
    return np.array(found).reshape(-1, k)


def detours(reacher, result: ReachResult, q0, target, par, m, asked: dict) -> ReachResult:
    """``result`` (not ``ok`` with a clearance), or a better answer from a detour start.

    From each of :func:`detour_starts`, ``reacher``'s solver in rounds whose first solve
    already holds every point and pair on its side of the obstacles
    (:meth:`primopt.reach.clearance.ClearanceRows.hold_all`), until one is ``ok``: first
    with only the first solve holding them all, then (none ``ok``) with every round holding
    them (:data:`HOLDS`); the better answer kept (``ok``, else the clearance kept or less
    short of it, else the better status, else the smaller final error), its solver marked
    ``(detour)``.
    """
    iterations = result.iterations
    query = asked["clearance"]
    starts = reacher.detour_starts(q0, target, query.asked, query.pairs, query.check.columns)
    for hold, x0 in itertools.product(HOLDS, starts):
        other = reacher._attempt(q0, target, par, m, x0, hold=hold, **asked)
        iterations += other.iterations
        if better(other, result):
            result = replace(other, solver=f"{other.solver} (detour)")
        if result.status == "ok":
            break
    result.iterations = iterations
    return result
