"""The reach's ZMP rows on the executed spline against the rows at the samples, one process.

Every task of a ``reach --tasks`` file answered twice by the same reacher (the default reach
settings, ``--balance-margin``, the tasks' own durations and the default self-clearance,
as ``primopt reach --tasks`` answers them): with the ZMP rows on the spline export executes
(:meth:`primopt.balance.standing.StandingBalance.reach_maps`, the default) and with the
former rows at the samples only, their velocities and accelerations the samples' second-order
finite differences (``numpy.gradient``, ``edge_order=2``, applied twice). The two alternate
task by task, each solve timed. Prints one JSON line per task (each answer's status,
seconds, solver, its ZMP margin by the check along the spline, its CoM margin and its ZMP
margin at the samples by their finite differences) and a summary line (the ratio of the
median solve times, spline / samples); ``--answers PREFIX`` writes each reacher's
answers as ``reach --tasks`` does (``PREFIX_spline.jsonl``, ``PREFIX_samples.jsonl``), for
``primopt replay``.

    python scripts/bench_reach_zmp_rows.py PRIMITIVES.h5 TASKS.json [--balance-margin 0.02] \
        [--answers PREFIX]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from primopt.files import primitives_arm
from primopt.jsonsafe import json_line
from primopt.primitives import load_primitives
from primopt.reach.queries import answer
from primopt.reach.reacher import Reacher, ReachSettings


def sample_maps(count: int) -> np.ndarray:
    """The former rows' points: the samples, their rates by finite differences (3, J, J).

    In phase units (the samples 1 / (J - 1) apart), as the spline's maps.
    """
    rates = np.gradient(np.eye(count), axis=0, edge_order=2) * (count - 1)
    return np.stack([np.eye(count), rates, rates @ rates])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("primitives")
    parser.add_argument("tasks")
    parser.add_argument("--balance-margin", type=float, default=0.02)
    parser.add_argument("--k", type=int, default=None)
    parser.add_argument("--answers", help="write the answers to PREFIX_spline/_samples.jsonl")
    args = parser.parse_args()
    primitives = load_primitives(args.primitives)
    arm = primitives_arm(primitives, args.primitives)
    k = args.k if args.k is not None else min(20, primitives.k_max)
    settings = ReachSettings(k=k, balance_margin=args.balance_margin)
    reachers = {
        "spline": Reacher(arm, primitives, settings),
        "samples": Reacher(arm, primitives, settings),
    }
    reachers["samples"].balance.reach_maps = sample_maps
    with open(args.tasks) as f:
        tasks = json.load(f)
    model = arm.identity()
    times: dict[str, list[float]] = {name: [] for name in reachers}
    files = {}
    if args.answers:
        files = {name: open(f"{args.answers}_{name}.jsonl", "w") for name in reachers}
    for i, task in enumerate(tasks):
        line = {"task": i}
        order = list(reachers) if i % 2 == 0 else list(reversed(reachers))
        for name in order:
            start = time.perf_counter()
            reply = answer(reachers[name], i, dict(task), model)
            elapsed = time.perf_counter() - start
            times[name].append(elapsed)
            if files:
                print(json_line(reply), file=files[name], flush=True)
            line[name] = {
                "status": reply["status"],
                "s": round(elapsed, 3),
                "solver": reply.get("solver"),
                **{
                    f"{key}_mm": None if reply.get(f"{key}_m") is None else 1e3 * reply[f"{key}_m"]
                    for key in ("zmp_margin", "com_margin")
                },
            }
            if "q" in reply:  # the ZMP margin at the samples (the former rows' stencil)
                sampled = reachers["samples"].balance.zmp_values(
                    np.array(reply["q"]), reply["duration_s"]
                )
                line[name]["samples_zmp_margin_mm"] = 1e3 * float(sampled.min())
        print(json.dumps(line), flush=True)
    medians = {name: float(np.median(t)) for name, t in times.items()}
    print(
        json.dumps(
            {
                "median_s": medians,
                "total_s": {name: float(np.sum(t)) for name, t in times.items()},
                "ratio_spline_over_samples": medians["spline"] / medians["samples"],
            }
        )
    )


if __name__ == "__main__":
    main()
