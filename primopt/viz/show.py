"""The entry point: :func:`view` shows a primopt file in Rerun (an ``.rrd`` file or a viewer).

:func:`view` takes a file, whose kind and arm :mod:`primopt.files` tells (primopt database,
primitives HDF5 file, reach-result JSON), or reach results in memory, logs it
(:mod:`primopt.viz.record`) into a ``rerun.RecordingStream("primopt")`` and saves it as an
``.rrd`` file (atomically: ``OUT.rrd.tmp`` then a rename, removed on any error) or spawns
the Rerun viewer. Imports rerun inside the functions.
May use: numpy, rerun, :mod:`primopt.files`, :mod:`primopt.arm`, :mod:`primopt.database`,
:mod:`primopt.errors`, :mod:`primopt.primitives`, :mod:`primopt.store`, the other
:mod:`primopt.viz` modules.
"""

from __future__ import annotations

import os
import sys
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from primopt.errors import InputError, PrimoptError, ViewerError
from primopt.files import KINDS as KINDS
from primopt.files import file_kind as detect_kind
from primopt.files import (
    is_in_memory,
    item_count,
    parse_selection,
    ranges,
    reach_arm,
    reach_results,
    read_reach_results,
)
from primopt.viz import record, style
from primopt.viz.balance import sight as sight_of
from primopt.viz.balance import standing, top_camera
from primopt.viz.entities import part
from primopt.viz.layout import EYE_DIRECTION, Shown, blueprint, check_layout, framed, view_aspect
from primopt.viz.record import MovementData
from primopt.viz.robot import (
    ground_height,
    human_body,
    log_body,
    log_scenery,
    place,
    side_placement,
)

if TYPE_CHECKING:
    import rerun as rr

    from primopt.arm import ArmModel

#: Application id of every primopt recording.
APPLICATION_ID = "primopt"
#: Movements a database or reach file shows when no selection is given (evenly spread).
MAX_SHOWN = 16
#: Farthest task ``--against`` compares with by default (target distance), m: a stored task
#: farther than this from the shown movement's is not the same task, and is refused.
MAX_DISTANCE_M = 0.05


@dataclass(frozen=True)
class _Source:
    """A file (or reach results in memory) to show: its kind, its name and its results."""

    kind: str
    name: str
    path: Path | None = None
    results: list[dict[str, Any]] | None = None  # reach results, read once


def _source(what: str | os.PathLike[str] | Any, title: str | None = None) -> _Source:
    """What :func:`view` shows: a file of any kind (:func:`detect_kind`) or results in memory."""
    if is_in_memory(what):
        return _Source("reach", title or "reach", None, reach_results(what))
    path = Path(what)
    kind = detect_kind(path)
    results = read_reach_results(path) if kind == "reach" else None
    return _Source(kind, title or path.name, path, results)


