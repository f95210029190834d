"""Rerun inspection of primopt files: databases, primitives and reach results.

:func:`view` (``primopt view``) logs a file into a recording with a layout (blueprint) and
saves it as an ``.rrd`` file or spawns the viewer; :func:`log_database`,
:func:`log_primitives` and :func:`log_reach` log into a recording the caller owns. The entity
tree, the timelines and the layouts are documented in ``docs/rerun.md``.

Modules, one concern each (none imports rerun at import time, so ``import primopt.viz``
does not need it):

- :mod:`primopt.viz.entities`: entity-path parts and timelines;
- :mod:`primopt.viz.style`: the palette (one colour per movement) and marker sizes;
- :mod:`primopt.viz.robot`: the arm drawn from its model (meshes or capsules, skeleton,
  URDF frames) and the scenery (view coordinates, torso, ground height);
- :mod:`primopt.viz.balance`: a standing robot's balance (CoM, ZMP, support polygon);
- :mod:`primopt.viz.meshes`: link meshes as Rerun assets (``.dae`` and other formats
  converted to glTF, the ``meshes`` extra);
- :mod:`primopt.viz.record`: logging databases, primitives and reach results;
- :mod:`primopt.viz.layout`: the blueprints (layouts ``single``, ``compare``, ``overview``);
- :mod:`primopt.viz.show`: the entry point :func:`view` (selection, ``--against``, layout).
May use: the :mod:`primopt.viz` modules and :mod:`primopt.files` (the selection strings,
``0-9,15``), re-exported.
"""

from primopt.files import parse_selection
from primopt.viz.layout import LAYOUTS, Shown, blueprint
from primopt.viz.record import log_database, log_primitives, log_reach, read_reach_results
from primopt.viz.robot import AXIS_LENGTH_M, skeleton
from primopt.viz.show import (
    APPLICATION_ID,
    KINDS,
    MAX_DISTANCE_M,
    MAX_SHOWN,
    ViewerError,
    detect_kind,
    view,
)

__all__ = [
    "APPLICATION_ID",
    "AXIS_LENGTH_M",
    "KINDS",
    "LAYOUTS",
    "MAX_DISTANCE_M",
    "MAX_SHOWN",
    "Shown",
    "ViewerError",
    "detect_kind",
    "log_database",
    "log_primitives",
    "log_reach",
    "parse_selection",
    "blueprint",
    "read_reach_results",
    "skeleton",
    "view",
]
