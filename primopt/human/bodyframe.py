"""The body's frame of a lab recording: its vertical and forward axes found from the data.

A C3D file from another lab has its own axes: z or y up, the person facing any way. The
frame of a trial (rows x forward, y left, z up, in lab coordinates) is found, in order:

- **up**: ``--up`` (:func:`parse_axis`); else the file's ``POINT:Y_SCREEN`` (the C3D
  parameter naming the lab axis drawn upward: the vertical); else the map's trunk markers
  (``trunk.top`` minus ``trunk.bottom`` over the first second, e.g. C7 and the manubrium
  above T10 and the xiphoid), snapped to the nearest lab axis (a lab's floor sets one of its
  axes vertical) if within :data:`SNAP_DEG`, else refused. When the metadata and the trunk
  both give it, they must agree within :data:`SNAP_DEG`.
- **forward**: ``--forward`` (its horizontal part); else the map's trunk (``trunk.front``
  minus ``trunk.back``, horizontal part); else both shoulders (y = the horizontal part of
  right -> left shoulder, x = y x z, :func:`primopt.human.signals.arm_frame`'s rule).

A frame that cannot be found is refused with one line naming the map keys or markers that
would fix it (:class:`primopt.errors.InputError`). Sanity checks of the movement's start
(:func:`start_posture_problems`) then name a frame that is likely wrong. ``docs/mocap.md``.
May use: numpy, :mod:`primopt.human.readers`, :mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.errors import InputError
from primopt.human.readers import MarkerTrial

#: Largest angle between the trunk's up direction and a lab axis it is snapped to, deg
#: (a trunk leans a little; beyond it the vertical is ambiguous and refused).
SNAP_DEG = 30.0
#: Largest angle between two sources of the same axis (metadata and trunk, shoulders and
#: trunk) that are taken to agree, deg.
AGREE_DEG = 45.0
#: Length of the start of a trial over which the trunk and shoulder markers are averaged, s.
REST_S = 1.0
#: The trunk-marker roles of a marker map (``trunk`` key).
TRUNK_ROLES = ("top", "bottom", "front", "back")
#: Marker names that usually sit on the trunk (suggested by the refusals when a file has them).
TRUNK_HINTS = ("C7", "T1", "T8", "T10", "STRN", "STER", "MAN", "CLAV", "XYP", "XIPH", "IJ", "PX")
#: Largest lateral offset of the map's shoulder from the trunk centre on the wrong side, m.
SIDE_TOLERANCE_M = 0.03
#: Upper-arm elevation at the start of a movement above which the arm is not at rest, deg.
MAX_START_ELEVATION_DEG = 45.0

_AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True, eq=False)
class BodyFrame:
    """The body's axes in a lab and where each came from.

    Parameters
    ----------
    axes
        Rows x (forward), y (left), z (up) in lab coordinates, shape (3, 3), orthonormal.
    up_from, forward_from
        How the vertical and the forward axis were found (``--up``, ``POINT:Y_SCREEN +Z``,
        ``trunk markers``, ``both shoulders``, ...).
    """

    axes: np.ndarray
    up_from: str
    forward_from: str

    def describe(self) -> dict[str, object]:
        """The frame as JSON-ready values: each axis in lab coordinates and its source."""
        return {
            "forward": [round(float(v), 3) for v in self.axes[0]],
            "up": [round(float(v), 3) for v in self.axes[2]],
            "forward_from": self.forward_from,
            "up_from": self.up_from,
        }


def parse_axis(text: str, name: str) -> np.ndarray:
    """A unit vector from ``X,Y,Z`` numbers or a signed axis name (``+Z``, ``-y``).

    Raises
    ------
    InputError
        Naming ``name`` for anything else or a zero vector.
    """
    word = text.strip().upper()
    if len(word) == 2 and word[0] in "+-" and word[1] in _AXES:
        vector = np.zeros(3)
        vector[_AXES[word[1]]] = 1.0 if word[0] == "+" else -1.0
        return vector
    try:
        vector = np.array([float(v) for v in text.split(",")])
    except ValueError:
        vector = np.zeros(0)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)) or np.linalg.norm(vector) < 1e-9:
        raise InputError(name, text, "a lab direction X,Y,Z (e.g. 0,0,1) or an axis (+Z, -y)")
    return vector / np.linalg.norm(vector)


def screen_up(y_screen: str | None) -> np.ndarray | None:
    """The lab vertical named by a C3D ``POINT:Y_SCREEN`` value (``+Z``), None if absent."""
    if y_screen is None or not y_screen.strip():
        return None
    try:
        return parse_axis(y_screen, "POINT:Y_SCREEN")
    except InputError:
        return None


def _rest_mean(trial: MarkerTrial, names: tuple[str, ...], where: str) -> np.ndarray:
    """Mean position of the markers ``names`` over the first :data:`REST_S` s, (3,) m."""
    frames = max(1, round(REST_S * trial.rate))
    points = []
    for name in names:
        if name not in trial.markers:
            raise InputError(f"{where}: marker {name!r}", "absent", f"one of {list(trial.markers)}")
        path = trial.marker(name)
        seen = path[np.isfinite(path).all(axis=1)]
        if not seen.size:
            raise InputError(f"{where}: marker {name!r}", "missing in every frame", "a marker seen")
        start = path[:frames]
        start = start[np.isfinite(start).all(axis=1)]
        points.append(start.mean(axis=0) if start.size else seen[0])
    return np.mean(points, axis=0)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _axis_name(vector: np.ndarray) -> str:
    k = int(np.argmax(np.abs(vector)))
    return f"{'+' if vector[k] > 0 else '-'}{'XYZ'[k]}"


def snap_to_lab_axis(up: np.ndarray, where: str) -> np.ndarray:
    """The lab axis (+-x, +-y, +-z) nearest ``up``, if within :data:`SNAP_DEG`.

    Raises
    ------
    InputError
        If ``up`` is farther from every lab axis: the vertical is ambiguous.
    """
    k = int(np.argmax(np.abs(up)))
    axis = np.zeros(3)
    axis[k] = np.sign(up[k])
    off = _angle_deg(up, axis)
    if off > SNAP_DEG:
        raise InputError(
            f"{where}: vertical",
            f"the trunk's up direction is {off:.0f} deg from the nearest lab axis {_axis_name(up)}",
            f"a lab axis within {SNAP_DEG:.0f} deg; give --up X,Y,Z (the lab's vertical)",
        )
    return axis


def _trunk_hint(trial: MarkerTrial) -> str:
    have = [m for m in trial.markers if any(m.upper().startswith(h) for h in TRUNK_HINTS)]
    return f" (this file has {', '.join(have)})" if have else ""


def body_frame(
    trial: MarkerTrial,
    *,
    side: str,
    shoulder: tuple[str, ...],
    opposite_shoulder: tuple[str, ...] = (),
    trunk: dict[str, tuple[str, ...]] | None = None,
    up: np.ndarray | None = None,
    forward: np.ndarray | None = None,
    y_screen: str | None = None,
    where: str = "",
) -> BodyFrame:
    """The body's frame of one trial (module docstring for the rules).

    Parameters
    ----------
    trial
        The trial's markers, lab frame.
    side
        ``"right"`` or ``"left"``: the arm of ``shoulder``.
    shoulder, opposite_shoulder
        Marker names of the arm's shoulder and of the other one (may be empty).
    trunk
        :data:`TRUNK_ROLES` -> marker names (any subset; ``top``/``bottom`` give the up
        direction, ``front``/``back`` the forward one).
    up, forward
        Lab directions forced by the user (``--up``, ``--forward``), shape (3,), or None.
    y_screen
        The file's ``POINT:Y_SCREEN`` (None where absent).
    where
        The file, for the messages.

    Raises
    ------
    InputError
        A frame that cannot be found, sources that disagree, or a shoulder on the wrong
        side of the trunk; one line naming what would fix it.
    """
    trunk = trunk or {}
    mean = {role: _rest_mean(trial, names, where) for role, names in trunk.items() if names}
    trunk_up = mean["top"] - mean["bottom"] if {"top", "bottom"} <= set(mean) else None
    meta_up = screen_up(y_screen)
    if up is not None:
        z, up_from = up / np.linalg.norm(up), "--up"
    elif meta_up is not None:
        z, up_from = meta_up, f"POINT:Y_SCREEN {y_screen.strip()}"  # type: ignore[union-attr]
        if trunk_up is not None and _angle_deg(trunk_up, z) > AGREE_DEG:
            raise InputError(
                f"{where}: vertical",
                f"POINT:Y_SCREEN {y_screen} but the trunk's up is {_axis_name(trunk_up)} "
                f"({_angle_deg(trunk_up, z):.0f} deg apart)",
                "metadata and trunk markers that agree; give --up X,Y,Z",
            )
    elif trunk_up is not None:
        z, up_from = snap_to_lab_axis(trunk_up, where), "trunk markers (top - bottom)"
    else:
        raise InputError(
            f"{where}: vertical",
            "unknown (no --up, no POINT:Y_SCREEN, no trunk markers in the map)",
            'trunk markers in the marker map, "trunk": {"top": [...], "bottom": [...]} '
            f"(e.g. C7 above T10){_trunk_hint(trial)}, or --up X,Y,Z",
        )
    sources = []
    if {"front", "back"} <= set(mean):
        sources.append((mean["front"] - mean["back"], "trunk markers (front - back)"))
    if opposite_shoulder:
        arm, other = _rest_mean(trial, shoulder, where), _rest_mean(trial, opposite_shoulder, where)
        right, left = (arm, other) if side == "right" else (other, arm)
        sources.append((np.cross(left - right, z), "both shoulders"))
    if forward is not None:
        sources.insert(0, (forward, "--forward"))
    if not sources:
        raise InputError(
            f"{where}: forward direction",
            "unknown (no --forward, no opposite_shoulder, no trunk front/back markers)",
            'opposite_shoulder (the other shoulder\'s markers) or "trunk": {"front": [...], '
            '"back": [...]} in the marker map (e.g. the sternum in front of C7)'
            f"{_trunk_hint(trial)}, or --forward X,Y,Z",
        )
    horizontal = [(v - (v @ z) * z, name) for v, name in sources]
    x, forward_from = horizontal[0]
    if np.linalg.norm(x) < 1e-6:
        raise InputError(f"{where}: forward direction", forward_from, "a direction not vertical")
    x = x / np.linalg.norm(x)
    if forward is None:  # two body sources: they must agree (a wrong side flips one)
        for v, name in horizontal[1:]:
            if _angle_deg(v, x) > AGREE_DEG:
                raise InputError(
                    f"{where}: forward direction",
                    f"{forward_from} and {name} are {_angle_deg(v, x):.0f} deg apart",
                    f"sources within {AGREE_DEG:.0f} deg (is the map's side {side} right?)",
                )
    y = np.cross(z, x)
    axes = np.stack([x, y, z])
    if mean:
        centre = np.mean(list(mean.values()), axis=0)
        lateral = float((_rest_mean(trial, shoulder, where) - centre) @ y)
        if (lateral if side == "right" else -lateral) > SIDE_TOLERANCE_M:
            raise InputError(
                f"{where}: side",
                f"{side}, but the shoulder markers are {abs(lateral):.2f} m to the "
                f"{'left' if lateral > 0 else 'right'} of the trunk markers",
                "the map's side of its shoulder markers (or check trunk front/back)",
            )
    return BodyFrame(axes, up_from, forward_from)


def start_posture_problems(
    shoulder: np.ndarray, elbow: np.ndarray, wrist: np.ndarray, hand: np.ndarray
) -> list[str]:
    """What looks wrong in the first frame of a movement, in the body frame (m).

    Points relative to the shoulder in the body frame (x forward, y left, z up), shape
    (3,) each. Two checks name a frame that is likely wrong, each with its number:

    - the hand behind the shoulder's frontal plane by more than the forearm (elbow to
      wrist): the forward axis is likely reversed;
    - the upper arm more than :data:`MAX_START_ELEVATION_DEG` above the horizontal: a
      resting arm hangs, so the vertical is likely reversed.
    """
    problems = []
    forearm = float(np.linalg.norm(wrist - elbow))
    if -float(hand[0] - shoulder[0]) > forearm:
        problems.append(
            f"the start hand is {-float(hand[0] - shoulder[0]):.2f} m behind the shoulder "
            f"plane, more than the forearm ({forearm:.2f} m): is forward reversed? "
            "(--forward, or the map's trunk front/back)"
        )
    upper = elbow - shoulder
    elevation = float(np.degrees(np.arctan2(upper[2], np.hypot(upper[0], upper[1]))))
    if elevation > MAX_START_ELEVATION_DEG:
        problems.append(
            f"the upper arm points {elevation:.0f} deg above the horizontal at the start "
            f"(a resting arm hangs; at most {MAX_START_ELEVATION_DEG:.0f}): is up reversed? "
            "(--up, or the map's trunk top/bottom)"
        )
    return problems