def _check_display() -> None:
    """Raise ViewerError when no graphical display is available (Linux/BSD)."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd")) and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ViewerError(
            "no display to open the Rerun viewer on (neither DISPLAY nor WAYLAND_DISPLAY is "
            "set): use --save OUT.rrd and open it with `rerun OUT.rrd` on a machine with a display"
        )


def view(
    path: str | os.PathLike[str] | Any,
    *,
    movements: str | list[int] | None = None,
    save: str | os.PathLike[str] | None = None,
    spawn: bool = False,
    model: str | Any | None = None,
    tip_frame: str | None = None,
    urdf: bool = True,
    layout: str | None = None,
    against: str | os.PathLike[str] | None = None,
    axes: bool = False,
    title: str | None = None,
    max_distance: float = MAX_DISTANCE_M,
) -> Path | None:
    """Show a primopt file in Rerun with its layout: save an ``.rrd`` file or spawn the viewer.

    Parameters
    ----------
    path
        A primopt database, a primitives HDF5 file or a reach-result JSON file (detected by
        content, :func:`primopt.files.file_kind`), or reach results in memory: a
        ``ReachResult``, a dict of ``ReachResult.to_dict()`` or a list of them.
    movements
        A selection (``"0-9,15"`` or a list of ints): plan indices of a database, primitive
        indices (0-based) of a primitives file, result positions of a reach file. Default:
        all, except that a database or reach file of more than :data:`MAX_SHOWN` movements
        shows :data:`MAX_SHOWN` of them, evenly spread (the info panel says how to pick others).
    save
        Write the recording to this ``.rrd`` file (atomically; replaces an existing one).
    spawn
        Start the Rerun viewer and stream the recording to it (needs a display).
    model, tip_frame
        Arm model of reach results: an ``ArmModel``, a bundled name or a URDF path; None for
        the model the results record (their ``model`` key).
    urdf
        Also animate the URDF frame tree of the arm when Rerun's URDF support loads it.
    layout
        ``single``, ``compare`` or ``overview`` (:mod:`primopt.viz.layout`); default
        ``compare`` with ``against``, ``overview`` for more than 4 movements, else ``single``.
    against
        A database or reach-result file: each shown movement is overlaid with the movement
        of this file with the nearest task (target, then start posture), under
        ``/against/{i}``.
    axes
        Draw the axes of the URDF link frames (hidden by default).
    title
        Name of the recording and of its info document (default: the file's name, or
        ``reach`` for results in memory).
    max_distance
        Farthest target distance, m, of a task ``against`` compares with (default
        :data:`MAX_DISTANCE_M`): a farther nearest task is refused (``InputError``). The
        distance of each match is in the titles of ``compare`` and beside the compared
        target in the 3D view.

    Returns
    -------
    pathlib.Path or None
        The ``.rrd`` file written, or None when the viewer was spawned.

    Raises
    ------
    InputError
        Neither or both of ``save``/``spawn``, a ``save`` path not ending in ``.rrd`` or in
        a missing folder, a bad selection or layout, ``against`` with a primitives file, a
        shown movement whose nearest task in ``against`` is farther than ``max_distance``.
    DatabaseError
        A missing or foreign file.
    ViewerError
        ``spawn`` without a display, or the viewer could not be started.
    """
    import rerun as rr

    if (save is None) == (not spawn):
        raise InputError("save/spawn", (save, spawn), "exactly one of save=OUT.rrd or spawn")
    out = None if save is None else Path(save)
    if out is not None:
        if out.suffix != ".rrd":
            raise InputError("save", str(out), "a file name ending in .rrd")
        if not out.parent.is_dir():
            raise InputError("save", str(out), "a file in an existing folder")
    check_layout(layout)
    if not (isinstance(max_distance, int | float) and max_distance > 0):
        raise InputError("max_distance", max_distance, "a distance > 0, m")
    source = _source(path, title)
    other = None if against is None else _source(against)
    if (other is not None and other.kind == "primitives") or (
        against is not None and source.kind == "primitives"
    ):
        raise InputError("against", str(against), "a database or reach file, shown with one")
    chosen = _selection(source, movements)
    arm = None
    shown_reach = source if source.kind == "reach" else other
    if shown_reach is not None and shown_reach.kind == "reach":
        where = str(shown_reach.path) if shown_reach.path is not None else shown_reach.name
        arm = reach_arm(shown_reach.results, where, model, tip_frame)
    if spawn:
        _check_display()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))

    def fill() -> None:
        rec.send_recording_name(source.name)
        if source.kind == "primitives":
            logged = record.log_primitives(source.path, rec, primitives=chosen)
            from primopt.primitives import load_primitives

            centered = bool(load_primitives(source.path).centered)
            shown = Shown(kind=source.kind, primitives=tuple(logged), centered=centered)
            _log_overview(rec, source, [], [], shown, None, [])
        else:
            shown = _log_movements(
                rec, source, chosen, arm, other, urdf=urdf, axes=axes, max_distance=max_distance
            )
        rec.send_blueprint(blueprint(shown, layout), make_active=True, make_default=True)

    if out is None:
        try:
            rec.spawn()
        except Exception as error:
            raise ViewerError(
                f"the Rerun viewer could not be started ({error}): use --save OUT.rrd instead"
            ) from error
        fill()
        rec.flush()
        return None
    return save_recording(rec, out, fill)


def save_recording(rec: rr.RecordingStream, out: Path, fill: Any) -> Path:
    """Save what ``fill()`` logs into ``rec`` as the ``.rrd`` file ``out``, atomically.

    The recording is kept in memory, then written to a temporary sibling (created
    exclusively: a link planted at the name is refused) and renamed onto ``out`` only when
    complete (:func:`primopt.store.write_bytes`); on any failure nothing is left and ``out``
    is untouched. A full disk or a file-size limit is one error naming ``out``, never Rerun's
    file-writer thread dying half-way.
    """
    from primopt.store import one_writer, write_bytes

    with one_writer(out):  # a second writer of ``out`` is refused, not mixed with this one
        memory = rec.memory_recording()
        try:
            fill()
            rec.flush()
            data = memory.drain_as_bytes()
        finally:
            rec.disconnect()
        if not data:
            raise PrimoptError(f"{out}: Rerun wrote no recording")
        write_bytes(out, data)
    return out


def _movements_of(
    source: _Source, chosen: list[int] | None, arm: ArmModel | None
) -> list[MovementData]:
    if source.kind == "database":
        return record.database_movements(source.path, chosen)
    label = str(source.path) if source.path is not None else "(in memory)"
    return record.reach_movements(source.results, arm, results=chosen, source=label)


def spread(stored: Sequence[int], count: int) -> list[int]:
    """``count`` items of ``stored`` evenly spread from the first to the last (all if fewer)."""
    if len(stored) <= count:
        return list(stored)
    picks = np.unique(np.round(np.linspace(0, len(stored) - 1, count)).astype(int))
    return [int(stored[p]) for p in picks]


def _stored(source: _Source) -> list[int]:
    if source.kind == "database":
        from primopt.database import read_database

        return read_database(source.path).index.tolist()
    return list(range(len(source.results)))


def match(m: MovementData, candidates: Sequence[MovementData]) -> tuple[int, float, float]:
    """The candidate with the nearest task to ``m``: (position, target distance m, q0 distance rad).

    Nearest target first; start postures (1 rad counts as 5 cm) break near-ties.
    """
    best, key = 0, np.inf
    for position, c in enumerate(candidates):
        dt = float(np.linalg.norm(np.asarray(c.target) - m.target))
        dq = float(np.linalg.norm(c.q0 - m.q0)) if c.q0.shape == m.q0.shape else np.inf
        score = dt + 0.05 * (dq if np.isfinite(dq) else 100.0)
        if score < key:
            best, key = position, score
    c = candidates[best]
    dq = float(np.linalg.norm(c.q0 - m.q0)) if c.q0.shape == m.q0.shape else float("nan")
    return best, float(np.linalg.norm(np.asarray(c.target) - m.target)), dq


def workspace(m: MovementData, *, every_sample: bool = False) -> np.ndarray:
    """Points (P, 3), m, the camera must see of movement ``m``.

    Its hand path, its target and its arm's joints at the start and the end (the hand path
    and target alone when no arm is drawn); ``every_sample``: the arm (shoulder to hand) at
    every sample, as the timeline shows it, and the minimum-jerk reference too.
    """
    points = [m.hand, m.target[None]]
    if every_sample:
        points.append(m.reference)
    if m.arm is not None and m.arm.n == m.q.shape[1]:
        from primopt.viz.robot import skeleton

        q = m.q if every_sample else m.q[[0, -1]]
        points.append(skeleton(m.arm, q[np.all(np.isfinite(q), axis=1)]).reshape(-1, 3))
    return np.vstack(points)


def camera(points: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A 3D camera (position, look target), m, that sees ``points`` (P, 3) from front right.

    Looks at the centre of the points' bounding box from the direction (1, -1, 0.6) (x
    forward, y left, z up: in front of the arm, on its right side, a little above), from
    1.3 times the box's diagonal (at least 0.4 m): the arm's workspace fills the view.
    """
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2
    distance = max(0.4, 1.3 * float(np.linalg.norm(high - low)))
    direction = np.array(EYE_DIRECTION) / np.linalg.norm(EYE_DIRECTION)
    position = centre + distance * direction
    return tuple(float(v) for v in position), tuple(float(v) for v in centre)


