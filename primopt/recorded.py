"""The recorded human arm: the six joint angles of the UE-ADL files and the model name.

Plain data shared down the house: the human arm model builds its URDF on these joints
(:mod:`primopt.human.model`), and the primitives reader and the viewer name the joints of
recorded files by them (:mod:`primopt.primitives`, :mod:`primopt.viz.record`).
May use: nothing (every module may use it).
"""

#: ``model_name`` of a recorded UE-ADL database (one arm model per participant and side).
RECORDED_HUMAN_MODEL = "human_ue_adl"

#: The six joints, in chain order: (name, axis in its joint frame).
JOINTS = (
    ("shoulder_horizontal_adduction", (0.0, 0.0, 1.0)),
    ("shoulder_flexion", (0.0, -1.0, 0.0)),
    ("shoulder_internal_rotation", (1.0, 0.0, 0.0)),
    ("elbow_flexion", (0.0, -1.0, 0.0)),
    ("forearm_pronation", (1.0, 0.0, 0.0)),
    ("wrist_flexion", (0.0, 0.0, 1.0)),
)

#: The one joint convention of every human arm model and of the angles a recorded database
#: stores (``docs/mocap.md``, "One joint convention"): the nominal chain of :data:`JOINTS`,
#: segments along x, no fixed joint-frame rotation; left arms mirrored onto the right one.
#: Databases and primitives of recorded people carry it (``params.joint_convention``, each
#: source's ``joint_convention``).
JOINT_CONVENTION = "nominal-jcs-1"


def convention_refusal(what: str, convention: object, calibration: object) -> str | None:
    """Why a recorded file of ``convention`` and ``calibration`` cannot be read, or None.

    Files without a convention were written before it: a ``rigid`` (or C3D) import already
    had the nominal chain and its angles (read as they are, the identity conversion); a
    ``full`` import had fitted joint-frame rotations whose angles are another posture on
    every other model, and converting them needs the markers, so it is refused.
    """
    if convention == JOINT_CONVENTION or (convention is None and calibration != "full"):
        return None
    found = "no joint convention" if convention is None else f"joint convention {convention!r}"
    return (
        f"{what}: written with {found} (fitted elbow and wrist frame rotations), not "
        f"{JOINT_CONVENTION!r}: re-import it with primopt import-mocap (and re-extract)"
    )
