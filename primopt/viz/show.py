"""The entry point: :func:`view` shows a primopt file in Rerun (an ``.rrd`` file or a viewer).

:func:`view` detects the kind of a file (primopt database, primitives HDF5 file, reach-result
JSON), logs it (:mod:`primopt.viz.record`) into a ``rerun.RecordingStream("primopt")`` and
saves it as an ``.rrd`` file (atomically: ``OUT.rrd.tmp`` then a rename, removed on any
error) or spawns the Rerun viewer. Imports rerun inside the functions.
"""

from __future__ import annotations

import os
import sys
import uuid
from pathlib import Path

import h5py

from primopt.errors import DatabaseError, InputError, PrimoptError
from primopt.viz import record
from primopt.viz.selection import parse_selection

#: Application id of every primopt recording.
APPLICATION_ID = "primopt"
#: Kinds of files :func:`view` shows.
KINDS = ("database", "primitives", "reach")


class ViewerError(PrimoptError):
    """The Rerun viewer cannot be started here (no display, or the spawn failed)."""

    exit_code = 2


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
    record.read_reach_results(path)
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


def view(
    path: str | os.PathLike[str],
    *,
    movements: str | list[int] | None = None,
    save: str | os.PathLike[str] | None = None,
    spawn: bool = False,
    model: str = "hrp2",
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
        Arm model of reach results (a bundled name or a URDF path).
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
        from primopt.arm import ArmModel

        arm = ArmModel.from_spec(model, tip_frame=tip_frame)
    if spawn:
        _check_display()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))

    def fill() -> None:
        rec.send_recording_name(source.name)
        if kind == "database":
            record.log_database(source, rec, movements=chosen, urdf=urdf)
        elif kind == "primitives":
            record.log_primitives(source, rec, primitives=chosen)
        else:
            record.log_reach(source, rec, arm, results=chosen, urdf=urdf)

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
    from primopt.database import commit_file

    tmp = out.with_name(out.name + ".tmp")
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
            n = len(record.read_reach_results(path))
        return parse_selection(movements, n)
    if not movements:
        raise InputError("movements", movements, "a non-empty selection")
    return list(movements)
