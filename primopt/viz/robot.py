"""The arm drawn as a robot: forward-kinematics skeleton and the URDF frame tree.

Uses pinocchio (through :class:`primopt.arm.ArmModel`) for the kinematics and rerun (imported
inside the functions) for logging.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from primopt.viz.entities import part as _part

if TYPE_CHECKING:
    import rerun as rr

    from primopt.arm import ArmModel

#: Length of the axes drawn at each URDF link frame, m.
AXIS_LENGTH_M = 0.05


def skeleton(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Points of the kinematic skeleton of postures ``q`` (J, n), shape (J, njoints + 1, 3), m.

    Per sample: the base origin, the origin of every joint (pinocchio ``forwardKinematics``)
    and the hand frame, in the base frame.
    """
    import pinocchio as pin

    model = arm.model
    data = model.createData()
    q = np.asarray(q, dtype=float)
    points = np.empty((len(q), model.njoints + 1, 3))
    for j, qj in enumerate(q):
        pin.forwardKinematics(model, data, qj)
        for i in range(model.njoints):
            points[j, i] = data.oMi[i].translation
        points[j, -1] = pin.updateFramePlacement(model, data, arm.tip_id).translation
    return points


def log_urdf_frames(
    rec: rr.RecordingStream,
    base: str,
    index: int,
    arm: ArmModel,
    q: np.ndarray,
    times: list[Any],
) -> str | None:
    """Animate the URDF frame tree of ``arm`` with Rerun's URDF support; a note on failure.

    Frames are named ``movement{index}/<link>``; the joint transforms (parent link -> child
    link) are logged on ``{base}/urdf/joints/<joint>`` (static for fixed joints and joints
    the model locks), the link axes on ``{base}/urdf/links/<link>``, and the root link is
    attached to the movement's entity frame ``tf#{base}``.
    """
    import rerun as rr

    try:
        tree = rr.urdf.UrdfTree.from_file_path(arm.urdf_path, frame_prefix=f"movement{index}/")
        prefix = tree.frame_prefix or ""
        root = tree.root_link().name
        column = {name: h for h, name in enumerate(arm.joint_names)}
        rec.log(
            f"{base}/urdf/root",
            rr.Transform3D(parent_frame=f"tf#{base}", child_frame=prefix + root),
            static=True,
        )
        links = [root]
        for joint in tree.joints():
            entity = f"{base}/urdf/joints/{_part(joint.name)}"
            if joint.name in column:
                values = q[:, column[joint.name]]
                cols = joint.compute_transform_columns(values.tolist(), clamp=False)
                rec.send_columns(entity, indexes=times, columns=cols)
            else:
                rec.log(entity, joint.compute_transform(0.0, clamp=False), static=True)
            links.append(joint.child_link)
        for link in links:
            rec.log(
                f"{base}/urdf/links/{_part(link)}",
                rr.CoordinateFrame(prefix + link),
                rr.TransformAxes3D(AXIS_LENGTH_M),
                static=True,
            )
    except Exception as error:  # Rerun's URDF support is experimental: fall back to the skeleton
        return f"URDF frames not logged (Rerun's URDF support failed: {error})"
    return None
