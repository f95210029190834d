"""Rerun inspection of primopt files: databases, primitives and reach results.

:func:`view` detects the kind of a file (primopt database, primitives HDF5 file, reach-result
JSON), logs it into a ``rerun.RecordingStream("primopt")`` and saves it as an ``.rrd`` file
(atomically: ``OUT.rrd.tmp`` then a rename, removed on any error) or spawns the Rerun
viewer. :func:`log_database`, :func:`log_primitives` and :func:`log_reach` log into a
recording the caller owns. The entity tree, the timelines and their units are documented in
``docs/rerun.md``.

Every movement is logged under ``/movement/{index}`` (the plan index of a database
movement, the position of a reach result in its file): the arm as a kinematic skeleton
(pinocchio forward kinematics of every sample), the hand path, the minimum-jerk reference,
the target, one scalar series per joint and the hand speed, on the timelines ``time``
(a duration, s) and ``sample`` (a sequence, the sample number j). When Rerun's URDF support
loads the model, the URDF frame tree (``/movement/{index}/urdf``) is animated as well.

``rerun`` is imported inside the functions: ``import primopt`` does not need it.
"""

from __future__ import annotations

import json
import os
import re
import sys
import uuid
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from primopt.errors import DatabaseError, InputError, PrimoptError

if TYPE_CHECKING:
    import rerun as rr

    from primopt.arm import ArmModel
    from primopt.database import Database

#: Application id of every primopt recording.
APPLICATION_ID = "primopt"
#: Kinds of files :func:`view` shows.
KINDS = ("database", "primitives", "reach")
#: Length of the axes drawn at each URDF link frame, m.
AXIS_LENGTH_M = 0.05

_HAND = (31, 119, 180)
_REFERENCE = (160, 160, 160)
_TARGET = (214, 39, 40)
_ARM = (255, 160, 40)
_TOKEN = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")


class ViewerError(PrimoptError):
    """The Rerun viewer cannot be started here (no display, or the spawn failed)."""

    exit_code = 2


# ------------------------------------------------------------------------------- selection
def parse_selection(text: str, n: int) -> list[int]:
    """Parse a selection such as ``"0-9,15"`` of items in [0, n) into sorted unique indices.

    Parameters
    ----------
    text
        Comma-separated indices ``i`` and inclusive ranges ``a-b`` (``a <= b``).
    n
        Number of items: every index must be in [0, n).

    Raises
    ------
    InputError
        If ``text`` is empty, malformed, has a reversed range or an index outside [0, n).
    """
    expected = f"indices or ranges such as '0-9,15' in [0, {n})"
    if not isinstance(text, str) or not text.strip():
        raise InputError("selection", text, f"a non-empty selection: {expected}")
    chosen: set[int] = set()
    for token in text.split(","):
        match = _TOKEN.fullmatch(token)
        if match is None:
            raise InputError("selection", text, f"{expected} (bad item {token!r})")
        low = int(match.group(1))
        high = int(match.group(2)) if match.group(2) is not None else low
        if high < low:
            raise InputError("selection", text, f"{expected} (range {token.strip()!r} reversed)")
        if high >= n:
            raise InputError("selection", text, f"{expected} ({high} is out of range)")
        chosen.update(range(low, high + 1))
    return sorted(chosen)


def _check_indices(name: str, values: Iterable[int], valid: Sequence[int]) -> list[int]:
    """Return ``values`` as sorted unique ints, all in ``valid``, or raise InputError."""
    values = list(values)
    if not values:
        raise InputError(name, values, "a non-empty selection")
    allowed = {int(v) for v in valid}
    if not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values):
        raise InputError(name, values, "integer indices")
    missing = sorted({int(v) for v in values} - allowed)
    if missing:
        raise InputError(name, missing, f"indices among the stored ones ({_ranges(valid)})")
    return sorted({int(v) for v in values})


