"""Multi-start solves keep the lowest-cost converged optimum."""

from __future__ import annotations

import numpy as np
import pytest

from primopt.synthesis.multistart import multistart_solve
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, synthesizer
from primopt.tasks.grids import REST_POSTURE, grid
from primopt.tasks.sequence import make_plan


@pytest.fixture(scope="module")
def syn():
    return synthesizer(SynthesisConfig(settings=OCPSettings(samples=30)))


@pytest.mark.slow
def test_multistart_keeps_the_lowest_cost(syn):
    task = make_plan(grid("small"), "pairs", REST_POSTURE).task(1, REST_POSTURE)
    default = syn.solve(task)[0]
    result = multistart_solve(syn, task, np.random.default_rng(3), starts=4)
    assert result.costs[0] == pytest.approx(default.cost, rel=1e-12)  # the default guess first
    assert len(result.costs) >= 2  # at least one other IK posture was reachable
    assert result.best.converged
    assert result.best.cost == pytest.approx(np.nanmin(result.costs), rel=1e-12)
    assert result.best.cost <= default.cost
    assert result.improvement >= 0.0
    assert result.joint_rms_rad.min() == 0.0  # the best start itself
    np.testing.assert_allclose(result.best.hand[-1], task.target, atol=1e-4)


@pytest.mark.slow
def test_multistart_is_reproducible(syn):
    task = make_plan(grid("small"), "pairs", REST_POSTURE).task(2, REST_POSTURE)
    a = multistart_solve(syn, task, np.random.default_rng(7), starts=3)
    b = multistart_solve(syn, task, np.random.default_rng(7), starts=3)
    np.testing.assert_array_equal(a.costs, b.costs)


def test_improvement_is_the_relative_decrease_over_the_default_guess():
    from dataclasses import replace

    from primopt.movement import Movement, Task
    from primopt.synthesis.multistart import MultiStart

    t = np.linspace(0.0, 1.0, 3)
    zeros = np.zeros((3, 6))
    best = Movement(
        task=Task(np.zeros(6), np.zeros(3), 1.0, -1, 0),
        t=t, q=zeros, qd=zeros, u=np.zeros((3, 12)), force=np.zeros((3, 12)),
        hand=np.zeros((3, 3)), status="Solve_Succeeded", iterations=5, cost=3.0,
        solve_s=0.1, final_error_m=0.0,
    )  # fmt: skip
    outcome = MultiStart(best, costs=np.array([4.0, np.nan, 3.0]), joint_rms_rad=np.zeros(3))
    assert outcome.improvement == pytest.approx(0.25)
    # the default guess did not converge: no decrease to quote
    assert MultiStart(best, np.array([np.nan, 3.0]), np.zeros(2)).improvement == 0.0
    same = MultiStart(replace(best, cost=4.0), np.array([4.0]), np.zeros(1))
    assert same.improvement == 0.0
