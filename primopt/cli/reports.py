"""Commands that run every stage (demo) and draw the paper's figures and tables (report).

May use: :mod:`primopt.cli.options`, :mod:`primopt.cli.output`, :mod:`primopt.store`,
:mod:`primopt.errors`, numpy; inside the commands :mod:`primopt.paper` (demo, report,
table1), :mod:`primopt.database`, :mod:`primopt.primitives`, :mod:`primopt.human.model`
(demo's ``--dataset`` read first), :mod:`primopt.files` (the arm checks).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

from primopt.cli.options import (
    MAX_QUERIES,
    add_allow_partial,
    add_model_options,
    int_in,
    override_arm,
    positive_int,
)
from primopt.cli.output import print_json
from primopt.errors import DatabaseError, InputError
from primopt.store import check_folder_not_input, check_not_input, check_output, one_writer


@contextlib.contextmanager
def new_folder(out: Path) -> Iterator[Path]:
    """Create the output folder ``out`` (with its parents) for the block.

    A folder this command created is removed again when the block fails: a failed report or
    demo (a full disk, a bad input found late) leaves no half-filled folder behind. A folder
    that existed is left, its files each replaced whole or not at all.
    """
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        yield out
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the end-to-end demonstration."""
    from primopt.paper.demo import run_demo, summary_text
    from primopt.store import write_text

    check_output("--out", args.out, folder=True)
    check_folder_not_input("--out", args.out, args.dataset)
    if args.dataset is not None:  # a bad dataset is one line now, not after the build
        from primopt.human.model import read_subjects

        read_subjects(args.dataset)
    with new_folder(Path(args.out)), one_writer(args.out):
        summary = run_demo(
            args.out,
            workers=args.workers,
            dataset=args.dataset,
            progress=not args.quiet,
            allow_partial=args.allow_partial,
        )
        text = summary_text(summary)
        write_text(Path(args.out) / "summary.txt", text)
    if args.json:
        print_json(json.loads(json.dumps(summary, default=float)))
    else:
        print(text, end="")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Figures and table of the primitive analysis."""
    if args.robot is None and args.human is None:
        raise InputError("--robot/--human", None, "at least one database")
    out = check_output("--out", args.out, folder=True)
    check_not_input("--out", out, args.robot, args.human)
    check_folder_not_input("--out", out, args.robot, args.human)
    if args.robot is not None:
        from primopt.database import read_database
        from primopt.files import recorded_arm

        robot = read_database(args.robot, allow_partial=True)
        if robot.attrs.get("source") == "recorded":
            raise InputError("--robot", args.robot, "a synthesized database, not recorded ones")
        if isinstance(robot.params.get("arm"), dict):
            recorded_arm(robot, args.robot)  # a tampered or broken arm: refused before work
    if args.human is not None:
        from primopt.database import read_database
        from primopt.files import check_models_folder

        check_models_folder(read_database(args.human, allow_partial=True), args.human)
    with new_folder(out), one_writer(out):
        return _report(args, out)


def _report(args: argparse.Namespace, out: Path) -> int:
    """The body of ``report``, run while holding the output folder's lock."""
    from primopt.paper.report import analyse, draw_fig5, draw_figures, table
    from primopt.store import write_text

    partial = args.allow_partial
    analysis = analyse(args.robot, args.human, k_max=args.k_max, allow_partial=partial)
    reduced = {n: p.k_max for n, p in analysis.primitives.items() if p.k_max < args.k_max}
    if reduced:  # said, not silent: a database has fewer independent movements than asked
        ranks = ", ".join(f"{name} {k}" for name, k in reduced.items())
        print(
            f"primopt: note: --k-max {args.k_max} reduced to the rank of: {ranks}", file=sys.stderr
        )
    figures = draw_figures(analysis, out)
    fig5_errors = {}
    if args.robot is not None:
        try:
            fig5, fig5_errors = draw_fig5(
                args.robot, out, allow_partial=partial, arm=override_arm(args)
            )
            figures.append(fig5)
        except DatabaseError as error:
            print(f"primopt: Fig. 5 skipped: {error}", file=sys.stderr)
    table1_path = None
    if args.robot is not None and args.table1_tasks > 0 and fig5_errors:
        import numpy as np

        from primopt.database import read_database
        from primopt.paper.table1 import PAPER_K, table1
        from primopt.paper.table1 import markdown as table1_markdown
        from primopt.primitives import displacements, rank

        top = rank(displacements(read_database(args.robot, allow_partial=partial)))
        ks = tuple(k for k in PAPER_K if k <= top)  # the paper's Ks this database supports
        rows = table1(
            args.robot,
            arm=override_arm(args),
            ks=ks,
            tasks=args.table1_tasks,
            rng=np.random.default_rng(0),
            allow_partial=partial,
        )
        table1_path = write_text(out / "table1.md", table1_markdown(rows))
    markdown = table(analysis)
    write_text(out / "primitives_table.md", markdown)
    if args.json:
        print_json(
            {
                "figures": [str(f) for f in figures],
                "table": str(out / "primitives_table.md"),
                "rmse_rad": {n: p.rmse_rad.tolist() for n, p in analysis.primitives.items()},
                "vaf": {n: p.vaf.tolist() for n, p in analysis.primitives.items()},
                "lopo_rmse_rad": analysis.lopo_rmse_rad,
                "fig5_final_error_m": fig5_errors,
                "table1": None if table1_path is None else str(table1_path),
            }
        )
    else:
        print(markdown, end="")
        for f in figures:
            print(f"wrote {f}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that run every stage (demo) and make the paper's figures (report)."""
    p = sub.add_parser("demo", help="every stage end to end on small bundled inputs")
    p.add_argument("--out", default="out/demo", help="output folder [out/demo]")
    p.add_argument("--workers", type=positive_int, default=2, help="LocalCluster workers [2]")
    p.add_argument("--dataset", help="UE-ADL folder [../shared/datasets/ue-adl if present]")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    add_allow_partial(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("report", help="the paper's Figs. 2-5, Table I and a primitives table")
    p.add_argument("--robot", metavar="DB.h5", help="synthesized (robot) database")
    p.add_argument("--human", metavar="DB.h5", help="recorded (human) database")
    p.add_argument("--out", default="docs/figures", help="output folder [docs/figures]")
    p.add_argument("--k-max", type=positive_int, default=30, help="primitives per database [30]")
    p.add_argument(
        "--table1-tasks",
        type=int_in(MAX_QUERIES, 0),
        default=100,
        help="queries per Table I setting, 0 skips [100]",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_allow_partial(p)
    add_model_options(p, override=True)
    p.set_defaults(func=cmd_report)
