"""Replay benchmark: computed-torque and PD replays in MuJoCo on example-robot-data arms.

For each arm: a rest-to-rest minimum-jerk joint move (every joint 0.3 rad from the rest
posture, inward from the nearer limit) of ``--duration`` s at ``--rate`` Hz, its torques by
pinocchio's RNEA with gravity and damping, replayed with ``computed-torque`` and ``pd`` at the
time step rule's physics step, and ``pd`` at 1 ms (the step before the rule). Errors are those
of :func:`primopt.robot.replay.replay` (the state after each control period). Prints a table
and one JSON line.

    python scripts/bench_replay.py --arms ur10,tiago,pr2,panda,talos_right_arm
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import time
import warnings
from pathlib import Path

import numpy as np

from primopt.arm import ArmModel
from primopt.metrics import min_jerk_profile
from primopt.robot.export import Trajectory, gravity_arm, torques
from primopt.robot.replay import mujoco_model, replay

#: name: (URDF under example-robot-data's robots folder, tip frame)
ARMS = {
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "tiago": ("tiago_description/robots/tiago.urdf", "arm_7_link"),
    "pr2": ("pr2_description/urdf/pr2.urdf", "r_gripper_palm_link"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand"),
    "talos_right_arm": ("talos_data/robots/talos_full_v2.urdf", "gripper_right_base_link"),
    "g1_right_arm": ("g1_description/urdf/g1_29dof_rev_1_0.urdf", "right_wrist_yaw_link"),
}


def robots_dir() -> Path:
    """example-robot-data's robots folder."""
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))


def rest_to_rest(arm: ArmModel, duration: float, rate: float, step: float = 0.3) -> Trajectory:
    """A minimum-jerk joint move of ``step`` rad per joint from the rest posture, at ``rate`` Hz."""
    q0 = arm.rest_posture
    sign = np.where(np.isfinite(arm.upper) & (arm.upper - q0 < step + 0.05), -1.0, 1.0)
    delta = sign * step
    t = np.arange(round(duration * rate) + 1) / rate
    s = t / duration
    q = q0 + min_jerk_profile(s)[:, None] * delta
    qd = min_jerk_profile(s, 1)[:, None] * delta / duration
    qdd = min_jerk_profile(s, 2)[:, None] * delta / duration**2
    tau = torques(gravity_arm(arm), q, qd, qdd)
    return Trajectory(0, t, q, qd, qdd, tau, tuple(arm.joint_names))


def bench(names: list[str], duration: float = 2.0, rate: float = 100.0) -> list[dict]:
    """One row per arm and replay: errors, saturation, physics step, CPU time."""
    rows = []
    for name in names:
        urdf, tip = ARMS[name]
        arm = ArmModel(robots_dir() / urdf, tip)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            model = mujoco_model(arm)
        tr = rest_to_rest(arm, duration, rate)
        for controller, timestep in (("computed-torque", None), ("pd", None), ("pd", 1e-3)):
            start = time.process_time()
            m = replay(arm, tr, controller=controller, model=model, timestep=timestep).metrics
            rows.append(
                {
                    "arm": name,
                    "n": arm.n,
                    "controller": controller,
                    "timestep_s": m["timestep_s"],
                    "stiffest_mode": m["stiffest_mode"],
                    "hand_rms_error_mm": 1e3 * m["hand_rms_error_m"],
                    "final_hand_error_mm": 1e3 * m["final_hand_error_m"],
                    "joint_max_error_rad": m["joint_max_error_rad"],
                    "saturation_s": m["saturation_s"],
                    "ok": m["ok"],
                    "cpu_s": time.process_time() - start,
                    "repaired_inertias": len(caught),
                }
            )
    return rows


#: The columns of :func:`table`.
COLUMNS = (
    "arm (n, lambda_max)", "controller", "step (ms)", "hand RMS (mm)", "final hand (mm)",
    "joint max (rad)", "saturated (s)", "ok", "CPU (s)",
)  # fmt: skip


def table(rows: list[dict]) -> str:
    """A Markdown table of :func:`bench`'s rows (:data:`COLUMNS`)."""

    def cells(r: dict) -> list[str]:
        return [
            f"{r['arm']} ({r['n']}, {r['stiffest_mode']:.3g})", r["controller"],
            f"{1e3 * r['timestep_s']:.3g}", f"{r['hand_rms_error_mm']:.3g}",
            f"{r['final_hand_error_mm']:.3g}", f"{r['joint_max_error_rad']:.2g}",
            f"{r['saturation_s']:.3g}", "yes" if r["ok"] else "NO", f"{r['cpu_s']:.2f}",
        ]  # fmt: skip

    lines = [COLUMNS, ["---"] * len(COLUMNS), *(cells(r) for r in rows)]
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark from the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", default="ur10,tiago,pr2,panda,talos_right_arm")
    parser.add_argument("--duration", type=float, default=2.0, help="s [2]")
    parser.add_argument("--rate", type=float, default=100.0, help="control rate, Hz [100]")
    args = parser.parse_args(argv)
    rows = bench(args.arms.split(","), args.duration, args.rate)
    print(table(rows))
    print(json.dumps({"bench": "replay", "rows": rows}))


if __name__ == "__main__":
    main()
