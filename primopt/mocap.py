"""Recorded human reaching: Vicon marker/angle readers, trial mapping and the database import.

The UE-ADL folder (``../shared/datasets/ue-adl``, README there) holds, per participant and
trial, a Vicon Nexus marker export ``ADL0NN<T><S><i>.csv`` and the processed joint angles
``...angles.csv``. :func:`import_mocap` maps every usable trial onto the 6-joint arm
(:mod:`primopt.human`) and writes one ``source = "recorded"`` database in the layout of
``docs/hdf5_layout.md``. Formats, conventions and the measured numbers: ``docs/mocap.md``.
"""

from __future__ import annotations

import csv
import hashlib
import math
import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from primopt.arm import ArmModel
from primopt.database import RECORDED_STATUS, DatabaseWriter, Plan
from primopt.errors import DatabaseError, InputError, TrialRejected
from primopt.human import (
    JOINTS,
    BasePlacement,
    Subject,
    fit_base_placement,
    human_arm,
    model_name,
    read_subjects,
    write_human_urdf,
)
from primopt.movement import Movement, Task
from primopt.primitives import RECORDED_HUMAN_MODEL
from primopt.store import commit_file, fsync, one_writer

#: Samples per normalised movement (the paper: 1 s sampled every 0.01 s).
SAMPLES = 100
#: Longest marker gap (frames) that is interpolated; a longer one rejects the trial.
MAX_GAP_FRAMES = 5
#: Low-pass cut-off of the marker paths (the angle files' 10 Hz), Hz.
CUTOFF_HZ = 10.0
#: Low-pass cut-off of the fingertip speed used for the alignment: the angle files' Finger
#: Velocity is smoother than a 10 Hz speed; 2 Hz matches it best (docs/mocap.md), Hz.
ALIGN_CUTOFF_HZ = 2.0
#: Largest relative residual of the fingertip-speed fit to the angle file's Finger Velocity.
MAX_SPEED_FIT_RESIDUAL = 0.15
#: Task names and their letter in the trial names.
TASKS = {"forward": "F", "across": "A"}
#: Arm choices and the sides they select.
ARMS = {"right": ("right",), "left": ("left",), "both": ("right", "left")}
#: Angle-file columns of the six joints, in the arm model's order (degrees in the files).
ANGLE_COLUMNS = (
    "Shoulder horiz abd-adduction",
    "Shoulder flexion-extension",
    "Shoulder internal-external rotation",
    "elbow flexion-extension",
    "forearm pronation-supination",
    "wrist flexion-extension",
)
#: Sign applied to each joint of a left arm to mirror it onto the right-arm convention.
#: All +1: the files already use side-symmetric anatomical signs (``docs/mocap.md``).
LEFT_SIGNS = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
#: Label columns of a recorded database.
LABELS = {
    "participant": "str",
    "trial": "str",
    "task": "str",
    "arm": "str",
    "model_name": "str",
    "model_sha256": "str",
    "true_duration_s": "float",
    "onset_frame": "float",
    "speed_fit_residual": "float",
    "fk_rms_error_m": "float",
}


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
        raise DatabaseError(f"{path}: not a Vicon marker CSV export ({error})") from None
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
        raise DatabaseError(f"{path}: not a joint-angle CSV ({error})") from None
    return AngleTrial(columns, np.array(values, dtype=float))