def _against_label(source: _Source) -> str:
    if source.kind == "reach":
        return "result"
    from primopt.database import read_database

    recorded = read_database(source.path).attrs.get("source") == "recorded"
    return "recorded" if recorded else "optimal"


def _log_movements(
    rec: rr.RecordingStream,
    source: _Source,
    chosen: list[int] | None,
    arm: ArmModel | None,
    against: _Source | None,
    *,
    urdf: bool,
    axes: bool,
    max_distance: float = MAX_DISTANCE_M,
) -> Shown:
    """Log the movements (and their compared movements) of a database or reach file.

    Raises InputError when the nearest task of ``against`` to a shown movement's is farther
    than ``max_distance`` (target distance, m).
    """
    notes = []
    if chosen is None:
        stored = _stored(source)
        if len(stored) > MAX_SHOWN:
            chosen = spread(stored, MAX_SHOWN)
            notes.append(
                f"showing {len(chosen)} of {len(stored)} movements, evenly spread "
                f"({ranges(chosen)}); pick others with `primopt view {source.name} "
                f"--movements 0-9,15` (or `view(..., movements=...)`)"
            )
    items = _movements_of(source, chosen, arm)
    for note in notes:
        warnings.warn(note, RuntimeWarning, stacklevel=3)
    lowest = min(float(np.min(np.r_[m.hand[:, 2], m.reference[:, 2]])) for m in items)
    log_scenery(rec, items[0].arm.name if items[0].arm is not None else None)
    if source.kind == "reach":
        record.log_reach_obstacles(rec, source.results)
    balance = {}  # movement -> (its robot standing, the balance logged)
    for position, m in enumerate(items):
        rgb = style.colour(position)
        paths = record.log_movement(rec, m, rgb=rgb, urdf=urdf, axes=axes, faded=position > 0)
        if paths is not None:
            balance[m.index] = (standing(m.arm), paths)
    placements = _place_people(rec, items)
    pairs = []
    compared: dict[int, MovementData] = {}
    if against is not None:
        candidates = _movements_of(against, None, arm)
        label = _against_label(against)
        for position, m in enumerate(items):
            best, dt, dq = match(m, candidates)
            c = candidates[best]
            if dt > max_distance:
                # not the same task: a comparison the user would misread
                raise InputError(
                    "--against",
                    f"{against.name}: its nearest task to {m.name.partition(':')[0]} is "
                    f"{1e3 * dt:.1f} mm away",
                    f"a task within --max-distance {1e3 * max_distance:g} mm (raise it to "
                    "compare anyway)",
                )
            what = "plan index" if against.kind == "database" else "result"
            info = {
                f"compared with movement {m.index} of": source.name,
                "matched": f"{what} {c.index} of {against.name}",
                "target distance (m)": dt,
                "start posture distance (rad)": dq,
                **c.info,
            }
            shown_c = replace(c, index=m.index, info=info)
            record.log_movement(
                rec,
                shown_c,
                rgb=style.tint(style.colour(position)),
                root="/against",
                label=label,
                urdf=False,
                faded=True,
                compared=True,
            )
            log_distance(rec, f"/against/{m.index}/task_distance", c.target, dt, label)
            pairs.append((m.index, c.index, dt, dq))
            compared[m.index] = c
    joints = tuple(part(name) for name in items[0].joint_names)
    bodies = [sight_of(balance[m.index][0], m.q[[0, -1]]) for m in items if m.index in balance]
    points = np.vstack(
        [
            np.zeros((1, 3)),
            *(place(workspace(m), placements.get(m.index)) for m in items),
            *bodies,
        ]
    )
    sight = [
        np.zeros((1, 3)),
        *(place(workspace(m, every_sample=True), placements.get(m.index)) for m in items),
        *(workspace(c, every_sample=True) for c in compared.values()),
        *bodies,
    ]
    ground_z = ground_height(items[0].arm.name if items[0].arm else None, lowest)
    if balance:  # a standing robot: the grid on the soles' plane
        first = next(iter(balance.values()))[0].support
        ground_z = float(first.origin[2])
    eye = camera(points)
    if balance:  # a whole robot: framed for the narrower 3D view (overview: half the width)
        eye = framed(points, view_aspect(0.5, 1.0))
    shown = Shown(
        kind=source.kind,
        movements=tuple(m.index for m in items),
        joints=joints,
        against=tuple(i for i, *_ in pairs),
        ground_z=ground_z,
        eye=eye,
        angles=tuple(_angles(m, compared.get(m.index)) for m in items),
        titles=tuple((m.index, m.name) for m in items),
        reach=tuple(m.index for m in items if m.coefficients is not None),
        distances=tuple((i, dt) for i, _, dt, _ in pairs),
        sight=tuple(map(tuple, np.vstack(sight).round(4).tolist())),
        balance=tuple((i, top_camera(*pair)) for i, pair in balance.items()),
    )
    _log_overview(rec, source, items, notes, shown, against, pairs)
    record.log_joint_key(rec, "/joint_key", items[0].joint_names)
    return shown


