"""The task grids of any arm, placed from its own workspace, and the reachability checks.

The paper scaled its human set-up (two vertical 4 x 4 target grids in front of the shoulder) to
HRP-2's arm. :func:`task_grid` does the same for any arm: it measures the arm
(:func:`primopt.workspace.measure_workspace`: shoulder point, reach radius, forward, up and lateral
axes) and places
the grids of :mod:`primopt.tasks.grids` scaled by the reach, then shrinks them (and moves them
nearer, farther or lower: :data:`SHRINK`, :data:`PLACEMENTS`) until every target is reachable
inside the joint limits with a margin (by inverse kinematics, before any optimal-control
solve). The bundled HRP-2 keeps the paper's grids unchanged.

The rules, in units of the reach radius R (HRP-2: R = 0.60 m, the numbers of its grids):

- shoulder: the origin of the first actuated joint; R: the largest shoulder-to-hand distance
  over 4000 postures drawn inside the limits (and q = 0);
- up: minus gravity in the base frame (URDF worlds have gravity along -z), or ``--up``;
  forward: the base frame's x axis made orthogonal to up, or ``--forward``; left = up x forward;
- side: -1 for an arm whose shoulder lies to the right of the base origin by more than 0.05 R,
  +1 to the left, else 0 (the grid is then centred in front of the shoulder);
- mounted arms (no movable joint above the base frame and the first joint turns about up: a
  Panda, a UR5 on a table) keep targets and the rest hand at least 0.15 R above the base plane;
- ``paper`` grid: planes at 0.50 R and 0.667 R forward of the shoulder, rows at 0.125, -0.083,
  -0.292, -0.50 R up, columns 0.208 R apart, from 0.417 R toward the arm's side to 0.208 R
  across (centred when side = 0); ``small``: the 2 x 2 grid at 0.583 R forward, rows -0.133 and
  -0.333 R, columns 0.25 R toward the side and 0.083 R across;
- the automatic rest posture: :func:`primopt.workspace.automatic_rest_posture`.
May use: numpy, :mod:`primopt.arm`, :mod:`primopt.workspace`, :mod:`primopt.ik`,
:mod:`primopt.tasks.grids`, :mod:`primopt.errors`.
"""

from __future__ import annotations

import numpy as np

from primopt.arm import BUNDLED, ArmModel
from primopt.errors import InputError, ModelError
from primopt.ik import reachable
from primopt.tasks.grids import GRID_NAMES, Grid, grid
from primopt.workspace import measure_workspace

#: Margin kept from every joint limit by the targets' inverse kinematics, rad.
TARGET_MARGIN = 0.1
#: Sizes of the grid (about its centre) tried, largest first, until every target is reachable.
SHRINK = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5)
#: Placements of the grid centre tried for each size: (factor of the rule's distance from the
#: shoulder, drop along up in units of R).
PLACEMENTS = (
    (1.0, 0.0),
    (0.9, 0.0),
    (1.1, 0.0),
    (1.0, 0.1),
    (1.0, 0.2),
    (0.9, 0.15),
    (1.2, 0.0),  # arms that reach only near full extension (Romeo's wrist)
    (1.3, 0.0),
    (1.2, 0.15),
    (1.4, 0.1),
)

#: (forward, up, toward the side) offsets from the shoulder of each grid, in units of R.
_LAYOUTS = {
    "paper": ((0.5, 2.0 / 3.0), (0.125, -1.0 / 12.0, -7.0 / 24.0, -0.5), (5, 2.5, 0.0, -2.5)),
    "small": ((7.0 / 12.0,), (-2.0 / 15.0, -1.0 / 3.0), (3.0, -1.0)),
}
#: Column spacing unit of the layouts above (columns are multiples of R / 12).
_COLUMN_UNIT = 1.0 / 12.0


