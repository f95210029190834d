"""Human-likeness benchmark: generated movements against the energy-optimal ones, with baselines.

Held-out queries of the paper's protocol (``primopt.paper.table1.paper_queries``: grid targets
shifted +-10 cm, database starts +-5 deg). For each query the reference is the lowest-cost
solution of a multi-start solve of the reaching OCP (``primopt synthesize``), and every method
generates a movement in the same process:

- ``reach``: our default (GN, the paper's objective plus the learned weight prior);
- ``reach-prior-path``: the same with the prior mean's hand path as the reference
  (``--reference prior``) instead of the minimum-jerk straight line;
- ``reach-paper``: the paper's objective alone (GN, ``--prior none``);
- ``prior-mean``: the prior's mean weights alone, no optimisation;
- ``slsqp``: the paper's method as a Python user would redo it: SciPy SLSQP with
  finite-difference gradients on the paper's objective and constraints;
- ``ik``: differential IK (pin-pink) tracking the minimum-jerk straight path;
- ``promp``: a ProMP learnt from the database, conditioned on q0 and an IK goal posture.

Scores (``primopt.synthesis.likeness.score``): joint RMSE to the optimum, effort of the tracked
movement over the optimum's, final error, straightness, time of peak hand speed, generation time.
Prints a table and one JSON line.

    python scripts/bench_likeness.py --database out/paper.h5 --primitives out/primitives.h5 \
        --tasks 40 --seed 7
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import PrimoptError
from primopt.metrics import peak_speed_time, straightness
from primopt.movement import Task
from primopt.paper.table1 import paper_queries
from primopt.primitives import load_primitives
from primopt.progress import Progress
from primopt.reach.baselines import ProMPBaseline, ik_track, slsqp_reach
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.synthesis.likeness import optimum, score
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer, synthesizer

METHODS = ("reach", "reach-prior-path", "reach-paper", "prior-mean", "slsqp", "ik", "promp")


def generators(arm, prims, db, k: int, methods: list[str], weight: float | None) -> dict:
    """One function (q0, target) -> (q (J, n), ms, final error or None) per method."""
    reach = Reacher(arm, prims, ReachSettings(k=k, prior_weight=weight))
    paper = Reacher(arm, prims, ReachSettings(k=k, prior="none"))
    prior_path = Reacher(arm, prims, ReachSettings(k=k, reference="prior", prior_weight=weight))
    promp = ProMPBaseline.from_database(db) if "promp" in methods else None

    def timed(f):
        def run(q0, target):
            start = time.perf_counter()
            q = f(q0, target)
            return q, 1e3 * (time.perf_counter() - start)

        return run

    def solved(r):
        def run(q0, target):
            result = r(q0, target)
            return result.q, result.solve_ms

        return run

    table = {
        "reach": solved(reach.solve),
        "reach-paper": solved(paper.solve),
        "slsqp": solved(lambda q0, x: slsqp_reach(paper, q0, x)),
        "prior-mean": timed(lambda q0, x: reach.postures(q0, reach.prior.mean(q0, x))),
        "reach-prior-path": solved(prior_path.solve),
        "ik": timed(lambda q0, x: ik_track(arm, q0, x, db.duration[0], prims.samples)),
        "promp": timed(lambda q0, x: promp.generate(arm, q0, x)[0]),  # with its IK
    }
    return {m: table[m] for m in methods}


def summarise(scores: list, ms: list[float]) -> dict[str, float]:
    def col(name):
        return np.array([getattr(s, name) for s in scores], dtype=float)

    rmse, effort = col("joint_rmse_rad"), col("effort_ratio")
    return {
        "joint_rmse_rad_median": float(np.median(rmse)),
        "joint_rmse_rad_mean": float(np.mean(rmse)),
        "joint_rmse_rad_p90": float(np.percentile(rmse, 90)),
        "effort_ratio_median": float(np.nanmedian(effort)),
        "effort_ratio_p90": float(np.nanpercentile(effort, 90)),
        "effort_untracked": int(np.sum(~np.isfinite(effort))),
        "final_error_mm_mean": float(1e3 * np.mean(col("final_error_m"))),
        "path_error_mm_median": float(1e3 * np.median(col("path_error_m"))),
        "straightness_median": float(np.median(col("straightness"))),
        "peak_speed_time_median": float(np.median(col("peak_speed_time"))),
        "limit_violations": int(np.sum(col("limit_violation_rad") > 0)),
        "ms_median": float(np.median(ms)),
        "ms_p95": float(np.percentile(ms, 95)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--database", required=True, help="the database the primitives come from")
    ap.add_argument("--primitives", required=True, help="primitives of that database")
    ap.add_argument("--tasks", type=int, default=40)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--k", type=int, default=20)
    ap.add_argument("--starts", type=int, default=3, help="multi-start solves per optimum")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--track-weight", type=float, default=1e6, help="per rad^2 s [1e6]")
    ap.add_argument("--prior-weight", type=float, help="of the reach methods [the default]")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args()
    arm = ArmModel.bundled()
    db = read_database(args.database)
    prims = load_primitives(args.primitives)
    config = SynthesisConfig(settings=OCPSettings(samples=prims.samples, compile=True))
    syn = synthesizer(config)
    tracker = Synthesizer(arm, syn.muscles, config.settings, track_weight=args.track_weight)
    queries = paper_queries(db, arm, args.tasks, np.random.default_rng(args.seed))
    gens = generators(arm, prims, db, args.k, args.methods, args.prior_weight)
    rng = np.random.default_rng(args.seed + 1)
    scores = {m: [] for m in gens}
    ms = {m: [] for m in gens}
    failed = {m: 0 for m in gens}
    optima = []
    with Progress(len(queries), unit="task", desc="tasks", enabled=not args.quiet) as bar:
        for q0, target in queries:
            best = optimum(syn, Task(q0, target, db.duration[0]), rng, args.starts)
            bar.update()
            if not best.converged:
                continue
            optima.append(best)
            for m, gen in gens.items():
                try:
                    q, elapsed = gen(q0, target)
                except PrimoptError:  # e.g. no IK goal posture for the ProMP
                    failed[m] += 1
                    continue
                scores[m].append(score(q, best, arm, tracker))
                ms[m].append(elapsed)
    rows = [{"method": m, "failed": failed[m], **summarise(scores[m], ms[m])} for m in gens]
    opt = {
        "tasks": len(optima),
        "straightness_median": float(np.median([straightness(b.hand) for b in optima])),
        "peak_speed_time_median": float(np.median([peak_speed_time(b.hand, b.t) for b in optima])),
        "solve_s_median": float(np.median([b.solve_s for b in optima])),
    }
    ratio = None
    if "slsqp" in ms and "reach-paper" in ms:
        ratio = float(np.median(np.array(ms["slsqp"]) / np.array(ms["reach-paper"])))
    ratio_default = None
    if "slsqp" in ms and "reach" in ms:
        ratio_default = float(np.median(np.array(ms["slsqp"]) / np.array(ms["reach"])))
    print(
        f"{len(optima)} held-out tasks; optimum: straightness {opt['straightness_median']:.3f}, "
        f"peak time {opt['peak_speed_time_median']:.3f} (medians)"
    )
    print(
        f"{'method':<16} {'rmse med':>8} {'mean':>6} {'p90':>6} {'effort med':>10} {'p90':>6} "
        f"{'final mm':>9} {'path mm':>7} {'straight':>8} {'peak t':>6} {'lim':>4} "
        f"{'ms med':>8} {'p95':>8} {'fail':>4}"
    )
    for r in rows:
        print(
            f"{r['method']:<16} {r['joint_rmse_rad_median']:>8.3f} "
            f"{r['joint_rmse_rad_mean']:>6.3f} {r['joint_rmse_rad_p90']:>6.3f} "
            f"{r['effort_ratio_median']:>10.2f} "
            f"{r['effort_ratio_p90']:>6.2f} {r['final_error_mm_mean']:>9.3f} "
            f"{r['path_error_mm_median']:>7.2f} "
            f"{r['straightness_median']:>8.3f} {r['peak_speed_time_median']:>6.3f} "
            f"{r['limit_violations']:>4} {r['ms_median']:>8.2f} {r['ms_p95']:>8.2f} "
            f"{r['failed']:>4}"
        )
    if ratio is not None:
        print(f"SLSQP time / reach-paper's, median per task: {ratio:.0f}x")
        print(f"SLSQP time / reach's (default), median per task: {ratio_default:.0f}x")
    print(
        json.dumps(
            {
                "tasks": args.tasks,
                "seed": args.seed,
                "k": args.k,
                "prior_weight": args.prior_weight,
                "optimum": opt,
                "rows": rows,
                "slsqp_over_reach_paper_median": ratio,
                "slsqp_over_reach_median": ratio_default,
            }
        )
    )


if __name__ == "__main__":
    main()
