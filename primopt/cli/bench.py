"""The benchmark commands: bench table1 (the paper's Table I), bench human (recorded people).

May use: :mod:`primopt.cli.options`, :mod:`primopt.cli.output`, :mod:`primopt.errors`,
numpy; :mod:`primopt.paper.table1` inside the command, :mod:`primopt.human.bench` (its defaults
for the help texts), :mod:`primopt.human.model` (the subjects table).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from primopt.cli.options import (
    MAX_QUERIES,
    add_allow_partial,
    add_model_options,
    int_in,
    name_list,
    override_arm,
    positive_float,
    positive_int,
)
from primopt.cli.output import print_json
from primopt.errors import InputError


def cmd_bench_table1(args: argparse.Namespace) -> int:
    """The paper's Table I on our primitives."""
    from dataclasses import asdict

    import numpy as np

    from primopt.paper.table1 import markdown, table1

    if not Path(args.database).exists():
        raise InputError(
            "--database",
            args.database,
            "an existing database (build it: python scripts/build_paper_db.py out/paper.h5)",
        )
    rows = table1(
        args.database,
        primitives=args.primitives,
        ks=tuple(args.k),
        tasks=args.tasks,
        rng=np.random.default_rng(args.seed),
        priors=tuple(args.prior),
        allow_partial=args.allow_partial,
        arm=override_arm(args),
    )
    if args.json:
        for row in rows:
            print_json(asdict(row))
    else:
        print(markdown(rows), end="")
    return 0


def cmd_bench_human(args: argparse.Namespace) -> int:
    """Leave-one-participant-out reaches on a recorded database."""
    from primopt.human.bench import (
        ALIASES,
        GRASP,
        GRASP_METHODS,
        REACH_FLAGS,
        markdown,
        markdown_new_person,
        run,
    )

    if not Path(args.database).exists():
        raise InputError("DB.h5", args.database, "an existing recorded database")
    subjects = None
    if args.track == "calibrated" and args.subjects is not None:
        import warnings

        warnings.warn("--subjects is read by --track new-person or both only", stacklevel=2)
    if args.track != "calibrated":
        if args.subjects is None:
            raise InputError(
                "--subjects", None, f"the subjects table (CSV) for --track {args.track}"
            )
        from primopt.human.model import read_subjects_csv

        subjects = read_subjects_csv(args.subjects)
    for k in args.k:
        bench = run(
            args.database,
            k=k,
            methods=tuple(args.methods),
            participants=args.participants,
            models_dir=args.models,
            centered=args.centered,
            prior_weight=args.prior_weight,
            start_offset=not args.no_start_offset,
            progress=not args.quiet and not args.json,
            track=args.track,
            subjects=subjects,
            grasp=args.grasp,
        )
        line: dict[str, object] = {"k": k}
        if args.track != "new-person":
            line["summary"] = bench.summary()
        line |= {"scales": bench.scales, "offset_joints": bench.offset_joints}
        flags = {m: REACH_FLAGS[ALIASES.get(m, m)] for m in args.methods}
        if args.grasp:  # the recorded end posture's FK orientation, per task
            told = " --orientation QW,QX,QY,QZ (the FK of the recorded end posture)"
            grasped = [m for m in args.methods if ALIASES.get(m, m) in GRASP_METHODS]
            flags |= {ALIASES.get(m, m) + GRASP: (flags[m] + told).strip() for m in grasped}
        line["reach_flags"] = flags
        if args.track != "calibrated":
            line |= {"track": args.track, "new_person": bench.summary("new-person")}
        if not args.json:
            print(f"K = {k}, leave-one-participant-out over {args.database}")
            if args.track != "new-person":
                print(markdown(bench), end="")
            if args.track != "calibrated":
                print("new people (de Leva models from the subjects table):")
                print(markdown_new_person(bench), end="")
        print_json(line)
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that run the benchmarks (bench table1, bench human)."""
    p = sub.add_parser("bench", help="benchmarks of the paper's tables")
    bsub = p.add_subparsers(dest="bench_command", required=True, metavar="BENCH")
    q = bsub.add_parser("table1", help="reach error and time vs K (the paper's Table I)")
    q.add_argument("--database", default="out/paper.h5", help="database [out/paper.h5]")
    q.add_argument("--primitives", metavar="P.h5", help="primitives [extracted from it]")
    q.add_argument("--k", type=positive_int, nargs="+", default=[6, 8, 10, 12, 14, 16, 18, 20])
    q.add_argument(
        "--tasks", type=int_in(MAX_QUERIES), default=100, help="queries per setting [100]"
    )
    q.add_argument("--seed", type=int_in(2**63 - 1, 0), default=0, help="random seed [0]")
    q.add_argument(
        "--prior",
        nargs="+",
        choices=("task", "none"),
        default=["task", "none"],
        help="weight priors to compare [task none]",
    )
    q.add_argument("--json", action="store_true", help="one JSON line per row")
    add_allow_partial(q)
    add_model_options(q, override=True)
    q.set_defaults(func=cmd_bench_table1)
    from primopt.human.bench import ALIASES, GRASP_METHODS, HUMAN_PRIOR_WEIGHT, METHODS, TRACKS

    q = bsub.add_parser(
        "human", help="leave-one-participant-out reaches on a recorded (human) database"
    )
    q.add_argument("database", metavar="DB.h5", help="recorded database (primopt import-mocap)")
    q.add_argument("--k", type=positive_int, nargs="+", default=[20], help="primitives K [20]")
    q.add_argument(
        "--methods",
        nargs="+",
        choices=(*METHODS, *ALIASES),
        default=list(METHODS),
        help="[all]; reach-default, reference-min-jerk, prior-none: human, prior, paper",
    )
    q.add_argument(
        "--track",
        choices=TRACKS,
        default="calibrated",
        help="the people's calibrated models, de Leva models from --subjects, or both [calibrated]",
    )
    q.add_argument(
        "--subjects", metavar="CSV", help="subjects table (UE-ADL layout), for the new-person track"
    )
    q.add_argument("--participants", type=name_list, help="participants left out in turn [all]")
    q.add_argument("--models", metavar="DIR", help="arm models folder [the database's]")
    q.add_argument("--centered", action="store_true", help="centred PCA (mean as fixed term)")
    q.add_argument(
        "--prior-weight",
        type=positive_float,
        default=HUMAN_PRIOR_WEIGHT,
        metavar="W",
        help=f"prior weight of the human method, m [{HUMAN_PRIOR_WEIGHT}]",
    )
    q.add_argument(
        "--no-start-offset",
        action="store_true",
        help="the human method's prior without the start-posture offset",
    )
    q.add_argument(
        "--grasp",
        action="store_true",
        help="also answer told the recorded end orientation (reach to grasp): rows METHOD+grasp "
        f"of {', '.join(GRASP_METHODS)}",
    )
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.add_argument("--json", action="store_true", help="only the JSON line per K")
    q.set_defaults(func=cmd_bench_human)
