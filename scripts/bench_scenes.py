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
answers, and the median solve time against the free reach's on the same tasks (a ratio;
with ``--repeat N`` each task's least time of N solves, both ways, which the other jobs of a
shared machine disturb less; with ``--cpu`` the process's CPU time of each solve instead of
its ``solve_ms``, which they do not add to). Prints a table and one JSON line.

With ``--baselines promp pink pink-free``, the same tasks and scenes (those the reach does not
refuse) are answered by the baselines of :mod:`primopt.reach.baselines` too, and checked by the
same independent check: ``promp``, the ProMP fitted to the database and conditioned on the start
and an IK goal posture (no obstacle awareness; its time includes the IK); ``pink``, pink's
differential IK of the straight minimum-jerk hand path with its collision barrier on the arm's
capsules and the scene's obstacles (``ik_track`` with the asked clearance and the URDF's
velocity limits), checked at every IK step; ``pink-free``, the same without the barrier. A
baseline's answer is ``ok`` when its final hand error is at most the reach's ``final_tol_m``
and its path inside the joint limits (what it would report itself); ``colliding ok`` the
``ok`` answers the check finds nearer than the clearance (for ProMP, its collision rate);
``success`` the ``ok`` answers that are not. Their time is against the least of three free
reaches of the same task.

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

With ``--reachable``, whether each task the reach does not answer ``ok`` can be done with the
clearance at all (:mod:`scene_reachability`'s rule: the constrained optimum from its usual
guess, then from end postures found with the clearance; an ``ok`` answer shows its task
reachable itself): per scene ``shown_reachable``, ``not_shown_reachable`` (counted, not
dropped), ``ok_of_reachable`` and ``ok_reachable_share``; ``--reachable-cache FILE.json`` keeps
the verdicts by "task:scene" (for the same tasks and scenes: with ``--scene-primitives`` the
scenes are made around the free answers of those primitives, so that primitives of a bigger
database answer the same scenes). ``--detour-starts N`` the reach's
:attr:`primopt.reach.settings.ReachSettings.detour_starts` (0: none).

    OPENBLAS_NUM_THREADS=1 python scripts/bench_scenes.py \
        --database out/robots/hrp2.h5 --primitives out/robots/hrp2_p.h5 --k 15 \
        [--baselines promp pink pink-free] [--optimum] [--repeat 3] [--cpu] [--reachable] \
        [--detour-starts N]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from scene_reachability import shown_reachable  # (a script beside this one)

from primopt.database import read_database
from primopt.errors import InputError, SolverError
from primopt.files import primitives_arm
from primopt.movement import Task
from primopt.primitives import load_primitives
from primopt.reach.baselines import ProMPBaseline, ik_track, limit_violation
from primopt.reach.clearance import INSIDE_M, AskedClearance, PathCheck, require_clear
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.scene import ArmBodies, load_scene
from primopt.synthesis.clearance import OptimumClearance
from primopt.synthesis.likeness import score
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer

#: The scenes of each task, in the table's order.
SCENES = ("table", "box", "pole")
#: The baselines, in the table's order.
BASELINES = ("promp", "pink", "pink-free")
#: pink's IK steps per sample interval of the reach (``ik_track``'s default).
PINK_SUBSTEPS = 10
#: Free reaches timed per task and scene for the baselines' ratios (the least kept).
FREE_REPEATS = 3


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


def scene_tasks(reacher: Reacher, tasks: list, args) -> Iterator[tuple]:
    """(task index, q0, target, scene name, asked clearance) of every scene of every task.

    The tasks whose free reach is ``ok``, each with its three scenes (:func:`scenes_of`),
    made around the free answer of ``args.scene_reacher`` when set (``--scene-primitives``:
    the same scenes for primitives of another database), else of ``reacher``.
    """
    maker = getattr(args, "scene_reacher", None) or reacher
    for i, (q0, target) in enumerate(tasks):
        free = maker.solve(q0, target)
        if free.status != "ok":
            continue
        for name, scene in scenes_of(maker.bodies, free, q0, target, args).items():
            yield i, q0, target, name, AskedClearance(load_scene(scene), args.clearance)


def timed(args, solve, *given, **keywords) -> tuple[object, float]:
    """``solve(*given, **keywords)`` and its time, ms.

    Its ``solve_ms`` or, with ``--cpu``, the process's CPU time over the call
    (``time.process_time``: what the other jobs of a shared machine do not add to).
    """
    if not getattr(args, "cpu", False):  # a caller's namespace without the flag: solve_ms
        result = solve(*given, **keywords)
        return result, result.solve_ms
    start = time.process_time()
    result = solve(*given, **keywords)
    return result, 1e3 * (time.process_time() - start)


