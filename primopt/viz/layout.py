"""The layouts (Rerun blueprints) of primopt recordings: which views, where, showing what.

A recording of movements opens on a large 3D view (arm, hand paths, minimum-jerk references,
targets, the ground grid) beside its plots; :data:`LAYOUTS`:

- ``single``: the 3D view (3/5 of the width) and, in one tab per movement, its joint angles
  (all joints, rad) above its hand speed with the minimum-jerk speed (a reach result: above
  its path error and its K coefficients); the info panels below;
- ``compare``: the 3D view on top (3/5 of the height, its camera framing every arm point
  in the view's wide aspect: :func:`framed`) and the movements side by side below (joint
  angles over speed, up to 4 columns) beside the joint colour key and the info panels: the
  layout of ``--against`` comparisons;
- ``overview``: the 3D view (1/2 of the width), one speed plot with every shown movement, and
  one plot per joint with every movement in its colour (tabs; reach results: one tab more,
  their path errors).

A primitives file opens on VAF (%) and RMSE versus K (line charts in 2D views), the joint
colour key, the info panel, and the primitives grouped six per tab, one plot each with all
joints. A replay (``primopt replay
--rerun``, kind ``replay``) opens on the arm moving (planned ghost, simulated solid) above the
hand error over time, beside one plot per joint (planned vs simulated) and the effort used
against its limit; one tab per movement replayed. The time panel shows the ``time``
timeline, paused (at its start); the other panels are collapsed.

Legends stay off the curves: none where the colours are explained by the title (speeds,
every movement of a joint, planned vs simulated), else in a corner with short names.

Uses rerun (its ``blueprint`` module) inside the functions, and :mod:`primopt.viz.style`.
May use: numpy, rerun, :mod:`primopt.errors`, :mod:`primopt.viz.style`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from primopt.errors import InputError
from primopt.viz import style

if TYPE_CHECKING:
    import rerun.blueprint as rrb

#: Layouts of a recording of movements.
LAYOUTS = ("single", "compare", "overview")
#: Primitives per tab of a primitives recording.
PRIMITIVES_PER_TAB = 6
#: Columns of movements side by side in the ``compare`` layout.
COMPARE_COLUMNS = 4
#: The ``compare`` layout's camera without the points to frame (:attr:`Shown.sight`):
#: closer by this factor (its 3D view is wide and low).
COMPARE_ZOOM = 0.7
#: Rows of the ``compare`` layout: the 3D view, the movements below.
COMPARE_ROWS = (3, 2)
#: Where the 3D cameras look from, relative to what they look at (x forward, y left, z up):
#: in front of the arm, on its right side, a little above.
EYE_DIRECTION = (1.0, -1.0, 0.6)
#: Vertical field of view of a Rerun 3D view, rad (re_view_spatial's ``Eye::DEFAULT_FOV_Y``,
#: 55 deg; the horizontal one follows from the view's aspect).
FOV_Y = math.radians(55.0)
#: The window a layout's camera is framed for, px (width, height): the screenshots'.
WINDOW_PX = (1600.0, 1000.0)
#: Height the viewer's top bar and collapsed time panel take, and a view's title bar, px.
CHROME_PX = 70.0
TITLE_PX = 28.0
#: Fraction of a 3D view's half-width and half-height the framed points may fill (room for
#: the markers' and capsules' radii and the labels).
FILL = 0.85
#: Corner of the legend of a joint-angle plot (names ``1 R_SHOULDER_P``, in chain order).
JOINT_LEGEND = "RightTop"
#: Room left above the joint curves for that legend, as a fraction of their range.
LEGEND_ROOM = 1.0
#: The balance entities of a standing robot's movements after the first left out of the 3D
#: view (:func:`hidden`).
FADED_BALANCE = ("com", "com_drop", "zmp", "support/**")
#: What the 3D view's title adds when a robot's balance is drawn.
BALANCE_KEY = "; CoM (pink), ZMP (yellow), support polygon (white; green: shrunk by the margin)"


@dataclass(frozen=True)
class Shown:
    """What a recording holds, as its layout needs it.

    Parameters
    ----------
    kind
        ``database``, ``reach``, ``primitives`` or ``replay``.
    movements
        Indices of the movements logged under ``/movement/{i}``, in colour order.
    joints
        Joint names (entity-path parts) of the movements, for the per-joint plots.
    against
        Movements that have a compared movement under ``/against/{i}``.
    primitives
        Primitive indices logged under ``/primitives/{k}``; ``centered``: a mean is logged too.
    ground_z
        Height of the ground grid, m.
    eye
        Camera of the 3D view: (position, look target), m (None: Rerun's default).
    angles
        ``(movement, lowest, highest)`` joint angle of each movement (and its compared
        movement), rad: the joint plots leave room above the curves for their legend.
    titles
        ``(movement, title)``: how the views call a movement (default ``movement {i}``; a
        reach result: ``result 0 (K = 8): to x, y, z m``).
    reach
        Movements with coefficients (reach results): their path error and coefficients
        are shown (``/movement/{i}/hand/path_error_mm``, ``/movement/{i}/coefficients``).
    distances
        ``(movement, distance)``: how far the task of the compared movement is from the
        movement's (target distance, m); named in the titles of ``compare``.
    sight
        Points the 3D view must show, m: every arm (shoulder to hand) at every sample, the
        hand paths, references and targets, of the movements and the compared ones; the
        ``compare`` camera is framed on them (:func:`framed`; empty: :func:`closer`).
    balance
        ``(movement, camera)`` of each movement whose balance is logged
        (``/movement/{i}/balance``, :mod:`primopt.viz.balance`): its tab adds the support
        polygon seen from above through ``camera`` (position, look target, m) beside its
        CoM and ZMP margins.
    """

    kind: str
    movements: tuple[int, ...] = ()
    joints: tuple[str, ...] = ()
    against: tuple[int, ...] = ()
    primitives: tuple[int, ...] = ()
    centered: bool = False
    ground_z: float = 0.0
    eye: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    angles: tuple[tuple[int, float, float], ...] = ()
    titles: tuple[tuple[int, str], ...] = ()
    reach: tuple[int, ...] = ()
    distances: tuple[tuple[int, float], ...] = ()
    sight: tuple[tuple[float, float, float], ...] = ()
    balance: tuple[
        tuple[int, tuple[tuple[float, float, float], tuple[float, float, float]]], ...
    ] = ()

    def title(self, i: int) -> str:
        """The title of movement ``i`` (its tab): ``movement 3``, ``result 0 (K = 8): to ...``."""
        return dict(self.titles).get(i, f"movement {i}")

    def short(self, i: int) -> str:
        """The title of movement ``i`` in its plots: the title up to its colon."""
        return self.title(i).partition(": ")[0]

    def compared(self, i: int) -> str:
        """``, light: compared (stored task 34.6 mm away)`` for a compared movement, else ``""``."""
        if i not in self.against:
            return ""
        distance = dict(self.distances).get(i)
        away = "" if distance is None else f" (task {1e3 * distance:.1f} mm away)"
        return f", light: compared{away}"


def default_layout(shown: Shown) -> str:
    """``compare`` with compared movements, ``overview`` above 4 movements, else ``single``."""
    if shown.against:
        return "compare"
    return "overview" if len(shown.movements) > 4 else "single"


def check_layout(layout: str | None) -> None:
    """Raise InputError unless ``layout`` is None or one of :data:`LAYOUTS`."""
    if layout is not None and layout not in LAYOUTS:
        raise InputError("layout", layout, f"one of {', '.join(LAYOUTS)}")


def blueprint(shown: Shown, layout: str | None = None) -> rrb.Blueprint:
    """The blueprint of a recording: ``layout`` (default :func:`default_layout`) of ``shown``."""
    import rerun.blueprint as rrb

    check_layout(layout)
    if shown.kind == "primitives":
        root = _primitives(shown)
    elif shown.kind == "replay":
        root = _replay(shown)
    else:
        layout = layout or default_layout(shown)
        root = {"single": _single, "compare": _compare, "overview": _overview}[layout](shown)
    return rrb.Blueprint(
        root,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="time", play_state="paused", state="collapsed"),
        auto_layout=False,
        auto_views=False,
    )


# ------------------------------------------------------------------------------- views
def hidden(shown: Shown) -> list[str]:
    """The 3D view's exclusions: links and joint markers of every arm but the first shown.

    The other movements' arms (and every compared movement's) show as their see-through
    skeleton lines, so that one arm can be followed; a replay shows its planned arm so. Of a
    standing robot's other movements only the CoM's and the ZMP's ground paths show (their
    moving points, the CoM's drop line and the same support polygon again are left out).
    """
    out = []
    roots = [f"/movement/{i}" for i in shown.movements[1:]]
    roots += [f"/against/{i}" for i in shown.against]
    if shown.kind == "replay":
        roots = [f"/replay/{i}" for i in shown.movements]
        parts = ["arm/planned/links/**", "arm/planned/joints"]
    else:
        parts = ["arm/links/**", "arm/joints"]
    for root in roots:
        out += [f"- {root}/{part}" for part in parts]
    balanced = {i for i, _ in shown.balance}
    for i in shown.movements[1:]:
        if i in balanced and shown.kind != "replay":
            out += [f"- /movement/{i}/balance/{part}" for part in FADED_BALANCE]
    return out


def _space(
    shown: Shown,
    contents: Sequence[str] = ("+ /", "+ /movement/**", "+ /against/**", "+ /scene/**"),
    name: str = "3D: arm, hand paths, min-jerk references (grey), targets",
) -> Any:
    import rerun as rr
    import rerun.blueprint as rrb

    contents = [*contents, *hidden(shown)]
    if shown.balance:
        name += BALANCE_KEY
    eye = None
    if shown.eye is not None:
        eye = rrb.archetypes.EyeControls3D(
            position=shown.eye[0], look_target=shown.eye[1], eye_up=(0.0, 0.0, 1.0)
        )
    return rrb.Spatial3DView(
        origin="/",
        eye_controls=eye,
        contents=list(contents),
        name=name,
        line_grid=rrb.archetypes.LineGrid3D(
            visible=True,
            spacing=0.1,
            plane=rr.components.Plane3D((0.0, 0.0, 1.0), shown.ground_z),
            color=(90, 90, 90, 255),
        ),
    )


def _joint_key(origin: str = "/joint_key") -> Any:
    """The joint colour key (:func:`primopt.viz.record.log_joint_key`) in a 2D view."""
    import rerun.blueprint as rrb

    return rrb.Spatial2DView(
        origin=origin,
        name="joint colours (every plot)",
        visual_bounds=rrb.VisualBounds2D(x_range=(-60.0, 320.0), y_range=(0.0, 120.0)),
    )


def _joints(shown: Shown, i: int, *, legend: bool = True) -> Any:
    import rerun.blueprint as rrb

    contents = [f"+ /movement/{i}/joint_angles"]
    if i in shown.against:
        contents.append(f"+ /against/{i}/joint_angles")
    axis = None
    for movement, low, high in shown.angles:
        if movement == i:
            span = max(high - low, 1e-3)
            axis = rrb.ScalarAxis(range=(low - 0.05 * span, high + LEGEND_ROOM * span))
    return rrb.TimeSeriesView(
        origin="/",
        contents=contents,
        name=f"{shown.short(i)}: joint angles (rad){shown.compared(i)}",
        axis_y=axis if legend else None,
        plot_legend=rrb.PlotLegend(JOINT_LEGEND, visible=True) if legend else _no_legend(),
    )


def _speed(shown: Shown, movements: Sequence[int], name: str, *, legend: bool = False) -> Any:
    import rerun.blueprint as rrb

    contents = []
    for i in movements:
        contents += [f"+ /movement/{i}/hand/speed", f"+ /movement/{i}/hand/reference_speed"]
        if i in shown.against:
            contents.append(f"+ /against/{i}/hand/speed")
    return rrb.TimeSeriesView(
        origin="/",
        contents=contents,
        name=name,
        plot_legend=rrb.PlotLegend(visible=legend),
    )


def _movement_speed(shown: Shown, i: int) -> Any:
    light = ", light: compared" if i in shown.against else ""
    return _speed(shown, [i], f"{shown.short(i)}: hand speed vs min-jerk (grey){light} (m/s)")


def _reach_views(shown: Shown, i: int) -> Any:
    """A reach result's path error over time and its K coefficients, side by side."""
    import rerun.blueprint as rrb

    contents = [f"+ /movement/{i}/hand/path_error_mm"]
    if i in shown.against:
        contents.append(f"+ /against/{i}/hand/path_error_mm")
    error = rrb.TimeSeriesView(
        origin="/",
        contents=contents,
        name=f"path error (mm){', light: compared' if len(contents) > 1 else ''}",
        plot_legend=_no_legend(),
    )
    coefficients = rrb.BarChartView(
        origin=f"/movement/{i}/coefficients",
        name="coefficients alpha_k, k = 1..K",
        plot_legend=_no_legend(),
    )
    return rrb.Horizontal(error, coefficients, column_shares=[1, 1])


