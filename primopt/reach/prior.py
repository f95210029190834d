"""A prior over the primitive weights of a reach query, learned from the source movements.

The reach objective only looks at the hand: along the arm's self-motions it is flat, and the
weights it finds there can be far (tenths of a radian) from the energy-optimal movement of
the same task. The source movements are energy-optimal: their weights, as a function of the
task, say where the optimum lies along those directions. This prior is the Gaussian-process
regression (a squared-exponential kernel over the task, a noise term) of the weights alpha
(M, K) of the M source movements on their tasks z = (q0 / l_q, target / l_x):

    m(z) = mean(alpha) + k(z, Z) (K(Z, Z) + s I)^-1 (alpha - mean(alpha))

A reach query adds ``w sum_k (alpha_k - m_k)^2 / v_k`` to its objective, with v_k the
leave-one-out residual variance of weight k (how far the regression is from the source
movements it has not seen, in closed form).
The primitives being orthonormal, the joint RMSE between two movements is
``|alpha - alpha'| / sqrt(n J)``: the leave-one-out joint RMSE of the prior mean comes out of
the same residuals.

Fitted with the source movements' groups (their people), the mean also carries a person's
start-posture offset into the end posture where that predicts people better
(:class:`StartOffset`).
May use: numpy, :mod:`primopt.errors`, :mod:`primopt.metrics`, :mod:`primopt.primitives`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.errors import InputError
from primopt.metrics import min_jerk_profile
from primopt.primitives import Primitives

#: Hyperparameters (length scale of the start posture, rad; of the target, m; noise ratio),
#: chosen on leave-one-out over the paper database (:attr:`WeightPrior.loo_rmse_rad`, which is
#: :meth:`WeightPrior.select` with one group per movement): 0.079 rad LOO joint RMSE, within
#: 0.002 rad of the best over a 5 x 5 x 6 grid (docs/reach.md).
DEFAULT_SCALES = (0.8, 0.2, 0.01)
#: Hyperparameters for recorded human primitives: what leave-one-participant-out over the
#: training participants (:meth:`WeightPrior.select`) picks in 7 of the 9 folds of
#: ``primopt bench human`` on UE-ADL (docs/benchmarks.md); human data are noisier than
#: energy-optimal ones (noise ratio 0.1, not 0.01) and vary over longer scales.
RECORDED_SCALES = (1.6, 0.8, 0.1)
#: The grid :meth:`WeightPrior.select` searches (l_q rad, l_x m, noise ratio).
SCALE_GRID = tuple(
    (lq, lx, s) for lq in (0.8, 1.6, 3.2) for lx in (0.2, 0.4, 0.8) for s in (0.01, 0.1, 1.0)
)


@dataclass(frozen=True)
class WeightPrior:
    """The Gaussian-process prior of the first ``k`` weights given the task.

    Attributes
    ----------
    k
        Number of weights.
    length_q_rad, length_target_m, noise
        Length scales of the kernel over start postures (rad) and targets (m); noise ratio.
    variance
        Leave-one-out residual variance of each weight over the source movements, (k,).
    loo_rmse_rad
        Leave-one-out joint RMSE of the prior mean over the source movements, rad.
    start_offset
        The carry-over of a person's start-posture offset into the end posture (fitted with
        groups, else None).
    """

    k: int
    length_q_rad: float
    length_target_m: float
    noise: float
    variance: np.ndarray
    loo_rmse_rad: float
    _features: np.ndarray
    _offset: np.ndarray
    _coef: np.ndarray
    start_offset: StartOffset | None = None

    @classmethod
    def fit(
        cls,
        p: Primitives,
        k: int,
        scales: tuple[float, float, float] = DEFAULT_SCALES,
        groups: np.ndarray | None = None,
    ) -> WeightPrior:
        """Fit the prior of ``k`` weights to the source movements of ``p`` (O(M^3)).

        ``groups`` (M,) labels the source movements by person: with two groups or more, the
        mean also carries the start-posture offset (:class:`StartOffset`).
        """
        length_q, length_x, noise = scales
        if not all(np.isfinite(v) and v > 0 for v in scales):
            raise InputError("prior scales", scales, "positive (l_q rad, l_x m, noise)")
        known = np.all(np.isfinite(p.task_q0), axis=1) & np.all(np.isfinite(p.task_target), axis=1)
        if np.count_nonzero(known) < 2:
            raise InputError(
                "primitives",
                "no source tasks",
                "a primitives file that keeps its source tasks (primopt extract), or prior none",
            )
        alpha = p.coefficients[known, :k]
        z = np.hstack([p.task_q0[known] / length_q, p.task_target[known] / length_x])
        gram = _kernel(z, z) + noise * np.eye(len(z))
        inverse = np.linalg.inv(gram)
        offset = alpha.mean(axis=0)
        coef = inverse @ (alpha - offset)
        loo = coef / np.diag(inverse)[:, None]  # residual of each movement left out
        size = p.phi.shape[1] * p.phi.shape[2]
        start_offset = None
        if groups is not None:
            start_offset = StartOffset.fit(p, k, known, _check_groups(groups, known), scales)
        return cls(
            k=k,
            length_q_rad=length_q,
            length_target_m=length_x,
            noise=noise,
            variance=np.maximum(np.mean(loo**2, axis=0), 1e-12),
            loo_rmse_rad=float(np.sqrt(np.mean(np.sum(loo**2, axis=1)) / size)),
            _features=z,
            _offset=offset,
            _coef=coef,
            start_offset=start_offset,
        )

    @classmethod
    def select(
        cls,
        p: Primitives,
        k: int,
        groups: np.ndarray,
        grid: tuple[tuple[float, float, float], ...] = SCALE_GRID,
    ) -> tuple[tuple[float, float, float], float]:
        """The scales of ``grid`` of least leave-one-group-out joint RMSE of the prior mean.

        ``groups`` (M,) labels the source movements (e.g. by participant): each group is
        predicted from the others, in closed form (``r_g = inv_gg^-1 coef_g``), so the scales
        are chosen for people (or robots) the prior has not seen. Returns the scales and
        their RMSE, rad.
        """
        known = np.all(np.isfinite(p.task_q0), axis=1) & np.all(np.isfinite(p.task_target), axis=1)
        g = _check_groups(groups, known)
        alpha = p.coefficients[known, :k]
        size = p.phi.shape[1] * p.phi.shape[2]
        best = (grid[0], np.inf)
        for length_q, length_x, noise in grid:
            z = np.hstack([p.task_q0[known] / length_q, p.task_target[known] / length_x])
            inverse = np.linalg.inv(_kernel(z, z) + noise * np.eye(len(z)))
            coef = inverse @ (alpha - alpha.mean(axis=0))
            sq = float(np.sum(_group_residuals(inverse, coef, g) ** 2))
            rmse = float(np.sqrt(sq / (len(alpha) * size)))
            if rmse < best[1]:
                best = ((length_q, length_x, noise), rmse)
        return best

    def mean(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The prior mean of the weights (k,) for start ``q0`` (n,) rad, target (3,) m."""
        z = np.concatenate([q0 / self.length_q_rad, target / self.length_target_m])
        mean = self._offset + _kernel(z[None], self._features)[0] @ self._coef
        if self.start_offset is not None:
            mean = mean + self.start_offset.correction(q0, target, mean)
        return mean


