"""Benchmark the OCP solve: primopt's Synthesizer against a naive CasADi Opti/MX baseline.

Both solve the same tasks (paper grid, from the rest posture) of the same problem (same
transcription, same muscles) in the same process; the baseline is what a CasADi user writes
first: ``casadi.Opti`` with MX expressions and Ipopt's default options, rebuilt and cold
started for every task. primopt runs twice, uncompiled and compiled (``OCPSettings.compile``,
the compile timed as ``compile_s``; a warm ``$PRIMOPT_CACHE`` skips it), interleaved task by
task; the ratio column is baseline / compiled. Prints a table and one JSON line.

The baseline is capped at 1000 iterations or 120 s per task (then counted as failed).

Usage: ``python scripts/bench_synthesis.py [--tasks N] [--samples J] [--no-compile]``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import casadi as ca
import numpy as np

from primopt.movement import Task
from primopt.synthesis import OCPSettings, SynthesisConfig, Synthesizer
from primopt.tasks import REST_POSTURE, grid, make_plan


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=8, help="number of tasks [8]")
    parser.add_argument("--samples", type=int, default=100, help="samples J [100]")
    parser.add_argument(
        "--no-compile", action="store_true", help="leave out the compiled NLP (no gcc needed)"
    )
    args = parser.parse_args()
    result = bench(args.tasks, args.samples, compile=not args.no_compile)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
