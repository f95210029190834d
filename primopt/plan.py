"""The plan of a database: which movements, between which points, in which order.

A :class:`Plan` is one set of facts in two places: :func:`primopt.tasks.sequence.make_plan`
builds it from a grid, :mod:`primopt.synthesis.build` solves it, :mod:`primopt.database` stores
it (group ``plan`` of ``docs/hdf5_layout.md``, one dataset per array field, ``sequence`` as an
attribute) and reads it back, and the motion-capture import records one
(``sequence="recorded"``).
May use: numpy, :mod:`primopt.movement`, :mod:`primopt.errors` (no model, no HDF5).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from primopt.errors import InputError
from primopt.movement import Task, as_index_vector, as_vector

#: How the movements of a plan may follow each other.
SEQUENCES = ("chain", "pairs", "recorded")


def _float_array(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``value`` as a read-only finite float64 array of ``shape`` (None: any size)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise InputError(name, value, f"finite numbers of shape {shape}") from error
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
    ):
        raise InputError(name, arr.shape, f"shape {shape} (None: any size)")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, value, "finite numbers (no nan/inf)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Plan:
    """What a build intends to do: M movements between points of a P-point grid.

    Every array is stored as a read-only copy.

    Parameters
    ----------
    sequence
        How the movements follow each other: ``"chain"``, ``"pairs"`` (see
        :func:`primopt.tasks.grids.make_plan`) or ``"recorded"`` (measured movements).
    start_index, target_index
        Grid indices of each movement's start and target points, shape (M,), int
        (-1: the rest posture / no grid point).
    depends_on
        Index of the movement whose final posture is movement i's start, shape (M,), int
        (-1: movement i starts at ``rest_posture``).
    duration
        Movement durations, shape (M,), s; a single number is every movement's duration.
    grid_points
        Grid point positions in the base frame, shape (P, 3), m.
    rest_posture
        Rest posture, shape (n,), rad.
    """

    sequence: str
    start_index: np.ndarray
    target_index: np.ndarray
    depends_on: np.ndarray
    duration: np.ndarray
    grid_points: np.ndarray
    rest_posture: np.ndarray

    def __post_init__(self) -> None:
        if self.sequence not in SEQUENCES:
            raise InputError("plan.sequence", self.sequence, f"one of {', '.join(SEQUENCES)}")
        for name in ("start_index", "target_index", "depends_on"):
            object.__setattr__(
                self, name, as_index_vector(f"plan.{name}", getattr(self, name), allow_empty=True)
            )
        size = self.start_index.size
        if np.ndim(self.duration) == 0:
            object.__setattr__(self, "duration", np.broadcast_to(self.duration, (size,)))
        shapes = {"duration": (size,), "grid_points": (None, 3), "rest_posture": (None,)}
        for name, shape in shapes.items():
            object.__setattr__(self, name, _float_array(f"plan.{name}", getattr(self, name), shape))
        points = self.grid_points.shape[0]
        for name, high in (("start_index", points), ("target_index", points), ("depends_on", size)):
            arr = getattr(self, name)
            if arr.shape != (size,) or np.any((arr < -1) | (arr >= high)):
                raise InputError(f"plan.{name}", arr, f"{size} integers in [-1, {high})")
        if np.any(self.depends_on == np.arange(size)):
            raise InputError("plan.depends_on", self.depends_on, "no movement depending on itself")
        if np.any(self.duration <= 0.0):
            raise InputError("plan.duration", self.duration, "positive durations in s")
        if self.rest_posture.size == 0:
            raise InputError("plan.rest_posture", self.rest_posture, "at least one joint angle")

    def __len__(self) -> int:
        return int(self.start_index.size)

    def check_order(self) -> Plan:
        """Return the plan if it can be solved movement by movement, else raise InputError.

        Solvable: every movement has a grid target other than its start, depends on an
        earlier movement (or on rest) and starts at the target of the movement it depends on
        (-1, the rest posture, when it depends on none). :func:`primopt.tasks.grids.make_plan`
        builds such plans; a recorded plan need not be one.
        """
        start, target, depends = self.start_index, self.target_index, self.depends_on
        if np.any(target < 0) or np.any(start == target):
            raise InputError(
                "plan.target_index", target, "grid indices, each unlike its start_index"
            )
        if np.any(depends >= np.arange(depends.size)):
            raise InputError("plan.depends_on", depends, "-1 or the index of an earlier movement")
        expected_start = np.where(depends < 0, -1, target[np.maximum(depends, 0)])
        if np.any(start != expected_start):
            raise InputError(
                "plan.start_index",
                start,
                "-1 where depends_on is -1, else the target of the movement depended on",
            )
        return self

    def task(self, i: int, q0: np.ndarray) -> Task:
        """Return the task of movement ``i``.

        Parameters
        ----------
        i
            Movement index, in [0, M).
        q0
            Its start posture, shape (n,), rad: :attr:`rest_posture` if ``depends_on[i]`` is -1,
            else the final posture of movement ``depends_on[i]``.

        Returns
        -------
        Task
            Target at grid point ``target_index[i]``, with duration ``duration[i]`` and the
            start and target indices.

        Raises
        ------
        InputError
            If ``i`` is out of range, movement ``i`` has no grid target, or ``q0`` is not a
            finite vector of length n.
        """
        n_movements = len(self)
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 0 <= i < n_movements:
            raise InputError("i", i, f"a movement index in [0, {n_movements})")
        if self.target_index[i] < 0:
            raise InputError("i", i, "a movement with a grid target (target_index >= 0)")
        q0 = as_vector("q0", q0, self.rest_posture.size)
        return Task(
            q0=q0,
            target=self.grid_points[self.target_index[i]],
            duration=float(self.duration[i]),
            start_index=int(self.start_index[i]),
            target_index=int(self.target_index[i]),
        )


#: The array fields of a :class:`Plan`, in order: one HDF5 dataset each.
PLAN_ARRAYS = tuple(f.name for f in fields(Plan) if f.name != "sequence")