def bench_scenes(reacher: Reacher, tasks: list, args) -> dict[str, dict[str, float]]:
    """Per scene: answered, ok share, colliding ok answers, least clearance, time ratio.

    ``not_ok`` lists the answers not ``ok``: [task, status, solver, final error m]. With
    ``args.reachable`` (a dict, filled here: ``--reachable``), the
    :func:`scene_reachability.shown_reachable` verdict of each task not answered ``ok`` by
    "task:scene" (reused from it when there, e.g. read from ``--reachable-cache``; an ``ok``
    answer, checked by coal, shows its task reachable itself), and per scene
    ``shown_reachable``, ``not_shown_reachable``, ``ok_of_reachable`` and
    ``ok_reachable_share``.
    """
    rows = {name: {"answered": 0, "refused": 0, "ok": 0, "colliding_ok": 0} for name in SCENES}
    least = {name: [] for name in SCENES}
    times = {name: ([], []) for name in SCENES}
    verdicts = getattr(args, "reachable", None)
    for i, q0, target, name, asked in scene_tasks(reacher, tasks, args):
        free_ms, scene_ms = [], []
        try:
            for _ in range(args.repeat):  # the free reach, timed beside the scene's
                free_ms.append(timed(args, reacher.solve, q0, target)[1])
                result, ms = timed(args, reacher.solve, q0, target, clearance=asked)
                scene_ms.append(ms)
        except InputError:
            rows[name]["refused"] += 1
            continue
        rows[name]["answered"] += 1
        times[name][0].append(min(free_ms))
        times[name][1].append(min(scene_ms))
        row_status = rows[name].setdefault("statuses", {})
        row_status[result.status] = row_status.get(result.status, 0) + 1
        if result.status == "ok":
            rows[name]["ok"] += 1
            near = result.clearance["min_clearance_m"]
            least[name].append(near)
            rows[name]["colliding_ok"] += int(near < args.clearance)
        else:
            missed = [i, result.status, result.solver, result.final_error_m]
            rows[name].setdefault("not_ok", []).append(missed)
        if verdicts is not None:
            key = f"{i}:{name}"
            if key not in verdicts and result.status != "ok":
                verdicts[key] = reachability(reacher, asked, q0, target, args)
                if args.reachable_cache:  # kept as it grows: the optimum's solves are slow
                    Path(args.reachable_cache).write_text(json.dumps(verdicts, indent=1))
            shown = result.status == "ok" or verdicts[key]["reachable"]
            rows[name]["shown_reachable"] = rows[name].get("shown_reachable", 0) + shown
            rows[name]["not_shown_reachable"] = rows[name].get("not_shown_reachable", 0) + (
                not shown
            )
            rows[name]["ok_of_reachable"] = rows[name].get("ok_of_reachable", 0) + (
                shown and result.status == "ok"
            )
    for name in SCENES:
        row = rows[name]
        if row.get("shown_reachable"):
            row["ok_reachable_share"] = row["ok_of_reachable"] / row["shown_reachable"]
        row["ok_share"] = row["ok"] / row["answered"] if row["answered"] else float("nan")
        row["least_clearance_m"] = min(least[name]) if least[name] else float("nan")
        free, scene = times[name]
        row["median_free_ms"] = float(np.median(free)) if free else float("nan")
        row["median_scene_ms"] = float(np.median(scene)) if scene else float("nan")
        row["time_ratio"] = row["median_scene_ms"] / row["median_free_ms"] if free else float("nan")
    return rows


def reachability(reacher: Reacher, asked: AskedClearance, q0, target, args) -> dict:
    """:func:`scene_reachability.shown_reachable` of one task and scene, the optimum's.

    The optimum at the database's samples and duration (``args.samples``,
    ``args.duration``), its synthesizers kept in ``args.synthesizers``; the free reach's end
    posture a seed of the end-posture search. The reach's own ``ok`` counts apart (in
    :func:`bench_scenes`), so that a verdict kept for another database's primitives holds.
    """
    if not args.synthesizers:
        config = SynthesisConfig(settings=OCPSettings(samples=args.samples))
        args.synthesizers |= {
            "muscles": config.resolved_muscles(reacher.arm),
            "settings": config.settings,
        }
    free_end = reacher.solve(q0, target).q[-1]
    task = Task(q0, target, args.duration)
    verdict = shown_reachable(reacher, args.synthesizers, asked, task, free_end)
    print(f"reachable {verdict}", flush=True)
    return verdict


