"""Scores of generated movements against the energy-optimal movement of their task."""

import numpy as np
import pytest

from primopt.likeness import optimum, score
from primopt.metrics import min_jerk, peak_speed_time, straightness
from primopt.movement import Task
from primopt.synthesis import OCPSettings, SynthesisConfig, Synthesizer
from primopt.tasks import REST_POSTURE

SETTINGS = OCPSettings(samples=30)


@pytest.fixture(scope="module")
def problem():
    config = SynthesisConfig(settings=SETTINGS)
    arm = config.arm()
    muscles = config.resolved_muscles(arm)
    syn = Synthesizer(arm, muscles, SETTINGS)
    tracker = Synthesizer(arm, muscles, SETTINGS, track_weight=1e6)
    task = Task(np.array(REST_POSTURE), np.array([0.35, -0.12, -0.05]))
    best = optimum(syn, task, np.random.default_rng(0), starts=2)
    return arm, tracker, best


def test_the_optimum_scores_as_itself(problem):
    arm, tracker, best = problem
    assert best.converged
    s = score(best.q, best, arm, tracker)
    assert s.joint_rmse_rad == 0.0
    assert s.effort_ratio == pytest.approx(1.0, abs=1e-5)
    assert s.tracking_gap_rad < 1e-6
    assert s.final_error_m < 1e-4
    line = min_jerk(best.hand[0], best.task.target, np.linspace(0, 1, len(best.t)))
    assert s.path_error_m == pytest.approx(np.linalg.norm(best.hand - line, axis=1).max())
    assert s.path_error_m > 0.005  # the optimum bows away from the line (measured 1.0 cm)
    assert s.straightness == straightness(arm.hand(best.q))
    assert s.peak_speed_time == peak_speed_time(arm.hand(best.q), best.t)
    assert s.limit_violation_rad == 0.0


def test_a_detour_scores_worse(problem):
    arm, tracker, best = problem
    bump = 0.05 * np.sin(np.linspace(0, np.pi, len(best.t))) ** 2
    s = score(best.q + bump[:, None], best, arm, tracker)
    expected = np.sqrt(np.mean(bump**2))
    assert s.joint_rmse_rad == pytest.approx(expected, rel=1e-12)
    assert s.effort_ratio > 1.2


def test_limit_violations_are_measured_and_effort_can_be_skipped(problem):
    arm, _, best = problem
    q = best.q.copy()
    q[10, 2] = arm.upper[2] + 0.1
    s = score(q, best, arm, None)
    assert s.limit_violation_rad == pytest.approx(0.1)
    assert np.isnan(s.effort_ratio) and np.isnan(s.tracking_gap_rad)
