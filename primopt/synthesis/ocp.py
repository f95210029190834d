"""Energy-optimal reaching (Guigon's model) as a direct-transcription NLP solved by Ipopt.

State per node: joint angles and velocities q, q' (rad, rad/s), muscle forces and their rates
T, T' (2n muscles). Controls per node: non-negative neural commands u (2n) and the joint
accelerations q'' (rad/s^2), tied to the muscles by the implicit inverse dynamics
``M(q) q'' + C(q, q') q' (+ g(q)) = B T``. Trapezoidal or Hermite-Simpson collocation on N
intervals, cost ``integral of sum_j u_j^2 dt``. The NLP is built once, with the task (q0, target,
duration) as parameters, and solved many times.

The NLP is assembled in CasADi MX from one small SX function, the inverse-dynamics residual of
one point, mapped over the points, so that its derivative functions stay small. With
``OCPSettings.compile`` the functions Ipopt calls are generated to C, compiled once with gcc and
cached in the private folder of :mod:`primopt.codegen`; without a working compiler
the same NLP is solved uncompiled.

A synthesizer built for an asked end orientation of the hand (``orientation``: its kind, a
whole rotation or an approach direction, :class:`primopt.handpose.HandOrientation`) adds
the reach's terminal rows c_o(q_N) = 0 (:func:`primopt.handpose.residual_expr`, written
once for both) with the asked orientation as 9 more parameters; a solve is pre-checked by
the reach's pose IK (:func:`primopt.handpose.require_pose`, which also gives the initial
guess's end posture), and a converged movement whose end orientation (pinocchio's forward
kinematics) is beyond the asked tolerance is ``Orientation_Missed``.

A synthesizer built with obstacles (``clearance``, an
:class:`primopt.synthesis.clearance.OptimumClearance`) keeps the whole arm the asked clearance
from them at every collocation point (rows after the balance rows), pre-checks each task's
start and target, and checks each converged movement by coal (``Clearance_Missed`` if it comes
nearer).
May use: numpy, casadi, :mod:`primopt.arm`, :mod:`primopt.errors`, :mod:`primopt.ik`,
:mod:`primopt.handpose`,
:mod:`primopt.metrics`, :mod:`primopt.movement`, :mod:`primopt.synthesis.muscle`,
:mod:`primopt` (the version), :mod:`primopt.codegen` (the cache of compiled NLPs),
:mod:`primopt.balance.standing` (the CoM and ZMP rows of a standing robot),
:mod:`primopt.synthesis.clearance` (the rows and check of an asked clearance).
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from primopt import codegen
from primopt.arm import ArmModel, ArmSpec
from primopt.balance.standing import StandingBalance
from primopt.errors import InputError
from primopt.handpose import KINDS, HandOrientation, orientation_error, require_pose, residual_expr
from primopt.ik import solve_ik
from primopt.metrics import min_jerk_profile
from primopt.movement import CONVERGED_STATUSES, Movement, Task
from primopt.synthesis.clearance import MISSED, OptimumClearance, SceneClearance
from primopt.synthesis.muscle import MuscleParams

SCHEMES = ("trapezoidal", "hermite-simpson")
#: Margin of the spline's joint-limit rows beyond ``limit_margin``, rad: with a balance margin
#: the spline export executes is kept this far inside the position limits at its row points,
#: so that between them (where no row looks) it does not cross a limit and export's repair
#: (:class:`primopt.jointpath.JointPath`) leaves it as the ZMP rows saw it.
SPLINE_LIMIT_MARGIN = 2e-3
#: Smoothing of the holding forces under gravity (see ``Synthesizer._holding``), force units.
HOLD_SMOOTHING = 1e-3


@dataclass(frozen=True)
class OCPSettings:
    """Transcription and solver settings.

    Parameters
    ----------
    samples
        J, the number of stored samples spanning [0, T] (the paper: 100).
    refine
        Trapezoidal collocation intervals per sample interval (N = refine * (J - 1)), when
        ``n_intervals`` is not set.
    tol
        Ipopt's convergence tolerance.
    max_iter
        Ipopt's iteration limit.
    final_tol_m
        Largest final hand error, m, that counts as reaching the target.
    limit_margin
        Margin kept from the joint limits at every collocation point, rad.
    ipopt
        Extra Ipopt options (name, value) pairs. The default turns MUMPS's own scaling and its
        permuting scaling off (``mumps_scaling=0``, ``mumps_permuting_scaling=0``), orders the
        KKT matrix with METIS (``mumps_pivot_order=5``), pivots less (``mumps_pivtol=1e-8``,
        from 1e-6) and lets MUMPS allocate 100 % more working memory than its estimate, not
        1000 % (``mumps_mem_percent=100``: fewer pages to zero): faster solves with the same
        iterates (the times: ``docs/benchmarks.md``, ``scripts/bench_synthesis.py --compare``).
    scheme
        The transcription: ``trapezoidal`` (the collocation points are the N + 1 nodes, the
        samples are nodes) or ``hermite-simpson`` (separated form: the points are the nodes and
        the N interval midpoints, each with its own variables; the states are sampled on the
        scheme's cubic Hermite polynomials, the commands on the quadratics through their
        node, midpoint and node values). Hermite-Simpson needs fewer intervals than
        trapezoidal for the same samples; the CPU times and replay errors of both are in
        ``docs/benchmarks.md``.
    n_intervals
        N; ``None`` for the scheme's default: ``refine * (J - 1)`` for ``trapezoidal``,
        ``ceil((J - 1) / 3)`` (33 for J = 100) for ``hermite-simpson``. The trapezoidal N must
        be a multiple of J - 1.
    compile
        Generate C for the NLP functions Ipopt calls and compile them with gcc, once per
        distinct NLP, cached in the private folder of :mod:`primopt.codegen`; else CasADi
        evaluates them in its virtual machine. Same NLP, same iterates either way; compiled
        solves take less CPU time, after a one-off compile (both in ``docs/benchmarks.md``).
        Off by default so that short runs (tests, single solves) do not pay the compile;
        worth it for a database. Without gcc, or if compiling fails, a warning and the
        uncompiled solve.
    soft_limits
        Weight w of the soft joint limits (0: off, the default): the cost adds
        ``w * integral of sum_h (r_h(q_h) / z_h)^2 dt``, r_h the depth of q_h inside the zone
        z_h = min(soft_zone, range_h / 4) next to either limit of joint h (0 outside it;
        continuous joints have none), so that movements keep off their limits as people do
        (ligaments resist the ends of the range). ``docs/model.md`` measures it.
    soft_zone
        Width of that zone, rad.
    """

    samples: int = 100
    refine: int = 1
    tol: float = 1e-8
    max_iter: int = 1000
    final_tol_m: float = 1e-4
    limit_margin: float = 0.0
    ipopt: tuple[tuple[str, object], ...] = (
        ("mumps_scaling", 0),
        ("mumps_permuting_scaling", 0),
        ("mumps_pivot_order", 5),
        ("mumps_pivtol", 1e-8),
        ("mumps_mem_percent", 100),
    )
    scheme: str = "trapezoidal"
    n_intervals: int | None = None
    compile: bool = False
    soft_limits: float = 0.0
    soft_zone: float = 0.15

    def __post_init__(self) -> None:
        if not (isinstance(self.samples, int) and 3 <= self.samples <= 10_000):
            raise InputError("samples", self.samples, "an integer in [3, 10000]")
        if not (isinstance(self.refine, int) and 1 <= self.refine <= 20):
            raise InputError("refine", self.refine, "an integer in [1, 20]")
        if not (np.isfinite(self.tol) and 0 < self.tol < 1):
            raise InputError("tol", self.tol, "a number in (0, 1)")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise InputError("max_iter", self.max_iter, "a positive integer")
        if not (np.isfinite(self.final_tol_m) and self.final_tol_m > 0):
            raise InputError("final_tol_m", self.final_tol_m, "a positive distance in m")
        if not (np.isfinite(self.limit_margin) and 0 <= self.limit_margin < 0.5):
            raise InputError("limit_margin", self.limit_margin, "a margin in [0, 0.5) rad")
        if self.scheme not in SCHEMES:
            raise InputError("scheme", self.scheme, f"one of {', '.join(SCHEMES)}")
        n = self.n_intervals
        if not (n is None or (isinstance(n, int) and 1 <= n <= 10_000)):
            raise InputError("n_intervals", n, "None or an integer in [1, 10000]")
        if self.scheme == "trapezoidal" and self.intervals % (self.samples - 1):
            raise InputError(
                "n_intervals", n, f"a multiple of samples - 1 = {self.samples - 1} (trapezoidal)"
            )
        if self.refine != 1 and (self.scheme != "trapezoidal" or n is not None):
            raise InputError("refine", self.refine, "1 unless trapezoidal without n_intervals")
        if not isinstance(self.compile, bool):
            raise InputError("compile", self.compile, "True or False")
        if not (np.isfinite(self.soft_limits) and 0 <= self.soft_limits <= 1e6):
            raise InputError("soft_limits", self.soft_limits, "a weight in [0, 1e6]")
        if not (np.isfinite(self.soft_zone) and 0 < self.soft_zone <= 1.0):
            raise InputError("soft_zone", self.soft_zone, "a zone in (0, 1] rad")

    @property
    def intervals(self) -> int:
        """N, the number of collocation intervals."""
        if self.n_intervals is not None:
            return self.n_intervals
        if self.scheme == "trapezoidal":
            return self.refine * (self.samples - 1)
        return -(-(self.samples - 1) // 3)

    @property
    def points(self) -> int:
        """Collocation points, equally spaced on [0, T]: the nodes (and midpoints)."""
        return self.intervals * (1 if self.scheme == "trapezoidal" else 2) + 1

    def to_dict(self) -> dict[str, object]:
        """Plain-data form, for file attributes."""
        d = asdict(self)
        d["ipopt"] = {k: v for k, v in self.ipopt}
        return d


@dataclass(frozen=True)
class SynthesisConfig:
    """All that defines a database's movements besides the tasks: model, muscles, settings.

    Hashable and picklable, so that each Dask worker builds its solver once
    (:func:`synthesizer`); an :class:`~primopt.arm.ArmSpec` carries the URDF text itself, so
    workers on other machines need no copy of the file.

    Parameters
    ----------
    model
        An :class:`~primopt.arm.ArmSpec`, a bundled model name (``hrp2``) or a URDF path.
    tip_frame
        Hand frame of a URDF path (bundled models and specs know theirs).
    gravity
        Include gravity in the dynamics (default False: the separation principle); for a
        bundled name or a path (a spec says it itself).
    muscles
        Muscle parameters; gains left at ``None`` are scaled on the mass matrix at
        ``rest_posture``.
    settings
        Transcription and solver settings.
    rest_posture
        Reference posture of the gains, shape (n,), rad; None: the arm's own
        (:attr:`primopt.arm.ArmModel.rest_posture`).
    balance_margin
        The robot's balance, m: the whole robot's centre of mass and zero-moment point kept
        this far inside the support polygon of its feet at every collocation point
        (:class:`primopt.balance.standing.StandingBalance`); None: no balance rows.
    clearance
        Obstacles (one scene for every movement) and the clearance the whole arm keeps from
        them (:class:`primopt.synthesis.clearance.OptimumClearance`); None: none.
    """

    model: str | ArmSpec = "hrp2"
    tip_frame: str | None = None
    gravity: bool = False
    muscles: MuscleParams = MuscleParams()
    settings: OCPSettings = OCPSettings()
    rest_posture: tuple[float, ...] | None = None
    balance_margin: float | None = None
    clearance: SceneClearance | None = None

    def arm(self) -> ArmModel:
        """Load the arm model."""
        if isinstance(self.model, ArmSpec):
            return ArmModel.from_spec(self.model)
        return ArmModel.from_spec(self.model, tip_frame=self.tip_frame, gravity=self.gravity)

    def reference_posture(self, arm: ArmModel) -> np.ndarray:
        """The posture of the gains (n,), rad: ``rest_posture`` or the arm's."""
        if self.rest_posture is None:
            return arm.rest_posture
        return arm.check_posture("rest_posture", self.rest_posture)

    def resolved_muscles(self, arm: ArmModel) -> MuscleParams:
        """The muscle parameters with their gains resolved for ``arm`` (at its rest posture)."""
        q_ref = self.reference_posture(arm)
        return self.muscles.with_inertia_gains(np.array(arm.mass_matrix(q_ref)))

    def params(self, arm: ArmModel) -> dict[str, object]:
        """Every parameter of the movements, as plain data for file attributes.

        ``arm`` is the arm's record (URDF text, selection, rest posture): files rebuild the
        arm from it (:func:`primopt.arm.ArmSpec.from_dict`); its tip frame, joints, gravity and
        rest posture are only there (a top-level ``rest_posture``: the gains', if not the arm's).
        """
        muscles = self.resolved_muscles(arm)
        model = self.model.source if isinstance(self.model, ArmSpec) else self.model
        record, gains_posture = arm.record(), self.reference_posture(arm).tolist()
        return {
            "model": model,
            "lower_rad": _json_limits(arm.lower),
            "upper_rad": _json_limits(arm.upper),
            "muscles": {"te": muscles.te, "ta": muscles.ta, "gains": list(muscles.gains)},
            "ocp": self.settings.to_dict(),
            **({} if gains_posture == record["rest_posture"] else {"rest_posture": gains_posture}),
            **({} if self.balance_margin is None else {"balance_margin_m": self.balance_margin}),
            **({} if self.clearance is None else {"clearance": self.clearance.to_dict()}),
            "arm": record,
        }


