"""Joint trajectories for a robot's controller: timed, with torques, in files controllers read.

:func:`export` takes the movements of a database or of reach results, fits each one's samples
with a quintic spline, times it (:mod:`primopt.robot.timing`: the source duration, a duration, a
time scale, or the shortest duration within the limits), samples it at the control rate and
computes the inverse-dynamics torques with gravity (pinocchio's RNEA on the arm built with
gravity, plus the joint damping). Every trajectory carries a report of its margins to the
URDF's position, velocity and effort limits and to an acceleration limit (``max_acc``).

:func:`write_trajectories` writes them atomically (:mod:`primopt.store`) as CSV (a header,
a ``movement`` and a ``time`` column), JSON (ROS ``trajectory_msgs/JointTrajectory``
messages) or npz; :func:`read_trajectories` reads any of them back.

May use: numpy, pinocchio, :mod:`primopt.robot.timing`, :mod:`primopt.arm`, the primopt readers
(:mod:`primopt.files` for a file's kind, arm and reach results, :mod:`primopt.database`,
imported inside functions), :mod:`primopt.store`, :mod:`primopt.jsonsafe`,
:mod:`primopt.errors`, :mod:`primopt` (the version).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from primopt.errors import DatabaseError, InputError
from primopt.errors import LimitError as LimitError  # importable here too, its former home
from primopt.jsonsafe import finite, loads, read_bounded
from primopt.robot.timing import (
    EffortCurve,
    Fit,
    JointPath,
    Limits,
    fit,
    margins,
    placeholders,
    round_up,
)

if TYPE_CHECKING:
    from primopt.arm import ArmModel

#: Output formats.
FORMATS = ("csv", "json", "npz")
#: Highest control rate, Hz.
MAX_RATE_HZ = 10_000.0
#: Longest exported duration, s (a fit that needs more fails).
MAX_DURATION_S = 60.0
#: Most samples exported in one call (all movements together): a bound on memory.
MAX_POINTS = 5_000_000
#: Schema name of the JSON and npz files.
SCHEMA = "primopt-joint-trajectories"
SCHEMA_VERSION = 1
#: The per-joint CSV columns (and JointTrajectory point fields), with their units.
FIELDS = {
    "position": "rad",
    "velocity": "rad/s",
    "acceleration": "rad/s^2",
    "effort": "N*m",
}


@dataclass(frozen=True)
class Timing:
    """How trajectories are timed and sampled.

    Parameters
    ----------
    rate
        Control rate, Hz, in (0, :data:`MAX_RATE_HZ`].
    duration
        Duration of every movement, s (rounded up to a whole number of periods).
    time_scale
        Duration as a multiple of the movement's own (2: twice as slow).
    fit_limits
        The shortest duration within the velocity, acceleration and effort limits.
    max_acc
        Acceleration limit, rad/s^2: one value for every joint or one per joint (None: none).

    At most one of ``duration``, ``time_scale`` and ``fit_limits``; none: the movement's own
    duration.
    """

    rate: float
    duration: float | None = None
    time_scale: float | None = None
    fit_limits: bool = False
    max_acc: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and 0 < self.rate <= MAX_RATE_HZ):
            raise InputError("--rate", self.rate, f"a rate in (0, {MAX_RATE_HZ:g}] Hz")
        chosen = [self.duration is not None, self.time_scale is not None, self.fit_limits]
        if sum(chosen) > 1:
            raise InputError("--duration/--time-scale/--fit-limits", chosen, "at most one of them")
        if self.duration is not None and not (0 < self.duration <= MAX_DURATION_S):
            raise InputError(
                "--duration", self.duration, f"a duration in (0, {MAX_DURATION_S:g}] s"
            )
        if self.time_scale is not None and not (
            math.isfinite(self.time_scale) and self.time_scale > 0
        ):
            raise InputError("--time-scale", self.time_scale, "a positive finite factor")
        if self.max_acc is not None:
            values = tuple(float(v) for v in np.atleast_1d(self.max_acc))
            if not values or not all(v > 0 and not math.isnan(v) for v in values):
                raise InputError("--max-acc", self.max_acc, "positive accelerations (rad/s^2)")
            object.__setattr__(self, "max_acc", values)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (files record it)."""
        return {
            "rate_hz": self.rate,
            "duration_s": self.duration,
            "time_scale": self.time_scale,
            "fit_limits": self.fit_limits,
            "max_acc_rad_s2": None if self.max_acc is None else list(self.max_acc),
        }


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One timed joint trajectory at a control rate.

    Attributes
    ----------
    movement
        The movement it comes from: plan index of a database, position of a reach result.
    t
        Times (N + 1,), s, from 0 by 1/rate.
    q, qd, qdd
        Joint angles, velocities, accelerations (N + 1, n), rad, rad/s, rad/s^2.
    tau
        Inverse-dynamics torques with gravity and joint damping (N + 1, n), N*m.
    joint_names
        The n joint names.
    report
        Durations and margins to the limits (:func:`primopt.robot.timing.margins` plus
        ``duration_s``, ``source_duration_s``, ``time_scale``, ``fit_duration_s``,
        ``rate_hz``, ``samples``); empty for a trajectory read from a CSV file.
    """

    movement: int
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    joint_names: tuple[str, ...]
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Duration, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def within_limits(self) -> bool:
        """Whether the report says every limit is kept."""
        return bool(self.report.get("within_limits", False))


@dataclass(frozen=True)
class SourceMovement:
    """A movement to export: its index, sample times (J,) s and joint angles (J, n) rad."""

    index: int
    t: np.ndarray
    q: np.ndarray
    status: str


# ------------------------------------------------------------------------------ sources
def read_movements(
    path: str | os.PathLike[str], movements: str | None = None, model: ArmModel | None = None
) -> tuple[ArmModel, list[SourceMovement]]:
    """The arm and the movements of a database or reach-result file.

    Parameters
    ----------
    path
        A primopt database (HDF5) or a reach-result JSON file (detected).
    movements
        A selection such as ``"0-9,15"``: plan indices of a database (stored and converged
        movements), positions of the results of a reach file (answers ``ok``). Default: all
        the converged movements of a database, the ``ok`` answers of a reach file (an answer
        ``infeasible`` or ``failed`` is not a movement to run on a robot).
    model
        The arm to use instead of the one the file records (``--model``: e.g. the URDF moved,
        or one whose links MuJoCo refuses was mended); it must have the file's joint layout.

    Raises
    ------
    DatabaseError
        A missing or foreign file, a primitives file, a database with no converged movement,
        reach results with no ``ok`` answer.
    InputError
        A bad selection, or one naming a movement that is not stored or did not converge, or
        an answer that is not ``ok``.
    """
    from primopt.files import (
        check_indices,
        database_arm,
        file_kind,
        parse_selection,
        reach_arm,
        read_reach_results,
    )

    path = Path(path)
    kind = file_kind(path)
    if kind == "primitives":
        raise InputError(
            "RESULT.json|DB.h5", str(path), "a database or reach results (not primitives)"
        )
    if kind == "database":
        from primopt.database import read_database

        db = read_database(path)
        arm = database_arm(db, str(path), model)
        stored = db.index.tolist()
        usable = [int(i) for i, ok in zip(stored, db.converged, strict=True) if ok]
        if not usable:
            raise DatabaseError(f"{path}: holds no converged movement to export")
        if movements is None:
            chosen = usable
        else:
            chosen = parse_selection(movements, len(db.plan))
            check_indices("--movements", chosen, usable)
        record = {int(i): k for k, i in enumerate(stored)}
        out = [
            SourceMovement(
                i,
                db.t[record[i]].astype(float),
                db.q[record[i]].T.astype(float),
                str(db.status[record[i]]),
            )
            for i in chosen
        ]
    else:
        results = read_reach_results(path)
        arm = reach_arm(results, str(path), model)
        usable = [i for i, r in enumerate(results) if r.get("status") == "ok"]
        if not usable:
            raise DatabaseError(f"{path}: holds no reach answer `ok` to export")
        if movements is None:
            chosen = usable
        else:
            chosen = parse_selection(movements, len(results))
            check_indices("--movements", chosen, usable)
        out = []
        for i in chosen:
            q = _reach_q(results[i], f"{path}: result {i}")
            duration = results[i].get("duration", 1.0)
            if not isinstance(duration, int | float) or not 0 < duration <= MAX_DURATION_S:
                raise DatabaseError(f"{path}: result {i} has duration {duration!r}, expected s")
            t = np.linspace(0.0, float(duration), len(q))
            out.append(SourceMovement(i, t, q, str(results[i].get("status"))))
    for m in out:
        if m.q.shape[1] != arm.n:
            raise DatabaseError(
                f"{path}: movement {m.index} has {m.q.shape[1]} joints, the arm {arm.name} "
                f"has {arm.n} ({arm.joint_names})"
            )
    return arm, out


def _reach_q(result: dict[str, Any], where: str) -> np.ndarray:
    try:
        q = np.array(result["q"], dtype=float)
    except (KeyError, TypeError, ValueError) as error:
        raise DatabaseError(f"{where}: q is not an array of numbers") from error
    if q.ndim != 2 or len(q) < 2 or not np.all(np.isfinite(q)):
        raise DatabaseError(f"{where}: q is not finite joint angles of shape (J, n), J >= 2")
    return q


# ------------------------------------------------------------------------------ timing
def arm_limits(arm: ArmModel, max_acc: Sequence[float] | None = None) -> Limits:
    """The joint limits of ``arm``: the URDF's position, velocity and effort limits.

    A URDF velocity or effort of 0 (or less) means no limit (inf). ``max_acc``: one
    acceleration limit (rad/s^2) for every joint, or one per joint; None: no limit.
    """
    velocity = arm.velocity_limit.copy()
    effort = np.asarray(arm.model.effortLimit, dtype=float).copy()
    effort[~(effort > 0)] = np.inf
    if max_acc is None:
        acceleration = np.full(arm.n, np.inf)
    else:
        acceleration = np.asarray(max_acc, dtype=float)
        if acceleration.size == 1:
            acceleration = np.full(arm.n, float(acceleration.ravel()[0]))
        if acceleration.shape != (arm.n,):
            raise InputError(
                "--max-acc", list(max_acc), f"one value or {arm.n} values ({arm.joint_names})"
            )
    return Limits(arm.lower, arm.upper, velocity, acceleration, effort)


def gravity_arm(arm: ArmModel) -> ArmModel:
    """The same arm with gravity in its dynamics (``arm`` itself if it has gravity)."""
    return arm if arm.gravity else replace(arm.spec, gravity=True).load()


def torques(arm: ArmModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Inverse-dynamics torques (N, n), N*m: pinocchio's RNEA (with ``arm``'s gravity) + D qd.

    ``q``, ``qd``, ``qdd``: (N, n) rad, rad/s, rad/s^2.
    """
    import pinocchio as pin

    tau = np.empty_like(q)
    for k in range(len(q)):
        tau[k] = pin.rnea(arm.model, arm.data, q[k], qd[k], qdd[k])
    return tau + arm.damping * qd