def _ranges(values: Sequence[int]) -> str:
    """Compact text of integers: ``0-3,7`` (``none`` if empty)."""
    items = sorted({int(v) for v in values})
    if not items:
        return "none"
    parts, start, prev = [], items[0], items[0]
    for v in items[1:] + [None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        parts.append(str(start) if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ",".join(parts)


# ------------------------------------------------------------------------------- helpers
def _part(name: str) -> str:
    """``name`` as one entity-path part (escaped if needed)."""
    import rerun as rr

    return rr.escape_entity_path_part(str(name))


def _times(t: np.ndarray) -> list[Any]:
    """The index columns of J samples: ``time`` (duration, s) and ``sample`` (sequence)."""
    import rerun as rr

    return [
        rr.TimeColumn("time", duration=np.asarray(t, dtype=float)),
        rr.TimeColumn("sample", sequence=np.arange(len(t))),
    ]


def _speed(hand: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Hand speed |d hand / dt| of a (J, 3) path, m/s."""
    if len(t) < 2:
        return np.zeros(len(t))
    return np.linalg.norm(np.gradient(hand, t, axis=0), axis=1)


def skeleton(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Points of the kinematic skeleton of postures ``q`` (J, n), shape (J, njoints + 1, 3), m.

    Per sample: the base origin, the origin of every joint (pinocchio ``forwardKinematics``)
    and the hand frame, in the base frame.
    """
    import pinocchio as pin

    model = arm.model
    data = model.createData()
    q = np.asarray(q, dtype=float)
    points = np.empty((len(q), model.njoints + 1, 3))
    for j, qj in enumerate(q):
        pin.forwardKinematics(model, data, qj)
        for i in range(model.njoints):
            points[j, i] = data.oMi[i].translation
        points[j, -1] = pin.updateFramePlacement(model, data, arm.tip_id).translation
    return points


def _warn(note: str) -> None:
    warnings.warn(note, RuntimeWarning, stacklevel=3)


def _info_text(title: str, items: Mapping[str, object], notes: list[str]) -> str:
    lines = [f"# {title}", ""]
    for key, value in items.items():
        if isinstance(value, np.ndarray):
            value = np.array2string(value, precision=4, separator=", ")
        elif isinstance(value, float):
            value = f"{value:.6g}"
        lines.append(f"- **{key}**: {value}")
    lines += ["", *(f"> {note}" for note in notes)] if notes else []
    return "\n".join(lines) + "\n"


def _log_movement(
    rec: rr.RecordingStream,
    index: int,
    *,
    t: np.ndarray,
    q: np.ndarray,
    hand: np.ndarray,
    reference: np.ndarray,
    target: np.ndarray,
    arm: ArmModel | None,
    joint_names: Sequence[str],
    info: Mapping[str, object],
    notes: list[str],
    urdf: bool,
) -> None:
    """Log one movement under ``/movement/{index}``: q (J, n) rad, hand/reference (J, 3) m."""
    import rerun as rr

    base = f"/movement/{index}"
    times = _times(t)
    samples = len(t)
    notes = list(notes)
    if arm is not None and arm.n != q.shape[1]:
        notes.append(f"the arm model {arm.name} has {arm.n} joints, the movement {q.shape[1]}")
        arm = None
    if arm is not None:
        points = skeleton(arm, q)
        rec.send_columns(
            f"{base}/arm/segments",
            indexes=times,
            columns=rr.LineStrips3D.columns(strips=points).partition(np.ones(samples, int)),
        )
        rec.send_columns(
            f"{base}/arm/joints",
            indexes=times,
            columns=rr.Points3D.columns(positions=points.reshape(-1, 3)).partition(
                np.full(samples, points.shape[1])
            ),
        )
        rec.log(f"{base}/arm/segments", rr.LineStrips3D.from_fields(colors=[_ARM]), static=True)
        if urdf:
            note = _log_urdf(rec, base, index, arm, q, times)
            if note:
                notes.append(note)
    elif notes:
        notes[-1] += "; the skeleton is not drawn"
    else:
        notes.append("no arm model: the skeleton is not drawn")
    rec.send_columns(
        f"{base}/hand/position",
        indexes=times,
        columns=rr.Points3D.columns(positions=hand).partition(np.ones(samples, int)),
    )
    rec.log(f"{base}/hand/path", rr.LineStrips3D([hand], colors=[_HAND]), static=True)
    rec.log(
        f"{base}/hand/reference", rr.LineStrips3D([reference], colors=[_REFERENCE]), static=True
    )
    rec.log(f"{base}/target", rr.Points3D([target], colors=[_TARGET], radii=0.01), static=True)
    for h, name in enumerate(joint_names):
        entity = f"{base}/joints/{_part(name)}"
        rec.log(entity, rr.SeriesLines(names=str(name)), static=True)
        rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=q[:, h]))
    for entity, values, label in (
        (f"{base}/hand/speed", _speed(hand, t), "hand speed (m/s)"),
        (f"{base}/hand/reference_speed", _speed(reference, t), "min-jerk speed (m/s)"),
    ):
        rec.log(entity, rr.SeriesLines(names=label), static=True)
        rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values))
    for note in notes:
        _warn(f"movement {index}: {note}")
    text = _info_text(f"movement {index}", info, notes)
    rec.log(f"{base}/info", rr.TextDocument(text, media_type="text/markdown"), static=True)


