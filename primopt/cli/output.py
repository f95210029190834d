"""What the command line prints and how it ends: JSON lines, one-line errors, exit codes.

Exit codes: 0 success, 1 runtime failure (a solve that did not converge, a build with
failures), 2 usage errors (bad values, bad files; each :class:`~primopt.errors.PrimoptError`
says its own). User errors print one line, no traceback.
May use: the standard library, :mod:`primopt.errors`, :mod:`primopt.jsonsafe`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from primopt.errors import PrimoptError
from primopt.jsonsafe import json_line


def print_json(obj: object) -> None:
    """Print ``obj`` as one compact JSON line (non-finite numbers as null)."""
    sys.stdout.write(json_line(obj) + "\n")


class UsageParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``primopt CMD: error: ...``)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print one line naming the command and the bad argument; exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def run(command: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run ``command(args)``; return its exit code, or the one of the error that stopped it.

    A :class:`~primopt.errors.PrimoptError` or an unforeseen file error (disk full, I/O
    error) is printed on one line, ``primopt: error: ...``, without a traceback.
    """
    try:
        return int(command(args))
    except PrimoptError as error:
        print(f"primopt: error: {error}", file=sys.stderr)
        return error.exit_code
    except BrokenPipeError:  # output piped into a reader that stopped (head, less)
        sys.stderr.close()
        return 1
    except OSError as error:  # a file the checks could not foresee (disk full, I/O error)
        where = f"{error.filename}: " if error.filename else ""
        print(f"primopt: error: {where}{error.strerror or error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("primopt: interrupted", file=sys.stderr)
        return 130
