"""Names of a package loaded from their modules on first use (PEP 562).

A package's ``__init__`` says which of its modules defines each public name; importing the
package then loads none of them, so ``import primopt`` and ``primopt --help`` stay fast.
May use: the standard library only.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module


def lazy_names(
    package: str, table: str
) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """The ``__getattr__`` and ``__dir__`` of ``package``, and its lazy names (sorted).

    ``table`` has a line per module: its path inside the package, a colon and the names it
    defines (``reach.reacher: Reacher ReachSettings``); ``#`` starts a comment.
    """
    home = {}
    for line in table.splitlines():
        module, _, names = line.split("#")[0].partition(":")
        for name in names.split():
            home[name] = f"{package}.{module.strip()}"

    def __getattr__(name: str) -> object:
        if name not in home:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(home[name]), name)
        import_module(package).__dict__[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(import_module(package)), *home})

    return __getattr__, __dir__, sorted(home)
