"""Benchmark the OCP solve: primopt's Synthesizer against a naive CasADi Opti/MX baseline.

Both solve the same tasks (paper grid, from the rest posture) of the same problem (same
transcription, same muscles) in the same process; the baseline is what a CasADi user writes
first: ``casadi.Opti`` with MX expressions and Ipopt's default options, rebuilt and cold
started for every task. primopt runs twice, uncompiled and compiled (``OCPSettings.compile``,
the compile timed as ``compile_s``; a warm ``$PRIMOPT_CACHE`` skips it), interleaved task by
task; the ratio column is baseline / compiled. Prints a table and one JSON line.

The baseline is capped at 1000 iterations or 120 s per task (then counted as failed).

``--compare NAME:OPT=VALUE,...`` (repeatable) measures Ipopt option sets instead: the tasks go
from the final posture of a rest -> point movement to every other grid point in a serpentine
order (each target next to the previous one), solved compiled with the default settings and
with each option set (added to the defaults, a repeated name overrides) interleaved task by
task, CPU time, and once with ``tol = 1e-12`` as the reference of the optimum. ``--warm``
adds a variant that starts each task from the previous task's solution and multipliers
(Ipopt's ``warm_start_init_point``), the neighbour's in a build. ``--fatrop`` adds fatrop, a
stage-structured interior-point solver (Riccati recursion instead of a sparse LDL^T of the
whole KKT matrix), on the same NLP written stage by stage (:class:`StageForm`), and Ipopt on
that stage form ("ipopt st"), compiled, from the same initial guesses. Costs are compared
with the default's (relative) and with the reference's, joint paths by their largest
difference (rad).

Usage: ``python scripts/bench_synthesis.py [--tasks N] [--samples J] [--no-compile]
[--compare NAME:OPT=VALUE,... ...] [--warm] [--fatrop] [--starts P,...]``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from dataclasses import replace

import casadi as ca
import numpy as np

from primopt import codegen
from primopt.movement import Task
from primopt.synthesis.ocp import CFLAGS, OCPSettings, SynthesisConfig, Synthesizer
from primopt.tasks.grids import REST_POSTURE, grid
from primopt.tasks.sequence import make_plan

#: Ipopt warm start of ``--warm``: from the neighbour's primal-dual point, at a small barrier.
WARM_OPTIONS = (
    ("warm_start_init_point", "yes"),
    ("mu_init", 1e-3),
    ("warm_start_bound_push", 1e-3),
    ("warm_start_mult_bound_push", 1e-3),
    ("warm_start_slack_bound_push", 1e-3),
)


class StageForm:
    """The trapezoidal reaching NLP of ``syn`` stage by stage, for fatrop's structure detection.

    fatrop wants x_{k+1} - F(x_k, u_k) = 0 between stages; the trapezoid ties node k + 1 to the
    controls w_{k+1} = (q'', u) of node k + 1 too. The state of stage k is therefore the
    half-step state s_k = x_k - h/2 f(x_k, w_k) (x = q, q', T, T' and f its rates, linear), its
    controls w_k: x_k is linear in (s_k, w_k), and the trapezoid x_{k+1} - h/2 f_{k+1} = x_k +
    h/2 f_k reads s_{k+1} = x_k + h/2 f_k. The same NLP after a linear change of variables (36
    states, 18 controls per stage); the start at rest and the joint limits become stage
    constraints. Without gravity and soft limits (the defaults) only. ``solver``: ``fatrop``
    (structure detection on) or ``ipopt`` (with the synthesizer's options).
    """

    def __init__(self, syn: Synthesizer, *, solver: str = "fatrop", compile: bool = True) -> None:
        arm, st = syn.arm, syn.settings
        if st.scheme != "trapezoidal" or arm.gravity or st.soft_limits or syn.track_weight:
            raise ValueError("the stage form covers trapezoidal reaching without gravity only")
        self.syn, n, self.intervals = syn, arm.n, st.intervals
        self.ns, self.nw, nodes = 6 * n, 3 * n, st.intervals + 1
        s, w, h = ca.SX.sym("s", self.ns), ca.SX.sym("w", self.nw), ca.SX.sym("h")
        node = ca.Function("stage_node", [s, w, h], list(self._node(s, w, h / 2)))
        z = ca.MX.sym("z", (self.ns + self.nw) * nodes)
        p = ca.MX.sym("p", n + 4)  # q0, target, T
        zs = ca.reshape(z, self.ns + self.nw, nodes)
        dyn, q, qd, force, rate, accel, ahead = node.map(nodes)(
            zs[: self.ns, :], zs[self.ns :, :], p[n + 3] / st.intervals
        )
        qdd, u = zs[self.ns : self.ns + n, :], zs[self.ns + n :, :]
        gap = zs[: self.ns, 1:] - ahead[:, :-1]  # s_{k+1} - (x_k + h/2 f_k)
        path = ca.vertcat(dyn, q)  # dynamics = 0, joint limits
        start = ca.vertcat(q[:, 0] - p[:n], qd[:, 0], force[:, 0], rate[:, 0])
        end = ca.vertcat(arm.fk(q[:, -1]) - p[n : n + 3], qd[:, -1], qdd[:, -1])
        end = ca.vertcat(end, rate[:, -1], accel[:, -1])
        g = ca.vertcat(gap[:, 0], path[:, 0], start)
        g = ca.vertcat(g, ca.vec(ca.vertcat(gap[:, 1:], path[:, 1:-1])), path[:, -1], end)
        weights = ca.DM(syn._quadrature())
        cost = p[n + 3] / st.intervals * ca.dot(ca.sum1(u**2).T, weights)
        # only the gaps count as equalities for the structure detection; fatrop itself takes
        # the rows with lbg == ubg as equalities
        gaps = [True] * self.ns
        equality = gaps + [False] * (8 * n) + (gaps + [False] * 2 * n) * (nodes - 2)
        equality += [False] * (2 * n + int(end.shape[0]))
        limits = (
            [np.zeros(n), arm.lower + st.limit_margin],
            [np.zeros(n), arm.upper - st.limit_margin],
        )
        self.lbg, self.ubg = (
            np.concatenate(
                [np.zeros(self.ns), *lim, np.zeros(6 * n)]
                + [np.zeros(self.ns), *lim] * (nodes - 2)
                + [*lim, np.zeros(int(end.shape[0]))]
            )
            for lim in limits
        )
        self.lbx = np.tile(np.r_[np.full(self.ns + n, -np.inf), np.zeros(2 * n)], nodes)
        self.ubx = np.full_like(self.lbx, np.inf)
        nlp = {"x": z, "p": p, "f": cost, "g": g}
        if solver == "fatrop":
            fatrop = {"tol": st.tol, "max_iter": st.max_iter, "print_level": 0}
            opts = {"structure_detection": "auto", "equality": equality, "fatrop": fatrop}
        else:
            opts = {"ipopt.tol": st.tol, "ipopt.max_iter": st.max_iter, "ipopt.print_level": 0}
            opts |= {"ipopt.sb": "yes", **{f"ipopt.{k}": v for k, v in st.ipopt}}
        opts["print_time"] = False
        self.solver = ca.nlpsol("reach_stages", solver, nlp, opts)
        self.node = node.map(nodes)
        if compile:
            functions = [self.solver.oracle()]
            functions += [self.solver.get_function(f) for f in self.solver.get_function()]
            oracle = ca.Function("nlp", [z, p], [cost, g])
            text = f"{ca.__version__} {CFLAGS} {solver} {oracle.serialize()}"
            name = f"reach_stages_{hashlib.sha256(text.encode()).hexdigest()[:24]}"
            library = codegen.library(name, functions, what="the stage form", cflags=CFLAGS)
            if library is not None:
                self.solver = ca.nlpsol("reach_stages", solver, library, opts)

    def _node(self, s: ca.SX, w: ca.SX, a: ca.SX) -> tuple[ca.SX, ...]:
        """Dynamics residual, q, q', T, T', T'' and s of the next stage, at half-interval a."""
        arm, mus, n = self.syn.arm, self.syn.muscles, self.syn.arm.n
        qdd, u = w[:n], w[n:]
        qd = s[n : 2 * n] + a * qdd
        q = s[:n] + a * qd
        # T - a T' = s_T and T' - a T''(u, T, T') = s_T', solved for T and T'
        k, c = 1.0 / (mus.te * mus.ta), mus.te + mus.ta
        rate = (s[4 * n :] + a * k * (u - s[2 * n : 4 * n])) / (1 + a * k * c + a * a * k)
        force = s[2 * n : 4 * n] + a * rate
        accel = mus.force_acceleration(u, force, rate)
        dyn = arm.inverse_dynamics(q, qd, qdd) - ca.DM(mus.torque_matrix()) @ force
        ahead = ca.vertcat(q + a * qd, qd + a * qdd, force + a * rate, rate + a * accel)
        return dyn, q, qd, force, rate, accel, ahead

    def to_stages(self, w: np.ndarray, duration: float) -> np.ndarray:
        """A decision vector of the synthesizer in the stage form."""
        v, a = self.syn.layout.split(w), duration / self.intervals / 2
        accel = self.syn.muscles.force_acceleration(v["u"], v["F"], v["Fd"])
        s = [
            v["q"] - a * v["qd"],
            v["qd"] - a * v["qdd"],
            v["F"] - a * v["Fd"],
            v["Fd"] - a * accel,
        ]
        return np.hstack([*s, v["qdd"], v["u"]]).ravel()

    def from_stages(self, z: np.ndarray, duration: float) -> np.ndarray:
        """A stage-form vector in the synthesizer's decision vector."""
        zs = z.reshape(-1, self.ns + self.nw)
        out = self.node(zs[:, : self.ns].T, zs[:, self.ns :].T, duration / self.intervals)
        q, qd, force, rate = (np.array(x).T for x in out[1:5])
        n = self.syn.arm.n
        w = zs[:, self.ns :]
        parts = {"q": q, "qd": qd, "qdd": w[:, :n], "F": force, "Fd": rate, "u": w[:, n:]}
        return self.syn.layout.join(parts)

    def solve(self, task: Task, x0: np.ndarray) -> dict:
        """One solve from ``x0`` (the synthesizer's layout): as :func:`_ipopt`."""
        p = np.concatenate([task.q0, task.target, [task.duration]])
        args = {"x0": self.to_stages(x0, task.duration), "p": p, "lbx": self.lbx}
        args |= {"ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}
        start = time.process_time()
        sol = self.solver(**args)
        cpu = time.process_time() - start
        stats = self.solver.stats()
        x = self.from_stages(np.array(sol["x"]).ravel(), task.duration)
        return {
            "cpu": cpu,
            "it": int(stats["iter_count"]),
            "cost": float(sol["f"]),
            "ok": bool(stats["success"]),
            "x": x,
        }


def opti_baseline(syn: Synthesizer, task: Task) -> tuple[float, float, int, bool]:
    """Build and solve ``task`` with casadi.Opti/MX; return (seconds, cost, iterations, ok)."""
    arm, mus, n = syn.arm, syn.muscles, syn.arm.n
    nodes, h = syn.layout.nodes, task.duration / syn.settings.intervals
    start = time.perf_counter()
    opti = ca.Opti()
    q, qd, qdd = (opti.variable(n, nodes) for _ in range(3))
    force, rate, u = (opti.variable(2 * n, nodes) for _ in range(3))
    b = ca.DM(mus.torque_matrix())
    acc = mus.force_acceleration(u, force, rate)
    for k in range(nodes):
        opti.subject_to(arm.inverse_dynamics(q[:, k], qd[:, k], qdd[:, k]) == b @ force[:, k])
        opti.subject_to(opti.bounded(arm.lower, q[:, k], arm.upper))
        opti.subject_to(u[:, k] >= 0)
    for k in range(nodes - 1):
        x0 = ca.vertcat(q[:, k], qd[:, k], force[:, k], rate[:, k])
        x1 = ca.vertcat(q[:, k + 1], qd[:, k + 1], force[:, k + 1], rate[:, k + 1])
        f0 = ca.vertcat(qd[:, k], qdd[:, k], rate[:, k], acc[:, k])
        f1 = ca.vertcat(qd[:, k + 1], qdd[:, k + 1], rate[:, k + 1], acc[:, k + 1])
        opti.subject_to(x1 - x0 == 0.5 * h * (f0 + f1))
    opti.subject_to(q[:, 0] == task.q0)
    for var in (qd, force, rate):  # at rest; u(0) is free
        opti.subject_to(var[:, 0] == 0)
    opti.subject_to(arm.fk(q[:, -1]) == task.target)
    for expr in (qd[:, -1], qdd[:, -1], rate[:, -1], acc[:, -1]):
        opti.subject_to(expr == 0)
    w = np.ones(nodes)
    w[[0, -1]] = 0.5
    opti.minimize(h * ca.sum2(ca.sum1(u**2) * ca.DM(w).T))
    opti.set_initial(q, np.repeat(task.q0[:, None], nodes, axis=1))
    ipopt = {"print_level": 0, "sb": "yes", "max_iter": 1000, "max_wall_time": 120.0}
    opti.solver("ipopt", {"print_time": False}, ipopt)
    try:
        sol = opti.solve()
        cost, ok = float(sol.value(opti.f)), True
    except RuntimeError:
        cost, ok = float(opti.debug.value(opti.f)), False
    iters = int(opti.stats()["iter_count"])
    return time.perf_counter() - start, cost, iters, ok


def bench(tasks: int, samples: int = 100, compile: bool = False) -> dict[str, object]:
    """Solve ``tasks`` paper-grid tasks both ways at J = ``samples``; return the figures.

    ``compile``: also solve them compiled (else the compiled column repeats the uncompiled).
    """
    config = SynthesisConfig(settings=OCPSettings(samples=samples))
    arm = config.arm()
    muscles = config.resolved_muscles(arm)
    t0 = time.perf_counter()
    syn = Synthesizer(arm, muscles, config.settings)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    fast = Synthesizer(arm, muscles, replace(config.settings, compile=True)) if compile else syn
    compile_s = time.perf_counter() - t0 if compile else 0.0
    plan = make_plan(grid("paper"), "pairs", REST_POSTURE)
    picks = np.linspace(0, len(plan.grid_points) - 1, tasks).round().astype(int)
    rows = []
    for i in picks:
        task = plan.task(int(i), REST_POSTURE)
        mv, _ = syn.solve(task)
        cm = fast.solve(task)[0] if compile else mv
        base_s, base_cost, base_it, base_ok = opti_baseline(syn, task)
        rows.append(
            (
                int(i),
                mv.solve_s,
                mv.iterations,
                mv.converged,
                mv.cost,
                mv.final_error_m,
                base_s,
                base_it,
                base_ok,
                base_cost,
                cm.solve_s,
                abs(cm.cost - mv.cost) / mv.cost,
            )
        )
    print(
        f"{'task':>4} {'primopt s':>9} {'compiled':>8} {'it':>4} {'ok':>3} {'cost':>9} "
        f"{'err mm':>8} {'opti s':>8} {'it':>4} {'ok':>3} {'cost':>9} {'ratio':>6}"
    )
    for r in rows:
        print(
            f"{r[0]:4d} {r[1]:9.3f} {r[10]:8.3f} {r[2]:4d} {r[3]!s:>3.1} {r[4]:9.4f} "
            f"{r[5] * 1e3:8.5f} {r[6]:8.3f} {r[7]:4d} {r[8]!s:>3.1} {r[9]:9.4f} "
            f"{r[6] / r[10]:6.1f}"
        )
    ours = np.array([r[1] for r in rows])
    comp = np.array([r[10] for r in rows])
    base = np.array([r[6] for r in rows])
    return {
        "bench": "synthesis",
        "tasks": len(rows),
        "samples": samples,
        "build_s": build_s,
        "compile_s": compile_s,
        "compiled": fast.compiled is not None,
        "primopt_median_s": float(np.median(ours)),
        "primopt_max_s": float(ours.max()),
        "compiled_median_s": float(np.median(comp)),
        "compiled_max_s": float(comp.max()),
        "compiled_max_cost_rel_diff": float(max(r[11] for r in rows)),
        "primopt_converged": int(sum(r[3] for r in rows)),
        "final_error_max_m": float(max(r[5] for r in rows)),
        "baseline_median_s": float(np.median(base)),
        "baseline_converged": int(sum(r[8] for r in rows)),
        "median_ratio": float(np.median(base / comp)),
        "max_cost_rel_diff": float(max(abs(r[4] - r[9]) / r[4] for r in rows if r[8])),
    }


def option_set(text: str) -> tuple[str, tuple[tuple[str, object], ...]]:
    """``NAME:OPT=VALUE,...`` as (name, Ipopt options); numbers become int or float."""
    name, colon, body = text.partition(":")
    pairs = [item.partition("=") for item in body.split(",")]
    if not (name and colon and all(key and sep for key, sep, _ in pairs)):
        raise ValueError(f"--compare {text!r}: expected NAME:OPT=VALUE,...")
    return name, tuple((key, _number(value)) for key, _, value in pairs)


def _number(value: str) -> object:
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value


def serpentine(points: int, per_row: int = 4) -> list[int]:
    """Grid point numbers in an order where each is next to the previous one (rows of 4)."""
    rows = [list(range(r, min(r + per_row, points))) for r in range(0, points, per_row)]
    planes = [rows[i : i + per_row] for i in range(0, len(rows), per_row)]
    order: list[int] = []
    for k, plane in enumerate(planes):
        for row in plane if k % 2 == 0 else plane[::-1]:
            order += row if (len(order) // per_row) % 2 == 0 else row[::-1]
    return order


def _ipopt(syn: Synthesizer, task: Task, x0: np.ndarray, lam: tuple | None) -> dict:
    """One solve from ``x0`` (and multipliers ``lam``): CPU s, iterations, cost, the point."""
    p = np.concatenate([task.q0, task.target, [task.duration]])
    zeros = np.zeros(syn.ng)
    args = {"x0": x0, "p": p, "lbx": syn.lbw, "ubx": syn.ubw, "lbg": zeros, "ubg": zeros}
    if lam is not None:
        args |= {"lam_x0": lam[0], "lam_g0": lam[1]}
    start = time.process_time()
    sol = syn.solver(**args)
    cpu = time.process_time() - start
    stats = syn.solver.stats()
    return {
        "cpu": cpu,
        "it": int(stats["iter_count"]),
        "cost": float(sol["f"]),
        "ok": bool(stats["success"]),
        "x": np.array(sol["x"]).ravel(),
        "lam": (np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()),
    }


def compare(
    variants: dict[str, tuple[tuple[str, object], ...]],
    starts: list[int],
    *,
    warm: bool = False,
    fatrop: bool = False,
    samples: int = 100,
) -> dict[str, object]:
    """Option sets (and fatrop) against the defaults on the movements from the points ``starts``."""
    config = SynthesisConfig(settings=OCPSettings(samples=samples, compile=True))
    arm, settings = config.arm(), config.settings
    muscles = config.resolved_muscles(arm)

    def synth(extra: tuple = (), **changes: object) -> Synthesizer:
        return Synthesizer(arm, muscles, replace(settings, ipopt=settings.ipopt + extra, **changes))

    default, reference = synth(), synth(tol=1e-12)
    solvers: dict[str, Synthesizer | StageForm] = {n: synth(x) for n, x in variants.items()}
    if warm:
        solvers["warm"] = synth(WARM_OPTIONS)
    if fatrop:
        solvers["fatrop"] = StageForm(default)
        solvers["ipopt st"] = StageForm(default, solver="ipopt")
    points = grid("paper").points
    rows: dict[str, list[dict]] = {name: [] for name in ["default", *solvers]}
    for s in starts:
        q0 = default.solve(Task(REST_POSTURE, points[s], 1.0))[0].q[-1]
        previous = None
        for j in [j for j in serpentine(len(points)) if j != s]:
            task = Task(q0, points[j], 1.0)
            x0 = default.initial_guess(task)
            best = _ipopt(reference, task, x0, None)
            base = _ipopt(default, task, x0, None)
            base |= {"ratio": 1.0, "d_ref": _rel(base["cost"], best["cost"])}
            rows["default"].append(base | {"dq_ref": _gap(default, base, best)})
            for name, syn in solvers.items():
                warm_now = name == "warm" and previous is not None
                guess = (previous["x"], previous["lam"]) if warm_now else (x0, None)
                r = syn.solve(task, x0) if isinstance(syn, StageForm) else _ipopt(syn, task, *guess)
                r |= {"ratio": r["cpu"] / base["cpu"], "d_ref": _rel(r["cost"], best["cost"])}
                r |= {"dq_ref": _gap(default, r, best), "dq_default": _gap(default, r, base)}
                rows[name].append(r | {"d_default": _rel(r["cost"], base["cost"])})
                if name == "warm":
                    previous = r
    table = {name: _summary(r) for name, r in rows.items()}
    print(
        f"{'variant':>10} {'CPU s':>7} {'ratio':>6} {'it':>5} {'d default':>9} {'d ref':>9} "
        f"{'dq def':>8} {'dq ref':>8} fail"
    )
    for name, t in table.items():
        print(
            f"{name:>10} {t['cpu_median_s']:7.3f} {t['ratio_median']:6.3f} "
            f"{t['iterations_median']:5.1f} {t['cost_rel_diff_default_max']:9.1e} "
            f"{t['cost_rel_diff_ref_max']:9.1e} {t['joint_gap_default_max_rad']:8.1e} "
            f"{t['joint_gap_ref_max_rad']:8.1e} {t['failed']:4d}"
        )
    return {"bench": "synthesis_options", "starts": starts, "tasks": len(rows["default"]), **table}


def _rel(cost: float, ref: float) -> float:
    return abs(cost - ref) / abs(ref)


def _gap(syn: Synthesizer, a: dict, b: dict) -> float:
    """Largest difference of the joint paths of two solves, rad."""
    return float(np.abs(syn.layout.split(a["x"])["q"] - syn.layout.split(b["x"])["q"]).max())


def _summary(rows: list[dict]) -> dict[str, float]:
    return {
        "cpu_median_s": float(np.median([r["cpu"] for r in rows])),
        "ratio_median": float(np.median([r["ratio"] for r in rows])),
        "ratio_mean": float(np.mean([r["ratio"] for r in rows])),
        "iterations_median": float(np.median([r["it"] for r in rows])),
        "iterations_max": int(max(r["it"] for r in rows)),
        "cost_rel_diff_default_max": float(max(r.get("d_default", 0.0) for r in rows)),
        "cost_rel_diff_default_over_1e-6": int(sum(r.get("d_default", 0.0) > 1e-6 for r in rows)),
        "cost_rel_diff_ref_max": float(max(r["d_ref"] for r in rows)),
        "cost_rel_diff_ref_over_1e-6": int(sum(r["d_ref"] > 1e-6 for r in rows)),
        "joint_gap_default_max_rad": float(max(r.get("dq_default", 0.0) for r in rows)),
        "joint_gap_ref_max_rad": float(max(r["dq_ref"] for r in rows)),
        "failed": int(sum(not r["ok"] for r in rows)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=8, help="number of tasks [8]")
    parser.add_argument("--samples", type=int, default=100, help="samples J [100]")
    parser.add_argument(
        "--no-compile", action="store_true", help="leave out the compiled NLP (no gcc needed)"
    )
    parser.add_argument(
        "--compare",
        action="append",
        default=[],
        metavar="NAME:OPT=VALUE,...",
        help="an Ipopt option set to compare with the defaults (repeatable)",
    )
    parser.add_argument(
        "--warm", action="store_true", help="compare warm starts from the previous task"
    )
    parser.add_argument(
        "--fatrop", action="store_true", help="compare fatrop (and Ipopt) on the NLP's stage form"
    )
    parser.add_argument(
        "--starts", default="5", help="grid points P,... whose movements --compare solves [5]"
    )
    args = parser.parse_args()
    if args.compare or args.warm or args.fatrop:
        try:
            variants = dict(option_set(text) for text in args.compare)
            starts = [int(p) for p in args.starts.split(",")]
        except ValueError as error:
            parser.error(str(error))
        points = len(grid("paper").points)
        if not all(0 <= p < points for p in starts):
            parser.error(f"--starts {args.starts!r}: grid points in [0, {points})")
        result = compare(variants, starts, warm=args.warm, fatrop=args.fatrop, samples=args.samples)
    else:
        result = bench(args.tasks, args.samples, compile=not args.no_compile)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
