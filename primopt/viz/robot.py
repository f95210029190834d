"""The arm drawn as a robot: link meshes or capsules, skeleton, URDF frames, scenery.

Every pose comes from pinocchio forward kinematics of the stored joint angles (through
:class:`primopt.arm.ArmModel`): the link visuals of the URDF where it has meshes (STL, OBJ,
glTF as they are; COLLADA ``.dae`` and other formats converted to glTF by
:mod:`primopt.viz.meshes`; a link whose visual cannot be drawn uses its collision mesh),
capsules between the joints otherwise (the bundled HRP-2 and the human models have no
meshes). Each mesh file is stored once per drawn arm, drawn at every link that uses it
(instance poses); only the arm to follow is drawn with meshes, the faded ones with capsules
(which the layouts hide). The URDF frame tree (Rerun's URDF support) is
animated alongside, its link axes hidden unless asked for. :data:`SCENERY` holds the static
scenery of a bundled model (HRP-2's torso, the height of the ground grid); :func:`human_body`
the trunk and shoulders around a human arm model, and :func:`side_placement` where a left
arm goes beside the right one.

Uses numpy, pinocchio and the standard library's XML parser; rerun inside the functions.
May use: numpy, pinocchio, rerun, :mod:`primopt.arm`, :mod:`primopt.viz.style`,
:mod:`primopt.viz.entities`, :mod:`primopt.viz.meshes`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from primopt.viz import meshes, style
from primopt.viz.entities import part as _part

if TYPE_CHECKING:
    import rerun as rr

    from primopt.arm import ArmModel

#: Length of the axes drawn at each URDF link frame, m.
AXIS_LENGTH_M = 0.05
#: Mesh formats Rerun's ``Asset3D`` reads.
MESH_SUFFIXES = tuple(meshes.READABLE)


@dataclass(frozen=True)
class Scenery:
    """Static scenery of a model, in its base frame.

    Parameters
    ----------
    ground_z
        Height of the ground grid, m (None: the base plane z = 0, or just below the lowest
        point shown if the arm reaches lower).
    boxes
        Boxes ``(centre (3,), half sizes (3,))``, m, drawn in grey (a torso).
    """

    ground_z: float | None = None
    boxes: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = ()


#: Scenery by model name. HRP-2's base is its right shoulder (x forward, y left, z up): its
#: torso is a box to the left of the shoulder, and the grid is drawn at the waist (z = -0.45 m;
#: the floor, ~1.2 m lower, would push the arm to a corner of the view).
SCENERY: dict[str, Scenery] = {
    "hrp2": Scenery(ground_z=-0.45, boxes=(((-0.02, 0.22, -0.2), (0.1, 0.15, 0.25)),)),
}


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


def log_urdf_frames(
    rec: rr.RecordingStream,
    base: str,
    frame_prefix: str,
    arm: ArmModel,
    q: np.ndarray,
    times: list[Any],
    *,
    axes: bool = False,
) -> str | None:
    """Animate the URDF frame tree of ``arm`` with Rerun's URDF support; a note on failure.

    Frames are named ``{frame_prefix}<link>`` (``movement{i}/``); the joint transforms
    (parent link -> child link) are logged on ``{base}/urdf/joints/<joint>`` (static for fixed
    joints and joints the model locks), the link frames on ``{base}/urdf/links/<link>`` (with
    axes of :data:`AXIS_LENGTH_M` only if ``axes``), and the root link is attached to the
    movement's entity frame ``tf#{base}``.
    """
    import tempfile

    import rerun as rr

    try:
        with tempfile.TemporaryDirectory() as private:  # mkdtemp: 0700, this user's only
            text = Path(private) / "arm.urdf"  # the arm's own (hashed) text, never a named file
            text.write_text(arm.spec.urdf, encoding="utf-8")
            tree = rr.urdf.UrdfTree.from_file_path(text, frame_prefix=frame_prefix)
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
            frame = rr.CoordinateFrame(prefix + link)
            shown = [rr.TransformAxes3D(AXIS_LENGTH_M)] if axes else []
            rec.log(f"{base}/urdf/links/{_part(link)}", frame, *shown, static=True)
    except Exception as error:  # Rerun's URDF support is experimental: fall back to the skeleton
        return f"URDF frames not logged (Rerun's URDF support failed: {error})"
    return None


# ------------------------------------------------------------------------------- capsules
def _z_to(direction: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) turning +z onto each row of ``direction`` (S, 3)."""
    d = direction / np.linalg.norm(direction, axis=1, keepdims=True)
    quat = np.column_stack([-d[:, 1], d[:, 0], np.zeros(len(d)), 1.0 + d[:, 2]])
    flipped = quat[:, 3] < 1e-9  # direction = -z: half a turn about x
    quat[flipped] = [1.0, 0.0, 0.0, 0.0]
    return quat / np.linalg.norm(quat, axis=1, keepdims=True)


