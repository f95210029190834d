"""The Ipopt path of reach queries: the reach NLP for Ipopt, its limit rows in rounds.

The NLP is the one of :mod:`primopt.reach.reacher` (its docstring states it): K weights
alpha, the objective summed over the J samples (plus the prior's term; its NLP form, with
the per-sample Hessian below, from :mod:`primopt.reach.objective`), the terminal equation
f(q_J) = H_f and the joint limits at the samples that move (2..J; for primitives from rest
to rest 3..J-2 and J), ``lower <= A alpha <= upper`` (n rows a sample, linear in alpha)
and, when the NLP is built for an asked end orientation of the hand, its terminal rows
c_o(q_J) = 0 (:mod:`primopt.reach.orientation`; the asked orientation a parameter of each
query) and, when it is built for a standing robot's balance, the CoM margins at the samples
2..J, ``m(q_j) >= M``, and the ZMP margins over the query's duration (a parameter),
``m_z(q_p, qd_p, qdd_p) >= M`` at the points of the spline export executes through the
samples (the check's grid; its angles and rates linear in the samples,
:mod:`primopt.balance.rows`, :mod:`primopt.balance.standing`; nonlinear rows with their
exact Hessian; a query without a duration leaves the ZMP rows unbounded). Ipopt solves it
with its exact Hessian; what makes it fast (measured in docs/reach.md) leaves the problem as
it is:

- **The exact Hessian built from its structure.** q_j is linear in alpha, q_j = c_j + Phi_j
  alpha, so the Hessian of the Lagrangian is ``sum_j Phi_j' H_j Phi_j``, H_j the (n, n)
  Hessian wrt q of sample j's term (plus, at q_J, that of the terminal equation weighted by
  its multipliers): n directions per sample instead of K through the whole movement.
- **The limit rows as linear constraints** whose Jacobian is a parameter (Ipopt's
  ``jac_d_constant``), and **only the rows that matter in the linear algebra**: an Ipopt
  iteration costs in proportion to its rows, and at an optimum few limit rows (often none)
  are active. Ipopt solves the NLP with a working set of rows (first: those within
  ``SCREEN_RAD`` of a bound at the warm start); at its solution every other row is checked,
  and if one is within ``MARGIN_RAD`` of a bound (or past it) all such rows join and Ipopt
  solves again from the warm start (from the first round's solution, outside the limits,
  its restoration phase could fail); the last of ``ROUNDS`` rounds has every row. The answer meets
  every row; it is a KKT point of the NLP with the working rows whose other rows are
  inactive, so a KKT point of the whole NLP (the other multipliers zero).
- **A stalled round stops** (:data:`STALLED`, :class:`_StallWatch`): an iterate that moves
  less than :data:`STALL_STEP` in :data:`STALL_ITERS` iterations in a row is where Ipopt
  would stay until its iteration limit (seen on targets outside a joint range: the
  fraction-to-the-boundary rule cuts every step to ~1e-12 of its direction while the
  multipliers grow without bound, hundreds of iterations that change nothing).
- **No second-order corrections** (``max_soc`` 0): with them Ipopt wandered for tens of
  iterations along corrections that traded path error for terminal error (measured in
  docs/reach.md).
- **Compiled functions**: the C that CasADi generates for the NLP's functions, built once
  in the private cache of :mod:`primopt.codegen` (faster iterations, docs/benchmarks.md).

May use: casadi, numpy, :mod:`primopt.arm`, :mod:`primopt.codegen`, :mod:`primopt.errors`,
:mod:`primopt.reach.objective`, :mod:`primopt.reach.orientation`, :mod:`primopt.balance.rows`,
:mod:`primopt.balance.standing`, :mod:`primopt.balance.check`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from primopt import codegen
from primopt.arm import ArmModel
from primopt.balance.rows import BalanceRows
from primopt.balance.standing import StandingBalance, linear_path
from primopt.errors import InputError
from primopt.reach.objective import ReachObjective
from primopt.reach.orientation import OrientationRows

#: Rows within this much (rad) of a bound at the warm start are in the first working set.
SCREEN_RAD = 0.05
#: A left-out row must be met by this margin (rad) at a solution; rows within it join.
MARGIN_RAD = 0.01
#: Working-set sizes Ipopt is built for (the largest built is all the rows).
SLOTS = (4, 32, 128)
#: Rounds of a query at most; the last one has every row.
ROUNDS = 3
#: Ipopt's convergence tolerance (its ``tol``).
TOL = 1e-10
#: A round is stopped when its iterate moves less than this (relative to its largest weight)
STALL_STEP = 1e-6
#: in this many Ipopt iterations in a row (:class:`_StallWatch`).
STALL_ITERS = 50
#: The status of a round so stopped (``failed``, as Ipopt's iteration limit).
STALLED = "Stalled"


@dataclass(frozen=True)
class IpoptOutcome:
    """The end of an Ipopt solve: weights x (K,), Ipopt's status, iterations, rounds, rows."""

    x: np.ndarray
    status: str
    iterations: int
    rounds: int
    rows: int