def _place_people(rec: rr.RecordingStream, items: Sequence[MovementData]) -> dict[int, Any]:
    """A recorded (human) database: the body drawn, each arm placed at its own shoulder.

    The body (:func:`primopt.viz.robot.human_body`) of the first shown movement's model is
    drawn; a left arm's movement is mirrored back and moved to the left shoulder by a
    ``Transform3D`` on ``/movement/{i}`` (:func:`primopt.viz.robot.side_placement`).
    Returns the placement of each movement moved (none for other databases).
    """
    import rerun as rr

    people = [m for m in items if m.info.get("source") == "recorded" and m.arm is not None]
    if not people:
        return {}
    body = human_body(people[0].arm)
    log_body(rec, body)
    out = {}
    for m in people:
        if str(m.info.get("label arm")) == "left":
            translation, matrix = out[m.index] = side_placement("left", human_body(m.arm))
            rec.log(
                f"/movement/{m.index}",
                rr.Transform3D(translation=translation, mat3x3=matrix),
                static=True,
            )
    return out


def log_distance(
    rec: rr.RecordingStream, entity: str, target: np.ndarray, distance: float, label: str
) -> None:
    """Label the compared target (3,) m in the 3D view with its task's ``distance``, m."""
    import rerun as rr

    text = f"{label} task {1e3 * distance:.1f} mm away"
    rec.log(
        entity,
        rr.Points3D(
            [target], radii=0.001, colors=[style.REFERENCE], labels=[text], show_labels=True
        ),
        static=True,
    )


