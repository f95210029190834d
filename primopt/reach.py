"""Reach queries: new movements as weighted sums of primitives (the paper's section IV).

For a start posture q1 and a hand target H_f, find the weights alpha (K) of the movement
``q_hj = q_h1 + sum_k alpha_k phi^k_hj`` whose hand path f(q_j) follows the minimum-jerk
straight path g(tau_j) from H_1 = f(q_1) to H_f, under the joint limits at every sample:

    minimize  E = sum_j sqrt(|f(q_j) - g(tau_j)|^2 + eps^2)   (the paper's Eq. 5, smoothed)
          or  E = sum_j |f(q_j) - g(tau_j)|^2                  (the squared form)
    s.t.      lower <= q_j <= upper (6(J-1) rows, linear in alpha)
              f(q_J) = H_f                                     (optional, ``exact_target``)

Two solvers, from the weights of the nearest database task:

``gn`` (default)
    A constrained Gauss-Newton (SQP) loop. Each iteration linearises the residuals
    r_j = f(q_j) - g_j and the terminal constraint and solves the convex QP
    ``min 1/2 d'(J'WJ + mu I)d + (J'Wr)'d  s.t.  C d = -c,  A(alpha + d) in [lower, upper]``,
    W = 2 I for the squared objective and the iteratively reweighted least-squares weights
    ``1/sqrt(|r_j|^2 + eps^2)`` (the Gauss-Newton of the sum of norms) for the paper's. The
    step is accepted on the ratio of actual to predicted decrease of the merit
    ``E + rho |c|`` (with a second-order correction of c against the Maratos effect), and
    ``mu`` (Levenberg damping, Nielsen's update) adapts to it. The limits are linear in alpha,
    so every iterate stays inside them. The QP is solved by a working-set KKT solve warm-
    started from the previous iteration's active limit rows, accepted only when its KKT
    conditions hold (every row feasible, every multiplier of the right sign); otherwise by
    DAQP (CasADi's bundled dual active-set solver). Once the objective is stationary the
    remaining terminal error is removed by Newton steps on c alone. When the terminal
    linearisation cannot be met inside the limits, a restoration phase minimises |c|^2 inside
    the limits: if it cannot reach the target the result (the closest found) is
    ``infeasible``. The hand and its Jacobian at the J samples come from CasADi-generated C
    compiled once and called through ctypes (see :class:`_Points`).

    The objective is flat along the arm's self-motions (J'WJ has eigenvalues from ~1e-8 to
    ~0.5), so both solvers need many iterations to converge tightly; ``gn_tol`` sets where
    GN stops. The objective is not convex: from the same warm start GN and Ipopt usually end
    at the same optimum but sometimes at different ones (either may be the better).
``ipopt``
    The same NLP with an exact Hessian (the reference: slower, 100-400 iterations).
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from primopt import codegen
from primopt.arm import ArmModel, layouts_agree
from primopt.errors import DatabaseError, InputError
from primopt.metrics import min_jerk_profile
from primopt.movement import CONVERGED_STATUSES, as_vector
from primopt.primitives import Primitives
from primopt.prior import DEFAULT_SCALES, WeightPrior

OBJECTIVES = ("paper", "squared")
SOLVERS = ("gn", "ipopt")
PRIORS = ("none", "task")
REFERENCES = ("min-jerk", "prior")
#: Default prior weights per objective (m for ``paper``, m^2 for ``squared``), measured on
#: 30 held-out paper-protocol tasks against their energy-optimal movements (docs/benchmarks.md):
#: joint RMSE median 0.038 / 0.037 rad (0.27 / 0.23 without the prior).
PRIOR_WEIGHTS = {"paper": 1e-2, "squared": 1e-4}

#: gcc flags of the compiled reach kinematics.
_CFLAGS = ("-O2",)

#: Joint limits are imposed this far inside (rad), so that a converged result never has a
#: negative margin after a solver's constraint tolerance.
_INSIDE = 1e-7


@dataclass(frozen=True)
class ReachSettings:
    """Settings of a reach query.

    Parameters
    ----------
    k
        Number of primitives K.
    objective
        ``paper`` (sum of distances, smoothed by ``eps``) or ``squared``.
    exact_target
        Impose f(q_J) = H_f as a hard constraint.
    eps
        Smoothing of the paper's distances, m.
    final_tol_m
        Largest final hand error (m) of a result with status ``ok`` when ``exact_target``.
    max_iter
        Iteration limit of the solver.
    solver
        ``gn`` (constrained Gauss-Newton, the default: 10-100x faster) or ``ipopt`` (the
        exact-Hessian reference).
    prior
        ``task`` (the default): add the learned prior of the weights given the task
        (:mod:`primopt.prior`), ``prior_weight * sum_k (alpha_k - m_k)^2 / v_k``, which pins
        the arm's self-motions near the energy-optimal source movements; the warm start is
        then the prior mean m. ``none``: the paper's objective alone, unchanged.
    prior_weight
        w, in the objective's units (m for ``paper``, m^2 for ``squared``); ``None`` for
        the objective's default (:data:`PRIOR_WEIGHTS`).
    reference
        The hand path g the objective measures distances to: ``min-jerk`` (the paper's: the
        minimum-jerk straight path from H_1 to H_f) or ``prior`` (the hand path of the prior
        mean's movement, its end error spread along the minimum-jerk profile,
        ``g_j = f(q_j(m)) + s(tau_j) (H_f - f(q_J(m)))``: the bowed path and timing of the
        energy-optimal source movements; needs ``prior="task"``).
    prior_scales
        The prior's kernel length scales and noise ratio (l_q rad, l_x m, s); ``None`` for
        :data:`primopt.prior.DEFAULT_SCALES` (chosen on the paper database). Recorded human
        data are noisier: :data:`primopt.prior.RECORDED_SCALES` (docs/reach.md).
    gn_tol
        ``gn``: stationarity tolerance, the objective decrease predicted by the next step
        relative to the objective. The problem has flat valleys (the arm is redundant for the
        hand path): 1e-6 matches Ipopt's cost to ~1e-6 relative (median), 1e-4 to ~1e-4 in
        about 2/3 of the iterations.
    """

    k: int = 20
    objective: str = "paper"
    exact_target: bool = True
    eps: float = 1e-4
    final_tol_m: float = 1e-4
    max_iter: int = 500
    solver: str = "gn"
    gn_tol: float = 1e-6
    prior: str = "task"
    prior_weight: float | None = None
    reference: str = "min-jerk"
    prior_scales: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.k, int) and self.k >= 1):
            raise InputError("k", self.k, "a positive number of primitives")
        if self.objective not in OBJECTIVES:
            raise InputError("objective", self.objective, f"one of {', '.join(OBJECTIVES)}")
        if not (np.isfinite(self.eps) and self.eps > 0):
            raise InputError("eps", self.eps, "a positive smoothing distance in m")
        if self.solver not in SOLVERS:
            raise InputError("solver", self.solver, f"one of {', '.join(SOLVERS)}")
        if not (np.isfinite(self.gn_tol) and 0 < self.gn_tol < 1):
            raise InputError("gn_tol", self.gn_tol, "a relative tolerance in (0, 1)")
        if self.prior not in PRIORS:
            raise InputError("prior", self.prior, f"one of {', '.join(PRIORS)}")
        if self.reference not in REFERENCES:
            raise InputError("reference", self.reference, f"one of {', '.join(REFERENCES)}")
        if self.reference == "prior" and self.prior != "task":
            raise InputError("reference", self.reference, "min-jerk without a prior")
        if self.prior_weight is None:
            object.__setattr__(self, "prior_weight", PRIOR_WEIGHTS[self.objective])
        elif not (np.isfinite(self.prior_weight) and self.prior_weight > 0):
            raise InputError("prior_weight", self.prior_weight, "a positive weight")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise InputError("max_iter", self.max_iter, "a positive iteration limit")
        if self.prior_scales is not None:
            scales = tuple(self.prior_scales)
            if len(scales) != 3 or not all(
                isinstance(v, int | float) and np.isfinite(v) and v > 0 for v in scales
            ):
                raise InputError(
                    "prior_scales", self.prior_scales, "three positive numbers (l_q rad, l_x m, s)"
                )
            object.__setattr__(self, "prior_scales", tuple(float(v) for v in scales))


@dataclass
class ReachResult:
    """The movement found for one query (JSON-ready through :meth:`to_dict`).

    ``status`` is ``ok``, ``infeasible`` (target outside the reachable set under the limits:
    the closest result found is returned) or ``failed`` (the solver stopped otherwise).
    ``q`` (J, n) rad, ``hand`` (J, 3) m, ``reference`` (J, 3) m the minimum-jerk path; ``cost``
    the objective E of the result (m for ``paper``, m^2 for ``squared``), ``prior_cost``
    the prior's term (0 without a prior): the solver minimises their sum.
    """

    status: str
    k: int
    final_error_m: float
    max_path_error_m: float
    solve_ms: float
    iterations: int
    alpha: np.ndarray
    q: np.ndarray
    hand: np.ndarray
    reference: np.ndarray
    joint_limit_margin_rad: float
    solver_status: str
    cost: float = float("nan")
    prior_cost: float = 0.0

    def to_dict(self) -> dict[str, object]:
        """Plain-data form (the CLI's JSON keys)."""
        return {
            "status": self.status,
            "k": self.k,
            "final_error_m": self.final_error_m,
            "max_path_error_m": self.max_path_error_m,
            "solve_ms": self.solve_ms,
            "iterations": self.iterations,
            "alpha": self.alpha.tolist(),
            "q": self.q.tolist(),
            "hand": self.hand.tolist(),
            "reference": self.reference.tolist(),
            "joint_limit_margin_rad": self.joint_limit_margin_rad,
            "solver_status": self.solver_status,
            "cost": self.cost,
            "prior_cost": self.prior_cost,
        }


class Reacher:
    """Builds the reach problem once for an arm, a primitives set and settings; answers queries.

    Parameters
    ----------
    arm
        The arm model; its joint layout must be the primitives' (names or roles, order and
        count, :func:`primopt.arm.layouts_agree`); another URDF of that layout (another
        person's arm, another robot) is accepted.
    primitives
        Whole-trajectory primitives (not ``per_joint``).
    settings
        K, objective, terminal constraint, solver.
    """

    def __init__(
        self, arm: ArmModel, primitives: Primitives, settings: ReachSettings | None = None
    ) -> None:
        settings = settings or ReachSettings()
        if primitives.per_joint:
            raise InputError("primitives", "per_joint", "whole-trajectory primitives")
        _check_layout(arm, primitives)
        if settings.k > primitives.k_max:
            raise InputError("k", settings.k, f"a number of primitives in [1, {primitives.k_max}]")
        if primitives.phi.shape[1] != arm.n:
            raise InputError("primitives", primitives.phi.shape[1], f"{arm.n} joints")
        self.arm, self.primitives, self.settings = arm, primitives, settings
        self.prior = None
        if settings.prior == "task":
            scales = settings.prior_scales or DEFAULT_SCALES
            self.prior = WeightPrior.fit(primitives, settings.k, scales)
        #: w / v_k (K,) of the prior's term ``sum_k w (alpha_k - m_k)^2 / v_k``; None without
        self.prior_scale = (
            None if self.prior is None else settings.prior_weight / self.prior.variance
        )
        self._build()

    # ------------------------------------------------------------------------------ building
    def _build(self) -> None:
        arm, p, s = self.arm, self.primitives, self.settings
        k, n, j = s.k, arm.n, p.samples
        alpha = ca.SX.sym("alpha", k)
        par = ca.SX.sym("p", n + 3)
        q1, target = par[:n], par[n:]
        # the first sample of every primitive (and of the mean) is a displacement from q1,
        # zero up to the PCA's round-off (~1e-14 rad): made exactly zero, so that a start on
        # a joint limit is not a violation of it
        phi, mean = p.phi[:k].copy(), p.mean.copy()
        if np.max(np.abs(phi[:, :, 0]), initial=0.0) < 1e-9 and np.max(np.abs(mean[:, 0])) < 1e-9:
            phi[:, :, 0], mean[:, 0] = 0.0, 0.0
        self._phi_k, self._mean_k = phi, mean
        basis = ca.DM(phi.reshape(k, n * j).T)  # (n*J, K), joint-major
        flat = ca.DM(mean.reshape(-1)) + basis @ alpha
        q = ca.repmat(q1, 1, j) + ca.reshape(flat, j, n).T  # (n, J)
        hand = arm.fk.map(j)(q)  # (3, J)
        tau = np.linspace(0.0, 1.0, j)
        self._shape = min_jerk_profile(tau)
        shape = ca.DM(self._shape).T  # (1, J)
        if self.prior is not None:  # the prior mean joins the parameters
            m = ca.SX.sym("m", k)
            par = ca.vertcat(par, m)
        if s.reference == "prior":
            q_m = ca.repmat(q1, 1, j) + ca.reshape(ca.DM(mean.reshape(-1)) + basis @ m, j, n).T
            h_m = arm.fk.map(j)(q_m)
            ref = h_m + (target - h_m[:, -1]) @ shape
        else:
            h1 = arm.fk(q1)
            ref = ca.repmat(h1, 1, j) + (target - h1) @ shape
        self._trajectory = ca.Function("trajectory", [alpha, par], [q.T, hand.T, ref.T])
        # joint limits at samples 2..J: row (j - 1) * n + h is joint h at sample j, linear in
        # alpha; the bounds of a query subtract q1 (the first sample is q1 itself)
        self._rows = np.ascontiguousarray(phi[:, :, 1:].transpose(2, 1, 0).reshape(-1, k))
        mean_rows = mean[:, 1:].T.reshape(-1)
        self._row_lower = np.tile(arm.lower + _INSIDE, j - 1) - mean_rows
        self._row_upper = np.tile(arm.upper - _INSIDE, j - 1) - mean_rows
        if s.solver == "ipopt":
            sq = ca.sum1((hand - ref) ** 2)
            cost = ca.sum2(ca.sqrt(sq + s.eps**2)) if s.objective == "paper" else ca.sum2(sq)
            if self.prior is not None:
                cost += ca.dot(ca.DM(self.prior_scale), (alpha - m) ** 2)
            self._build_ipopt(alpha, par, q, hand, target, cost)
        else:
            self._build_gn()

    def _build_ipopt(self, alpha, par, q, hand, target, cost) -> None:
        s, j = self.settings, self.primitives.samples
        g = [ca.reshape(q[:, 1:], -1, 1)]
        if s.exact_target:
            g.append(hand[:, -1] - target)
        nlp = {"x": alpha, "p": par, "f": cost, "g": ca.vertcat(*g)}
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": s.max_iter,
            "ipopt.tol": 1e-10,
        }
        self.solver = ca.nlpsol("reach", "ipopt", nlp, opts)
        lower = np.repeat(self.arm.lower[:, None] + _INSIDE, j - 1, axis=1).T.reshape(-1)
        upper = np.repeat(self.arm.upper[:, None] - _INSIDE, j - 1, axis=1).T.reshape(-1)
        extra = np.zeros(3 if s.exact_target else 0)
        self.lbg = np.concatenate([lower, extra])
        self.ubg = np.concatenate([upper, extra])

    def _build_gn(self) -> None:
        """The Gauss-Newton data: per-sample kinematics, the basis, the QP solver."""
        arm, p, s = self.arm, self.primitives, self.settings
        k, n, j = s.k, arm.n, p.samples
        self._points = _Points(arm, j)
        phi, mean = self._phi_k, self._mean_k
        self._basis = np.ascontiguousarray(phi.reshape(k, n * j))  # alpha @ -> (n*J)
        self._phi = np.ascontiguousarray(phi.transpose(2, 1, 0))  # (J, n, K)
        self._mean = np.ascontiguousarray(mean.T)  # (J, n)
        self._mask = np.ones(j)
        if s.exact_target:
            self._mask[-1] = 0.0  # the last residual is the constraint, not part of the model
        m = self._rows.shape[0]
        self._qp = ca.conic(
            "reach_qp",
            "daqp",
            {"h": ca.Sparsity.dense(k, k), "a": ca.Sparsity.dense(m + 3, k)},
            {"error_on_fail": False},
        )

    # ------------------------------------------------------------------------------ queries
    def warm_start(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Weights (K,) to start from: the prior mean, or the nearest source movement's.

        Without a prior, the weights of the source movement whose task is nearest to (q0,
        target). Distance: joint-space distance of the start postures (rad) plus 10 x the distance
        of the targets (m), so that 1 cm of target counts like 0.1 rad of posture.
        """
        if self.prior is not None:
            return self.prior.mean(q0, target)
        return self._nearest(q0, target)

    def _nearest(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Weights (K,) of the source movement whose task is nearest (see warm_start)."""
        p = self.primitives
        d = np.linalg.norm(p.task_q0 - q0, axis=1) + 10.0 * np.linalg.norm(
            p.task_target - target, axis=1
        )
        if not np.any(np.isfinite(d)):
            return np.zeros(self.settings.k)
        return np.array(p.coefficients[int(np.nanargmin(d)), : self.settings.k])

    def postures(self, q0: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """The joint path (J, n) rad of weights ``alpha`` (K,) from ``q0`` (n,) rad."""
        k, n = self.settings.k, self.arm.n
        return q0 + self._mean_k.T + (alpha @ self._phi_k.reshape(k, -1)).reshape(n, -1).T

    def solve(self, q0: object, target: object, warm: np.ndarray | None = None) -> ReachResult:
        """Answer one query: start posture ``q0`` (n,) rad, hand target ``target`` (3,) m.

        From ``warm`` if given, else from :meth:`warm_start`. With a prior, a result that is
        not ``ok`` from the prior mean is solved again from the nearest source task's
        weights, and the better of the two kept (``ok``, else the smaller final error): the
        restoration of a target far from the prior's movement can end in a local minimum of
        the terminal error (measured on 1 of 100 Table I queries at K = 10, then declared out
        of reach at 12 cm while it is reachable). ``solve_ms`` and ``iterations`` count both.
        """
        q0 = self.arm.check_posture("q0", q0)
        target = as_vector("target", target, 3)
        if warm is not None:
            warm = as_vector("warm", warm, self.settings.k)
        start = time.perf_counter()  # from the prior mean or the nearest task on
        m = None if self.prior is None else self.prior.mean(q0, target)
        par = np.concatenate([q0, target] if m is None else [q0, target, m])
        x0 = warm if warm is not None else (self._nearest(q0, target) if m is None else m)
        result = self._attempt(q0, target, par, m, x0)
        if warm is None and m is not None and result.status != "ok":
            again = self._attempt(q0, target, par, m, self._nearest(q0, target))
            iterations = result.iterations + again.iterations
            if again.status == "ok" or again.final_error_m < result.final_error_m:
                result = again
            result.iterations = iterations
        result.solve_ms = 1e3 * (time.perf_counter() - start)
        return result

    def _attempt(
        self, q0: np.ndarray, target: np.ndarray, par: np.ndarray, m: np.ndarray | None, x0
    ) -> ReachResult:
        """One solve from weights ``x0`` (``solve_ms`` left for the caller)."""
        if self.settings.solver == "ipopt":
            sol = self.solver(x0=x0, p=par, lbg=self.lbg, ubg=self.ubg)
            stats = self.solver.stats()
            alpha = np.array(sol["x"]).ravel()
            solver_status = str(stats["return_status"])
            iterations = int(stats["iter_count"])
            converged = solver_status in CONVERGED_STATUSES
            unreachable = solver_status in ("Infeasible_Problem_Detected", "Restoration_Failed")
            q, hand, ref = (np.array(a) for a in self._trajectory(alpha, par))
        else:
            gn = _GaussNewton(self, q0, par, m)
            alpha, solver_status, iterations = gn.run(x0)
            converged = solver_status in ("converged", "converged_elastic")
            unreachable = solver_status in ("converged_elastic", "limits_infeasible")
            q = gn._postures(alpha)  # the same numbers without the SX virtual machine
            hand, ref = self._points.tip(q), gn.ref
        final = float(np.linalg.norm(hand[-1] - target))
        margin = float(np.min(np.minimum(q - self.arm.lower, self.arm.upper - q)))
        return ReachResult(
            status=self._status(converged, unreachable, final, margin),
            k=self.settings.k,
            final_error_m=final,
            max_path_error_m=float(np.max(np.linalg.norm(hand - ref, axis=1))),
            solve_ms=float("nan"),
            iterations=iterations,
            alpha=alpha,
            q=q,
            hand=hand,
            reference=ref,
            joint_limit_margin_rad=margin,
            solver_status=solver_status,
            cost=self.path_cost(hand, ref),
            prior_cost=self.prior_term(alpha, m),
        )

    def path_cost(self, hand: np.ndarray, ref: np.ndarray) -> float:
        """The objective E over all J samples of a hand path (J, 3) m: m or m^2."""
        dist2 = np.sum((hand - ref) ** 2, axis=1)
        if self.settings.objective == "paper":
            return float(np.sum(np.sqrt(dist2 + self.settings.eps**2)))
        return float(np.sum(dist2))

    def prior_term(self, alpha: np.ndarray, m: np.ndarray | None) -> float:
        """The prior's term ``sum_k w (alpha_k - m_k)^2 / v_k`` at weights ``alpha`` (0 if none)."""
        return 0.0 if m is None else float(self.prior_scale @ (alpha - m) ** 2)

    def _status(self, converged: bool, unreachable: bool, final: float, margin: float) -> str:
        exact = self.settings.exact_target
        if converged and margin >= 0 and (not exact or final <= self.settings.final_tol_m):
            return "ok"
        if unreachable or (converged and margin >= 0):
            return "infeasible"
        return "failed"


def _check_layout(arm: ArmModel, primitives: Primitives) -> None:
    """Refuse primitives whose joint layout is not the arm's (:func:`layouts_agree`).

    The layout, not the URDF's hash, decides: primitives of one person drive another's arm
    model, those of several people (mixed models) too, and a robot's those of another robot
    with the same joints. Files that record no layout fall back on the model hash.
    """
    layout = primitives.joints
    if layout is None:
        if primitives.model_sha256 != arm.urdf_sha256:
            raise DatabaseError(
                "the primitives record no joint layout (or their sources disagree on it) and "
                f"were extracted for model sha256 {primitives.model_sha256}; the arm model "
                f"{arm.name} has sha256 {arm.urdf_sha256} and joints {arm.joint_names}"
            )
    elif not layouts_agree(layout, arm.joint_names):
        raise DatabaseError(
            f"the primitives are for joints {layout}; the arm model {arm.name} has "
            f"{arm.joint_names} (the layouts must agree in names or roles, order and count)"
        )


class _Points:
    """Hand position and its Jacobian wrt q at the J samples of a movement.

    A CasADi SX function of one posture (fk and d fk/dq: 3 + 3n numbers),
    mapped over the J samples. When a C compiler is there, its CasADi-generated C code is
    compiled once (in the private cache of :mod:`primopt.codegen`, keyed by the source's hash)
    and called through ctypes on numpy buffers, which avoids the ~40 ns per number of CasADi's
    Python conversion (about 15 us for all J samples instead of ~0.5 ms); otherwise (with a
    warning, once) the CasADi function is called.
    """

    def __init__(self, arm: ArmModel, samples: int) -> None:
        n = arm.n
        q = ca.SX.sym("q", n)
        tip = arm.fk(q)
        full = ca.densify(ca.vertcat(tip, ca.vec(ca.jacobian(tip, q))))
        self.samples, self.n = samples, n
        self.functions = [
            ca.Function(name, [q], [out]).map(f"primopt_reach_{name}", "serial", samples, [], [])
            for name, out in (("full", full), ("tip", ca.densify(tip)))
        ]
        self.width = [int(f.size1_out(0)) for f in self.functions]
        self._input = np.zeros((samples, n))
        self._outputs = [np.zeros((samples, w)) for w in self.width]
        self._calls = None
        try:
            self._calls = self._compile()
            probe = np.linspace(-0.5, 0.5, samples * n).reshape(samples, n)
            for i, f in enumerate(self.functions):  # the compiled code must agree with CasADi
                if not np.allclose(self._call(i, probe), f(probe.T).full().T):
                    raise RuntimeError("they disagree with CasADi")
        except (OSError, AttributeError, RuntimeError) as exc:
            self._calls = None
            codegen.warn_once(f"cannot use the compiled reach kinematics ({exc}); uncompiled")

    def _compile(self) -> list | None:
        """The ctypes calls of the compiled functions (None when they cannot be compiled)."""
        import ctypes

        options = {"casadi_int": "long long int"}
        gen = ca.CodeGenerator("primopt_reach.c", {"with_header": False, **options})
        for f in self.functions:
            gen.add(f)
        key = hashlib.sha256((gen.dump() + " ".join(_CFLAGS)).encode()).hexdigest()[:24]
        lib = codegen.library(
            f"reach_points_{key}",
            self.functions,
            what="the reach kinematics",
            cflags=_CFLAGS,
            options=options,
            one_file=True,
        )
        if lib is None:
            return None
        dll = ctypes.CDLL(lib)
        calls = []
        for f, out in zip(self.functions, self._outputs, strict=True):
            fn = getattr(dll, f.name())
            fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
            fn.restype = ctypes.c_int
            arg = (ctypes.c_void_p * max(int(f.sz_arg()), 1))()
            res = (ctypes.c_void_p * max(int(f.sz_res()), 1))()
            iw = np.zeros(max(int(f.sz_iw()), 1), dtype=np.int64)
            w = np.zeros(max(int(f.sz_w()), 1))
            arg[0], res[0] = self._input.ctypes.data, out.ctypes.data
            calls.append(
                (fn, ctypes.cast(arg, ctypes.c_void_p), ctypes.cast(res, ctypes.c_void_p), iw, w)
            )
        return calls

    def _call(self, i: int, q: np.ndarray) -> np.ndarray:
        if self._calls is None:
            return self.functions[i](q.T).full().T
        fn, arg, res, iw, w = self._calls[i]
        self._input[...] = q
        if fn(arg, res, iw.ctypes.data, w.ctypes.data, 0) != 0:
            raise RuntimeError("compiled kinematics failed")
        return self._outputs[i].copy()

    def full(self, q: np.ndarray) -> np.ndarray:
        """(J, 3 + 3n): hand, vec(d hand/dq) (column-major)."""
        return self._call(0, q)

    def tip(self, q: np.ndarray) -> np.ndarray:
        """(J, 3): hand positions."""
        return self._call(1, q)


class _GaussNewton:
    """One GN/SQP solve of a reach query (see the module docstring)."""

    #: Terminal residual (m) below which the terminal constraint counts as met.
    C_TOL = 1e-9
    #: Iterations in a row within 100 x gn_tol that count as converged.
    ACCEPTABLE_ITER = 15
    #: Terminal residual (m) below which a stationary iterate is polished onto c = 0.
    POLISH_FROM = 1e-4
    #: Feasibility tolerance of a QP solution on the limit rows (rad).
    ROW_TOL = 1e-10

    def __init__(
        self, reacher: Reacher, q0: np.ndarray, par: np.ndarray, prior_mean: np.ndarray | None
    ) -> None:
        self.r = reacher
        s = reacher.settings
        self.exact, self.k, self.eps = s.exact_target, s.k, s.eps
        self.paper = s.objective == "paper"
        self.rows = reacher._rows
        n = reacher.arm.n
        shift = np.tile(q0, len(self.rows) // n)
        self.lower = reacher._row_lower - shift
        self.upper = reacher._row_upper - shift
        self.active = np.zeros(0, dtype=int)  # working set of limit rows
        self.side = np.zeros(0)  # +1 upper, -1 lower
        self.start = reacher._mean + q0  # (J, n)
        target = par[n : n + 3]
        if s.reference == "prior":
            h_m = reacher._points.tip(self._postures(prior_mean))
            self.ref = h_m + np.outer(reacher._shape, target - h_m[-1])  # (J, 3)
        else:
            h1 = reacher.arm.hand(q0)
            self.ref = h1 + np.outer(reacher._shape, target - h1)
        self.mask = reacher._mask
        self.eye = np.eye(self.k)
        # the prior w sum_k (x_k - m_k)^2 / v_k: its curvature 2 w / v_k on the diagonal
        self.prior_mean = prior_mean
        if prior_mean is not None:
            self.prior_scale = reacher.prior_scale
            self.prior_hess = np.diag(2.0 * self.prior_scale)

    # ------------------------------------------------------------------------ the model
    def _postures(self, x: np.ndarray) -> np.ndarray:
        r = self.r
        return self.start + (x @ r._basis).reshape(r.arm.n, -1).T

    def _terms(self, res: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        sq = np.einsum("ja,ja->j", res, res)
        if self.paper:
            e = np.sqrt(sq + self.eps**2)
            return float(self.mask @ e), self.mask / e, e
        return float(self.mask @ sq), 2.0 * self.mask, sq

    def _prior(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """The prior's term of the objective and its gradient at x (0 without a prior)."""
        if self.prior_mean is None:
            return 0.0, 0.0
        gap = x - self.prior_mean
        return float(self.prior_scale @ gap**2), 2.0 * self.prior_scale * gap

    def merit(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Objective (without the constrained last sample) and terminal residual at x."""
        res = self.r._points.tip(self._postures(x)) - self.ref
        return self._terms(res)[0] + self._prior(x)[0], res[-1]

    def model(self, x: np.ndarray):
        """Objective, terminal residual, Gauss-Newton Hessian, gradient, terminal Jacobian."""
        n, phi = self.r.arm.n, self.r._phi
        jn = len(phi)
        out = self.r._points.full(self._postures(x))
        res = out[:, :3] - self.ref
        jac = out[:, 3 : 3 + 3 * n].reshape(jn, n, 3).transpose(0, 2, 1)  # (J, 3, n)
        jr = jac @ phi  # (J, 3, K): d r_j / d alpha
        cost, w, _ = self._terms(res)
        weighted = (jr * w[:, None, None]).reshape(-1, self.k)
        hess = jr.reshape(-1, self.k).T @ weighted
        grad = weighted.T @ res.reshape(-1)
        if self.prior_mean is not None:
            prior, prior_grad = self._prior(x)
            cost, grad, hess = cost + prior, grad + prior_grad, hess + self.prior_hess
        return cost, res[-1].copy(), hess, grad, jr[-1].copy()

    # ------------------------------------------------------------------------ the loop
    def run(self, x: np.ndarray) -> tuple[np.ndarray, str, int]:
        x = np.array(x, dtype=float)
        ax = self.rows @ x
        if np.any(ax < self.lower - self.ROW_TOL) or np.any(ax > self.upper + self.ROW_TOL):
            slack = (self.lower - ax, self.upper - ax)
            d = self._daqp(np.eye(self.k), np.zeros(self.k), slack, None, None)
            if d is None:
                return x, "limits_infeasible", 0
            x = x + d[0]
        cost, c, hess, grad, cjac = self.model(x)
        rho, mu, nu, status, it, restorations, calm = 0.0, 1e-8, 2.0, "max_iter", 0, 0, 0
        max_iter = self.r.settings.max_iter
        tol = self.r.settings.gn_tol
        while it < max_iter:
            it += 1
            top = max(float(np.max(np.diag(hess))), 1e-300)
            qp_hess = hess + (mu + 1e-12) * top * self.eye
            step = self._step(qp_hess, grad, cjac, c, x) if mu <= 1e6 else None
            if step is None:
                # the terminal linearisation cannot be met inside the limits, or only by steps
                # the merit rejects however damped: restoration towards the target
                restorations += 1
                if restorations > 3 or not self.exact:
                    status = "step_rejected"
                    break
                x, reached, used = self._restore(x, max_iter - it)
                it += used
                if not reached:
                    status = "converged_elastic" if it < max_iter else "max_iter"
                    break
                cost, c, hess, grad, cjac = self.model(x)
                mu, nu = 1e-8, 2.0
                continue
            d, lam = step
            if not self.exact:
                cnorm = cnew = 0.0
            else:
                cnorm = float(np.linalg.norm(c))
                cnew = float(np.linalg.norm(c + cjac @ d))
                rho = max(rho, 1.5 * float(np.linalg.norm(lam)) + 1e-8)
            model_gain = -(grad @ d + 0.5 * d @ qp_hess @ d)
            if model_gain < 0 and cnorm > cnew:  # the penalty must pay for the objective
                rho = max(rho, -2.0 * model_gain / (cnorm - cnew))
            phi = cost + rho * cnorm
            pred = model_gain + rho * (cnorm - cnew)
            # acceptable (as Ipopt's acceptable level): ACCEPTABLE_ITER iterations in a row
            # within 100 x gn_tol, the slow slide along a flat valley
            loose = abs(model_gain) <= 100.0 * tol * max(cost, 1e-12)
            calm = calm + 1 if loose and cnorm <= self.POLISH_FROM else 0
            if abs(model_gain) <= tol * max(cost, 1e-12) or calm >= self.ACCEPTABLE_ITER:
                if cnorm <= self.C_TOL:
                    status = "converged"
                    break
                polished = self._polish(x, qp_hess, cjac, c) if cnorm <= self.POLISH_FROM else None
                if polished is not None:
                    x, status = polished, "converged"
                    break
            if pred <= 1e-300:  # no descent left (round-off)
                status = "converged" if cnorm <= self.C_TOL else "stalled"
                break
            ct, cc = self.merit(x + d)
            actual = phi - ct - rho * float(np.linalg.norm(cc))
            if actual < 1e-4 * pred and self.exact:
                corrected = self._second_order(qp_hess, cjac, cc, x, d)
                if corrected is not None:
                    ct, cc = self.merit(x + corrected)
                    soc = phi - ct - rho * float(np.linalg.norm(cc))
                    if soc >= 1e-4 * pred:
                        d, actual = corrected, soc
            ratio = actual / pred
            if ratio < 1e-4:  # rejected: damp more (Levenberg-Marquardt, Nielsen's rule)
                mu = max(mu * nu, 1e-12)
                nu *= 2.0
                continue
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
            nu = 2.0
            x = x + d
            cost, c, hess, grad, cjac = self.model(x)
        return x, status, it

    def _restore(self, x, budget: int) -> tuple[np.ndarray, bool, int]:
        """Minimise |c|^2 inside the limits (Levenberg-Marquardt): the closest reach.

        Returns the point, whether it meets the terminal constraint to POLISH_FROM (then the
        main loop goes on from it), and the iterations used.
        """
        _, c, _, _, cjac = self.model(x)
        mu, nu, used = 1e-6, 2.0, 0
        while used < budget:
            used += 1
            f = float(c @ c)
            if np.sqrt(f) <= self.POLISH_FROM:
                return x, True, used
            hess = cjac.T @ cjac
            top = max(float(np.max(np.diag(hess))), 1e-300)
            qp_hess = hess + (mu + 1e-12) * top * self.eye
            grad = cjac.T @ c
            ax = self.rows @ x
            slack = (self.lower - ax, self.upper - ax)
            d = self._working_set(qp_hess, grad, None, None, slack)
            if d is None:
                d = self._daqp(qp_hess, grad, slack, None, None)
            if d is None:
                return x, False, used
            d = self._inside(d[0], slack)
            pred = -(2.0 * grad @ d + d @ qp_hess @ d)
            if pred <= self.r.settings.gn_tol * f:
                return x, False, used
            _, c1 = self.merit(x + d)
            ratio = (f - float(c1 @ c1)) / pred
            if ratio < 1e-4:
                mu, nu = mu * nu, 2.0 * nu
                if mu > 1e6:
                    return x, False, used
                continue
            mu, nu = mu * max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3), 2.0
            x = x + d
            _, c, _, _, cjac = self.model(x)
        return x, False, used

    def _polish(self, x, hess, cjac, c, steps: int = 6):
        """Meet the terminal constraint to C_TOL from a stationary x: Newton steps on c alone.

        Once the objective has converged the remaining terminal error is removed by minimum-
        norm (in the QP metric) corrections, which converge quadratically, instead of by
        further SQP steps that also slide along the flat valley of the objective. None when
        a correction would leave the limits or it does not converge.
        """
        for _ in range(steps):
            out = self._second_order(hess, cjac, c, x, np.zeros(self.k))
            if out is None:
                return None
            x = x + out
            _, c, _, _, cjac = self.model(x)
            if np.linalg.norm(c) <= self.C_TOL:
                return x
        return None

    def _second_order(self, hess, cjac, c1, x, d):
        """The step d plus a second-order correction of the terminal residual c(x + d).

        The correction -H^-1 C'(C H^-1 C')^-1 c(x + d) removes the curvature of the terminal
        constraint that makes a full SQP step look worse on the merit (the Maratos effect).
        None when it would leave the limits.
        """
        try:
            hc = np.linalg.solve(hess, cjac.T)
            dc = -hc @ np.linalg.solve(cjac @ hc, c1)
        except np.linalg.LinAlgError:
            return None
        out = d + dc
        ax = self.rows @ (x + out)
        if np.any(ax < self.lower - self.ROW_TOL) or np.any(ax > self.upper + self.ROW_TOL):
            return None
        return out

    def _step(self, hess, grad, cjac, c, x):
        """The QP step d and the terminal multipliers; None when the QP is infeasible.

        Without ``exact_target``, or with ``cjac`` None, the QP has only the limit rows and is
        always feasible (d = 0 is, the iterates being inside the limits).
        """
        ax = self.rows @ x
        slack = (self.lower - ax, self.upper - ax)
        ceq, beq = (cjac, -c) if self.exact and cjac is not None else (None, None)
        d = self._working_set(hess, grad, ceq, beq, slack)
        if d is None:
            d = self._daqp(hess, grad, slack, ceq, beq)
            if d is None:
                return None
            # refine DAQP's solution (its tolerance is ~1e-8) on its active set; else keep it
            d = self._working_set(hess, grad, ceq, beq, slack, tries=1) or d
        return self._inside(d[0], slack), d[1] if ceq is not None else np.zeros(3)

    def _inside(self, d: np.ndarray, slack) -> np.ndarray:
        """d, shortened if needed (ratio test) so that x + d stays inside the joint limits.

        The rows are imposed _INSIDE within the limits and met to ROW_TOL; a QP solution
        (DAQP's tolerance is ~1e-8) may overshoot them by more: it is shortened to use at most
        half of the _INSIDE margin, which keeps the margin positive.
        """
        ad = self.rows @ d
        lo, hi = slack[0] - 0.5 * _INSIDE, slack[1] + 0.5 * _INSIDE
        over = (ad > hi) | (ad < lo)
        if not np.any(over):
            return d
        t = np.where(ad[over] > 0, hi[over], lo[over]) / ad[over]
        return d * float(np.clip(np.min(t), 0.0, 1.0))

    def _working_set(self, hess, grad, ceq, beq, slack, tries: int = 6):
        """The QP solution from the previous active limit rows, if its KKT conditions hold.

        Each try solves the equality-constrained QP of the working set (the terminal
        linearisation and the active limit rows at their bounds) by its KKT system, then adds
        the most violated limit row or drops the active row of wrong-signed multiplier; the
        first solution that satisfies every row and every sign is the QP's (it is convex).
        """
        k, rows = self.k, self.rows
        slack_lo, slack_hi = slack
        active, side = self.active, self.side
        neq = 0 if ceq is None else ceq.shape[0]
        rhs0 = -grad if ceq is None else np.concatenate([-grad, beq])
        for _ in range(tries):
            m = neq + len(active)
            kkt = np.zeros((k + m, k + m))
            kkt[:k, :k] = hess
            if neq:
                kkt[k : k + neq, :k] = ceq
            if len(active):
                kkt[k + neq :, :k] = rows[active]
                bound = np.where(side > 0, slack_hi[active], slack_lo[active])
                rhs = np.concatenate([rhs0, bound])
            else:
                rhs = rhs0
            kkt[:k, k:] = kkt[k:, :k].T
            try:
                sol = np.linalg.solve(kkt, rhs)
            except np.linalg.LinAlgError:
                return None
            d, lam = sol[:k], sol[k:]
            ad = rows @ d
            viol = np.maximum(ad - slack_hi, slack_lo - ad)
            if len(active):
                viol[active] = 0.0
            worst = int(np.argmax(viol))
            if not viol[worst] <= self.ROW_TOL:  # also catches NaN
                if not np.isfinite(viol[worst]):
                    return None
                active = np.append(active, worst)
                side = np.append(side, 1.0 if ad[worst] > slack_hi[worst] else -1.0)
                continue
            if len(active):
                sign = lam[neq:] * side
                drop = int(np.argmin(sign))
                if sign[drop] < -1e-12 * (1.0 + float(np.max(np.abs(grad)))):
                    active, side = np.delete(active, drop), np.delete(side, drop)
                    continue
            self.active, self.side = active, side
            return d, lam[:neq]
        return None

    def _daqp(self, hess, grad, slack, ceq, beq):
        """The QP solution by DAQP over all limit rows (None when the QP is infeasible)."""
        inf = np.full(3, np.inf)
        lba = np.concatenate([-inf if ceq is None else beq, slack[0]])
        uba = np.concatenate([inf if ceq is None else beq, slack[1]])
        a = np.vstack([np.zeros((3, self.k)) if ceq is None else ceq, self.rows])
        sol = self.r._qp(h=hess, g=grad, a=a, lba=lba, uba=uba)
        if not self.r._qp.stats()["success"]:
            return None
        d, lam = np.array(sol["x"]).ravel(), np.array(sol["lam_a"]).ravel()
        on = np.flatnonzero(lam[3:] != 0.0)
        self.active, self.side = on, np.sign(lam[3:][on])
        return d, lam[:3]
