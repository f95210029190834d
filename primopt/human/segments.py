"""A marker trial cut into its reaches: movements from rest to rest, outbound or return.

:func:`find_reaches` takes the hand speed and the hand's distance to a reference point (the
shoulder, or a target whose distance shrinks on an outbound reach) and returns every reach of
the trial, in time order, each with its phase and its index. The rules and their thresholds
are those of ``docs/mocap.md`` (section "Segments"):

1. **Movements**: the hand rests where its speed is below :data:`REST_FRACTION` of the
   trial's peak speed for at least :data:`MIN_REST_S`; a movement runs from the last frame
   of one rest to the first frame of the next. A movement whose peak speed is below
   :data:`MIN_PEAK_FRACTION` of the trial's peak or below :data:`MIN_PEAK_SPEED` is noise.
2. **Phases**: inside a movement, the radial speed (the rate of change of the distance,
   low-passed at :data:`PHASE_CUTOFF_HZ`) is split into stretches of one sign where its
   magnitude is at least :data:`PHASE_FRACTION` of the movement's peak radial speed; a
   stretch that changes the distance by less than :data:`MIN_TRAVEL_M` is not a reach, and
   neighbouring stretches of the same sign are one reach. Growing: ``outbound``; shrinking:
   ``return``. The first reach of a movement starts at the movement's start and the last
   ends at its end, unless that end is the recording's (then the stretch's own end is used:
   the hand is not at rest there).

May use: numpy, :mod:`primopt.human.signals`, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.errors import InputError
from primopt.human.signals import lowpass, runs

#: Phases of a reach: the hand moving away from the reference (or toward the target), back.
PHASES = ("outbound", "return")
#: Fraction of the trial's peak hand speed below which the hand is at rest.
REST_FRACTION = 0.05
#: Shortest rest between two movements, s (a shorter slow stretch is inside a movement).
MIN_REST_S = 0.1
#: Slowest peak hand speed of a movement, m/s.
MIN_PEAK_SPEED = 0.05
#: Smallest peak speed of a movement relative to the trial's peak (below: noise, a tremor).
MIN_PEAK_FRACTION = 0.2
#: Fraction of a movement's peak radial speed that starts and ends a phase.
PHASE_FRACTION = 0.1
#: Low-pass cut-off of the distance before its rate is taken, Hz (removes strokes such as
#: brushing, a few Hz, from the phases).
PHASE_CUTOFF_HZ = 2.0
#: Smallest change of the distance of a reach, m.
MIN_TRAVEL_M = 0.10


@dataclass(frozen=True)
class Reach:
    """One reach of a trial.

    Parameters
    ----------
    start, stop
        First and last frame (inclusive).
    phase
        One of :data:`PHASES`.
    segment
        Index of the reach among the trial's reaches (both phases), from 0.
    travel_m
        Change of the distance to the reference over the reach (> 0 outbound), m.
    peak_speed
        Peak hand speed of the reach, m/s.
    """

    start: int
    stop: int
    phase: str
    segment: int
    travel_m: float
    peak_speed: float


@dataclass(frozen=True)
class Segmentation:
    """The reaches of a trial and what was found besides them.

    Parameters
    ----------
    reaches
        Every reach, in time order.
    movements
        Movements from rest to rest (noise excluded).
    peak_speed
        The trial's peak hand speed, m/s.
    """

    reaches: tuple[Reach, ...]
    movements: int
    peak_speed: float

    def summary(self) -> str:
        """What the trial holds, in words.

        E.g. ``2 movements (peak hand speed 0.91 m/s): return 0.34 m, outbound 0.39 m``.
        """
        if self.peak_speed < MIN_PEAK_SPEED:
            return f"no movement: peak hand speed {self.peak_speed:.3f} m/s"
        found = ", ".join(f"{r.phase} {abs(r.travel_m):.2f} m" for r in self.reaches)
        plural = "" if self.movements == 1 else "s"
        return (
            f"{self.movements} movement{plural} (peak hand speed {self.peak_speed:.2f} m/s): "
            f"{found or f'no reach (none changes the distance by {MIN_TRAVEL_M:.2f} m)'}"
        )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, end) of each run of True in ``mask`` (end exclusive)."""
    return list(zip(*runs(mask), strict=True))


