"""A reaching task and the movement that solves it: the records every module exchanges.

May use: numpy, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.errors import InputError

#: Solver statuses that count as converged.
CONVERGED_STATUSES = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})
#: Movement durations primopt accepts, s.
DURATION_RANGE_S = (0.05, 60.0)


def check_duration(name: str, value: object) -> float:
    """Return ``value`` as a duration in :data:`DURATION_RANGE_S` (s) or raise InputError."""
    lo, hi = DURATION_RANGE_S
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if not (ok and np.isfinite(value) and lo <= value <= hi):
        raise InputError(name, value, f"a number of seconds in [{lo:g}, {hi:g}]")
    return float(value)


def as_vector(name: str, value: object, size: int, *, finite: bool = True) -> np.ndarray:
    """Return ``value`` as a float vector of length ``size`` or raise :class:`InputError`.

    With ``finite`` (the default) nan and inf are refused too.
    """
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as error:
        raise InputError(name, value, f"{size} finite numbers") from error
    if arr.size != size:
        raise InputError(name, value, f"{size} finite numbers, got {arr.size}")
    if finite and not np.all(np.isfinite(arr)):
        raise InputError(name, value, f"{size} finite numbers (no nan/inf)")
    return arr


def as_index_vector(name: str, value: object, *, allow_empty: bool = False) -> np.ndarray:
    """Return ``value`` as a read-only int64 vector or raise :class:`InputError`."""
    arr = np.asarray(value)
    empty_ok = allow_empty and arr.ndim == 1 and arr.size == 0
    if arr.ndim != 1 or (not empty_ok and (arr.size == 0 or arr.dtype.kind not in "iu")):
        expected = "a 1-d array of integers" if allow_empty else "a non-empty 1-D integer array"
        raise InputError(name, value, expected)
    arr = arr.astype(np.int64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Task:
    """One reaching task.

    Parameters
    ----------
    q0
        Start posture, shape (n,), rad. The arm starts at rest there.
    target
        Hand target in the base frame, shape (3,), m.
    duration
        Movement duration T, s.
    start_index, target_index
        Grid indices of the start and target points (-1: the rest posture / no grid point).
    """

    q0: np.ndarray
    target: np.ndarray
    duration: float = 1.0
    start_index: int = -1
    target_index: int = -1

    def __post_init__(self) -> None:
        q0 = np.asarray(self.q0, dtype=float).reshape(-1)
        object.__setattr__(self, "q0", as_vector("q0", q0, q0.size))
        object.__setattr__(self, "target", as_vector("target", self.target, 3))
        object.__setattr__(self, "duration", check_duration("duration", self.duration))


@dataclass
class Movement:
    """An optimal (or failed) movement sampled at J instants spanning [0, T].

    Attributes
    ----------
    task
        The task it solves.
    t
        Sample times, shape (J,), s.
    q, qd
        Joint angles and velocities, shape (J, n), rad and rad/s.
    u
        Neural commands of the 2n muscles (agonist of joint h at column 2h, antagonist at
        2h + 1), shape (J, 2n), non-negative, N*m-equivalent units of force.
    force
        Muscle forces (filtered commands), shape (J, 2n), same units as ``u``.
    hand
        Hand (tip frame) positions, shape (J, 3), m.
    status
        Solver return status (Ipopt's ``return_status``).
    iterations
        Solver iterations.
    cost
        Integral of the sum of squared commands over [0, T].
    solve_s
        Wall-clock seconds spent in the solver.
    final_error_m
        Distance from the hand at T to the target, m.
    balance
        For a standing robot's movement, its balance check
        (:meth:`primopt.balance.check.BalanceReport.to_dict`: ``com_margin_m``,
        ``zmp_margin_m``, ``balance_margin_m``); None otherwise.
    clearance
        For a movement among obstacles, its clearance check
        (:meth:`primopt.reach.clearance.PathCheck.report`: ``clearance_m``,
        ``min_clearance_m``, ``min_self_clearance_m`` and where); None otherwise.
    """

    task: Task
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    force: np.ndarray
    hand: np.ndarray
    status: str
    iterations: int
    cost: float
    solve_s: float
    final_error_m: float
    balance: dict[str, float] | None = None
    clearance: dict[str, object] | None = None

    @property
    def converged(self) -> bool:
        """Whether the solver reported success."""
        return self.status in CONVERGED_STATUSES
