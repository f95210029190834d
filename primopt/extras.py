"""Optional dependencies: a package of an extra imported on use, or one line naming the extra.

The core install (``pip install primopt``) runs every command except those that need an
extra: ``robot`` (MuJoCo for ``replay``) and ``baselines`` (pin-pink with qpsolvers,
movement-primitives for the reach baselines). Every import of such a package goes through
:func:`require`, so a missing one is a :class:`primopt.errors.MissingExtraError` (exit code 2)
that says what to install, never a ``ModuleNotFoundError`` traceback.
May use: the standard library, :mod:`primopt.errors`.
"""

from __future__ import annotations

from importlib import import_module
from types import ModuleType

from primopt.errors import MissingExtraError


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import ``module`` (dotted names allowed), or say which primopt extra installs it.

    Parameters
    ----------
    module
        The module to import, e.g. ``"mujoco"`` or ``"pink.tasks"``.
    extra
        The extra of ``pyproject.toml`` that brings it, e.g. ``"robot"``.
    what
        Who needs it, in words, e.g. ``"replay needs MuJoCo"``.

    Returns
    -------
    types.ModuleType
        The imported module.

    Raises
    ------
    MissingExtraError
        If ``module`` or a package it imports is not installed; its message is
        ``'<what>: pip install "primopt[<extra>]"'``.
    """
    try:
        return import_module(module)
    except ModuleNotFoundError as error:
        raise MissingExtraError(error.name or module, extra, what) from error
