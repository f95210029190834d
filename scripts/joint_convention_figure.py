"""The figure of the one joint convention of the human arm models (docs/mocap.md).

Draws, from pinocchio's forward kinematics of a de Leva model (``primopt human-model``'s
chain, the same on every human model), the joint coordinate systems of the six joints:
(a) at q = 0, the straight arm pointing forward at shoulder height, each joint's axis with
its positive direction named; (b) a reach posture, the segment frames carried along; (c) the
same angles on a left arm, drawn in the lab after the mirror y -> -y. Writes one PNG.

    python scripts/joint_convention_figure.py docs/figures/joint_convention.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from primopt.human.model import BasePlacement, human_arm, human_urdf, new_person  # noqa: E402
from primopt.recorded import JOINTS  # noqa: E402

#: What a positive angle does, by joint (right arm; the left arm is its mirror image).
POSITIVE = (
    "q0 +: horizontal adduction (toward the midline)",
    "q1 +: flexion (arm up)",
    "q2 +: forearm plane turned laterally (external rotation)",
    "q3 +: elbow flexion (0 = straight, no hyperextension)",
    "q4 +: supination (about the forearm)",
    "q5 +: wrist toward the palm (flexion)",
)
#: The reach posture of panel (b) and (c), deg: a hand in front of the body, elbow bent.
POSTURE_DEG = (10.0, -40.0, -30.0, 80.0, -30.0, 15.0)
_COLOURS = ("tab:red", "tab:green", "tab:blue")


def _frames(q: np.ndarray) -> tuple[list[pin.SE3], np.ndarray]:
    """Each joint's frame (base frame) and the fingertip of a 1.75 m de Leva arm at ``q``."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "arm.urdf"
        path.write_text(human_urdf(new_person(1.75, 70.0, "M"), "right", BasePlacement.identity()))
        arm = human_arm(path)
    data = arm.model.createData()
    pin.forwardKinematics(arm.model, data, q)
    frames = [data.oMi[arm.model.getJointId(name)].copy() for name, _ in JOINTS]
    return frames, arm.hand(q[None])[0]


def _panel(ax, q: np.ndarray, title: str, mirror: bool, label_axes: bool) -> None:
    """One 3-D panel: the chain, the joint axes (thick) and the segment frames (thin)."""
    flip = np.diag([1.0, -1.0, 1.0]) if mirror else np.eye(3)
    frames, tip = _frames(q)
    points = np.array([f.translation for f in frames] + [tip]) @ flip.T
    ax.plot(*points.T, "-o", color="0.3", lw=3, ms=4)
    for i, (frame, (_, axis)) in enumerate(zip(frames, JOINTS, strict=True)):
        origin = flip @ frame.translation
        if i in (2, 4, 5):  # the segment frames after the shoulder, the pronation, the wrist
            for k in range(3):
                ax.quiver(*origin, *(flip @ frame.rotation[:, k] * 0.06), color=_COLOURS[k], lw=1)
        direction = flip @ frame.rotation @ np.asarray(axis) * 0.11
        ax.quiver(*origin, *direction, color="k", lw=2.2, arrow_length_ratio=0.25)
        if label_axes:
            ax.text(*(origin + direction * 1.15), f"q{i}", fontsize=9)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x forward (m)")
    ax.set_ylabel("y left (m)" if not mirror else "lab y (m)")
    ax.set_zlabel("z up (m)")
    ax.set_xlim(-0.1, 0.7)
    ax.set_ylim(-0.5, 0.5)
    ax.set_zlim(-0.45, 0.25)
    ax.set_box_aspect((0.8, 1.0, 0.7))
    ax.view_init(elev=18, azim=25)  # from in front of the person, a little to their left


def draw(out: str | Path) -> Path:
    """Draw the three panels into the PNG ``out``; return its path."""
    out = Path(out)
    fig = plt.figure(figsize=(15, 6.2))
    posture = ", ".join(f"{v:g}" for v in POSTURE_DEG)
    panels = (
        (np.zeros(6), "(a) q = 0: joint axes (black)", False, True),
        (np.radians(POSTURE_DEG), f"(b) right arm, q = ({posture}) deg", False, True),
        (np.radians(POSTURE_DEG), "(c) left arm, same angles (y -> -y)", True, False),
    )
    for k, (q, title, mirror, labels) in enumerate(panels):
        _panel(fig.add_subplot(1, 3, k + 1, projection="3d"), q, title, mirror, labels)
    legend = "\n".join(f"{name}: {text}" for (name, _), text in zip(JOINTS, POSITIVE, strict=True))
    fig.text(
        0.01,
        0.01,
        legend + "\nsegment frames: x red (along the segment), y green, z blue",
        fontsize=8.5,
        family="monospace",
        va="bottom",
    )
    fig.subplots_adjust(left=0.0, right=1.0, top=0.95, bottom=0.2, wspace=0.02)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line: the PNG to write."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="PNG to write")
    print(draw(parser.parse_args(argv).out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
