"""The human-likeness report of a reach answer, against the recorded people's ranges.

Every measure is one of :mod:`primopt.metrics`, computed on the answer's hand path (J, 3) m
and joint path (J, n) rad over normalised time (each measure is independent of the duration):

``start_speed_ratio``, ``end_speed_ratio``
    Hand speed at the first / last sample over the peak speed
    (:func:`primopt.metrics.end_speed_ratios`).
``speed_peaks``
    Peaks of the speed profile whose prominence is at least
    :data:`primopt.metrics.PEAK_PROMINENCE` of the peak speed (:func:`primopt.metrics.speed_peaks`).
``path_ratio``
    Hand path length over the straight line between its ends (:func:`primopt.metrics.path_ratio`).
``peak_speed_time``
    When the speed peaks, as a fraction of the movement between onset and offset at 3 % of
    the peak speed (:func:`primopt.metrics.peak_speed_time`).
``joint_limit_margin_rad``
    The smallest distance to the arm's joint limits (:func:`primopt.metrics.joint_limit_margin`).

Each is checked against the 10-90 % range of the same measure over the primitives' source
movements (:class:`LikenessRanges`): computed from the recorded movements themselves (their
hand paths and joint angles as stored in the source databases that the primitives file lists;
the joint margins against the reach arm's limits), when those databases are readable. The sides
checked (:data:`CHECKED`): both for the peaks, the path ratio and the peak time; only the upper
one for the speed ratios (a hand more at rest at its ends than people's is not unlike them);
only the lower one for the margin (farther from the limits than people is not unlike them).

May use: numpy, :mod:`primopt.metrics`, :mod:`primopt.database`, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from primopt import metrics
from primopt.errors import PrimoptError

#: The measures of a report, in order.
MEASURES = (
    "start_speed_ratio",
    "end_speed_ratio",
    "speed_peaks",
    "path_ratio",
    "peak_speed_time",
    "joint_limit_margin_rad",
)
#: The sides of the recorded range each measure is checked against: (p10, p90).
CHECKED = {
    "start_speed_ratio": (False, True),
    "end_speed_ratio": (False, True),
    "speed_peaks": (True, True),
    "path_ratio": (True, True),
    "peak_speed_time": (True, True),
    "joint_limit_margin_rad": (True, False),
}
#: The percentiles of the recorded range.
PERCENTILES = (10.0, 90.0)


def measures(
    hand: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray, t: np.ndarray
) -> dict[str, float | None]:
    """The measures of :data:`MEASURES` of one movement (None where undefined).

    Parameters
    ----------
    hand
        Hand positions, shape (J, 3), m.
    q
        Joint angles, shape (J, n), rad.
    lower, upper
        Joint limits, shape (n,) each, rad.
    t
        Sample times, shape (J,), s (or normalised times).

    Returns
    -------
    dict
        Each measure's value; None when it is undefined for this movement (a hand that does
        not move, an end on the start, a margin to no limit).
    """
    out: dict[str, float | None] = dict.fromkeys(MEASURES)
    parts = {
        ("start_speed_ratio", "end_speed_ratio"): lambda: metrics.end_speed_ratios(hand, t),
        ("speed_peaks",): lambda: (metrics.speed_peaks(hand, t),),
        ("path_ratio",): lambda: (metrics.path_ratio(hand),),
        ("peak_speed_time",): lambda: (metrics.peak_speed_time(hand, t),),
        ("joint_limit_margin_rad",): lambda: (metrics.joint_limit_margin(q, lower, upper),),
    }
    for names, measure in parts.items():
        try:
            values = measure()
        except PrimoptError:
            continue  # undefined for this movement
        for name, value in zip(names, values, strict=True):
            out[name] = float(value) if np.isfinite(value) else None
    return out


@dataclass(frozen=True)
class LikenessRanges:
    """The 10-90 % range of each measure over the source movements.

    ``low``, ``high`` the percentiles by measure (None where no source movement defines it);
    ``origin`` where they come from (one line, for the report); ``movements`` how many.
    """

    low: dict[str, float | None]
    high: dict[str, float | None]
    origin: str
    movements: int

    @classmethod
    def from_sources(cls, sources: list[dict[str, object]], arm: object) -> LikenessRanges:
        """The ranges of the converged movements of the source databases a primitives file lists.

        ``sources`` :attr:`primopt.primitives.Primitives.sources` (each with its ``path``);
        ``arm`` the reach arm (its ``lower``, ``upper`` limits rad, for the margins). A source
        that cannot be read leaves the ranges without it (said in ``origin``); with none read
        every range is None.
        """
        from primopt.database import read_database

        rows, read, missing = [], [], []
        for source in sources:
            path = str(source.get("path", ""))
            try:
                db = read_database(path)
            except (PrimoptError, OSError):
                missing.append(Path(path).name or "?")
                continue
            read.append(Path(path).name)
            for k in np.flatnonzero(db.converged):
                rows.append(measures(db.hand[k].T, db.q[k].T, arm.lower, arm.upper, db.t[k]))
        origin = (
            f"10-90 % of {len(rows)} source movements of {', '.join(read)}"
            if rows
            else "no source movements readable"
        )
        if missing:
            origin += f" (not readable: {', '.join(missing)})"
        return cls.of_measures(rows, origin)

    @classmethod
    def of_measures(cls, rows: list[dict[str, float | None]], origin: str) -> LikenessRanges:
        """The ranges of movements' :func:`measures` ``rows``; ``origin`` says whose they are."""
        low, high = {}, {}
        for name in MEASURES:
            values = [r[name] for r in rows if r[name] is not None]
            p10, p90 = np.percentile(values, PERCENTILES) if values else (None, None)
            low[name] = None if p10 is None else float(p10)
            high[name] = None if p90 is None else float(p90)
        return cls(low, high, origin, len(rows))


