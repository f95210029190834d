"""Energy-optimal movements: the muscle model, the optimal-control problem, database builds.

Kept importable from the room, loaded on first use, the names of the former
``primopt.synthesis`` module and the build's: ``SynthesisConfig``, ``build_database``...
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__, __all__ = lazy_names(
    __name__,
    """
    ocp: OCPSettings SynthesisConfig Synthesizer solve_task synthesizer
    muscle: MuscleParams
    build: BuildReport build_database dask_client
    """,
)
