"""The arm's body as capsules: from the URDF's collision geometry, else between the joints.

Each link of the arm (and each locked link of a bigger robot: a humanoid's torso, its other
arm) is bounded by one :class:`LinkCapsule` fixed in its parent joint's frame. A link with
``<collision>`` geometry gets the capsule fitted around it (a sphere, box, cylinder or capsule
by its vertices or its axis, a mesh by its vertices: the axis their principal direction, the
radius the largest distance from it, the ends the shortest that cover every vertex), so a
capsule clearance is a clearance of the real shape too; a moving link without one gets the
capsule from its joint to the next joint on the chain (to the tip frame for the last),
:data:`LINK_RADIUS_M` thick. Locked links without collision geometry are left out.

:class:`ArmBodies` places the capsules at postures (pinocchio's forward kinematics) and gives
the Jacobian of a point fixed on a capsule, with which the distances of
:mod:`primopt.scene.distance` are derived (``d dist / d q = n' J_p``). It also holds the
self-collision pairs (:meth:`ArmBodies.self_pairs`) and, for the margin between samples, each
capsule's reach from each joint (:attr:`ArmBodies.reach`): the chain's length from the joint's
origin to the capsule's farthest end, which bounds how far a point of the capsule moves per
radian of that joint at any posture; for a self pair, the reach of one capsule relative to the
other (:meth:`ArmBodies.pair_reach`: from the joints between them only).

May use: numpy, pinocchio, coal (pinocchio's geometry), the standard library,
:mod:`primopt.arm`, :mod:`primopt.errors`, :mod:`primopt.jsonsafe` (bounded reads),
:mod:`primopt.scene.distance`, :mod:`primopt.scene.apart`.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.jsonsafe import read_bounded
from primopt.scene.apart import joints_between, kept_apart
from primopt.scene.distance import capsule_capsule

#: Radius of the capsule of a moving link without collision geometry, m.
LINK_RADIUS_M = 0.04


@dataclass(frozen=True, eq=False)
class LinkCapsule:
    """A capsule fixed on a link: its ends ``a``, ``b`` (3,) m in the frame of its joint.

    ``joint`` the index of that joint in the arm's pinocchio model (0: the base frame, a
    locked link); ``source`` ``collision`` (fitted around the URDF's collision geometry) or
    ``joints`` (between the joints).
    """

    link: str
    joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float
    source: str

    @property
    def moving(self) -> bool:
        """Whether the capsule moves with the arm's joints (not a locked link)."""
        return self.joint > 0


def fit_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule (a (3,), b (3,), radius) m that holds every point (P, 3).

    Its axis the points' principal direction through their centroid, its radius the
    largest distance of a point from that axis, its ends the nearest to each other for which
    each point lies within the radius of the segment.
    """
    centre = points.mean(axis=0)
    spread = points - centre
    axis = np.linalg.svd(spread, full_matrices=False)[2][0] if len(points) > 1 else np.eye(3)[2]
    along = spread @ axis
    across = np.linalg.norm(spread - along[:, None] * axis, axis=1)
    radius = float(across.max()) if len(points) else 0.0
    cap = np.sqrt(np.maximum(radius**2 - across**2, 0.0))
    lo, hi = float(np.min(along + cap)), float(np.max(along - cap))
    if lo > hi:  # the caps alone cover the points; the shortest segment is a point
        lo = hi = 0.5 * (lo + hi)
        radius = float(np.max(np.linalg.norm(spread - lo * axis, axis=1)))
    return centre + lo * axis, centre + hi * axis, max(radius, 1e-4)


def _shape_points(geometry: object) -> np.ndarray | None:
    """Points (P, 3) in the shape's own frame whose capsule bounds it; None if unknown."""
    kind = type(geometry).__name__
    if kind == "Sphere":
        r = geometry.radius
        return np.vstack([np.eye(3) * r, -np.eye(3) * r]) if r > 0 else np.zeros((1, 3))
    if kind == "Box":
        h = np.asarray(geometry.halfSide)
        corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
        return corners * h
    if kind in ("Cylinder", "Capsule"):
        r, half = geometry.radius, geometry.halfLength
        ring = np.array([[r * np.cos(t), r * np.sin(t)] for t in np.linspace(0, 2 * np.pi, 17)])
        ends = [half + (r if kind == "Capsule" else 0.0), -half - (r if kind == "Capsule" else 0.0)]
        return np.vstack([np.column_stack([ring, np.full(len(ring), z)]) for z in ends])
    if hasattr(geometry, "vertices"):
        verts = np.asarray(geometry.vertices())
        return verts if verts.size else None
    if hasattr(geometry, "points"):
        return np.asarray(geometry.points())
    return None


def _collision_model(arm: ArmModel) -> pin.GeometryModel | None:
    """The URDF's collision geometry on the arm's model, or None (none, or meshes not found)."""
    if "<collision" not in arm.spec.urdf:
        return None
    folders = (
        [] if arm.urdf_path is None else [str(p) for p in Path(arm.urdf_path).resolve().parents]
    )
    try:
        with warnings.catch_warnings():  # pinocchio's note on its own package folders
            warnings.simplefilter("ignore", UserWarning)
            return pin.buildGeomFromUrdfString(arm.model, arm.spec.urdf, pin.COLLISION, folders)
    except (RuntimeError, ValueError, OSError) as exc:
        warnings.warn(
            f"{arm.name}: the URDF's collision geometry cannot be loaded "
            f"({str(exc).splitlines()[0]}); the arm's capsules run between its joints",
            RuntimeWarning,
            stacklevel=3,
        )
        return None


def _joint_capsules(arm: ArmModel, covered: set[int]) -> list[LinkCapsule]:
    """Capsules from each moving joint not in ``covered`` to the next joint (the tip last)."""
    model = arm.model
    out = []
    for j in range(1, model.njoints):
        if j in covered:
            continue
        children = [c for c in range(j + 1, model.njoints) if model.parents[c] == j]
        if children:
            end = np.array(model.jointPlacements[children[0]].translation)
        elif model.frames[arm.tip_id].parentJoint == j:
            end = np.array(model.frames[arm.tip_id].placement.translation)
        else:
            end = np.zeros(3)
        link = next(
            (f.name for f in model.frames if f.parentJoint == j and f.type == pin.FrameType.BODY),
            str(model.names[j]),
        )
        out.append(LinkCapsule(link, j, np.zeros(3), end, LINK_RADIUS_M, "joints"))
    return out


class ArmBodies:
    """The capsules of an arm (and of the locked links of its robot) and their kinematics.

    Parameters
    ----------
    arm
        The arm model.
    capsules
        The capsules; default :meth:`of` the arm's URDF.
    geometry
        The URDF's collision geometry on the arm's model (pinocchio), or None: the shapes on
        which :meth:`self_pairs` proves pairs apart (:mod:`primopt.scene.apart`).
    """

    def __init__(
        self,
        arm: ArmModel,
        capsules: list[LinkCapsule],
        geometry: pin.GeometryModel | None = None,
    ) -> None:
        if not capsules:
            raise InputError("capsules", [], "at least one capsule of the arm")
        self.arm = arm
        self.capsules = tuple(capsules)
        self.geometry = geometry
        self._data = arm.model.createData()
        self._joint = np.array([c.joint for c in capsules], dtype=int)
        #: The joints carrying capsules, and each capsule's index among them.
        placed, self._placed_of = np.unique(self._joint, return_inverse=True)
        self._placed = [int(j) for j in placed]
        self._ends = np.stack([np.stack([c.a, c.b]) for c in capsules])  # (C, 2, 3)
        self.radius = np.array([c.radius for c in capsules])
        #: Indices of the capsules that move with the arm, and of the locked links' ones.
        self.moving = np.flatnonzero(self._joint > 0)
        self.fixed = np.flatnonzero(self._joint == 0)
        #: (C, n) m: the chain's length from joint h's origin to capsule c's farthest end
        #: (0 where joint h does not move the capsule).
        self.reach = self._reach()

    @classmethod
    def of(cls, arm: ArmModel) -> ArmBodies:
        """The capsules of the URDF's collision geometry, else between the joints."""
        geometry = _collision_model(arm)
        by_link: dict[tuple[str, int], list[np.ndarray]] = {}
        if geometry is not None:
            for g in geometry.geometryObjects:
                points = _shape_points(g.geometry)
                if points is None:
                    continue
                place = g.placement  # in the frame of its parent joint
                world = points @ np.asarray(place.rotation).T + np.asarray(place.translation)
                link = str(arm.model.frames[g.parentFrame].name)
                by_link.setdefault((link, int(g.parentJoint)), []).append(world)
        capsules = []
        for (link, joint), parts in by_link.items():
            a, b, r = fit_capsule(np.vstack(parts))
            capsules.append(LinkCapsule(link, joint, a, b, r, "collision"))
        covered = {c.joint for c in capsules}
        return cls(arm, capsules + _joint_capsules(arm, covered), geometry)

    def _reach(self) -> np.ndarray:
        model = self.arm.model
        out = np.zeros((len(self.capsules), self.arm.n))
        for c, cap in enumerate(self.capsules):
            length = max(np.linalg.norm(cap.a), np.linalg.norm(cap.b))
            j = cap.joint
            while j > 0:  # joint j's index q is j - 1 (revolute chain)
                out[c, model.joints[j].idx_q] = length
                length += float(np.linalg.norm(model.jointPlacements[j].translation))
                j = model.parents[j]
        return out

    def pair_reach(self, i: int, j: int) -> np.ndarray:
        """(n,) m: how far capsule i's points move relative to capsule j's per radian of each joint.

        The deeper capsule's :attr:`reach` from the joints between the two on the chain
        (:func:`primopt.scene.apart.joints_between`), 0 from the joints that move both together:
        the two capsules' distance is the same in the frame of the other, which those joints
        only carry along. A locked capsule's partner keeps its whole reach. Two capsules on two
        branches (none on a serial arm): both reaches added.
        """
        span = joints_between(self, i, j)
        if span is None:
            return self.reach[i] + self.reach[j]
        deep = i if self.capsules[i].joint >= self.capsules[j].joint else j
        out = np.zeros(self.arm.n)
        out[span] = self.reach[deep, span]
        return out

    def ends(self, q: np.ndarray) -> np.ndarray:
        """The capsules' ends (C, 2, 3) m in the base frame at posture q (n,) rad."""
        return self.path_ends(np.asarray(q, dtype=float)[None, :])[0]

    def path_ends(self, path: np.ndarray) -> np.ndarray:
        """The capsules' ends (P, C, 2, 3) m along postures ``path`` (P, n) rad."""
        model, data = self.arm.model, self._data
        joints = self._placed
        placements = np.empty((len(path), len(joints), 4, 4))
        for p, q in enumerate(path):
            pin.forwardKinematics(model, data, q)
            placements[p] = [data.oMi[j].homogeneous for j in joints]
        at = placements[:, self._placed_of]  # (P, C, 4, 4)
        return np.einsum("pcij,cej->pcei", at[:, :, :3, :3], self._ends) + at[:, :, None, :3, 3]

    def point_jacobians(self, q: np.ndarray, capsule: np.ndarray, points: np.ndarray) -> np.ndarray:
        """The Jacobians d p / d q (N, 3, n) of points (N, 3) m on capsules (N,) at q (n,) rad.

        A point on joint k's body moves as ``v = v_k + w_k x (p - o_k)`` (the joint's
        Jacobian in the base frame's axes at its origin o_k); a locked link's does not move.
        """
        model, data = self.arm.model, self._data
        pin.computeJointJacobians(model, data, q)
        out = np.zeros((len(points), 3, self.arm.n))
        for i, (c, p) in enumerate(zip(capsule, points, strict=True)):
            j = int(self._joint[c])
            if j == 0:
                continue
            jac = pin.getJointJacobian(model, data, j, pin.LOCAL_WORLD_ALIGNED)
            r = p - np.asarray(data.oMi[j].translation)
            out[i] = jac[:3] - _skew(r) @ jac[3:]
        return out

    def self_pairs(
        self,
        rest: np.ndarray,
        clearance: float,
        disabled: set[frozenset[str]] = frozenset(),
        prove_apart: bool = True,
    ) -> list[tuple[int, int]]:
        """The capsule pairs (i, j) checked for self-collision.

        Pairs of two moving capsules or of a moving and a locked one, leaving out: capsules
        on one joint or on a joint and its parent (adjacent links: the joint between them
        keeps them touching); pairs an SRDF disables (``disabled``, sets of two link names);
        pairs already nearer than ``clearance`` m at the ``rest`` posture (n,) rad (touching
        in the robot's own rest, as the fitted capsules of neighbours do); pairs of a
        moving and a locked capsule that no posture brings within ``clearance``: the moving
        capsule stays inside the ball about the first joint's origin of radius its
        :attr:`reach` from it (a foot, for a humanoid's arm); and, with ``prove_apart``,
        the pairs whose collision meshes are proved ``clearance`` apart at every posture
        within the limits of the joints between them (:func:`primopt.scene.apart.kept_apart`).
        """
        parents = self.arm.model.parents
        ends = self.ends(rest)
        shoulder = np.asarray(self.arm.model.jointPlacements[1].translation)[None, :]
        pairs = []
        for i in self.moving:
            for j in range(len(self.capsules)):
                if j == i or (self._joint[j] > 0 and j < i):
                    continue
                ji, jj = int(self._joint[i]), int(self._joint[j])
                if ji == jj or parents[ji] == jj or parents[jj] == ji:
                    continue
                if frozenset((self.capsules[i].link, self.capsules[j].link)) in disabled:
                    continue
                if jj == 0:
                    far = capsule_capsule(
                        shoulder, shoulder, 0.0, ends[j, :1], ends[j, 1:], self.radius[j]
                    ).distance[0]
                    if far - self.reach[i, 0] - self.radius[i] > clearance:
                        continue
                gap = capsule_capsule(
                    ends[i, :1],
                    ends[i, 1:],
                    self.radius[i],
                    ends[j, :1],
                    ends[j, 1:],
                    self.radius[j],
                ).distance[0]
                if gap < clearance:
                    continue
                pairs.append((int(i), int(j)))
        if prove_apart:
            apart = kept_apart(self, pairs, clearance)
            pairs = [pair for pair in pairs if pair not in apart]
        return pairs


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def disabled_pairs(srdf: str | Path, name: str = "--srdf") -> set[frozenset[str]]:
    """The link pairs an SRDF file's ``<disable_collisions link1 link2>`` elements disable."""
    path = Path(srdf)
    try:
        root = ET.fromstring(read_bounded(path))  # a device or a pipe too: bounded
    except FileNotFoundError:
        # no cause to keep: the message names the missing file
        raise InputError(name, str(path), "an existing SRDF file") from None
    except (OSError, ValueError, ET.ParseError) as exc:  # ValueError: too big
        raise InputError(name, str(path), f"a readable SRDF (XML) file ({exc})") from exc
    pairs = set()
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        if a and b:
            pairs.add(frozenset((a, b)))
    return pairs