def read_c3d(path: str | Path) -> MarkerTrial:
    """Read the marker points of a C3D file through ezc3d (units from ``POINT:UNITS``)."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise DatabaseError(f"{path}: no such C3D file")
    try:
        c3d = ezc3d.c3d(str(path))
    except RuntimeError as error:
        raise DatabaseError(f"{path}: not a C3D file ({error})") from None
    point = c3d["parameters"]["POINT"]
    units = point["UNITS"]["value"][0] if "UNITS" in point else "mm"
    scale = {"mm": 1e-3, "m": 1.0}.get(units.strip())
    if scale is None:
        raise DatabaseError(f"{path}: unsupported POINT:UNITS {units!r} (mm or m)")
    points = np.asarray(c3d["data"]["points"], dtype=float)[:3]  # (3, M, F)
    markers = tuple(label.split(":")[-1] for label in point["LABELS"]["value"])
    return MarkerTrial(float(point["RATE"]["value"][0]), markers, points.transpose(2, 1, 0) * scale)


def write_c3d(trial: MarkerTrial, path: str | Path) -> None:
    """Write ``trial`` as a C3D file (points in mm, missing samples as nan) through ezc3d."""
    import ezc3d

    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [trial.rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(trial.markers)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, len(trial.markers), trial.positions.shape[0]))
    points[:3] = trial.positions.transpose(2, 1, 0) * 1000.0
    c3d["data"]["points"] = points
    c3d.write(str(path))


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
    edges = np.diff(np.concatenate([[0], missing.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    longest = int(np.argmax(stops - starts)) if starts.size else -1
    if starts.size and stops[longest] - starts[longest] > max_gap:
        raise TrialRejected(
            f"gap of {stops[longest] - starts[longest]} frames from frame {starts[longest]} "
            f"(at most {max_gap} are interpolated)"
        )
    frames, present = np.arange(path.shape[0]), ~missing
    return np.column_stack([np.interp(frames, frames[present], path[present, d]) for d in range(3)])


def lowpass(x: np.ndarray, rate: float, cutoff: float = CUTOFF_HZ) -> np.ndarray:
    """Zero-lag 4th-order Butterworth low-pass: a 2nd-order one run forward and backward.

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
        (as ``scipy.signal.filtfilt``'s default for a 2nd-order filter).
    """
    if not 0.0 < cutoff < rate / 2.0:
        raise InputError("cutoff", cutoff, f"a frequency in (0, {rate / 2}) Hz")
    w = math.tan(math.pi * cutoff / rate)
    k = 1.0 + math.sqrt(2.0) * w + w * w
    b = np.array([w * w, 2.0 * w * w, w * w]) / k
    a = np.array([1.0, 2.0 * (w * w - 1.0) / k, (1.0 - math.sqrt(2.0) * w + w * w) / k])
    pad = min(9, x.shape[0] - 1)
    y = np.concatenate([2 * x[:1] - x[pad:0:-1], x, 2 * x[-1:] - x[-2 : -pad - 2 : -1]])
    for _ in range(2):
        y = _biquad(b, a, y)[::-1]
    return y[pad : pad + x.shape[0]]


def _biquad(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Direct-form II transposed biquad along axis 0, state started at the first sample."""
    y = np.empty_like(x)
    gain = b.sum() / a.sum()  # steady state of a constant input: y = gain x
    z1, z2 = (gain - b[0]) * x[0], (b[2] - a[2] * gain) * x[0]
    for n in range(x.shape[0]):
        y[n] = b[0] * x[n] + z1
        z1 = b[1] * x[n] - a[1] * y[n] + z2
        z2 = b[2] * x[n] - a[2] * y[n]
    return y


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


@dataclass(frozen=True, eq=False)
class RecordedTrial:
    """One trial mapped onto the 6-joint right-arm convention, time-normalised.

    Parameters
    ----------
    participant, name, task, side
        Participant code, trial name (``ADL001FR1``), ``forward``/``across``, ``right``/``left``.
    q
        Joint angles, shape (J, 6), rad, at the J normalised samples.
    hand
        Measured fingertip relative to the shoulder-marker centre, arm frame (left arms
        mirrored), shape (J, 3), m.
    duration_s
        True movement duration, s.
    onset_frame
        Marker frame of the first angle row.
    speed_fit_residual
        Relative residual of the speed-profile alignment (:func:`align_speed`).
    """

    participant: str
    name: str
    task: str
    side: str
    q: np.ndarray
    hand: np.ndarray
    duration_s: float
    onset_frame: int
    speed_fit_residual: float

    def __post_init__(self) -> None:
        if self.q.shape != (self.hand.shape[0], 6) or self.hand.shape[1:] != (3,):
            raise InputError("q/hand", (self.q.shape, self.hand.shape), "(J, 6) and (J, 3)")
        if not (np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.hand))):
            raise InputError("q/hand", self.name, "finite angles and positions")


def _centre(trial: MarkerTrial, prefix: str) -> np.ndarray:
    """Mean of the 4-marker shoulder cluster ``<prefix>SHO1..4``, gaps filled, (F, 3) m."""
    paths = []
    for i in range(1, 5):
        name = f"{prefix}SHO{i}"
        if name not in trial.markers:
            raise TrialRejected(f"no marker {name}")
        try:
            paths.append(fill_gaps(trial.marker(name)))
        except TrialRejected as error:
            raise TrialRejected(f"{name}: {error}") from None
    return np.mean(paths, axis=0)