def capsules(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Capsules between consecutive skeleton points (J, P, 3) m, zero-length segments skipped.

    Returns lengths (J, S) m, start points (J, S, 3) m and quaternions (J, S, 4) (x, y, z, w)
    turning +z (the capsule axis) onto each segment. The segments kept are those of the
    first sample (a serial chain keeps its segment lengths).
    """
    seg = np.diff(points, axis=1)
    keep = np.linalg.norm(seg[0], axis=1) > 1e-6
    seg, starts = seg[:, keep], points[:, :-1][:, keep]
    lengths = np.linalg.norm(seg, axis=2)
    quats = _z_to(seg.reshape(-1, 3)).reshape(*seg.shape[:2], 4)
    return lengths, starts, quats


def log_capsules(
    rec: rr.RecordingStream, entity: str, points: np.ndarray, times: list[Any], rgb: style.Rgb
) -> None:
    """Log solid capsules of radius :data:`style.LINK_RADIUS_M` between the skeleton ``points``."""
    import rerun as rr

    lengths, starts, quats = capsules(points)
    samples, count = lengths.shape
    columns = rr.Capsules3D.columns(
        lengths=lengths.reshape(-1),
        radii=np.full(samples * count, style.LINK_RADIUS_M),
        translations=starts.reshape(-1, 3),
        quaternions=quats.reshape(-1, 4),
    ).partition(np.full(samples, count))
    rec.send_columns(entity, indexes=times, columns=columns)
    rec.log(entity, rr.Capsules3D.from_fields(colors=[rgb], fill_mode="solid"), static=True)


# ------------------------------------------------------------------------------- meshes
@dataclass(frozen=True)
class Visual:
    """One mesh of a link: the file, its pose in the link frame, its scale."""

    link: str
    mesh: Path
    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray


class MeshRefused(Exception):
    """A mesh ``filename`` that points outside the URDF's own package folders."""


def _inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` (links resolved) lies in ``folder`` (links resolved)."""
    return path.resolve().is_relative_to(folder.resolve())


def package_root(urdf: Path) -> Path:
    """The URDF's own package folder: its nearest folder holding ``package.xml``, else its own."""
    for folder in urdf.resolve().parents:
        if (folder / "package.xml").is_file():
            return folder
    return urdf.resolve().parent


def package_folders(name: str, urdf: Path) -> list[Path]:
    """The folders ``package://name`` may mean for ``urdf``, nearest first.

    A folder above the URDF called ``name``; a folder ``name`` beside the URDF; a ROS package
    ``name`` (it holds ``package.xml``) in a folder above the URDF. Never any other folder.
    """
    if name in ("", ".", "..") or "/" in name:
        return []
    out, own = [], urdf.resolve().parent
    for folder in urdf.resolve().parents:
        if folder.name == name:
            out.append(folder)
        beside = folder / name
        if beside.is_dir() and (folder == own or (beside / "package.xml").is_file()):
            out.append(beside)
    return out


def resolve_uri(uri: str, urdf: Path) -> Path | None:
    """The file of a URDF mesh ``uri`` (``package://`` or relative to the URDF), or None.

    ``package://NAME/rest`` is looked up in the folders :func:`package_folders` gives
    (``package:///NAME/rest``, as example-robot-data's TALOS writes it, is the same name); a
    relative name from the URDF's folder. The file must lie inside that package folder (a
    relative name: inside :func:`package_root`), links resolved: an absolute name, a
    ``file://`` URI, or ``..`` and links that leave the package raise :class:`MeshRefused`.
    None: no such file.
    """
    if uri.startswith("package://"):
        name, _, rest = uri[len("package://") :].lstrip("/").partition("/")
        folders = package_folders(name, urdf)
        refused = False
        for folder in folders:
            candidate = folder / rest
            if candidate.is_file():
                if _inside(candidate, folder):
                    return candidate.resolve()
                refused = True
        if refused:
            raise MeshRefused(f"mesh {uri!r} leaves its package folder")
        return None
    if "://" in uri or Path(uri).is_absolute():
        raise MeshRefused(f"mesh {uri!r} is not in the URDF's package (absolute or file://)")
    path = urdf.resolve().parent / uri
    if not _inside(path, package_root(urdf)):
        raise MeshRefused(f"mesh {uri!r} leaves the URDF's package folder")
    return path.resolve() if path.is_file() else None


def _mesh_of(
    element: ET.Element, urdf: Path, notes: list[str], missing: set[str]
) -> tuple[Path, Any, Any, Any] | None:
    """(file, translation, rotation, scale) of a ``<visual>``/``<collision>`` mesh to draw.

    A mesh Rerun reads, or one :mod:`primopt.viz.meshes` converts; the suffix of a mesh that
    needs the missing ``meshes`` extra is added to ``missing``.
    """
    import pinocchio as pin

    mesh = element.find("geometry/mesh")
    if mesh is None:
        return None
    try:
        path = resolve_uri(mesh.get("filename", ""), urdf)
    except MeshRefused as refused:
        notes.append(f"{refused} (not read)")
        return None
    if path is None:
        return None
    if not (meshes.readable(path) or meshes.convertible(path)):
        if path.suffix.lower() in meshes.CONVERTED:
            missing.add(path.suffix.lower())
        return None
    origin = element.find("origin")
    xyz = np.array((origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split(), float)
    rpy = np.array((origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split(), float)
    scale = np.array(mesh.get("scale", "1 1 1").split(), float)
    return path, xyz, pin.rpy.rpyToMatrix(*rpy), scale  # URDF: Rz(yaw) Ry(pitch) Rx(roll)


def link_visuals(arm: ArmModel, notes: list[str] | None = None) -> list[Visual]:
    """The link meshes of ``arm``'s URDF that Rerun can draw (empty if it has none).

    The URDF read is the arm's own text (the one its hash names, e.g. embedded in a
    database); its mesh names are resolved beside ``arm.urdf_path``, the file holding that
    very text (None: no meshes). Per link: its ``<visual>`` meshes in a format Rerun reads or
    :mod:`primopt.viz.meshes` converts; if none is, its ``<collision>`` meshes that are.
    Links the reduced model does not know are skipped; a mesh outside the URDF's package
    folders is not read, and meshes that need the missing ``meshes`` extra are left out, a
    line saying so appended to ``notes``.
    """
    notes = [] if notes is None else notes
    if arm.urdf_path is None:
        return []
    try:
        root = ET.fromstring(arm.spec.urdf)
    except ET.ParseError:
        return []
    out: list[Visual] = []
    missing: set[str] = set()
    for link in root.iter("link"):
        name = link.get("name", "")
        if not arm.model.existFrame(name):
            continue
        for kind in ("visual", "collision"):
            found = (_mesh_of(e, arm.urdf_path, notes, missing) for e in link.findall(kind))
            kept = [m for m in found if m]
            if kept:
                out += [Visual(name, *mesh) for mesh in kept]
                break
    if missing:
        notes.append(meshes.MISSING_NOTE.format(formats=", ".join(sorted(missing))))
    return out


def _quaternions(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices (S, 3, 3)."""
    import pinocchio as pin

    return np.array([pin.Quaternion(r).coeffs() for r in rotations])


def visual_poses(arm: ArmModel, q: np.ndarray, visual: Visual) -> tuple[np.ndarray, np.ndarray]:
    """World translation (J, 3) m and quaternion (J, 4) (x, y, z, w) of a mesh over ``q`` (J, n)."""
    import pinocchio as pin

    model = arm.model
    data = model.createData()
    frame = model.getFrameId(visual.link, pin.FrameType.BODY)  # a joint may share its name
    translations, rotations = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
    for j, qj in enumerate(np.asarray(q, dtype=float)):
        pin.forwardKinematics(model, data, qj)
        placement = pin.updateFramePlacement(model, data, frame)
        rotations[j] = placement.rotation @ visual.rotation
        translations[j] = placement.rotation @ visual.translation + placement.translation
    return translations, _quaternions(rotations)


def mesh_entities(visuals: list[Visual]) -> dict[Path, tuple[str, list[Visual]]]:
    """The visuals grouped by mesh file: file -> (entity part, the visuals using it).

    The part is the file's stem (``finger``), numbered when two files share one
    (``link0``, ``link0_1``).
    """
    out: dict[Path, tuple[str, list[Visual]]] = {}
    taken: set[str] = set()
    for visual in visuals:
        if visual.mesh not in out:
            name, k = visual.mesh.stem, 0
            while name in taken:
                k += 1
                name = f"{visual.mesh.stem}_{k}"
            taken.add(name)
            out[visual.mesh] = (name, [])
        out[visual.mesh][1].append(visual)
    return out


def log_meshes(
    rec: rr.RecordingStream,
    base: str,
    arm: ArmModel,
    visuals: list[Visual],
    q: np.ndarray,
    times: list[Any],
    rgb: style.Rgb,
    notes: list[str] | None = None,
) -> None:
    """Log each mesh file once on ``{base}/{file stem}``, drawn at every link that uses it.

    The ``Asset3D`` (static; converted to GLB if Rerun cannot read the file,
    :func:`primopt.viz.meshes.asset`) and its ``InstancePoses3D`` over ``times``: one pose
    per visual using the file (pinocchio frame placement times the URDF ``<origin>``, and its
    ``scale``), in the order of the URDF. A file that cannot be converted is left out, a
    line saying so appended to ``notes``.
    """
    import rerun as rr

    samples = len(q)
    for path, (name, users) in mesh_entities(visuals).items():
        try:
            mesh = meshes.asset(path)
        except (ValueError, OSError) as error:
            if notes is not None:
                notes.append(f"mesh {path.name} not drawn ({error})")
            continue
        entity = f"{base}/{_part(name)}"
        poses = [visual_poses(arm, q, visual) for visual in users]
        translations = np.stack([t for t, _ in poses], axis=1)  # (J, I, 3)
        quaternions = np.stack([r for _, r in poses], axis=1)  # (J, I, 4)
        scales = np.broadcast_to(np.array([v.scale for v in users]), translations.shape)
        columns = rr.InstancePoses3D.columns(
            translations=translations.reshape(-1, 3),
            quaternions=quaternions.reshape(-1, 4),
            scales=scales.reshape(-1, 3),
        ).partition(np.full(samples, len(users)))
        rec.send_columns(entity, indexes=times, columns=columns)
        shape = (
            rr.Asset3D(path=mesh.path, albedo_factor=[*rgb, 255])
            if mesh.path is not None
            else rr.Asset3D(
                contents=mesh.contents, media_type=mesh.media_type, albedo_factor=[*rgb, 255]
            )
        )
        rec.log(entity, shape, static=True)


# ------------------------------------------------------------------------------- scenery
def log_scenery(rec: rr.RecordingStream, arm_name: str | None) -> None:
    """Log the view coordinates (z up) and the static scenery of the model ``arm_name``."""
    import rerun as rr

    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    scenery = SCENERY.get(str(arm_name))
    if scenery is not None and scenery.boxes:
        centres, halves = zip(*scenery.boxes, strict=True)
        rec.log(
            "/scene/torso",
            rr.Boxes3D(
                centers=centres,
                half_sizes=halves,
                colors=[style.SCENERY],
                fill_mode="solid",
            ),
            static=True,
        )


def log_obstacles(rec: rr.RecordingStream, obstacles: Mapping[str, Any]) -> None:
    """Log a reach's scene of obstacles (the scene file's dict, base frame, m), static.

    Spheres as ellipsoids, boxes as boxes, capsules as capsules and each half-space as a
    2 m square slab 5 mm thick on its plane (the kept side up), under ``/scene/obstacles``.
    """
    import rerun as rr

    colour = [style.SCENERY]
    root = "/scene/obstacles"
    spheres = obstacles.get("spheres") or []
    if spheres:
        rec.log(
            f"{root}/spheres",
            rr.Ellipsoids3D(
                centers=[s["center"] for s in spheres],
                half_sizes=[[s["radius"]] * 3 for s in spheres],
                colors=colour,
                fill_mode="solid",
            ),
            static=True,
        )
    boxes = obstacles.get("boxes") or []
    if boxes:
        quats = [b.get("quat", [1.0, 0.0, 0.0, 0.0]) for b in boxes]
        rec.log(
            f"{root}/boxes",
            rr.Boxes3D(
                centers=[b["center"] for b in boxes],
                half_sizes=[0.5 * np.asarray(b["size"], dtype=float) for b in boxes],
                quaternions=[[x, y, z, w] for w, x, y, z in quats],  # rerun's are xyzw
                colors=colour,
                fill_mode="solid",
            ),
            static=True,
        )
    capsules = obstacles.get("capsules") or []
    if capsules:
        starts = [np.asarray(c["a"], dtype=float) for c in capsules]
        axes = [np.asarray(c["b"], dtype=float) - a for a, c in zip(starts, capsules, strict=True)]
        rec.log(
            f"{root}/capsules",
            rr.Capsules3D(
                lengths=[float(np.linalg.norm(v)) for v in axes],
                radii=[c["radius"] for c in capsules],
                translations=starts,
                quaternions=_z_to(np.array(axes)),
                colors=colour,
                fill_mode="solid",
            ),
            static=True,
        )
    planes = obstacles.get("planes") or []
    if planes:
        normals = [np.asarray(p["normal"], dtype=float) for p in planes]
        normals = [n / np.linalg.norm(n) for n in normals]
        offsets = [p["offset"] / np.linalg.norm(p["normal"]) for p in planes]
        rec.log(
            f"{root}/planes",
            rr.Boxes3D(
                centers=[(d - 0.0025) * n for n, d in zip(normals, offsets, strict=True)],
                half_sizes=[[1.0, 1.0, 0.0025]] * len(planes),
                quaternions=_z_to(np.array(normals)),
                colors=colour,
                fill_mode="solid",
            ),
            static=True,
        )


#: Body proportions of the stature H (Winter D.A. 2009, "Biomechanics and Motor Control of
#: Human Movement", 4th ed., Fig. 4.1): shoulder to fingertip (upper arm 0.186 + forearm 0.146
#: + hand 0.108), hip width, and the trunk from the shoulder (0.818) to the hip (0.530) height.
ARM_PER_STATURE = 0.186 + 0.146 + 0.108
HIP_WIDTH_PER_STATURE = 0.191
#: Distance of the two shoulder-marker centres (the arm frames' origins) per arm length
#: (shoulder to fingertip): the mean of the UE-ADL participants (``docs/rerun.md``).
SHOULDER_WIDTH_PER_ARM = 0.42
TRUNK_PER_STATURE = 0.818 - 0.530
#: Depth of the trunk drawn, per stature (an outline: not in Winter's figure).
TRUNK_DEPTH_PER_STATURE = 0.12
#: Opacity (0-255) of the trunk drawn: the arms and targets behind it stay visible.
TRUNK_ALPHA = 150
#: Mirror of the arm frame's y axis: a left arm's data are mirrored onto the right arm.
MIRROR_Y = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class Body:
    """The trunk of a person, drawn around their arms: sizes from their arm model, m.

    ``shoulder_width``: from the right to the left shoulder (the shoulder-marker centres, the
    arm frames' origins, along their y axis); ``trunk_length``: shoulders to hips;
    ``hip_width``, ``depth``: of the trunk drawn.
    """

    shoulder_width: float
    trunk_length: float
    hip_width: float
    depth: float


def human_body(arm: ArmModel) -> Body:
    """The body around the human arm ``arm``, its sizes from the arm's length L.

    L is the chain from its first joint to the fingertip, straight (q = 0: the calibration
    pose of the human models). The shoulders are :data:`SHOULDER_WIDTH_PER_ARM` L apart; the
    stature H is L / :data:`ARM_PER_STATURE`, and the trunk's sizes are Winter's
    proportions of H.
    """
    points = skeleton(arm, np.zeros((1, arm.n)))[0, 1:]
    length = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    stature = length / ARM_PER_STATURE
    return Body(
        shoulder_width=SHOULDER_WIDTH_PER_ARM * length,
        trunk_length=TRUNK_PER_STATURE * stature,
        hip_width=HIP_WIDTH_PER_STATURE * stature,
        depth=TRUNK_DEPTH_PER_STATURE * stature,
    )


def side_placement(side: str, body: Body) -> tuple[tuple[float, float, float], Any]:
    """Where an arm of ``side`` goes in the right arm's frame: (translation m, 3x3 matrix).

    A right arm stays (its shoulder at the origin); a left arm, mirrored onto the right arm's
    convention, is mirrored back (:data:`MIRROR_Y`) and placed at the left shoulder,
    ``shoulder_width`` along +y.
    """
    if side == "left":
        return (0.0, body.shoulder_width, 0.0), MIRROR_Y
    return (0.0, 0.0, 0.0), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def place(
    points: np.ndarray, placement: tuple[tuple[float, float, float], Any] | None
) -> np.ndarray:
    """Points (P, 3), m, of an arm frame moved by ``placement`` (:func:`side_placement`)."""
    if placement is None:
        return np.asarray(points)
    translation, matrix = placement
    return np.asarray(points) @ np.asarray(matrix).T + np.asarray(translation)


def log_body(rec: rr.RecordingStream, body: Body) -> None:
    """Draw the trunk (a box below the shoulder line) and the shoulder line of ``body``.

    In the right arm's frame: the shoulders at (0, 0, 0) and (0, shoulder_width, 0)
    (``/scene/body/shoulders``, a line with a point at each), the trunk hanging below them,
    as wide as the shoulders at the top (``/scene/body/trunk``, a box to the hips).
    """
    import rerun as rr

    w = body.shoulder_width
    shoulders = np.array([[0.0, 0.0, 0.0], [0.0, w, 0.0]])
    rec.log(
        "/scene/body/shoulders",
        rr.LineStrips3D([shoulders], colors=[style.SCENERY], radii=0.01),
        rr.Points3D(shoulders, colors=[style.SCENERY], radii=0.025),
        static=True,
    )
    inset = (w - body.hip_width) / 2  # the box between the hips, below the arms' shoulders
    rec.log(
        "/scene/body/trunk",
        rr.Boxes3D(
            centers=[(0.0, w / 2, -body.trunk_length / 2 - 0.03)],
            half_sizes=[(body.depth / 2, w / 2 - max(inset, 0.04), body.trunk_length / 2)],
            colors=[style.faded(style.SCENERY, TRUNK_ALPHA)],
            fill_mode="solid",
        ),
        static=True,
    )


def ground_height(arm_name: str | None, lowest_z: float) -> float:
    """Height of the ground grid, m: the model's scenery, else min(0, lowest point - 5 cm)."""
    scenery = SCENERY.get(str(arm_name))
    if scenery is not None and scenery.ground_z is not None:
        return scenery.ground_z
    return min(0.0, float(lowest_z) - 0.05)


# ------------------------------------------------------------------------------- the arm
def log_arm(
    rec: rr.RecordingStream,
    base: str,
    arm: ArmModel,
    q: np.ndarray,
    times: list[Any],
    rgb: style.Rgb,
    *,
    faded: bool = False,
    notes: list[str] | None = None,
) -> np.ndarray:
    """Draw ``arm`` at the postures ``q`` (J, n) rad on ``times`` under ``{base}``.

    ``notes`` collects what could not be drawn (meshes left out, :func:`link_visuals`).

    ``{base}/segments`` (the skeleton as a thin line), ``{base}/joints`` (small joint
    markers, :data:`style.JOINT_MARKER_RADIUS_M`) and ``{base}/links`` (the URDF's meshes,
    :func:`log_meshes`, else solid capsules) in colour ``rgb``. ``faded`` (an arm behind the
    one to follow): the skeleton line in a see-through ``rgb``, capsules for links (no mesh
    stored again); the layouts leave its links and joint markers out of the 3D view
    (:func:`primopt.viz.layout.hidden`). Returns the skeleton points (J, P, 3), m.
    """
    import rerun as rr

    points = skeleton(arm, q)
    samples = len(q)
    line = style.faded(rgb) if faded else style.JOINT_MARKER
    rec.send_columns(
        f"{base}/segments",
        indexes=times,
        columns=rr.LineStrips3D.columns(strips=points).partition(np.ones(samples, int)),
    )
    rec.log(
        f"{base}/segments", rr.LineStrips3D.from_fields(colors=[line], radii=0.003), static=True
    )
    rec.send_columns(
        f"{base}/joints",
        indexes=times,
        columns=rr.Points3D.columns(positions=points.reshape(-1, 3)).partition(
            np.full(samples, points.shape[1])
        ),
    )
    rec.log(
        f"{base}/joints",
        rr.Points3D.from_fields(colors=[style.JOINT_MARKER], radii=style.JOINT_MARKER_RADIUS_M),
        static=True,
    )
    visuals = [] if faded else link_visuals(arm, notes)
    if visuals:
        log_meshes(rec, f"{base}/links", arm, visuals, q, times, rgb, notes)
    else:
        log_capsules(rec, f"{base}/links", points, times, rgb)
    return points


def log_hand(
    rec: rr.RecordingStream, entity: str, hand: np.ndarray, times: list[Any], rgb: style.Rgb
) -> None:
    """Log the hand marker on ``entity``: the hand (J, 3) m at each of ``times``.

    Radius :data:`style.HAND_MARKER_RADIUS_M`, wider than a link: it shows around the last one.
    """
    import rerun as rr

    rec.send_columns(
        entity,
        indexes=times,
        columns=rr.Points3D.columns(positions=hand).partition(np.ones(len(hand), int)),
    )
    rec.log(
        entity,
        rr.Points3D.from_fields(colors=[rgb], radii=style.HAND_MARKER_RADIUS_M),
        static=True,
    )