def _log_urdf(
    rec: rr.RecordingStream,
    base: str,
    index: int,
    arm: ArmModel,
    q: np.ndarray,
    times: list[Any],
) -> str | None:
    """Animate the URDF frame tree of ``arm`` with Rerun's URDF support; a note on failure.

    Frames are named ``movement{index}/<link>``; the joint transforms (parent link -> child
    link) are logged on ``{base}/urdf/joints/<joint>`` (static for fixed joints and joints
    the model locks), the link axes on ``{base}/urdf/links/<link>``, and the root link is
    attached to the movement's entity frame ``tf#{base}``.
    """
    import rerun as rr

    try:
        tree = rr.urdf.UrdfTree.from_file_path(arm.urdf_path, frame_prefix=f"movement{index}/")
        prefix = tree.frame_prefix or ""
        root = tree.root_link().name
        column = {name: h for h, name in enumerate(arm.joint_names)}
        rec.log(
            f"{base}/urdf/root",
            rr.Transform3D(parent_frame=f"tf#{base}", child_frame=prefix + root),
            static=True,
        )
        links = [root]
        for joint in tree.joints():
            entity = f"{base}/urdf/joints/{_part(joint.name)}"
            if joint.name in column:
                values = q[:, column[joint.name]]
                cols = joint.compute_transform_columns(values.tolist(), clamp=False)
                rec.send_columns(entity, indexes=times, columns=cols)
            else:
                rec.log(entity, joint.compute_transform(0.0, clamp=False), static=True)
            links.append(joint.child_link)
        for link in links:
            rec.log(
                f"{base}/urdf/links/{_part(link)}",
                rr.CoordinateFrame(prefix + link),
                rr.TransformAxes3D(AXIS_LENGTH_M),
                static=True,
            )
    except Exception as error:  # Rerun's URDF support is experimental: fall back to the skeleton
        return f"URDF frames not logged (Rerun's URDF support failed: {error})"
    return None


# ------------------------------------------------------------------------------- databases
def _arm_finder(db: Database, db_path: Path) -> Any:
    """Return ``arm(k) -> (ArmModel | None, notes)`` for record ``k`` of ``db``."""
    cache: dict[str, tuple[ArmModel | None, list[str]]] = {}

    def load(key: str, make: Any) -> tuple[ArmModel | None, list[str]]:
        if key not in cache:
            try:
                cache[key] = (make(), [])
            except (PrimoptError, OSError, RuntimeError, ValueError) as error:
                cache[key] = (None, [f"arm model {key} could not be loaded ({error})"])
        return cache[key]

    if db.attrs.get("source") == "recorded":
        from primopt.human import human_arm

        folder = db_path.parent / str(db.attrs.get("models_dir", f"{db_path.stem}_models"))
        names = db.labels.get("model_name")
        shas = db.labels.get("model_sha256")

        def recorded(k: int) -> tuple[ArmModel | None, list[str]]:
            if names is None:
                return None, ["no model_name label: the per-movement arm model is unknown"]
            name = str(names[k])
            urdf = folder / f"{name}.urdf"
            arm, notes = load(str(urdf), lambda: human_arm(urdf, name))
            if arm is not None and shas is not None and arm.urdf_sha256 != str(shas[k]):
                notes = [*notes, f"{urdf.name} differs from the model the movement was fit with"]
            return arm, notes

        return recorded

    from primopt.arm import arm_from_params

    def synthesized(k: int) -> tuple[ArmModel | None, list[str]]:
        return load(str(db_path), lambda: arm_from_params(db.params, str(db_path)))

    return synthesized


