"""What a primopt file is: its kind, its arm, its reach results and its movement selection.

One answer for every command and room (``view``, ``export``, ``replay``, ``reach``, the
benchmarks and the paper's tables):

- :func:`file_kind`: a movement database, a primitives file or reach results, by content (the
  HDF5 ``schema`` attribute, the keys of the JSON), not by extension;
- :func:`reach_results`: the results a RESULT.json holds (one object, a list or JSON lines),
  or results already in memory (``ReachResult.to_dict()`` dicts or the objects);
- the arm a file was made for: :func:`database_arm`, :func:`primitives_arm`,
  :func:`reach_arm` (or :func:`file_arm` for any kind), each with an override (``--model``)
  that is checked against the file's joint layout where the file records one;
- :func:`models_folder`: where the arm models of a recorded (human) database are;
- :func:`parse_selection`, :func:`check_indices`, :func:`item_count`: movement selections
  such as ``0-9,15`` checked against a file.

It sits low in the house (below :mod:`primopt.viz`, :mod:`primopt.robot`, :mod:`primopt.human`,
:mod:`primopt.paper` and :mod:`primopt.cli`), so it reads files with the domain readers only.
May use: h5py, numpy, :mod:`primopt.arm`, :mod:`primopt.database`, :mod:`primopt.primitives`,
:mod:`primopt.recorded`, :mod:`primopt.errors`, :mod:`primopt.jsonsafe`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from primopt.errors import BoundError, DatabaseError, InputError, ModelError, PrimoptError
from primopt.jsonsafe import loads, read_bounded

if TYPE_CHECKING:
    from primopt.arm import ArmModel
    from primopt.database import Database
    from primopt.primitives import Primitives

#: Kinds of primopt files.
KINDS = ("database", "primitives", "reach")
#: The keys every reach result has (:meth:`primopt.reach.result.ReachResult.to_dict`).
REACH_KEYS = ("q", "hand", "reference")

#: Reach results in memory: one result (a dict or an object with ``to_dict``) or a list.
Results = Mapping[str, Any] | Sequence[Mapping[str, Any]] | Any


# ------------------------------------------------------------------------------ kinds
def file_kind(path: str | os.PathLike[str]) -> str:
    """Kind of a file by its content: ``database``, ``primitives`` or ``reach``.

    An HDF5 file is a database or a primitives file by its ``schema`` attribute; any other
    file must hold reach results (:func:`read_reach_results`).

    Raises
    ------
    DatabaseError
        A missing file, a folder, an unreadable or foreign HDF5 file, or a file that holds
        no reach result.
    """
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
            raise DatabaseError(f"{path}: unreadable HDF5 file ({error})") from error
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


# ------------------------------------------------------------------------------ reach results
def is_reach_result(item: object) -> bool:
    """Whether ``item`` is a reach result's plain data (a mapping with q, hand, reference)."""
    return isinstance(item, Mapping) and all(key in item for key in REACH_KEYS)