def movements(speed: np.ndarray, rate: float) -> list[tuple[int, int]]:
    """Movements from rest to rest, (first, last) frame each (rule 1 of the module).

    Parameters
    ----------
    speed
        Hand speed, shape (F,), m/s.
    rate
        Frame rate, Hz.

    Returns
    -------
    list
        (first, last) frames, inclusive: the last frame of the rest before (0 at the
        recording's start) to the first frame of the rest after (F - 1 at its end).
    """
    speed = np.asarray(speed, dtype=float)
    if speed.ndim != 1 or not np.all(np.isfinite(speed)):
        raise InputError("speed", speed.shape, "a finite 1-D hand speed, m/s")
    peak, n = float(speed.max(initial=0.0)), speed.size
    if peak < MIN_PEAK_SPEED:
        return []
    rest = np.zeros(n, dtype=bool)
    for first, end in _runs(speed < REST_FRACTION * peak):
        if end - first >= MIN_REST_S * rate or first == 0 or end == n:
            rest[first:end] = True
    out = []
    for first, end in _runs(~rest):
        if speed[first:end].max() >= max(MIN_PEAK_FRACTION * peak, MIN_PEAK_SPEED):
            out.append((max(first - 1, 0), min(end, n - 1)))
    return out


def _phases(radial: np.ndarray, distance: np.ndarray, first: int, last: int) -> list[list[int]]:
    """[start, stop, sign] of the phases of the movement ``first..last`` (rule 2)."""
    window = radial[first : last + 1]
    active = np.abs(window) >= PHASE_FRACTION * np.abs(window).max(initial=0.0)
    stretches = []
    for a, end in _runs(active & (np.abs(window) > 0.0)):
        signs = np.sign(window[a:end])
        cuts = [a, *(np.flatnonzero(np.diff(signs)) + 1 + a), end]
        for u, w in zip(cuts[:-1], cuts[1:], strict=True):
            stretches.append([first + u, first + w - 1, int(np.sign(window[u]))])
    phases: list[list[int]] = []
    for s in stretches:
        if abs(distance[s[1]] - distance[s[0]]) < MIN_TRAVEL_M:
            continue
        if phases and phases[-1][2] == s[2]:
            phases[-1][1] = s[1]
        else:
            phases.append(s)
    return phases


def find_reaches(speed: np.ndarray, distance: np.ndarray, rate: float) -> Segmentation:
    """Every reach of a trial, outbound and return (the rules of the module docstring).

    Parameters
    ----------
    speed
        Hand speed, shape (F,), m/s.
    distance
        Distance of the hand from the reference, shape (F,), m: growing on an outbound
        reach (pass minus the distance to a target, whose distance shrinks).
    rate
        Frame rate, Hz.

    Returns
    -------
    Segmentation
        The reaches (indexed in time order) and the number of movements.
    """
    distance = np.asarray(distance, dtype=float)
    speed = np.asarray(speed, dtype=float)
    if distance.shape != speed.shape or not np.all(np.isfinite(distance)):
        raise InputError("distance", distance.shape, f"finite, shape {speed.shape} like speed")
    found = movements(speed, rate)
    if distance.size > 1:
        radial = np.gradient(lowpass(distance, rate, min(PHASE_CUTOFF_HZ, 0.45 * rate))) * rate
    else:
        radial = np.zeros_like(distance)
    reaches: list[Reach] = []
    n = speed.size
    for first, last in found:
        phases = _phases(radial, distance, first, last)
        if phases and first > 0:
            phases[0][0] = first
        if phases and last < n - 1:
            phases[-1][1] = last
        for start, stop, sign in phases:
            reaches.append(
                Reach(
                    int(start),
                    int(stop),
                    PHASES[0] if sign > 0 else PHASES[1],
                    len(reaches),
                    float(distance[stop] - distance[start]),
                    float(speed[start : stop + 1].max()),
                )
            )
    return Segmentation(tuple(reaches), len(found), float(speed.max(initial=0.0)))
