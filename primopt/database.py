"""Movement databases: one self-describing, versioned, crash-safe HDF5 file per database.

A database file ``PATH`` holds its root attributes (schema, versions, model identity, sample
count, parameters as JSON), the ``plan`` of the build and the ``movements`` finished so far,
converged or failed (the ``status``/``converged`` columns tell which). The layout is
documented in ``docs/hdf5_layout.md``. No pickle and no Python class names are stored.

Crash safety
------------
Plain HDF5 is not safe against being killed mid-write, so ``PATH`` is never modified in
place. It is only replaced atomically: a checkpoint appends to a copy of it, writes the
copy to ``PATH.tmp``, fsyncs it, ``os.replace``-s it onto ``PATH`` and fsyncs the directory.
HDF5 builds every file in memory and :func:`primopt.store.write_bytes` writes the bytes: a
full disk or a file-size limit is one error naming the file, never HDF5 failing half-way
(a cascade of errors, then a crash). Between
checkpoints every finished movement goes into the journal directory ``PATH.journal/`` as
one small HDF5 file ``<index>.h5``, written the same way (``<index>.h5.tmp``, fsync, rename,
fsync), and :meth:`DatabaseWriter.write` returns after that rename: a movement is durable
once ``write`` returns and a SIGKILL at any moment loses at most the movement in flight.
A checkpoint runs every ``checkpoint_every`` movements or ``checkpoint_s`` seconds (checked
after each write) and at close; it deletes the journal entries it merged. An entry that is
also in ``PATH`` (a crash between the replace and the deletion) is ignored, ``PATH`` wins.
:func:`read_database` and :meth:`DatabaseWriter.resume` include unmerged journal entries;
the journal must therefore travel with the file until the writer is closed. Files ending
in ``.tmp`` are leftovers of a crash: they are never read and are overwritten or deleted.
One writer at a time holds an exclusive ``flock`` on the journal directory (POSIX only).
The generic machinery (fsync, atomic commit, locks) lives in :mod:`primopt.store`.
May use: numpy, h5py, :mod:`primopt.errors`, :mod:`primopt.movement`, :mod:`primopt.plan`,
:mod:`primopt.store`, :mod:`primopt.jsonsafe`, :mod:`primopt.recorded` (the joint convention),
:mod:`primopt` (the version).
"""

from __future__ import annotations

import io
import json
import os
import re
import time
import warnings
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import h5py
import numpy as np

from primopt import __version__
from primopt.errors import DatabaseError, InputError
from primopt.jsonsafe import loads
from primopt.movement import Movement, Task
from primopt.plan import PLAN_ARRAYS as _PLAN_ARRAYS
from primopt.plan import SEQUENCES as SEQUENCES
from primopt.plan import Plan
from primopt.recorded import convention_refusal
from primopt.store import fsync as _fsync
from primopt.store import (
    journal_dir,
    lock_folder,
    remove_leftover,
    write_bytes,
)

SCHEMA = "primopt-database"
#: Version 2 records the arm once, under ``params.arm``; version 1 files still read
#: (:func:`upgrade_params`).
SCHEMA_VERSION = 2
#: The arm's fields that schema-1 databases also wrote at the top of ``params``.
ARM_FIELDS = ("tip_frame", "joints", "gravity", "rest_posture")
SOURCES = ("synthesized", "recorded")
#: Caller attributes that identify a database: required by create, compared by resume.
IDENTITY_ATTRS = ("source", "model_name", "model_sha256")
#: Largest sample count J of a movement (a bound on memory: a movement row is ~60 J floats).
MAX_SAMPLES = 100_000
#: Columns that must be finite in every converged movement (read_database checks them).
FINITE_COLUMNS = ("q", "qd", "hand", "t", "q0", "target", "duration")
_RESERVED_ATTRS = frozenset(
    {"schema", "schema_version", "primopt_version", "samples", "n_joints", "created_utc", "params"}
)
_STR = h5py.string_dtype("utf-8")
_ENTRY = re.compile(r"(\d+)\.h5")
_Columns = dict[str, tuple[tuple[int, ...], Any]]
#: Status of a recorded (measured) movement; such a row is stored as usable (converged).
RECORDED_STATUS = "recorded"
#: Kinds of the optional per-movement label columns: str (UTF-8) or float (float64).
LABEL_KINDS = {"str": _STR, "float": np.float64}
_LABEL_PREFIX = "labels/"

_Scalar = str | bool | int | float


