"""The reaching target sets: the paper's grids and your own targets file.

The paper's subjects reached 32 targets laid out on two parallel vertical 4 x 4 grids in front of
the shoulder, every target being reached from every other. A :class:`Grid` holds such a set of
points (:mod:`primopt.tasks.sequence` orders their movements; :mod:`primopt.tasks.placement`
places a grid for any arm).
May use: numpy, :mod:`primopt.arm`, :mod:`primopt.errors`, :mod:`primopt.jsonsafe`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from primopt.arm import BUNDLED
from primopt.errors import InputError
from primopt.jsonsafe import loads, read_bounded

#: Names accepted by :func:`grid`.
GRID_NAMES = ("paper", "small")
#: Most targets a targets file may hold (every target is reached from every other: P (P - 1)).
MAX_TARGETS = 200


#: Rest posture of the HRP-2 right arm, shape (6,), rad: the bundled model's entry
#: (:data:`primopt.arm.BUNDLED`); the palm is 0.10 m below the ``paper`` grid's bottom row and
#: reaching any ``paper`` grid point from it is a movement of 0.12 m to 0.52 m. Read-only.
REST_POSTURE = np.array(BUNDLED["hrp2"].rest_posture)
REST_POSTURE.setflags(write=False)


@dataclass(frozen=True)
class Grid:
    """A named set of hand targets.

    Parameters
    ----------
    name
        Name of the set.
    points
        Target positions in the base frame, shape (P, 3), m, P >= 2, pairwise distinct.
        Stored as a read-only copy.
    """

    name: str
    points: np.ndarray

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InputError("name", self.name, "a non-empty string")
        points = np.array(self.points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
            raise InputError("points", self.points, "an array of shape (P, 3) with P >= 2")
        if not np.all(np.isfinite(points)):
            raise InputError("points", self.points, "finite coordinates in m (no nan/inf)")
        distances = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
        if np.min(distances[np.triu_indices(len(points), 1)]) <= 0.0:
            raise InputError("points", self.points, "pairwise distinct points")
        points.setflags(write=False)
        object.__setattr__(self, "points", points)


def _planar_grid(xs: tuple[float, ...], ys: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """Return the points of vertical grids in the planes x = ``xs``, shape (len(xs)*Z*Y, 3), m.

    Point ``(k * Z + r) * Y + c`` is in plane ``xs[k]``, row ``r`` (at height ``zs[r]``) and
    column ``c`` (at ``ys[c]``).
    """
    return np.array([(x, y, z) for x in xs for z in zs for y in ys])


def grid(name: str) -> Grid:
    """Return a predefined task grid.

    Parameters
    ----------
    name
        ``"paper"``: the 32 targets of the paper scaled to HRP-2, two vertical 4 x 4 grids in the
        planes x = 0.30 m and x = 0.40 m, facing the robot, with y in {-0.25, -0.125, 0, 0.125} m
        and z in {0.075, -0.05, -0.175, -0.30} m (0.125 m spacing, the grid centre
        (0.35, -0.0625, -0.1125) m is in front of and slightly below the right shoulder).
        Movement amplitudes between points range from 0.10 m to 0.54 m and every point is at
        most 0.56 m from the shoulder. Every point is reachable inside the joint limits shrunk
        by 0.1 rad (by :func:`primopt.ik.reachable`; each point is in fact reachable with more
        than 0.5 rad to spare on every joint).
        ``"small"``: 4 targets for tests, a 2 x 2 grid in the plane x = 0.35 m with
        y in {-0.15, 0.05} m and z in {-0.08, -0.20} m (amplitudes 0.12 m, 0.20 m and 0.23 m).
        Points are numbered plane by plane (near plane first), row by row from the top, and from
        the robot's right to its left within a row.

    Returns
    -------
    Grid
        The grid.

    Raises
    ------
    InputError
        If ``name`` is not one of :data:`GRID_NAMES`.
    """
    if name == "paper":
        points = _planar_grid(
            (0.30, 0.40), np.linspace(-0.25, 0.125, 4), np.linspace(0.075, -0.30, 4)
        )
    elif name == "small":
        points = _planar_grid((0.35,), np.array([-0.15, 0.05]), np.array([-0.08, -0.20]))
    else:
        raise InputError("grid", name, f"one of {', '.join(GRID_NAMES)}")
    return Grid(name=name, points=points)


def read_targets(path: str | Path) -> Grid:
    """Your own targets, in the arm's base frame, m.

    A JSON list of [x, y, z] (or ``{"targets": [...]}``) or a CSV file of rows x,y,z (an
    optional header line).
    """
    path = Path(path)
    try:
        text = read_bounded(path).decode()  # a device or a pipe too: bounded
    except (OSError, ValueError) as exc:
        raise InputError("--targets", str(path), f"a readable JSON or CSV file ({exc})") from exc
    if path.suffix.lower() == ".json":
        try:
            data = loads(text)
        except ValueError as exc:
            raise InputError("--targets", str(path), f"valid JSON ({exc})") from exc
        rows = data.get("targets") if isinstance(data, dict) else data
    elif path.suffix.lower() == ".csv":
        lines = [line for line in text.splitlines() if line.strip()]
        if lines and not any(c.isdigit() for c in lines[0].split(",")[0]):
            lines = lines[1:]  # a header
        rows = [line.split(",") for line in lines]
    else:
        raise InputError("--targets", str(path), "a file ending in .json or .csv")
    if not isinstance(rows, list) or len(rows) > MAX_TARGETS:
        raise InputError("--targets", str(path), f"a list of 2 to {MAX_TARGETS} targets")
    try:
        points = np.array(rows, dtype=float)
    except (TypeError, ValueError) as error:
        raise InputError("--targets", str(path), "rows of 3 numbers x, y, z (m)") from error
    try:
        return Grid(name=path.stem, points=points)
    except InputError as exc:
        raise InputError("--targets", str(path), exc.expected) from exc
