"""Names of a package loaded from their modules on first use (PEP 562).

A package's ``__init__`` says which of its modules defines each public name; importing the
package then loads none of them, so ``import primopt`` and ``primopt --help`` stay fast.
May use: the standard library only.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module


def lazy_names(
    package: str, **modules: str
) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """The ``__getattr__`` and ``__dir__`` of ``package``, and its lazy names (sorted).

    ``modules`` maps a module's path inside the package (``reacher``, ``synthesis.ocp``: dots
    written as ``__``) to the space-separated names it defines.
    """
    home = {
        name: f"{package}.{module.replace('__', '.')}"
        for module, names in modules.items()
        for name in names.split()
    }

    def __getattr__(name: str) -> object:
        if name not in home:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(home[name]), name)
        import_module(package).__dict__[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(import_module(package)), *home})

    return __getattr__, __dir__, sorted(home)
