"""A standing robot's balance drawn: its CoM, its ZMP and the support polygon of its feet.

A movement of a robot that stands on its feet (a whole body's chain, :func:`whole_body`: the
``--chain torso+arm`` of a humanoid; or the movement records an asked balance margin) gets,
under ``{base}/balance``: the whole robot's centre of mass over time and its ground
projection, the zero-moment point on the ground, the support polygon of the feet (as
:mod:`primopt.balance.support` gives it) and the same polygon shrunk by the asked margin, as
closed line strips on the ground, and the CoM's and the ZMP's margins (mm) as time series.
Every value is pinocchio's on the full model (:class:`primopt.balance.check.FullRobot`), the
check's numbers, not the solvers' rows.

Imports rerun inside the functions.
May use: numpy, rerun, :mod:`primopt.arm`, :mod:`primopt.balance`, :mod:`primopt.errors`,
:mod:`primopt.viz.style`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from primopt.viz import style

if TYPE_CHECKING:
    import rerun as rr

    from primopt.arm import ArmModel
    from primopt.balance.check import FullRobot
    from primopt.balance.support import SupportPolygon

#: The support polygon of the feet (the unshrunk one) and the polygon shrunk by the margin.
POLYGON: style.Rgb = (235, 235, 235)
SHRUNK: style.Rgb = (60, 200, 90)
#: The centre of mass (and its drop line to the ground) and the zero-moment point.
COM: style.Rgb = (250, 60, 160)
ZMP: style.Rgb = (255, 190, 0)
#: Radius of the CoM marker and of its ground projection and the ZMP marker, m.
COM_RADIUS_M = 0.03
GROUND_MARKER_RADIUS_M = 0.015
#: Radius of the polygon lines, m.
POLYGON_RADIUS_M = 0.004
#: Farthest a ZMP outside the polygon is still framed by the view from above, m.
TOP_VIEW_OUTSIDE_M = 0.5


@dataclass(frozen=True)
class Standing:
    """A robot standing on its feet: the support polygon and the full model's pinocchio."""

    support: SupportPolygon
    robot: FullRobot


@dataclass(frozen=True)
class BalancePaths:
    """A movement's balance in the arm's base frame: the CoM at J samples, the ZMP along a path.

    ``com`` (J, 3) m: pinocchio's ``centerOfMass`` of the full model; ``com_ground`` (J, 3)
    m: its projection on the ground; ``zmp`` (P, 3) m: the zero-moment point on the ground at
    the times ``zmp_t`` (P,) s of the balance check's executed path
    (:func:`primopt.balance.check.executed_path`; None below 2 samples); ``com_margin`` (J,)
    and ``zmp_margin`` (P,) m: distances inside the polygon's nearest edge (negative outside).
    """

    com: np.ndarray
    com_ground: np.ndarray
    zmp: np.ndarray | None
    com_margin: np.ndarray
    zmp_margin: np.ndarray | None
    zmp_t: np.ndarray | None = None


def whole_body(arm: ArmModel) -> bool:
    """Whether ``arm`` is a whole body's chain: from the URDF's root link, other limbs locked.

    A humanoid's ``--chain torso+arm`` (the pelvis, the legs locked); not an arm alone,
    whose root link is its own base and which locks nothing but what its tip carries.
    """
    from primopt.arm import root_link
    from primopt.errors import ModelError

    try:
        return bool(arm.locked_body) and arm.base_frame == root_link(arm.spec.urdf)
    except ModelError:
        return False


@lru_cache(maxsize=8)  # the movements of one file share their arm
def standing(arm: ArmModel) -> Standing:
    """The support polygon and the full model of ``arm``'s robot (ModelError: no feet)."""
    from primopt.balance.check import FullRobot
    from primopt.balance.support import support_polygon

    return Standing(support_polygon(arm), FullRobot(arm))


def on_ground(support: SupportPolygon, points: np.ndarray) -> np.ndarray:
    """Ground points (..., 2) m (e1, e2) as points (..., 3) m of the base frame."""
    return support.origin + np.asarray(points, dtype=float) @ support.axes[:, :2].T


