"""The ``primopt`` command line: synthesize movements, build and inspect databases, and more.

One module per group of commands, each adding its commands to the parser and holding their
bodies; the commands import the rest of primopt inside them, so that ``primopt --help``
stays fast:

- :mod:`primopt.cli.databases`: synthesize, build-db, db info, db tasks;
- :mod:`primopt.cli.human`: import-mocap, human-model;
- :mod:`primopt.cli.arm`: arm info;
- :mod:`primopt.cli.primitives`: extract, primitives info, primitives eval;
- :mod:`primopt.cli.reach`: reach;
- :mod:`primopt.cli.views`: view;
- :mod:`primopt.cli.bench`: bench table1, bench human;
- :mod:`primopt.cli.reports`: demo, report;
- :mod:`primopt.cli.robot`: export, replay;
- :mod:`primopt.cli.options` (value types and shared options) and
  :mod:`primopt.cli.output` (JSON lines, one-line errors, exit codes) serve them all.

Exit codes: 0 success, 1 runtime failure (a solve that did not converge, a build with
failures), 2 usage errors (bad values, bad files). User errors print one line, no traceback;
``PRIMOPT_DEBUG=1`` or ``primopt --debug COMMAND`` prints the traceback and causes before it.
May use: its own modules, :mod:`primopt` (the version) and, through them, every primopt
module.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from primopt import __version__
from primopt.cli import arm, bench, databases, human, primitives, reach, reports, robot, views
from primopt.cli.options import join_vector_values
from primopt.cli.output import DEBUG_FLAG, UsageParser, debug_requested, run


def build_parser(*, debug: bool = False) -> argparse.ArgumentParser:
    """The argument parser of the ``primopt`` command.

    With ``debug``, a usage error prints the exception behind it (and its cause) first.
    """
    parser = UsageParser(
        prog="primopt",
        description="Human-like reaching from energy-optimal movement primitives.",
        debug=debug,
    )
    parser.add_argument("--version", action="version", version=f"primopt {__version__}")
    parser.add_argument(
        DEBUG_FLAG,
        action="store_true",
        help="on an error, print its traceback and chained causes before the one-line message "
        "(as PRIMOPT_DEBUG=1 does)",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # in the order of ``primopt --help``: the pipeline, then the tools around it
    databases.add_commands(sub)
    human.add_import_command(sub)
    primitives.add_commands(sub)
    reach.add_commands(sub)
    views.add_commands(sub)
    bench.add_commands(sub)
    human.add_model_command(sub)
    arm.add_commands(sub)
    reports.add_commands(sub)
    robot.add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``primopt`` command; return its exit code."""
    words = join_vector_values(list(sys.argv[1:] if argv is None else argv))
    debug = debug_requested(words)
    args = build_parser(debug=debug).parse_args(words)
    return run(args.func, args, debug=debug or args.debug)
