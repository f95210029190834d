"""Soft joint limits: how often energy-optimal movements touch a limit, with and without them.

For each robot, the movements of a ``pairs`` plan (all from rest, then a random sample of the
pairs) are solved in one process for each soft-limit weight W (``OCPSettings.soft_limits``;
0 is the default model), each weight with its own chain of start postures. Reports the
fraction of movements touching a limit (within 1e-3 rad), straightness, peak-speed time and
the effort (median ratio to W = 0 over the same tasks). Prints a table and one JSON line.

    python scripts/bench_soft_limits.py --weights 0 10 --pairs 64 --samples 100
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from bench_robots import ROBOTS, robots_dir  # noqa: E402  (a script beside this one)

from primopt.arm import ArmSpec
from primopt.metrics import joint_limit_contact, peak_speed_time, straightness
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer
from primopt.tasks.placement import task_grid
from primopt.tasks.sequence import make_plan


def measure(
    name: str, grid_name: str, weights: list[float], pairs: int, samples: int, seed: int
) -> list[dict[str, object]]:
    """One row per weight for robot ``name``."""
    urdf, tip = ROBOTS[name]
    spec = ArmSpec.resolve(urdf if tip is None else str(robots_dir() / urdf), tip_frame=tip)
    config = SynthesisConfig(model=spec)
    arm = config.arm()
    muscles = config.resolved_muscles(arm)
    plan = make_plan(task_grid(arm, grid_name), "pairs", arm.rest_posture)
    points = len(plan.grid_points)
    rng = np.random.default_rng(seed)
    chosen = rng.choice(np.arange(points, len(plan.target_index)), pairs, replace=False)
    order = list(range(points)) + sorted(int(i) for i in chosen)
    rows, base_costs = [], None
    for w in weights:
        syn = Synthesizer(arm, muscles, OCPSettings(samples=samples, soft_limits=w))
        ends, out = {}, []
        for i in order:
            dep = int(plan.depends_on[i])
            q0 = arm.rest_posture if dep < 0 else ends[dep]
            m, _ = syn.solve(plan.task(i, q0))
            ends[i] = m.q[-1]
            out.append(m)
        ok = [m for m in out if m.converged]
        costs = np.array([m.cost for m in out])
        if base_costs is None:
            base_costs = costs
        both = np.array([a.converged for a in out])
        rows.append(
            {
                "robot": name,
                "weight": w,
                "movements": len(out),
                "converged": len(ok),
                "limit_contact": float(
                    np.mean([joint_limit_contact(m.q, arm.lower, arm.upper) for m in ok])
                ),
                "straightness_median": float(np.median([straightness(m.hand) for m in ok])),
                "peak_speed_time_median": float(
                    np.median([peak_speed_time(m.hand, m.t) for m in ok])
                ),
                "effort_ratio_median": float(np.median(costs[both] / base_costs[both])),
                "effort_ratio_max": float(np.max(costs[both] / base_costs[both])),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=float, nargs="+", default=[0.0, 10.0])
    parser.add_argument("--pairs", type=int, default=64, help="pair movements per robot")
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    args = parser.parse_args()
    rows = []
    for name in args.robots:
        grid_name = "paper" if name == "hrp2" else "small"
        pairs = min(args.pairs, 12) if grid_name == "small" else args.pairs
        rows += measure(name, grid_name, args.weights, pairs, args.samples, args.seed)
    print(
        "| robot | W | converged | limit contact | straightness | peak-speed time "
        "| effort / W=0 (median, max) |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['robot']} | {r['weight']:g} | {r['converged']}/{r['movements']} | "
            f"{100 * r['limit_contact']:.0f} % | {r['straightness_median']:.3f} | "
            f"{r['peak_speed_time_median']:.3f} | {r['effort_ratio_median']:.3f}, "
            f"{r['effort_ratio_max']:.3f} |"
        )
    print(json.dumps({"benchmark": "soft_limits", "samples": args.samples, "rows": rows}))


if __name__ == "__main__":
    main()