def map_trial(
    markers: MarkerTrial,
    angles: AngleTrial,
    *,
    participant: str,
    name: str,
    task: str,
    side: str,
    samples: int = SAMPLES,
) -> RecordedTrial:
    """Map one trial onto the right-arm convention and normalise it to ``samples`` samples.

    Raises
    ------
    TrialRejected
        With the reason: a long marker gap, missing markers or angle columns, nan angles,
        a participant facing lab -y, or a fingertip speed that does not match the angle
        file's ``Finger Velocity`` (residual above :data:`MAX_SPEED_FIT_RESIDUAL`).
    """
    letter = "R" if side == "right" else "L"
    missing = [c for c in ("Finger Velocity", *ANGLE_COLUMNS) if c not in angles.columns]
    if missing:
        raise TrialRejected(f"angle file lacks columns {missing}")
    q_deg = np.column_stack([angles.column(c) for c in ANGLE_COLUMNS])
    if not np.all(np.isfinite(q_deg)):
        raise TrialRejected("angle file has empty or non-numeric cells")
    if f"{letter}FTP" not in markers.markers:
        raise TrialRejected(f"no marker {letter}FTP")
    try:
        tip = fill_gaps(markers.marker(f"{letter}FTP"))
    except TrialRejected as error:
        raise TrialRejected(f"{letter}FTP: {error}") from None
    right, left = _centre(markers, "R"), _centre(markers, "L")
    frame = arm_frame(right, left)
    if frame[0, 1] < 0.0:
        raise TrialRejected(
            "participant faces lab -y: the angle files of such sessions use another "
            "reference (FK error ~26 cm, docs/mocap.md)"
        )
    rate = markers.rate
    slow = lowpass(tip, rate, ALIGN_CUTOFF_HZ)
    speed = np.linalg.norm(np.gradient(slow, axis=0), axis=1) * rate
    tip, shoulder = lowpass(tip, rate), lowpass(right if letter == "R" else left, rate)
    onset, _, residual = align_speed(speed, angles.column("Finger Velocity"))
    if residual > MAX_SPEED_FIT_RESIDUAL:
        raise TrialRejected(
            f"fingertip speed does not match the angle file's Finger Velocity (residual "
            f"{residual:.2f} > {MAX_SPEED_FIT_RESIDUAL})"
        )
    n = q_deg.shape[0]
    hand = (tip[onset : onset + n] - shoulder[onset : onset + n]) @ frame.T
    signs = np.ones(6) if side == "right" else np.array(LEFT_SIGNS)
    if side == "left":
        hand[:, 1] *= -1.0
    frames, at = np.arange(n), np.linspace(0.0, n - 1.0, samples)
    q = np.column_stack([np.interp(at, frames, col) for col in np.radians(q_deg * signs).T])
    hand = np.column_stack([np.interp(at, frames, col) for col in hand.T])
    return RecordedTrial(participant, name, task, side, q, hand, (n - 1) / rate, onset, residual)


@dataclass(frozen=True)
class ImportReport:
    """Outcome of :func:`import_mocap`.

    Parameters
    ----------
    out_path
        The database written.
    models_dir
        The folder of the per-participant URDFs.
    imported
        Names of the imported trials, in database (plan) order.
    rejected
        Rejected trial name -> reason.
    fk_error_cm
        RMS fingertip error of each model, FK(model, measured q) vs the measured path,
        over its imported trials, by model name, cm.
    """

    out_path: Path
    models_dir: Path
    imported: tuple[str, ...]
    rejected: dict[str, str] = field(default_factory=dict)
    fk_error_cm: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if set(self.imported) & set(self.rejected):
            raise InputError("imported/rejected", self.imported, "disjoint trial names")


def _choices(name: str, given: Iterable[str] | str | None, valid: Iterable[str]) -> list[str]:
    """``given`` (None: all of ``valid``) checked against ``valid``, in ``valid`` order."""
    valid = list(valid)
    if given is None:
        return valid
    chosen = [given] if isinstance(given, str) else list(given)
    unknown = [g for g in chosen if g not in valid]
    if unknown or not chosen:
        raise InputError(name, unknown or chosen, f"a non-empty selection of {valid}")
    return [v for v in valid if v in chosen]


def _movement(trial: RecordedTrial, i: int, model: ArmModel, samples: int) -> Movement:
    """``trial`` as the :class:`Movement` of plan index ``i`` (neutral solver columns)."""
    t = np.linspace(0.0, 1.0, samples)
    nan = np.full((samples, 12), np.nan)
    return Movement(
        task=Task(q0=trial.q[0], target=trial.hand[-1], duration=1.0, target_index=i),
        t=t,
        q=trial.q,
        qd=np.gradient(trial.q, t, axis=0),
        u=nan,
        force=nan.copy(),
        hand=trial.hand,
        status=RECORDED_STATUS,
        iterations=0,
        cost=math.nan,
        solve_s=math.nan,
        final_error_m=0.0,
    )