def _angles(m: MovementData, c: MovementData | None) -> tuple[int, float, float]:
    """(index, lowest, highest) joint angle of ``m`` and its compared movement ``c``, rad."""
    q = m.q if c is None else np.r_[m.q.ravel(), c.q.ravel()]
    return m.index, float(np.nanmin(q)), float(np.nanmax(q))


def _log_overview(
    rec: rr.RecordingStream,
    source: _Source,
    items: Sequence[MovementData],
    notes: Sequence[str],
    shown: Shown,
    against: _Source | None,
    pairs: Sequence[tuple[int, int, float, float]],
) -> None:
    """The ``/info`` document: the file, what is shown and how to show other things."""
    import rerun as rr

    lines = [f"# {source.name} ({source.kind})", ""]
    if source.kind == "primitives":
        lines.append(f"- **shown**: primitives {ranges(shown.primitives)}")
    else:
        lines += [
            f"- **shown**: {len(items)} movement(s): {ranges([m.index for m in items])}",
            "- **layout**: `--layout single|compare|overview` (`view(..., layout=)`)",
        ]
    if against is not None:
        lines.append(f"- **compared with**: {against.name} (light colours, `/against/`)")
    lines += ["", *(f"> {note}" for note in notes), ""]
    if items:
        lines += [
            "| movement | colour | status | T (s) | target (m) | error (mm) |",
            "|---|---|---|---|---|---|",
        ]
        for position, m in enumerate(items):
            error = m.info.get("final error (m)")
            error = f"{1e3 * float(error):.3g}" if isinstance(error, int | float) else "-"
            target = ", ".join(f"{v:.3f}" for v in m.target)
            lines.append(
                f"| {m.index} | {style.hex_colour(style.colour(position))} | {m.status} "
                f"| {m.t[-1] - m.t[0]:.3g} | {target} | {error} |"
            )
    if pairs:
        lines += ["", "| movement | compared with | target distance (mm) | q0 distance (rad) |"]
        lines.append("|---|---|---|---|")
        lines += [f"| {i} | {j} | {1e3 * dt:.3g} | {dq:.3f} |" for i, j, dt, dq in pairs]
    text = "\n".join(lines) + "\n"
    rec.log("/info", rr.TextDocument(text, media_type="text/markdown"), static=True)


def _selection(source: _Source, movements: str | list[int] | None) -> list[int] | None:
    """The items selected by ``movements`` (None: all), checked against the file."""
    if movements is None:
        return None
    if isinstance(movements, str):
        if source.results is not None:
            n = len(source.results)
        else:
            n = item_count(source.path, source.kind)
        return parse_selection(movements, n)
    if not movements:
        raise InputError("movements", movements, "a non-empty selection")
    return list(movements)