def log_database(
    db_path: str | os.PathLike[str],
    rec: rr.RecordingStream,
    *,
    movements: list[int] | None = None,
    urdf: bool = True,
) -> list[int]:
    """Log the movements of a database under ``/movement/{plan index}``.

    Parameters
    ----------
    db_path
        A primopt database (:func:`primopt.database.read_database`).
    rec
        The recording to log into.
    movements
        Plan indices of the movements to log (default: every stored movement).
    urdf
        Also animate the URDF frame tree (Rerun's URDF support) when it loads.

    Returns
    -------
    list[int]
        The plan indices logged.

    Raises
    ------
    DatabaseError
        If the file is not a readable primopt database or holds no movement.
    InputError
        If ``movements`` is empty or names a movement that is not stored.
    """
    from primopt.database import read_database
    from primopt.metrics import min_jerk

    path = Path(db_path)
    db = read_database(path)
    if db.movements == 0:
        raise DatabaseError(f"{path}: holds no movement yet: nothing to show")
    stored = db.index.tolist()
    chosen = stored if movements is None else _check_indices("movements", movements, stored)
    record = {int(i): k for k, i in enumerate(stored)}
    arm_of = _arm_finder(db, path)
    fallback = db.params.get("joints")
    for i in chosen:
        k = record[i]
        arm, notes = arm_of(k)
        t = db.t[k]
        hand = db.hand[k].T
        span = t[-1] - t[0]
        tau = np.clip((t - t[0]) / span, 0.0, 1.0) if span > 0 else np.zeros_like(t)
        reference = min_jerk(hand[0], db.target[k], tau)
        n = db.q.shape[1]
        if arm is not None and arm.n == n:
            names = arm.joint_names
        elif isinstance(fallback, list) and len(fallback) == n:
            names = [str(x) for x in fallback]
        else:
            names = [f"joint_{h}" for h in range(n)]
        info: dict[str, object] = {
            "file": str(path),
            "source": db.attrs.get("source"),
            "model": arm.name if arm is not None else db.attrs.get("model_name"),
            "plan index": i,
            "status": str(db.status[k]),
            "converged": bool(db.converged[k]),
            "duration (s)": float(db.duration[k]),
            "q0 (rad)": db.q0[k],
            "target (m)": db.target[k],
            "final error (m)": float(db.final_error_m[k]),
            "cost": float(db.cost[k]),
        }
        info |= {f"label {key}": values[k] for key, values in db.labels.items()}
        _log_movement(
            rec,
            i,
            t=t,
            q=db.q[k].T,
            hand=hand,
            reference=reference,
            target=db.target[k],
            arm=arm,
            joint_names=names,
            info=info,
            notes=notes,
            urdf=urdf,
        )
    return chosen


# ------------------------------------------------------------------------------- primitives
def _primitive_joint_names(sources: list[dict[str, object]], n: int) -> list[str]:
    """Joint names of primitives whose sources all used one known model, else ``joint_h``."""
    from primopt.arm import BUNDLED, ArmModel
    from primopt.human import JOINTS

    models = {str(s.get("model_name")) for s in sources}
    names: list[str] = []
    if len(models) == 1:
        (model,) = models
        if model in BUNDLED:
            try:
                names = ArmModel.bundled(model).joint_names
            except PrimoptError:
                names = []
        elif model.startswith("human"):
            names = [name for name, _ in JOINTS]
    return names if len(names) == n else [f"joint_{h}" for h in range(n)]


