"""Numerical solvers that see a problem only through its public interface.

:mod:`primopt.solvers.problem` states what a problem offers (residual blocks and their
Jacobians, equality constraints, linear bounds, a quadratic prior);
:mod:`primopt.solvers.gauss_newton` is the constrained Gauss-Newton/SQP solver of such
problems and :mod:`primopt.solvers.qp` the bounded QP of its steps. The reach queries
(:mod:`primopt.reach.reacher`) state their problem in these terms.

May use: its own modules, numpy, daqp, the standard library. Nothing here imports
the rest of primopt: the domain modules use the solvers, never the reverse.
"""

from primopt.solvers.gauss_newton import (
    CONVERGED,
    UNREACHABLE,
    GaussNewton,
    GaussNewtonOptions,
    Iteration,
    SolverLog,
    SolverResult,
)
from primopt.solvers.problem import (
    LOSSES,
    Model,
    QuadraticPrior,
    ResidualProblem,
    gauss_newton_model,
)

__all__ = [
    "CONVERGED",
    "LOSSES",
    "UNREACHABLE",
    "GaussNewton",
    "GaussNewtonOptions",
    "Iteration",
    "Model",
    "QuadraticPrior",
    "ResidualProblem",
    "SolverLog",
    "SolverResult",
    "gauss_newton_model",
]
