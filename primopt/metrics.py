"""Human-likeness measures of one hand path.

Human reaching movements have quasi-straight hand paths and bell-shaped, nearly symmetric hand
speed profiles; the minimum-jerk path of :func:`min_jerk` is the classical model of both. These
functions measure how close a synthesised movement comes to them.
May use: numpy, scipy, :mod:`primopt.errors`, :mod:`primopt.movement`.
"""

from __future__ import annotations

import numpy as np

from primopt.errors import InputError
from primopt.movement import as_vector

#: Chords shorter than this are treated as zero-length, m.
MIN_CHORD_M = 1e-9
#: A speed peak counts when its prominence is at least this fraction of the peak speed.
PEAK_PROMINENCE = 0.1


def _path(name: str, value: object, min_samples: int = 2) -> np.ndarray:
    """Return ``value`` as a finite (J, 3) float array with J >= ``min_samples``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise InputError(name, value, "finite positions of shape (J, 3), m") from error
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < min_samples:
        raise InputError(name, value, f"an array of shape (J, 3) with J >= {min_samples}")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, value, "finite positions in m (no nan/inf)")
    return arr


def _chord(hand: np.ndarray) -> tuple[np.ndarray, float]:
    """The chord (3,) m of a checked hand path and its length m (InputError if too short)."""
    chord = hand[-1] - hand[0]
    length = float(np.linalg.norm(chord))
    if length < MIN_CHORD_M:
        raise InputError(
            "hand", hand, f"a path whose end is at least {MIN_CHORD_M} m from its start"
        )
    return chord, length


def straightness(hand: np.ndarray) -> float:
    """Return the largest deviation of a hand path from its chord, relative to the chord.

    Parameters
    ----------
    hand
        Hand positions, shape (J, 3), m, J >= 2.

    Returns
    -------
    float
        Largest distance of a sample from the straight line through the first and last samples,
        divided by the distance between them (dimensionless; 0 for a straight path, 1/2 for a
        half circle).

    Raises
    ------
    InputError
        If ``hand`` is not a finite (J, 3) array, or its first and last samples coincide (the
        ratio is then undefined).
    """
    hand = _path("hand", hand)
    chord, length = _chord(hand)
    axis = chord / length
    offsets = hand - hand[0]
    lateral = offsets - np.outer(offsets @ axis, axis)
    return float(np.max(np.linalg.norm(lateral, axis=1)) / length)


def peak_speed_time(hand: np.ndarray, t: np.ndarray, threshold: float = 0.03) -> float:
    """Return when the hand speed peaks, as a fraction of the movement.

    Parameters
    ----------
    hand, t
        Hand positions (J, 3) m and their sample times (J,) s, as :func:`hand_speed` takes them.
    threshold
        Fraction of the peak speed that marks the movement: onset and offset are the first and
        last samples whose speed is at least ``threshold`` times the peak, in (0, 1).

    Returns
    -------
    float
        ``(t_peak - t_onset) / (t_offset - t_onset)``, in [0, 1] (0.5 for a symmetric profile,
        such as the minimum-jerk one). Speeds are computed by :func:`numpy.gradient`; the peak is
        the first sample of largest speed.

    Raises
    ------
    InputError
        If the shapes do not match, ``t`` is not strictly increasing, ``threshold`` is out of
        range, or the hand does not move over at least two samples above the threshold.
    """
    if not (np.isfinite(threshold) and 0.0 < threshold < 1.0):
        raise InputError("threshold", threshold, "a fraction in (0, 1)")
    speed = hand_speed(hand, t)
    t = np.asarray(t, dtype=float)
    peak = int(np.argmax(speed))
    moving = np.flatnonzero(speed >= threshold * speed[peak])
    if speed[peak] <= 0.0 or moving.size < 2:
        raise InputError(
            "hand", hand, "a moving hand: speed above threshold at two samples or more"
        )
    onset, offset = t[moving[0]], t[moving[-1]]
    return float((t[peak] - onset) / (offset - onset))


def hand_speed(hand: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Return the hand speed at each sample.

    Parameters
    ----------
    hand
        Hand positions, shape (J, 3), m, J >= 3.
    t
        Sample times, shape (J,), s, strictly increasing.

    Returns
    -------
    numpy.ndarray
        Speeds, shape (J,), m/s, by :func:`numpy.gradient` (central differences inside, the
        one-sided difference over the first and last intervals at the ends).

    Raises
    ------
    InputError
        If the shapes do not match or ``t`` is not strictly increasing.
    """
    hand = _path("hand", hand, min_samples=3)
    t = as_vector("t", t, hand.shape[0])
    if np.any(np.diff(t) <= 0.0):
        raise InputError("t", t, "strictly increasing sample times in s")
    return np.linalg.norm(np.gradient(hand, t, axis=0), axis=1)