def _label_kinds(name: str, labels: Mapping[str, str] | None) -> dict[str, str]:
    """Check label columns ``{key: "str" | "float"}``; keys are plain names (no ``/``)."""
    checked: dict[str, str] = {}
    for key, kind in (labels or {}).items():
        if not (isinstance(key, str) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key)):
            raise InputError(f"{name} key", key, "an identifier (letters, digits, _)")
        if kind not in LABEL_KINDS:
            raise InputError(f"{name}[{key!r}]", kind, f"one of {', '.join(LABEL_KINDS)}")
        checked[key] = kind
    return checked


def _columns(n_joints: int, samples: int, labels: Mapping[str, str] | None = None) -> _Columns:
    """Columns of the ``movements`` group: name -> (shape of one movement's row, dtype).

    Label columns (``{key: "str" | "float"}``) are named ``labels/<key>``.
    """
    n, j, f, i = n_joints, samples, np.float64, np.int64
    kinds = (labels or {}).items()
    extra = {f"{_LABEL_PREFIX}{key}": ((), LABEL_KINDS[kind]) for key, kind in kinds}
    return extra | {
        "index": ((), i),
        "q": ((n, j), f),
        "qd": ((n, j), f),
        "u": ((2 * n, j), f),
        "force": ((2 * n, j), f),
        "hand": ((3, j), f),
        "t": ((j,), f),
        "q0": ((n,), f),
        "target": ((3,), f),
        "duration": ((), f),
        "start_index": ((), i),
        "target_index": ((), i),
        "status": ((), _STR),
        "converged": ((), np.bool_),
        "iterations": ((), i),
        "cost": ((), f),
        "solve_s": ((), f),
        "final_error_m": ((), f),
    }


def _stored_labels(f: h5py.File) -> dict[str, str]:
    """Label columns ``{key: kind}`` of an open database (empty if it has none)."""
    group = f["movements"].get("labels")
    if group is None:
        return {}
    return {
        key: "str" if h5py.check_string_dtype(group[key].dtype) is not None else "float"
        for key in group
    }


@dataclass(frozen=True, eq=False)
class Database:
    """A database read back: attributes, parameters, plan and the m stored movements.

    The movement arrays are sorted by plan index; record k is movement ``index[k]`` of the
    plan. n joints, J samples per movement.

    Attributes
    ----------
    attrs
        Root attributes (schema, schema_version, primopt_version, source, model_name,
        model_sha256, samples, n_joints, created_utc and any extra caller attribute).
    params
        Every model/OCP parameter, as given at creation (JSON-normalized: tuples -> lists),
        in the current schema's form (:func:`upgrade_params`: the arm once, in ``arm``).
    plan
        The build's plan.
    index
        Plan index of each record, shape (m,), int.
    q, qd
        Joint angles and velocities, shape (m, n, J), rad and rad/s.
    u, force
        Muscle commands and forces, shape (m, 2n, J).
    hand
        Hand positions, shape (m, 3, J), m.
    t
        Sample times, shape (m, J), s.
    q0, target, duration
        Task start postures (m, n) rad, hand targets (m, 3) m and durations (m,) s.
    start_index, target_index
        Task grid indices, shape (m,), int.
    status
        Solver return statuses, shape (m,), str.
    converged
        Whether each movement converged, shape (m,), bool (the mask of usable records).
    iterations, cost, solve_s, final_error_m
        Solver iterations, cost, wall-clock solve time (s) and final hand error (m), (m,).
    labels
        Optional per-movement label columns by key, shape (m,) each, str or float (e.g. the
        participant and trial of a recorded movement); empty when the database has none.
    """

    attrs: dict[str, Any]
    params: dict[str, Any]
    plan: Plan
    index: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    force: np.ndarray
    hand: np.ndarray
    t: np.ndarray
    q0: np.ndarray
    target: np.ndarray
    duration: np.ndarray
    start_index: np.ndarray
    target_index: np.ndarray
    status: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    cost: np.ndarray
    solve_s: np.ndarray
    final_error_m: np.ndarray
    labels: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def movements(self) -> int:
        """Number m of stored movements."""
        return int(self.index.size)

    def movement(self, k: int) -> Movement:
        """Rebuild record ``k`` (0 <= k < m, plan-index order) as a :class:`Movement`."""
        if not 0 <= k < self.movements:
            raise InputError("k", k, f"a record number in [0, {self.movements})")
        task = Task(
            q0=self.q0[k].copy(),
            target=self.target[k].copy(),
            duration=float(self.duration[k]),
            start_index=int(self.start_index[k]),
            target_index=int(self.target_index[k]),
        )
        return Movement(
            task=task,
            t=self.t[k].copy(),
            q=self.q[k].T.copy(),
            qd=self.qd[k].T.copy(),
            u=self.u[k].T.copy(),
            force=self.force[k].T.copy(),
            hand=self.hand[k].T.copy(),
            status=str(self.status[k]),
            iterations=int(self.iterations[k]),
            cost=float(self.cost[k]),
            solve_s=float(self.solve_s[k]),
            final_error_m=float(self.final_error_m[k]),
        )


