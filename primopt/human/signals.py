"""Signal processing of recorded motion: gap filling, zero-lag low-pass, frames, resampling.

Plain numpy functions on sampled paths; a recording that cannot be cleaned raises
:class:`primopt.errors.TrialRejected` with the reason.
May use: numpy, scipy.signal, scipy.interpolate, :mod:`primopt.errors`.
"""

from __future__ import annotations

import numpy as np

from primopt.errors import InputError, TrialRejected

#: Longest marker gap (frames) that is interpolated; a longer one rejects the trial.
MAX_GAP_FRAMES = 5
#: Low-pass cut-off of the marker paths (the angle files' 10 Hz), Hz.
CUTOFF_HZ = 10.0
#: Low-pass cut-off of the fingertip speed used for the alignment: the angle files' Finger
#: Velocity is smoother than a 10 Hz speed; 2 Hz matches it best (docs/mocap.md), Hz.
ALIGN_CUTOFF_HZ = 2.0


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First frame and end (exclusive) of each run of True in ``mask`` (F,) bool."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _refuse_long_gaps(missing: np.ndarray, max_gap: int, limit: str) -> None:
    """Raise TrialRejected naming the longest run of ``missing`` (F,) if over ``max_gap`` frames.

    ``limit`` says in the reason what the filler allows.
    """
    starts, stops = runs(missing)
    if starts.size and (stops - starts).max() > max_gap:
        k = int(np.argmax(stops - starts))
        length = stops[k] - starts[k]
        raise TrialRejected(f"gap of {length} frames from frame {starts[k]} ({limit})")


def fill_gaps(path: np.ndarray, max_gap: int = MAX_GAP_FRAMES) -> np.ndarray:
    """Linearly interpolate the gaps (nan runs) of a marker path up to ``max_gap`` frames.

    Parameters
    ----------
    path
        Positions, shape (F, 3), nan where missing.
    max_gap
        Longest gap that is filled, frames.

    Returns
    -------
    numpy.ndarray
        The filled path, shape (F, 3); gaps at the ends take the nearest sample.

    Raises
    ------
    TrialRejected
        If a gap is longer than ``max_gap`` or no sample is present (the reason says where).
    """
    missing = np.isnan(path).any(axis=1)
    if missing.all():
        raise TrialRejected("marker missing in every frame")
    _refuse_long_gaps(missing, max_gap, f"at most {max_gap} are interpolated")
    frames, present = np.arange(path.shape[0]), ~missing
    return np.column_stack([np.interp(frames, frames[present], path[present, d]) for d in range(3)])


def fill_gaps_spline(path: np.ndarray, max_gap: int) -> tuple[np.ndarray, np.ndarray]:
    """Fill the gaps (nan runs) of a marker path by a cubic spline, up to ``max_gap`` frames.

    Each coordinate is interpolated by ``scipy.interpolate.CubicSpline`` (not-a-knot ends)
    through every present frame; a gap at the start or the end of the recording takes the
    nearest present sample (a spline does not extrapolate safely).

    Parameters
    ----------
    path
        Positions, shape (F, 3), nan where missing.
    max_gap
        Longest gap that is filled, frames.

    Returns
    -------
    tuple
        (the filled path (F, 3), the mask of the filled frames (F,) bool).

    Raises
    ------
    TrialRejected
        If a gap is longer than ``max_gap``, or fewer than 4 samples are present.
    """
    from scipy.interpolate import CubicSpline

    missing = np.isnan(path).any(axis=1)
    if (~missing).sum() < 4:
        raise TrialRejected(f"marker present in {(~missing).sum()} frames (at least 4)")
    _refuse_long_gaps(missing, max_gap, f"at most {max_gap} are filled: --max-gap")
    if not missing.any():
        return path.copy(), missing
    frames, present = np.arange(path.shape[0]), ~missing
    filled = path.copy()
    inside = missing & (frames > frames[present][0]) & (frames < frames[present][-1])
    filled[inside] = CubicSpline(frames[present], path[present], axis=0)(frames[inside])
    for d in range(3):  # the ends: the nearest sample
        outside = missing & ~inside
        filled[outside, d] = np.interp(frames[outside], frames[present], path[present, d])
    return filled, missing