def effort_curve(arm: ArmModel, path: JointPath) -> EffortCurve:
    """The torques of ``path`` on ``arm`` (with gravity) at any duration, between samples too.

    The three terms of :class:`primopt.robot.timing.EffortCurve` on the path's dense phase
    grid (:meth:`JointPath.dense`): pinocchio's RNEA with the phase derivatives less the
    gravity torque, the damping ``D q'`` and the gravity torque.
    """
    import pinocchio as pin

    _, q, dq, ddq = path.dense()
    gravity = np.empty_like(q)
    dynamic = np.empty_like(q)
    for k in range(len(q)):
        gravity[k] = pin.computeGeneralizedGravity(arm.model, arm.data, q[k])
        dynamic[k] = pin.rnea(arm.model, arm.data, q[k], dq[k], ddq[k]) - gravity[k]
    return EffortCurve(dynamic, arm.damping * dq, gravity)


def fit_duration(
    path: JointPath,
    peaks: dict[str, np.ndarray],
    limits: Limits,
    rate: float,
    effort: EffortCurve,
    joint_names: list[str] | None = None,
) -> Fit:
    """The shortest duration within every limit, up to :data:`MAX_DURATION_S`.

    :func:`primopt.robot.timing.fit` with the torque bound between samples (``effort``:
    :func:`effort_curve`), so the fit is the same at any control rate (whole periods aside)
    and no limit breaks between samples. Position limits do not depend on time (they are
    reported, not fitted).
    """
    names = joint_names or [f"joint {h}" for h in range(path.n)]
    return fit(peaks, limits, effort, rate, names, MAX_DURATION_S)