def _kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared-exponential kernel between rows of ``a`` and ``b`` (unit length scale)."""
    d2 = np.sum(a**2, axis=1)[:, None] + np.sum(b**2, axis=1)[None] - 2.0 * a @ b.T
    return np.exp(-0.5 * np.maximum(d2, 0.0))


@dataclass(frozen=True)
class StartOffset:
    """How much of a person's start-posture offset their end posture keeps, per joint.

    People hold their arm their own way (and their joint-angle recordings have their own
    zeros): a person's start posture is off the others' for the same target, and part of
    that offset is still there at the end. With mu_0(x) and mu_f(x) the Gaussian-process
    regressions of the source movements' start and end postures (rad) on the target
    x / l_x (the prior's l_x and noise ratio), the end posture of a query is predicted as

        q_end = mu_f(x) + b (q0 - mu_0(x))          (per joint)

    with b the pooled slope of each joint's end residual on its start residual, both
    leave-one-group-out (each person predicted from the others). On the joints where the
    offset helps, that is where mu_f and the slope of the other groups predict a left-out
    group's end postures better than mu_f alone (``joints``), the weight prior's mean is moved
    so that its end posture is the prediction, along a minimum-jerk ramp projected on the
    primitives (exactly where the first k primitives span the ramp). The offset q0 - mu_0(x)
    is clipped per joint to the largest the source movements showed (``start_range_rad``):
    a start far from every person's is not extrapolated (a new person's model, say).

    Attributes
    ----------
    joints
        (n,) bool: the joints corrected.
    slope
        b (n,), the share of the start offset kept at the end.
    length_target_m
        Length scale of the regressions over targets, m.
    start_range_rad
        (n,) the largest |start offset| of the source movements per joint, rad.
    """

    joints: np.ndarray
    slope: np.ndarray
    length_target_m: float
    start_range_rad: np.ndarray
    _features: np.ndarray
    _offset: np.ndarray
    _coef: np.ndarray
    _end_mean: np.ndarray
    _end_basis: np.ndarray
    _ramp: np.ndarray

    @classmethod
    def fit(
        cls,
        p: Primitives,
        k: int,
        known: np.ndarray,
        groups: np.ndarray,
        scales: tuple[float, float, float],
    ) -> StartOffset:
        """Fit to the ``known`` source movements of ``p`` labelled by ``groups`` (people)."""
        _, length_x, noise = scales
        n = p.phi.shape[1]
        q0 = p.task_q0[known]
        end = q0 + p.mean[:, -1] + p.coefficients[known] @ p.phi[:, :, -1]
        postures = np.hstack([q0, end])
        z = p.task_target[known] / length_x
        inverse = np.linalg.inv(_kernel(z, z) + noise * np.eye(len(z)))
        offset = postures.mean(axis=0)
        coef = inverse @ (postures - offset)
        residual = _group_residuals(inverse, coef, groups)
        start, finish = residual[:, :n], residual[:, n:]
        slope = _slope(start, finish)
        # each group's end predicted with the slope of the others: does its offset help?
        error = np.zeros(n)
        for label in set(groups.tolist()):
            rows = groups == label
            b = _slope(start[~rows], finish[~rows])
            error += np.sum((finish[rows] - b * start[rows]) ** 2, axis=0)
        ramp = min_jerk_profile(np.linspace(0.0, 1.0, p.samples))  # 0 to 1
        return cls(
            joints=error < np.sum(finish**2, axis=0),
            slope=slope,
            length_target_m=length_x,
            start_range_rad=np.max(np.abs(start), axis=0),
            _features=z,
            _offset=offset,
            _coef=coef,
            _end_mean=p.mean[:, -1],
            _end_basis=p.phi[:k, :, -1],
            _ramp=p.phi[:k] @ ramp,
        )

    def end_posture(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The predicted end posture (n,) rad for start ``q0`` (n,) rad, target (3,) m."""
        z = target / self.length_target_m
        mu = self._offset + _kernel(z[None], self._features)[0] @ self._coef
        n = len(q0)
        offset = np.clip(q0 - mu[:n], -self.start_range_rad, self.start_range_rad)
        return mu[n:] + self.slope * offset

    def correction(self, q0: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """The change (k,) of prior-mean ``weights`` that moves their end onto the prediction."""
        end = q0 + self._end_mean + weights @ self._end_basis
        shift = np.where(self.joints, self.end_posture(q0, target) - end, 0.0)
        return self._ramp @ shift


def _slope(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares slope (n,) through 0 of each column of ``y`` on that column of ``x``."""
    return np.sum(x * y, axis=0) / np.maximum(np.sum(x**2, axis=0), 1e-24)


def _check_groups(groups: np.ndarray, known: np.ndarray) -> np.ndarray:
    """The labels (M,) of the ``known`` source movements, two groups or more."""
    groups = np.asarray(groups)
    if groups.shape != known.shape or len(set(groups[known].tolist())) < 2:
        raise InputError("groups", groups.shape, f"({len(known)},) with 2 groups or more")
    return groups[known]


def _group_residuals(inverse: np.ndarray, coef: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Leave-one-group-out residuals of a GP regression, in closed form.

    ``inverse`` the inverse of the regularised Gram matrix, ``coef`` = inverse @ (y - mean):
    the residual of group g predicted from the others is ``inverse_gg^-1 coef_g``.
    """
    residual = np.empty_like(coef)
    for label in set(groups.tolist()):
        rows = np.flatnonzero(groups == label)
        residual[rows] = np.linalg.solve(inverse[np.ix_(rows, rows)], coef[rows])
    return residual