def end_speed_ratios(hand: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """Return the hand speed at the first and at the last sample over the peak speed.

    Parameters
    ----------
    hand, t
        Hand positions (J, 3) m and sample times (J,) s, as :func:`hand_speed`.

    Returns
    -------
    tuple of float
        ``(v_1 / v_max, v_J / v_max)`` of :func:`hand_speed` (dimensionless, in [0, 1]; 0 for
        a movement from rest to rest, up to the one-sided difference: 10 / (J - 1)^2 / 1.875 for
        the minimum-jerk profile).

    Raises
    ------
    InputError
        As :func:`hand_speed`, or if the hand does not move.
    """
    speed = hand_speed(hand, t)
    peak = float(np.max(speed))
    if peak <= 0.0:
        raise InputError("hand", hand, "a moving hand (a positive peak speed)")
    return float(speed[0] / peak), float(speed[-1] / peak)


def speed_peaks(hand: np.ndarray, t: np.ndarray, prominence: float = PEAK_PROMINENCE) -> int:
    """Return the number of peaks of the hand speed profile.

    Parameters
    ----------
    hand, t
        Hand positions (J, 3) m and sample times (J,) s, as :func:`hand_speed`.
    prominence
        A local maximum of :func:`hand_speed` counts when its prominence (how far it rises
        above the higher of the lowest speeds between it and a higher sample, or the end, on
        either side: :func:`scipy.signal.peak_prominences`) is at least ``prominence`` times
        the peak speed, in (0, 1). The profile is padded with a zero speed at each end, so a
        maximum at the first or last sample counts too.

    Returns
    -------
    int
        Number of peaks (1 for a bell-shaped profile; 0 for a hand that does not move).

    Raises
    ------
    InputError
        As :func:`hand_speed`, or if ``prominence`` is out of range.
    """
    from scipy.signal import find_peaks

    if not (np.isfinite(prominence) and 0.0 < prominence < 1.0):
        raise InputError("prominence", prominence, "a fraction in (0, 1)")
    speed = hand_speed(hand, t)
    peak = float(np.max(speed))
    if peak <= 0.0:
        return 0
    found, _ = find_peaks(np.concatenate([[0.0], speed, [0.0]]), prominence=prominence * peak)
    return int(found.size)


def path_ratio(hand: np.ndarray) -> float:
    """Return the length of a hand path over the straight line between its ends.

    ``hand`` positions (J, 3) m, J >= 2. Returns ``sum_j |h_{j+1} - h_j| / |h_J - h_1|``
    (dimensionless, >= 1; 1 for a straight path without reversals, pi / 2 for a half
    circle); InputError as :func:`straightness`.
    """
    hand = _path("hand", hand)
    _, length = _chord(hand)
    return float(np.sum(np.linalg.norm(np.diff(hand, axis=0), axis=1)) / length)


def joint_limit_margin(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Return the smallest distance of a joint trajectory to its limits.

    Parameters
    ----------
    q
        Joint angles, shape (J, n), rad.
    lower, upper
        Joint limits, shape (n,) each, rad (infinite for a continuous joint).

    Returns
    -------
    float
        ``min_{j,h} min(q_jh - lower_h, upper_h - q_jh)``, rad (negative beyond a limit,
        infinite when no joint has a limit).

    Raises
    ------
    InputError
        If the shapes do not match or a value of ``q`` is not finite.
    """
    try:
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as error:
        raise InputError("q", q, "finite joint angles of shape (J, n), rad") from error
    if q.ndim != 2 or q.shape[0] < 1 or not np.all(np.isfinite(q)):
        raise InputError("q", q, "finite joint angles of shape (J, n) with J >= 1, rad")
    lower = as_vector("lower", lower, q.shape[1], finite=False)
    upper = as_vector("upper", upper, q.shape[1], finite=False)
    return float(np.min(np.minimum(q - lower, upper - q)))


def joint_limit_contact(
    q: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float = 1e-3
) -> bool:
    """Return whether a joint trajectory touches its limits.

    Parameters
    ----------
    q
        Joint angles, shape (J, n), rad.
    lower, upper
        Joint limits, shape (n,) each, rad, ``lower < upper`` (infinite for a continuous joint).
    tol
        Distance to a limit that counts as contact, rad, >= 0.

    Returns
    -------
    bool
        True if any sample of any joint is within ``tol`` of (or beyond) one of its limits.

    Raises
    ------
    InputError
        If the shapes do not match, a value is not finite, ``lower >= upper`` for some joint, or
        ``tol`` is negative.
    """
    try:
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as error:
        raise InputError("q", q, "finite joint angles of shape (J, n), rad") from error
    if q.ndim != 2 or q.shape[0] < 1:
        raise InputError("q", q, "an array of shape (J, n) with J >= 1")
    if not np.all(np.isfinite(q)):
        raise InputError("q", q, "finite joint angles in rad (no nan/inf)")
    lower = as_vector("lower", lower, q.shape[1], finite=False)
    upper = as_vector("upper", upper, q.shape[1], finite=False)
    if np.any(np.isnan(lower)) or np.any(np.isnan(upper)) or np.any(lower >= upper):
        raise InputError("upper", upper, "limits above the lower ones for every joint")
    if not (np.isfinite(tol) and tol >= 0.0):
        raise InputError("tol", tol, "a finite angle >= 0 rad")
    return bool(np.any((q <= lower + tol) | (q >= upper - tol)))


def min_jerk_profile(tau: np.ndarray, derivative: int = 0) -> np.ndarray:
    """The minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 or its derivative.

    ``tau`` normalised times in [0, 1] (no check: the callers own their grids); ``derivative``
    0, 1 or 2 (d/dtau, per unit normalised time). The one source of the polynomial.
    """
    tau = np.asarray(tau, dtype=float)
    # expanded forms, term by term as reach and synthesis always computed them: the flat
    # valleys of reach queries make their iterates sensitive to the last bit
    if derivative == 0:
        return 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    if derivative == 1:
        return 30 * tau**2 - 60 * tau**3 + 30 * tau**4
    if derivative == 2:
        return 60 * tau - 180 * tau**2 + 120 * tau**3
    raise InputError("derivative", derivative, "0, 1 or 2")


def min_jerk(h1: np.ndarray, hf: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Return the minimum-jerk hand path between two points.

    ``h(tau) = h1 + (hf - h1) (10 tau^3 - 15 tau^4 + 6 tau^5)``: a straight path with zero
    velocity and acceleration at both ends and a symmetric bell-shaped speed profile. (The
    reference paper prints it as ``H1 + (H1 - Hf)(15 tau^4 - 6 tau^5 - 10 tau^3)``, the same
    polynomial.)

    Parameters
    ----------
    h1, hf
        Start and end positions, shape (3,) each, m.
    tau
        Normalised times t / T, shape (J,), in [0, 1].

    Returns
    -------
    numpy.ndarray
        Positions, shape (J, 3), m.

    Raises
    ------
    InputError
        If a point is not 3 finite numbers or ``tau`` is not a finite 1-D array in [0, 1].
    """
    h1 = as_vector("h1", h1, 3)
    hf = as_vector("hf", hf, 3)
    tau_arr = np.asarray(tau, dtype=float)
    if tau_arr.ndim != 1:
        raise InputError("tau", tau, "a 1-D array of normalised times")
    tau_arr = as_vector("tau", tau_arr, tau_arr.size)
    if np.any(tau_arr < 0.0) or np.any(tau_arr > 1.0):
        raise InputError("tau", tau, "normalised times in [0, 1]")
    return h1 + np.outer(min_jerk_profile(tau_arr), hf - h1)
