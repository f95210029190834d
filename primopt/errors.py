"""The primopt exception family: every error carries what is needed to debug it.

May use: the standard library only (every other module may use it).
"""

from __future__ import annotations

from typing import Any


class PrimoptError(Exception):
    """Base of every error primopt raises on purpose.

    The CLI prints ``str(error)`` on one line and exits with :attr:`exit_code`.
    """

    exit_code: int = 1


class InputError(PrimoptError, ValueError):
    """A value given by the user is invalid (shape, finiteness, range, unknown name).

    Parameters
    ----------
    name
        The argument or option that holds the bad value.
    value
        The bad value itself.
    expected
        What would have been valid, in words (a range, a shape, a list of names).
    """

    exit_code = 2

    def __init__(self, name: str, value: Any, expected: str) -> None:
        self.name = name
        self.value = value
        self.expected = expected
        super().__init__(f"{name}: got {_short(value)}, expected {expected}")


def _short(value: Any, limit: int = 200) -> str:
    """``repr(value)``, cut to about ``limit`` characters (a message stays one short line)."""
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[: limit // 2]}...{text[-limit // 4 :]} ({len(text)} characters)"


class ModelError(PrimoptError):
    """An arm model cannot be loaded or does not have the frames and joints asked for."""

    exit_code = 2


class DatabaseError(PrimoptError):
    """A database or primitives file is missing, foreign, corrupt or incompatible."""

    exit_code = 2


class SolverError(PrimoptError):
    """A numerical solve failed; carries the solver status and statistics."""

    exit_code = 1

    def __init__(self, message: str, status: str, stats: dict[str, Any] | None = None) -> None:
        self.status = status
        self.stats = dict(stats or {})
        super().__init__(f"{message} (solver status: {status})")


class LimitError(PrimoptError):
    """A trajectory breaks a joint limit (it is reported, never clipped); carries the reports.

    Parameters
    ----------
    message
        What is broken and what to do; ``str(error)`` is it.
    reports
        The margin reports of the trajectories (:attr:`primopt.robot.export.Trajectory.report`).
    """

    exit_code = 1

    def __init__(self, message: str, reports: list[dict[str, Any]]) -> None:
        self.reports = reports
        super().__init__(message)


class SimulatorError(PrimoptError):
    """MuJoCo is missing or cannot load the arm's URDF."""

    exit_code = 2


class TrialRejected(PrimoptError):
    """A recorded trial that cannot be imported (missing markers, long gaps, bad files).

    Parameters
    ----------
    reason
        Why, naming where (the marker, the frame, the file column); ``str(error)`` is it.
    """

    exit_code = 2

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class WriteError(PrimoptError):
    """The system refused to write an output (a full disk or device, a file-size limit).

    The disk is full, a file-size limit (``ulimit -f``) was reached, a quota was exceeded or
    the device failed.

    Parameters
    ----------
    path
        The output that was being written; it is left as it was before the write.
    reason
        The system's words (``strerror``), e.g. ``"File too large"``.
    """

    exit_code = 1

    def __init__(self, path: object, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(
            f"{path}: not written ({reason}: the disk is full or a file-size limit was "
            "reached); nothing half-written left, the file (if any) is as it was before"
        )


class ClusterError(PrimoptError):
    """The Dask cluster cannot be reached or started."""


class ViewerError(PrimoptError):
    """The Rerun viewer cannot be started here (no display, or the spawn failed)."""

    exit_code = 2


class MissingExtraError(PrimoptError, ImportError):
    """A package of an optional extra is not installed (a usage error: install the extra).

    Parameters
    ----------
    module
        The missing top-level module, e.g. ``"mujoco"``.
    extra
        The primopt extra that installs it, e.g. ``"robot"``.
    what
        Who needs it, in words, e.g. ``"replay needs MuJoCo"``; ``str(error)`` is
        ``'replay needs MuJoCo: pip install "primopt[robot]"'``.
    """

    exit_code = 2

    def __init__(self, module: str, extra: str, what: str) -> None:
        self.module = module
        self.extra = extra
        super().__init__(f'{what}: pip install "primopt[{extra}]"', name=module)


class BoundError(ValueError):
    """An input over a reading bound (bytes or depth); ``str(error)`` says which, in words.

    Raised by :mod:`primopt.jsonsafe`'s bounded readers; each reader turns it into the error of
    its file (naming the file and the field).
    """