def lowpass(x: np.ndarray, rate: float, cutoff: float = CUTOFF_HZ) -> np.ndarray:
    """Zero-lag 4th-order Butterworth low-pass: a 2nd-order one run forward and backward.

    ``scipy.signal.filtfilt`` of ``scipy.signal.butter(2, cutoff, fs=rate)``.

    Parameters
    ----------
    x
        Signal, shape (F, ...), sampled at ``rate`` Hz along axis 0.
    rate, cutoff
        Sampling rate and cut-off frequency, Hz (0 < cutoff < rate / 2).

    Returns
    -------
    numpy.ndarray
        Filtered signal, shape of ``x``; the ends are padded by odd reflection of 9 frames
        (``filtfilt``'s default for a 2nd-order filter; F - 1 frames for a shorter signal).
    """
    from scipy.signal import butter, filtfilt

    if not 0.0 < cutoff < rate / 2.0:
        raise InputError("cutoff", cutoff, f"a frequency in (0, {rate / 2}) Hz")
    b, a = butter(2, cutoff, fs=rate)
    return filtfilt(b, a, x, axis=0, padlen=min(9, x.shape[0] - 1))


def resample(path: np.ndarray, samples: int) -> np.ndarray:
    """A path (n, d) interpolated linearly to ``samples`` instants, shape (samples, d).

    The instants are evenly spaced from the path's first frame to its last.
    """
    n = path.shape[0]
    frames, at = np.arange(n), np.linspace(0.0, n - 1.0, samples)
    return np.column_stack([np.interp(at, frames, col) for col in path.T])


def cluster_motion(reference: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid motion (Kabsch, per frame) of a marker cluster from its reference.

    Parameters
    ----------
    reference
        The cluster's markers in the reference (static) pose, shape (M, 3), m, M >= 3.
    points
        The same markers over a trial, shape (F, M, 3), m.

    Returns
    -------
    tuple
        (rotation (F, 3, 3), centre (F, 3)): ``points[f] ~ rotation[f] @ (reference -
        reference.mean(0)) + centre[f]``.
    """
    if reference.ndim != 2 or reference.shape[0] < 3 or points.shape[1:] != reference.shape:
        raise InputError(
            "reference/points", (reference.shape, points.shape), "(M>=3, 3), (F, M, 3)"
        )
    a = reference - reference.mean(axis=0)
    centre = points.mean(axis=1)
    h = a.T @ (points - centre[:, None, :])  # (F, 3, 3)
    u, _, vt = np.linalg.svd(h)
    v, ut = np.swapaxes(vt, 1, 2), np.swapaxes(u, 1, 2)
    d = np.ones((points.shape[0], 3))
    d[:, 2] = np.sign(np.linalg.det(v @ ut))
    return (v * d[:, None, :]) @ ut, centre


def arm_frame(right_shoulder: np.ndarray, left_shoulder: np.ndarray) -> np.ndarray:
    """Rotation from the lab to the arm frame, from the two shoulder-marker centres.

    y (left) is the horizontal part of the mean right-to-left shoulder vector, z is the lab
    vertical (Vicon z, up) and x = y x z (forward).

    Parameters
    ----------
    right_shoulder, left_shoulder
        Shoulder-marker centres over the movement, shape (F, 3), m, lab frame.

    Returns
    -------
    numpy.ndarray
        Shape (3, 3); its rows are the arm frame's x, y, z axes in lab coordinates.
    """
    y = np.mean(left_shoulder - right_shoulder, axis=0)
    y[2] = 0.0
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, 1.0])
    return np.stack([np.cross(y, z), y, z])


def align_speed(speed: np.ndarray, finger_velocity: np.ndarray) -> tuple[int, float, float]:
    """Frame offset at which a marker speed profile best matches an angle file's.

    Every offset k is tried; the angle file's ``Finger Velocity`` v (n rows) is compared with
    ``c * speed[k:k+n]`` for the least-squares scale c.

    Returns
    -------
    tuple
        (k, c, relative residual ``|v - c s| / |v|``).
    """
    n = finger_velocity.size
    if speed.size < n:
        raise TrialRejected(f"marker trial ({speed.size} frames) shorter than its angles ({n})")
    windows = np.lib.stride_tricks.sliding_window_view(speed, n)
    scale = windows @ finger_velocity / np.maximum(np.einsum("kn,kn->k", windows, windows), 1e-30)
    residual = np.linalg.norm(finger_velocity - scale[:, None] * windows, axis=1)
    k = int(np.argmin(residual))
    return k, float(scale[k]), float(residual[k] / np.linalg.norm(finger_velocity))
