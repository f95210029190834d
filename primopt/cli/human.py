"""Commands of human reaching: import-mocap (recordings into a database), human-model.

May use: :mod:`primopt.cli.options`, :mod:`primopt.cli.output`, :mod:`primopt.store`,
:mod:`primopt.errors`; :mod:`primopt.human` inside the commands.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from primopt.cli.options import name_list, positive_float
from primopt.cli.output import print_json
from primopt.errors import InputError
from primopt.store import check_not_input, check_output


def cmd_import_mocap(args: argparse.Namespace) -> int:
    """Import the recorded human reaching trials."""
    from primopt.human.importer import import_mocap

    check_output("OUT.h5", args.out)
    check_not_input("OUT.h5", args.out, args.markers, args.subjects_csv)
    if Path(args.out).exists():
        raise InputError("OUT.h5", args.out, "a new file name (databases are not overwritten)")
    if args.markers is not None:
        from primopt.human.importer import import_c3d

        for flag, value in (("--tasks", args.tasks), ("--arm", args.arm)):
            if value is not None:  # the marker map names the side and the task
                raise InputError(
                    flag,
                    ",".join(value) if flag == "--tasks" else value,
                    "not with --markers (MAP.json sets the side and the task)",
                )
        if args.calibration == "full":
            raise InputError("--calibration", "full", "rigid with --markers (no static trial)")
        report = import_c3d(
            args.dir,
            args.out,
            args.markers,
            subjects_csv=args.subjects_csv,
            subjects=args.subjects,
            progress=not args.quiet,
            up=args.up,
            forward=args.forward,
            subject=args.subject,
            static=args.static,
            **{
                key: value
                for key, value in (("phases", args.phases), ("max_gap_s", args.max_gap))
                if value is not None
            },
        )
    else:
        for flag in ("subjects_csv", "up", "forward", "subject", "static", "phases", "max_gap"):
            value = getattr(args, flag)
            if value is not None:  # the UE-ADL import has its own frame, people and cut
                shown = ",".join(map(str, value)) if isinstance(value, (list, tuple)) else value
                name = "--" + flag.replace("_", "-")
                raise InputError(name, shown, "used with --markers (C3D folders)")
        report = import_mocap(
            args.dir,
            args.out,
            subjects=args.subjects,
            tasks=args.tasks or ["forward", "across"],
            arm=args.arm or "both",
            calibration=args.calibration or "full",
            progress=not args.quiet,
        )
    trials = len(set(report.imported))
    summary = {
        "path": str(report.out_path),
        "models_dir": str(report.models_dir),
        "imported": trials,
        "movements": len(report.imported),
        "rejected": len(report.rejected),
        "rejected_trials": report.rejected,
        "fk_error_cm": report.fk_error_cm,
        "calibration": report.calibration,
        "trials": report.trials,
        "static_segments_m": report.static_segments_m,
    }
    if args.json:
        print_json(summary)
    else:
        movements = "" if trials == len(report.imported) else f" ({len(report.imported)} reaches)"
        print(
            f"{report.out_path}: {trials} trials imported{movements}, "
            f"{len(report.rejected)} rejected"
        )
        for trial, reason in report.rejected.items():
            print(f"  rejected {trial}: {reason}")
        for trial, facts in report.trials.items():
            print(
                f"  {trial}: {facts['participant']} ({facts['participant_from']}), up "
                f"{facts['up']} ({facts['up_from']}), forward {facts['forward']} "
                f"({facts['forward_from']}), FK error {facts['fk_rms_error_cm']:.1f} cm RMS"
            )
        for person, lengths in report.static_segments_m.items():
            sizes = ", ".join(f"{k} {v:.3f} m" for k, v in lengths.items())
            print(f"  static trial of {person}: {sizes}")
        for model, cm in report.fk_error_cm.items():
            print(f"  model {model}: FK error {cm:.1f} cm RMS")
    return 0


def cmd_human_model(args: argparse.Namespace) -> int:
    """A 6-joint arm URDF for a person who was not recorded (de Leva's segments)."""
    from primopt.human.model import BasePlacement, arm_segments, human_arm, human_urdf, new_person

    if not args.out.endswith(".urdf"):
        raise InputError("OUT.urdf", args.out, "a file name ending in .urdf")
    check_output("OUT.urdf", args.out)
    if Path(args.out).exists():
        raise InputError("OUT.urdf", args.out, "a new file (it exists; choose another name)")
    if not (10.0 < args.mass < 300.0):
        raise InputError("--mass", args.mass, "a body mass in (10, 300) kg")
    lengths = {}
    for name in ("upper_arm", "forearm"):
        value = getattr(args, name)
        if value is not None and not (100.0 < value < 600.0):
            raise InputError(f"--{name.replace('_', '-')}", value, "a length in (100, 600) mm")
        lengths[f"{name}_m"] = None if value is None else value / 1000.0
    person = new_person(args.height, args.mass, args.sex, code=args.name, **lengths)
    text = human_urdf(person, args.arm, BasePlacement.identity())
    arm = _write_urdf(text, Path(args.out), human_arm)
    upper, fore, hand = arm_segments(person, args.arm)
    info = {
        "out": args.out,
        "name": arm.name,
        "urdf_sha256": arm.urdf_sha256,
        "joints": arm.joint_names,
        "tip_frame": arm.tip_frame,
        "base_frame": arm.base_frame,
        "segments_m": {
            "upper_arm": upper.length_m,
            "forearm": fore.length_m,
            "hand": hand.length_m,
        },
        "masses_kg": {"upper_arm": upper.mass_kg, "forearm": fore.mass_kg, "hand": hand.mass_kg},
    }
    if args.json:
        print_json(info)
    else:
        print(
            f"wrote {args.out} ({arm.name}): upper arm {upper.length_m:.3f} m, forearm "
            f"{fore.length_m:.3f} m, hand {hand.length_m:.3f} m"
        )
    return 0


def _write_urdf(text: str, out: Path, load: object) -> object:
    """Write the URDF ``text`` to the new file ``out`` only if it loads; return its arm.

    The text is loaded from the temporary file first (a model that does not load never
    reaches ``out``), then committed without replacing a file that appeared meanwhile.
    """
    from primopt.store import atomic

    with atomic(out, replace=False) as tmp:
        tmp.write_text(text, encoding="utf-8")
        load(tmp)
    return load(out)


def add_import_command(sub: argparse._SubParsersAction) -> None:
    """Add the command that imports human recordings (import-mocap)."""
    p = sub.add_parser(
        "import-mocap", help="human database from the UE-ADL recordings or C3D trials"
    )
    p.add_argument("dir", metavar="DIR", help="dataset folder (with subjects.csv) or C3D folder")
    p.add_argument("out", metavar="OUT.h5", help="database file to create")
    p.add_argument("--subjects", type=name_list, help="participants, e.g. ADL001,ADL002 [all]")
    p.add_argument("--tasks", type=name_list, help="tasks [forward,across]")
    p.add_argument("--arm", choices=("right", "left", "both"), help="[both]")
    p.add_argument(
        "--markers",
        metavar="MAP.json",
        help="DIR is a folder of *.c3d trials; MAP names their shoulder, elbow, wrist, hand "
        "markers, the side and optionally the angle channels (docs/mocap.md); angles from the "
        "markers where it names none [UE-ADL CSV layout]",
    )
    p.add_argument(
        "--subjects-csv",
        metavar="FILE",
        help="subjects table for --markers (layout of UE-ADL subjects.csv) [DIR/subjects.csv]",
    )
    p.add_argument(
        "--up",
        metavar="X,Y,Z",
        help="with --markers: the lab's vertical (e.g. 0,0,1 or +Z) [POINT:Y_SCREEN, else "
        "the map's trunk markers]",
    )
    p.add_argument(
        "--forward",
        metavar="X,Y,Z",
        help="with --markers: the person's forward direction in the lab [the map's trunk "
        "front/back markers, else both shoulders]",
    )
    p.add_argument(
        "--subject",
        metavar="NAME",
        help="with --markers: the participant of every file [the C3D's subject, else the "
        "file name]",
    )
    p.add_argument(
        "--static",
        metavar="PATTERN",
        help="with --markers: file name pattern of the static trials (e.g. '*statique*.c3d'), "
        "which set each person's segment lengths [the map's static]",
    )
    p.add_argument(
        "--calibration",
        choices=("full", "rigid"),
        help="arm models: full = every chain parameter fitted to the markers, rigid = the "
        "measured chain placed by a rigid fit (docs/mocap.md) [full; rigid with --markers]",
    )
    p.add_argument(
        "--phases",
        type=name_list,
        help="reaches kept from each C3D trial (--markers): outbound, return (docs/mocap.md, "
        "Segments) [outbound]",
    )
    p.add_argument(
        "--max-gap",
        type=_gap_s,
        metavar="S",
        help="longest marker gap filled by a cubic spline with --markers, s; a longer one "
        "rejects the trial [0.15]",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.set_defaults(func=cmd_import_mocap)


def _gap_s(text: str) -> float:
    """Argparse type of ``--max-gap``: a finite number of seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0.0 <= value <= 60.0):
        raise argparse.ArgumentTypeError(f"{text} is not a gap length in [0, 60] s")
    return value


def add_model_command(sub: argparse._SubParsersAction) -> None:
    """Add the command that makes a new person's arm model (human-model)."""
    p = sub.add_parser(
        "human-model",
        help="a human arm URDF from a person's measurements",
        description=(
            "A human arm URDF from a person's measurements (de Leva's segments), in the one "
            "joint convention of every human model (docs/mocap.md): the same six angles are "
            "the same posture on this model, on a recorded person's calibrated one and on "
            "either arm; q = 0 is the straight arm pointing forward at shoulder height. A "
            "left arm is mirrored onto the right arm: its model is the right arm's chain, and "
            "its positions (targets, hand paths) are given in the mirrored arm frame, "
            "y -> -y (+y points toward the body's midline on both sides)."
        ),
    )
    p.add_argument("out", metavar="OUT.urdf", help="URDF file to create")
    p.add_argument("--height", type=positive_float, required=True, metavar="M", help="stature (m)")
    p.add_argument("--mass", type=positive_float, required=True, metavar="KG", help="mass (kg)")
    p.add_argument("--sex", choices=("M", "F"), default="M", help="de Leva's table [M]")
    p.add_argument("--upper-arm", type=positive_float, metavar="MM", help="[de Leva, by stature]")
    p.add_argument("--forearm", type=positive_float, metavar="MM", help="[de Leva, by stature]")
    p.add_argument(
        "--arm",
        choices=("right", "left"),
        default="right",
        help="side [right]; left: mirrored onto the right arm (positions y -> -y)",
    )
    p.add_argument("--name", default="new", help="code in the model name human_<NAME>_<arm>")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_human_model)
