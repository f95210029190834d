"""Running a movement on a robot: timing, controller files, replays.

Time laws and limits (``timing``), controller files (``export``), MuJoCo replays (``replay``).
Import from the modules. May use: nothing (no code).
"""