def _json_limits(values: np.ndarray) -> list[float | None]:
    """Joint limits for JSON: None for the infinite ones of continuous joints."""
    return [float(v) if np.isfinite(v) else None for v in values]


@lru_cache(maxsize=4)
def synthesizer(config: SynthesisConfig, orientation: str | None = None) -> Synthesizer:
    """The solver of ``config``, built once per process (a Dask worker keeps it across tasks).

    ``orientation`` the kind of asked end orientation (:data:`primopt.handpose.KINDS`) or None.
    """
    arm = config.arm()
    margin = config.balance_margin
    balance = None if margin is None else StandingBalance(arm, margin)
    asked = config.clearance
    clearance = None if asked is None else OptimumClearance(arm, asked.asked())
    return Synthesizer(
        arm,
        config.resolved_muscles(arm),
        config.settings,
        orientation=orientation,
        balance=balance,
        clearance=clearance,
    )


def solve_task(config: SynthesisConfig, task: Task) -> Movement:
    """Solve one task with the (cached) solver of ``config``: the unit of work of a batch."""
    return synthesizer(config).solve(task)[0]


def end_posture(arm: ArmModel, task: Task, balance: StandingBalance | None = None) -> np.ndarray:
    """The initial guess's end posture (n,) rad: an IK posture of the hand at the target.

    IK from the start posture (the redundancy resolved toward it), else from the arm's rest
    posture, else from the middle of its limits: the first that converges and, with
    ``balance``, keeps its CoM margin (the OCP's CoM rows); the start posture's IK posture if
    none does. From a start far from the target (TALOS's arm across the body, the torso
    turned away) the damped IK can stall short of it, and a guess whose path misses the
    target leads Ipopt into its restoration phase (``Infeasible_Problem_Detected``).
    """
    middle = np.where(np.isfinite(arm.lower + arm.upper), (arm.lower + arm.upper) / 2, 0.0)
    first = None
    for seed in (task.q0, np.asarray(arm.rest_posture), middle):
        ik = solve_ik(arm.model, arm.tip_id, task.target, seed, margin=0.05)
        first = ik if first is None else first
        kept = balance is None or np.array(balance.rows.margins(ik.q)).min() >= balance.margin
        if ik.converged and kept:
            return ik.q
    return first.q


