"""The command that shows what a URDF offers before any build: arm info.

``primopt arm info URDF`` lists the movable joints (type, limits, damping), the frames, and
for each moving body of the robot the arm primopt would pick with one of its links as
``--tip-frame`` (actuated joints, base frame, locked joints): a new user finds the tip frame
without pinocchio. Each arm is built by :class:`primopt.arm.ArmModel` itself, so what is shown
is what ``build-db --tip-frame`` does.
May use: :mod:`primopt.cli.options`, :mod:`primopt.cli.output`, :mod:`primopt.errors`;
:mod:`primopt.arm` and pinocchio inside the command.
"""

from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ET
from pathlib import Path

from primopt.cli.options import file_command
from primopt.cli.output import print_json
from primopt.errors import ModelError


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _urdf_joints(text: str, label: str) -> dict[str, dict[str, str]]:
    """URDF joint name -> its type, parent and child links, from the XML."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"cannot load URDF {label}: {exc}") from exc
    out = {}
    for joint in root.findall("joint"):  # not a <transmission>'s <joint>
        parent, child = joint.find("parent"), joint.find("child")
        out[str(joint.get("name"))] = {
            "type": str(joint.get("type")),
            "parent": None if parent is None else parent.get("link"),
            "child": None if child is None else child.get("link"),
        }
    return out


def arm_catalog(text: str, label: str) -> dict[str, object]:
    """What a URDF offers primopt: its movable joints, its frames and the arm of each tip.

    Parameters
    ----------
    text
        The URDF text.
    label
        The file's name, for messages.

    Returns
    -------
    dict
        ``robot``; ``joints`` (pinocchio's movable joints in tree order: ``name, type, parent,
        child, lower, upper`` (rad or m; null: none), ``velocity`` (rad/s or m/s),
        ``effort`` (N*m or N), ``damping`` (the URDF's, N*m*s/rad)); ``frames`` (``name``,
        ``type``: link, joint, fixed_joint, ...; ``joint``: the movable joint that moves it);
        ``shared_names`` (names several frames carry: a tip or base frame of that name is the
        link); ``tips`` (one per moving body: ``tip_frames``, its links, and the arm primopt
        picks for any of them, ``joints, base_frame, locked``, or ``error``: why not).
    """
    import pinocchio as pin

    from primopt.arm import ArmSpec

    kinds = _urdf_joints(text, label)
    try:
        full = pin.buildModelFromXML(text)
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"cannot load URDF {label}: {exc}") from exc
    joints = []
    for j in range(1, full.njoints):
        name, joint = str(full.names[j]), full.joints[j]
        urdf = kinds.get(name, {"type": joint.shortname(), "parent": None, "child": None})
        one = joint.nq == 1 and urdf["type"] != "continuous"
        i, v = joint.idx_q, joint.idx_v
        joints.append(
            {
                "name": name,
                **urdf,
                "lower": _finite(full.lowerPositionLimit[i]) if one else None,
                "upper": _finite(full.upperPositionLimit[i]) if one else None,
                "velocity": float(full.velocityLimit[v]),
                "effort": float(full.effortLimit[v]),
                "damping": float(full.damping[v]),
            }
        )
    frames = [
        {
            "name": str(f.name),
            "type": str(f.type.name).lower(),
            "joint": str(full.names[f.parentJoint]),
        }
        for f in full.frames
    ]
    counts: dict[str, int] = {}
    for f in frames:
        counts[f["name"]] = counts.get(f["name"], 0) + 1
    tips = []
    for j in range(1, full.njoints):
        links = [
            str(f.name) for f in full.frames if f.parentJoint == j and f.type == pin.FrameType.BODY
        ]
        if not links:
            continue
        row: dict[str, object] = {"tip_frames": links}
        try:
            arm = ArmSpec(urdf=text, tip_frame=links[-1], source=label).load()
        except ModelError as exc:
            row["error"] = str(exc)
        else:
            row.update(
                {
                    "joints": arm.joint_names,
                    "base_frame": arm.base_frame,
                    "locked": sorted(arm.locked),
                }
            )
        tips.append(row)
    return {
        "robot": str(full.name),
        "joints": joints,
        "frames": frames,
        "shared_names": sorted(n for n, c in counts.items() if c > 1),
        "tips": tips,
    }


def _limits(joint: dict[str, object]) -> str:
    if joint["lower"] is None:
        return "no limits"
    return f"[{joint['lower']:.4g}, {joint['upper']:.4g}]"


def _print_catalog(info: dict[str, object], label: str) -> None:
    joints, tips = info["joints"], info["tips"]
    print(
        f"{label}: robot {info['robot']}, {len(joints)} movable joints, {len(tips)} moving bodies"
    )
    print("joints (limits rad or m, velocity rad/s or m/s, effort N*m or N, damping N*m*s/rad):")
    width = max([len(j["name"]) for j in joints] + [5])
    for j in joints:
        print(
            f"  {j['name']:<{width}} {j['type']:<10} {_limits(j):<20} "
            f"velocity {j['velocity']:<8.4g} effort {j['effort']:<8.4g} damping {j['damping']:.4g}"
        )
    if any(j["damping"] == 0 for j in joints):
        print("  (damping 0: primopt gives such a joint a default, see docs/model.md; --damping)")
    base = [f["name"] for f in info["frames"] if f["joint"] == "universe" and f["type"] == "body"]
    print(f"fixed links (a base frame): {', '.join(base)}")
    print("tip frames (--tip-frame) and the arm primopt picks for them:")
    for row in tips:
        names = ", ".join(row["tip_frames"])
        if "error" in row:
            print(f"  {names}: no arm ({row['error']})")
        else:
            print(
                f"  {names}: {len(row['joints'])} joints {','.join(row['joints'])}; base frame "
                f"{row['base_frame']}; {len(row['locked'])} locked"
            )
    if info["shared_names"]:
        shared = ", ".join(info["shared_names"])
        print(f"names shared by several frames (as a frame: the link): {shared}")


def cmd_arm_info(args: argparse.Namespace) -> int:
    """Describe the joints, frames and candidate arms of a URDF."""
    from primopt.arm import BUNDLED, MODELS_DIR

    path = MODELS_DIR / BUNDLED[args.file].urdf if args.file in BUNDLED else Path(args.file)
    if not path.is_file():
        raise ModelError(f"URDF file not found: {path}")
    try:
        text = path.read_bytes().decode()
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(f"cannot read URDF {path}: {exc}") from exc
    info = arm_catalog(text, path.name)
    if args.json:
        print_json({"path": str(args.file), **info})
    else:
        _print_catalog(info, path.name)
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the command that inspects a URDF (arm info)."""
    p = sub.add_parser("arm", help="inspect a URDF: joints, frames, the arm of each tip frame")
    psub = p.add_subparsers(dest="arm_command", required=True, metavar="COMMAND")
    what = "joints (type, limits, damping), frames, tip frames and their arms"
    file_command(psub, "info", what, "URDF", cmd_arm_info)
