"""The balance check at the samples against the check along the executed spline.

For every converged movement of a database built with ``--balance-margin``: the ZMP margin by
second-order finite differences of the samples (the check before, and what the solvers' ZMP
rows impose), the ZMP margin along the quintic spline export executes
(:func:`primopt.balance.check.balance_report`), and, given the JSON lines of
``primopt replay DB --json``, whether the floating-base replay was ok. Prints a table.

    python scripts/bench_dense_balance.py DB.h5 --replay REPLAY.jsonl
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from primopt.balance.check import balance_report, zmp_path
from primopt.balance.standing import StandingBalance
from primopt.files import database_arm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("database")
    parser.add_argument("--replay", help="the JSON lines of `primopt replay DB --json`")
    args = parser.parse_args()
    from primopt.database import read_database

    db = read_database(args.database)
    arm = database_arm(db, args.database)
    balance = StandingBalance(arm, db.params["balance_margin_m"])
    replayed = {}
    if args.replay:
        with open(args.replay) as lines:
            replayed = {r["movement"]: r["ok"] for r in map(json.loads, lines) if "movement" in r}
    print(
        "| movement | ZMP margin at the samples (mm) | ZMP margin along the spline (mm) "
        "| check | replay |"
    )
    print("|---|---|---|---|---|")
    flagged = 0
    for k, index in enumerate(db.index):
        if not db.converged[k]:
            continue
        t, q = db.t[k].astype(float), db.q[k].T.astype(float)
        qd = np.gradient(q, t, axis=0, edge_order=2)
        qdd = np.gradient(qd, t, axis=0, edge_order=2)
        sampled = balance.support.margin(zmp_path(balance.robot, balance.support, q, qd, qdd))
        report = balance_report(balance.robot, balance.support, t, q, balance.margin)
        flagged += not report.ok
        replay = replayed.get(int(index))
        print(
            f"| {index} | {1e3 * sampled.min():.1f} | {1e3 * report.zmp_margin_m:.1f} "
            f"| {'ok' if report.ok else 'Unbalanced'} "
            f"| {'' if replay is None else ('ok' if replay else 'FAILED')} |"
        )
    print(f"flagged {flagged} of {int(np.sum(db.converged))}")


if __name__ == "__main__":
    main()