#: gcc flags of the compiled NLP functions (-O1: ~11 s CPU in all; -O2/-O3 gain little here).
CFLAGS = ("-O1",)


def _compile(solver: ca.Function, key: str) -> str | None:
    """Path of the shared library of ``solver``'s NLP functions, compiled once per ``key``.

    One C file per function, compiled by parallel gcc processes (the Hessian of the Lagrangian
    takes ~2/3 of the ~11 s CPU), linked into one library in the private cache of
    :mod:`primopt.codegen`. None, with a warning once per process, when it cannot compile.
    """
    functions = [solver.oracle()]  # "nlp", then every function the Ipopt interface calls
    functions += [solver.get_function(name) for name in solver.get_function()]
    return codegen.library(f"reach_ocp_{key}", functions, what="the reaching NLP", cflags=CFLAGS)


class _Layout:
    """Index bookkeeping of the decision vector: per point [q, qd, qdd, T, T', u]."""

    def __init__(self, n: int, nodes: int) -> None:
        self.n, self.nodes = n, nodes
        sizes = {"q": n, "qd": n, "qdd": n, "F": 2 * n, "Fd": 2 * n, "u": 2 * n}
        self.offsets: dict[str, slice] = {}
        start = 0
        for key, size in sizes.items():
            self.offsets[key] = slice(start, start + size)
            start += size
        self.per_node = start
        self.size = start * nodes

    def split(self, w: np.ndarray | ca.MX) -> dict[str, np.ndarray | ca.MX]:
        """Per-variable arrays, shape (nodes, size) for numpy, (size, nodes) for CasADi."""
        if isinstance(w, np.ndarray):
            grid = w.reshape(self.nodes, self.per_node)
            return {k: grid[:, s] for k, s in self.offsets.items()}
        cols = ca.reshape(w, self.per_node, self.nodes)
        return {k: cols[s, :] for k, s in self.offsets.items()}

    def join(self, parts: dict[str, np.ndarray]) -> np.ndarray:
        """Inverse of :meth:`split` for numpy arrays of shape (nodes, size)."""
        grid = np.zeros((self.nodes, self.per_node))
        for k, s in self.offsets.items():
            grid[:, s] = parts[k]
        return grid.reshape(-1)