def _fit_models(
    trials: list[RecordedTrial], subjects: dict[str, Subject], folder: Path
) -> dict[tuple[str, str], tuple[ArmModel, str]]:
    """Fit and write one URDF per (participant, side); return the loaded models and sha256."""
    models = {}
    for key in sorted({(t.participant, t.side) for t in trials}):
        subject, side = subjects[key[0]], key[1]
        group = [t for t in trials if (t.participant, t.side) == key]
        q, hand = np.concatenate([t.q for t in group]), np.concatenate([t.hand for t in group])
        path, _ = write_human_urdf(subject, side, BasePlacement.identity(), folder)
        placement = fit_base_placement(human_arm(path).hand(q), hand)
        path, sha = write_human_urdf(subject, side, placement, folder)
        models[key] = (human_arm(path, model_name(*key)), sha)
    return models


def import_mocap(
    dataset_dir: str | Path,
    out_path: str | Path,
    *,
    subjects: Iterable[str] | str | None = None,
    tasks: Iterable[str] | str = ("forward", "across"),
    arm: str = "both",
    progress: bool = False,
) -> ImportReport:
    """Import the UE-ADL reaching trials into one recorded database.

    Parameters
    ----------
    dataset_dir
        The UE-ADL folder (``subjects.csv`` and one folder per participant).
    out_path
        Database file to create; the URDFs go to the sibling folder ``<stem>_models``.
    subjects
        Participant codes to import (default: every row of ``subjects.csv``).
    tasks
        Any of ``"forward"``, ``"across"``.
    arm
        ``"right"``, ``"left"`` or ``"both"``.
    progress
        Show a progress bar over the trials.

    Returns
    -------
    ImportReport
        Imported and rejected trials (with reasons) and the models' FK errors.

    Raises
    ------
    DatabaseError
        If the folder is not a UE-ADL folder, a participant folder is missing, the output
        or its models folder exists, or no trial is usable. Nothing is left behind.
        The import is atomic: trials are written into the hidden staging folder
        ``.<name>.importing`` beside ``out_path``; the models folder and then the database
        appear only when every trial is written. A killed import leaves only the staging
        folder, which the next import to the same name removes.
    InputError
        For unknown subjects, tasks or arm, or an empty selection.
    """
    dataset_dir, out_path = Path(dataset_dir), Path(out_path)
    table = read_subjects(dataset_dir)
    chosen = _choices("subjects", subjects, table)
    letters = [TASKS[t] for t in _choices("tasks", tasks, TASKS)]
    if arm not in ARMS:
        raise InputError("arm", arm, f"one of {', '.join(ARMS)}")
    if not out_path.parent.is_dir():
        raise DatabaseError(f"{out_path.parent}: output folder does not exist")
    models_dir = out_path.with_name(f"{out_path.stem}_models")
    with one_writer(out_path):
        _clear_staging(out_path, models_dir)
        for taken in (out_path, models_dir):
            if taken.exists():
                raise DatabaseError(f"{taken}: already exists; pick another output name")
        return _import(dataset_dir, out_path, models_dir, table, chosen, letters, arm, progress)


def _staging(out_path: Path) -> Path:
    """The hidden folder an import writes into before its outputs appear (atomic import)."""
    return out_path.with_name(f".{out_path.name}.importing")


def _clear_staging(out_path: Path, models_dir: Path) -> None:
    """Remove what a killed import left behind.

    Its staging folder, and a models folder it had already moved into place when it was
    killed before the database appeared (its staging folder then holds ``COMMITTING``).
    """
    staging = _staging(out_path)
    if not staging.exists():
        return
    if (staging / "COMMITTING").exists() and not out_path.exists() and models_dir.is_dir():
        shutil.rmtree(models_dir)
    shutil.rmtree(staging)


def _import(
    dataset_dir: Path,
    out_path: Path,
    models_dir: Path,
    table: dict[str, Subject],
    chosen: list[str],
    letters: list[str],
    arm: str,
    progress: bool,
) -> ImportReport:
    """Read, map and write the trials under the staging folder, then move them into place."""
    names = [
        (p, f"{p}{letter}{side[0].upper()}{i}", task, side)
        for p in chosen
        for task, letter in TASKS.items()
        if letter in letters
        for side in ARMS[arm]
        for i in range(1, 6)
    ]
    trials, rejected = _read_trials(dataset_dir, names, progress)
    if not trials:
        raise DatabaseError(f"{dataset_dir}: no usable trial in the selection ({rejected})")
    staging = _staging(out_path)
    staging.mkdir()
    try:
        (staging / models_dir.name).mkdir()
        report = _write(trials, rejected, table, staging / out_path.name, staging / models_dir.name)
        # the commit: the models folder, then the database (the database appears last)
        (staging / "COMMITTING").touch()
        fsync(staging)
        (staging / models_dir.name).rename(models_dir)
        commit_file(staging / out_path.name, out_path, replace=False)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return replace(report, out_path=out_path, models_dir=models_dir)


