"""C3D trials: a marker map, joint angles from the file or from markers, segmentation.

A marker map (JSON, ``import-mocap --markers``) names which markers of a file are the
shoulder, elbow, wrist and hand of one arm (each a marker or a list of markers, averaged),
optionally a target (``target``) and which of the file's channels hold the 6 joint angles
(``angles``); :func:`map_marker_trial` fills the markers' gaps (cubic spline), cuts one
marker trial into its reaches (:func:`primopt.human.segments.find_reaches`), takes the 6
joint angles of the arm convention from those channels or computes them from the four points
(:func:`angles_from_points`) and resamples each reach like
:func:`primopt.human.trials.map_trial`. Method and accuracy against the recorded UE-ADL
angles: ``docs/mocap.md``.
May use: numpy, :mod:`primopt.human.readers`, :mod:`primopt.human.signals`,
:mod:`primopt.human.segments`, :mod:`primopt.human.trials`, :mod:`primopt.human.bodyframe`
(the trunk roles), :mod:`primopt.recorded`, :mod:`primopt.errors`, :mod:`primopt.jsonsafe`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from primopt.errors import InputError, TrialRejected
from primopt.human.readers import MarkerTrial
from primopt.human.segments import PHASES, find_reaches
from primopt.human.signals import arm_frame, fill_gaps_spline, lowpass, resample
from primopt.human.trials import SAMPLES, RecordedTrial
from primopt.jsonsafe import loads, read_bounded
from primopt.recorded import JOINTS

#: The points a marker map names, proximal to distal.
POINTS = ("shoulder", "elbow", "wrist", "hand")
#: Longest marker gap filled by default (``import-mocap --max-gap``), s.
MAX_GAP_S = 0.15
#: Label columns a C3D import adds to each movement (``docs/hdf5_layout.md``).
REACH_LABELS = {
    "phase": "str",
    "segment": "float",
    "filled_frames": "float",
    "trial_filled_frames": "float",
}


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
    trunk
        Trunk markers by role (:data:`primopt.human.bodyframe.TRUNK_ROLES`: ``top``,
        ``bottom``, ``front``, ``back``), for the body's vertical and forward axes
        (:func:`primopt.human.bodyframe.body_frame`); empty: from the file's metadata and
        the shoulders.
    hand_offset_m
        Distance from the wrist joint centre to the map's hand point, m (80 mm for a
        metacarpal marker): the hand segment of the person's model; None: the table's
        hand length or de Leva's fingertip.
    static
        File name pattern (``*statique*.c3d``) of the folder's static trials: not imported
        as movements; each calibrates its person's segment lengths (``docs/mocap.md``).
    target
        Markers of a reach target (averaged): an outbound reach brings the hand closer to
        it; empty: an outbound reach takes the hand away from the shoulder.
    """

    side: str
    points: dict[str, tuple[str, ...]]
    opposite_shoulder: tuple[str, ...] = ()
    task: str = "reach"
    angles: tuple[tuple[str, int | None], ...] = ()
    angle_unit: str = "deg"
    trunk: dict[str, tuple[str, ...]] = field(default_factory=dict)
    hand_offset_m: float | None = None
    static: str | None = None
    target: tuple[str, ...] = ()

    def names(self) -> set[str]:
        """Every marker the map uses."""
        trunk = {n for names in self.trunk.values() for n in names}
        points = {n for names in self.points.values() for n in names}
        return points | set(self.opposite_shoulder) | trunk | set(self.target)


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
    known = {"side", "task", "opposite_shoulder", "angles", "angle_unit", "target", *POINTS}
    known |= {"trunk", "hand_offset_m", "static"}
    unknown = sorted(set(data) - known)
    missing = [k for k in ("side", *POINTS) if k not in data]
    if unknown or missing:
        raise InputError(
            f"{path}: keys",
            unknown or missing,
            f"keys side, {', '.join(POINTS)} [task, opposite_shoulder, angles, angle_unit, "
            "trunk, hand_offset_m, static, target]",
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
        **_body_keys(path, data),
        target=() if "target" not in data else _marker_list(path, "target", data["target"]),
    )


def _body_keys(path: Path, data: dict) -> dict[str, object]:
    """The map's optional ``trunk``, ``hand_offset_m`` and ``static`` entries, checked."""
    from primopt.human.bodyframe import TRUNK_ROLES

    trunk = data.get("trunk", {})
    if not isinstance(trunk, dict) or not set(trunk) <= set(TRUNK_ROLES):
        raise InputError(f"{path}: trunk", trunk, f"an object with keys among {TRUNK_ROLES}")
    offset = data.get("hand_offset_m")
    if offset is not None and not (
        isinstance(offset, int | float) and not isinstance(offset, bool) and 0.0 < offset < 0.3
    ):
        raise InputError(f"{path}: hand_offset_m", offset, "a distance in (0, 0.3) m")
    static = data.get("static")
    if static is not None and not (isinstance(static, str) and static.endswith(".c3d")):
        raise InputError(f"{path}: static", static, "a file name pattern ending in .c3d")
    return {
        "trunk": {k: _marker_list(path, f"trunk.{k}", v) for k, v in trunk.items()},
        "hand_offset_m": None if offset is None else float(offset),
        "static": static,
    }


def check_markers(marker_map: MarkerMap, trial: MarkerTrial, where: str) -> None:
    """Raise InputError naming the first marker of the map that ``trial`` lacks."""
    absent = sorted(marker_map.names() - set(trial.markers))
    if absent:
        raise InputError(
            f"{where}: markers {absent}", "absent", f"the file's labels {list(trial.markers)}"
        )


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


