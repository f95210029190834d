"""What the command line prints and how it ends: JSON lines, one-line errors, exit codes.

Exit codes: 0 success, 1 runtime failure (a solve that did not converge, a build with
failures), 2 usage errors (bad values, bad files; each :class:`~primopt.errors.PrimoptError`
says its own). User errors print one line, no traceback; with the debug switch
(``PRIMOPT_DEBUG=1`` in the environment, or ``primopt --debug COMMAND``) the same line is
preceded by the error's traceback and its chain of causes (``raise ... from err``).
May use: the standard library, :mod:`primopt.errors`, :mod:`primopt.jsonsafe`,
:mod:`primopt.store` (which errors are a refusing disk).
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence

from primopt.errors import PrimoptError
from primopt.jsonsafe import json_line
from primopt.store import is_disk_error


def print_json(obj: object) -> None:
    """Print ``obj`` as one compact JSON line (non-finite numbers as null)."""
    sys.stdout.write(json_line(obj) + "\n")


DEBUG_VARIABLE = "PRIMOPT_DEBUG"
DEBUG_FLAG = "--debug"


def debug_requested(argv: Sequence[str] = ()) -> bool:
    """Whether the user asked for causes and tracebacks.

    ``PRIMOPT_DEBUG`` set to anything but empty or ``0``, or ``--debug`` among the options
    before the command word of ``argv`` (the arguments after ``primopt``).
    """
    if os.environ.get(DEBUG_VARIABLE, "") not in ("", "0"):
        return True
    for word in argv:
        if word == DEBUG_FLAG:
            return True
        if not word.startswith("-"):  # the command word: its own options follow
            return False
    return False


def _print_chain(error: BaseException) -> None:
    """Print ``error``'s traceback and its chained causes on stderr (the debug switch)."""
    traceback.print_exception(error, file=sys.stderr)


class UsageParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``primopt CMD: error: ...``).

    With ``debug``, the exception behind the usage error (a value type's, with its cause) is
    printed first; the subcommands' parsers inherit ``debug``.
    """

    def __init__(self, *args: object, debug: bool = False, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.debug = debug

    def add_subparsers(self, **kwargs: object) -> argparse._SubParsersAction:
        """Subcommands parsed by :class:`UsageParser` with the same ``debug``."""
        kwargs.setdefault("parser_class", functools.partial(UsageParser, debug=self.debug))
        return super().add_subparsers(**kwargs)  # type: ignore[arg-type]

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print one line naming the command and the bad argument; exit 2."""
        caught = sys.exc_info()[1]
        if self.debug and caught is not None:
            _print_chain(caught)
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _warning_line(message: Warning | str, *_: object, **__: object) -> None:
    """Show a warning as one line on stderr (the CLI's form of :func:`warnings.showwarning`)."""
    print(f"primopt: warning: {message}", file=sys.stderr)


class _NamedOutput:
    """Standard output whose write errors name it.

    A full disk behind it (``> /dev/full``) is one line, ``standard output: No space left
    on device``, not a nameless error.
    """

    def __init__(self, stream: object) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)  # type: ignore[attr-defined]
        except OSError as error:
            raise _named(self._stream, error) from error

    def flush(self) -> None:
        try:
            self._stream.flush()  # type: ignore[attr-defined]
        except OSError as error:
            raise _named(self._stream, error) from error

    def __getattr__(self, name: str) -> object:
        return getattr(self._stream, name)


def _named(stream: object, error: OSError) -> OSError:
    """``error`` as the error of standard output, which goes to ``os.devnull`` from now on.

    The unwritten rest is lost, and the exit's own flush cannot fail again.
    """
    try:
        fd = stream.fileno()  # type: ignore[attr-defined]
    except (AttributeError, OSError, ValueError):  # an in-memory stream: nothing to redirect
        fd = None
    if fd is not None:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)
    return OSError(error.errno, error.strerror, "standard output")


def run(
    command: Callable[[argparse.Namespace], int],
    args: argparse.Namespace,
    *,
    debug: bool = False,
) -> int:
    """Run ``command(args)``; return its exit code, or the one of the error that stopped it.

    A :class:`~primopt.errors.PrimoptError` or an unforeseen file error (disk full, I/O
    error) is printed on one line, ``primopt: error: ...``, without a traceback; with
    ``debug``, its traceback and chained causes come first, the same line last.
    A warning is one line too, ``primopt: warning: ...`` (with ``debug``: Python's own form,
    naming the line that warned).
    """
    if not debug:
        warnings.showwarning = _warning_line
    stdout = sys.stdout
    sys.stdout = _NamedOutput(stdout)  # type: ignore[assignment]
    try:
        return _run(command, args, debug=debug)
    finally:
        sys.stdout = stdout


def _run(
    command: Callable[[argparse.Namespace], int], args: argparse.Namespace, *, debug: bool
) -> int:
    """The body of :func:`run`, standard output named."""
    try:
        code = int(command(args))
        sys.stdout.flush()  # a full disk behind it is one line here, not at exit
        return code
    except PrimoptError as error:
        if debug:
            _print_chain(error)
        print(f"primopt: error: {error}", file=sys.stderr)
        return error.exit_code
    except BrokenPipeError:  # output piped into a reader that stopped (head, less)
        sys.stderr.close()
        return 1
    except OSError as error:  # a file the checks could not foresee (disk full, I/O error)
        if debug:
            _print_chain(error)
        where = f"{error.filename}: " if error.filename else ""
        print(f"primopt: error: {where}{error.strerror or error}", file=sys.stderr)
        return 1 if is_disk_error(error) else 2
    except KeyboardInterrupt as interrupt:
        if debug:
            _print_chain(interrupt)
        print("primopt: interrupted", file=sys.stderr)
        return 130


def clearance_words(clearance: dict | None) -> str:
    """``, clearance 31.2 mm, self 40.0 mm (asked 20 mm)`` of an answer's clearance keys."""
    if clearance is None:
        return ""
    parts = [
        f"{name} {clearance[key] * 1e3:.1f} mm"
        for key, name in (("min_clearance_m", "clearance"), ("min_self_clearance_m", "self"))
        if clearance.get(key) is not None
    ]
    return f", {', '.join(parts)} (asked {clearance['clearance_m'] * 1e3:.3g} mm)"