def export(
    path: str | os.PathLike[str],
    timing: Timing,
    movements: str | None = None,
    model: ArmModel | None = None,
) -> tuple[ArmModel, list[Trajectory]]:
    """Time the movements of a database or reach file for a robot (see the module docstring).

    ``model``: an arm instead of the file's own, with its joint layout (:func:`read_movements`).

    Returns the arm (with gravity) and one :class:`Trajectory` per movement, each with its
    limits report; nothing is clipped (``report["within_limits"]`` says whether it fits).

    Raises
    ------
    InputError, DatabaseError
        Bad options or files (:func:`read_movements`, :class:`Timing`).
    """
    arm, items = read_movements(path, movements, model)
    limits = arm_limits(arm, timing.max_acc)
    arm = gravity_arm(arm)
    names = list(arm.joint_names)
    fake = placeholders(limits, names)
    total = 0
    out = []
    for m in items:
        spline = JointPath(m.t, m.q, limits.lower, limits.upper)
        peaks = spline.peaks()
        curve = effort_curve(arm, spline)
        fitted = fit_duration(spline, peaks, limits, timing.rate, curve, names)
        source = spline.source_duration
        if timing.fit_limits:
            duration = (
                fitted.duration
                if fitted.duration is not None
                else round_up(MAX_DURATION_S, timing.rate)
            )
        elif timing.duration is not None:
            duration = round_up(timing.duration, timing.rate)
        elif timing.time_scale is not None:
            duration = round_up(source * timing.time_scale, timing.rate)
            if duration > MAX_DURATION_S + 1e-9:
                raise InputError(
                    "--time-scale",
                    timing.time_scale,
                    f"a factor giving at most {MAX_DURATION_S:g} s (movement {m.index} lasts "
                    f"{source:g} s)",
                )
        else:
            duration = round_up(source, timing.rate)
        total += round(duration * timing.rate) + 1
        if total > MAX_POINTS:
            raise InputError(
                "--rate", timing.rate, f"at most {MAX_POINTS} samples in all (fewer movements)"
            )
        t, q, qd, qdd = spline.sample(duration, timing.rate)
        tau = torques(arm, q, qd, qdd)
        sampled = np.abs(tau).max(axis=0)
        effort = np.maximum(curve.peak(duration), sampled)
        report = margins(peaks, duration, effort, limits, names)
        report["effort"]["sampled_peak"] = [float(v) for v in sampled]
        if timing.fit_limits and fitted.duration is None:
            report["within_limits"] = False
            report["violations"].insert(0, fitted.reason)
            if fitted.limited_by not in report["broken"]:
                report["broken"].append(fitted.limited_by)
        report = {
            "movement": m.index,
            "status": m.status,
            "duration_s": duration,
            "source_duration_s": source,
            "time_scale": duration / source,
            "fit_duration_s": fitted.duration,
            "fit_limited_by": fitted.limited_by,
            "fit_failure": fitted.reason,
            "rate_hz": timing.rate,
            "samples": len(t),
            "effort_grid_points": int(curve.terms.shape[1]),
            "placeholder_limits": fake,
            "repaired_joints": {names[int(h)]: rests for h, rests in spline.repaired.items()},
            **report,
        }
        out.append(Trajectory(m.index, t, q, qd, qdd, tau, tuple(names), report))
    return arm, out