def shrunk(support: SupportPolygon, margin: float) -> np.ndarray:
    """The vertices (V, 2) m of the polygon shrunk by ``margin`` m, counter-clockwise.

    The points whose margin is at least ``margin``: ``normals @ p <= offsets - margin``, the
    corners where two moved edges meet and every other moved edge keeps them inside (an edge
    shorter than the margin's bevel drops out). Empty when nothing is left.
    """
    n, b = support.normals, support.offsets - float(margin)
    corners = []
    for i in range(len(b)):
        for j in range(i + 1, len(b)):
            pair = n[[i, j]]
            if abs(np.linalg.det(pair)) < 1e-12:
                continue
            p = np.linalg.solve(pair, b[[i, j]])
            if np.all(n @ p <= b + 1e-9):
                corners.append(p)
    if len(corners) < 3:
        return np.empty((0, 2))
    corners = np.unique(np.round(corners, 12), axis=0)
    centre = corners.mean(axis=0)
    order = np.argsort(np.arctan2(*(corners - centre).T[::-1]))
    return corners[order]


def balance_paths(stand: Standing, t: np.ndarray, q: np.ndarray) -> BalancePaths:
    """The CoM and ZMP of the movement ``q`` (J, n) rad at times ``t`` (J,) s (pinocchio).

    The ZMP along the path the balance check judges (the executed spline:
    :func:`primopt.balance.check.executed_path`, :func:`~primopt.balance.check.zmp_path`),
    so the drawn margins are the reported ones.
    """
    from primopt.balance.check import executed_path, zmp_path

    support, robot = stand.support, stand.robot
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    com = np.array([robot.centre_of_mass(qj) for qj in q])
    flat = support.ground(com)[:, :2]
    zmp_3d = zmp_margin = zmp_t = None
    if len(t) >= 2:
        zmp_t, *executed = executed_path(robot.arm, t, q)
        points = zmp_path(robot, support, *executed)
        zmp_3d, zmp_margin = on_ground(support, points), support.margin(points)
    com_margin = support.margin(flat)
    return BalancePaths(com, on_ground(support, flat), zmp_3d, com_margin, zmp_margin, zmp_t)


def sight(stand: Standing, q: np.ndarray) -> np.ndarray:
    """Points (P, 3) m the camera must see of the standing robot at the postures ``q`` (S, n).

    The support polygon's corners on the ground and the origin of every frame of the full
    model (the feet, the head, both hands) at each posture, in the arm's base frame.
    """
    robot = stand.robot
    points = [on_ground(stand.support, stand.support.vertices)]
    for qj in np.atleast_2d(q):
        full = robot.configuration(qj)
        base = robot.base_placement(full)  # places every frame of ``robot.data`` at ``full``
        world = np.array([f.translation for f in robot.data.oMf])
        points.append((world - base.translation) @ np.asarray(base.rotation))
    return np.vstack(points)


