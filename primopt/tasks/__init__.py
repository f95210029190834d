"""Reaching task sets: grids, your own targets, their sequence, their placement for an arm.

Modules: ``grids``, ``sequence``, ``placement``. Its public names,
below, are loaded from their modules on first use.
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__ = lazy_names(
    __name__,
    {
        "GRID_NAMES": "primopt.tasks.grids",
        "REST_POSTURE": "primopt.tasks.grids",
        "Grid": "primopt.tasks.grids",
        "grid": "primopt.tasks.grids",
        "read_targets": "primopt.tasks.grids",
        "make_plan": "primopt.tasks.sequence",
        "unreachable": "primopt.tasks.placement",
        "task_grid": "primopt.tasks.placement",
        "require_reachable": "primopt.tasks.placement",
    },
)
