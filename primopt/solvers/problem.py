"""The problem interface of the Gauss-Newton solver: what a problem states, nothing of how.

A :class:`ResidualProblem` is

    minimize    sum_j w_j loss(|r_j(x)|^2)  +  sum_k s_k (x_k - m_k)^2
    subject to  c(x) = 0                     (E equations, E may be 0)
                lower <= A x <= upper        (linear rows)

over x (K,), with residual blocks r_j (N blocks of D numbers each), block weights w_j >= 0,
``loss`` ``squared`` (loss(s) = s) or ``norm`` (loss(s) = sqrt(s + eps^2), a smoothed
distance) and an optional :class:`QuadraticPrior` (m, s). A concrete problem gives the
residuals, the equality residual and their Jacobians at x; the solver
(:mod:`primopt.solvers.gauss_newton`) builds its model from them
(:func:`gauss_newton_model`), or a problem that computes the model at once (compiled, say)
gives it itself (:meth:`ResidualProblem.model`).

May use: numpy, the standard library.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

#: The losses of a residual block's squared norm s: ``squared`` s, ``norm`` sqrt(s + eps^2).
LOSSES = ("squared", "norm")


@dataclass(frozen=True)
class QuadraticPrior:
    """The term ``sum_k scale_k (x_k - mean_k)^2``: mean (K,), scale (K,) >= 0."""

    mean: np.ndarray
    scale: np.ndarray

    def value(self, x: np.ndarray) -> float:
        """The term at x (K,)."""
        gap = x - self.mean
        return float(self.scale @ gap**2)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """Its gradient (K,) at x."""
        return 2.0 * self.scale * (x - self.mean)


class Model(NamedTuple):
    """The Gauss-Newton model at x: f, c (E,), J'WJ + P (K, K), gradient (K,), C (E, K).

    ``full_hess`` (K, K) or None: for the ``norm`` loss, the Hessian of the objective in the
    linearised residuals, ``sum_j w_j Jr_j' (I - r_j r_j' / e_j^2) Jr_j / e_j + P`` (the
    distances' own curvature, which the reweighting's W = w / e majorises: it is smaller
    along each residual), which the solver uses near a solution
    (:mod:`primopt.solvers.gauss_newton`).
    """

    cost: float
    c: np.ndarray
    hess: np.ndarray
    grad: np.ndarray
    cjac: np.ndarray
    full_hess: np.ndarray | None = None


class ResidualProblem(ABC):
    """A constrained least-squares problem (see the module docstring).

    Attributes a subclass sets
    --------------------------
    size
        K, the number of variables.
    loss, eps
        The loss of each block's squared norm (one of :data:`LOSSES`) and the smoothing of
        ``norm`` (in the residuals' unit).
    block_weights
        w, shape (N,): each block's weight in the objective (0 leaves a block out).
    equalities
        E, the number of equations c(x) = 0 (0 for none).
    rows, lower, upper
        A (M, K) and its bounds (M,): the linear rows ``lower <= A x <= upper``.
    prior
        A :class:`QuadraticPrior` or None.
    """

    size: int
    loss: str
    eps: float = 0.0
    block_weights: np.ndarray
    equalities: int
    rows: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    prior: QuadraticPrior | None = None

    @abstractmethod
    def residuals(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual blocks r (N, D) and the equality residual c (E,) at x (K,)."""

    @abstractmethod
    def jacobians(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The residuals r (N, D), d r / d x (N, D, K), c (E,) and d c / d x (E, K) at x (K,)."""

    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """The objective (with the prior) and the equality residual c (E,) at x."""
        res, c = self.residuals(x)
        return block_terms(self, res)[0] + prior_value(self, x), c

    def model(self, x: np.ndarray) -> Model:
        """The Gauss-Newton model at x (:func:`gauss_newton_model` of the Jacobians).

        A problem that computes it at once (all of it compiled, say) overrides this; the
        solver then asks it for the model at each iterate instead of for the Jacobians.
        """
        return gauss_newton_model(self, x)


def block_terms(problem: ResidualProblem, res: np.ndarray) -> tuple[float, np.ndarray]:
    """The residuals' part of the objective and the Gauss-Newton weight of each block.

    For ``squared`` the weight is 2 (the Hessian of s); for ``norm`` it is the iteratively
    reweighted least-squares weight ``1 / sqrt(|r_j|^2 + eps^2)``, the Gauss-Newton
    curvature of a sum of distances (it majorises the distance: its exact Hessian in r is
    ``(I - r r' / e^2) / e``, e = sqrt(|r|^2 + eps^2), :attr:`Model.full_hess`).
    """
    sq = np.einsum("ja,ja->j", res, res)
    w = problem.block_weights
    if problem.loss == "norm":
        e = np.sqrt(sq + problem.eps**2)
        return float(w @ e), w / e
    return float(w @ sq), 2.0 * w


def prior_value(problem: ResidualProblem, x: np.ndarray) -> float:
    """The prior's term at x (0 without a prior)."""
    return 0.0 if problem.prior is None else problem.prior.value(x)


def gauss_newton_model(
    problem: ResidualProblem,
    x: np.ndarray,
    prior_hess: np.ndarray | None = None,
    terms: tuple[float, np.ndarray] | None = None,
) -> Model:
    """The objective, equality residual, Gauss-Newton Hessian, gradient, C (and full Hessian).

    Assembled from the problem's Jacobians; the full Hessian for ``norm`` only.
    ``prior_hess`` the prior's curvature ``diag(2 s)`` if already computed; ``terms``
    :func:`block_terms` of the residuals at x if already computed.
    """
    res, jr, c, cjac = problem.jacobians(x)
    k = problem.size
    cost, w = block_terms(problem, res) if terms is None else terms
    weighted = (jr * w[:, None, None]).reshape(-1, k)
    hess = jr.reshape(-1, k).T @ weighted
    grad = weighted.T @ res.reshape(-1)
    prior = problem.prior
    if prior is not None:
        if prior_hess is None:
            prior_hess = np.diag(2.0 * prior.scale)
        cost, grad, hess = cost + prior.value(x), grad + prior.gradient(x), hess + prior_hess
    full = None
    if problem.loss == "norm":  # minus R'R, R_j = sqrt(w_j / e_j^3) Jr_j' r_j
        e = np.sqrt(np.einsum("ja,ja->j", res, res) + problem.eps**2)
        radial = np.einsum("jak,ja->jk", jr, res) * np.sqrt(problem.block_weights / e**3)[:, None]
        full = hess - radial.T @ radial
    return Model(cost, c, hess, grad, cjac, full)
