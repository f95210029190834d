"""Reach queries: a new movement from primitives (the paper's generalization).

Modules: ``reacher``, ``objective`` (the objective written once), ``problem``, ``prior``,
``defaults``, ``queries``, ``baselines``. Its public names,
below, are loaded from their modules on first use.
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__ = lazy_names(
    __name__,
    {
        "ReachSettings": "primopt.reach.reacher",
        "ReachResult": "primopt.reach.reacher",
        "Reacher": "primopt.reach.reacher",
        "ReachObjective": "primopt.reach.objective",
        "ReachData": "primopt.reach.problem",
        "ReachProblem": "primopt.reach.problem",
        "WeightPrior": "primopt.reach.prior",
        "StartOffset": "primopt.reach.prior",
    },
)
