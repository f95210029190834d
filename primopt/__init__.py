"""primopt: human-like reaching from energy-optimal movement primitives.

The front door for Python users (``docs/api.md``): every name below is loaded on first use,
so ``import primopt`` stays fast and pulls in neither CasADi nor Rerun.

- the arm: :class:`ArmModel`, :class:`ArmSpec` (any URDF arm), :func:`task_grid`;
- synthesis: :class:`SynthesisConfig`, :class:`OCPSettings`, :class:`MuscleParams`,
  :class:`Synthesizer`, :class:`Task`;
- databases: :func:`make_plan`, :func:`dask_client`, :func:`build_database`,
  :func:`read_database`;
- primitives: :func:`extract`, :func:`save_primitives`, :func:`load_primitives`;
- reach queries: :class:`Reacher`, :class:`ReachSettings`;
- inspection: :func:`view` (Rerun);
- errors: :class:`PrimoptError` and its family.
May use: the standard library only (each public name is imported from its module on first use).
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("primopt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

#: Public name -> module that defines it.
_PUBLIC = {
    "ArmModel": "primopt.arm",
    "ArmSpec": "primopt.arm",
    "task_grid": "primopt.geometry",
    "SynthesisConfig": "primopt.synthesis",
    "OCPSettings": "primopt.synthesis",
    "Synthesizer": "primopt.synthesis",
    "MuscleParams": "primopt.muscle",
    "Task": "primopt.movement",
    "make_plan": "primopt.tasks",
    "dask_client": "primopt.batch",
    "build_database": "primopt.batch",
    "read_database": "primopt.database",
    "extract": "primopt.primitives",
    "save_primitives": "primopt.primitives",
    "load_primitives": "primopt.primitives",
    "Reacher": "primopt.reach",
    "ReachSettings": "primopt.reach",
    "view": "primopt.viz",
    "PrimoptError": "primopt.errors",
    "InputError": "primopt.errors",
    "ModelError": "primopt.errors",
    "DatabaseError": "primopt.errors",
    "SolverError": "primopt.errors",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str) -> object:
    """Load a public name on first use (PEP 562)."""
    if name not in _PUBLIC:
        raise AttributeError(f"module 'primopt' has no attribute {name!r}")
    value = getattr(import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