def report(
    q: np.ndarray,
    hand: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    ranges: LikenessRanges,
) -> dict[str, object]:
    """The likeness report of one answer: each measure, its recorded range and the verdict.

    Parameters
    ----------
    q
        The answer's joint angles, shape (J, n), rad.
    hand
        Its hand positions, shape (J, 3), m.
    lower, upper
        The arm's joint limits, shape (n,) each, rad.
    ranges
        The recorded ranges.

    Returns
    -------
    dict
        ``{measure: {"value", "p10", "p90", "inside"}}`` for each of :data:`MEASURES`
        (``inside`` None when the value or its checked bounds are unknown), ``ranges`` the
        ranges' origin and ``outside`` the measures outside their range.
    """
    values = measures(hand, q, lower, upper, np.linspace(0.0, 1.0, len(hand)))
    out: dict[str, object] = {"ranges": ranges.origin}
    outside = []
    for name in MEASURES:
        value, p10, p90 = values[name], ranges.low[name], ranges.high[name]
        check_low, check_high = CHECKED[name]
        inside = None
        bounds = [b for b, checked in ((p10, check_low), (p90, check_high)) if checked]
        if value is not None and all(b is not None for b in bounds):
            inside = not ((check_low and value < p10) or (check_high and value > p90))
            if not inside:
                outside.append(name)
        out[name] = {"value": value, "p10": p10, "p90": p90, "inside": inside}
    out["outside"] = outside
    return out


def warning_line(likeness: dict[str, object]) -> str | None:
    """One line naming the measures of a report outside their range (None if none)."""
    parts = []
    for name in likeness.get("outside", []):
        entry = likeness[name]
        parts.append(
            f"{name} {entry['value']:.3g} (recorded 10-90 %: "
            f"{_bound(entry['p10'])}-{_bound(entry['p90'])})"
        )
    return "not like the recorded people: " + ", ".join(parts) if parts else None


def _bound(value: float | None) -> str:
    """A range bound in a warning line."""
    return "?" if value is None else f"{value:.3g}"
