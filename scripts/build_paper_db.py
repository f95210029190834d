"""Build the paper's HRP-2 database: 32 targets on two grids, every target from every other.

Usage: ``python scripts/build_paper_db.py OUT.h5 [--sequence pairs|chain] [--workers N]
[--scheduler tcp://HOST:PORT] [--quiet]``. Resumable: run it again to continue.
"""

from __future__ import annotations

import argparse
import sys

from primopt.cli import main as primopt_main


def build_paper_db(
    out: str,
    *,
    sequence: str = "pairs",
    workers: int = 2,
    scheduler: str | None = None,
    quiet: bool = False,
) -> int:
    """Build (or resume) the paper database in ``out``; return the CLI exit code."""
    args = ["build-db", out, "--grid", "paper", "--sequence", sequence, "--resume"]
    args += ["--workers", str(workers)] if scheduler is None else ["--scheduler", scheduler]
    return primopt_main(args + (["--quiet"] if quiet else []))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", metavar="OUT.h5")
    parser.add_argument("--sequence", choices=("pairs", "chain"), default="pairs")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scheduler")
    parser.add_argument("--quiet", action="store_true")
    a = parser.parse_args()
    return build_paper_db(
        a.out, sequence=a.sequence, workers=a.workers, scheduler=a.scheduler, quiet=a.quiet
    )


if __name__ == "__main__":
    sys.exit(main())
