"""C3D trials: a marker map, joint angles from the file or from markers, segmentation.

A marker map (JSON, ``import-mocap --markers``) names which markers of a file are the
shoulder, elbow, wrist and hand of one arm (each a marker or a list of markers, averaged)
and, optionally, which of the file's channels hold the 6 joint angles (``angles``);
:func:`map_marker_trial` cuts one marker trial to its movement (3 % of the peak hand speed),
takes the 6 joint angles of the arm convention from those channels or computes them from the
four points (:func:`angles_from_points`) and resamples it like
:func:`primopt.human.trials.map_trial`. Method and accuracy against the recorded UE-ADL
angles: ``docs/mocap.md``.
May use: numpy, :mod:`primopt.human.readers`, :mod:`primopt.human.signals`,
:mod:`primopt.human.trials`, :mod:`primopt.recorded`, :mod:`primopt.errors`,
:mod:`primopt.jsonsafe`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from primopt.errors import InputError, TrialRejected
from primopt.human.readers import MarkerTrial
from primopt.human.signals import arm_frame, lowpass, resample
from primopt.human.trials import SAMPLES, RecordedTrial, marker_mean
from primopt.jsonsafe import loads, read_bounded
from primopt.recorded import JOINTS

#: The points a marker map names, proximal to distal.
POINTS = ("shoulder", "elbow", "wrist", "hand")
#: Fraction of the peak hand speed that starts and ends a movement (the UE-ADL README's rule).
ONSET_FRACTION = 0.03
#: Slowest peak hand speed of a movement, m/s (below it the trial is rejected as still).
MIN_PEAK_SPEED = 0.05


@dataclass(frozen=True)
class MarkerMap:
    """Which markers of a C3D file are the points of one arm.

    Parameters
    ----------
    side
        ``"right"`` or ``"left"``.
    points
        ``shoulder``, ``elbow``, ``wrist``, ``hand`` -> marker names (averaged).
    opposite_shoulder
        Markers of the other shoulder (averaged), for the arm frame's lateral axis; empty:
        the lab's y axis is the lateral one.
    task
        Task label of the imported movements.
    angles
        The file's channel of each of the 6 joints, in :data:`primopt.recorded.JOINTS` order:
        ``(label, None)`` for an analog channel, ``(label, i)`` for component i of a point
        (Vicon's model outputs, e.g. ``RShoulderAngles``); empty: angles from the markers.
    angle_unit
        ``"deg"`` or ``"rad"``, the unit of those channels.
    """

    side: str
    points: dict[str, tuple[str, ...]]
    opposite_shoulder: tuple[str, ...] = ()
    task: str = "reach"
    angles: tuple[tuple[str, int | None], ...] = ()
    angle_unit: str = "deg"

    def names(self) -> set[str]:
        """Every marker the map uses."""
        return {n for names in self.points.values() for n in names} | set(self.opposite_shoulder)


def _marker_list(path: Path, key: str, value: object) -> tuple[str, ...]:
    names = [value] if isinstance(value, str) else value
    if not (isinstance(names, list) and names and all(isinstance(n, str) and n for n in names)):
        raise InputError(f"{path}: {key}", value, "a marker name or a non-empty list of names")
    return tuple(names)


def _angle_channels(path: Path, value: object) -> tuple[tuple[str, int | None], ...]:
    """The ``angles`` entry: joint name -> ``"ANALOG"`` or ``["POINT", i]``, all six joints."""
    joints = [name for name, _ in JOINTS]
    if not isinstance(value, dict) or sorted(value) != sorted(joints):
        got = sorted(value) if isinstance(value, dict) else value
        raise InputError(f"{path}: angles", got, f"an object with the joints {', '.join(joints)}")
    out = []
    for joint in joints:
        spec = value[joint]
        if isinstance(spec, str) and spec:
            out.append((spec, None))
        elif (
            isinstance(spec, list)
            and len(spec) == 2
            and isinstance(spec[0], str)
            and spec[0]
            and spec[1] in (0, 1, 2)
            and not isinstance(spec[1], bool)
        ):
            out.append((spec[0], int(spec[1])))
        else:
            raise InputError(
                f"{path}: angles.{joint}", spec, 'an analog label or ["POINT label", 0|1|2]'
            )
    return tuple(out)


#: The largest marker map read, bytes (a map is a few hundred).
MAP_BYTES = 1 << 20


def read_marker_map(path: str | Path) -> MarkerMap:
    """Read a marker map JSON file (``docs/mocap.md``).

    Raises
    ------
    InputError
        If the file is missing, not JSON, or lacks or mistypes a key.
    """
    path = Path(path)
    try:  # bounded: a device or a pipe is cut, never read to its end
        data = loads(read_bounded(path, MAP_BYTES))
    except (OSError, ValueError) as error:  # BoundError and a bad JSON or UTF-8 are ValueErrors
        raise InputError("--markers", str(path), f"a readable JSON marker map ({error})") from error
    if not isinstance(data, dict):
        raise InputError("--markers", str(path), "a JSON object")
    known = {"side", "task", "opposite_shoulder", "angles", "angle_unit", *POINTS}
    unknown = sorted(set(data) - known)
    missing = [k for k in ("side", *POINTS) if k not in data]
    if unknown or missing:
        raise InputError(
            f"{path}: keys",
            unknown or missing,
            f"keys side, {', '.join(POINTS)} [task, opposite_shoulder, angles, angle_unit]",
        )
    if data["side"] not in ("right", "left"):
        raise InputError(f"{path}: side", data["side"], "right or left")
    task = data.get("task", "reach")
    if not (isinstance(task, str) and task):
        raise InputError(f"{path}: task", task, "a non-empty string")
    opposite = data.get("opposite_shoulder")
    unit = data.get("angle_unit", "deg")
    if unit not in ("deg", "rad"):
        raise InputError(f"{path}: angle_unit", unit, "deg or rad")
    return MarkerMap(
        side=data["side"],
        points={k: _marker_list(path, k, data[k]) for k in POINTS},
        opposite_shoulder=()
        if opposite is None
        else _marker_list(path, "opposite_shoulder", opposite),
        task=task,
        angles=_angle_channels(path, data["angles"]) if "angles" in data else (),
        angle_unit=unit,
    )


def check_markers(marker_map: MarkerMap, trial: MarkerTrial, where: str) -> None:
    """Raise InputError naming the first marker of the map that ``trial`` lacks."""
    absent = sorted(marker_map.names() - set(trial.markers))
    if absent:
        raise InputError(f"{where}: markers {absent}", "absent", "the names of the marker map")


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def angles_from_points(
    shoulder: np.ndarray, elbow: np.ndarray, wrist: np.ndarray, hand: np.ndarray
) -> np.ndarray:
    """The 6 joint angles of the arm convention from four points per frame, rad.

    Points in the arm frame (x forward, y left, z up; left arms mirrored), shape (F, 3).
    The convention is R = Rz(q0) Ry(-q1) Rx(q2) at the shoulder, Ry(-q3) at the elbow,
    Rx(q4) pronation, Rz(q5) at the wrist, segments along x at q = 0 (``docs/mocap.md``):

    - q0, q1: azimuth and elevation of the upper arm (shoulder -> elbow);
    - q3: the angle between upper arm and forearm (elbow -> wrist), >= 0;
      q2: the roll of the forearm's plane about the upper arm (undefined for a straight
      elbow, where it is noisy);
    - q4 = 0: the pronation is a rotation about the forearm's own axis, which points on that
      axis cannot see;
    - q5: the angle of the hand (wrist -> hand) in the forearm's flexion plane.
    """
    q = np.zeros((shoulder.shape[0], 6))
    for k, (s, e, w, h) in enumerate(zip(shoulder, elbow, wrist, hand, strict=True)):
        u, f, d = e - s, w - e, h - w
        q0 = np.arctan2(u[1], u[0])
        q1 = np.arctan2(u[2], np.hypot(u[0], u[1]))
        g = (_rz(q0) @ _ry(-q1)).T @ (f / np.linalg.norm(f))
        q3 = np.arccos(np.clip(g[0], -1.0, 1.0))
        q2 = np.arctan2(-g[1], g[2])
        local = (_rz(q0) @ _ry(-q1) @ _rx(q2) @ _ry(-q3)).T @ d
        q[k] = q0, q1, q2, q3, 0.0, np.arctan2(local[1], local[0])
    return q


def movement_window(speed: np.ndarray, fraction: float = ONSET_FRACTION) -> tuple[int, int]:
    """First and last frame of the movement around the peak of ``speed`` (m/s).

    The movement runs from the last frame before the peak below ``fraction`` x peak to the
    first such frame after it (the ends of the trial if the speed never drops so low).
    """
    peak = int(np.argmax(speed))
    if not speed[peak] >= MIN_PEAK_SPEED:
        raise TrialRejected(f"no movement: peak hand speed {speed[peak]:.3f} m/s")
    slow = speed < fraction * speed[peak]
    before, after = np.flatnonzero(slow[:peak]), np.flatnonzero(slow[peak:])
    return (int(before[-1]) if before.size else 0), (
        peak + int(after[0]) if after.size else speed.size - 1
    )


def map_marker_trial(
    markers: MarkerTrial,
    marker_map: MarkerMap,
    *,
    participant: str,
    name: str,
    samples: int = SAMPLES,
    angles: np.ndarray | None = None,
) -> RecordedTrial:
    """One marker trial onto the right-arm convention, cut and resampled.

    ``angles`` (F, 6) rad, the file's joint angles at the marker frames
    (:func:`primopt.human.readers.read_c3d_trial`), are used where given; otherwise the
    angles are computed from the map's points.

    Gaps up to :data:`primopt.human.signals.MAX_GAP_FRAMES` are filled, the points low-passed
    (10 Hz), the movement cut at :data:`ONSET_FRACTION` of the peak hand speed, the angles
    computed by :func:`angles_from_points` and everything resampled to ``samples``. The hand
    path is the map's hand point relative to its shoulder point. ``onset_frame`` is the first
    frame of the cut; ``speed_fit_residual`` is nan (no angle file to align with).

    Raises
    ------
    TrialRejected
        A long gap, no movement, a movement shorter than 3 frames, or a file angle missing
        inside the movement.
    """
    rate = markers.rate
    raw = {k: marker_mean(markers, v) for k, v in marker_map.points.items()}
    shoulder = raw["shoulder"]
    if marker_map.opposite_shoulder:
        other = marker_mean(markers, marker_map.opposite_shoulder)
        right, left = (shoulder, other) if marker_map.side == "right" else (other, shoulder)
        frame = arm_frame(right, left)
    else:
        frame = np.eye(3)
    local = {k: (lowpass(p, rate) - lowpass(shoulder, rate)) @ frame.T for k, p in raw.items()}
    if marker_map.side == "left":
        for p in local.values():
            p[:, 1] *= -1.0
    speed = np.linalg.norm(np.gradient(lowpass(raw["hand"], rate), axis=0), axis=1) * rate
    start, stop = movement_window(speed)
    if stop - start < 2:
        raise TrialRejected(f"movement of {stop - start + 1} frames (at least 3)")
    cut = {k: p[start : stop + 1] for k, p in local.items()}
    if angles is None:
        q = angles_from_points(*(cut[k] for k in POINTS))
    else:
        q = angles[start : stop + 1]
        missing = np.flatnonzero(~np.all(np.isfinite(q), axis=1))
        if missing.size:
            raise TrialRejected(f"joint angles missing at frame {start + int(missing[0])}")
    return RecordedTrial(
        participant,
        name,
        marker_map.task,
        marker_map.side,
        resample(q, samples),
        resample(cut["hand"], samples),
        (stop - start) / rate,
        start,
        float("nan"),
    )