def _info(shown: Shown) -> Any:
    import rerun.blueprint as rrb

    docs = [rrb.TextDocumentView(origin="/info", name="task and status")]
    docs += [
        rrb.TextDocumentView(origin=f"/movement/{i}/info", name=f"movement {i}")
        for i in shown.movements
    ]
    docs += [
        rrb.TextDocumentView(origin=f"/against/{i}/info", name=f"compared {i}")
        for i in shown.against
    ]
    return rrb.Tabs(*docs, name="info")


def _margins(movements: Sequence[int], name: str) -> Any:
    """The CoM and ZMP margins (mm) of ``movements`` over time, and their asked margins.

    No legend (it would hide the curves' lows): the colours are the 3D view's (its title).
    """
    import rerun.blueprint as rrb

    contents = [
        f"+ /movement/{i}/balance/{series}"
        for i in movements
        for series in ("com_margin_mm", "zmp_margin_mm", "asked_margin_mm")
    ]
    return rrb.TimeSeriesView(origin="/", contents=contents, name=name, plot_legend=_no_legend())


def _balance_views(shown: Shown, i: int) -> Any:
    """Movement ``i``'s support polygon seen from above, beside its margins over time."""
    import rerun.blueprint as rrb

    position, target = dict(shown.balance)[i]
    above = rrb.Spatial3DView(
        origin="/",
        # on the ground only: the CoM itself and its drop line, high above, would hide it
        contents=[
            "+ /",
            f"+ /movement/{i}/balance/**",
            f"- /movement/{i}/balance/com",
            f"- /movement/{i}/balance/com_drop",
        ],
        name="support polygon from above",
        eye_controls=rrb.archetypes.EyeControls3D(
            position=position, look_target=target, eye_up=(1.0, 0.0, 0.0)
        ),
    )
    margins = _margins([i], "CoM, ZMP margins (mm)")
    return rrb.Horizontal(above, margins, column_shares=[1, 1])


