"""Scores of generated movements against the energy-optimal movement of their task."""

from types import SimpleNamespace

import numpy as np
import pytest

from primopt.movement import Movement, Task
from primopt.synthesis.likeness import optimum, score
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer
from primopt.tasks.grids import REST_POSTURE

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
    assert 0.005 < s.path_error_m < 0.02  # the optimum bows away from the line (measured 1.0 cm)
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


class _IdentityArm:
    """A stand-in arm whose hand is its three joint angles (m = rad), limits [-1, 0.015] on y."""

    lower = np.array([-1.0, -1.0, -1.0])
    upper = np.array([1.0, 0.015, 1.0])

    def hand(self, q: np.ndarray) -> np.ndarray:
        return np.array(q, dtype=float)


class _FixedTracker:
    """A stand-in tracker: effort 3.0 and gap 0.001 rad for any path; remembers what it got."""

    def track(self, q: np.ndarray, duration: float):
        self.q, self.duration = q, duration
        return SimpleNamespace(cost=3.0, converged=True), 0.001


def test_scores_of_a_constructed_case_match_hand_computed_values():
    # the optimum: a minimum-jerk reach of 0.3 m along x in 1 s, 21 samples, cost 2.0
    tau = np.linspace(0.0, 1.0, 21)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    q_opt = np.column_stack([0.3 * s, np.zeros(21), np.zeros(21)])
    task = Task(np.zeros(3), np.array([0.3, 0.0, 0.0]), 1.0)
    zeros = np.zeros((21, 6))
    best = Movement(
        task=task,
        t=tau,
        q=q_opt,
        qd=zeros[:, :3],
        u=zeros,
        force=zeros,
        hand=q_opt,
        status="Solve_Succeeded",
        iterations=5,
        cost=2.0,
        solve_s=0.1,
        final_error_m=0.0,
    )
    # the generated path: the optimum plus a sideways bump 0.02 sin^2(pi tau) on y
    bump = 0.02 * np.sin(np.pi * tau) ** 2
    q = q_opt + np.column_stack([np.zeros(21), bump, np.zeros(21)])
    tracker = _FixedTracker()
    got = score(q, best, _IdentityArm(), tracker)
    # sum over k = 0..20 of sin^4(pi k / 20) is 3 * 20 / 8 = 7.5: RMSE = sqrt(0.02^2 7.5 / 63)
    assert got.joint_rmse_rad == pytest.approx(np.sqrt(0.0004 * 7.5 / 63), rel=1e-12)
    assert got.path_error_m == pytest.approx(0.02, rel=1e-12)  # the bump's top, at tau = 0.5
    assert got.straightness == pytest.approx(0.02 / 0.3, rel=1e-12)
    assert got.peak_speed_time == 0.5  # a symmetric speed profile peaking mid-way
    assert got.final_error_m == pytest.approx(0.0, abs=1e-15)
    assert got.limit_violation_rad == pytest.approx(0.02 - 0.015, rel=1e-12)
    assert got.effort_ratio == 1.5 and got.tracking_gap_rad == 0.001
    # the tracker got the path clipped into the limits, and the task's duration
    assert tracker.q[:, 1].max() == 0.015 and tracker.duration == 1.0
    np.testing.assert_array_equal(tracker.q[:, 0], q_opt[:, 0])