# ------------------------------------------------------------------------------ files
def format_of(path: str | os.PathLike[str], fmt: str | None = None) -> str:
    """The format of output ``path``: ``fmt`` if given, else its suffix (csv, json, npz)."""
    if fmt is None:
        fmt = Path(path).suffix.lstrip(".").lower()
        if fmt not in FORMATS:
            raise InputError("OUT", str(path), "a name ending in .csv, .json or .npz (or --format)")
    if fmt not in FORMATS:
        raise InputError("--format", fmt, f"one of {', '.join(FORMATS)}")
    return fmt


def _columns(joint_names: Sequence[str]) -> list[str]:
    return ["movement", "time"] + [f"{f}_{name}" for f in FIELDS for name in joint_names]


def _time_from_start(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def joint_trajectory(trajectory: Trajectory, frame_id: str = "") -> dict[str, Any]:
    """The trajectory as a ROS ``trajectory_msgs/JointTrajectory`` message (plain data).

    ``time_from_start`` is rounded to the nanosecond (the message's resolution).
    """
    points = [
        {
            "positions": trajectory.q[k].tolist(),
            "velocities": trajectory.qd[k].tolist(),
            "accelerations": trajectory.qdd[k].tolist(),
            "effort": trajectory.tau[k].tolist(),
            "time_from_start": _time_from_start(float(trajectory.t[k])),
        }
        for k in range(len(trajectory.t))
    ]
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
        "joint_names": list(trajectory.joint_names),
        "points": points,
    }


