"""Energy-optimal movements: the muscle model, the optimal-control problem, database builds.

Modules: ``ocp``, ``muscle``, ``build``, ``multistart``, ``likeness``. Its public names,
below, are loaded from their modules on first use.
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__ = lazy_names(
    __name__,
    {
        "OCPSettings": "primopt.synthesis.ocp",
        "SynthesisConfig": "primopt.synthesis.ocp",
        "solve_task": "primopt.synthesis.ocp",
        "Synthesizer": "primopt.synthesis.ocp",
        "MuscleParams": "primopt.synthesis.muscle",
        "BuildReport": "primopt.synthesis.build",
        "dask_client": "primopt.synthesis.build",
        "build_database": "primopt.synthesis.build",
        "MultiStart": "primopt.synthesis.multistart",
        "multistart_solve": "primopt.synthesis.multistart",
    },
)