class ReachNLP:
    """The reach NLP built for Ipopt once per reacher; solved per query over working rows.

    Parameters
    ----------
    arm
        The arm (its ``fk``).
    path
        ``(alpha, p) -> (q (n, J) rad, reference path (3, J) m)`` as CasADi expressions,
        p = [q0 (n) rad, target (3) m, the prior mean (K) when there is a prior].
    phi
        The primitives (K, n, J) of the path: d q_j / d alpha = phi[:, :, j].T.
    objective
        The objective's terms (:class:`primopt.reach.objective.ReachObjective`, its NLP
        form): its kind, eps and the prior's w / v_k (K,) (None without a prior).
    exact_target
        As :class:`primopt.reach.settings.ReachSettings`.
    n_rows
        Number of limit rows of a query (their data come with each solve).
    max_iter
        Ipopt's iteration limit of one round.
    compile
        Compile the NLP's functions (CasADi-generated C, :mod:`primopt.codegen`), for
        faster iterations; without a C compiler (with a warning, once) they run uncompiled.
    orientation
        The terminal rows of an asked end orientation (their kind's), or None: the NLP then
        takes the asked orientation's 9 parameters with each solve.
    balance
        A standing robot's balance: its CoM rows at samples 2..J and its ZMP rows at every
        sample keep its margin M (m); or None.
    """

    def __init__(
        self,
        arm: ArmModel,
        path: Callable[[ca.MX, ca.MX], tuple[ca.MX, ca.MX]],
        phi: np.ndarray,
        *,
        objective: ReachObjective,
        exact_target: bool,
        n_rows: int,
        max_iter: int,
        compile: bool = True,
        orientation: OrientationRows | None = None,
        balance: StandingBalance | None = None,
    ) -> None:
        k, n, j = phi.shape
        self.k, self.exact_target = k, exact_target
        self.orientation_rows = 0 if orientation is None else orientation.rows
        pose = ca.MX.sym("pose", 0 if orientation is None else 9)
        x = ca.MX.sym("alpha", k)
        prior = objective.prior_scale is not None
        par = ca.MX.sym("p", n + 3 + (k if prior else 0))
        target = par[n : n + 3]
        q, ref = path(x, par)  # (n, J) rad, (3, J) m
        position = 3 if exact_target else 0
        lam_f, lam_c = ca.MX.sym("lam_f"), ca.MX.sym("lam_c", position + self.orientation_rows)
        gap = x - par[n + 3 :] if prior else None  # par ends with the prior mean
        cost, hess = objective.nlp_terms(arm, q, ref, phi, lam_f, gap)
        terminal = []
        # q_J is linear in alpha: its constant part (of p alone) plus Phi_J alpha, so that
        # the derivatives of the terminal equations do not go through the whole path
        phi_end = phi[:, :, -1].T  # (n, K)
        q_end = path(ca.DM.zeros(k), par)[0][:, -1] + ca.DM(phi_end) @ x
        if exact_target:
            terminal = [arm.fk(q_end) - target]
            hess += _terminal_hessian(arm, q_end, phi_end, lam_c[:3])
        if orientation is not None:
            terminal.append(orientation.function(q_end, pose)[0])
            hess_q = orientation.hessian(q_end, lam_c[position:], pose)
            hess += ca.DM(phi_end).T @ hess_q @ ca.DM(phi_end)
            par = ca.vertcat(par, pose)  # the asked orientation's parameters after the others
        self._balance = (0, 0, 0.0)
        lam_b = ca.MX.sym("lam_b", 0)
        if balance is not None:  # after the terminal rows: the CoM margins of samples 2..J
            rows_b, com = balance.rows, balance.rows.rows * (j - 1)
            maps = balance.reach_maps(j)  # then the ZMP's on the spline
            points = maps.shape[1]
            self._balance = (com, rows_b.rows * points, balance.margin)
            lam_b = ca.MX.sym("lam_b", com + rows_b.rows * points)
            duration = ca.MX.sym("duration")
            # the spline's maps (3, P, J) a parameter: as constants they made the generated
            # C of the NLP tens of MB (the Hessian's per-point bases)
            spline = ca.MX.sym("spline", maps.size)
            self._spline = maps.transpose(0, 2, 1).ravel()  # each (P, J) column-major
            size = points * j
            matrices = [ca.reshape(spline[d * size : (d + 1) * size], points, j) for d in range(3)]
            terminal.append(ca.vec(rows_b.margins.map(j - 1)(q[:, 1:])))
            terminal.append(ca.vec(balance.reach_zmp_margins(q, duration, matrices)))
            hess += _balance_hessian(rows_b, q[:, 1:], phi[:, :, 1:], lam_b[:com])
            hess += _zmp_hessian(balance, q, duration, phi, lam_b[com:], matrices)
            par = ca.vertcat(par, duration, spline)  # the query's duration (s), the maps last
        self._sizes = sorted({min(size, n_rows) for size in SLOTS} | {n_rows})
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.tol": TOL,
            "ipopt.max_iter": max_iter,
            "ipopt.jac_d_constant": "yes",
            "ipopt.max_soc": 0,
        }
        #: The shared libraries in use (one per working-set size; empty when uncompiled).
        self.compiled: list[str] = []
        self._solvers = {}
        self._building: dict[int, tuple[str, str, dict]] = {}  # size: (key, name, options)
        self._watches: dict[int, _StallWatch] = {}  # size: its solver's iteration callback
        for size in self._sizes:
            rows = ca.MX.sym("rows", size, k)  # the working rows, a parameter
            p_all = ca.vertcat(par, ca.vec(rows))
            lam_rows = ca.MX.sym("lam_rows", size)
            hess_lag = ca.Function(
                "nlp_hess_l",
                [x, p_all, lam_f, ca.vertcat(lam_rows, lam_c, lam_b)],
                [ca.triu(hess)],
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x"],
            )
            nlp = {"x": x, "p": p_all, "f": cost, "g": ca.vertcat(rows @ x, *terminal)}
            name = f"reach_{size}"
            watch = _StallWatch(f"{name}_stall", k, nlp["g"].numel(), p_all.numel())
            self._watches[size] = watch
            watched = {**opts, "iteration_callback": watch}
            self._solvers[size], library, key = _solver(name, nlp, hess_lag, watched, compile)
            if library is not None:
                self.compiled.append(library)
            elif key is not None:
                self._building[size] = (key, name, watched)

    def _load_built(self) -> None:
        """Solve with the compiled NLP of each working-set size whose library is built now."""
        for size, (key, name, opts) in list(self._building.items()):
            library = codegen.built(key)
            if library is None:
                continue
            del self._building[size]
            solver = _loaded(name, library, opts)
            if solver is not None:
                self._solvers[size] = solver
                self.compiled.append(library)

    def solve(
        self,
        par: np.ndarray,
        x0: np.ndarray,
        rows: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        pose: np.ndarray | None = None,
        duration: float | None = None,
    ) -> IpoptOutcome:
        """Solve one query from weights ``x0`` (K,).

        ``par`` the NLP's parameters (q0 rad, target m, the prior mean); ``rows`` (R, K),
        ``lower``, ``upper`` (R,) rad the query's limit rows ``lower <= rows @ x <= upper``;
        ``pose`` (9,) the asked orientation's parameters when the NLP has its rows
        (:attr:`primopt.handpose.HandOrientation.parameters`); ``duration`` (s) the
        movement's, for the ZMP rows of an NLP built with a balance (None: those rows
        unbounded, the CoM rows alone).
        """
        x0 = np.asarray(x0, dtype=float)
        self._load_built()
        if (pose is None) != (self.orientation_rows == 0):
            rows_built = f"{self.orientation_rows} orientation rows"
            raise InputError("pose", pose, f"the parameters of an NLP built with {rows_built}")
        if pose is not None:
            par = np.concatenate([par, pose])
        com, zmp, margin = self._balance
        if com:
            par = np.concatenate([par, [1.0 if duration is None else duration], self._spline])
        working = self._near(rows, lower, upper, x0, SCREEN_RAD)
        end = np.zeros((3 if self.exact_target else 0) + self.orientation_rows)
        zmp_lower = -np.inf if duration is None else margin
        end_lower = np.concatenate([end, np.full(com, margin), np.full(zmp, zmp_lower)])
        end_upper = np.concatenate([end, np.full(com + zmp, np.inf)])
        iterations = 0
        for rounds in range(1, ROUNDS + 1):
            if rounds == ROUNDS:
                working = np.arange(len(rows))
            size = next(s for s in self._sizes if s >= len(working))
            slots = np.zeros((size, self.k))
            lbg, ubg = np.full(size, -np.inf), np.full(size, np.inf)
            slots[: len(working)] = rows[working]
            lbg[: len(working)], ubg[: len(working)] = lower[working], upper[working]
            solver, watch = self._solvers[size], self._watches[size]
            watch.reset()
            sol = solver(
                x0=x0,
                p=np.concatenate([par, slots.reshape(-1, order="F")]),
                lbg=np.concatenate([lbg, end_lower]),
                ubg=np.concatenate([ubg, end_upper]),
            )
            stats = solver.stats()
            status = STALLED if watch.stalled else str(stats["return_status"])
            x = np.array(sol["x"]).ravel()
            iterations += int(stats["iter_count"])
            if len(working) == len(rows):
                break
            missing = np.setdiff1d(self._near(rows, lower, upper, x, MARGIN_RAD), working)
            if len(missing) == 0:
                break
            working = np.union1d(working, missing)
        return IpoptOutcome(x, status, iterations, rounds, len(working))

    @staticmethod
    def _near(
        rows: np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray, margin: float
    ) -> np.ndarray:
        """Indices of the rows within ``margin`` (rad) of a bound at x (or past it)."""
        value = rows @ x
        return np.flatnonzero((value - lower < margin) | (upper - value < margin))


