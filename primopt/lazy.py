"""Names of a package loaded from their modules on first use (PEP 562).

A room's ``__init__`` says which module defines each of its public names; importing the room
then loads none of them, so ``import primopt`` and ``primopt --help`` stay fast.
May use: the standard library only.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module


def lazy_names(
    package: str, names: dict[str, str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package``, loading ``names`` (name -> module)."""

    def __getattr__(name: str) -> object:
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(names[name]), name)
        import_module(package).__dict__[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(import_module(package)), *names})

    return __getattr__, __dir__