def write_trajectories(
    trajectories: Sequence[Trajectory],
    out: str | os.PathLike[str],
    fmt: str,
    arm: ArmModel,
    timing: Timing | None = None,
) -> Path:
    """Write ``trajectories`` to ``out`` atomically in format ``fmt``; return ``out``.

    - ``csv``: a header ``movement,time,position_<joint>...,velocity_<joint>...,
      acceleration_<joint>...,effort_<joint>...`` and one row per sample (s, rad, rad/s,
      rad/s^2, N*m; shortest round-trip decimal numbers);
    - ``json``: ``{"schema", "schema_version", "model", "timing", "joint_names",
      "trajectories": [{"movement", "report", "joint_trajectory"}]}`` where each
      ``joint_trajectory`` is a ROS ``JointTrajectory`` message (:func:`joint_trajectory`);
    - ``npz``: arrays ``movement`` (P,), ``time`` (P,), ``position``, ``velocity``,
      ``acceleration``, ``effort`` (P, n) of all samples, ``joint_names`` (n,), and the JSON
      texts ``model``, ``timing`` and ``reports``.
    """
    from primopt import __version__
    from primopt.store import atomic

    if not trajectories:
        raise InputError("trajectories", [], "at least one trajectory")
    names = list(trajectories[0].joint_names)
    for name in names:
        if any(c in name for c in ',"\n\r'):
            raise InputError("joint name", name, "a name without commas, quotes or newlines")
    fmt = format_of(out, fmt)
    reports = [finite(tr.report) for tr in trajectories]
    header = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "primopt_version": __version__,
        "model": arm.identity(),
        "timing": None if timing is None else finite(timing.to_dict()),
    }
    with atomic(out) as tmp:
        if fmt == "csv":
            with open(tmp, "w", encoding="utf-8", newline="") as f:
                f.write(",".join(_columns(names)) + "\n")
                for tr in trajectories:
                    block = np.hstack([tr.t[:, None], tr.q, tr.qd, tr.qdd, tr.tau])
                    for row in block.tolist():
                        f.write(f"{tr.movement}," + ",".join(map(repr, row)) + "\n")
        elif fmt == "json":
            body = {
                **header,
                "joint_names": names,
                "trajectories": [
                    {
                        "movement": tr.movement,
                        "report": report,
                        "joint_trajectory": joint_trajectory(tr, arm.base_frame),
                    }
                    for tr, report in zip(trajectories, reports, strict=True)
                ],
            }
            tmp.write_text(json.dumps(body, allow_nan=False), encoding="utf-8")
        else:
            arrays = {
                "movement": np.concatenate(
                    [np.full(len(tr.t), tr.movement, dtype=np.int64) for tr in trajectories]
                ),
                "time": np.concatenate([tr.t for tr in trajectories]),
                **{
                    name: np.vstack([getattr(tr, attr) for tr in trajectories])
                    for name, attr in zip(FIELDS, ("q", "qd", "qdd", "tau"), strict=True)
                },
                "joint_names": np.array(names, dtype=str),
                "schema": np.array(SCHEMA),
                "schema_version": np.array(SCHEMA_VERSION),
                "model": np.array(json.dumps(header["model"])),
                "timing": np.array(json.dumps(header["timing"])),
                "reports": np.array(json.dumps(reports, allow_nan=False)),
            }
            with open(tmp, "wb") as f:
                np.savez(f, **arrays)
    return Path(out)