def read_reach_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The reach results of a JSON file: one object, a list of objects or JSON lines.

    Raises DatabaseError if the file is missing or holds no reach result (the keys q, hand
    and reference of :meth:`primopt.reach.result.ReachResult.to_dict`).
    """
    path = Path(path)
    try:
        text = read_bounded(path).decode("utf-8")  # a device or a pipe too: bounded
    except FileNotFoundError:
        # no cause to keep: the message names the missing file
        raise DatabaseError(f"{path}: no such file") from None
    except (OSError, ValueError) as error:
        raise DatabaseError(f"{path}: not a reach-result JSON file ({error})") from error
    try:
        data: object = loads(text)
    except BoundError as error:
        raise DatabaseError(f"{path}: not a reach-result JSON file ({error})") from error
    except ValueError:
        try:
            data = [loads(line) for line in text.splitlines() if line.strip()]
        except BoundError as error:
            raise DatabaseError(f"{path}: not a reach-result JSON file ({error})") from error
        except ValueError:
            data = None
    items = [data] if isinstance(data, Mapping) else data
    if not (isinstance(items, list) and items and all(is_reach_result(item) for item in items)):
        raise DatabaseError(
            f"{path}: not a primopt database, primitives file or reach-result JSON "
            f"(a JSON object, list or lines with the keys {', '.join(REACH_KEYS)})"
        )
    for i, item in enumerate(items):
        check_reach_arrays(item, f"{path}: result {i}")
    return [dict(item) for item in items]


def check_reach_arrays(item: Mapping[str, Any], where: str) -> None:
    """Refuse a reach result whose q (J, n) rad, hand and reference (J, 3) m are not that.

    Every value finite, J >= 2 samples in all three (a q cut short is not a shorter
    movement: its duration is the reference's). Raises DatabaseError naming ``where`` and
    the key.
    """
    arrays = {}
    for key in REACH_KEYS:
        try:
            arrays[key] = np.asarray(item[key], dtype=float)
        except (TypeError, ValueError) as error:
            raise DatabaseError(f"{where}: {key} is not an array of numbers ({error})") from error
        if not np.all(np.isfinite(arrays[key])):
            raise DatabaseError(f"{where}: {key} holds nan or inf")
    q = arrays["q"]
    if q.ndim != 2 or len(q) < 2 or q.shape[1] < 1:
        raise DatabaseError(f"{where}: q has shape {q.shape}, expected (J, n) with J >= 2")
    for key in ("hand", "reference"):
        if arrays[key].shape != (len(q), 3):
            raise DatabaseError(
                f"{where}: {key} has shape {arrays[key].shape}, expected ({len(q)}, 3) "
                f"like q's {len(q)} samples"
            )


def is_in_memory(source: object) -> bool:
    """Whether ``source`` is reach results in memory rather than a file name."""
    return not isinstance(source, str | os.PathLike)


def reach_results(source: str | os.PathLike[str] | Results) -> list[dict[str, Any]]:
    """The reach results of a file (:func:`read_reach_results`) or of results in memory.

    In memory: one ``ReachResult`` (or any object with ``to_dict``), one dict of
    ``ReachResult.to_dict()``, or a non-empty list of them. Raises InputError for results in
    memory without the keys q, hand and reference.
    """
    if not is_in_memory(source):
        return read_reach_results(source)
    items = [source] if isinstance(source, Mapping) or hasattr(source, "to_dict") else source
    if not isinstance(items, Sequence) or isinstance(items, str | bytes) or not items:
        raise InputError("results", type(source).__name__, "reach results (dicts or ReachResult)")
    out = []
    for i, item in enumerate(items):
        data = item.to_dict() if hasattr(item, "to_dict") else item
        if not is_reach_result(data):
            shown = sorted(data) if isinstance(data, Mapping) else type(data).__name__
            raise InputError(f"results[{i}]", shown, f"a reach result with {REACH_KEYS}")
        out.append(dict(data))
    return out


# ------------------------------------------------------------------------------ selections
_TOKEN = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")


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


def check_indices(name: str, values: Iterable[int], valid: Sequence[int]) -> list[int]:
    """Return ``values`` as sorted unique ints, all in ``valid``, or raise InputError."""
    values = list(values)
    if not values:
        raise InputError(name, values, "a non-empty selection")
    allowed = {int(v) for v in valid}
    if not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values):
        raise InputError(name, values, "integer indices")
    missing = sorted({int(v) for v in values} - allowed)
    if missing:
        raise InputError(name, missing, f"indices among the stored ones ({ranges(valid)})")
    return sorted({int(v) for v in values})


def ranges(values: Sequence[int]) -> str:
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


def item_count(path: str | os.PathLike[str], kind: str | None = None) -> int:
    """How many items a selection of ``path`` picks from.

    The plan's movements of a database, the primitives of a primitives file, the results of
    a reach file.
    """
    kind = kind or file_kind(path)
    if kind == "database":
        from primopt.database import read_database

        return len(read_database(path).plan)
    if kind == "primitives":
        from primopt.primitives import load_primitives

        return load_primitives(path).k_max
    return len(read_reach_results(path))


# ------------------------------------------------------------------------------ arms
def params_arm(params: Mapping[str, Any], where: str) -> ArmModel:
    """The arm a file was made for, rebuilt from its parameters (``params["arm"]``).

    Files written before the arm travelled with the data name a bundled model or a URDF path
    (``params["model"]``, ``params["tip_frame"]``, ``params["gravity"]``); those are loaded.
    """
    from primopt.arm import ArmModel, ArmSpec

    if isinstance(params.get("arm"), dict):
        return ArmSpec.from_dict(params["arm"], where=where).load()
    model = params.get("model")
    if not isinstance(model, str):
        raise ModelError(f"{where}: records no arm model; pass --model")
    return ArmModel.from_spec(
        model, tip_frame=params.get("tip_frame"), gravity=bool(params.get("gravity", False))
    )


def recorded_arm(db: Database, where: str) -> ArmModel:
    """The arm a synthesized database embeds (``params["arm"]``), checked at every level.

    The embedded URDF text must have its own recorded hash (``params.arm.urdf_sha256``) and
    the file's model hash (root attribute ``model_sha256``), and load as a valid arm (masses
    and inertias, :class:`primopt.arm.ArmModel`); otherwise a :class:`DatabaseError` (or a
    :class:`ModelError`) names the file and the field. Files from before the arm travelled
    with the data load the model they name (:func:`params_arm`).
    """
    from primopt.arm import ArmSpec

    arm = db.params.get("arm")
    if not isinstance(arm, dict):
        return params_arm(db.params, where)
    label = f"{where} (params.arm)"
    text = arm.get("urdf")
    if not isinstance(text, str) or arm.get("urdf_sha256") != _sha256(text):
        raise DatabaseError(
            f"{where}: params.arm.urdf is not the text of params.arm.urdf_sha256 (changed, or "
            "missing); the embedded arm is not used"
        )
    spec = ArmSpec.from_dict(arm, where=label)
    recorded = str(db.attrs.get("model_sha256", ""))
    if spec.sha256 != recorded:
        raise DatabaseError(
            f"{where}: params.arm.urdf has sha256 {spec.sha256[:12]}..., the file's "
            f"model_sha256 is {recorded[:12]}...: the embedded arm is not the one the "
            "movements were made with; not used"
        )
    try:
        return spec.load()
    except ModelError as error:
        raise ModelError(f"{label}: the embedded arm does not load: {error}") from error


def _sha256(text: str) -> str:
    """SHA-256 (hex) of ``text`` in UTF-8, as :attr:`primopt.arm.ArmSpec.sha256`."""
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()


def check_models_folder(db: Database, path: str | os.PathLike[str]) -> dict[str, Path]:
    """Check the models folder of a recorded database against the hashes it records.

    Each model a movement names (label ``model_name``) must be ``<folder>/<name>.urdf``, a
    regular file whose SHA-256 is the movement's ``model_sha256`` label (the text the import
    wrote, which loaded then: a changed mass changes the hash). A missing folder is not
    checked (the commands that need it say so); a tampered one is a :class:`DatabaseError`
    naming the URDF and the field. Returns the checked URDFs by model name.
    """
    import hashlib

    folder = models_folder(db, path)
    names, shas = db.labels.get("model_name"), db.labels.get("model_sha256")
    if db.attrs.get("source") != "recorded" or names is None or not folder.is_dir():
        return {}
    wanted: dict[str, set[str]] = {}
    for name, sha in zip(names, shas if shas is not None else [""] * len(names), strict=True):
        wanted.setdefault(str(name), set()).add(str(sha))
    checked: dict[str, Path] = {}
    for name, recorded in sorted(wanted.items()):
        urdf = folder / f"{name}.urdf"
        if not urdf.is_file() or urdf.is_symlink():
            raise DatabaseError(
                f"{urdf}: missing or not a regular file (model_name {name!r} of {path})"
            )
        digest = hashlib.sha256(urdf.read_bytes()).hexdigest()
        if recorded - {digest}:
            shown = ", ".join(sorted(sha[:12] + "..." for sha in recorded))
            raise DatabaseError(
                f"{urdf}: sha256 {digest[:12]}... differs from the model_sha256 {shown} that "
                f"{path} records for it: the models folder was changed; not used"
            )
        checked[name] = urdf
    return checked


def override_arm(model: object, tip_frame: str | None = None) -> ArmModel | None:
    """The arm given instead of a file's own: an ``ArmModel``, a bundled name or a URDF path."""
    from primopt.arm import ArmModel

    if model is None or isinstance(model, ArmModel):
        return model
    return ArmModel.from_spec(str(model), tip_frame=tip_frame)


