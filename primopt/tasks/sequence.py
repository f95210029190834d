"""The order in which a target set's movements are solved: every target from every other.

:func:`make_plan` turns a :class:`~primopt.tasks.grids.Grid` into a :class:`primopt.plan.Plan`:
the list of movements with, for each, the movement whose final posture is its start posture
(start postures are not known in advance: they are the end postures of optimal movements).
May use: numpy, :mod:`primopt.tasks.grids`, :mod:`primopt.errors`, :mod:`primopt.movement`,
:mod:`primopt.plan`.
"""

from __future__ import annotations

import numpy as np

from primopt.errors import InputError
from primopt.movement import as_vector, check_duration
from primopt.plan import Plan
from primopt.tasks.grids import Grid

#: Sequences accepted by :func:`make_plan`.
SEQUENCES = ("chain", "pairs")


def _eulerian_circuit(points: np.ndarray) -> list[int]:
    """Return an Eulerian circuit of the complete directed graph on the points (Hierholzer).

    The circuit starts and ends at point 0 and uses every ordered pair (i, j), i != j, once.
    When it extends a walk, it takes the unused edge whose length differs most from the length
    of the edge that led to the current point (ties: smallest index), so that long and short
    movements alternate.

    Parameters
    ----------
    points
        Shape (P, 3), m.

    Returns
    -------
    list of int
        The P * (P - 1) + 1 visited point indices.
    """
    n_points = len(points)
    lengths = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    unused = [[j for j in range(n_points) if j != i] for i in range(n_points)]
    stack = [0]
    circuit: list[int] = []
    while stack:
        here = stack[-1]
        if unused[here]:
            previous = lengths[stack[-2], here] if len(stack) > 1 else 0.0
            contrast = [abs(lengths[here, j] - previous) for j in unused[here]]
            stack.append(unused[here].pop(int(np.argmax(contrast))))
        else:
            circuit.append(stack.pop())
    return circuit[::-1]


def make_plan(grid: Grid, sequence: str, rest_posture: np.ndarray, duration: float = 1.0) -> Plan:
    """Return the movements reaching every grid point from every other.

    Parameters
    ----------
    grid
        The targets, P points.
    sequence
        ``"chain"`` (as in the paper): movement 0 goes from the rest posture to point 0, then
        an Eulerian circuit goes through every ordered pair (i, j), i != j, each movement starting
        where the previous one ended (``depends_on[i] = i - 1``): 1 + P(P - 1) movements, solved
        one after the other. ``"pairs"`` (parallel): movements 0 to P - 1 go from the rest posture
        to point p (``depends_on = -1``), then every ordered pair (i, j), i != j, in lexicographic
        order, starts at the final posture of movement i (``depends_on = i``): P + P(P - 1)
        movements, all independent once the first P are solved.
    rest_posture
        Start posture of the movements from rest, shape (n,), rad (e.g. :data:`REST_POSTURE`).
    duration
        Duration of every movement, s.

    Returns
    -------
    Plan
        The plan, in solvable order (:meth:`Plan.check_order`); deterministic.

    Raises
    ------
    InputError
        If ``sequence`` is unknown, or ``rest_posture`` or ``duration`` are invalid.
    """
    if not isinstance(grid, Grid):
        raise InputError("grid", grid, "a Grid")
    if sequence == "chain":
        visits = _eulerian_circuit(grid.points)
        start = [-1, *visits[:-1]]
        target = visits
        depends = list(range(-1, len(visits) - 1))
    elif sequence == "pairs":
        n_points = len(grid.points)
        pairs = [(i, j) for i in range(n_points) for j in range(n_points) if j != i]
        start = [-1] * n_points + [i for i, _ in pairs]
        target = list(range(n_points)) + [j for _, j in pairs]
        depends = [-1] * n_points + [i for i, _ in pairs]
    else:
        raise InputError("sequence", sequence, f"one of {', '.join(SEQUENCES)}")
    rest = np.asarray(rest_posture, dtype=float).reshape(-1)
    return Plan(
        sequence=sequence,
        start_index=np.array(start),
        target_index=np.array(target),
        depends_on=np.array(depends),
        duration=check_duration("duration", duration),
        grid_points=grid.points,
        rest_posture=as_vector("rest_posture", rest, rest.size),
    ).check_order()
