"""Reach-query benchmark on the paper protocol: the GN solver against the Ipopt reference.

Queries: a target = a ``paper`` grid point shifted uniformly in +-10 cm per axis; a start =
a database start posture plus uniform +-5 deg per joint, clipped into the limits. Every query
is solved by every solver in the same process (interleaved), per objective and with/without
the terminal constraint. Prints a table and one JSON line. With ``--promp``, the ProMP
baseline (``primopt.reach.baselines.ProMPBaseline``, conditioned on q0 and an IK goal posture, its
time including the IK) generates each query too, interleaved, and each row reports the
solver's median and p95 time over ProMP's median on the same tasks.

    python scripts/bench_reach.py --database out/paper.h5 \
        --primitives out/primitives.h5 --tasks 200 --k 20
"""

from __future__ import annotations

import argparse
import json
import time
from itertools import product

import numpy as np

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import PrimoptError
from primopt.paper.table1 import paper_queries
from primopt.primitives import load_primitives
from primopt.reach.baselines import ProMPBaseline
from primopt.reach.reacher import Reacher, ReachSettings


def summary(results: list) -> dict[str, float]:
    final = np.array([r.final_error_m for r in results]) * 1e3
    ms = np.array([r.solve_ms for r in results])
    return {
        "final_mm_mean": float(np.mean(final)),
        "final_mm_max": float(np.max(final)),
        "ms_median": float(np.median(ms)),
        "ms_p95": float(np.percentile(ms, 95)),
        "ms_max": float(np.max(ms)),
        "iter_median": float(np.median([r.iterations for r in results])),
        "ok": sum(r.status == "ok" for r in results),
        "infeasible": sum(r.status == "infeasible" for r in results),
        "failed": sum(r.status == "failed" for r in results),
        "min_margin_rad": float(min(r.joint_limit_margin_rad for r in results)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--database", required=True, help="the database the starts come from")
    ap.add_argument("--primitives", required=True, help="primitives of that database")
    ap.add_argument("--tasks", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--k", type=int, nargs="+", default=[20])
    ap.add_argument("--objective", nargs="+", default=["paper", "squared"])
    ap.add_argument("--exact", nargs="+", default=["yes", "no"], choices=["yes", "no"])
    ap.add_argument("--solver", nargs="+", default=["gn", "ipopt"])
    ap.add_argument("--prior", nargs="+", default=["task", "none"], choices=["task", "none"])
    ap.add_argument("--promp", action="store_true", help="time the ProMP baseline too")
    args = ap.parse_args()
    arm = ArmModel.bundled()
    prims = load_primitives(args.primitives)
    db = read_database(args.database)
    qs = paper_queries(db, arm, args.tasks, np.random.default_rng(args.seed))
    promp = ProMPBaseline.from_database(db) if args.promp else None
    rows = []
    for k, objective, exact, prior in product(args.k, args.objective, args.exact, args.prior):
        reachers = {}
        for solver in args.solver:
            t = time.perf_counter()
            settings = ReachSettings(
                k=k, objective=objective, exact_target=exact == "yes", solver=solver, prior=prior
            )
            reachers[solver] = Reacher(arm, prims, settings)
            print(
                f"# built {solver} K={k} {objective} exact={exact} prior={prior}: "
                f"{time.perf_counter() - t:.2f} s",
                flush=True,
            )
        results = {s: [] for s in args.solver}
        promp_ms = []
        for q0, target in qs:
            for s, reacher in reachers.items():
                results[s].append(reacher.solve(q0, target))
            if promp is not None:
                t = time.perf_counter()
                try:
                    promp.generate(arm, q0, target)
                except PrimoptError:  # its IK did not converge: timed all the same
                    pass
                promp_ms.append(1e3 * (time.perf_counter() - t))
        gn, ip = results.get("gn"), results.get("ipopt")
        for s in args.solver:
            row = {"k": k, "objective": objective, "exact": exact, "prior": prior, "solver": s}
            row.update(summary(results[s]))
            if promp_ms:
                row["promp_ms_median"] = float(np.median(promp_ms))
                row["ms_median_over_promp"] = row["ms_median"] / row["promp_ms_median"]
                row["ms_p95_over_median"] = row["ms_p95"] / row["ms_median"]
            if gn and ip:
                ratio = [a.solve_ms / b.solve_ms for a, b in zip(ip, gn, strict=True)]
                row["ipopt_over_gn_median"] = float(np.median(ratio))
                both = [
                    (a.cost + a.prior_cost, b.cost + b.prior_cost)
                    for a, b in zip(gn, ip, strict=True)
                    if a.status == b.status == "ok"
                ]
                rel = [(a - b) / abs(b) for a, b in both]
                row["cost_rel_gn_minus_ipopt_median"] = float(np.median(rel)) if rel else None
                row["cost_rel_gn_minus_ipopt_max"] = float(np.max(rel)) if rel else None
                row["gn_worse_1e-6"] = int(sum(r > 1e-6 for r in rel))
                row["status_mismatch"] = int(
                    sum(a.status != b.status for a, b in zip(gn, ip, strict=True))
                )
            rows.append(row)
    head = (
        f"{'K':>3} {'objective':<8} {'exact':<5} {'prior':<5} {'solver':<6} {'final mm mean':>13} "
        f"{'max':>9} {'ms med':>7} {'p95':>7} {'max':>7} {'it':>5} {'ok/inf/fail':>12} "
        f"{'ip/gn':>6} {'dcost med':>10} {'dcost max':>10}"
    )
    print(head)
    for r in rows:
        ratio = r.get("ipopt_over_gn_median")
        dmed, dmax = r.get("cost_rel_gn_minus_ipopt_median"), r.get("cost_rel_gn_minus_ipopt_max")
        print(
            f"{r['k']:>3} {r['objective']:<8} {r['exact']:<5} {r['prior']:<5} {r['solver']:<6} "
            f"{r['final_mm_mean']:>13.2e} {r['final_mm_max']:>9.2e} {r['ms_median']:>7.2f} "
            f"{r['ms_p95']:>7.2f} {r['ms_max']:>7.1f} {r['iter_median']:>5.0f} "
            f"{r['ok']:>4}/{r['infeasible']}/{r['failed']:<3} "
            f"{'' if ratio is None else f'{ratio:.1f}':>6} "
            f"{'' if dmed is None else f'{dmed:.1e}':>10} "
            f"{'' if dmax is None else f'{dmax:.1e}':>10}"
        )
    for r in rows:
        if "promp_ms_median" in r:
            print(
                f"# {r['solver']} {r['objective']} exact={r['exact']} prior={r['prior']}: "
                f"median {r['ms_median']:.2f} ms = {r['ms_median_over_promp']:.2f} x ProMP's "
                f"{r['promp_ms_median']:.2f} ms; p95 = {r['ms_p95_over_median']:.2f} x median"
            )
    print(json.dumps({"tasks": args.tasks, "seed": args.seed, "rows": rows}))


if __name__ == "__main__":
    main()