def _is_int(value: object) -> bool:
    """Whether ``value`` is an integer (Python or numpy, not bool)."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    """Whether ``value`` is a real number (int or float, not bool; nan allowed)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def _py(value: Any) -> Any:
    """Return an HDF5 attribute value as a plain Python value."""
    return value.item() if isinstance(value, np.generic) else value


def _json_default(value: Any) -> Any:
    """Make numpy scalars and arrays JSON-serializable."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-serializable")


def _params_tree(params: Mapping[str, Any]) -> dict[str, Any]:
    """``params`` normalized through JSON (what the file stores and resume compares)."""
    if not isinstance(params, Mapping):
        raise InputError("params", params, "a dict of model/OCP parameters")
    try:
        text = json.dumps(dict(params), sort_keys=True, default=_json_default)
    except (TypeError, ValueError) as error:
        raise InputError("params", params, f"JSON-serializable values ({error})") from error
    return json.loads(text)


def _flatten(tree: Any, prefix: str) -> dict[str, str]:
    """Leaves of a JSON tree as ``{dotted.key: JSON text of the leaf}``."""
    if isinstance(tree, dict) and tree:
        flat: dict[str, str] = {}
        for key, value in tree.items():
            flat.update(_flatten(value, f"{prefix}.{key}"))
        return flat
    return {prefix: json.dumps(tree)}


def _caller_attrs(attrs: Mapping[str, Any]) -> dict[str, _Scalar]:
    """Check the caller's root attributes: identity keys present, none reserved, scalars."""
    missing = [key for key in IDENTITY_ATTRS if key not in attrs]
    if missing:
        raise InputError("attrs", sorted(attrs), f"a dict with keys {', '.join(IDENTITY_ATTRS)}")
    reserved = sorted(_RESERVED_ATTRS & set(attrs))
    if reserved:
        raise InputError("attrs", reserved, "no key primopt writes itself")
    if attrs["source"] not in SOURCES:
        raise InputError("attrs['source']", attrs["source"], f"one of {', '.join(SOURCES)}")
    checked: dict[str, _Scalar] = {}
    for key, value in attrs.items():
        value = _py(value)
        if not isinstance(value, _Scalar) or (key in IDENTITY_ATTRS and not isinstance(value, str)):
            raise InputError(f"attrs[{key!r}]", value, "a str (str/int/float/bool for extras)")
        checked[str(key)] = value
    return checked


def _plan_differences(stored: Plan, given: Plan) -> list[str]:
    """One ``plan.<field>: file has ..., given ...`` line per field that differs."""
    lines = []
    for name in (f.name for f in fields(Plan)):
        a, b = getattr(stored, name), getattr(given, name)
        if isinstance(a, str):
            if a != b:
                lines.append(f"plan.{name}: file has {a!r}, given {b!r}")
        elif a.shape != b.shape:
            lines.append(f"plan.{name}: file has shape {a.shape}, given {b.shape}")
        elif not np.array_equal(a, b):
            at = tuple(int(k) for k in np.argwhere(a != b)[0])
            lines.append(f"plan.{name}: file has {a[at]!r} at {list(at)}, given {b[at]!r}")
    return lines


def write_atomically(
    path: Path, fill: Callable[[h5py.File], None], *, replace: bool = True
) -> None:
    """Write a new HDF5 file with ``fill`` under ``path``'s tmp name, then commit it.

    ``replace=False``: never overwrite an existing ``path`` (see :func:`store.commit_file`).
    """
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:  # in memory: only write_bytes meets the disk
        fill(f)
    write_bytes(path, buffer.getbuffer(), replace=replace)


@contextmanager
def _corrupt_as_error(path: Path) -> Iterator[None]:
    """Turn errors raised by reading a malformed file into :class:`DatabaseError`."""
    try:
        yield
    except (OSError, KeyError, ValueError, TypeError) as error:
        raise DatabaseError(f"{path}: corrupt primopt database file ({error})") from error


def open_hdf5(path: Path, what: str) -> h5py.File:
    """Open ``path`` read-only; a missing or non-HDF5 file is a :class:`DatabaseError`.

    ``what`` names the expected kind of file in the message ("database", "primitives").
    """
    if path.is_dir():
        raise DatabaseError(f"{path}: is a folder, expected a {what} file")
    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        # no cause to keep: the message names the missing file
        raise DatabaseError(f"{path}: no such {what} file") from None
    except OSError as error:
        # HDF5's own message may span lines and dump its internals: keep the first line
        reason = str(error).splitlines()[0][:200] if str(error) else "unreadable"
        raise DatabaseError(f"{path}: not an HDF5 file or unreadable ({reason})") from error