def top_camera(
    stand: Standing, paths: BalancePaths
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A camera (position, look target), m, above the ground that sees the polygon and paths.

    It looks down the ground's normal at the middle of the polygon, the CoM's projection and
    the ZMP (where it is less than :data:`TOP_VIEW_OUTSIDE_M` outside the polygon: a ZMP
    thrown far away would shrink the polygon to a dot), from 1.2 times their extent (at
    least 0.3 m): in Rerun's 55 degree field of view they fill about 80 % of its height.
    """
    support = stand.support
    flat = [support.vertices, support.ground(paths.com_ground)[:, :2]]
    if paths.zmp is not None:
        near = paths.zmp_margin > -TOP_VIEW_OUTSIDE_M
        flat.append(support.ground(paths.zmp[near])[:, :2])
    flat = np.vstack(flat)
    flat = flat[np.all(np.isfinite(flat), axis=1)]
    low, high = flat.min(axis=0), flat.max(axis=0)
    middle = on_ground(support, (low + high) / 2)
    height = max(0.3, 1.2 * float(np.max(high - low)))
    position = middle + height * support.axes[:, 2]
    return tuple(float(v) for v in position), tuple(float(v) for v in middle)


def closed(points: np.ndarray) -> np.ndarray:
    """A polygon's vertices (V, 3) with the first repeated at the end (a closed strip)."""
    return np.vstack([points, points[:1]])


def log_support(
    rec: rr.RecordingStream, entity: str, support: SupportPolygon, margin: float | None
) -> None:
    """The support polygon on ``{entity}/polygon`` and, shrunk by ``margin``, ``/shrunk``.

    Static closed line strips on the ground (base frame, m); no ``shrunk`` without a margin
    (or when nothing is left of the polygon).
    """
    import rerun as rr

    outline = closed(on_ground(support, support.vertices))
    strip = rr.LineStrips3D([outline], colors=[POLYGON], radii=POLYGON_RADIUS_M)
    rec.log(f"{entity}/polygon", strip, static=True)
    inner = np.empty((0, 2)) if margin is None else shrunk(support, margin)
    if len(inner):
        strip = rr.LineStrips3D(
            [closed(on_ground(support, inner))], colors=[SHRUNK], radii=POLYGON_RADIUS_M
        )
        rec.log(f"{entity}/shrunk", strip, static=True)


def log_balance(
    rec: rr.RecordingStream,
    base: str,
    stand: Standing,
    t: np.ndarray,
    q: np.ndarray,
    times: list[Any],
    margin: float | None,
    label: str,
) -> BalancePaths:
    """Log the balance of the movement ``q`` (J, n) rad over ``times`` under ``{base}/balance``.

    ``support/polygon``, ``support/shrunk`` (:func:`log_support`); ``com`` (the CoM point),
    ``com_ground`` (its ground projection), ``com_drop`` (the vertical line between them),
    ``zmp`` (the ZMP point) over time; ``com_path``, ``zmp_path`` (static, on the ground);
    ``com_margin_mm``, ``zmp_margin_mm`` (and ``asked_margin_mm``, the margin ``margin`` m
    asked) time series named ``{label} CoM``, ``ZMP``, ``asked`` (``movement 3 CoM``).
    Returns the paths logged.
    """
    import rerun as rr

    root = f"{base}/balance"
    paths = balance_paths(stand, t, q)
    log_support(rec, f"{root}/support", stand.support, margin)
    ones = np.ones(len(t), dtype=int)

    def moving(
        entity: str, points: np.ndarray, colour: style.Rgb, radius: float, index=times
    ) -> None:
        columns = rr.Points3D.columns(positions=points).partition(np.ones(len(points), int))
        rec.send_columns(f"{root}/{entity}", indexes=index, columns=columns)
        rec.log(
            f"{root}/{entity}", rr.Points3D.from_fields(colors=[colour], radii=radius), static=True
        )

    moving("com", paths.com, COM, COM_RADIUS_M)
    moving("com_ground", paths.com_ground, COM, GROUND_MARKER_RADIUS_M)
    drops = np.stack([paths.com, paths.com_ground], axis=1)
    rec.send_columns(
        f"{root}/com_drop",
        indexes=times,
        columns=rr.LineStrips3D.columns(strips=drops).partition(ones),
    )
    rec.log(f"{root}/com_drop", rr.LineStrips3D.from_fields(colors=[COM], radii=0.002), static=True)
    rec.log(
        f"{root}/com_path",
        rr.LineStrips3D([paths.com_ground], colors=[COM], radii=style.REFERENCE_RADIUS_M),
        static=True,
    )
    series = [("com_margin_mm", paths.com_margin, COM, "CoM", times)]
    if paths.zmp is not None:
        dense = [rr.TimeColumn("time", duration=paths.zmp_t)]  # the executed path's times
        moving("zmp", paths.zmp, ZMP, GROUND_MARKER_RADIUS_M, dense)
        rec.log(
            f"{root}/zmp_path",
            rr.LineStrips3D([paths.zmp], colors=[ZMP], radii=style.REFERENCE_RADIUS_M),
            static=True,
        )
        series.append(("zmp_margin_mm", paths.zmp_margin, ZMP, "ZMP", dense))
    if margin is not None:
        asked = np.full(len(t), float(margin))
        series.append(("asked_margin_mm", asked, SHRUNK, "asked", times))
    for entity, values, colour, what, index in series:
        rec.log(
            f"{root}/{entity}",
            rr.SeriesLines(names=f"{label} {what}", colors=[colour], widths=style.LINE_WIDTH),
            static=True,
        )
        rec.send_columns(
            f"{root}/{entity}", indexes=index, columns=rr.Scalars.columns(scalars=1e3 * values)
        )
    return paths
