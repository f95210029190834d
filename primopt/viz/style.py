"""How primopt recordings look: the movement palette, its tints and shades, sizes of markers.

One colour per shown movement (by its position in the selection), used for everything of
that movement in the 3D view: the arm, the hand path, the hand marker, the target, and its
hand speed. The first movement shown is drawn solid, the others faded (see-through
skeleton lines, :data:`FADED_ALPHA`) so that one arm can be followed. Joint curves have one
hue per joint, in chain order (:func:`joint_colour`), the same in every movement's plot;
the minimum-jerk reference is grey; the movement a movement is compared with
(``--against``) is a light tint of the same colours, drawn thinner. Pure Python: no rerun, no numpy.
May use: the standard library only.
"""

from __future__ import annotations

#: An RGB colour, 0-255 per channel.
Rgb = tuple[int, int, int]

#: Movement colours, in order (Tableau 10 without its grey, then three more).
PALETTE: tuple[Rgb, ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
    (255, 215, 0),
    (0, 128, 128),
    (174, 199, 232),
)
#: The minimum-jerk reference (path and speed) of every movement.
REFERENCE: Rgb = (150, 150, 150)
#: The HRP-2 torso and other static scenery.
SCENERY: Rgb = (110, 110, 120)

#: Radius of the hand marker (the hand at the current time), m: wider than a link, so it
#: shows around the hand's capsule.
HAND_MARKER_RADIUS_M = 0.03
#: Radius of the target marker, m.
TARGET_RADIUS_M = 0.024
#: Radius of the hand path line, m.
PATH_RADIUS_M = 0.004
#: Radius of the minimum-jerk reference line, m.
REFERENCE_RADIUS_M = 0.002
#: Radius of the capsules drawn between joints of an arm without link meshes, m.
LINK_RADIUS_M = 0.022
#: Radius of the joint markers (small: they must not hide the targets and hands), m.
JOINT_MARKER_RADIUS_M = 0.012
#: Colour of the joint markers and skeleton lines (dark grey).
JOINT_MARKER: Rgb = (60, 60, 60)
#: Opacity (0-255) of the skeleton lines the arms other than the first shown are drawn as.
FADED_ALPHA = 140
#: Width of a series line in the plots, points (the compared movement's: half of it).
LINE_WIDTH = 2.0
#: The effort limit line of the replay plots (red).
LIMIT: Rgb = (200, 30, 30)
#: A line chart drawn in a 2D view (VAF and RMSE against K): plot area and margin, view units.
CHART_WIDTH, CHART_HEIGHT, CHART_MARGIN = 600.0, 300.0, 60.0
#: An RGBA colour, 0-255 per channel.
Rgba = tuple[int, int, int, int]


def colour(position: int) -> Rgb:
    """Colour of the movement at ``position`` (0, 1, ...) of the shown selection."""
    return PALETTE[position % len(PALETTE)]


def hex_colour(rgb: Rgb) -> str:
    """``#rrggbb`` text of a colour (for the info panels)."""
    return "#" + "".join(f"{c:02x}" for c in rgb)


def mix(rgb: Rgb, other: Rgb, weight: float) -> Rgb:
    """``rgb`` moved towards ``other`` by ``weight`` in [0, 1] (0: rgb, 1: other)."""
    return tuple(round(a + (b - a) * weight) for a, b in zip(rgb, other, strict=True))  # type: ignore[return-value]


def tint(rgb: Rgb, weight: float = 0.55) -> Rgb:
    """A lighter version of ``rgb`` (towards white): the compared (``--against``) movement."""
    return mix(rgb, (255, 255, 255), weight)


def joint_colour(h: int) -> Rgb:
    """Hue of joint ``h`` (0 = the first joint of the chain) in every plot of joint angles."""
    return PALETTE[h % len(PALETTE)]


def faded(rgb: Rgb, alpha: int = FADED_ALPHA) -> Rgba:
    """``rgb`` with opacity ``alpha`` (0-255): an arm drawn behind the one to follow."""
    return (*rgb, int(alpha))
