"""The former home of the human recordings' readers, signal processing and import (a shim).

Everything moved into :mod:`primopt.human` (``readers``, ``signals``, ``trials``,
``importer``); the names are re-exported here so that ``from primopt.mocap import ...`` keeps
working. New code imports from :mod:`primopt.human`.
May use: :mod:`primopt.human` and :mod:`primopt.errors` only (re-exports, no code).
"""

from primopt.errors import TrialRejected
from primopt.human.importer import ARMS, LABELS, TASKS, ImportReport, import_mocap
from primopt.human.readers import (
    MAX_CELL,
    AngleTrial,
    MarkerTrial,
    read_angle_csv,
    read_c3d,
    read_marker_csv,
    write_c3d,
)
from primopt.human.signals import (
    ALIGN_CUTOFF_HZ,
    CUTOFF_HZ,
    MAX_GAP_FRAMES,
    align_speed,
    arm_frame,
    fill_gaps,
    lowpass,
)
from primopt.human.trials import (
    ANGLE_COLUMNS,
    LEFT_SIGNS,
    MAX_SPEED_FIT_RESIDUAL,
    SAMPLES,
    RecordedTrial,
    map_trial,
)

__all__ = [
    "ALIGN_CUTOFF_HZ",
    "ANGLE_COLUMNS",
    "ARMS",
    "CUTOFF_HZ",
    "LABELS",
    "LEFT_SIGNS",
    "MAX_CELL",
    "MAX_GAP_FRAMES",
    "MAX_SPEED_FIT_RESIDUAL",
    "SAMPLES",
    "TASKS",
    "AngleTrial",
    "ImportReport",
    "MarkerTrial",
    "RecordedTrial",
    "TrialRejected",
    "align_speed",
    "arm_frame",
    "fill_gaps",
    "import_mocap",
    "lowpass",
    "map_trial",
    "read_angle_csv",
    "read_c3d",
    "read_marker_csv",
    "write_c3d",
]
