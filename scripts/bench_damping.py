r"""Joint travel and limit contact of the movements of databases (damping-free URDFs).

For each database: the damping its arm used (``params["arm"]``, rebuilt from the file), the
fraction of converged movements within 0.01 rad of a joint limit, each joint's travel
sum_k |q[k+1] - q[k]| over the stored samples (rad; median and max over the movements), the
contact per joint, and the straightness and peak-speed time of ``primopt db info``. Prints a
markdown table and one JSON line per database.

    primopt build-db ur10.h5 --model UR10.urdf --tip-frame tool0 --grid small --samples 30 \\
        --workers 1 [--damping 0,0,0,0,0,0]
    python scripts/bench_damping.py ur10_before.h5 ur10_after.h5
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.files import params_arm
from primopt.metrics import joint_limit_contact
from primopt.paper.summary import summarize

#: Distance to a limit that counts as contact here, rad.
CONTACT_TOL = 0.01


def measure(path: str, arm: ArmModel | None = None) -> dict[str, object]:
    """Travel, limit contact and human-likeness of the converged movements of ``path``.

    ``arm``: the arm of the movements (default: the one the file records).
    """
    db = read_database(path)
    arm = arm or params_arm(db.params, path)
    ok = np.flatnonzero(db.converged)
    q = [db.q[k].T for k in ok]  # each (S, n), rad
    travel = np.array([np.abs(np.diff(qk, axis=0)).sum(axis=0) for qk in q])  # (M, n), rad
    touches = [joint_limit_contact(qk, arm.lower, arm.upper, CONTACT_TOL) for qk in q]
    lo, hi = arm.lower, arm.upper
    by_joint = [
        np.mean([joint_limit_contact(qk[:, [h]], lo[[h]], hi[[h]], CONTACT_TOL) for qk in q])
        for h in range(arm.n)
    ]
    info = summarize(db)
    worst = np.unravel_index(int(np.argmax(travel)), travel.shape)
    return {
        "path": path,
        "model": arm.name,
        "damping": (db.params.get("arm") or {}).get("damping"),
        "damping_used": arm.damping.tolist(),
        "joints": arm.joint_names,
        "movements": int(db.movements),
        "converged": int(ok.size),
        "limit_contact_fraction": float(np.mean(touches)),
        "limit_contact_by_joint": [float(v) for v in by_joint],
        "travel_median_rad": np.median(travel, axis=0).tolist(),
        "travel_max_rad": travel.max(axis=0).tolist(),
        "travel_max": {"rad": float(travel[worst]), "joint": arm.joint_names[worst[1]]},
        "straightness_median": info["straightness_median"],
        "peak_speed_time_median": info["peak_speed_time_median"],
    }


def table(rows: list[dict[str, object]]) -> str:
    """A markdown table of :func:`measure`'s rows."""
    lines = [
        "| database | converged | limit contact | travel median per joint (rad) "
        "| largest travel (rad, joint) | straightness | peak time |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        med = ", ".join(f"{v:.2f}" for v in r["travel_median_rad"])
        worst = r["travel_max"]
        lines.append(
            f"| {r['path']} | {r['converged']}/{r['movements']} "
            f"| {100 * r['limit_contact_fraction']:.0f} % | {med} "
            f"| {worst['rad']:.2f} {worst['joint']} | {r['straightness_median']:.3f} "
            f"| {r['peak_speed_time_median']:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("databases", nargs="+", metavar="DB.h5")
    args = parser.parse_args()
    rows = [measure(p) for p in args.databases]
    print(table(rows))
    for row in rows:
        print(json.dumps(row))


if __name__ == "__main__":
    main()