def log_primitives(
    p_path: str | os.PathLike[str],
    rec: rr.RecordingStream,
    *,
    primitives: list[int] | None = None,
) -> list[int]:
    """Log primitives as curves: ``/primitives/{k}/{joint}`` over the movement time.

    Primitive k (0-based, ``phi[k]``) is logged as one scalar series per joint on the
    timelines ``time`` (tau * duration_s, s) and ``sample`` (j); the mean displacement of a
    centred set under ``/primitives/mean/{joint}``; VAF(K) and RMSE(K) under
    ``/primitives/vaf`` and ``/primitives/rmse_rad`` on the timeline ``K`` (sequence 1..k_max).

    Returns the primitive indices logged. Raises DatabaseError for a file that is not a
    primitives file, InputError for an empty or out-of-range ``primitives`` selection.
    """
    import rerun as rr

    from primopt.primitives import load_primitives

    path = Path(p_path)
    p = load_primitives(path)
    k_max, n, samples = p.phi.shape
    chosen = (
        list(range(k_max))
        if primitives is None
        else _check_indices("primitives", primitives, range(k_max))
    )
    names = _primitive_joint_names(p.sources, n)
    t = np.linspace(0.0, p.duration_s, samples)
    times = _times(t)
    curves = [(f"/primitives/{k}", f"phi{k}", p.phi[k]) for k in chosen]
    if p.centered:
        curves.append(("/primitives/mean", "mean", p.mean))
    for root, label, values in curves:
        for h, name in enumerate(names):
            entity = f"{root}/{_part(name)}"
            rec.log(entity, rr.SeriesLines(names=f"{label} {name}"), static=True)
            rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values[h]))
    ks = [rr.TimeColumn("K", sequence=np.arange(1, k_max + 1))]
    for entity, values in (("/primitives/vaf", p.vaf), ("/primitives/rmse_rad", p.rmse_rad)):
        rec.log(entity, rr.SeriesLines(names=entity.rsplit("/", 1)[1]), static=True)
        rec.send_columns(entity, indexes=ks, columns=rr.Scalars.columns(scalars=values))
    info = {
        "file": str(path),
        "k_max": k_max,
        "samples": samples,
        "duration (s)": p.duration_s,
        "centered": p.centered,
        "per_joint": p.per_joint,
        "model_sha256": p.model_sha256,
        "sources": ", ".join(f"{s.get('path')} ({s.get('movements')})" for s in p.sources),
    }
    text = _info_text("primitives", info, [])
    rec.log("/primitives/info", rr.TextDocument(text, media_type="text/markdown"), static=True)
    return chosen


# ------------------------------------------------------------------------------- reach results
_REACH_KEYS = ("q", "hand", "reference")


def _is_reach(item: object) -> bool:
    return isinstance(item, Mapping) and all(key in item for key in _REACH_KEYS)


def read_reach_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The reach results of a JSON file: one object, a list of objects or JSON lines.

    Raises DatabaseError if the file is missing or holds no reach result (the keys q, hand
    and reference of :meth:`primopt.reach.ReachResult.to_dict`).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DatabaseError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise DatabaseError(f"{path}: not a reach-result JSON file ({error})") from None
    try:
        data: object = json.loads(text)
    except ValueError:
        try:
            data = [json.loads(line) for line in text.splitlines() if line.strip()]
        except ValueError:
            data = None
    items = [data] if isinstance(data, Mapping) else data
    if not (isinstance(items, list) and items and all(_is_reach(item) for item in items)):
        raise DatabaseError(
            f"{path}: not a primopt database, primitives file or reach-result JSON "
            f"(a JSON object, list or lines with the keys {', '.join(_REACH_KEYS)})"
        )
    return [dict(item) for item in items]