class _StallWatch(ca.Callback):
    """Ipopt's iteration callback of one solver: it stops a solve whose iterate stalled.

    Called with the iterate (:func:`casadi.nlpsol_out`: x (K,), f, g, the multipliers) after
    every iteration; it asks Ipopt to stop (``stalled`` then True) once x has moved less than
    :data:`STALL_STEP` (relative to its largest weight, at least 1) in each of the last
    :data:`STALL_ITERS` iterations. ``n_x``, ``n_g``, ``n_p``: its solver's sizes of x, g, p.
    """

    def __init__(self, name: str, n_x: int, n_g: int, n_p: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": n_x, "f": 1, "g": n_g, "lam_x": n_x, "lam_g": n_g, "lam_p": n_p}
        self.reset()
        self.construct(name, {})

    def reset(self) -> None:
        """Forget the iterates before: called before each solve."""
        self._last: np.ndarray | None = None
        self._still, self.stalled = 0, False

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes[ca.nlpsol_out(i)], 1)

    def eval(self, arg: list) -> list[int]:
        x = np.array(arg[0]).ravel()
        if self._last is not None:
            step = np.max(np.abs(x - self._last), initial=0.0)
            still = step <= STALL_STEP * max(1.0, np.max(np.abs(x), initial=0.0))
            self._still = self._still + 1 if still else 0
        self._last = x
        self.stalled = self._still >= STALL_ITERS
        return [int(self.stalled)]