def _pair(shown: Shown, i: int, *, legend: bool = True) -> Any:
    import rerun.blueprint as rrb

    joints = _joints(shown, i, legend=legend)
    name = f"{shown.title(i)}{shown.compared(i)}"
    rows, shares = [joints, _movement_speed(shown, i)], [3, 2]
    if i in shown.reach:
        rows.append(_reach_views(shown, i))
        shares.append(2)
    if i in dict(shown.balance):
        rows.append(_balance_views(shown, i))
        shares.append(3)
    return rrb.Vertical(*rows, row_shares=shares, name=name)


# ------------------------------------------------------------------------------- layouts
def _single(shown: Shown) -> Any:
    import rerun.blueprint as rrb

    plots = rrb.Tabs(*(_pair(shown, i) for i in shown.movements), name="movements")
    side = rrb.Vertical(plots, _info(shown), row_shares=[3, 1])
    return rrb.Horizontal(_space(shown), side, column_shares=[3, 2])


def _compare(shown: Shown) -> Any:
    import rerun.blueprint as rrb

    # small plots, compared movements doubling the series: the joint key beside, no legends
    pairs = [_pair(shown, i, legend=False) for i in shown.movements]
    columns = min(COMPARE_COLUMNS, max(1, len(pairs)))
    grid = rrb.Grid(*pairs, grid_columns=columns, name="movements side by side")
    side = rrb.Vertical(_joint_key(), _info(shown), row_shares=[1, 2])
    below = rrb.Horizontal(grid, side, column_shares=[3, 1])
    eye = closer(shown.eye)
    if shown.sight:  # the whole arm at every sample, in the view's wide aspect
        eye = framed(shown.sight, view_aspect(1.0, COMPARE_ROWS[0] / sum(COMPARE_ROWS)))
    space = _space(replace(shown, eye=eye), name=_compare_space_name(shown))
    return rrb.Vertical(space, below, row_shares=list(COMPARE_ROWS))


