"""Link meshes as Rerun assets: read as they are, or converted to glTF when Rerun cannot read them.

Rerun's ``Asset3D`` reads STL, OBJ and glTF (:data:`READABLE`). A mesh in another format that
URDFs use (COLLADA ``.dae`` above all: the visuals of the Panda, Romeo, Baxter, iCub, the UR
robots; also PLY, OFF, 3MF: :data:`CONVERTED`) is converted to binary glTF (GLB) when the
recording is written, with trimesh (and pycollada for COLLADA), the optional extra ``meshes``
(``pip install "primopt[meshes]"``). Each file is converted once per process (a cache keyed
by the file's path, size and modification time); the COLLADA ``<unit meter=...>`` scale is
applied (trimesh leaves it in its metadata), the ``up_axis`` is not (pinocchio's own mesh
loader does not turn it either). Without the extra, :func:`convertible` says no and the arm
uses its collision meshes or capsules, with the one-line note :data:`MISSING_NOTE`.
May use: the standard library, :mod:`primopt.extras`; trimesh inside the functions.
"""

from __future__ import annotations

import functools
import importlib.util
import re
from dataclasses import dataclass
from pathlib import Path

from primopt.extras import require

#: Mesh formats Rerun's ``Asset3D`` reads, and their media types.
READABLE = {
    ".stl": "model/stl",
    ".obj": "model/obj",
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
}
#: Mesh formats converted to GLB (trimesh reads them; ``.dae`` also needs pycollada).
CONVERTED = (".dae", ".ply", ".off", ".3mf")
#: What a movement's notes say when a mesh needs the ``meshes`` extra that is not installed.
MISSING_NOTE = (
    'link meshes in {formats} need trimesh: pip install "primopt[meshes]" '
    "(drawn from the collision meshes or as capsules)"
)
#: Python modules each converted format needs.
_MODULES = {".dae": ("trimesh", "collada")}
_UNIT = re.compile(rb"<unit\b[^>]*\bmeter\s*=\s*[\"']([0-9.eE+-]+)[\"']")


@dataclass(frozen=True)
class MeshAsset:
    """A mesh as an ``Asset3D`` takes it: a file Rerun reads (``path``), or converted bytes."""

    media_type: str
    path: Path | None = None
    contents: bytes | None = None


def readable(path: Path) -> bool:
    """Whether Rerun reads the mesh file ``path`` as it is."""
    return path.suffix.lower() in READABLE


def convertible(path: Path) -> bool:
    """Whether ``path`` is in a format :func:`asset` converts, and the extra is installed."""
    suffix = path.suffix.lower()
    if suffix not in CONVERTED:
        return False
    return all(importlib.util.find_spec(m) for m in _MODULES.get(suffix, ("trimesh",)))


def asset(path: Path) -> MeshAsset:
    """The mesh file ``path`` as an asset: the file itself if Rerun reads it, else as GLB.

    Raises
    ------
    MissingExtraError
        A format to convert without the ``meshes`` extra installed.
    ValueError
        A file trimesh cannot read (its message names the file).
    """
    suffix = path.suffix.lower()
    if suffix in READABLE:
        return MeshAsset(READABLE[suffix], path=path)
    stat = path.stat()
    glb = _converted(str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    return MeshAsset("model/gltf-binary", contents=glb)


@functools.lru_cache(maxsize=256)
def _converted(path: str, size: int, mtime_ns: int) -> bytes:
    """The GLB bytes of the mesh file ``path`` (``size`` and ``mtime_ns`` key the cache)."""
    trimesh = require("trimesh", "meshes", "link meshes in .dae and other formats need trimesh")
    if path.lower().endswith(".dae"):
        require("collada", "meshes", "COLLADA (.dae) link meshes need pycollada")
    try:
        scene = trimesh.load(path, force="scene")
    except Exception as error:  # trimesh raises many kinds: one message naming the file
        raise ValueError(f"{Path(path).name}: not a mesh trimesh reads ({error})") from error
    if path.lower().endswith(".dae"):
        scale = collada_unit(Path(path))
        if scale != 1.0:
            scene.apply_scale(scale)
    return bytes(scene.export(file_type="glb"))


def collada_unit(path: Path) -> float:
    """The ``<unit meter="...">`` of a COLLADA file's header (1.0 when absent), m per unit."""
    with path.open("rb") as file:
        head = file.read(8192)
    found = _UNIT.search(head)
    try:
        value = float(found.group(1)) if found else 1.0
    except ValueError:
        return 1.0
    return value if value > 0 else 1.0