def _open(path: Path) -> h5py.File:
    """Open ``path`` read-only after checking it is a primopt database this version reads."""
    f = open_hdf5(path, "database")
    schema, version = _py(f.attrs.get("schema")), _py(f.attrs.get("schema_version"))
    if schema != SCHEMA:
        f.close()
        raise DatabaseError(f"{path}: not a primopt database (schema attribute {schema!r})")
    if not isinstance(version, int) or not 1 <= version <= SCHEMA_VERSION:
        f.close()
        raise DatabaseError(
            f"{path}: schema_version {version!r} is not readable by primopt {__version__} "
            f"(reads 1 to {SCHEMA_VERSION}); upgrade primopt"
        )
    return f


def _header(f: h5py.File) -> tuple[dict[str, Any], dict[str, Any], Plan]:
    """Root attributes (without ``params``), parameters and plan of an open database."""
    attrs = {key: _py(value) for key, value in f.attrs.items() if key != "params"}
    group = f["plan"]
    plan = Plan(str(group.attrs["sequence"]), *(group[name][()] for name in _PLAN_ARRAYS))
    samples, n_joints = attrs.get("samples"), attrs.get("n_joints")
    if not (_is_int(samples) and 2 <= samples <= MAX_SAMPLES):
        raise ValueError(
            f"samples attribute is {samples!r}, expected an integer in [2, {MAX_SAMPLES}]"
        )
    if not (_is_int(n_joints) and n_joints == plan.rest_posture.size):
        raise ValueError(
            f"n_joints attribute is {n_joints!r}, expected {plan.rest_posture.size} (the plan's)"
        )
    try:
        params = loads(f.attrs["params"])  # depth-bounded: a file's JSON never overflows the stack
    except ValueError as error:
        raise ValueError(f"params attribute is not readable JSON ({error})") from error
    if not isinstance(params, dict):
        raise ValueError(f"params attribute is a JSON {type(params).__name__}, expected an object")
    params = upgrade_params(params, attrs.get("schema_version"))
    return attrs, params, plan


def upgrade_params(params: dict[str, Any], version: object) -> dict[str, Any]:
    """The ``params`` of a database of schema ``version`` in the form the current one writes.

    Schema 1 wrote the arm's ``tip_frame``, ``joints``, ``gravity`` and ``rest_posture`` both
    at the top of ``params`` and under ``params.arm``; schema 2 writes them once, under
    ``params.arm``, and a top-level ``rest_posture`` only when the muscle gains were scaled
    at another posture than the arm's rest posture. A schema-1 file without ``params.arm``
    (written before the arm travelled with the data) keeps them: they are its arm's only
    record. The result is a new dict; ``params`` is left as it is.
    """
    arm = params.get("arm")
    if version != 1 or not isinstance(arm, dict):
        return dict(params)
    out = {k: v for k, v in params.items() if k not in ARM_FIELDS}
    if params.get("rest_posture") not in (None, arm.get("rest_posture")):
        out["rest_posture"] = params["rest_posture"]
    return out


def _load(dataset: h5py.Dataset) -> np.ndarray:
    """Whole dataset as a numpy array, variable-length strings decoded to ``str``."""
    if h5py.check_string_dtype(dataset.dtype) is not None:
        return np.asarray(dataset.asstr()[()], dtype=np.str_)
    return np.asarray(dataset[()])


def _journal_entries(journal: Path) -> dict[int, Path]:
    """Return the committed journal entries by plan index (temporary files excluded).

    A journal that is a symbolic link is refused: its entries would be read from elsewhere.
    """
    if journal.is_symlink():
        raise DatabaseError(f"{journal}: is a symbolic link, not a journal folder; not followed")
    if not journal.is_dir():
        return {}
    entries = (_ENTRY.fullmatch(p.name) for p in journal.iterdir())
    return {int(m.group(1)): journal / m.group(0) for m in entries if m}