class Synthesizer:
    """Builds the reaching NLP once for an arm and muscle set, then solves tasks.

    Parameters
    ----------
    arm
        The arm model (its gravity setting applies).
    muscles
        Muscle time constants and gains (``len(gains) == arm.n``).
    settings
        Transcription and solver settings.
    track_weight
        Build the tracking form instead (see :meth:`track`): the cost adds
        ``track_weight * integral of |q - q_ref|^2 dt`` (per rad^2 s), q_ref a parameter.
    orientation
        The kind of asked end orientation the NLP imposes (``orientation`` or ``approach``,
        :data:`primopt.handpose.KINDS`), or None; each :meth:`solve` then asks for one of it.
    balance
        The balance of a standing robot: its CoM margins >= its margin at every collocation
        point and its ZMP margins >= its margin along the spline export executes through
        the samples (:meth:`~primopt.balance.standing.StandingBalance.spline_zmp_margins`),
        that spline kept within the position limits at the same points (rows after the
        equations; export's repair then never changes the path the rows saw), each
        movement checked by pinocchio on the full model (``Unbalanced`` if it fails); None:
        none.
    clearance
        Obstacles and the clearance kept from them at every collocation point (and from the
        robot's own body if asked), each movement checked by coal (``Clearance_Missed`` if
        it comes nearer); None: none.
    """

    def __init__(
        self,
        arm: ArmModel,
        muscles: MuscleParams,
        settings: OCPSettings | None = None,
        track_weight: float | None = None,
        orientation: str | None = None,
        balance: StandingBalance | None = None,
        clearance: OptimumClearance | None = None,
    ) -> None:
        if orientation is not None and (orientation not in KINDS or track_weight is not None):
            raise InputError(
                "orientation", orientation, f"None or one of {', '.join(KINDS)} (not tracking)"
            )
        if muscles.gains is None:
            raise InputError(
                "muscles.gains", None, "resolved gains (MuscleParams.with_inertia_gains)"
            )
        if len(muscles.gains) != arm.n:
            raise InputError("muscles.gains", muscles.gains, f"{arm.n} gains, one per joint")
        if track_weight is not None and not (np.isfinite(track_weight) and track_weight > 0):
            raise InputError("track_weight", track_weight, "a positive weight per rad^2 s")
        self.arm, self.muscles, self.track_weight = arm, muscles, track_weight
        self.orientation = orientation
        self.balance = balance
        self.clearance = clearance
        self.settings = settings or OCPSettings()
        self.layout = _Layout(arm.n, self.settings.points)
        self._build()

    # ---------------------------------------------------------------- build
    def _build(self) -> None:
        n, nodes, s = self.arm.n, self.layout.nodes, self.settings
        w = ca.MX.sym("w", self.layout.size)
        tracking = self.track_weight is not None
        extra = n * nodes if tracking else (0 if self.orientation is None else 9)
        p = ca.MX.sym("p", n + 3 + 1 + extra)  # q0, target, T, then q_ref or the pose (9)
        q0, target, duration = p[:n], p[n : n + 3], p[n + 3]
        h = duration / s.intervals
        v = self.layout.split(w)  # one column per point
        b = ca.DM(self.muscles.torque_matrix())
        # the inverse-dynamics residual of one point, an SX function mapped over the points
        q, qd, qdd = (ca.SX.sym(x, n) for x in ("q", "qd", "qdd"))
        force = ca.SX.sym("F", 2 * n)
        tau = self.arm.inverse_dynamics(q, qd, qdd) - b @ force
        residual = ca.Function("dyn_residual", [q, qd, qdd, force], [tau])
        dyn = residual.map(nodes)(v["q"], v["qd"], v["qdd"], v["F"])
        fdd = self.muscles.force_acceleration(v["u"], v["F"], v["Fd"])
        state = ca.vertcat(v["q"], v["qd"], v["F"], v["Fd"])
        rates = ca.vertcat(v["qd"], v["qdd"], v["Fd"], fdd)
        last = nodes - 1
        # constraints point by point: the residual at k, then the collocation constraints of
        # the interval that starts at k (trapezoid; Hermite cubic at the midpoint, Simpson)
        if s.scheme == "trapezoidal":
            x0, x1, f0, f1 = state[:, :-1], state[:, 1:], rates[:, :-1], rates[:, 1:]
            blocks = [dyn[:, :-1], x1 - x0 - 0.5 * h * (f0 + f1)]
        else:
            a, m, c = slice(0, last, 2), slice(1, last, 2), slice(2, nodes, 2)
            xa, xm, xc = state[:, a], state[:, m], state[:, c]
            fa, fm, fc = rates[:, a], rates[:, m], rates[:, c]
            cubic = xm - (0.5 * (xa + xc) + h / 8 * (fa - fc))
            simpson = xc - xa - h / 6 * (fa + 4 * fm + fc)
            blocks = [dyn[:, a], cubic, simpson, dyn[:, m]]
        g = ca.vertcat(
            ca.vec(ca.vertcat(*blocks)),
            dyn[:, last],
            self.arm.fk(v["q"][:, last]) - target,
            v["qd"][:, last],
            v["qdd"][:, last],
            v["Fd"][:, last],
            fdd[:, last],
            v["q"][:, 0] - q0,
        )
        if self.orientation is not None:  # the reach's terminal rows of the asked orientation
            end = self.arm.fk_rotation(v["q"][:, last])
            g = ca.vertcat(g, residual_expr(self.orientation, end, ca.reshape(p[n + 4 :], 3, 3)))
        self.equations = int(g.shape[0])
        self.before_limits = self.equations
        if self.balance is not None:
            # the CoM margins of every point and the ZMP margins along the spline export
            # executes through the samples, >= the margin; then that spline's angles within
            # the position limits, so that export never repairs it (the path the rows saw)
            zmp, path = self.balance.spline_zmp_margins(self._sample_angles(v, h), duration)
            g = ca.vertcat(g, ca.vec(self.balance.rows.margins.map(nodes)(v["q"])), ca.vec(zmp))
            self.before_limits = int(g.shape[0])
            g = ca.vertcat(g, ca.vec(path))
        self.before_clearance = int(g.shape[0])
        if self.clearance is not None:  # each pair's distance at the points, >= c + margins
            g = ca.vertcat(g, self.clearance.rows(v["q"]))
        weights = ca.DM(self._quadrature())
        effort = v["u"]
        if self.arm.gravity:  # the separation principle: the static effort is not minimised
            held = ca.Function("holding", [q], [self._holding(self.arm.nonlinear_effects(q, 0))])
            effort = effort - held.map(nodes)(v["q"])
        cost = h * ca.dot(ca.sum1(effort**2).T, weights)
        if s.soft_limits > 0:
            self._effort = ca.Function("effort", [w, p], [cost])  # the movement's cost
            cost += s.soft_limits * h * ca.dot(ca.sum1(self._limit_depth(v["q"]) ** 2).T, weights)
        if tracking:
            gap = v["q"] - ca.reshape(p[n + 4 :], n, nodes)
            cost += self.track_weight * h * ca.dot(ca.sum1(gap**2).T, weights)
        nlp = {"x": w, "p": p, "f": cost, "g": g}
        opts = {
            "ipopt.tol": s.tol,
            "ipopt.max_iter": s.max_iter,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            **{f"ipopt.{k}": val for k, val in s.ipopt},
        }
        self.solver = ca.nlpsol("reach_ocp", "ipopt", nlp, opts)
        self.key = self._key(nlp)  # of the compiled library
        self.compiled: str | None = None  # the shared library in use, if any
        if s.compile and not tracking:
            library = _compile(self.solver, self.key)
            if library is not None:
                try:
                    self.solver = ca.nlpsol("reach_ocp", "ipopt", library, opts)
                    self.compiled = library
                except RuntimeError as exc:
                    codegen.warn_once(f"cannot load {library} ({exc}); solving uncompiled")
        self.ng = int(g.shape[0])
        self._bounds()

    def _limit_depth(self, q: ca.MX) -> ca.MX:
        """Depth (n, points) of ``q`` inside the soft zones of the limits, in zone units."""
        arm, zone = self.arm, self.settings.soft_zone
        finite = np.isfinite(arm.lower) & np.isfinite(arm.upper)
        width = np.where(finite, np.minimum(zone, (arm.upper - arm.lower) / 4), 1.0)
        lo = ca.DM(np.where(finite, arm.lower + width, -1e20))
        hi = ca.DM(np.where(finite, arm.upper - width, 1e20))
        nodes = q.shape[1]
        lo, hi, z = (ca.repmat(x, 1, nodes) for x in (lo, hi, ca.DM(width)))
        return (ca.fmax(0, lo - q) + ca.fmax(0, q - hi)) / z

    def _key(self, nlp: dict[str, ca.MX]) -> str:
        """Cache key of the compiled library (a few ms, whatever the size of the NLP).

        CasADi's version, the gcc flags, the serialized NLP and the names of the functions
        Ipopt calls; not the Ipopt options, which the library does not depend on.
        """
        oracle = ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
        parts = [ca.__version__, " ".join(CFLAGS), oracle.serialize()]
        parts += sorted(self.solver.get_function())
        return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]

    def _quadrature(self) -> np.ndarray:
        """Cost weights of the points, in units of the interval h: trapezoid or Simpson."""
        nodes = self.layout.nodes
        if self.settings.scheme == "trapezoidal":
            weights = np.full(nodes, 1.0)
            weights[[0, -1]] = 0.5
            return weights
        weights = np.full(nodes, 1.0 / 3.0)
        weights[1::2] = 2.0 / 3.0
        weights[[0, -1]] = 1.0 / 6.0
        return weights

    def _bounds(self) -> None:
        lay, m = self.layout, self.settings.limit_margin
        lo = {k: np.full((lay.nodes, sl.stop - sl.start), -np.inf) for k, sl in lay.offsets.items()}
        hi = {k: np.full_like(a, np.inf) for k, a in lo.items()}
        lo["q"][:] = self.arm.lower + m
        hi["q"][:] = self.arm.upper - m
        lo["u"][:] = 0.0
        # at rest at the start: zero velocity, resting muscles (the command may jump at 0+);
        # with gravity the start forces hold the arm (set per task in _run)
        for key in ("qd", "F", "Fd"):
            lo[key][0] = hi[key][0] = 0.0
        self.lbw, self.ubw = lay.join(lo), lay.join(hi)

    # ---------------------------------------------------------------- solve
    def initial_guess(self, task: Task, q_final: np.ndarray | None = None) -> np.ndarray:
        """Minimum-jerk joint path from ``task.q0`` to an IK posture at the target.

        Returns the decision vector; forces and commands follow from the inverse dynamics
        and the inverse muscle filter of that path.
        """
        lay = self.layout
        if q_final is None:
            q_final = end_posture(self.arm, task, self.balance)
        tau_n = np.linspace(0.0, 1.0, lay.nodes)
        T = task.duration
        s, sd, sdd = (min_jerk_profile(tau_n, d) / T**d for d in range(3))
        dq = q_final - task.q0
        q = task.q0 + s[:, None] * dq
        return self._guess(q, sd[:, None] * dq, sdd[:, None] * dq, tau_n * T)

    def _guess(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Decision vector of a joint path at the nodes (rad, rad/s, rad/s^2 at times t, s).

        Torques by inverse dynamics, split between each joint's muscle pair, and commands by
        the inverse muscle filter (clipped at 0).
        """
        arm, mus = self.arm, self.muscles
        tau = np.array(
            [np.array(arm.inverse_dynamics(q[k], qd[k], qdd[k])).ravel() for k in range(len(t))]
        )
        net = tau / np.asarray(mus.gains)
        force = np.zeros((len(t), 2 * arm.n))
        force[:, 0::2], force[:, 1::2] = np.maximum(net, 0), np.maximum(-net, 0)
        fd = np.gradient(force, t, axis=0)
        u = mus.te * mus.ta * np.gradient(fd, t, axis=0) + (mus.te + mus.ta) * fd + force
        parts = {"q": q, "qd": qd, "qdd": qdd, "F": force, "Fd": fd, "u": np.maximum(u, 0)}
        return self.layout.join(parts)

    def solve(
        self,
        task: Task,
        warm: np.ndarray | None = None,
        *,
        orientation: HandOrientation | None = None,
    ) -> tuple[Movement, np.ndarray]:
        """Solve one task; return the movement and the raw decision vector (for warm starts).

        ``orientation`` the asked end orientation, of the kind the synthesizer was built for
        (None without one): pre-checked by pose IK (an InputError at once for a pose the arm
        cannot take), a converged movement beyond its tolerance ``Orientation_Missed``.
        Never raises on solver failure: the returned movement's ``status`` says what happened.
        """
        if self.track_weight is not None:
            raise InputError("solve", "a tracking synthesizer", "track() for tracking")
        kind = None if orientation is None else orientation.kind
        if kind != self.orientation:
            raise InputError("orientation", kind, f"{self.orientation} (the synthesizer's)")
        q0 = self.arm.check_posture("q0", task.q0, self.settings.limit_margin)
        if self.balance is not None:
            self.balance.check_start(q0)
        if self.clearance is not None:
            self.clearance.check_start(q0, task.target)
        p = np.concatenate([q0, task.target, [task.duration]])
        q_final = None
        if orientation is not None:
            p = np.concatenate([p, orientation.parameters])
            q_final = require_pose(self.arm, task.target, orientation, "target", q0)
        if warm is None:
            warm = self.initial_guess(task, q_final)
        w, stats, cost, elapsed = self._run(warm, p)
        if self.settings.soft_limits > 0:  # the movement's cost is its effort alone
            cost = float(self._effort(w, p))
        movement = self._movement(task, w, stats, cost, elapsed)
        if (
            orientation is not None
            and movement.converged
            and orientation_error(self.arm, movement.q[-1], orientation) > orientation.tolerance_rad
        ):
            movement.status = "Orientation_Missed"
        return movement, w

    def track(self, q_ref: object, duration: float = 1.0) -> tuple[Movement, float]:
        """The least-effort commands that make the arm follow the joint path ``q_ref``.

        ``q_ref`` (J, n) rad at J = ``settings.samples`` equally spaced times over
        ``duration`` s, from rest at ``q_ref[0]``; the movement must end at rest with the
        hand at ``f(q_ref[-1])``, and follows q_ref up to the tracking term of the cost (see
        ``track_weight``). Returns the tracked movement, whose ``cost`` is its effort alone
        (integral of the squared commands), and the RMS tracking gap, rad.
        """
        if self.track_weight is None:
            raise InputError("track", "a reaching synthesizer", "one built with track_weight")
        arm, lay, st = self.arm, self.layout, self.settings
        q_ref = np.asarray(q_ref, dtype=float)
        if q_ref.shape != (st.samples, arm.n) or not np.all(np.isfinite(q_ref)):
            raise InputError(
                "q_ref", q_ref.shape, f"finite joint angles of shape ({st.samples}, {arm.n})"
            )
        task = Task(q_ref[0], arm.hand(q_ref[-1:])[0], duration)
        q0 = arm.check_posture("q_ref[0]", q_ref[0], st.limit_margin)
        t = np.linspace(0.0, duration, lay.nodes)
        ts = np.linspace(0.0, duration, st.samples)
        q = np.column_stack([np.interp(t, ts, q_ref[:, h]) for h in range(arm.n)])
        qd = np.gradient(q, t, axis=0)
        x0 = self._guess(q, qd, np.gradient(qd, t, axis=0), t)
        p = np.concatenate([q0, task.target, [duration], q.reshape(-1)])
        w, stats, _, elapsed = self._run(x0, p)
        v = lay.split(w)
        h = duration / st.intervals
        effort = float(h * np.sum(v["u"] ** 2, axis=1) @ self._quadrature())
        gap = float(np.sqrt(np.mean((v["q"] - q) ** 2)))
        return self._movement(task, w, stats, effort, elapsed), gap

    def _holding(self, torque: object) -> object:
        """Muscle forces (2n,) whose torques are ``torque`` (n,) N*m, numpy or CasADi.

        The least co-contraction, smoothed: x = torque / G is held by the agonist
        ((sqrt(x^2 + e^2) + x) / 2) and the antagonist ((sqrt(x^2 + e^2) - x) / 2), e =
        :data:`HOLD_SMOOTHING`, so that the forces are smooth in the posture.
        """
        gains = np.asarray(self.muscles.gains)
        numeric = isinstance(torque, np.ndarray)
        x = torque / (gains if numeric else ca.DM(gains))
        root = (x**2 + HOLD_SMOOTHING**2) ** 0.5
        ag, ant = (root + x) / 2, (root - x) / 2
        if numeric:
            return np.column_stack([ag, ant]).reshape(-1)
        return ca.reshape(ca.horzcat(ag, ant).T, -1, 1)

    def holding_forces(self, q0: np.ndarray) -> np.ndarray:
        """Muscle forces (2n,) that hold posture ``q0`` at rest: zero without gravity.

        With gravity the effort minimised is the command beyond these forces (the static
        effort is handled apart, Guigon's separation principle), and a movement starts with
        them (in equilibrium: no fall at t = 0).
        """
        if not self.arm.gravity:
            return np.zeros(2 * self.arm.n)
        return self._holding(self.arm.gravity_torque(q0))

    def _spline_limits(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The bounds (n,) rad of the spline's joint-limit rows for a start posture ``q0``.

        The limits with ``limit_margin`` and :data:`SPLINE_LIMIT_MARGIN` more, less where
        ``q0`` itself is nearer a limit than that (the start is a row point).
        """
        m = self.settings.limit_margin
        lower, upper = self.arm.lower + m, self.arm.upper - m
        lower = lower + np.minimum(SPLINE_LIMIT_MARGIN, np.maximum(q0 - lower, 0.0))
        upper = upper - np.minimum(SPLINE_LIMIT_MARGIN, np.maximum(upper - q0, 0.0))
        return lower, upper

    def _run(self, x0: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, dict, float, float]:
        """One Ipopt solve: the solution, Ipopt's stats, the cost and the wall time, s.

        The movement starts at rest in static equilibrium: with gravity, the muscle forces at
        t = 0 are :meth:`holding_forces` of the start posture (no fall at t = 0).
        """
        lbg, ubg = np.zeros(self.ng), np.zeros(self.ng)
        if self.balance is not None:
            rows = slice(self.equations, self.before_limits)
            lbg[rows], ubg[rows] = self.balance.margin, np.inf
            limits = slice(self.before_limits, self.before_clearance)
            points = (self.before_clearance - self.before_limits) // self.arm.n
            lower, upper = self._spline_limits(p[: self.arm.n])
            lbg[limits], ubg[limits] = np.tile(lower, points), np.tile(upper, points)
        if self.clearance is not None:
            lbg[self.before_clearance :] = self.clearance.lower
            ubg[self.before_clearance :] = np.inf
        lbw, ubw = self.lbw, self.ubw
        if self.arm.gravity:
            lbw, ubw = lbw.copy(), ubw.copy()
            at_start = self.layout.offsets["F"]  # node 0 comes first
            lbw[at_start] = ubw[at_start] = self.holding_forces(p[: self.arm.n])
        start = time.perf_counter()
        sol = self.solver(x0=x0, p=p, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        elapsed = time.perf_counter() - start
        return np.array(sol["x"]).ravel(), self.solver.stats(), float(sol["f"]), elapsed

    def _samples(self, w: np.ndarray, duration: float) -> tuple[np.ndarray, ...]:
        """q, q', T and u of the solution ``w`` of a ``duration`` s task at the J sample times.

        Trapezoidal: the samples are nodes. Hermite-Simpson: on interval k, at fraction s of
        it, the states follow their cubic Hermite polynomials (end values and rates: the
        polynomial the collocation constraints impose, exact at the nodes and midpoints) and u
        the quadratic through its node, midpoint and node values, clipped at 0 (it dips below
        between points next to an active bound u = 0).
        """
        v, st = self.layout.split(w), self.settings
        if st.scheme == "trapezoidal":
            every = st.intervals // (st.samples - 1)
            return tuple(v[key][::every] for key in ("q", "qd", "F", "u"))
        values, rates = self._sample_weights()
        h = duration / st.intervals

        def cubic(x: np.ndarray, rate: np.ndarray) -> np.ndarray:
            return values @ x + h * (rates @ rate)

        k, rem = np.divmod(np.arange(st.samples) * st.intervals, st.samples - 1)
        k[-1], rem[-1] = st.intervals - 1, st.samples - 1  # the end of the last interval
        s = (rem / (st.samples - 1))[:, None]
        a, m, c = 2 * k, 2 * k + 1, 2 * k + 2
        u = (2 * s - 1) * (s - 1) * v["u"][a] + 4 * s * (1 - s) * v["u"][m]
        u += s * (2 * s - 1) * v["u"][c]
        states = cubic(v["q"], v["qd"]), cubic(v["qd"], v["qdd"]), cubic(v["F"], v["Fd"])
        return *states, np.maximum(u, 0.0)

    def _sample_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """The samples as linear maps (J, points) of the points' states and rates.

        A sample is ``values @ x + h * (rates @ x')`` (h the interval, s): trapezoidal, the
        node it is; Hermite-Simpson, the cubic Hermite polynomial of its interval (see
        :meth:`_samples`).
        """
        st, points = self.settings, self.layout.nodes
        values, rates = np.zeros((st.samples, points)), np.zeros((st.samples, points))
        if st.scheme == "trapezoidal":
            every = st.intervals // (st.samples - 1)
            values[np.arange(st.samples), np.arange(0, points, every)] = 1.0
            return values, rates
        k, rem = np.divmod(np.arange(st.samples) * st.intervals, st.samples - 1)
        k[-1], rem[-1] = st.intervals - 1, st.samples - 1  # the end of the last interval
        s, j = rem / (st.samples - 1), np.arange(st.samples)
        a, c = 2 * k, 2 * k + 2
        values[j, a], rates[j, a] = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        values[j, c], rates[j, c] = 3 * s**2 - 2 * s**3, s**3 - s**2
        return values, rates

    def _sample_angles(self, v: dict[str, ca.MX], h: ca.MX) -> ca.MX:
        """The movement's joint-angle samples (n, J) rad of the NLP's points, h the interval."""
        values, rates = self._sample_weights()
        q = v["q"] @ ca.sparsify(ca.DM(values.T))
        if self.settings.scheme == "trapezoidal":
            return q
        return q + h * (v["qd"] @ ca.sparsify(ca.DM(rates.T)))

    def _movement(
        self, task: Task, w: np.ndarray, stats: dict, cost: float, elapsed: float
    ) -> Movement:
        q, qd, force, u = self._samples(w, task.duration)
        hand = self.arm.hand(q)
        error = float(np.linalg.norm(hand[-1] - task.target))
        status = str(stats["return_status"])
        if status in CONVERGED_STATUSES and error > self.settings.final_tol_m:
            status = "Target_Missed"
        balance = None
        if self.balance is not None:
            report = self.balance.report(np.linspace(0.0, task.duration, len(q)), q)
            balance = report.to_dict()
            if status in CONVERGED_STATUSES and not report.ok:
                status = "Unbalanced"
        clearance = None
        if self.clearance is not None:
            clearance, clear = self.clearance.report(q)
            if status in CONVERGED_STATUSES and not clear:
                status = MISSED
        return Movement(
            task=task,
            t=np.linspace(0.0, task.duration, self.settings.samples),
            q=q,
            qd=qd,
            u=u,
            force=force,
            hand=hand,
            status=status,
            iterations=int(stats["iter_count"]),
            cost=cost,
            solve_s=elapsed,
            final_error_m=error,
            balance=balance,
            clearance=clearance,
        )
