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
