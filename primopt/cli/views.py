"""The command that logs files to Rerun (view).

May use: :mod:`primopt.cli.options`, :mod:`primopt.errors`, :mod:`primopt.store`;
:mod:`primopt.arm` and :mod:`primopt.viz` inside the command.
"""

from __future__ import annotations

import argparse

from primopt.cli.options import positive_float
from primopt.errors import InputError
from primopt.store import check_not_input


def cmd_view(args: argparse.Namespace) -> int:
    """Log a database, primitives file or reach result to Rerun."""
    from primopt.viz import view

    if args.save is None and not args.spawn:
        raise InputError("--save/--spawn", None, "one of --save OUT.rrd or --spawn")
    if args.chain is not None and args.model is None:
        raise InputError("--chain", args.chain, "a --chain of a --model URDF (with --tip-frame)")
    if args.save is not None:
        check_not_input("--save", args.save, args.file, args.against, args.model)
    model = args.model
    if args.chain is not None:  # the chain's arm, built here: the file is checked against it
        from primopt.arm import ArmSpec

        model = ArmSpec.resolve(args.model, tip_frame=args.tip_frame, chain=args.chain).load()
    saved = view(
        args.file,
        movements=args.movements,
        save=args.save,
        spawn=args.spawn,
        model=model,
        tip_frame=args.tip_frame,
        layout=args.layout,
        against=args.against,
        axes=args.axes,
        **({} if args.max_distance is None else {"max_distance": args.max_distance / 1e3}),
    )
    if saved is not None and not args.quiet:
        print(f"wrote {saved}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that log files to Rerun (view)."""
    p = sub.add_parser("view", help="log a database, primitives or reach result to Rerun")
    p.add_argument("file", metavar="DB.h5|P.h5|RESULT.json")
    p.add_argument("--movements", metavar="SEL", help="movements to show, e.g. 0-9,15 [all]")
    p.add_argument("--save", metavar="OUT.rrd", help="write a Rerun recording file")
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.add_argument("--model", help="arm of reach results [the one they record]")
    p.add_argument("--tip-frame", help="hand frame of a URDF model")
    p.add_argument(
        "--chain",
        choices=("arm", "torso+arm"),
        help="with --model: the arm alone, or torso and arm from the root link (a standing "
        "robot, drawn with its balance) [arm]",
    )
    p.add_argument(
        "--layout",
        choices=("single", "compare", "overview"),
        help="views of the recording [compare with --against, overview above 4 movements, "
        "else single]",
    )
    p.add_argument(
        "--against",
        metavar="DB.h5|RESULT.json",
        help="overlay each movement with the one of the nearest task in this file",
    )
    p.add_argument(
        "--max-distance",
        type=positive_float,
        metavar="MM",
        help="with --against: refuse a nearest task whose target is farther than this (mm) "
        "[50: primopt.viz.MAX_DISTANCE_M]",
    )
    p.add_argument("--axes", action="store_true", help="draw the URDF link frame axes")
    p.set_defaults(func=cmd_view)