def read_trajectories(path: str | os.PathLike[str], fmt: str | None = None) -> list[Trajectory]:
    """The trajectories of a file written by :func:`write_trajectories` (any format).

    Raises DatabaseError if the file is missing or not such a file.
    """
    path = Path(path)
    fmt = format_of(path, fmt)
    if not path.is_file():
        raise DatabaseError(f"{path}: no such file")
    try:
        if fmt == "csv":
            return _read_csv(path)
        if fmt == "json":
            return _read_json(path)
        return _read_npz(path)
    except (KeyError, IndexError, TypeError, ValueError, OSError) as error:
        raise DatabaseError(f"{path}: not a primopt trajectory {fmt} file ({error})") from error


def _split(
    movement: np.ndarray,
    time: np.ndarray,
    blocks: list[np.ndarray],
    names: list[str],
    reports: list[dict[str, Any]] | None = None,
) -> list[Trajectory]:
    """Trajectories from stacked samples (P,) and (P, n) blocks, by runs of ``movement``."""
    edges = np.flatnonzero(np.diff(movement) != 0) + 1
    starts, stops = np.r_[0, edges], np.r_[edges, len(movement)]
    out = []
    for j, (a, b) in enumerate(zip(starts, stops, strict=True)):
        q, qd, qdd, tau = (block[a:b] for block in blocks)
        report = reports[j] if reports is not None else {}
        out.append(Trajectory(int(movement[a]), time[a:b], q, qd, qdd, tau, tuple(names), report))
    return out


def _read_csv(path: Path) -> list[Trajectory]:
    text = read_bounded(path).decode("utf-8")  # a device or a pipe is cut, never read to its end
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], rows[1:]
    if header[:2] != ["movement", "time"] or (len(header) - 2) % len(FIELDS):
        raise ValueError(f"header {header[:3]}... is not movement,time,position_...")
    n = (len(header) - 2) // len(FIELDS)
    names = [h.removeprefix("position_") for h in header[2 : 2 + n]]
    if header != _columns(names):
        raise ValueError("the columns are not position_, velocity_, acceleration_, effort_")
    values = np.array([[float(v) for v in row[1:]] for row in body])
    movement = np.array([int(row[0]) for row in body])
    blocks = [values[:, 1 + i * n : 1 + (i + 1) * n] for i in range(len(FIELDS))]
    return _split(movement, values[:, 0], blocks, names)


def _read_json(path: Path) -> list[Trajectory]:
    body = loads(read_bounded(path))
    if not isinstance(body, dict) or body.get("schema") != SCHEMA:
        raise ValueError(f"schema {body.get('schema')!r}, expected {SCHEMA!r}")
    out = []
    for item in body["trajectories"]:
        message = item["joint_trajectory"]
        points = message["points"]
        t = np.array(
            [
                (p["time_from_start"]["sec"] * 1_000_000_000 + p["time_from_start"]["nanosec"])
                / 1e9
                for p in points
            ]
        )
        arrays = [
            np.array([p[key] for p in points], dtype=float)
            for key in ("positions", "velocities", "accelerations", "effort")
        ]
        names = tuple(message["joint_names"])
        out.append(Trajectory(int(item["movement"]), t, *arrays, names, item.get("report", {})))
    return out


def _read_npz(path: Path) -> list[Trajectory]:
    with np.load(path, allow_pickle=False) as f:
        if str(f["schema"]) != SCHEMA:
            raise ValueError(f"schema {str(f['schema'])!r}, expected {SCHEMA!r}")
        blocks = [np.asarray(f[name], dtype=float) for name in FIELDS]
        names = [str(x) for x in f["joint_names"]]
        reports = json.loads(str(f["reports"]))
        return _split(np.asarray(f["movement"]), np.asarray(f["time"]), blocks, names, reports)
