"""The independent reference of a standing robot's balance tests: pinocchio on the whole URDF."""

from pathlib import Path

import numpy as np
import pinocchio as pin


def reference_com(urdf: Path, arm, q: np.ndarray) -> np.ndarray:
    """The CoM (3,) m of the full URDF (free-flyer root at the origin) in the arm's base frame.

    Every joint of the URDF at the arm's locked values and the chain's ``q`` (n,) rad:
    pinocchio's ``centerOfMass``, nothing of primopt's own models.
    """
    full = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = full.createData()
    qf = pin.neutral(full)
    for name, value in [*arm.locked.items(), *zip(arm.joint_names, q, strict=True)]:
        qf[full.joints[full.getJointId(name)].idx_q] = value
    com = pin.centerOfMass(full, data, qf)
    pin.framesForwardKinematics(full, data, qf)
    return data.oMf[full.getFrameId(arm.base_frame)].actInv(com)
