"""How primopt recordings look: the movement palette, its tints and shades, sizes of markers.

One colour per shown movement (by its position in the selection), used for everything of
that movement in the 3D view and in the plots: the arm, the hand path, the hand marker, the
target, the hand speed; its joint curves are shades of that colour. The minimum-jerk
reference is grey; the movement it is compared with (``--against``) is a light tint of the
same colour. Pure Python: no rerun, no numpy.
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

#: Radius of the hand marker (the hand at the current time), m.
HAND_MARKER_RADIUS_M = 0.018
#: Radius of the target marker, m.
TARGET_RADIUS_M = 0.014
#: Radius of the hand path line, m.
PATH_RADIUS_M = 0.004
#: Radius of the minimum-jerk reference line, m.
REFERENCE_RADIUS_M = 0.002
#: Radius of the capsules drawn between joints of an arm without link meshes, m.
LINK_RADIUS_M = 0.025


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


def joint_shades(rgb: Rgb, n: int) -> list[Rgb]:
    """``n`` shades of ``rgb``, from darker to lighter: the joint curves of one movement."""
    if n <= 1:
        return [rgb] * n
    out = []
    for h in range(n):
        f = -0.45 + 1.0 * h / (n - 1)  # -0.45 (darker) ... +0.55 (lighter)
        out.append(mix(rgb, (0, 0, 0), -f) if f < 0 else tint(rgb, f))
    return out
