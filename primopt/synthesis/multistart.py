"""Multi-start solves: the reaching OCP is not convex, so look for lower-cost optima.

The arm is redundant (6 joints for a 3-D target), and the energy-optimal problem has local
optima whose joint paths can differ by tenths of a radian. A multi-start solve re-solves a
task from initial guesses that end at other inverse-kinematics postures of the same target
and keeps the lowest-cost converged solution.
May use: numpy, :mod:`primopt.ik`, :mod:`primopt.movement`, :mod:`primopt.synthesis.ocp`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.ik import solve_ik
from primopt.movement import Movement, Task
from primopt.synthesis.ocp import Synthesizer


@dataclass
class MultiStart:
    """The outcome of a multi-start solve.

    Attributes
    ----------
    best
        The lowest-cost converged movement (the default solve's when none converged).
    costs
        Cost of each start, the default guess first, shape (S,); nan where it did not converge.
    joint_rms_rad
        RMS distance (rad) of each start's joint path to the best one, shape (S,).
    """

    best: Movement
    costs: np.ndarray
    joint_rms_rad: np.ndarray

    @property
    def improvement(self) -> float:
        """Relative cost decrease of the best start over the default guess (0 if none)."""
        first = self.costs[0]
        return float((first - self.best.cost) / first) if np.isfinite(first) else 0.0


def multistart_solve(
    syn: Synthesizer, task: Task, rng: np.random.Generator, starts: int = 4
) -> MultiStart:
    """Solve ``task`` from the default guess and ``starts - 1`` others; keep the best.

    The other guesses are minimum-jerk joint paths to IK postures of the target found from
    random seed postures drawn uniformly inside the limits by ``rng``.
    """
    arm = syn.arm
    results = [syn.solve(task)[0]]
    for _ in range(starts - 1):
        seed = rng.uniform(arm.lower, arm.upper)
        ik = solve_ik(arm.model, arm.tip_id, task.target, seed, margin=0.05)
        if not ik.converged:
            continue
        results.append(syn.solve(task, warm=syn.initial_guess(task, ik.q))[0])
    costs = np.array([m.cost if m.converged else np.nan for m in results])
    best = results[int(np.nanargmin(costs))] if np.any(np.isfinite(costs)) else results[0]
    rms = np.array([np.sqrt(np.mean((m.q - best.q) ** 2)) for m in results])
    return MultiStart(best=best, costs=costs, joint_rms_rad=rms)
