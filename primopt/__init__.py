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

__getattr__, __dir__, _PUBLIC = lazy_names(
    __name__,
    """
    arm: ArmModel ArmSpec
    movement: Task
    tasks.placement: task_grid
    tasks.sequence: make_plan
    synthesis.ocp: SynthesisConfig OCPSettings Synthesizer
    synthesis.muscle: MuscleParams
    synthesis.build: dask_client build_database
    database: read_database
    primitives: extract save_primitives load_primitives
    reach.reacher: Reacher ReachSettings
    viz: view
    errors: PrimoptError InputError ModelError DatabaseError SolverError
    """,
)

__all__ = ["__version__", *_PUBLIC]
