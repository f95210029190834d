"""Readers of recorded motion: Vicon Nexus marker and joint-angle CSV exports, C3D files.

Each reader returns the measured samples as they are (markers in m in the lab frame, angles in
degrees), with nan for a missing sample; cleaning and mapping are :mod:`primopt.human.signals`
and :mod:`primopt.human.trials`. Formats: ``docs/mocap.md``.
May use: csv, numpy, ezc3d (inside the C3D functions), :mod:`primopt.errors`.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from primopt.errors import DatabaseError, InputError


@dataclass(frozen=True, eq=False)
class MarkerTrial:
    """Marker trajectories of one trial.

    Parameters
    ----------
    rate
        Frame rate, Hz.
    markers
        Marker names without the subject prefix (``RSHO1``, ...), M of them.
    positions
        Positions, shape (F, M, 3), m, in the lab frame; nan where a marker is missing.
    """

    rate: float
    markers: tuple[str, ...]
    positions: np.ndarray

    def __post_init__(self) -> None:
        positions = np.asarray(self.positions, dtype=float)
        if not (math.isfinite(self.rate) and self.rate > 0.0):
            raise InputError("rate", self.rate, "a positive frame rate in Hz")
        if positions.ndim != 3 or positions.shape[1:] != (len(self.markers), 3):
            raise InputError("positions", positions.shape, f"(F, {len(self.markers)}, 3)")
        object.__setattr__(self, "markers", tuple(self.markers))
        object.__setattr__(self, "positions", positions)

    def marker(self, name: str) -> np.ndarray:
        """Path of marker ``name``, shape (F, 3), m (nan where missing)."""
        if name not in self.markers:
            raise InputError("marker", name, f"one of {', '.join(self.markers)}")
        return self.positions[:, self.markers.index(name)]


@dataclass(frozen=True, eq=False)
class AngleTrial:
    """Processed joint angles of one trial.

    Parameters
    ----------
    columns
        Column names, C of them.
    values
        One row per frame, shape (F, C), degrees (``Finger Velocity``: see docs/mocap.md).
    """

    columns: tuple[str, ...]
    values: np.ndarray

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=float)
        if values.ndim != 2 or values.shape[1] != len(self.columns):
            raise InputError("values", values.shape, f"(F, {len(self.columns)})")
        object.__setattr__(self, "columns", tuple(self.columns))
        object.__setattr__(self, "values", values)

    def column(self, name: str) -> np.ndarray:
        """Column ``name``, shape (F,)."""
        if name not in self.columns:
            raise InputError("column", name, f"one of {', '.join(self.columns)}")
        return self.values[:, self.columns.index(name)]


#: Largest magnitude of a number in a recording (mm or degrees); beyond it a cell is corrupt.
MAX_CELL = 1e7


def _cells(row: list[str], count: int) -> list[float]:
    """``count`` numbers of a CSV row, nan for empty or absent cells.

    Raises ValueError for a cell that is not a number, or is nan, inf or beyond
    :data:`MAX_CELL` written out (only an empty cell is a gap).
    """
    cells = [c.strip() for c in row[:count]] + [""] * max(0, count - len(row))
    values = [float(c) if c else math.nan for c in cells]
    for c, v in zip(cells, values, strict=True):
        if c and not (math.isfinite(v) and abs(v) <= MAX_CELL):
            raise ValueError(f"cell {c!r} is not a finite number within +-{MAX_CELL:g}")
    return values


def read_marker_csv(path: str | Path) -> MarkerTrial:
    """Read a Vicon Nexus 'Trajectories' CSV export (mm) into a :class:`MarkerTrial` (m).

    Raises
    ------
    DatabaseError
        If the file is missing or not such an export.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
        if rows[0][0].strip() != "Trajectories" or rows[3][:2] != ["Frame", "Sub Frame"]:
            raise ValueError("no 'Trajectories' header")
        rate = float(rows[1][0])
        markers = tuple(name.split(":")[-1] for name in rows[2][2::3] if name)
        frames = [_cells(row[2:], 3 * len(markers)) for row in rows[5:] if row and row[0]]
    except (OSError, IndexError, ValueError) as error:
        raise DatabaseError(f"{path}: not a Vicon marker CSV export ({error})") from error
    positions = np.array(frames, dtype=float).reshape(len(frames), len(markers), 3) / 1000.0
    return MarkerTrial(rate, markers, positions)


