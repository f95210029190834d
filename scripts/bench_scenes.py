"""Reach among obstacles: answers, clearance and time on generated scenes, against the free reach.

Tasks: a database's tasks (its start postures, its end postures' hands as targets). For each
task the free reach (no obstacles) is solved first; three scenes are then made around its
answer, in the base frame:

- ``table``: a half-space (``normal`` +z) the clearance and ``drop`` m below the lowest
  point of the arm's moving capsules at the start and at the free answer's end (the free
  path may dip into it);
- ``box``: a cube of edge ``box`` m at the middle of the straight line from the start's hand
  to the target (in the way of a straight reach);
- ``pole``: a vertical capsule 0.2 m long of radius ``pole`` m, ``side`` m beside the
  middle of the free answer's hand path (across it, horizontally).

Each scene is asked with the clearance ``clearance`` m by the same reacher, interleaved with the
free reach in one process. A task whose start or target the scene refuses (nearer than the
clearance to an obstacle) is counted apart, not as an answer. For each scene: tasks answered,
``ok`` share of them, the ``ok`` answers whose independent check (coal, 8x denser than the
samples) comes nearer than the clearance (must be 0), the least checked clearance of the ``ok``
answers, and the median solve time against the free reach's on the same tasks (a ratio).
Prints a table and one JSON line.

With ``--optimum`` (:func:`bench_optimum`, a table of its own), the constrained optimum of
each task in each scene (``synthesize --obstacles``: :class:`primopt.synthesis.ocp.Synthesizer`
with the scene's :class:`primopt.synthesis.clearance.OptimumClearance`, the default HRP-2
muscles, the database's samples and duration) as a baseline: its success (converged and kept
the clearance by coal's check), least checked clearance and median solve time against the free
optimum's on the same tasks (a ratio); and, on the tasks where the reach answer is ``ok`` and
the optimum succeeds, the distance of the answer to the optimum
(:func:`primopt.synthesis.likeness.score`): the joint RMSE, rad, and the effort ratio, the
least effort that follows the answer (the tracking synthesizer, weight 1e6 per rad^2 s, the
obstacles not imposed) over the constrained optimum's.

    OPENBLAS_NUM_THREADS=1 python scripts/bench_scenes.py \
        --database out/robots/hrp2.h5 --primitives out/robots/hrp2_p.h5 --k 15 [--optimum]
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from primopt.database import read_database
from primopt.errors import InputError
from primopt.files import primitives_arm
from primopt.movement import Task
from primopt.primitives import load_primitives
from primopt.reach.clearance import AskedClearance
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.scene import ArmBodies, load_scene
from primopt.synthesis.clearance import OptimumClearance
from primopt.synthesis.likeness import score
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer

#: The scenes of each task, in the table's order.
SCENES = ("table", "box", "pole")


def scenes_of(bodies: ArmBodies, free, q0: np.ndarray, target: np.ndarray, args) -> dict:
    """The three scenes (name -> scene dict) made around a task's free answer."""
    moving = bodies.moving
    low = min(
        float((bodies.ends(q)[moving, :, 2] - bodies.radius[moving, None]).min())
        for q in (q0, free.q[-1])
    )
    start = free.hand[0]
    middle = 0.5 * (start + target)
    hand = free.hand
    mid = hand[len(hand) // 2]
    across = np.cross(hand[-1] - hand[0], [0.0, 0.0, 1.0])
    across /= max(np.linalg.norm(across), 1e-9)
    pole = mid + args.side * across
    return {
        "table": {
            "planes": [
                {"normal": [0.0, 0.0, 1.0], "offset": float(low - args.clearance - args.drop)}
            ]
        },
        "box": {"boxes": [{"center": middle.tolist(), "size": [args.box] * 3}]},
        "pole": {
            "capsules": [
                {
                    "a": (pole - [0.0, 0.0, 0.1]).tolist(),
                    "b": (pole + [0.0, 0.0, 0.1]).tolist(),
                    "radius": args.pole,
                }
            ]
        },
    }


def bench_scenes(reacher: Reacher, tasks: list, args) -> dict[str, dict[str, float]]:
    """Per scene: answered, ok share, colliding ok answers, least clearance, time ratio."""
    bodies = reacher.bodies
    rows = {name: {"answered": 0, "refused": 0, "ok": 0, "colliding_ok": 0} for name in SCENES}
    least = {name: [] for name in SCENES}
    times = {name: ([], []) for name in SCENES}
    for q0, target in tasks:
        free = reacher.solve(q0, target)
        if free.status != "ok":
            continue
        for name, scene in scenes_of(bodies, free, q0, target, args).items():
            asked = AskedClearance(load_scene(scene), args.clearance)
            again = reacher.solve(q0, target)  # the free reach, timed beside the scene's
            try:
                result = reacher.solve(q0, target, clearance=asked)
            except InputError:
                rows[name]["refused"] += 1
                continue
            rows[name]["answered"] += 1
            times[name][0].append(again.solve_ms)
            times[name][1].append(result.solve_ms)
            row_status = rows[name].setdefault("statuses", {})
            row_status[result.status] = row_status.get(result.status, 0) + 1
            if result.status == "ok":
                rows[name]["ok"] += 1
                near = result.clearance["min_clearance_m"]
                least[name].append(near)
                rows[name]["colliding_ok"] += int(near < args.clearance)
    for name in SCENES:
        row = rows[name]
        row["ok_share"] = row["ok"] / row["answered"] if row["answered"] else float("nan")
        row["least_clearance_m"] = min(least[name]) if least[name] else float("nan")
        free, scene = times[name]
        row["median_free_ms"] = float(np.median(free)) if free else float("nan")
        row["median_scene_ms"] = float(np.median(scene)) if scene else float("nan")
        row["time_ratio"] = row["median_scene_ms"] / row["median_free_ms"] if free else float("nan")
    return rows


def bench_optimum(
    reacher: Reacher, tasks: list, args, samples: int, duration: float
) -> dict[str, dict[str, float]]:
    """Per scene: the constrained optimum's success, clearance and time; the answers' distance.

    ``samples`` J and ``duration`` s of the optimum (the database's). Each scene's optimum is
    a synthesizer of its own (the scene is in its NLP); the free optimum of each task, solved
    once, is the time baseline.
    """
    arm, bodies = reacher.arm, reacher.bodies
    config = SynthesisConfig(settings=OCPSettings(samples=samples))
    muscles = config.resolved_muscles(arm)
    free_solver = Synthesizer(arm, muscles, config.settings)
    tracker = Synthesizer(arm, muscles, config.settings, track_weight=1e6)
    rows = {name: {"solved": 0, "optimum_ok": 0, "both_ok": 0, "statuses": {}} for name in SCENES}
    found = {
        name: {"clearance": [], "free_s": [], "scene_s": [], "rmse": [], "effort": []}
        for name in SCENES
    }
    for q0, target in tasks:
        free = reacher.solve(q0, target)
        if free.status != "ok":
            continue
        task = Task(q0, target, duration)
        free_optimum = None
        for name, scene in scenes_of(bodies, free, q0, target, args).items():
            asked = AskedClearance(load_scene(scene), args.clearance)
            try:
                answer = reacher.solve(q0, target, clearance=asked)
            except InputError:  # refused: not a reachable task (bench_scenes counts them)
                continue
            if free_optimum is None:
                free_optimum = free_solver.solve(task)[0]
            solver = Synthesizer(
                arm, muscles, config.settings, clearance=OptimumClearance(arm, asked)
            )
            best = solver.solve(task)[0]
            row, got = rows[name], found[name]
            row["solved"] += 1
            row["statuses"][best.status] = row["statuses"].get(best.status, 0) + 1
            got["free_s"].append(free_optimum.solve_s)
            got["scene_s"].append(best.solve_s)
            if not best.converged:
                continue
            row["optimum_ok"] += 1
            got["clearance"].append(best.clearance["min_clearance_m"])
            if answer.status == "ok":
                row["both_ok"] += 1
                s = score(answer.q, best, arm, tracker)
                got["rmse"].append(s.joint_rmse_rad)
                got["effort"].append(s.effort_ratio)
    for name in SCENES:
        row, got = rows[name], found[name]
        row["optimum_ok_share"] = row["optimum_ok"] / row["solved"] if row["solved"] else math.nan
        row["optimum_least_clearance_m"] = min(got["clearance"], default=math.nan)
        row["colliding_optimum_ok"] = sum(c < args.clearance for c in got["clearance"])
        row["median_free_optimum_s"] = _median(got["free_s"])
        row["median_scene_optimum_s"] = _median(got["scene_s"])
        row["optimum_time_ratio"] = row["median_scene_optimum_s"] / row["median_free_optimum_s"]
        row["joint_rmse_rad_median"] = _median(got["rmse"])
        row["joint_rmse_rad_max"] = max(got["rmse"], default=math.nan)
        row["effort_ratio_median"] = (
            float(np.nanmedian(got["effort"])) if got["effort"] else math.nan
        )
        row["effort_ratio_max"] = float(np.nanmax(got["effort"])) if got["effort"] else math.nan
    return rows


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def main() -> None:
    """Run the benchmark; print a table and a JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--database", required=True)
    parser.add_argument("--primitives", required=True)
    parser.add_argument("--k", type=int, default=15)
    parser.add_argument("--solver", choices=("gn", "ipopt"), default="gn")
    parser.add_argument("--clearance", type=float, default=0.02, help="m")
    parser.add_argument(
        "--drop", type=float, default=0.005, help="table below the arm's clearance, m"
    )
    parser.add_argument("--box", type=float, default=0.05, help="box edge, m")
    parser.add_argument("--pole", type=float, default=0.02, help="pole radius, m")
    parser.add_argument("--side", type=float, default=0.08, help="pole beside the path, m")
    parser.add_argument(
        "--optimum", action="store_true", help="also the constrained optimum (bench_optimum)"
    )
    args = parser.parse_args()
    db = read_database(args.database)
    primitives = load_primitives(args.primitives)
    arm = primitives_arm(primitives, args.primitives)
    reacher = Reacher(arm, primitives, ReachSettings(k=args.k, solver=args.solver))
    tasks = [(db.q0[i], arm.hand(db.q[i][:, -1])) for i in range(db.movements)]
    rows = bench_scenes(reacher, tasks, args)
    print(f"{arm.name}, {args.solver}, clearance {args.clearance} m, {len(tasks)} tasks")
    print("scene  answered refused   ok %  colliding ok  least clearance mm  time x free")
    for name, row in rows.items():
        print(
            f"{name:6s} {row['answered']:8d} {row['refused']:7d} {100 * row['ok_share']:6.1f}"
            f" {row['colliding_ok']:13d} {1e3 * row['least_clearance_m']:19.1f}"
            f" {row['time_ratio']:12.1f}"
        )
    print(json.dumps({"arm": arm.name, "solver": args.solver, "scenes": rows}))
    if args.optimum:
        optimum = bench_optimum(reacher, tasks, args, db.q.shape[2], float(db.t[0][-1]))
        print(
            "scene  solved  optimum ok %  least clearance mm  time x free  both ok"
            "  RMSE rad med (max)  effort x optimum med (max)"
        )
        for name, row in optimum.items():
            print(
                f"{name:6s} {row['solved']:6d} {100 * row['optimum_ok_share']:13.1f}"
                f" {1e3 * row['optimum_least_clearance_m']:19.1f}"
                f" {row['optimum_time_ratio']:12.1f} {row['both_ok']:8d}"
                f" {row['joint_rmse_rad_median']:9.3f} ({row['joint_rmse_rad_max']:.3f})"
                f" {row['effort_ratio_median']:16.2f} ({row['effort_ratio_max']:.2f})"
            )
        print(json.dumps({"arm": arm.name, "optimum": optimum}))


if __name__ == "__main__":
    main()