def database_arm(
    db: Database, where: str, model: object = None, tip_frame: str | None = None
) -> ArmModel:
    """The arm of a synthesized database: ``model`` if given, else the one the file records.

    Either way the arm must have the database's joint layout
    (:func:`primopt.primitives.database_joints`, the rule of :func:`primopt.arm.check_layout`).
    """
    from primopt.arm import check_layout
    from primopt.primitives import database_joints

    arm = override_arm(model, tip_frame)
    if arm is None:
        arm = recorded_arm(db, where)
    check_layout(arm, database_joints(db) or arm.joint_names, where)
    return arm


def primitives_arm(p: Primitives, where: str) -> ArmModel:
    """The arm a primitives file records (its sources'), or their bundled model's.

    A reach then checks the joint layout of any other arm against the primitives' own
    (:class:`primopt.reach.reacher.Reacher`).
    """
    from primopt.arm import BUNDLED, ArmModel

    if p.arm is not None:
        return params_arm({"arm": p.arm}, where)
    names = {str(s.get("model_name")) for s in p.sources}
    if len(names) == 1 and (name := names.pop()) in BUNDLED:
        return ArmModel.bundled(name)  # files from before the arm travelled with the data
    raise InputError(
        "--model", None, f"the arm of {where} (the file records none): --model or --subject"
    )


