"""Reach answers with a hand orientation against the energy optimum with the same orientation.

The grasp tasks of ``bench_orientation.py`` (a database task's start posture, its end posture
moved by uniform +-``spread`` rad per joint; the target that posture's hand, the asked
orientation its tip rotation). Each task is answered by the reacher and solved by the OCP
(``primopt synthesize``'s :class:`~primopt.synthesis.ocp.Synthesizer`, one start, at the
database's samples and duration, the default muscles: a database of ``primopt build-db``
without model options, HRP-2), both with the position alone and with the whole end
orientation. Each reach answer is scored against the optimum of the same constraints
(:func:`primopt.synthesis.likeness.score`): the joint RMSE to it, rad, and its effort ratio,
the least effort that follows the answer (the tracking synthesizer, ``--track-weight``) over
the optimum's. The end orientation of each movement is measured by pinocchio's forward
kinematics. Prints a table and one JSON line.

    OPENBLAS_NUM_THREADS=1 python scripts/bench_orientation_optimum.py \
        --database out/hrp2.h5 --primitives out/hrp2_p.h5 --k 15 --rounds 1
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
from bench_orientation import grasp_tasks  # (a script beside this one)

from primopt.database import read_database
from primopt.errors import PrimoptError
from primopt.files import primitives_arm
from primopt.handpose import HandOrientation, matrix_quaternion, orientation_error
from primopt.movement import Task
from primopt.primitives import load_primitives
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.synthesis.likeness import score
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer

#: The ways each task is asked: the position alone, the whole rotation.
MODES = ("position", "orientation")


def compare(reacher: Reacher, solvers: dict, tracker: Synthesizer, tasks: list, duration: float):
    """Per mode: the reach answers' joint RMSE to the optimum, effort ratio, statuses, angles."""
    arm = reacher.arm
    out = {m: {"rmse": [], "effort": [], "status": [], "angle": []} for m in MODES}
    for q0, target, end in tasks:
        asked = HandOrientation(matrix_quaternion(arm.tip_rotation(end)))
        for mode in MODES:
            kw = {} if mode == "position" else {"orientation": asked}
            try:
                answer = reacher.solve(q0, target, **kw)
                best, _ = solvers[mode].solve(Task(q0, target, duration), **kw)
            except PrimoptError:  # refused by the pre-check
                out[mode]["status"].append("refused")
                continue
            status = f"{answer.status}/{'ok' if best.converged else best.status}"
            out[mode]["status"].append(status)
            if status != "ok/ok":
                continue
            s = score(answer.q, best, arm, tracker)
            out[mode]["rmse"].append(s.joint_rmse_rad)
            out[mode]["effort"].append(s.effort_ratio)
            out[mode]["angle"].append(
                max(orientation_error(arm, q[-1], asked) for q in (answer.q, best.q))
            )
    rows = {}
    for mode in MODES:
        o = out[mode]
        rows[mode] = {
            "tasks": len(o["status"]),
            "both_ok": o["status"].count("ok/ok"),
            "statuses": {s: o["status"].count(s) for s in sorted(set(o["status"]))},
            "joint_rmse_rad_median": float(np.median(o["rmse"])),
            "joint_rmse_rad_p90": float(np.percentile(o["rmse"], 90)),
            "effort_ratio_median": float(np.nanmedian(o["effort"])),
            "effort_ratio_p90": float(np.nanpercentile(o["effort"], 90)),
            "max_orientation_error_deg": float(math.degrees(max(o["angle"]))),
        }
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--database", required=True, help="the database the tasks come from")
    ap.add_argument("--primitives", required=True, help="primitives of that database")
    ap.add_argument("--k", type=int, default=15)
    ap.add_argument("--rounds", type=int, default=1, help="tasks per database task")
    ap.add_argument("--spread", type=float, default=0.3, help="end posture spread (rad)")
    ap.add_argument("--track-weight", type=float, default=1e6, help="per rad^2 s [1e6]")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    primitives = load_primitives(args.primitives)
    arm = primitives_arm(primitives, args.primitives)
    db = read_database(args.database)
    # the default synthesis (HRP-2's muscles), as the database of build-db without options
    config = SynthesisConfig(settings=OCPSettings(samples=db.q.shape[2]))
    muscles = config.resolved_muscles(arm)
    solvers = {
        "position": Synthesizer(arm, muscles, config.settings),
        "orientation": Synthesizer(arm, muscles, config.settings, orientation="orientation"),
    }
    tracker = Synthesizer(arm, muscles, config.settings, track_weight=args.track_weight)
    reacher = Reacher(arm, primitives, ReachSettings(k=args.k))
    tasks = grasp_tasks(arm, db, args.rounds, args.spread, np.random.default_rng(args.seed))
    rows = compare(reacher, solvers, tracker, tasks, float(db.t[0][-1]))
    print(f"{'mode':<12} {'both ok':>8} {'RMSE med':>9} {'p90':>6} {'effort med':>11} {'p90':>6}")
    for mode, r in rows.items():
        print(
            f"{mode:<12} {r['both_ok']:>4}/{r['tasks']:<3} {r['joint_rmse_rad_median']:>9.3f} "
            f"{r['joint_rmse_rad_p90']:>6.3f} {r['effort_ratio_median']:>11.2f} "
            f"{r['effort_ratio_p90']:>6.2f}"
        )
    print(json.dumps({"arm": arm.name, "k": args.k, "rows": rows}))


if __name__ == "__main__":
    main()
