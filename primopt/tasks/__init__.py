"""Reaching task sets: the paper's grids and your own targets, their order, their placement.

``grids`` holds target sets, ``sequence`` the order of their movements (every target from every
other), ``placement`` a grid placed and checked for any arm. The former ``primopt.tasks``
names stay importable here. May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__, __all__ = lazy_names(
    __name__,
    """
    grids: Grid grid read_targets REST_POSTURE GRID_NAMES
    sequence: make_plan
    """,
)
