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
May use: :mod:`primopt.lazy` (each public name is imported from its module on first use).
"""

from importlib.metadata import PackageNotFoundError, version

from primopt.lazy import lazy_names

try:
    __version__ = version("primopt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

#: Public name -> module that defines it.
_PUBLIC = {
    "ArmModel": "primopt.arm",
    "ArmSpec": "primopt.arm",
    "task_grid": "primopt.tasks.placement",
    "SynthesisConfig": "primopt.synthesis.ocp",
    "OCPSettings": "primopt.synthesis.ocp",
    "Synthesizer": "primopt.synthesis.ocp",
    "MuscleParams": "primopt.synthesis.muscle",
    "Task": "primopt.movement",
    "make_plan": "primopt.tasks.sequence",
    "dask_client": "primopt.synthesis.build",
    "build_database": "primopt.synthesis.build",
    "read_database": "primopt.database",
    "extract": "primopt.primitives",
    "save_primitives": "primopt.primitives",
    "load_primitives": "primopt.primitives",
    "Reacher": "primopt.reach.reacher",
    "ReachSettings": "primopt.reach.reacher",
    "view": "primopt.viz",
    "PrimoptError": "primopt.errors",
    "InputError": "primopt.errors",
    "ModelError": "primopt.errors",
    "DatabaseError": "primopt.errors",
    "SolverError": "primopt.errors",
}

__all__ = ["__version__", *_PUBLIC]

__getattr__, __dir__ = lazy_names(__name__, _PUBLIC)
