"""Own-arm benchmark: a small database, its primitives and reach queries on every robot.

For HRP-2 and the example-robot-data arms (Panda, UR5, TALOS left arm, TALOS full body's right
arm), all in one process: ``build-db --grid small`` (16 movements of J samples on a
LocalCluster, compiled NLP), ``db info``'s human-likeness figures, primitives, and reach
queries near each database task (start posture +-2 deg per joint, target +-2 cm per axis).
Prints a table and one JSON line.

    python scripts/bench_robots.py --samples 100 --workers 2 --out out/robots
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import time
from pathlib import Path

import numpy as np

from primopt.arm import ArmSpec
from primopt.database import read_database
from primopt.paper.summary import summarize
from primopt.primitives import extract, rank
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.synthesis.build import build_database, dask_client
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig
from primopt.tasks.placement import task_grid
from primopt.tasks.sequence import make_plan

#: name: (URDF under example-robot-data's robots folder, or a bundled name; tip frame)
ROBOTS = {
    "hrp2": ("hrp2", None),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "talos_left_arm": ("talos_data/robots/talos_left_arm.urdf", "gripper_left_base_link"),
    "talos_right_arm": ("talos_data/robots/talos_full_v2.urdf", "gripper_right_base_link"),
}


def robots_dir() -> Path:
    return Path(
        importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"
        )
    )


def bench_robot(
    name: str, out: Path, *, samples: int, workers: int, queries: int, seed: int
) -> dict[str, object]:
    """Build, extract and query one robot; its row of the table."""
    urdf, tip = ROBOTS[name]
    model = urdf if tip is None else str(robots_dir() / urdf)
    spec = ArmSpec.resolve(model, tip_frame=tip)
    config = SynthesisConfig(model=spec, settings=OCPSettings(samples=samples, compile=True))
    arm = config.arm()
    plan = make_plan(task_grid(arm, "small"), "pairs", arm.rest_posture)
    path = out / f"{name}.h5"
    path.unlink(missing_ok=True)
    start = time.perf_counter()
    with dask_client(workers) as client:
        report = build_database(path, plan, config, client=client, progress=False)
    build_s = time.perf_counter() - start
    db = read_database(path)
    info = summarize(db)
    k = min(12, rank(np.stack([db.q[i] - db.q0[i][:, None] for i in range(db.movements)])))
    primitives = extract([path], k_max=k)
    reacher = Reacher(arm, primitives, ReachSettings(k=k))
    rng = np.random.default_rng(seed)
    results = []
    for i in rng.integers(0, db.movements, queries):
        q0 = np.clip(db.q0[i] + rng.uniform(-1, 1, arm.n) * np.radians(2), arm.lower, arm.upper)
        target = db.target[i] + rng.uniform(-0.02, 0.02, 3)
        results.append(reacher.solve(q0, target))
    ms = np.array([r.solve_ms for r in results])
    return {
        "robot": name,
        "joints": arm.n,
        "movements": info["movements"],
        "converged": info["converged"],
        "build_s": build_s,
        "solve_s_median": info["solve_seconds_median"],
        "straightness_median": info["straightness_median"],
        "peak_speed_time_median": info["peak_speed_time_median"],
        "joint_limit_contact": info["joint_limit_contact_fraction"],
        "k": k,
        "reach_ok": sum(r.status == "ok" for r in results),
        "reach_queries": len(results),
        "reach_ms_median": float(np.median(ms)),
        "reach_final_mm_mean": float(np.mean([r.final_error_m for r in results]) * 1e3),
        "errors": report.errors,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--queries", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--out", default="out/robots")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [
        bench_robot(
            name,
            out,
            samples=args.samples,
            workers=args.workers,
            queries=args.queries,
            seed=args.seed,
        )
        for name in args.robots
    ]
    print(
        "| robot | n | converged | build s | solve s (median) | straightness | peak-speed time "
        "| limit contact | K | reach ok | reach ms (median) | final error mm (mean) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['robot']} | {r['joints']} | {r['converged']}/{r['movements']} | "
            f"{r['build_s']:.1f} | {r['solve_s_median']:.2f} | {r['straightness_median']:.3f} | "
            f"{r['peak_speed_time_median']:.3f} | {100 * r['joint_limit_contact']:.0f} % | "
            f"{r['k']} | {r['reach_ok']}/{r['reach_queries']} | {r['reach_ms_median']:.1f} | "
            f"{r['reach_final_mm_mean']:.4f} |"
        )
    print(json.dumps({"benchmark": "robots", "samples": args.samples, "rows": rows}))


if __name__ == "__main__":
    main()
