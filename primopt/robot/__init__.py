"""Running a movement on a robot: time laws, controller files, MuJoCo replays.

Modules: ``timing``, ``export``, ``replay``. Its public names,
below, are loaded from their modules on first use.
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__ = lazy_names(
    __name__,
    {
        "Limits": "primopt.robot.timing",
        "JointPath": "primopt.robot.timing",
        "shortest_duration": "primopt.robot.timing",
        "Trajectory": "primopt.robot.export",
        "write_trajectories": "primopt.robot.export",
        "read_trajectories": "primopt.robot.export",
        "Replay": "primopt.robot.replay",
    },
)