def baseline_path(
    method: str, reacher: Reacher, promp: ProMPBaseline, asked: AskedClearance, q0, target
) -> tuple[np.ndarray | None, float]:
    """A baseline's joint path rad (None if it gave none: an IK or QP failure), its ms.

    ProMP's J samples; pink's every step (its J - 1 intervals of :data:`PINK_SUBSTEPS`
    steps: what it moves through, not the straight joint lines between its samples). pink
    asks its barrier the clearance plus :data:`primopt.reach.clearance.INSIDE_M`, the
    extra the reach's rows ask, and keeps the URDF's velocity limits; ``pink-free`` the
    same without the barrier.
    """
    start = time.perf_counter()
    try:
        if method == "promp":
            q = promp.generate(reacher.arm, q0, target)[0]
        else:
            barrier = AskedClearance(asked.scene, asked.clearance_m + INSIDE_M)
            q = ik_track(
                reacher.arm,
                q0,
                target,
                promp.duration,
                (reacher.primitives.samples - 1) * PINK_SUBSTEPS + 1,
                substeps=1,
                clearance=barrier if method == "pink" else None,
                capsules=reacher.capsules,
                velocity_limits=True,
            )
    except SolverError:
        q = None
    return q, 1e3 * (time.perf_counter() - start)


def bench_baselines(
    reacher: Reacher, promp: ProMPBaseline, methods: list[str], tasks: list, args
) -> dict[str, dict[str, dict[str, float]]]:
    """Per method and scene: answered, ok, colliding ok, success, least clearance, time ratio.

    ``no_path`` the answers without a path (the IK of ProMP's goal or a pink QP failed),
    ``median_miss_m`` the median final hand error of the answers not ``ok`` that have one.

    The tasks and scenes of :func:`bench_scenes` that the reach does not refuse; each answer
    checked by :class:`primopt.reach.clearance.PathCheck` (coal, dense), its time against the
    free reach's on the same task (the least of :data:`FREE_REPEATS` solves beside it, the
    same for every method).
    """
    arm, tol = reacher.arm, reacher.settings.final_tol_m
    keys = ("answered", "no_path", "ok", "colliding_ok", "success")
    rows = {m: {name: dict.fromkeys(keys, 0) for name in SCENES} for m in methods}
    least = {m: {name: [] for name in SCENES} for m in methods}
    misses = {m: {name: [] for name in SCENES} for m in methods}
    times = {m: {name: ([], []) for name in SCENES} for m in methods}
    for _, q0, target, name, asked in scene_tasks(reacher, tasks, args):
        try:
            require_clear(reacher.capsules, asked, [], q0, target)
        except InputError:
            continue  # refused by the reach: not a reachable task
        check = PathCheck(reacher.capsules, asked, [])
        free_ms = min(reacher.solve(q0, target).solve_ms for _ in range(FREE_REPEATS))
        for method in methods:
            q, ms = baseline_path(method, reacher, promp, asked, q0, target)
            row = rows[method][name]
            row["answered"] += 1
            times[method][name][0].append(free_ms)
            times[method][name][1].append(ms)
            if q is None:
                row["no_path"] += 1
                continue
            final = float(np.linalg.norm(arm.hand(q[-1]) - target))
            if final > tol or limit_violation(arm, q) > 0:
                misses[method][name].append(final)
                continue
            near = check.nearest(q)[0].distance_m
            row["ok"] += 1
            least[method][name].append(near)
            row["colliding_ok"] += int(near < args.clearance)
            row["success"] += int(near >= args.clearance)
    for method, by_scene in rows.items():
        for name, row in by_scene.items():
            free_ms, ms = times[method][name]
            row["least_clearance_m"] = min(least[method][name], default=float("nan"))
            missed = misses[method][name]
            row["median_miss_m"] = float(np.median(missed)) if missed else float("nan")
            row["median_ms"] = float(np.median(ms)) if ms else float("nan")
            row["median_free_ms"] = float(np.median(free_ms)) if free_ms else float("nan")
            row["time_ratio"] = row["median_ms"] / row["median_free_ms"] if ms else float("nan")
    return rows


