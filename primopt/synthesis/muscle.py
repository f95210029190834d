"""Guigon's muscle model: each joint driven by an antagonist pair of second-order filters.

Muscle j turns its non-negative neural command u_j into a force T_j through
``te * ta * T_j'' + (te + ta) * T_j' + T_j = u_j``; joint h receives the torque
``tau_h = G_h * (T_agonist - T_antagonist)``.
May use: numpy, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from primopt.errors import InputError


@dataclass(frozen=True)
class MuscleParams:
    """Time constants and per-joint gains of the muscle pairs.

    Parameters
    ----------
    te
        Excitation time constant, s (Guigon et al. 2007: 30 ms).
    ta
        Activation time constant, s (40 ms).
    gains
        Torque gain G_h of each joint's muscle pair, N*m per unit of muscle force, shape (n,).
        ``None`` (the default) asks for inertia-scaled gains, see :meth:`with_inertia_gains`.
    """

    te: float = 0.030
    ta: float = 0.040
    gains: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("te", "ta"):
            value = getattr(self, name)
            ok = isinstance(value, int | float) and np.isfinite(value) and 1e-4 <= value <= 1.0
            if not ok:
                raise InputError(name, value, "a time constant in [1e-4, 1] s")
        if self.gains is None:
            return
        try:
            gains = np.asarray(self.gains, dtype=float)
        except (TypeError, ValueError):
            gains = np.zeros(0)
        if gains.ndim != 1 or gains.size == 0 or not np.all(np.isfinite(gains) & (gains > 0)):
            raise InputError("gains", self.gains, "positive finite torque gains, one per joint")
        object.__setattr__(self, "gains", tuple(float(g) for g in gains))

    def with_inertia_gains(self, mass_matrix: np.ndarray) -> MuscleParams:
        """These parameters with gains scaled on the joint inertias: G_h = sqrt(M_hh * max_k M_kk).

        ``mass_matrix`` (n, n), kg*m^2, is taken at a reference posture. The rule is the
        geometric mean of equal strength at every joint (which lets the light wrist do most of
        the work: cheap, large wrist motions) and strength proportional to inertia (which makes
        distal joints so weak that they swing passively to their limits); both extremes were
        measured, see ``docs/model.md``. Gains already set are kept.
        """
        if self.gains is not None:
            return self
        diag = np.diag(np.asarray(mass_matrix, dtype=float))
        return replace(self, gains=tuple(float(g) for g in np.sqrt(diag * diag.max())))

    def torque_matrix(self) -> np.ndarray:
        """Matrix B, shape (n, 2n), with tau = B @ T for forces laid out agonist, antagonist."""
        if self.gains is None:
            raise InputError("gains", None, "resolved gains (call with_inertia_gains first)")
        b = np.zeros((len(self.gains), 2 * len(self.gains)))
        for h, g in enumerate(self.gains):
            b[h, 2 * h], b[h, 2 * h + 1] = g, -g
        return b

    def force_acceleration(self, u: object, force: object, force_rate: object) -> object:
        """Second derivative of the muscle forces, T'' = (u - T - (te + ta) T') / (te ta).

        Works on numpy arrays and CasADi expressions alike.
        """
        return (u - force - (self.te + self.ta) * force_rate) / (self.te * self.ta)
