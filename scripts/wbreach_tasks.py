"""Reach tasks for a whole-body database: new balanced targets, some beyond the arm alone.

The targets are hand positions of random balanced postures of the ``torso+arm`` chain (the
whole robot's CoM at least ``--target-margin`` inside the feet, pinocchio on the full model,
in front of the pelvis on the hand's side: ``bench_wholebody.balanced_hands``) that keep the
reach's self-clearance (``--clearance``, the reach's default: the self pairs the reach checks
at least that far apart, ``bench_wholebody.self_clear``; a target whose own posture has the
hand in the thigh is no fair target), at least
``--away`` m from every target of the database (``--db-targets``, pelvis frame), spread by
farthest-point sampling: ``--beyond`` of them that the arm alone (``--chain arm``, the torso
locked) does not reach (``primopt.tasks.placement.unreachable``), the rest that it does.
Writes a ``reach --tasks`` file (from the chain's rest posture, ``--duration`` s each) and
prints one JSON line per target (pelvis frame, whether the arm alone reaches it).

    python scripts/wbreach_tasks.py --db-targets out/wbreach/targets.json \
        --out out/wbreach/talos_tasks.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from bench_wholebody import TIP, URDF, balanced_hands, humanoid, spread, to_pelvis

from primopt.reach.defaults import CLEARANCE_M
from primopt.tasks.placement import unreachable


def arm_alone_misses(model: str, tip_frame: str, points: np.ndarray) -> np.ndarray:
    """Whether the arm alone (the torso locked) reaches none of ``points`` (P, 3), pelvis frame."""
    arm = humanoid(model, tip_frame, "arm")
    rotation, origin = to_pelvis(arm)
    missed = np.zeros(len(points), dtype=bool)
    missed[unreachable(arm, (points - origin) @ rotation)] = True
    return missed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=URDF, help="URDF (path, or under example-robot-data)")
    parser.add_argument("--tip-frame", default=TIP, help="the hand frame of --model")
    parser.add_argument("--db-targets", required=True, help="the database's targets (JSON, m)")
    parser.add_argument("--count", type=int, default=10, help="targets in all")
    parser.add_argument("--beyond", type=int, default=5, help="of them beyond the arm alone")
    parser.add_argument("--away", type=float, default=0.1, help="from the database's (m)")
    parser.add_argument("--target-margin", type=float, default=0.04, help="CoM margin (m)")
    parser.add_argument(
        "--clearance", type=float, default=CLEARANCE_M, help="self-clearance kept (m)"
    )
    parser.add_argument("--draws", type=int, default=1500)
    parser.add_argument("--candidates", type=int, default=60, help="checked for the arm alone")
    parser.add_argument("--duration", type=float, default=1.0, help="of each reach (s)")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", required=True, help="the tasks file to write")
    args = parser.parse_args()
    if not (np.isfinite(args.clearance) and args.clearance >= 0):
        parser.error(f"--clearance {args.clearance}: a distance >= 0 m")
    whole = humanoid(args.model, args.tip_frame, "torso+arm")
    rotation, origin = to_pelvis(whole)
    hands = balanced_hands(whole, args.target_margin, args.draws, args.seed, args.clearance)
    known = np.array(json.loads(Path(args.db_targets).read_text()), dtype=float)
    known = known @ rotation.T + origin
    away = np.linalg.norm(hands[:, None] - known[None], axis=2).min(axis=1) >= args.away
    candidates = spread(hands[away], min(args.candidates, int(away.sum())))
    missed = arm_alone_misses(args.model, args.tip_frame, candidates)
    beyond = spread(candidates[missed], min(args.beyond, int(missed.sum()))) if missed.any() else []
    within = spread(candidates[~missed], args.count - len(beyond))
    tasks = []
    for point, alone in [(p, False) for p in beyond] + [(p, True) for p in within]:
        print(json.dumps({"target_pelvis": point.round(4).tolist(), "arm_alone_reaches": alone}))
        local = (point - origin) @ rotation
        tasks.append(
            {
                "q0": whole.rest_posture.tolist(),
                "target": local.round(4).tolist(),
                "duration": args.duration,
            }
        )
    Path(args.out).write_text(json.dumps(tasks), encoding="utf-8")


if __name__ == "__main__":
    main()
