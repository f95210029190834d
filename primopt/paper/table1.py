"""The paper's Table I: reach error and solve time against the number of primitives K.

The protocol of the paper's section IV-B: targets are the database's grid points (the
``paper`` grid for HRP-2) shifted uniformly in +-10 cm per axis, start postures are database
start postures plus uniform +-5 deg per joint (clipped into the limits). Each query is
answered for every K, objective and terminal-constraint setting with the same primitives.
May use: numpy, :mod:`primopt.arm`, :mod:`primopt.database`, :mod:`primopt.errors`,
:mod:`primopt.files`, :mod:`primopt.primitives`, :mod:`primopt.reach.reacher`.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from pathlib import Path

import numpy as np

from primopt.arm import ArmModel
from primopt.database import Database, read_database
from primopt.errors import DatabaseError, InputError
from primopt.files import database_arm
from primopt.primitives import Primitives, displacements, extract, load_primitives, rank
from primopt.reach.reacher import OBJECTIVES, PRIORS, Reacher, ReachSettings

#: The paper's numbers of primitives.
PAPER_K = (6, 8, 10, 12, 14, 16, 18, 20)
#: Most queries per setting (they are built up front: a bound on memory).
MAX_QUERIES = 100_000


def paper_queries(
    db: Database, arm: ArmModel, tasks: int, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``tasks`` queries of the paper's protocol: (start posture (n,) rad, target (3,) m).

    A target is a point of the database's own grid (the paper's for HRP-2) shifted by
    +-10 cm per axis; a start is a database start posture plus +-5 deg per joint.
    """
    if not (isinstance(tasks, int) and tasks >= 1):
        raise InputError("tasks", tasks, "a positive number of queries")
    points = db.plan.grid_points
    out = []
    for _ in range(tasks):
        target = points[rng.integers(len(points))] + rng.uniform(-0.10, 0.10, 3)
        q0 = db.q0[rng.integers(len(db.q0))] + np.deg2rad(rng.uniform(-5.0, 5.0, arm.n))
        out.append((np.clip(q0, arm.lower, arm.upper), target))
    return out


@dataclass
class Row:
    """One line of the table: K, objective, terminal constraint, prior.

    ``prior`` is ``task`` (the learned weight prior) or ``none`` (the paper's method).
    """

    k: int
    objective: str
    exact_target: bool
    prior: str
    mean_error_cm: float
    mean_ms: float
    median_ms: float
    p95_ms: float
    ok: int
    infeasible: int
    failed: int


def table1(
    database: str | Path,
    *,
    primitives: str | Path | None = None,
    ks: tuple[int, ...] = PAPER_K,
    tasks: int = 100,
    rng: np.random.Generator,
    objectives: tuple[str, ...] = OBJECTIVES,
    exact: tuple[bool, ...] = (True, False),
    priors: tuple[str, ...] = PRIORS,
    allow_partial: bool = True,
    arm: ArmModel | None = None,
) -> list[Row]:
    """Answer the protocol's queries for every K, objective and terminal setting.

    Needs a synthesized database; its arm is rebuilt from the file unless ``arm`` (of the
    same joints) is given. ``allow_partial=False`` refuses one whose plan is not finished.
    """
    if not (isinstance(tasks, int) and 1 <= tasks <= MAX_QUERIES):
        raise InputError("tasks", tasks, f"a number of queries in [1, {MAX_QUERIES}]")
    db = read_database(database, allow_partial=allow_partial)
    if not ({"arm", "model"} & set(db.params)):
        raise DatabaseError(
            f"{database}: a {db.attrs.get('source')} database without an arm model; "
            "Table I needs a synthesized database (build-db)"
        )
    arm = database_arm(db, str(database), arm)
    if primitives:
        p: Primitives = load_primitives(primitives)
    else:
        k_max = min(max(ks), rank(displacements(db)))
        p = extract([database], k_max=k_max, allow_partial=allow_partial)
    if not ks or max(ks) > p.k_max:
        raise InputError("k", list(ks), f"numbers of primitives in [1, {p.k_max}]")
    queries = paper_queries(db, arm, tasks, rng)
    rows = []
    for k in ks:
        for objective, hard, prior in product(objectives, exact, priors):
            settings = ReachSettings(k=k, objective=objective, exact_target=hard, prior=prior)
            reacher = Reacher(arm, p, settings)
            results = [reacher.solve(q0, target) for q0, target in queries]
            ms = np.array([r.solve_ms for r in results])
            status = [r.status for r in results]
            rows.append(
                Row(
                    k=k,
                    objective=objective,
                    exact_target=hard,
                    prior=prior,
                    mean_error_cm=100 * float(np.mean([r.final_error_m for r in results])),
                    mean_ms=float(ms.mean()),
                    median_ms=float(np.median(ms)),
                    p95_ms=float(np.percentile(ms, 95)),
                    ok=status.count("ok"),
                    infeasible=status.count("infeasible"),
                    failed=status.count("failed"),
                )
            )
    return rows


def markdown(rows: list[Row]) -> str:
    """The table as markdown, one line per row."""
    lines = [
        "| K | objective | terminal constraint | prior | mean error (cm) "
        "| mean / median / p95 time (ms) | ok / infeasible / failed |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.k} | {r.objective} | {'yes' if r.exact_target else 'no'} | {r.prior} "
            f"| {r.mean_error_cm:.4f} | {r.mean_ms:.1f} / {r.median_ms:.1f} / {r.p95_ms:.1f} "
            f"| {r.ok} / {r.infeasible} / {r.failed} |"
        )
    return "\n".join(lines) + "\n"
