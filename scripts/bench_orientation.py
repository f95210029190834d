"""Reach with a hand orientation: the time cost of the end orientation rows, on the same tasks.

Tasks (grasp tasks of a database): a database task's start posture; its end posture moved by
uniform +-``spread`` rad per joint, kept 0.05 rad inside the limits; the target is that
posture's hand and the asked orientation its tip rotation (a pose the arm takes). Each task is
solved interleaved, in one process, three ways by one reacher: the position alone, with the
whole orientation (``--orientation``) and with its z axis only (``--approach``); the times
include the orientation's pre-check. Each answer's orientation error is measured by pinocchio's
forward kinematics of the full URDF (seen from the base frame). Prints a table and one JSON line.

    OPENBLAS_NUM_THREADS=1 python scripts/bench_orientation.py \
        --database out/robots/hrp2.h5 --primitives out/robots/hrp2_p.h5 --k 15 --rounds 4
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import PrimoptError
from primopt.files import primitives_arm
from primopt.handpose import HandOrientation, matrix_quaternion
from primopt.metrics import min_jerk_profile
from primopt.primitives import load_primitives
from primopt.reach.reacher import Reacher, ReachSettings

#: The ways each task is asked: the position alone, the whole rotation, the z axis only.
MODES = ("position", "orientation", "approach")


def grasp_tasks(arm: ArmModel, db, rounds: int, spread: float, rng: np.random.Generator):
    """(q0 (n,) rad, target (3,) m, end posture (n,) rad) of each database task, ``rounds`` x."""
    tasks = []
    for _ in range(rounds):
        for i in range(db.movements):
            end = db.q[i][:, -1] + rng.uniform(-spread, spread, arm.n)
            end = np.clip(end, arm.lower + 0.05, arm.upper - 0.05)
            tasks.append((db.q0[i], arm.hand(end), end))
    return tasks


def full_rotation(arm: ArmModel, full: pin.Model, q: np.ndarray) -> np.ndarray:
    """The tip frame's rotation (3, 3) in the base frame by the full URDF ``full`` at ``q``."""
    data = full.createData()
    qf = pin.neutral(full)
    for name, value in [*arm.locked.items(), *zip(arm.joint_names, q, strict=True)]:
        qf[full.joints[full.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(full, data, qf)
    base = data.oMf[full.getFrameId(arm.base_frame)]
    return base.rotation.T @ data.oMf[full.getFrameId(arm.tip_frame)].rotation


def slerp_gap(arm: ArmModel, q: np.ndarray, asked: np.ndarray) -> float:
    """The largest angle (rad) of the hand's orientation along ``q`` (J, n) from the slerp.

    The slerp from the start orientation to ``asked`` (3, 3), timed by the minimum-jerk
    profile of the position's reference path.
    """
    start = arm.tip_rotation(q[0])
    turn = np.asarray(pin.log3(start.T @ asked))
    profile = min_jerk_profile(np.linspace(0.0, 1.0, len(q)))
    gaps = [
        np.linalg.norm(pin.log3((start @ pin.exp3(s * turn)).T @ arm.tip_rotation(qj)))
        for s, qj in zip(profile, q, strict=True)
    ]
    return float(max(gaps))


def bench_orientation(
    arm: ArmModel, reacher: Reacher, tasks: list, tolerance_deg: float = 0.5
) -> dict[str, object]:
    """Solve ``tasks`` in every mode, interleaved; per mode its times, statuses and errors."""
    full = pin.buildModelFromUrdf(str(arm.urdf_path))
    tol = math.radians(tolerance_deg)
    out = {m: {"ms": [], "status": [], "angle": [], "final_m": []} for m in MODES}
    for q0, target, end in tasks:
        rotation = full_rotation(arm, full, end)
        asked = {
            "position": None,
            "orientation": HandOrientation(matrix_quaternion(rotation), tolerance_rad=tol),
            "approach": HandOrientation(approach=rotation[:, 2], tolerance_rad=tol),
        }
        for mode in MODES:
            try:
                result = reacher.solve(q0, target, orientation=asked[mode])
            except PrimoptError:  # refused by the pre-check
                out[mode]["status"].append("refused")
                continue
            reached = full_rotation(arm, full, result.q[-1])
            angle = float(np.linalg.norm(pin.log3(rotation.T @ reached)))
            if mode != "orientation":  # the z axis's angle only
                zs, zt = reached[:, 2], rotation[:, 2]
                angle = float(np.arctan2(np.linalg.norm(np.cross(zs, zt)), zs @ zt))
            if mode == "orientation":
                out[mode].setdefault("slerp_gap", []).append(slerp_gap(arm, result.q, rotation))
            out[mode]["ms"].append(result.solve_ms)
            out[mode]["status"].append(result.status)
            out[mode]["angle"].append(angle)
            out[mode]["final_m"].append(result.final_error_m)
    rows = {}
    base = np.array(out["position"]["ms"])
    for mode in MODES:
        ms = np.array(out[mode]["ms"])
        statuses = out[mode]["status"]
        answered = [s for s in statuses if s != "refused"]
        oks = [a for a, s in zip(out[mode]["angle"], answered, strict=True) if s == "ok"]
        rows[mode] = {
            "tasks": len(statuses),
            "ok": statuses.count("ok"),
            "refused": statuses.count("refused"),
            "not_ok": len(statuses) - statuses.count("ok") - statuses.count("refused"),
            "ms_median": float(np.median(ms)),
            "ms_p95": float(np.percentile(ms, 95)),
            "max_angle_ok_deg": float(np.degrees(max(oks))) if oks else None,
            "max_angle_deg": float(np.degrees(max(out[mode]["angle"]))),
            "max_final_mm": float(1e3 * max(out[mode]["final_m"])),
        }
        if "slerp_gap" in out[mode]:
            rows[mode]["slerp_gap_deg_median"] = float(
                np.degrees(np.median(out[mode]["slerp_gap"]))
            )
            rows[mode]["slerp_gap_deg_max"] = float(np.degrees(np.max(out[mode]["slerp_gap"])))
        if len(ms) == len(base):
            rows[mode]["ratio_median"] = float(np.median(ms / base))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--database", required=True, help="the database the tasks come from")
    ap.add_argument("--primitives", required=True, help="primitives of that database")
    ap.add_argument("--k", type=int, default=15)
    ap.add_argument("--rounds", type=int, default=4, help="tasks per database task")
    ap.add_argument("--spread", type=float, default=0.3, help="end posture spread (rad)")
    ap.add_argument("--solver", default="gn", choices=["gn", "ipopt"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    primitives = load_primitives(args.primitives)
    arm = primitives_arm(primitives, args.primitives)
    db = read_database(args.database)
    reacher = Reacher(arm, primitives, ReachSettings(k=args.k, solver=args.solver))
    tasks = grasp_tasks(arm, db, args.rounds, args.spread, np.random.default_rng(args.seed))
    reacher.solve(*tasks[0][:2])  # the first query's one-off costs out of the timing
    rows = bench_orientation(arm, reacher, tasks)
    print(
        f"{'mode':<12} {'ok/not/refused':>15} {'ms med':>7} {'p95':>7} {'x pos':>6} {'max deg':>9}"
    )
    for mode, r in rows.items():
        angle = r["max_angle_ok_deg"]
        print(
            f"{mode:<12} {r['ok']:>6}/{r['not_ok']}/{r['refused']:<6} {r['ms_median']:>7.2f} "
            f"{r['ms_p95']:>7.2f} {r.get('ratio_median', float('nan')):>6.2f} "
            f"{'' if angle is None else f'{angle:.1e}':>9}"
        )
    print(json.dumps({"arm": arm.name, "k": args.k, "solver": args.solver, "rows": rows}))


if __name__ == "__main__":
    main()
