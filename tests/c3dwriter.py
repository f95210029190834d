"""Write UE-ADL trials as C3D files (ezc3d) for the C3D import tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from primopt.human.readers import AngleTrial, MarkerTrial

#: The marker map of a UE-ADL right arm (points as cluster means, docs/mocap.md).
RIGHT_MAP = {
    "side": "right",
    "task": "forward",
    "shoulder": ["RSHO1", "RSHO2", "RSHO3", "RSHO4"],
    "elbow": ["RUAR1", "RUAR2", "RUAR3", "RUAR4", "RLAR1", "RLAR2", "RLAR3", "RLAR4"],
    "wrist": ["RLAR1", "RLAR2", "RLAR3", "RLAR4", "RHAN1", "RHAN2", "RHAN3", "RHAN4"],
    "hand": "RFTP",
    "opposite_shoulder": ["LSHO1", "LSHO2", "LSHO3", "LSHO4"],
}


def write_trial_c3d(markers: MarkerTrial, angles: AngleTrial | None, path: Path) -> None:
    """Markers as points (mm, ``POINT:LABELS``); angles, if given, as analog channels.

    The analog channels run at the point rate, one sample per frame: the angle rows first,
    nan after them (the angle file is shorter than the marker trial).
    """
    import ezc3d

    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [markers.rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(markers.markers)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d.add_parameter("POINT", "X_SCREEN", ["+X"])  # the Vicon lab's axes: z up
    c3d.add_parameter("POINT", "Y_SCREEN", ["+Z"])
    frames = markers.positions.shape[0]
    points = np.ones((4, len(markers.markers), frames))
    points[:3] = markers.positions.transpose(2, 1, 0) * 1000.0
    c3d["data"]["points"] = points
    if angles is not None:
        c3d["parameters"]["ANALOG"]["RATE"]["value"] = [markers.rate]
        c3d["parameters"]["ANALOG"]["LABELS"]["value"] = list(angles.columns)
        c3d["parameters"]["ANALOG"]["UNITS"]["value"] = ["deg"] * len(angles.columns)
        analogs = np.full((1, len(angles.columns), frames), np.nan)
        analogs[0, :, : angles.values.shape[0]] = angles.values.T
        c3d["data"]["analogs"] = analogs
    c3d.write(str(path))


def read_analogs(path: Path) -> tuple[list[str], np.ndarray]:
    """Analog labels and samples (channels, frames) of a C3D file, read with ezc3d."""
    import ezc3d

    c3d = ezc3d.c3d(str(path))
    return list(c3d["parameters"]["ANALOG"]["LABELS"]["value"]), c3d["data"]["analogs"][0]


def write_aligned_angles_c3d(
    markers: MarkerTrial,
    angles: AngleTrial,
    onset: int,
    path: Path,
    *,
    analog_columns: tuple[str, ...],
    point_columns: tuple[str, ...],
    per_frame: int = 2,
) -> np.ndarray:
    """Markers, and angles at their marker frames as a lab's export stores them.

    The angle file's rows stand at frames ``onset...``; before and after, the first and last
    row are held (an export has angles at every frame). ``analog_columns`` become analog
    channels at ``per_frame`` samples a frame (each value repeated), ``point_columns`` the x
    components of points named after them (y, z zero), as Vicon writes model angles.
    Returns the angles written, (F, columns) deg, analog columns first.
    """
    import ezc3d

    frames = markers.positions.shape[0]
    columns = (*analog_columns, *point_columns)
    rows = np.column_stack([angles.column(c) for c in columns])
    at = np.clip(np.arange(frames) - onset, 0, len(rows) - 1)
    held = rows[at]
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [markers.rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = [*markers.markers, *point_columns]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d.add_parameter("POINT", "X_SCREEN", ["+X"])  # the Vicon lab's axes: z up
    c3d.add_parameter("POINT", "Y_SCREEN", ["+Z"])
    points = np.zeros((4, len(markers.markers) + len(point_columns), frames))
    points[3] = 1.0
    points[:3, : len(markers.markers)] = markers.positions.transpose(2, 1, 0) * 1000.0
    points[0, len(markers.markers) :] = held[:, len(analog_columns) :].T
    c3d["data"]["points"] = points
    c3d["parameters"]["ANALOG"]["RATE"]["value"] = [markers.rate * per_frame]
    c3d["parameters"]["ANALOG"]["LABELS"]["value"] = list(analog_columns)
    c3d["parameters"]["ANALOG"]["UNITS"]["value"] = ["deg"] * len(analog_columns)
    analogs = np.repeat(held[:, : len(analog_columns)].T, per_frame, axis=1)
    c3d["data"]["analogs"] = analogs[None]
    c3d.write(str(path))
    return held