def _read_trials(
    dataset_dir: Path, names: list[tuple[str, str, str, str]], progress: bool
) -> tuple[list[RecordedTrial], dict[str, str]]:
    """Read and map the named trials; return the usable ones and the rejected with reasons."""
    from primopt.progress import Progress

    trials, rejected = [], {}
    with Progress(len(names), unit="trial", desc="import-mocap", enabled=progress) as shown:
        for entry in names:
            _read_trial(dataset_dir, entry, trials, rejected)
            shown.update(1, rejected=len(rejected))
    return trials, rejected


def _read_trial(
    dataset_dir: Path,
    entry: tuple[str, str, str, str],
    trials: list[RecordedTrial],
    rejected: dict[str, str],
) -> None:
    """Read and map one named trial into ``trials``, or its reason into ``rejected``."""
    participant, name, task, side = entry
    folder = dataset_dir / participant
    if not folder.is_dir():
        raise DatabaseError(f"{folder}: participant folder missing")
    files = folder / f"{name}.csv", folder / f"{name}angles.csv"
    absent = [f.name for f in files if not f.is_file()]
    if absent:
        rejected[name] = f"missing file(s) {absent}"
        return
    try:
        trials.append(
            map_trial(
                read_marker_csv(files[0]),
                read_angle_csv(files[1]),
                participant=participant,
                name=name,
                task=task,
                side=side,
            )
        )
    except (TrialRejected, DatabaseError, InputError) as error:
        rejected[name] = str(error)


def _write(
    trials: list[RecordedTrial],
    rejected: dict[str, str],
    table: dict[str, Subject],
    out_path: Path,
    models_dir: Path,
) -> ImportReport:
    """Fit the models, then write the database of ``trials``; return the report."""
    models = _fit_models(trials, table, models_dir)
    manifest = "".join(f"{model_name(*k)} {sha}\n" for k, (_, sha) in sorted(models.items()))
    targets = np.array([t.hand[-1] for t in trials])
    m = len(trials)
    plan = Plan(
        sequence="recorded",
        start_index=np.full(m, -1),
        target_index=np.arange(m),
        depends_on=np.full(m, -1),
        duration=np.ones(m),
        grid_points=targets,
        rest_posture=np.mean([t.q[0] for t in trials], axis=0),
    )
    attrs = {
        "source": "recorded",
        "model_name": RECORDED_HUMAN_MODEL,
        "model_sha256": hashlib.sha256(manifest.encode()).hexdigest(),
        "models_manifest": manifest,
        "models_dir": models_dir.name,
    }
    params = {
        "dataset": "ue-adl",
        "samples": SAMPLES,
        "cutoff_hz": CUTOFF_HZ,
        "max_gap_frames": MAX_GAP_FRAMES,
        "left_signs": list(LEFT_SIGNS),
        "joints": [name for name, _ in JOINTS],
    }
    errors: dict[str, list[np.ndarray]] = {}
    with DatabaseWriter.create(
        out_path,
        plan=plan,
        attrs=attrs,
        params=params,
        samples=SAMPLES,
        n_joints=6,
        labels=LABELS,
        checkpoint_every=10_000,
        checkpoint_s=3600.0,
    ) as writer:
        for i, trial in enumerate(trials):
            model, sha = models[(trial.participant, trial.side)]
            err = np.linalg.norm(model.hand(trial.q) - trial.hand, axis=1)
            errors.setdefault(model.name, []).append(err)
            labels = {
                "participant": trial.participant,
                "trial": trial.name,
                "task": trial.task,
                "arm": trial.side,
                "model_name": model.name,
                "model_sha256": sha,
                "true_duration_s": trial.duration_s,
                "onset_frame": float(trial.onset_frame),
                "speed_fit_residual": trial.speed_fit_residual,
                "fk_rms_error_m": float(np.sqrt(np.mean(err**2))),
            }
            writer.write(i, _movement(trial, i, model, SAMPLES), labels=labels)
    fk_cm = {k: float(100 * np.sqrt(np.mean(np.concatenate(v) ** 2))) for k, v in errors.items()}
    return ImportReport(out_path, models_dir, tuple(t.name for t in trials), rejected, fk_cm)