def _terminal_hessian(arm: ArmModel, q_end: ca.MX, phi_end: np.ndarray, lam_c: ca.MX) -> ca.MX:
    """Hessian (K, K) wrt alpha of ``lam_c' f(q_J)``; ``phi_end`` (n, K) = d q_J / d alpha."""
    qs, lc = ca.SX.sym("q", arm.n), ca.SX.sym("lc", 3)
    hess_q = ca.Function("reach_end_hess", [qs, lc], [ca.hessian(ca.dot(lc, arm.fk(qs)), qs)[0]])
    return ca.DM(phi_end).T @ hess_q(q_end, lam_c) @ ca.DM(phi_end)


def _balance_hessian(rows: BalanceRows, q: ca.MX, phi: np.ndarray, lam: ca.MX) -> ca.MX:
    """Hessian (K, K) wrt alpha of ``lam' m(q_j)`` summed over samples; q (n, S), phi (K, n, S).

    ``lam`` (E S,) the multipliers, sample after sample; q_j = c_j + Phi_j alpha, so each
    sample's Hessian wrt q (n, n) is carried by its Phi_j (n, K) = phi[:, :, j].T.
    """
    n, samples = rows.arm.n, q.shape[1]
    qs, ls = ca.SX.sym("q", n), ca.SX.sym("lam", rows.rows)
    per_sample = ca.Function(
        "com_margins_hess", [qs, ls], [ca.hessian(ca.dot(ls, rows.margins(qs)), qs)[0]]
    )
    blocks = per_sample.map(samples)(q, ca.reshape(lam, rows.rows, samples))  # (n, n S)
    total = 0
    for i in range(samples):
        basis = ca.DM(phi[:, :, i].T)  # (n, K)
        total += basis.T @ blocks[:, i * n : (i + 1) * n] @ basis
    return total


