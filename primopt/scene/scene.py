"""A scene of obstacles in the arm's base frame: spheres, boxes, capsules and half-spaces.

The scene file (``--obstacles SCENE.json``) is one JSON object, every key optional, lengths
in metres in the arm's base frame::

    {"spheres":  [{"center": [x, y, z], "radius": r}],
     "boxes":    [{"center": [x, y, z], "size": [sx, sy, sz], "quat": [w, x, y, z]}],
     "capsules": [{"a": [x, y, z], "b": [x, y, z], "radius": r}],
     "planes":   [{"normal": [nx, ny, nz], "offset": d}]}

A box's ``size`` is its full edge lengths along its own axes, ``quat`` (optional, default the
identity) its orientation; a plane keeps the arm on the side where ``normal . p >= offset``
(the normal is normalised, and the offset with it). Unknown keys, wrong shapes and sizes out
of :data:`SIZE_RANGE_M` are refused with one line (:class:`primopt.errors.InputError`).

May use: numpy, pinocchio (its quaternions), the standard library, :mod:`primopt.errors`,
:mod:`primopt.jsonsafe` (bounded reads), :mod:`primopt.movement`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from primopt.errors import InputError
from primopt.jsonsafe import loads, read_bounded
from primopt.movement import as_vector

#: The kinds of obstacle of a scene file, in the order they are numbered.
KINDS = ("spheres", "boxes", "capsules", "planes")
#: The keys of each kind's entries (``quat`` of a box is optional).
KEYS = {
    "spheres": ("center", "radius"),
    "boxes": ("center", "size", "quat"),
    "capsules": ("a", "b", "radius"),
    "planes": ("normal", "offset"),
}
#: Valid radii and box edge lengths, m: (lowest, highest], the lowest excluded.
SIZE_RANGE_M = (0.0, 100.0)
#: Largest |coordinate| of a point or offset, m.
EXTENT_M = 1000.0
#: Largest gap of a given quaternion's norm from 1 (it is then normalised).
QUATERNION_NORM_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class Obstacle:
    """One obstacle: its kind (one of :data:`KINDS`, singular), name and shape data.

    ``name`` is where it came from (``spheres[0]``); ``data`` the shape's numbers in the base
    frame: sphere ``center`` (3,), ``radius``; box ``center`` (3,), ``half`` (3,) half edge
    lengths, ``rotation`` (3, 3) box axes as columns; capsule ``a``, ``b`` (3,), ``radius``;
    plane ``normal`` (3,) unit, ``offset``.
    """

    kind: str
    name: str
    data: dict

    def to_dict(self) -> dict[str, object]:
        """The entry as the scene file writes it."""
        d = self.data
        if self.kind == "sphere":
            return {"center": d["center"].tolist(), "radius": d["radius"]}
        if self.kind == "box":
            return {
                "center": d["center"].tolist(),
                "size": (2 * d["half"]).tolist(),
                "quat": d["quat"].tolist(),
            }
        if self.kind == "capsule":
            return {"a": d["a"].tolist(), "b": d["b"].tolist(), "radius": d["radius"]}
        return {"normal": d["normal"].tolist(), "offset": d["offset"]}


@dataclass(frozen=True, eq=False)
class Scene:
    """The obstacles of a scene, numbered kind by kind in the order of :data:`KINDS`."""

    obstacles: tuple[Obstacle, ...] = ()

    def __len__(self) -> int:
        return len(self.obstacles)

    def to_dict(self) -> dict[str, list[dict[str, object]]]:
        """The scene as its file holds it (kinds without an obstacle left out)."""
        out: dict[str, list[dict[str, object]]] = {}
        for ob in self.obstacles:
            out.setdefault(ob.kind + "s" if ob.kind != "box" else "boxes", []).append(ob.to_dict())
        return out


def load_scene(source: object, name: str = "--obstacles") -> Scene:
    """The scene of ``source``: a scene file's path (str or Path) or its dict.

    ``name`` says where it came from, for messages (``--obstacles``, ``--tasks[3].obstacles``).

    Raises
    ------
    InputError
        An unreadable file, a key that is none of the format's, a shape or size out of range.
    """
    if isinstance(source, str | Path):
        path = Path(source)
        try:
            source = loads(read_bounded(path))  # a device or a pipe too: bounded
        except FileNotFoundError:
            # no cause to keep: the message names the missing file
            raise InputError(name, str(path), "an existing scene file (JSON)") from None
        except (OSError, ValueError) as exc:  # undecodable, not JSON, or too big or deep
            raise InputError(name, str(path), f"a readable JSON scene file ({exc})") from exc
        name = f"{name} {path.name}"
    if not isinstance(source, dict):
        raise InputError(name, source, f"a JSON object with keys among {', '.join(KINDS)}")
    unknown = sorted(set(source) - set(KINDS))
    if unknown:
        raise InputError(f"{name} key", unknown[0], f"one of {', '.join(KINDS)}")
    obstacles = []
    for kind in KINDS:
        entries = source.get(kind, [])
        if not isinstance(entries, list):
            raise InputError(f"{name} {kind}", entries, "a list of objects")
        for i, entry in enumerate(entries):
            obstacles.append(_obstacle(kind, entry, f"{name} {kind}[{i}]"))
    return Scene(tuple(obstacles))


def _obstacle(kind: str, entry: object, where: str) -> Obstacle:
    """One entry of ``kind`` checked and turned into an :class:`Obstacle`."""
    keys = KEYS[kind]
    if not isinstance(entry, dict):
        raise InputError(where, entry, f"an object with keys {', '.join(keys)}")
    unknown = sorted(set(entry) - set(keys))
    if unknown:
        raise InputError(f"{where} key", unknown[0], f"one of {', '.join(keys)}")
    required = [k for k in keys if k != "quat"]
    missing = [k for k in required if k not in entry]
    if missing:
        raise InputError(f"{where}.{missing[0]}", None, f"the keys {', '.join(required)}")
    short = f"{where.rsplit(' ', 1)[-1]}"
    if kind == "spheres":
        data = {
            "center": _point(entry["center"], f"{where}.center"),
            "radius": _size(entry["radius"], f"{where}.radius"),
        }
        return Obstacle("sphere", short, data)
    if kind == "capsules":
        data = {
            "a": _point(entry["a"], f"{where}.a"),
            "b": _point(entry["b"], f"{where}.b"),
            "radius": _size(entry["radius"], f"{where}.radius"),
        }
        return Obstacle("capsule", short, data)
    if kind == "boxes":
        size = as_vector(f"{where}.size", entry["size"], 3)
        lo, hi = SIZE_RANGE_M
        if not np.all((size > lo) & (size <= hi)):
            raise InputError(f"{where}.size", size.tolist(), f"3 edge lengths in ({lo}, {hi}] m")
        quat = as_vector(f"{where}.quat", entry.get("quat", [1.0, 0.0, 0.0, 0.0]), 4)
        if abs(np.linalg.norm(quat) - 1.0) > QUATERNION_NORM_TOL:
            raise InputError(f"{where}.quat", quat.tolist(), "a unit quaternion [w, x, y, z]")
        quat = quat / np.linalg.norm(quat)
        data = {
            "center": _point(entry["center"], f"{where}.center"),
            "half": size / 2,
            "quat": quat,
            "rotation": pin.Quaternion(*quat).matrix(),
        }
        return Obstacle("box", short, data)
    normal = as_vector(f"{where}.normal", entry["normal"], 3)
    norm = float(np.linalg.norm(normal))
    if not norm > 1e-9:
        raise InputError(f"{where}.normal", normal.tolist(), "a non-zero direction [nx, ny, nz]")
    offset = entry["offset"]
    if not (
        isinstance(offset, int | float)
        and not isinstance(offset, bool)
        and math.isfinite(offset)
        and abs(offset) <= EXTENT_M
    ):
        raise InputError(f"{where}.offset", offset, f"a number in [-{EXTENT_M}, {EXTENT_M}] m")
    data = {"normal": normal / norm, "offset": float(offset) / norm}
    return Obstacle("plane", short, data)


def _point(value: object, where: str) -> np.ndarray:
    """A point (3,) m within :data:`EXTENT_M` of the base frame's origin."""
    p = as_vector(where, value, 3)
    if not np.all(np.abs(p) <= EXTENT_M):
        raise InputError(where, p.tolist(), f"3 coordinates in [-{EXTENT_M}, {EXTENT_M}] m")
    return p


def _size(value: object, where: str) -> float:
    """A radius in :data:`SIZE_RANGE_M`, m."""
    lo, hi = SIZE_RANGE_M
    if not (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and lo < value <= hi
    ):
        raise InputError(where, value, f"a radius in ({lo}, {hi}] m")
    return float(value)