def read_angle_csv(path: str | Path) -> AngleTrial:
    """Read a UE-ADL joint-angle CSV (one header line, one row per frame, degrees).

    Raises
    ------
    DatabaseError
        If the file is missing or malformed.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
        columns = tuple(name.strip() for name in rows[0])
        values = [_cells(row, len(columns)) for row in rows[1:] if row]
        if not values:
            raise ValueError("no data rows")
    except (OSError, IndexError, ValueError) as error:
        raise DatabaseError(f"{path}: not a joint-angle CSV ({error})") from error
    return AngleTrial(columns, np.array(values, dtype=float))


def read_c3d(path: str | Path) -> MarkerTrial:
    """Read the marker points of a C3D file through ezc3d (units from ``POINT:UNITS``)."""
    return read_c3d_trial(path)[0]


@dataclass(frozen=True, eq=False)
class C3DRecording:
    """What a C3D file says besides its points: its subjects and its screen axes.

    Parameters
    ----------
    trial
        The marker points (:func:`read_c3d_trial`).
    angles
        The joint angles of the channels asked for, (F, 6) rad, or None.
    subjects
        ``SUBJECTS:NAMES`` (empty where the file has none).
    prefixes
        Marker name (without prefix) -> the subject prefix of its label (``"Daphnee"`` for
        ``Daphnee:STER``), ``""`` for an unprefixed label.
    x_screen, y_screen
        ``POINT:X_SCREEN`` and ``POINT:Y_SCREEN`` (``"+Z"``), None where absent.
    """

    trial: MarkerTrial
    angles: np.ndarray | None
    subjects: tuple[str, ...] = ()
    prefixes: dict[str, str] | None = None
    x_screen: str | None = None
    y_screen: str | None = None


def _text(group: dict, name: str) -> str | None:
    """The first string of parameter ``name`` of a C3D group, None where absent or empty."""
    values = group.get(name, {}).get("value", [])
    return values[0].strip() if len(values) and isinstance(values[0], str) else None


def read_c3d_recording(
    path: str | Path, angles: tuple[tuple[str, int | None], ...] = (), unit: str = "deg"
) -> C3DRecording:
    """A C3D file's points, angles (as :func:`read_c3d_trial`), subjects and screen axes."""
    trial, values, c3d = _read_c3d(path, angles, unit)
    parameters = c3d["parameters"]
    subjects = parameters.get("SUBJECTS", {}).get("NAMES", {}).get("value", [])
    prefixes = {}
    for label in parameters["POINT"]["LABELS"]["value"]:
        head, _, name = label.rpartition(":")
        prefixes.setdefault(name, head.strip())
    point = parameters["POINT"]
    return C3DRecording(
        trial,
        values,
        tuple(s.strip() for s in subjects if s.strip()),
        prefixes,
        _text(point, "X_SCREEN"),
        _text(point, "Y_SCREEN"),
    )


def read_c3d_trial(
    path: str | Path, angles: tuple[tuple[str, int | None], ...] = (), unit: str = "deg"
) -> tuple[MarkerTrial, np.ndarray | None]:
    """The marker points of a C3D file and, if ``angles`` names them, its joint angles.

    ``angles``: ``(label, None)`` for an analog channel (sampled at each point frame: every
    ``ANALOG:RATE / POINT:RATE``-th sample), ``(label, i)`` for component i of a point
    (Vicon writes its model's angles as points); labels match without a ``Subject:``
    prefix. The angles come back at the point frames, shape (F, len(angles)), rad (None
    without ``angles``); ``unit`` is the channels' (``deg`` or ``rad``).

    Raises
    ------
    DatabaseError
        A missing or unreadable file, unsupported point units.
    InputError
        An angle channel the file lacks (naming the labels it has).
    """
    trial, values, _ = _read_c3d(path, angles, unit)
    return trial, values


