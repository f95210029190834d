"""Movements from rest to rest: the smallest smooth change that stops a joint path at its ends.

A recorded joint path does not start or end at rest: the angle files are cut where the
*fingertip* slows down, and the angles still move there (their hand by forward kinematics
is faster at the cut than the measured fingertip, ``docs/mocap.md``, "Rest to rest").
Primitives fitted to such paths, and every weighted sum of them, inherit that motion.

:func:`rest_to_rest` removes it from displacement paths d (M, n, J) rad sampled on uniform
normalised time tau_j = j / (J - 1). On each joint it adds a correction that

- keeps d_1 = 0 and the end displacement d_J (the start and end postures are unchanged),
- makes the first and the last step zero, d_2 = d_1 and d_J = d_{J-1} (the velocities of
  :func:`numpy.gradient` at the ends, and so every end speed derived from them, are zero),
- lives on the first and the last :data:`REST_WINDOW` of the movement: there it is
  ``c w h(tau / w)`` (and mirrored at the end) with ``h(x) = x (1 - x)^3``, which has
  ``h'(0) = 1`` and vanishes with its first two derivatives at x = 1, so the path stays twice
  differentiable where the correction ends; c is chosen so that the step is exactly zero.

The correction is linear in d, so a set of paths from rest to rest spans only such paths:
their PCA primitives and mean, and any weighted sum of them, start and end at rest too.

May use: numpy, :mod:`primopt.errors`.
"""

from __future__ import annotations

import numpy as np

from primopt.errors import InputError

#: Fraction of the movement at each end over which the correction acts (at most 0.5, so the
#: two never overlap; 0.5: each spans half the movement, the gentlest acceleration from rest).
REST_WINDOW = 0.5


def _ramp(samples: int, window: float) -> np.ndarray:
    """The start correction's shape ``w h(tau / w)`` at the J samples (0 beyond the window)."""
    tau = np.linspace(0.0, 1.0, samples)
    x = np.minimum(tau / window, 1.0)
    return window * x * (1.0 - x) ** 3


def rest_to_rest(d: np.ndarray, window: float = REST_WINDOW) -> np.ndarray:
    """Displacement paths ``d`` (M, n, J) rad changed to start and end at rest (module rules).

    Parameters
    ----------
    d
        Displacements from the start posture, shape (M, n, J), rad; ``d[:, :, 0]`` is 0.
    window
        Fraction of the movement at each end the correction acts on, in (0, 0.5].

    Returns
    -------
    numpy.ndarray
        The changed paths, shape (M, n, J), rad: same first and last samples, zero first and
        last steps.

    Raises
    ------
    InputError
        If ``d`` is not finite (M, n, J) with J >= 4, or ``window`` is out of range or holds
        fewer than two steps.
    """
    d = np.asarray(d, dtype=float)
    if d.ndim != 3 or d.shape[2] < 4 or not np.all(np.isfinite(d)):
        raise InputError("displacements", d.shape, "finite paths of shape (M, n, J), J >= 4")
    j = d.shape[2]
    if not (np.isfinite(window) and 2.0 / (j - 1) <= window <= 0.5):
        raise InputError("window", window, f"a fraction in [{2.0 / (j - 1):.3g}, 0.5]")
    start = _ramp(j, window)
    end = -start[::-1]  # the mirror image: zero at the last sample, unit slope there
    first = (d[:, :, 1] - d[:, :, 0]) / (start[1] - start[0])
    last = (d[:, :, -1] - d[:, :, -2]) / (end[-1] - end[-2])
    return d - first[:, :, None] * start - last[:, :, None] * end