class _Filled:
    """The map's marker means of one trial, gaps filled, and the union of the filled frames."""

    def __init__(self, trial: MarkerTrial, max_gap: int) -> None:
        self.trial, self.max_gap = trial, max_gap
        self.mask = np.zeros(trial.positions.shape[0], dtype=bool)

    def mean(self, names: tuple[str, ...]) -> np.ndarray:
        """Mean path of the markers ``names``, each filled (:func:`fill_gaps_spline`), (F, 3) m.

        Raises TrialRejected naming the marker whose gap is too long.
        """
        paths = []
        for name in names:
            try:
                path, filled = fill_gaps_spline(self.trial.marker(name), self.max_gap)
            except TrialRejected as error:
                raise TrialRejected(f"{name}: {error}") from error
            self.mask |= filled
            paths.append(path)
        return np.mean(paths, axis=0)


def map_marker_trial(
    markers: MarkerTrial,
    marker_map: MarkerMap,
    *,
    participant: str,
    name: str,
    samples: int = SAMPLES,
    angles: np.ndarray | None = None,
    frame: np.ndarray | None = None,
    phases: tuple[str, ...] = PHASES[:1],
    max_gap_s: float = MAX_GAP_S,
) -> list[RecordedTrial]:
    """One marker trial onto the right-arm convention, cut into its reaches and resampled.

    ``angles`` (F, 6) rad, the file's joint angles at the marker frames
    (:func:`primopt.human.readers.read_c3d_trial`), are used where given; otherwise the
    angles are computed from the map's points. ``frame`` (rows x forward, y left, z up in
    lab coordinates, :func:`primopt.human.bodyframe.body_frame`) is the body frame of the
    points; None: the shoulders' arm frame (lab z up), or the lab's axes without
    ``opposite_shoulder``.

    Gaps up to ``max_gap_s`` (s) are filled by a cubic spline
    (:func:`primopt.human.signals.fill_gaps_spline`), the points low-passed (10 Hz), the
    trial cut into its reaches (:func:`primopt.human.segments.find_reaches`: the hand's
    speed, and its distance to the shoulder point or to the map's ``target``), the angles
    computed by :func:`angles_from_points` and each reach of one of ``phases`` resampled to
    ``samples``. The hand path is the map's hand point relative to its shoulder point.
    ``onset_frame`` is the first frame of the reach; ``speed_fit_residual`` is nan (no angle
    file to align with); the labels of :data:`REACH_LABELS` are in ``labels``: the phase, the
    reach's index among the trial's reaches, and the filled frames of the map's markers
    (within the reach, within the trial).

    Returns
    -------
    list
        One :class:`primopt.human.trials.RecordedTrial` per kept reach, in time order.

    Raises
    ------
    TrialRejected
        A long gap, no reach of ``phases`` (the reason says what the trial holds), or a file
        angle missing inside a reach.
    """
    unknown = [p for p in phases if p not in PHASES]
    if unknown or not phases:
        raise InputError("phases", list(phases), f"a non-empty selection of {list(PHASES)}")
    rate = markers.rate
    filled = _Filled(markers, int(round(max_gap_s * rate)))
    raw = {k: filled.mean(v) for k, v in marker_map.points.items()}
    shoulder = raw["shoulder"]
    if frame is None and marker_map.opposite_shoulder:
        other = filled.mean(marker_map.opposite_shoulder)
        right, left = (shoulder, other) if marker_map.side == "right" else (other, shoulder)
        frame = arm_frame(right, left)
    elif frame is None:
        frame = np.eye(3)
    local = {k: (lowpass(p, rate) - lowpass(shoulder, rate)) @ frame.T for k, p in raw.items()}
    if marker_map.side == "left":
        for p in local.values():
            p[:, 1] *= -1.0
    hand = lowpass(raw["hand"], rate)
    speed = np.linalg.norm(np.gradient(hand, axis=0), axis=1) * rate
    if marker_map.target:
        away = -np.linalg.norm(hand - lowpass(filled.mean(marker_map.target), rate), axis=1)
    else:
        away = np.linalg.norm(local["hand"], axis=1)
    found = find_reaches(speed, away, rate)
    kept = [r for r in found.reaches if r.phase in phases]
    if not kept:
        others = sorted({r.phase for r in found.reaches} - set(phases))
        hint = f" (--phases {','.join([*phases, *others])} keeps them)" if others else ""
        raise TrialRejected(f"no {'/'.join(phases)} reach: {found.summary()}{hint}")
    out = []
    for reach in kept:
        start, stop = reach.start, reach.stop
        cut = {k: p[start : stop + 1] for k, p in local.items()}
        if angles is None:
            q = angles_from_points(*(cut[k] for k in POINTS))
        else:
            q = angles[start : stop + 1]
            missing = np.flatnonzero(~np.all(np.isfinite(q), axis=1))
            if missing.size:
                raise TrialRejected(f"joint angles missing at frame {start + int(missing[0])}")
        labels = {
            "phase": reach.phase,
            "segment": float(reach.segment),
            "filled_frames": float(filled.mask[start : stop + 1].sum()),
            "trial_filled_frames": float(filled.mask.sum()),
        }
        out.append(
            RecordedTrial(
                participant,
                name,
                marker_map.task,
                marker_map.side,
                resample(q, samples),
                resample(cut["hand"], samples),
                (stop - start) / rate,
                start,
                float("nan"),
                resample(cut["elbow"], samples),
                resample(cut["wrist"], samples),
                labels=labels,
            )
        )
    return out
