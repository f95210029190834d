"""How often does a database movement have a lower-cost optimum? A multi-start check.

Re-solves a random sample of a database's converged movements from several initial guesses
(``primopt.synthesis.multistart``) and reports how often, and by how much, a lower cost exists.
Prints a table and one JSON line.

Usage: ``python scripts/multistart_check.py DB.h5 [--sample N] [--starts K] [--seed S]``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from primopt.database import read_database
from primopt.errors import DatabaseError
from primopt.synthesis.multistart import multistart_solve
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, synthesizer


def multistart_check(path: str, sample: int, starts: int, seed: int) -> dict[str, object]:
    """Run the check on ``sample`` movements of the database at ``path``."""
    db = read_database(path)
    p, arm = db.params, db.params["arm"]
    config = SynthesisConfig(
        model=p["model"],
        tip_frame=arm["tip_frame"],
        gravity=arm["gravity"],
        settings=OCPSettings(samples=int(db.attrs["samples"])),
        rest_posture=tuple(p.get("rest_posture", arm["rest_posture"])),
    )
    syn = synthesizer(config)
    if syn.arm.urdf_sha256 != db.attrs["model_sha256"]:
        raise DatabaseError(
            f"{path} was built with model sha256 {db.attrs['model_sha256']}, "
            f"the model file now has {syn.arm.urdf_sha256}: rebuild it first"
        )
    rng = np.random.default_rng(seed)
    ok = np.flatnonzero(db.converged)
    picks = rng.choice(ok, size=min(sample, ok.size), replace=False)
    rows = []
    print(f"{'movement':>8} {'stored cost':>11} {'best cost':>10} {'better %':>8} {'rms rad':>8}")
    for k in sorted(picks):
        task = db.movement(int(k)).task
        result = multistart_solve(syn, task, rng, starts)
        better = (db.cost[k] - result.best.cost) / db.cost[k]
        rms = float(np.sqrt(np.mean((result.best.q - db.q[k].T) ** 2)))
        rows.append((int(db.index[k]), float(db.cost[k]), result.best.cost, better, rms))
        print(
            f"{rows[-1][0]:8d} {rows[-1][1]:11.4f} {rows[-1][2]:10.4f} "
            f"{100 * better:8.2f} {rms:8.3f}"
        )
    gains = np.array([r[3] for r in rows])
    return {
        "check": "multistart",
        "database": path,
        "sampled": len(rows),
        "starts": starts,
        "lower_cost_found": int(np.sum(gains > 1e-6)),
        "lower_cost_fraction": float(np.mean(gains > 1e-6)),
        "improvement_median": float(np.median(gains)),
        "improvement_max": float(gains.max()),
        "joint_rms_to_stored_max_rad": float(max(r[4] for r in rows)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("database", metavar="DB.h5")
    parser.add_argument("--sample", type=int, default=20, help="movements to check [20]")
    parser.add_argument("--starts", type=int, default=4, help="initial guesses per task [4]")
    parser.add_argument("--seed", type=int, default=0, help="random seed [0]")
    a = parser.parse_args()
    print(json.dumps(multistart_check(a.database, a.sample, a.starts, a.seed)))


if __name__ == "__main__":
    main()