def _read_entry(path: Path, columns: _Columns) -> dict[str, Any] | None:
    """Row of journal entry ``path`` (0-d columns as scalars), checked against ``columns``.

    None, with a warning, for an entry that holds another movement than its name says: it is
    never used (the movement it is named after counts as not stored; a resume solves it).
    """
    with _corrupt_as_error(path), h5py.File(path, "r") as f:
        row = {name: _load(f[name])[()] for name in columns}
    for name, (shape, _) in columns.items():
        if np.shape(row[name]) != shape:
            raise DatabaseError(f"{path}: {name} has shape {np.shape(row[name])}, not {shape}")
    if f"{int(row['index']):08d}.h5" != path.name:
        warnings.warn(
            f"{path}: holds movement {int(row['index'])}, not the one its name says; not read",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    return row


def _stack(rows: list[dict[str, Any]], name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    """Column ``name`` of ``rows`` stacked into an array of shape (len(rows), *shape)."""
    return np.array([row[name] for row in rows], dtype=dtype).reshape(len(rows), *shape)


def _init_file(
    f: h5py.File, *, plan: Plan, attrs: dict[str, Any], params: dict[str, Any], columns: _Columns
) -> None:
    """Fill a new database file: root attributes, ``params``, ``plan``, empty ``movements``."""
    f.attrs.update(attrs)
    f.attrs["params"] = json.dumps(params, sort_keys=True)
    group = f.create_group("params")
    for key, value in params.items():
        if isinstance(value, _Scalar):
            group.attrs[key] = value
    group = f.create_group("plan")
    group.attrs["sequence"] = plan.sequence
    for name in _PLAN_ARRAYS:
        group.create_dataset(name, data=getattr(plan, name))
    group = f.create_group("movements")
    for name, (shape, dtype) in columns.items():
        rows = max(1, min(1024, 2**18 // (8 * int(np.prod(shape)))))
        group.create_dataset(
            name, (0, *shape), dtype=dtype, maxshape=(None, *shape), chunks=(rows, *shape)
        )


def _write_row(row: dict[str, Any], columns: _Columns, f: h5py.File) -> None:
    """Fill a journal entry file with ``row``, one dataset per column."""
    for name, (_, dtype) in columns.items():
        f.create_dataset(name, data=row[name], dtype=dtype)


def _shaped(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of ``shape`` or :class:`InputError` naming ``name``."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise InputError(name, arr.shape, f"shape {shape}")
    return arr


class DatabaseWriter:
    """Stores finished movements durably in a database; make one with create or resume.

    Parameters
    ----------
    path
        The database file.
    plan
        The plan stored in the file.
    samples, n_joints
        J and n of the stored movements.
    checkpoint_every, checkpoint_s
        Merge the journal into ``path`` after this many writes or this many seconds.
    labels
        Label columns ``{key: "str" | "float"}`` every :meth:`write` must fill.
    """

    def __init__(
        self,
        path: Path,
        *,
        plan: Plan,
        samples: int,
        n_joints: int,
        checkpoint_every: int,
        checkpoint_s: float,
        labels: Mapping[str, str] | None = None,
    ) -> None:
        if not (_is_int(checkpoint_every) and checkpoint_every >= 1 and checkpoint_s >= 0.0):
            raise InputError(
                "checkpoint_every/checkpoint_s",
                (checkpoint_every, checkpoint_s),
                "a count >= 1 and seconds >= 0",
            )
        self.path = path
        self.plan = plan
        self.samples = samples
        self.n_joints = n_joints
        self._journal = journal_dir(path)
        self.labels = dict(labels or {})
        self._columns = _columns(n_joints, samples, self.labels)
        self._every = checkpoint_every
        self._seconds = checkpoint_s
        self._lock: int | None = lock_folder(self._journal)
        self._final: dict[int, np.ndarray] = {}
        self._failed: dict[int, str] = {}  # stored movements that did not converge
        self._merged: set[int] = set()
        self._unmerged = 0
        self._last = time.monotonic()

    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str],
        *,
        plan: Plan,
        attrs: Mapping[str, Any],
        params: Mapping[str, Any],
        samples: int,
        n_joints: int,
        checkpoint_every: int = 50,
        checkpoint_s: float = 30.0,
        labels: Mapping[str, str] | None = None,
    ) -> DatabaseWriter:
        """Create a new database holding ``plan`` and no movement yet; refuse existing files.

        Parameters
        ----------
        path
            The database file to create; it exists (committed) when this returns.
        plan
            What the build intends to do.
        attrs
            Root attributes: ``source`` ("synthesized" or "recorded"), ``model_name`` and
            ``model_sha256`` (str), plus optional extra str/int/float/bool attributes.
        params
            Every model/OCP parameter, a JSON-serializable (nested) dict.
        samples, n_joints
            J samples per movement and n joints (``n_joints == plan.rest_posture.size``).
        checkpoint_every, checkpoint_s
            Merge the journal into the file after this many writes or seconds.
        labels
            Optional per-movement label columns ``{key: "str" | "float"}``, stored as
            ``movements/labels/<key>``; every :meth:`write` then gives one value per key.
        """
        path = Path(path)
        caller, tree = _caller_attrs(attrs), _params_tree(params)
        kinds = _label_kinds("labels", labels)
        if not (_is_int(samples) and samples >= 2):
            raise InputError("samples", samples, "an integer >= 2")
        if not (_is_int(n_joints) and n_joints == plan.rest_posture.size):
            raise InputError("n_joints", n_joints, f"{plan.rest_posture.size}, the plan's")
        exists = f"{path}: already exists; pass resume to continue it or pick another name"
        if path.exists():
            raise DatabaseError(exists)
        writer = cls(
            path,
            plan=plan,
            samples=int(samples),
            n_joints=int(n_joints),
            checkpoint_every=checkpoint_every,
            checkpoint_s=checkpoint_s,
            labels=kinds,
        )
        try:
            if path.exists():
                raise DatabaseError(exists)
            if _journal_entries(writer._journal):
                raise DatabaseError(
                    f"{writer._journal}: holds movements of a database that is gone; "
                    "remove it or pick another name"
                )
            writer._remove_tmp_files()
            attrs = {
                "schema": SCHEMA,
                "schema_version": SCHEMA_VERSION,
                "primopt_version": __version__,
                **caller,
                "samples": int(samples),
                "n_joints": int(n_joints),
                "created_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            }
            fill = partial(_init_file, plan=plan, attrs=attrs, params=tree, columns=writer._columns)
            write_atomically(path, fill)
        except BaseException:
            writer._unlock()
            raise
        return writer

    @classmethod
    def resume(
        cls,
        path: str | os.PathLike[str],
        *,
        attrs: Mapping[str, Any],
        params: Mapping[str, Any],
        plan: Plan,
        samples: int | None = None,
        n_joints: int | None = None,
        checkpoint_every: int = 50,
        checkpoint_s: float = 30.0,
    ) -> DatabaseWriter:
        """Open an existing database to continue its build; merge any leftover journal.

        Refuses (:class:`DatabaseError`) a file that is not a primopt database, or whose
        identity attributes (source, model_name, model_sha256), samples/n_joints (when
        given), params or plan differ from the given ones; the message names each
        differing key with both values. Other extra attributes are not compared.
        Parameters are as for :meth:`create`.
        """
        path = Path(path)
        caller, tree = _caller_attrs(attrs), _params_tree(params)
        with _open(path) as f, _corrupt_as_error(path):
            stored_attrs, stored_params, stored_plan = _header(f)
            stored_labels = _stored_labels(f)
        given: dict[str, Any] = {key: caller[key] for key in IDENTITY_ATTRS}
        given |= {k: v for k, v in (("samples", samples), ("n_joints", n_joints)) if v is not None}
        lines = [
            f"{key}: file has {stored_attrs.get(key)!r}, given {value!r}"
            for key, value in given.items()
            if stored_attrs.get(key) != value
        ]
        old, new = _flatten(stored_params, "params"), _flatten(tree, "params")
        lines += [
            f"{key}: file has {old.get(key, '<missing>')}, given {new.get(key, '<missing>')}"
            for key in sorted(old.keys() | new.keys())
            if old.get(key) != new.get(key)
        ]
        lines += _plan_differences(stored_plan, plan)
        if lines:
            raise DatabaseError(
                f"{path}: cannot resume, the database was made differently: " + "; ".join(lines)
            )
        writer = cls(
            path,
            plan=stored_plan,
            samples=int(stored_attrs["samples"]),
            n_joints=int(stored_attrs["n_joints"]),
            checkpoint_every=checkpoint_every,
            checkpoint_s=checkpoint_s,
            labels=stored_labels,
        )
        try:
            writer._remove_tmp_files()
            with _open(path) as f, _corrupt_as_error(path):
                index = f["movements/index"][()]
                last = f["movements/q"][:, :, -1]
                status = f["movements/status"].asstr()[()]
                converged = f["movements/converged"][()]
            writer._final = {int(i): posture for i, posture in zip(index, last, strict=True)}
            writer._failed = {
                int(i): str(s) for i, s, ok in zip(index, status, converged, strict=True) if not ok
            }
            writer._merged = set(writer._final)
            entries = _journal_entries(writer._journal)
            for i, entry in entries.items():
                if i not in writer._merged and (row := _read_entry(entry, writer._columns)):
                    writer._final[i] = row["q"][:, -1]
                    if not row["converged"]:
                        writer._failed[i] = str(row["status"])
            if entries:
                writer.checkpoint()
        except BaseException:
            writer._unlock()
            raise
        return writer

    def done(self) -> set[int]:
        """Plan indices of the movements already stored (converged or failed)."""
        return set(self._final)

    def failures(self) -> dict[int, str]:
        """Plan index -> solver status of each stored movement that did not converge."""
        return dict(sorted(self._failed.items()))

    def final_posture(self, i: int) -> np.ndarray:
        """Return the stored joint angles at the last sample of movement ``i``, (n,), rad.

        Also defined for a failed movement: the caller decides whether to start from it.
        """
        if i not in self._final:
            raise DatabaseError(f"{self.path}: movement {i} is not stored")
        return self._final[i].copy()

    def write(
        self, i: int, movement: Movement, labels: Mapping[str, str | float] | None = None
    ) -> None:
        """Store finished movement ``i`` of the plan, converged or failed.

        The movement is durable when this returns (a committed journal entry); it may also
        run a checkpoint. ``labels`` gives one value per label column of the database
        (exactly its keys; str or float as declared at creation). A movement whose status
        is :data:`RECORDED_STATUS` is stored as converged. Raises :class:`DatabaseError` if
        movement ``i`` is already stored, :class:`InputError` if ``i`` is not a plan index,
        the arrays do not have the database's shapes, the task does not match the plan's
        movement ``i`` or the labels do not match the label columns.
        """
        if self._lock is None:
            raise DatabaseError(f"{self.path}: the writer is closed")
        if not (_is_int(i) and 0 <= i < len(self.plan)):
            raise InputError("i", i, f"a plan index in [0, {len(self.plan)})")
        if i in self._final:
            raise DatabaseError(f"{self.path}: movement {i} is already stored (no duplicates)")
        row = self._row(i, movement) | self._label_row(labels or {})
        i = int(i)
        write_atomically(self._journal / f"{i:08d}.h5", partial(_write_row, row, self._columns))
        self._final[i] = row["q"][:, -1].copy()
        if not row["converged"]:
            self._failed[i] = str(row["status"])
        self._unmerged += 1
        if self._unmerged >= self._every or time.monotonic() - self._last >= self._seconds:
            self.checkpoint()

    def checkpoint(self) -> None:
        """Merge the journal into the file (atomic replace), then delete the merged entries."""
        entries = _journal_entries(self._journal)
        read = {i: _read_entry(entries[i], self._columns) for i in entries if i not in self._merged}
        new = sorted(i for i, row in read.items() if row is not None)
        if new:
            rows = [read[i] for i in new]
            buffer = io.BytesIO(self.path.read_bytes())
            with h5py.File(buffer, "r+") as f:  # in memory: only write_bytes meets the disk
                group = f["movements"]
                for name, (shape, dtype) in self._columns.items():
                    dataset = group[name]
                    dataset.resize(dataset.shape[0] + len(rows), axis=0)
                    dataset[-len(rows) :] = _stack(rows, name, shape, dtype)
            write_bytes(self.path, buffer.getbuffer())
            self._merged.update(new)
        for entry in entries.values():
            entry.unlink()
        if entries:
            _fsync(self._journal)
        self._unmerged = 0
        self._last = time.monotonic()

    def close(self) -> None:
        """Checkpoint and release the database; closing twice does nothing."""
        if self._lock is not None:
            try:
                self.checkpoint()
            finally:
                self._unlock()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def _unlock(self) -> None:
        """Release the writer's lock on the journal directory."""
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def _remove_tmp_files(self) -> None:
        """Delete the ``.tmp`` leftovers of a crashed writer."""
        remove_leftover(self.path)
        for leftover in self._journal.glob("*.tmp"):
            leftover.unlink()

    def _label_row(self, labels: Mapping[str, str | float]) -> dict[str, Any]:
        """The label columns of one row, checked against the database's label columns."""
        if set(labels) != set(self.labels):
            raise InputError("labels", sorted(labels), f"the keys {sorted(self.labels)}")
        row: dict[str, Any] = {}
        for key, kind in self.labels.items():
            value = _py(labels[key])
            valid = isinstance(value, str) if kind == "str" else _is_number(value)
            if not valid:
                raise InputError(f"labels[{key!r}]", value, f"a {kind}")
            row[f"{_LABEL_PREFIX}{key}"] = value if kind == "str" else float(value)
        return row

    def _row(self, i: int, movement: Movement) -> dict[str, Any]:
        """Movement ``i`` as one row of the ``movements`` group, checked against the plan."""
        n, j, task = self.n_joints, self.samples, movement.task
        for name in ("start_index", "target_index", "duration"):
            planned = getattr(self.plan, name)[i]
            if not np.isclose(getattr(task, name), planned, rtol=1e-12, atol=0.0):
                raise InputError(
                    f"movement {i}: task.{name}", getattr(task, name), f"{planned} (plan)"
                )
        return {
            "index": i,
            "q": _shaped("movement.q", movement.q, (j, n)).T,
            "qd": _shaped("movement.qd", movement.qd, (j, n)).T,
            "u": _shaped("movement.u", movement.u, (j, 2 * n)).T,
            "force": _shaped("movement.force", movement.force, (j, 2 * n)).T,
            "hand": _shaped("movement.hand", movement.hand, (j, 3)).T,
            "t": _shaped("movement.t", movement.t, (j,)),
            "q0": _shaped("movement.task.q0", task.q0, (n,)),
            "target": task.target,
            "duration": task.duration,
            "start_index": task.start_index,
            "target_index": task.target_index,
            "status": str(movement.status),
            "converged": movement.converged or movement.status == RECORDED_STATUS,
            "iterations": int(movement.iterations),
            "cost": float(movement.cost),
            "solve_s": float(movement.solve_s),
            "final_error_m": float(movement.final_error_m),
        }


def read_database(path: str | os.PathLike[str], *, allow_partial: bool = True) -> Database:
    """Read a database with its not yet merged journal entries, sorted by plan index.

    Safe while a writer is running: the journal is read before the main file, so an entry
    merged and deleted meanwhile is found in the main file. Every converged movement is
    checked finite in :data:`FINITE_COLUMNS`, every stored index is a plan index.

    Parameters
    ----------
    path
        The database file.
    allow_partial
        Also return a database whose plan is not finished (fewer movements stored than
        planned: a build or import still running, interrupted, or with errored movements).
        The commands that compute from a database (extract, primitives eval, report, bench,
        demo) pass False unless given ``--allow-partial``.

    Raises
    ------
    DatabaseError
        If ``path`` is missing, not HDF5, not a primopt database, of a newer schema_version,
        corrupt (non-finite values, indices outside the plan), partial and not allowed, or
        recorded in an older joint convention (:func:`primopt.recorded.convention_refusal`).
    """
    path = Path(path)
    with _open(path) as f, _corrupt_as_error(path):
        attrs, params, plan = _header(f)
        labels = _stored_labels(f)
    refusal = attrs.get("source") == "recorded" and convention_refusal(
        str(path), params.get("joint_convention"), params.get("calibration")
    )
    if refusal:
        raise DatabaseError(refusal)
    columns = _columns(int(attrs["n_joints"]), int(attrs["samples"]), labels)
    journal = []
    for entry in sorted(_journal_entries(journal_dir(path)).values()):
        try:
            row = _read_entry(entry, columns)
        except DatabaseError:
            if entry.exists():
                raise
            continue
        if row is not None:
            journal.append(row)
    with _open(path) as f, _corrupt_as_error(path):
        stored = {name: _load(f["movements"][name]) for name in columns}
        m = stored["index"].shape[:1]
        for name, (shape, _) in columns.items():
            if stored[name].shape != (*m, *shape):
                raise ValueError(
                    f"movements/{name} has shape {stored[name].shape}, expected "
                    f"{(*m, *shape)} from the samples and n_joints attributes"
                )
    merged = set(stored["index"].tolist())
    rows = [row for row in journal if int(row["index"]) not in merged]
    data = {}
    for name, (shape, _) in columns.items():
        dtype = np.str_ if stored[name].dtype.kind == "U" else stored[name].dtype
        data[name] = np.concatenate([stored[name], _stack(rows, name, shape, dtype)])
    order = np.argsort(data["index"], kind="stable")
    data = {name: column[order] for name, column in data.items()}
    if np.unique(data["index"]).size != order.size:
        raise DatabaseError(f"{path}: corrupt primopt database file (a movement stored twice)")
    _check_rows(path, data, len(plan))
    if not allow_partial and order.size < len(plan):
        raise DatabaseError(
            f"{path}: partial database, {order.size} of {len(plan)} planned movements stored "
            "(a build or import interrupted or still running): finish it (build-db --resume) "
            "or pass --allow-partial"
        )
    label_data = {key: data.pop(f"{_LABEL_PREFIX}{key}") for key in labels}
    return Database(attrs=attrs, params=params, plan=plan, labels=label_data, **data)


def _check_rows(path: Path, data: dict[str, np.ndarray], planned: int) -> None:
    """Refuse indices outside the plan and non-finite values in converged movements."""
    index = data["index"]
    outside = index[(index < 0) | (index >= planned)]
    if outside.size:
        raise DatabaseError(
            f"{path}: corrupt primopt database file (movements/index {int(outside[0])}, "
            f"expected a plan index in [0, {planned}))"
        )
    ok = data["converged"].astype(bool)
    for name in FINITE_COLUMNS:
        column = data[name][ok]
        bad = ~np.isfinite(column).reshape(len(column), -1).all(axis=1) if column.size else []
        if np.any(bad):
            i = int(index[ok][np.argmax(bad)])
            raise DatabaseError(
                f"{path}: corrupt primopt database file (movement {i}: movements/{name} has "
                "nan or inf values, expected finite numbers)"
            )
