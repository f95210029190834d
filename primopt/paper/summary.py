"""Database summaries: solver records and the human-likeness of the stored movements.

May use: numpy, :mod:`primopt.database`, :mod:`primopt.metrics`.
"""

from __future__ import annotations

import numpy as np

from primopt.database import Database
from primopt.metrics import joint_limit_contact, peak_speed_time, straightness


def _median(values: np.ndarray) -> float | None:
    """Median of the finite values, None when there are none (recorded databases: no solves)."""
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else None


def summarize(db: Database) -> dict[str, object]:
    """Key numbers of a database (the ``primopt db info`` JSON).

    Kinematic statistics (straightness, time of peak hand speed as a fraction of the movement,
    joint-limit contact) are over the converged movements only; ``None`` where there are none.
    """
    ok = np.flatnonzero(db.converged)
    hands = [db.hand[k].T for k in ok]
    straight = np.array([straightness(h) for h in hands]) if hands else np.zeros(0)
    peaks = np.array([peak_speed_time(h, db.t[k]) for h, k in zip(hands, ok, strict=True)])
    lower, upper = db.params.get("lower_rad"), db.params.get("upper_rad")
    contact = None
    if lower is not None and ok.size:
        # continuous joints have no limits (null in the file): never in contact
        lo = np.array([-np.inf if v is None else v for v in lower], dtype=float)
        hi = np.array([np.inf if v is None else v for v in upper], dtype=float)
        touches = [joint_limit_contact(db.q[k].T, lo, hi) for k in ok]
        contact = float(np.mean(touches))
    return {
        "movements": db.movements,
        "planned": len(db.plan),
        "complete": db.movements == len(db.plan),
        "converged": int(ok.size),
        "failed": int(db.movements - ok.size),
        "samples": int(db.attrs["samples"]),
        "duration_s": _median(db.duration),
        "model": db.attrs["model_name"],
        "model_sha256": db.attrs["model_sha256"],
        "source": db.attrs["source"],
        "sequence": db.plan.sequence,
        "solve_seconds_median": _median(db.solve_s[ok]),
        "iterations_median": _median(db.iterations[ok]),
        "final_error_max_m": float(db.final_error_m[ok].max()) if ok.size else None,
        "straightness_median": _median(straight),
        "straightness_p90": float(np.percentile(straight, 90)) if straight.size else None,
        "peak_speed_time_median": _median(peaks),
        "peak_speed_time_p90": float(np.percentile(peaks, 90)) if peaks.size else None,
        "joint_limit_contact_fraction": contact,
    }