def unreachable(
    arm: ArmModel,
    points: np.ndarray,
    margin: float = TARGET_MARGIN,
    *,
    first: bool = False,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> list[int]:
    """Indices of ``points`` (P, 3) m that no posture inside the limits (with ``margin``) reaches.

    Each point is tried by inverse kinematics from the rest posture, mid-range and a few
    deterministic random postures; tolerance 1 mm. ``first``: stop at the first one.
    ``bounds`` (lower (n,), upper (n,)) rad: the limits narrowed to that box (as
    :func:`primopt.ik.solve_ik`'s; a reach's joint range).
    """
    rng = np.random.default_rng(1)
    lo = np.where(np.isfinite(arm.lower), arm.lower, -np.pi) + margin
    hi = np.where(np.isfinite(arm.upper), arm.upper, np.pi) - margin
    if bounds is not None:  # the seeds inside the box too
        lo, hi = np.maximum(lo, bounds[0] + margin), np.minimum(hi, bounds[1] - margin)
    seeds = np.vstack([arm.rest_posture, 0.5 * (lo + hi), rng.uniform(lo, hi, (6, arm.n))])
    seeds = np.clip(seeds, lo, hi)
    bad = []
    for i, p in enumerate(np.asarray(points, dtype=float)):
        found = reachable(arm.model, arm.tip_id, p, seeds, margin, tol=1e-3, bounds=bounds)
        if not found.converged:
            bad.append(i)
            if first:
                break
    return bad


def task_grid(
    arm: ArmModel, name: str, *, forward: object | None = None, up: object | None = None
) -> Grid:
    """The ``paper`` or ``small`` grid placed for ``arm`` (see the module docstring).

    Raises
    ------
    ModelError
        When no shrink of the grid toward the shoulder puts every target within reach.
    """
    if name not in GRID_NAMES:
        raise InputError("grid", name, f"one of {', '.join(GRID_NAMES)}")
    if arm.spec.name in BUNDLED and forward is None and up is None and arm.spec.joints is None:
        return grid(name)  # the bundled model's own (the paper's, for HRP-2)
    geo = measure_workspace(arm, forward=forward, up=up)
    planes, rows, columns = _LAYOUTS[name]
    toward = np.array(columns) * _COLUMN_UNIT  # toward the arm's own side
    lefts = np.sort(toward - toward.mean() if geo.side == 0 else geo.side * toward)
    # plane by plane, row by row from the top, from the arm's right to its left in a row
    full = np.array([geo.point(f, u, s) for f in planes for u in rows for s in lefts])
    centre = full.mean(axis=0)
    for size in SHRINK:
        for distance, drop in PLACEMENTS:
            moved = geo.shoulder + distance * (centre - geo.shoulder) - drop * geo.reach * geo.up
            points = geo.lift(moved + size * (full - centre))
            if not unreachable(arm, points, first=True):
                return Grid(name=f"{name}:{arm.name}", points=points)
    points = geo.lift(full)
    last = unreachable(arm, points)
    shown = ", ".join(f"{i}: {np.round(points[i], 3).tolist()}" for i in last[:4])
    raise ModelError(
        f"arm {arm.name}: the {name} grid has targets out of reach inside the joint limits, also "
        f"shrunk to {SHRINK[-1]:.0%} or moved (full size: {shown}); give --targets FILE.json "
        f"or --forward/--up"
    )


def require_reachable(arm: ArmModel, points: object, what: str) -> None:
    """Refuse targets (P, 3) or (3,) m that no posture inside the joint limits reaches.

    Raises
    ------
    InputError
        Naming ``what``, the unreachable targets and the arm (by inverse kinematics; its
        time: ``docs/benchmarks.md``).
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    bad = unreachable(arm, points, margin=0.0)
    if not bad:
        return
    shown = "; ".join(f"{i}: {points[i].round(4).tolist()}" for i in bad[:4])
    more = f" (+{len(bad) - 4} more)" if len(bad) > 4 else ""
    raise InputError(
        what,
        points[0].tolist() if len(points) == 1 else shown + more,
        f"targets the arm {arm.name} reaches inside its joint limits (base frame "
        f"{arm.base_frame}, m)",
    )
