"""The support polygon of a standing humanoid: its feet's soles on the ground, convex hull.

The feet are the links the arm does not move whose contact geometry reaches lowest: the
corners of their URDF ``<collision>`` boxes and the lowest points of their spheres, in the
base frame at the locked posture, "down" being the URDF world's -z (gravity's direction).
Every such point within :data:`FLAT_TOL_M` of the lowest is on the ground; the ground is the
plane through the lowest point across "up" (the plane of the soles, the feet flat on it);
the support polygon is the convex hull of those points, in the ground frame (origin on the
plane, axes e1, e2 across up: the base's x and y when up is its z). A URDF whose feet carry
meshes only falls back on the soles of :data:`DOCUMENTED_SOLES` (by the robot's name).
Shrunk by a margin M, the polygon is ``N p <= b - M`` (one row per edge, N the unit outward
normals); the margin of a point is ``min(b - N p)``, its distance to the nearest edge inside
(negative outside).

May use: numpy, scipy, pinocchio, the standard library, :mod:`primopt.arm`,
:mod:`primopt.errors`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel, frame_id
from primopt.errors import InputError, ModelError

#: Contact points this close (m) to the lowest one are on the ground.
FLAT_TOL_M = 0.005
#: The default of ``--balance-margin``, m: the CoM kept this far inside the support polygon.
DEFAULT_MARGIN_M = 0.02

#: Soles of robots whose URDF feet carry meshes only: robot name -> foot link -> (box size
#: (3,) m, box centre (3,) m in the link). TALOS's are the foot boxes of example-robot-data's
#: ``talos_full_v2_box.urdf`` (the same robot, collision boxes instead of meshes).
DOCUMENTED_SOLES: dict[str, dict[str, tuple[tuple[float, ...], tuple[float, ...]]]] = {
    "talos": {
        "leg_left_6_link": ((0.21, 0.13, 0.02), (0.0, 0.0, -0.1)),
        "leg_right_6_link": ((0.21, 0.13, 0.02), (0.0, 0.0, -0.1)),
    },
}


@dataclass(frozen=True, eq=False)
class SupportPolygon:
    """The support polygon of the feet, in the ground frame.

    Attributes
    ----------
    origin
        The ground frame's origin (3,) m in the base frame: on the plane of the soles.
    axes
        Its axes (3, 3) as columns (e1, e2, up) in the base frame.
    vertices
        The polygon's vertices (V, 2) m in (e1, e2), counter-clockwise.
    normals, offsets
        Its edges: unit outward normals (V, 2) and offsets (V,) m, ``normals @ p <= offsets``.
    feet
        The links whose contact points make the polygon.
    """

    origin: np.ndarray
    axes: np.ndarray
    vertices: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    feet: tuple[str, ...]

    def ground(self, points: np.ndarray) -> np.ndarray:
        """Points (..., 3) m of the base frame in the ground frame (e1, e2, height)."""
        return (np.asarray(points, dtype=float) - self.origin) @ self.axes

    def margin(self, points: np.ndarray) -> np.ndarray:
        """The margin (...,) m of ground points (..., 2): distance to the nearest edge inside."""
        return np.min(self.offsets - np.asarray(points, dtype=float) @ self.normals.T, axis=-1)

    @cached_property
    def largest_margin(self) -> float:
        """The largest margin of any point (the inscribed circle's radius), m."""
        from scipy.optimize import linprog

        rows = np.column_stack([self.normals, np.ones(len(self.offsets))])
        best = linprog([0.0, 0.0, -1.0], A_ub=rows, b_ub=self.offsets, bounds=[(None, None)] * 3)
        return float(best.x[2])

    def check_margin(self, margin: object, name: str = "--balance-margin") -> float:
        """``margin`` (m) as a float, or an InputError naming the valid range [0, largest)."""
        top = self.largest_margin
        if not (
            isinstance(margin, int | float)
            and not isinstance(margin, bool)
            and np.isfinite(margin)
            and 0 <= margin < top
        ):
            raise InputError(
                name, margin, f"a margin in [0, {top:.4f}) m (the feet {list(self.feet)})"
            )
        return float(margin)

    def to_dict(self) -> dict[str, object]:
        """Plain data: the feet, the ground frame and the vertices."""
        return {
            "feet": list(self.feet),
            "ground_origin_m": self.origin.tolist(),
            "ground_axes": self.axes.tolist(),
            "vertices_m": self.vertices.tolist(),
        }


def support_polygon(arm: ArmModel) -> SupportPolygon:
    """The support polygon of ``arm``'s robot standing on its feet (see the module docstring).

    Raises
    ------
    ModelError
        When no link the arm leaves still has contact geometry (boxes, spheres, or
        :data:`DOCUMENTED_SOLES`), or the lowest points span no area.
    """
    up = np.asarray(arm.base_rotation, dtype=float) @ np.array([0.0, 0.0, 1.0])
    points = contact_points(arm)
    if not points:
        raise ModelError(
            f"{arm.name}: no link the arm leaves still has a collision box or sphere (or "
            f"documented soles): no feet to stand on"
        )
    heights = {link: p @ up for link, p in points.items()}
    lowest = min(float(h.min()) for h in heights.values())
    on = {k: p[heights[k] <= lowest + FLAT_TOL_M] for k, p in points.items()}
    on = {k: p for k, p in on.items() if len(p)}
    axes = ground_axes(up)
    origin = lowest * up
    flat = (np.vstack(list(on.values())) - origin) @ axes[:, :2]
    vertices = _hull(flat)
    if len(vertices) < 3:
        raise ModelError(f"{arm.name}: the lowest contact points of {sorted(on)} span no area")
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    offsets = np.einsum("ij,ij->i", normals, vertices)
    return SupportPolygon(origin, axes, vertices, normals, offsets, tuple(sorted(on)))


def ground_axes(up: np.ndarray) -> np.ndarray:
    """The ground frame's axes (3, 3) as columns: e1 the base's x (or y) across ``up``, e2, up."""
    for axis in np.eye(3)[:2]:
        e1 = axis - (axis @ up) * up
        if np.linalg.norm(e1) > 0.1:
            e1 /= np.linalg.norm(e1)
            return np.column_stack([e1, np.cross(up, e1), up])
    raise ModelError(f"the ground's normal {up.tolist()} is neither across x nor y")


def contact_points(arm: ArmModel) -> dict[str, np.ndarray]:
    """Link -> its contact points (P, 3) m in the base frame, for the links the arm leaves."""
    root = ET.fromstring(arm.spec.urdf)
    model, data = arm.model, arm.model.createData()
    pin.framesForwardKinematics(model, data, np.clip(0.0, arm.lower, arm.upper))
    documented = DOCUMENTED_SOLES.get(arm.name, {})
    out: dict[str, np.ndarray] = {}
    for link in root.iter("link"):
        name = str(link.get("name"))
        if not model.existFrame(name):
            continue
        fid = frame_id(model, name)
        if model.frames[fid].parentJoint != 0:  # moved by the arm: not a foot
            continue
        shapes = [_shape(c) for c in link.iter("collision")]
        shapes = [s for s in shapes if s is not None]
        if not shapes and name in documented:
            size, centre = documented[name]
            shapes = [_box_corners(np.array(size), pin.SE3(np.eye(3), np.array(centre)))]
        if shapes:
            placement = data.oMf[fid]
            local = np.vstack(shapes)
            moved = local[:, :3] @ np.array(placement.rotation).T + np.array(placement.translation)
            out[name] = np.column_stack([moved, local[:, 3]])
    return _sphere_bottoms(out, arm)


def _shape(collision: ET.Element) -> np.ndarray | None:
    """Contact points (P, 3) m of a collision element in its link: box corners, sphere centre.

    A sphere's centre carries its radius as a fourth column (its lowest point is found once
    "down" is known, :func:`_sphere_bottoms`); other geometry (meshes, cylinders) gives None.
    """
    origin = collision.find("origin")
    xyz = np.zeros(3) if origin is None else np.array(origin.get("xyz", "0 0 0").split(), float)
    rpy = np.zeros(3) if origin is None else np.array(origin.get("rpy", "0 0 0").split(), float)
    placement = pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)
    box = collision.find("geometry/box")
    if box is not None:
        return _box_corners(np.array(box.get("size").split(), float), placement)
    sphere = collision.find("geometry/sphere")
    if sphere is not None:
        return np.append(xyz, float(sphere.get("radius")))[None, :]
    return None


def _box_corners(size: np.ndarray, placement: pin.SE3) -> np.ndarray:
    """The 8 corners (8, 4) of a box of ``size`` (3,) m placed in its link (4th column 0)."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    corners = (signs * size / 2) @ np.array(placement.rotation).T + np.array(placement.translation)
    return np.column_stack([corners, np.zeros(8)])


def _sphere_bottoms(points: dict[str, np.ndarray], arm: ArmModel) -> dict[str, np.ndarray]:
    """The points (P, 3) m, each sphere's centre moved down by its radius (4th column)."""
    down = np.asarray(arm.base_rotation, dtype=float) @ np.array([0.0, 0.0, -1.0])
    return {k: p[:, :3] + p[:, 3:4] * down for k, p in points.items()}


def _hull(points: np.ndarray) -> np.ndarray:
    """The convex hull's vertices (V, 2) of planar points (P, 2), counter-clockwise."""
    pts = sorted({(round(float(x), 9), round(float(y), 9)) for x, y in points})
    if len(pts) < 3:
        return np.array(pts)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) > 1e-12:
                    break
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])