def _compare_space_name(shown: Shown) -> str:
    """The 3D view's title of ``compare``: what is light, and how far its tasks are."""
    name = "3D: arm, hand paths, min-jerk references (grey), targets"
    distances = [d for i, d in shown.distances if i in shown.against]
    if not distances:
        return name
    if len(distances) == 1:
        return f"{name}; light: the nearest stored task, {1e3 * distances[0]:.1f} mm away"
    return f"{name}; light: the nearest stored tasks, up to {1e3 * max(distances):.1f} mm away"


def closer(
    eye: tuple[tuple[float, float, float], tuple[float, float, float]] | None,
    factor: float = COMPARE_ZOOM,
) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
    """The camera ``eye`` moved towards its look target by ``factor`` (a wide, low 3D view)."""
    if eye is None:
        return None
    (position, target) = eye
    moved = tuple(t + factor * (p - t) for p, t in zip(position, target, strict=True))
    return moved, target  # type: ignore[return-value]


def view_aspect(width_share: float, height_share: float) -> float:
    """Width / height of a view given ``width_share`` and ``height_share`` of the window.

    The window is :data:`WINDOW_PX`, less :data:`CHROME_PX` of height; the view's own
    title bar (:data:`TITLE_PX`) is not drawn on.
    """
    width = WINDOW_PX[0] * width_share
    height = (WINDOW_PX[1] - CHROME_PX) * height_share - TITLE_PX
    return width / max(height, 1.0)