def bench_optimum(
    reacher: Reacher, tasks: list, args, samples: int, duration: float
) -> dict[str, dict[str, float]]:
    """Per scene: the constrained optimum's success, clearance and time; the answers' distance.

    ``samples`` J and ``duration`` s of the optimum (the database's). Each scene's optimum is
    a synthesizer of its own (the scene is in its NLP); the free optimum of each task, solved
    once, is the time baseline.
    """
    arm = reacher.arm
    config = SynthesisConfig(settings=OCPSettings(samples=samples))
    muscles = config.resolved_muscles(arm)
    free_solver = Synthesizer(arm, muscles, config.settings)
    tracker = Synthesizer(arm, muscles, config.settings, track_weight=1e6)
    rows = {name: {"solved": 0, "optimum_ok": 0, "both_ok": 0, "statuses": {}} for name in SCENES}
    found = {
        name: {"clearance": [], "free_s": [], "scene_s": [], "rmse": [], "effort": []}
        for name in SCENES
    }
    free_optimum = {}  # each task's, solved once
    for i, q0, target, name, asked in scene_tasks(reacher, tasks, args):
        task = Task(q0, target, duration)
        try:
            answer = reacher.solve(q0, target, clearance=asked)
        except InputError:  # refused: not a reachable task (bench_scenes counts them)
            continue
        if i not in free_optimum:
            free_optimum[i] = free_solver.solve(task)[0]
        solver = Synthesizer(arm, muscles, config.settings, clearance=OptimumClearance(arm, asked))
        best = solver.solve(task)[0]
        row, got = rows[name], found[name]
        row["solved"] += 1
        row["statuses"][best.status] = row["statuses"].get(best.status, 0) + 1
        got["free_s"].append(free_optimum[i].solve_s)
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
        "--baselines", nargs="*", choices=BASELINES, default=[], help="baselines to run too"
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="solves of each task, the least time kept"
    )
    parser.add_argument(
        "--optimum", action="store_true", help="also the constrained optimum (bench_optimum)"
    )
    parser.add_argument(
        "--cpu", action="store_true", help="time the reaches by CPU time, not solve_ms"
    )
    parser.add_argument(
        "--detour-starts",
        type=int,
        default=ReachSettings.detour_starts,
        help="the reach's detour starts (ReachSettings.detour_starts; 0: none)",
    )
    parser.add_argument(
        "--scene-primitives",
        help="make the scenes around the free answer of these primitives [--primitives]",
    )
    parser.add_argument(
        "--reachable",
        action="store_true",
        help="whether each task is shown reachable (scene_reachability.py's rule)",
    )
    parser.add_argument(
        "--reachable-cache", help="JSON file of the reachability verdicts, read and updated"
    )
    args = parser.parse_args()
    db = read_database(args.database)
    primitives = load_primitives(args.primitives)
    arm = primitives_arm(primitives, args.primitives)
    settings = ReachSettings(k=args.k, solver=args.solver, detour_starts=args.detour_starts)
    reacher = Reacher(arm, primitives, settings)
    args.scene_reacher = None
    if args.scene_primitives:
        scene_primitives = load_primitives(args.scene_primitives)
        args.scene_reacher = Reacher(
            arm, scene_primitives, ReachSettings(k=min(args.k, scene_primitives.k_max))
        )
    tasks = [(db.q0[i], arm.hand(db.q[i][:, -1])) for i in range(db.movements)]
    args.samples, args.duration, args.synthesizers = db.q.shape[2], float(db.t[0][-1]), {}
    cache = Path(args.reachable_cache) if args.reachable_cache else None
    args.reachable = (
        (json.loads(cache.read_text()) if cache is not None and cache.exists() else {})
        if args.reachable
        else None
    )
    rows = bench_scenes(reacher, tasks, args)
    print(f"{arm.name}, {args.solver}, clearance {args.clearance} m, {len(tasks)} tasks")
    print(
        "scene  answered refused   ok %  colliding ok  least clearance mm  time x free"
        "  shown reachable  ok of them"
    )
    for name, row in rows.items():
        print(
            f"{name:6s} {row['answered']:8d} {row['refused']:7d} {100 * row['ok_share']:6.1f}"
            f" {row['colliding_ok']:13d} {1e3 * row['least_clearance_m']:19.1f}"
            f" {row['time_ratio']:12.1f} {row.get('shown_reachable', '-'):>16}"
            f" {row.get('ok_of_reachable', '-'):>11}"
        )
    out = {"arm": arm.name, "solver": args.solver, "cpu": args.cpu, "scenes": rows}
    if args.baselines:
        promp = ProMPBaseline.from_database(db)
        found = bench_baselines(reacher, promp, args.baselines, tasks, args)
        print(
            "method scene  answered     ok  colliding ok  success  least clearance mm  time x free"
        )
        for method, by_scene in found.items():
            for name, row in by_scene.items():
                print(
                    f"{method:9s} {name:6s} {row['answered']:8d} {row['ok']:4d}"
                    f" {row['colliding_ok']:13d} {row['success']:8d}"
                    f" {1e3 * row['least_clearance_m']:19.1f} {row['time_ratio']:12.1f}"
                )
        out["baselines"] = found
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
        out["optimum"] = optimum
    print(json.dumps(out))


if __name__ == "__main__":
    main()