def reach_arm(
    results: Sequence[Mapping[str, Any]],
    where: str,
    model: object = None,
    tip_frame: str | None = None,
) -> ArmModel:
    """The arm of reach results: ``model`` if given, else the one the results record.

    A ``model`` must have the joint layout the results record (or, for results from before
    they recorded their arm, as many joints as their angles). The results record the arm's
    identity (``model``: its source, URDF hash and selection), not its URDF text: the source
    is loaded again and must have the recorded hash. Results from before they recorded their
    arm are HRP-2's.
    """
    from primopt.arm import ArmModel, ArmSpec, check_layout

    stored = results[0].get("model") if results else None
    arm = override_arm(model, tip_frame)
    if arm is not None:  # checked against the recorded joints, else the angles' width
        joints = stored.get("joints") if isinstance(stored, dict) else None
        if isinstance(joints, list) and joints:
            check_layout(arm, [str(j) for j in joints], where)
        else:
            widths = {len(q[0]) for r in results if isinstance(q := r.get("q"), list) and q}
            if widths - {arm.n}:
                raise ModelError(
                    f"{where} holds joint angles of {sorted(widths)} joints; the arm model "
                    f"{arm.name} has {arm.n}"
                )
        return arm
    if not isinstance(stored, dict):
        return ArmModel.bundled()
    name = str(stored.get("source", ""))
    try:
        spec = ArmSpec.resolve(
            name,
            tip_frame=stored.get("tip_frame"),
            joints=None if stored.get("joints") is None else tuple(stored["joints"]),
            base_frame=stored.get("base_frame"),
            locked=tuple((k, float(v)) for k, v in dict(stored.get("locked") or {}).items()),
        )
    except (PrimoptError, TypeError, ValueError) as error:
        raise DatabaseError(
            f"{where}: its arm model {name!r} cannot be loaded ({error}); pass --model"
        ) from error
    if spec.sha256 != stored.get("urdf_sha256"):
        raise DatabaseError(
            f"{where}: {name} is not the URDF the results were made with (sha256 "
            f"{spec.sha256[:12]}..., recorded {str(stored.get('urdf_sha256'))[:12]}...); "
            f"pass --model"
        )
    return spec.load()


def file_arm(
    path: str | os.PathLike[str], model: object = None, tip_frame: str | None = None
) -> ArmModel:
    """The arm of any primopt file (:func:`file_kind`), or ``model`` checked against it."""
    kind = file_kind(path)
    where = str(path)
    if kind == "reach":
        return reach_arm(read_reach_results(path), where, model, tip_frame)
    if kind == "database":
        from primopt.database import read_database

        return database_arm(read_database(path), where, model, tip_frame)
    from primopt.arm import check_layout
    from primopt.primitives import load_primitives

    p = load_primitives(path)
    arm = override_arm(model, tip_frame)
    if arm is None:
        return primitives_arm(p, where)
    if p.joints:
        check_layout(arm, p.joints, where)
    return arm


def models_folder(
    db: Database, path: str | os.PathLike[str], models_dir: str | os.PathLike[str] | None = None
) -> Path:
    """The folder of the arm models (one URDF per person and arm) of a recorded database.

    ``models_dir`` if given, else the folder the database names (root attribute
    ``models_dir``, default ``<stem>_models``) beside it. The folder may be missing.
    """
    if models_dir is not None:
        return Path(models_dir)
    path = Path(path)
    return path.parent / str(db.attrs.get("models_dir", f"{path.stem}_models"))