def framed(
    points: Sequence[Sequence[float]] | np.ndarray,
    aspect: float,
    *,
    direction: Sequence[float] = EYE_DIRECTION,
    fov_y: float = FOV_Y,
    fill: float = FILL,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A camera (position, look target), m, from ``direction`` that sees every point.

    Parameters
    ----------
    points
        Points to show, shape (P, 3), m.
    aspect
        Width / height of the 3D view (:func:`view_aspect`).
    direction
        Where the camera is, seen from its look target (z up stays up on the screen).
    fov_y
        Vertical field of view of the view, rad (Rerun's default :data:`FOV_Y`); the
        horizontal one is ``2 atan(aspect tan(fov_y / 2))``.
    fill
        Fraction of the half-width and half-height the farthest points may reach.

    Returns
    -------
    tuple
        The eye position and its look target, m: the look target is the middle of the
        points' extent across and along the line of sight, and the eye is as near as it can
        be with every point inside ``fill`` of the view (perspective, each point at its own
        depth).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    back = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    forward = -back
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    basis = np.stack([right, up, forward])  # rows: across, up, along the line of sight
    local = p @ basis.T
    middle = (local.min(axis=0) + local.max(axis=0)) / 2
    x, y, depth = (local - middle).T
    half_y = fill * math.tan(fov_y / 2)
    half_x = aspect * half_y
    # a point at `depth` beyond the look target is seen at D + depth from an eye D away
    distance = max(
        float(np.max(np.abs(x) / half_x - depth)),
        float(np.max(np.abs(y) / half_y - depth)),
        float(np.max(-depth)) + 0.05,  # everything in front of the eye
    )
    target = middle @ basis
    position = target + distance * back
    return (
        tuple(float(v) for v in position),  # type: ignore[return-value]
        tuple(float(v) for v in target),  # type: ignore[return-value]
    )


def _overview(shown: Shown) -> Any:
    import rerun as rr
    import rerun.blueprint as rrb

    per_joint = []
    for name in shown.joints:
        overrides = {
            f"/movement/{i}/joints/{name}": rr.SeriesLines.from_fields(
                colors=[style.colour(position)], names=[f"movement {i}"]
            )
            for position, i in enumerate(shown.movements)
        }
        per_joint.append(
            rrb.TimeSeriesView(
                origin="/",
                contents=[f"+ /movement/{i}/joints/{name}" for i in shown.movements],
                name=f"{name} (rad), every movement",
                overrides=overrides,
                plot_legend=_no_legend(),
            )
        )
    speed = _speed(
        shown,
        shown.movements,
        "hand speed (colours) vs min-jerk (grey) (m/s), every movement",
        legend=False,
    )
    if shown.reach:  # reach results: their path errors, one tab more
        per_joint.append(
            rrb.TimeSeriesView(
                origin="/",
                contents=[f"+ /movement/{i}/hand/path_error_mm" for i in shown.reach],
                name="path error (mm), every result",
                plot_legend=_no_legend(),
            )
        )
    if shown.balance:  # standing robots: their CoM and ZMP margins, one tab more
        balanced = [i for i, _ in shown.balance]
        per_joint.append(_margins(balanced, "CoM and ZMP margins (mm), every movement"))
    joints = rrb.Tabs(*per_joint, name="joint angles")
    side = rrb.Vertical(speed, joints, _info(shown), row_shares=[2, 2, 1])
    return rrb.Horizontal(_space(shown), side, column_shares=[1, 1])


def _chart(origin: str, name: str) -> Any:
    """The 2D view of a line chart of :func:`primopt.viz.record.log_line_chart`."""
    import rerun.blueprint as rrb

    bounds = rrb.VisualBounds2D(
        x_range=(0.0, style.CHART_WIDTH + 1.5 * style.CHART_MARGIN),
        y_range=(0.0, style.CHART_HEIGHT + 2 * style.CHART_MARGIN),
    )
    return rrb.Spatial2DView(origin=origin, name=name, visual_bounds=bounds)


def _primitives(shown: Shown) -> Any:
    import rerun.blueprint as rrb

    summary = rrb.Vertical(
        _chart("/primitives/by_k/vaf_chart", "VAF vs K (%, zoomed)"),
        _chart("/primitives/by_k/rmse_chart", "RMSE vs K (rad)"),
        _joint_key("/primitives/joint_key"),
        rrb.TextDocumentView(origin="/primitives/info", name="primitives"),
        row_shares=[2, 2, 1, 1],
    )
    ks = list(shown.primitives)
    tabs = []
    for start in range(0, len(ks), PRIMITIVES_PER_TAB):
        group = ks[start : start + PRIMITIVES_PER_TAB]
        views = [
            rrb.TimeSeriesView(
                origin=f"/primitives/{k}",
                name=f"primitive {k} (rad per unit)",
                plot_legend=_no_legend(),
            )
            for k in group
        ]
        name = f"primitives {group[0]}-{group[-1]}" if len(group) > 1 else f"primitive {group[0]}"
        tabs.append(rrb.Grid(*views, grid_columns=2, name=name))
    if shown.centered:
        mean = rrb.TimeSeriesView(
            origin="/primitives/mean", name="mean displacement (rad)", plot_legend=_no_legend()
        )
        tabs.append(mean)
    return rrb.Horizontal(summary, rrb.Tabs(*tabs, name="primitives"), column_shares=[1, 2])


def _no_legend() -> Any:
    import rerun.blueprint as rrb

    return rrb.PlotLegend(visible=False)


def _replay_movement(shown: Shown, i: int) -> Any:
    import rerun.blueprint as rrb

    root = f"/replay/{i}"
    space = _space(
        shown,
        ("+ /", f"+ {root}/arm/**", f"+ {root}/hand/**", "+ /scene/**"),
        f"movement {i}: simulated arm (solid), planned arm (ghost), hand paths",
    )
    error = rrb.TimeSeriesView(
        origin=f"{root}/hand_error_mm",
        name="hand error, simulated vs planned (mm)",
        plot_legend=_no_legend(),
    )
    joints = [
        rrb.TimeSeriesView(
            origin=f"{root}/joints/{name}",
            name=f"{name} (rad): planned vs simulated",
            plot_legend=_no_legend(),
        )
        for name in shown.joints
    ]
    grid = rrb.Grid(*joints, grid_columns=2, name="joint angles")
    effort = rrb.TimeSeriesView(
        origin=f"{root}/effort_use_pct",
        name="effort |applied| / limit (%), joint colours as above; red: limit",
        plot_legend=_no_legend(),
    )
    torques = rrb.TimeSeriesView(
        origin=f"{root}/effort", name="torques: command, applied, limit (N*m)"
    )
    info = rrb.TextDocumentView(origin=f"{root}/info", name="replay")
    below = rrb.Tabs(effort, torques, info, name="effort", active_tab=0)
    left = rrb.Vertical(space, error, row_shares=[3, 1])
    right = rrb.Vertical(grid, below, row_shares=[3, 2])
    return rrb.Horizontal(left, right, column_shares=[1, 1], name=f"movement {i}")


def _replay(shown: Shown) -> Any:
    import rerun.blueprint as rrb

    tabs = [_replay_movement(shown, i) for i in shown.movements]
    return tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs, name="replays")