def _read_c3d(
    path: str | Path, angles: tuple[tuple[str, int | None], ...], unit: str
) -> tuple[MarkerTrial, np.ndarray | None, object]:
    """:func:`read_c3d_trial`'s points and angles, and the ezc3d object they came from."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise DatabaseError(f"{path}: no such C3D file")
    try:
        c3d = ezc3d.c3d(str(path))
    except RuntimeError as error:
        raise DatabaseError(f"{path}: not a C3D file ({error})") from error
    point = c3d["parameters"]["POINT"]
    units = point["UNITS"]["value"][0] if "UNITS" in point else "mm"
    scale = {"mm": 1e-3, "m": 1.0}.get(units.strip())
    if scale is None:
        raise DatabaseError(f"{path}: unsupported POINT:UNITS {units!r} (mm or m)")
    points = np.asarray(c3d["data"]["points"], dtype=float)[:3]  # (3, M, F)
    labels = [label.split(":")[-1] for label in point["LABELS"]["value"]]
    trial = MarkerTrial(float(point["RATE"]["value"][0]), labels, points.transpose(2, 1, 0) * scale)
    if not angles:
        return trial, None, c3d
    analog = c3d["parameters"].get("ANALOG", {})
    analog_labels = [v.split(":")[-1].strip() for v in analog.get("LABELS", {}).get("value", [])]
    analogs = np.asarray(c3d["data"]["analogs"], dtype=float)  # (1, A, F * per_frame)
    frames = points.shape[2]
    per_frame = max(1, round(analogs.shape[-1] / frames)) if frames else 1
    out = np.empty((frames, len(angles)))
    for j, (label, component) in enumerate(angles):
        if component is None and label in analog_labels:
            out[:, j] = analogs[0, analog_labels.index(label), ::per_frame][:frames]
        elif component is not None and label in labels:
            out[:, j] = points[component, labels.index(label)]  # as stored: angles, not mm
        else:
            kind = "analog channel" if component is None else "point"
            have = analog_labels if component is None else labels
            raise InputError(f"{path.name}: {kind} {label!r}", "absent", f"one of {have}")
    return trial, np.deg2rad(out) if unit == "deg" else out, c3d


def write_c3d(trial: MarkerTrial, path: str | Path, *, up: str | None = None) -> None:
    """Write ``trial`` as a C3D file (points in mm, missing samples as nan) through ezc3d.

    ``up``: the lab axis that is vertical (``"+Z"``), written as ``POINT:Y_SCREEN`` (with
    ``X_SCREEN`` the next axis); None writes no screen axes.
    """
    import ezc3d

    c3d = ezc3d.c3d()
    if up is not None:
        axis = up.strip().upper()
        if len(axis) != 2 or axis[0] not in "+-" or axis[1] not in "XYZ":
            raise InputError("up", up, "a signed lab axis such as +Z or +Y")
        across = "XYZ"["XYZ".index(axis[1]) - 2]  # +Z -> +X, +Y -> +Z (a right-handed view)
        c3d.add_parameter("POINT", "X_SCREEN", [f"+{across}"])
        c3d.add_parameter("POINT", "Y_SCREEN", [axis])
    c3d["parameters"]["POINT"]["RATE"]["value"] = [trial.rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(trial.markers)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, len(trial.markers), trial.positions.shape[0]))
    points[:3] = trial.positions.transpose(2, 1, 0) * 1000.0
    c3d["data"]["points"] = points
    c3d.write(str(path))