def _zmp_hessian(
    balance: StandingBalance,
    q: ca.MX,
    duration: ca.MX,
    phi: np.ndarray,
    lam: ca.MX,
    maps: list[ca.MX] | None = None,
) -> ca.MX:
    """Hessian (K, K) wrt alpha of ``lam' m_z`` summed over the reach's ZMP row points.

    ``q`` (n, J) the samples, ``lam`` (E P,) the multipliers, point after point;
    ``duration`` (s) the movement's; ``maps`` the three (P, J) matrices M_d of
    :meth:`~primopt.balance.standing.StandingBalance.reach_maps` (symbols, or None: the
    constants). Point p's state s_p = (q_p, qd_p, qdd_p) on the spline through the samples
    is linear in alpha: ``d s_p / d alpha = diag(I, I/T, I/T^2) Psi_p``, Psi_p's blocks
    ``sum_j (M_d)_pj Phi_j``; the duration's scaling goes into each point's (3n, 3n)
    Hessian wrt s_p.
    """
    rows = balance.rows
    n, k, samples = rows.arm.n, phi.shape[0], int(q.shape[1])
    if maps is None:
        maps = [ca.DM(m) for m in balance.reach_maps(samples)]
    points = int(maps[0].shape[0])
    # Phi_j column-major as row j: (M_d @ stacked)[p] is Psi_p's block d, column-major
    stacked = ca.DM(phi.transpose(2, 0, 1).reshape(samples, k * n))
    bases = [ca.reshape((m @ stacked).T, 1, n * k * points) for m in maps]
    qs, qds, qdds = (ca.SX.sym(name, n) for name in ("q", "qd", "qdd"))
    ls, time_ = ca.SX.sym("lam", rows.rows), ca.SX.sym("T")
    flat = [ca.SX.sym(f"psi{d}", 1, n * k) for d in range(3)]
    basis = ca.vertcat(*[ca.reshape(f, n, k) for f in flat])  # (3n, K)
    state = ca.vertcat(qs, qds, qdds)
    hess = ca.hessian(ca.dot(ls, rows.zmp_margins(qs, qds, qdds)), state)[0]
    scale = ca.vertcat(ca.SX.ones(n), ca.SX.ones(n) / time_, ca.SX.ones(n) / time_**2)
    per_point = ca.Function(
        "zmp_margins_hess",
        [qs, qds, qdds, ls, time_, *flat],
        [basis.T @ (hess * (scale @ scale.T)) @ basis],
    )
    summed = per_point.map("zmp_margins_hess_sum", "serial", points, [4], [0])
    path = linear_path(q, duration, maps)
    return summed(*path, ca.reshape(lam, rows.rows, points), duration, *bases)


#: gcc flags of the compiled NLP functions.
CFLAGS = ("-O1",)


def _solver(
    name: str, nlp: dict[str, ca.MX], hess_lag: ca.Function, opts: dict, compile: bool
) -> tuple[ca.Function, str | None, str | None]:
    """The Ipopt solver of ``nlp`` with the Hessian ``hess_lag``, its library, its build key.

    Compiled: every function the Ipopt interface calls, generated as C once per key (CasADi's
    version, the flags, the serialized NLP and Hessian) in the private cache of
    :mod:`primopt.codegen`, then loaded by Ipopt. A library not built yet is not waited for:
    gcc builds it in the background (a whole-body NLP's takes minutes) and the solver is
    CasADi's evaluation until then (the library None, the key that :func:`codegen.built`
    gives it by).
    """
    solver = ca.nlpsol(name, "ipopt", nlp, {**opts, "hess_lag": hess_lag})
    if not compile:
        return solver, None, None
    oracle = ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    parts = [ca.__version__, " ".join(CFLAGS), oracle.serialize(), hess_lag.serialize()]
    parts += sorted(solver.get_function())
    key = "reach_nlp_" + hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]
    functions = [solver.oracle()] + [solver.get_function(f) for f in solver.get_function()]
    library = codegen.library(
        key, functions, what="the reach NLP", cflags=CFLAGS, one_file=True, wait=False
    )
    if library is None:
        return solver, None, key
    compiled = _loaded(name, library, opts)
    return (solver, None, None) if compiled is None else (compiled, library, None)


def _loaded(name: str, library: str, opts: dict) -> ca.Function | None:
    """Ipopt on the compiled NLP of ``library``; None (warned once) if it cannot load."""
    try:
        return ca.nlpsol(name, "ipopt", library, opts)
    except RuntimeError as exc:
        codegen.warn_once(f"cannot load {library} ({exc}); solving the reach NLP uncompiled")
        return None
