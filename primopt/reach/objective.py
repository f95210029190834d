"""The reach objective, written once: its terms and every form the solvers use.

For weights alpha (K,) of a movement q_j(alpha) with hand f(q_j) (m) and reference path g_j
(m), the objective of a reach query is

    E(alpha) = sum_j w_j d(|f(q_j) - g_j|^2)  +  sum_k p_k (alpha_k - m_k)^2

with the sample term d ``paper`` (the paper's Eq. 5, smoothed: d(s) = sqrt(s + eps^2), m) or
``squared`` (d(s) = s, m^2), the reference g the minimum-jerk straight path from a start
hand path to the target (:meth:`ReachObjective.reference_path`) and the optional weight
prior p = w / v_k, m the prior mean (:mod:`primopt.reach.prior`). Each term is stated here
once (:meth:`ReachObjective.distance`, :meth:`ReachObjective.prior_value`,
:meth:`ReachObjective.reference_path`) on numbers or on CasADi expressions alike, and every
form is derived from them:

- the plain evaluation (:meth:`~ReachObjective.path_cost`, :meth:`~ReachObjective.prior_cost`,
  numpy): the costs a result reports and the SLSQP baseline minimises;
- the Gauss-Newton form (:meth:`~ReachObjective.gn_sample_terms`,
  :meth:`~ReachObjective.gn_prior`, :meth:`~ReachObjective.prior_hessian`), which
  :class:`primopt.reach.kinematics.ReachModel` maps over the samples and compiles, and the
  generic solver's loss and :class:`~primopt.solvers.QuadraticPrior`
  (:attr:`~ReachObjective.loss`, :meth:`~ReachObjective.quadratic_prior`);
- the Ipopt NLP's objective and the exact Hessian of its Lagrangian's objective part
  (:meth:`~ReachObjective.nlp_terms`), which :class:`primopt.reach.ipopt.ReachNLP` solves.

A new term of the objective is written here, in each form, and nowhere else.

May use: casadi, numpy, :mod:`primopt.arm`, :mod:`primopt.errors`, :mod:`primopt.solvers`,
:mod:`primopt.reach.pace`, :mod:`primopt.reach.bow`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.reach.bow import PathBow
from primopt.reach.pace import check_profile
from primopt.solvers import QuadraticPrior

#: The objectives: the paper's smoothed sum of distances, or the sum of squared distances.
OBJECTIVES = ("paper", "squared")
#: The reference paths: the minimum-jerk straight line, or the prior mean's hand path.
REFERENCES = ("min-jerk", "prior")
#: The smallest length share of a re-timed path's step (a zero step stays zero), 1.
_TINY = 1e-12
#: The largest share of the prior movement's bow a reference matched to a path ratio takes
#: (:meth:`ReachObjective.matched_share`): a nearly straight prior path is not blown up.
SHARE_MAX = 3.0
#: Newton steps of :meth:`ReachObjective.matched_share` (from ``SHARE_MAX``: monotone).
_SHARE_STEPS = 30
#: Added to each squared step length of the share's path length, m^2 (smooth at a zero step).
_TINY_STEP2 = 1e-18
#: The loss of the generic solver (:data:`primopt.solvers.LOSSES`) of each objective.
LOSS = {"paper": "norm", "squared": "squared"}


def check_terms(objective: str, eps: float, reference: str) -> None:
    """Refuse bad terms of an objective with an :class:`~primopt.errors.InputError`.

    ``objective`` one of :data:`OBJECTIVES`, ``eps`` > 0 (m), ``reference`` one of
    :data:`REFERENCES`.
    """
    if objective not in OBJECTIVES:
        raise InputError("objective", objective, f"one of {', '.join(OBJECTIVES)}")
    if not (np.isfinite(eps) and eps > 0):
        raise InputError("eps", eps, "a positive smoothing distance in m")
    if reference not in REFERENCES:
        raise InputError("reference", reference, f"one of {', '.join(REFERENCES)}")


@dataclass(frozen=True, eq=False)
class ReachObjective:
    """The terms of a reach objective (see the module docstring).

    Parameters
    ----------
    kind
        ``paper`` (the sum of distances smoothed by ``eps``, m) or ``squared`` (m^2).
    eps
        Smoothing of the paper's distances, m.
    shape
        The minimum-jerk profile s(tau_j) at the J samples, shape (J,), from 0 to 1.
    reference
        The start hand path of the reference: ``min-jerk`` (the paper's: the start hand
        H_1 at every sample) or ``prior`` (the hand path of the prior mean's movement).
    prior_scale
        p = w / v_k of the prior's term, shape (K,), in the objective's unit; None without
        a prior.
    bow
        How much of the start hand path's departure from its own minimum-jerk chord the
        reference keeps, in [0, 1] (1: the path as it is; the ``min-jerk`` reference's start
        is its chord, which this leaves unchanged).
    timing
        The covered fraction of its own length (J,) at which the reference is at each sample
        (:class:`primopt.reach.pace.Pace`): the reference re-timed along its arc length; None
        keeps its own timing.
    ratio
        The recorded people's path ratio at a distance (:class:`primopt.reach.bow.PathBow`):
        the ``prior`` reference keeps the share of its start path's departure that gives it
        the ratio r(D) of its own straight distance D (:meth:`matched_share`), in place of
        :attr:`bow` (which must then be 1); None keeps :attr:`bow`.
    """

    kind: str
    eps: float
    shape: np.ndarray
    reference: str = "min-jerk"
    prior_scale: np.ndarray | None = None
    bow: float = 1.0
    timing: np.ndarray | None = None
    ratio: PathBow | None = None

    def __post_init__(self) -> None:
        check_terms(self.kind, self.eps, self.reference)
        if not (isinstance(self.bow, int | float) and 0.0 <= self.bow <= 1.0):
            raise InputError("bow", self.bow, "a share in [0, 1]")
        if self.ratio is not None and self.bow != 1.0:
            raise InputError("bow", self.bow, "1 with a path ratio (it replaces the share)")
        shape = np.array(self.shape, dtype=float)
        if shape.ndim != 1 or len(shape) < 2 or not np.all(np.isfinite(shape)):
            raise InputError("shape", np.shape(self.shape), "a finite profile of J >= 2 samples")
        shape.flags.writeable = False
        object.__setattr__(self, "shape", shape)
        if self.prior_scale is not None:
            scale = np.array(self.prior_scale, dtype=float)
            if scale.ndim != 1 or not np.all(np.isfinite(scale) & (scale >= 0)):
                raise InputError("prior_scale", scale.shape, "K finite weights >= 0")
            scale.flags.writeable = False
            object.__setattr__(self, "prior_scale", scale)
        if self.timing is not None:
            timing = check_profile(self.timing).copy()
            if len(timing) != len(shape):
                raise InputError("timing", len(timing), f"{len(shape)} samples, as the profile")
            timing.flags.writeable = False
            object.__setattr__(self, "timing", timing)

    @property
    def loss(self) -> str:
        """The generic solver's name of the sample term: ``norm`` or ``squared``."""
        return LOSS[self.kind]

    # -------------------------------------------------------------------- the terms, once
    def distance(self, sq, e2, sqrt: Callable = np.sqrt):
        """A sample's term d of its squared hand distance ``sq`` (m^2): m or m^2.

        ``e2`` the smoothing eps^2 (m^2) as a number or a CasADi symbol; ``sqrt`` the square
        root of the form (``np.sqrt``, ``ca.sqrt``). Numbers or CasADi expressions alike.
        """
        return sqrt(sq + e2) if self.kind == "paper" else sq

    @staticmethod
    def prior_value(scale, gap, dot: Callable = np.matmul):
        """The prior's term ``sum_k scale_k gap_k^2`` of the gap alpha - m (K,).

        ``dot`` the inner product of the form (``np.matmul``, ``ca.dot``).
        """
        return dot(scale, gap**2)

    def reference_path(self, start: np.ndarray, end: np.ndarray, target: np.ndarray):
        """The reference g (J, 3) m: ``start`` (3,) or (J, 3) m, plus s(tau) (target - end).

        The paper's reference is the minimum-jerk straight path from the start hand H_1
        (``start`` = ``end`` = H_1); the prior's, the prior mean's hand path with its end
        error spread along the same profile (``start`` that path, ``end`` its last point),
        its departure from its chord c_j = h_1 + s(tau_j) (h_J - h_1) scaled by :attr:`bow`:
        c + bow (h - c), or with a :attr:`ratio` by the share that gives the reference the
        ratio r(D) (:meth:`matched_share`). With a :attr:`timing`, that path is re-timed
        along its arc length: sample j is where the path has covered timing_j of its length
        (:meth:`retimed`).
        """
        start = np.asarray(start, dtype=float)
        if start.ndim == 2 and (self.bow != 1.0 or self.ratio is not None):
            chord = start[0] + np.outer(self.shape, start[-1] - start[0])
            share = self.bow
            if self.ratio is not None:
                line = start[0] + np.outer(self.shape, target - start[0])
                share = self.matched_share(line.T, (start - chord).T)
            start = chord + share * (start - chord)
        ref = start + np.outer(self.shape, target - end)
        return ref if self.timing is None else self.retimed(ref.T).T

    def reference_expr(self, start: ca.MX, end: ca.MX, target: ca.MX) -> ca.MX:
        """:meth:`reference_path` as a CasADi expression, (3, J): ``start`` (3, J), ``end`` (3,)."""
        if self.bow != 1.0 or self.ratio is not None:
            profile = ca.DM(self.shape).T
            chord = start[:, 0] + (start[:, -1] - start[:, 0]) @ profile
            share = self.bow
            if self.ratio is not None:
                line = start[:, 0] + (target - start[:, 0]) @ profile
                share = self.matched_share(line, start - chord)
            start = chord + share * (start - chord)
        ref = start + (target - end) @ ca.DM(self.shape).T
        return ref if self.timing is None else self.retimed(ref)

    def matched_share(self, line, departure):
        """The share s of ``departure`` (3, J) m whose path ``line + s departure`` has the ratio.

        ``line`` (3, J) m the minimum-jerk straight path from the start hand to the target (its
        straight distance D), ``departure`` the prior path's departure from its chord (zero at
        both ends): s in [0, :data:`SHARE_MAX`] with path length L(s) = r(D) D (:attr:`ratio`).
        L is convex in s with L(0) = D and L'(0) = 0, so Newton's steps from SHARE_MAX come
        down to the root monotonically (SHARE_MAX when L(SHARE_MAX) < r(D) D). Numbers or a
        CasADi expression (then the share is one).
        """
        numeric = isinstance(line, np.ndarray)
        dl, dd = line[:, 1:] - line[:, :-1], departure[:, 1:] - departure[:, :-1]
        if numeric:
            a, b, c = (np.sum(u * v, axis=0) for u, v in ((dl, dl), (dl, dd), (dd, dd)))
            distance = float(np.linalg.norm(line[:, -1] - line[:, 0]))
            sqrt, total, clip = np.sqrt, np.sum, lambda v: float(np.clip(v, 0.0, SHARE_MAX))
            floor = lambda v: max(v, _TINY)  # noqa: E731
        else:
            a, b, c = (ca.sum1(u * v) for u, v in ((dl, dl), (dl, dd), (dd, dd)))
            distance = ca.norm_2(line[:, -1] - line[:, 0])
            sqrt, total = ca.sqrt, ca.sum2
            clip = lambda v: ca.fmin(ca.fmax(v, 0.0), SHARE_MAX)  # noqa: E731
            floor = lambda v: ca.fmax(v, _TINY)  # noqa: E731
        goal = self.ratio.ratio(distance) * distance
        share = SHARE_MAX
        for _ in range(_SHARE_STEPS):
            root = sqrt(a + 2 * b * share + c * share**2 + _TINY_STEP2)
            length, slope = total(root), total((b + c * share) / root)
            share = clip(share - (length - goal) / floor(slope))
        return share

    def retimed(self, path):
        """A path (3, J) m re-timed to :attr:`timing` along its arc length, (3, J) m.

        Piecewise-linear in the arc length: with c_i the covered fraction at sample i, the
        point at fraction p is g_1 + sum_i clip((p - c_i) / (c_{i+1} - c_i), 0, 1)
        (g_{i+1} - g_i). ``path`` numbers or a CasADi expression (then the result is one).
        """
        steps = path[:, 1:] - path[:, :-1]  # (3, J - 1)
        p = self.timing[:, None]  # (J, 1)
        if isinstance(path, np.ndarray):
            length = np.linalg.norm(steps, axis=0)
            share = length / max(float(np.sum(length)), _TINY)
            ramp = np.clip((p - (np.cumsum(share) - share)) / (share + _TINY), 0.0, 1.0)
            return path[:, :1] + steps @ ramp.T
        length = ca.sqrt(ca.sum1(steps**2))  # (1, J - 1)
        share = length / ca.fmax(ca.sum2(length), _TINY)
        low = ca.repmat(ca.cumsum(share.T).T - share, len(p), 1)
        ramp = (ca.repmat(ca.DM(p), 1, share.shape[1]) - low) / (
            ca.repmat(share, len(p), 1) + _TINY
        )
        return ca.repmat(path[:, 0], 1, len(p)) + steps @ ca.fmin(ca.fmax(ramp, 0.0), 1.0).T

    # -------------------------------------------------------------------- plain evaluation
    def path_cost(self, hand: np.ndarray, ref: np.ndarray) -> float:
        """The hand part of E over all J samples of a hand path (J, 3) m: m or m^2."""
        dist2 = np.sum((hand - ref) ** 2, axis=1)
        return float(np.sum(self.distance(dist2, self.eps**2)))

    def prior_cost(self, alpha: np.ndarray, mean: np.ndarray | None) -> float:
        """The prior's term at weights ``alpha`` (K,) for prior mean ``mean`` (0 without)."""
        if mean is None or self.prior_scale is None:
            return 0.0
        return float(self.prior_value(self.prior_scale, alpha - mean))

    # -------------------------------------------------------------------- Gauss-Newton form
    def quadratic_prior(self, mean: np.ndarray | None) -> QuadraticPrior | None:
        """The prior's term for the generic solver (None without a prior or a mean)."""
        if mean is None or self.prior_scale is None:
            return None
        return QuadraticPrior(mean=mean, scale=self.prior_scale)

    def gn_sample_terms(self, arm: ArmModel, k: int) -> tuple[ca.Function, ca.Function]:
        """The per-sample SX functions of the Gauss-Newton model.

        Inputs: weights x (K,), start s (n,) rad, basis P (n, K), reference g (3,) m, block
        weight w and eps^2 (m^2); r = fk(s + P x) - g (m), Jr = d r / d x (3, K).
        ``terms``: the sample's term w d(|r|^2), gradient W Jr' r (K,) and sqrt(W) Jr' (K, 3),
        W the block's Gauss-Newton weight (2 w for ``squared``, w / e for ``paper``,
        e = sqrt(|r|^2 + eps^2): the reweighting of a sum of distances), and for ``paper``
        the radial row sqrt(w / e^3) Jr' r (K,) (:attr:`primopt.solvers.Model.full_hess`);
        ``residual``: r and Jr.
        """
        n = arm.n
        x, s, basis = ca.SX.sym("x", k), ca.SX.sym("s", n), ca.SX.sym("P", n, k)
        g, w, e2 = ca.SX.sym("g", 3), ca.SX.sym("w"), ca.SX.sym("e2")
        qs = ca.SX.sym("q", n)
        tip = arm.fk(qs)
        hand, jq = ca.Function("fkj", [qs], [tip, ca.jacobian(tip, qs)])(s + basis @ x)
        r = hand - g
        jr = jq @ basis
        sq, gr = ca.dot(r, r), jr.T @ r
        outputs = []
        if self.kind == "paper":
            e = self.distance(sq, e2, ca.sqrt)
            f, weight = w * e, w / e
            outputs = [ca.sqrt(weight) / e * gr]
        else:
            f, weight = w * self.distance(sq, e2), 2.0 * w
        root = ca.sqrt(weight)
        terms = ca.Function(
            "terms", [x, s, basis, g, w, e2], [f, weight * gr, root * jr.T, *outputs]
        )
        residual = ca.Function("residual", [x, s, basis, g], [r, jr])
        return terms, residual

    def gn_prior(self, scale: ca.MX, gap: ca.MX) -> tuple[ca.MX, ca.MX]:
        """The prior's term and its gradient (K,) for a symbolic ``scale`` and gap x - m."""
        return self.prior_value(scale, gap, ca.dot), 2.0 * scale * gap

    @staticmethod
    def prior_hessian(scale: np.ndarray) -> np.ndarray:
        """The prior's Hessian diag(2 scale) (K, K)."""
        return np.diag(2.0 * scale)

    # -------------------------------------------------------------------- Ipopt NLP form
    def nlp_terms(
        self,
        arm: ArmModel,
        q: ca.MX,
        ref: ca.MX,
        phi: np.ndarray,
        lam_f: ca.MX,
        gap: ca.MX | None = None,
    ) -> tuple[ca.MX, ca.MX]:
        """E over all J samples and lam_f times its Hessian (K, K) wrt alpha (upper triangle).

        ``q`` (n, J) rad, ``ref`` (3, J) m, ``phi`` (K, n, J) the primitives
        (d q_j / d alpha = phi[:, :, j].T), ``gap`` alpha - m (K,) with a prior. q is linear
        in alpha, so sample j's Hessian is ``Phi_j' H_j Phi_j`` with H_j its term's (n, n)
        Hessian wrt q_j: n directions per sample instead of K through the whole movement.
        """
        k, n, j = phi.shape
        qs, rs = ca.SX.sym("q", n), ca.SX.sym("r", 3)
        ws, phis = ca.SX.sym("w"), ca.SX.sym("phi", n, k)
        term = self.distance(ca.sumsqr(arm.fk(qs) - rs), self.eps**2, ca.sqrt)
        sample = ca.Function("reach_sample", [qs, rs], [term])
        hess_q = ca.hessian(ws * term, qs)[0]
        # the upper triangle only (Ipopt reads no other): the projection is most of the work
        projected = ca.Function(
            "reach_sample_hess", [qs, rs, ws, phis], [ca.triu(phis.T @ hess_q @ phis)]
        )
        phi_all = ca.DM(np.concatenate([phi[:, :, i].T for i in range(j)], axis=1))  # (n, K*J)
        hess = projected.map("reach_hess", "serial", j, [2], [0])(q, ref, lam_f, phi_all)
        cost = ca.sum2(sample.map(j)(q, ref))
        if self.prior_scale is not None and gap is not None:
            cost += self.prior_value(ca.DM(self.prior_scale), gap, ca.dot)
            hess += lam_f * ca.diag(ca.DM(self.prior_hessian(self.prior_scale).diagonal()))
        return cost, hess