def _reach_arrays(result: Mapping[str, Any], where: str) -> tuple[np.ndarray, ...]:
    """Return q (J, n), hand (J, 3) and reference (J, 3) of a reach result, checked."""
    arrays = []
    for key in _REACH_KEYS:
        try:
            arr = np.array(result[key], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{where}.{key}", result.get(key), "an array of numbers") from None
        arrays.append(arr)
    q, hand, reference = arrays
    if q.ndim != 2 or len(q) < 2:
        raise InputError(f"{where}.q", q.shape, "shape (J, n) with J >= 2")
    for key, arr in (("hand", hand), ("reference", reference)):
        if arr.shape != (len(q), 3):
            raise InputError(f"{where}.{key}", arr.shape, f"shape ({len(q)}, 3) like q")
    return q, hand, reference


def log_reach(
    result: Mapping[str, Any] | str | os.PathLike[str],
    rec: rr.RecordingStream,
    arm: ArmModel | None,
    *,
    index: int = 0,
    results: list[int] | None = None,
    urdf: bool = True,
) -> list[int]:
    """Log reach results (``ReachResult.to_dict()`` or a JSON file of them) as movements.

    A dict is logged under ``/movement/{index}``; the results of a file under
    ``/movement/{position in the file}`` (``results`` selects some). The time is
    ``linspace(0, duration, J)`` s with the result's ``duration`` (1 s if absent); the target
    is the last point of the minimum-jerk ``reference``. ``arm`` draws the skeleton (None:
    none). Returns the indices logged.
    """
    if isinstance(result, str | os.PathLike):
        items = read_reach_results(result)
        chosen = (
            list(range(len(items)))
            if results is None
            else _check_indices("results", results, range(len(items)))
        )
        pairs = [(i, items[i]) for i in chosen]
        source = str(result)
    else:
        if hasattr(result, "to_dict"):
            result = result.to_dict()
        if not _is_reach(result):
            raise InputError("result", sorted(result), f"a reach result with {_REACH_KEYS}")
        pairs, source = [(int(index), result)], "(in memory)"
    for i, item in pairs:
        q, hand, reference = _reach_arrays(item, f"result[{i}]")
        duration = item.get("duration")
        duration = float(duration) if isinstance(duration, int | float) and duration > 0 else 1.0
        info = {
            "file": source,
            "result": i,
            "status": item.get("status"),
            "solver status": item.get("solver_status"),
            "K": item.get("k"),
            "duration (s)": duration,
            "final error (m)": item.get("final_error_m"),
            "max path error (m)": item.get("max_path_error_m"),
            "joint limit margin (rad)": item.get("joint_limit_margin_rad"),
        }
        names = arm.joint_names if arm is not None else [f"joint_{h}" for h in range(q.shape[1])]
        if len(names) != q.shape[1]:
            names = [f"joint_{h}" for h in range(q.shape[1])]
        _log_movement(
            rec,
            i,
            t=np.linspace(0.0, duration, len(q)),
            q=q,
            hand=hand,
            reference=reference,
            target=reference[-1],
            arm=arm,
            joint_names=names,
            info=info,
            notes=[],
            urdf=urdf,
        )
    return [i for i, _ in pairs]


# ------------------------------------------------------------------------------- view
def detect_kind(path: str | os.PathLike[str]) -> str:
    """Kind of a file: ``database``, ``primitives`` or ``reach`` (else DatabaseError)."""
    from primopt.database import SCHEMA as DB_SCHEMA
    from primopt.primitives import SCHEMA as P_SCHEMA

    path = Path(path)
    if not path.exists():
        raise DatabaseError(f"{path}: no such file")
    if not path.is_file():
        raise DatabaseError(f"{path}: not a file")
    if h5py.is_hdf5(path):
        try:
            with h5py.File(path, "r") as f:
                schema = f.attrs.get("schema")
        except OSError as error:
            raise DatabaseError(f"{path}: unreadable HDF5 file ({error})") from None
        schema = schema.decode() if isinstance(schema, bytes) else schema
        kinds = {DB_SCHEMA: "database", P_SCHEMA: "primitives"}
        if schema not in kinds:
            raise DatabaseError(
                f"{path}: an HDF5 file but not a primopt database or primitives file "
                f"(schema attribute {schema!r})"
            )
        return kinds[schema]
    read_reach_results(path)
    return "reach"


def _check_display() -> None:
    """Raise ViewerError when no graphical display is available (Linux/BSD)."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd")) and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ViewerError(
            "no display to open the Rerun viewer on (neither DISPLAY nor WAYLAND_DISPLAY is "
            "set): use --save OUT.rrd and open it with `rerun OUT.rrd` on a machine with a display"
        )


def _reach_arm(source: Path, model: object, tip_frame: str | None) -> Any:
    """The arm of reach results: ``model`` if given, else the one the results record."""
    from primopt.arm import ArmModel, ArmSpec

    if isinstance(model, ArmModel):
        return model
    if model is not None:
        return ArmModel.from_spec(str(model), tip_frame=tip_frame)
    results = read_reach_results(source)
    record = results[0].get("model") if results else None
    if not isinstance(record, dict):
        return ArmModel.bundled()  # results from before they recorded their arm: HRP-2's
    source_name = str(record.get("source", ""))
    try:
        spec = ArmSpec.resolve(
            source_name,
            tip_frame=record.get("tip_frame"),
            joints=None if record.get("joints") is None else tuple(record["joints"]),
            base_frame=record.get("base_frame"),
            locked=tuple((k, float(v)) for k, v in dict(record.get("locked") or {}).items()),
        )
    except (PrimoptError, TypeError, ValueError) as error:
        raise DatabaseError(
            f"{source}: its arm model {source_name!r} cannot be loaded ({error}); pass --model"
        ) from None
    if spec.sha256 != record.get("urdf_sha256"):
        raise DatabaseError(
            f"{source}: {source_name} is not the URDF the results were made with "
            f"(sha256 {spec.sha256[:12]}..., recorded {str(record.get('urdf_sha256'))[:12]}...); "
            f"pass --model"
        )
    return spec.load()


def view(
    path: str | os.PathLike[str],
    *,
    movements: str | list[int] | None = None,
    save: str | os.PathLike[str] | None = None,
    spawn: bool = False,
    model: str | Any | None = None,
    tip_frame: str | None = None,
    urdf: bool = True,
) -> Path | None:
    """Show a primopt file in Rerun: save it as an ``.rrd`` file or spawn the viewer.

    Parameters
    ----------
    path
        A primopt database, a primitives HDF5 file or a reach-result JSON file (detected).
    movements
        A selection (``"0-9,15"`` or a list of ints): plan indices of a database, primitive
        indices (0-based) of a primitives file, result positions of a reach file. Default all.
    save
        Write the recording to this ``.rrd`` file (atomically; replaces an existing one).
    spawn
        Start the Rerun viewer and stream the recording to it (needs a display).
    model, tip_frame
        Arm model of reach results: an ``ArmModel``, a bundled name or a URDF path; None for
        the model the results record (their ``model`` key).
    urdf
        Also animate the URDF frame tree of the arm when Rerun's URDF support loads it.

    Returns
    -------
    pathlib.Path or None
        The ``.rrd`` file written, or None when the viewer was spawned.

    Raises
    ------
    InputError
        Neither or both of ``save``/``spawn``, a ``save`` path not ending in ``.rrd`` or in
        a missing folder, a bad selection.
    DatabaseError
        A missing or foreign file.
    ViewerError
        ``spawn`` without a display, or the viewer could not be started.
    """
    import rerun as rr

    source = Path(path)
    if (save is None) == (not spawn):
        raise InputError("save/spawn", (save, spawn), "exactly one of save=OUT.rrd or spawn")
    out = None if save is None else Path(save)
    if out is not None:
        if out.suffix != ".rrd":
            raise InputError("save", str(out), "a file name ending in .rrd")
        if not out.parent.is_dir():
            raise InputError("save", str(out), "a file in an existing folder")
    kind = detect_kind(source)
    chosen = _selection(source, kind, movements)
    arm = None
    if kind == "reach":
        arm = _reach_arm(source, model, tip_frame)
    if spawn:
        _check_display()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))

    def fill() -> None:
        rec.send_recording_name(source.name)
        if kind == "database":
            log_database(source, rec, movements=chosen, urdf=urdf)
        elif kind == "primitives":
            log_primitives(source, rec, primitives=chosen)
        else:
            log_reach(source, rec, arm, results=chosen, urdf=urdf)

    if out is None:
        try:
            rec.spawn()
        except Exception as error:
            raise ViewerError(
                f"the Rerun viewer could not be started ({error}): use --save OUT.rrd instead"
            ) from None
        fill()
        rec.flush()
        return None
    from primopt.store import commit_file, tmp_name

    tmp = tmp_name(out)
    try:
        rec.save(tmp)
        fill()
        rec.flush()
        rec.disconnect()
        if not tmp.is_file():
            raise PrimoptError(f"{out}: Rerun wrote no recording")
        commit_file(tmp, out)
    except BaseException:
        try:
            rec.disconnect()
        finally:
            tmp.unlink(missing_ok=True)
        raise
    return out


def _selection(path: Path, kind: str, movements: str | list[int] | None) -> list[int] | None:
    """The items selected by ``movements`` (None: all), checked against the file."""
    if movements is None:
        return None
    if isinstance(movements, str):
        if kind == "database":
            from primopt.database import read_database

            n = len(read_database(path).plan)
        elif kind == "primitives":
            from primopt.primitives import load_primitives

            n = load_primitives(path).k_max
        else:
            n = len(read_reach_results(path))
        return parse_selection(movements, n)
    if not movements:
        raise InputError("movements", movements, "a non-empty selection")
    return list(movements)
