"""Time laws: the quintic spline of the samples, exact peaks, time scaling and limit margins."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from primopt.errors import InputError
from primopt.robot.timing import JointPath, Limits, margins, periods, round_up, shortest_duration


def random_path(rng: np.random.Generator, samples: int, joints: int, duration: float):
    """A random joint path: a random walk in (-1, 1) rad, at evenly spaced times."""
    steps = rng.normal(size=(samples, joints))
    q = np.cumsum(steps, axis=0)
    q -= q[0]
    q *= rng.uniform(0.05, 1.0) / max(1e-9, np.abs(q).max())
    return np.linspace(0.0, duration, samples), q


def test_the_spline_interpolates_the_samples_from_rest_to_rest():
    rng = np.random.default_rng(1)
    t, q = random_path(rng, 20, 3, 1.3)
    path = JointPath(t, q)
    s = (t - t[0]) / (t[-1] - t[0])
    np.testing.assert_allclose(path.spline(s), q, atol=1e-12)
    for order in (1, 2):
        np.testing.assert_allclose(path.spline([0.0, 1.0], nu=order), 0.0, atol=1e-9)


def test_exact_peaks_bound_and_meet_a_dense_sampling():
    rng = np.random.default_rng(2)
    t, q = random_path(rng, 15, 4, 1.0)
    path = JointPath(t, q)
    peaks = path.peaks()
    s = np.linspace(0, 1, 400_001)
    dense = {
        "min": path.spline(s).min(axis=0),
        "max": path.spline(s).max(axis=0),
        "velocity": np.abs(path.spline(s, nu=1)).max(axis=0),
        "acceleration": np.abs(path.spline(s, nu=2)).max(axis=0),
    }
    assert np.all(peaks["max"] >= dense["max"] - 1e-12)
    assert np.all(peaks["min"] <= dense["min"] + 1e-12)
    for key in ("velocity", "acceleration"):
        assert np.all(peaks[key] >= dense[key] - 1e-12)
        np.testing.assert_allclose(peaks[key], dense[key], rtol=1e-6)


def test_sample_scales_velocity_and_acceleration_with_the_duration():
    rng = np.random.default_rng(3)
    t, q = random_path(rng, 12, 2, 1.0)
    path = JointPath(t, q)
    t1, q1, qd1, qdd1 = path.sample(1.0, 100)
    t2, q2, qd2, qdd2 = path.sample(2.0, 50)  # the same phases
    np.testing.assert_allclose(q2, q1, atol=1e-12)
    np.testing.assert_allclose(qd2, qd1 / 2, atol=1e-12)
    np.testing.assert_allclose(qdd2, qdd1 / 4, atol=1e-12)
    assert t2[-1] == 2.0 and len(t2) == 101
    np.testing.assert_allclose(q1[[0, -1]], q[[0, -1]], atol=1e-12)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    samples=st.integers(3, 30),
    joints=st.integers(1, 4),
    source=st.floats(0.2, 3.0),
    rate=st.sampled_from([50.0, 100.0, 250.0, 1000.0]),
    acceleration_limited=st.booleans(),
)
def test_fitted_time_scaling_keeps_every_limit_and_is_the_shortest(
    seed, samples, joints, source, rate, acceleration_limited
):
    rng = np.random.default_rng(seed)
    t, q = random_path(rng, samples, joints, source)
    path = JointPath(t, q)
    limits = Limits(
        lower=np.full(joints, -2.0),
        upper=np.full(joints, 2.0),
        velocity=rng.uniform(0.1, 10.0, joints),
        acceleration=rng.uniform(0.5, 50.0, joints)
        if acceleration_limited
        else np.full(joints, np.inf),
        effort=np.full(joints, np.inf),
    )
    peaks = path.peaks()
    shortest = shortest_duration(peaks, limits)
    duration = round_up(shortest, rate)
    assert shortest <= duration < shortest + 1.0 / rate + 1e-9
    # the exported samples and a 16 times denser sampling of the same timed path
    for factor in (1, 16):
        _, qs, qd, qdd = path.sample(duration, rate * factor)
        assert np.all(np.abs(qd) <= limits.velocity * (1 + 1e-9))
        assert np.all(np.abs(qdd) <= limits.acceleration * (1 + 1e-9))
    report = margins(peaks, duration, np.zeros(joints), limits, [f"j{h}" for h in range(joints)])
    assert report["velocity"]["ok"] and report["acceleration"]["ok"]
    # 1 % faster breaks a limit: the velocity or the acceleration of some joint, densely sampled
    faster = 0.99 * shortest
    s = np.linspace(0, 1, 20_001)
    over_v = np.abs(path.spline(s, nu=1)).max(axis=0) / faster > limits.velocity
    over_a = np.abs(path.spline(s, nu=2)).max(axis=0) / faster**2 > limits.acceleration
    assert np.any(over_v | over_a)


def test_a_velocity_limit_broken_is_reported_not_clipped():
    rng = np.random.default_rng(4)
    t, q = random_path(rng, 10, 2, 1.0)
    path = JointPath(t, q)
    peaks = path.peaks()
    limits = Limits(
        np.full(2, -2.0),
        np.full(2, 2.0),
        peaks["velocity"] * 0.5,
        np.full(2, np.inf),
        np.full(2, 10.0),
    )
    report = margins(peaks, 1.0, np.array([1.0, 11.0]), limits, ["a", "b"])
    assert not report["within_limits"]
    assert not report["velocity"]["ok"] and not report["effort"]["ok"]
    assert report["position"]["ok"] and report["acceleration"]["ok"]
    np.testing.assert_allclose(report["velocity"]["peak"], peaks["velocity"])
    np.testing.assert_allclose(report["velocity"]["margin"], -0.5 * peaks["velocity"])
    assert any(v.startswith("velocity of a: peak") for v in report["violations"])
    assert any(v.startswith("effort of b: peak 11") for v in report["violations"])
    assert len(report["violations"]) == 3
    # the sampled path is the same path: nothing clipped
    _, _, qd, _ = path.sample(1.0, 1000)
    assert np.abs(qd).max() > limits.velocity.max()


def test_a_position_overshoot_of_the_spline_is_reported():
    t = np.linspace(0, 1, 5)
    q = np.array([[0.0], [0.9], [1.0], [0.9], [0.0]])  # the spline overshoots 1.0
    path = JointPath(t, q)
    peaks = path.peaks()
    assert peaks["max"][0] > 1.0
    limits = Limits(np.array([-1.0]), np.array([1.0]), *(np.array([np.inf]),) * 3)
    report = margins(peaks, 1.0, np.zeros(1), limits, ["j"])
    assert not report["position"]["ok"]
    assert report["violations"][0].startswith("position of j: angle 1.0")


@pytest.mark.parametrize(
    ("t", "q"),
    [
        ([0.0, 1.0], [[0.0], [np.nan]]),
        ([0.0, 0.0, 1.0], [[0.0], [1.0], [2.0]]),
        ([0.0], [[0.0]]),
        ([0.0, 1.0], [0.0, 1.0]),
    ],
)
def test_bad_samples_are_refused(t, q):
    with pytest.raises(InputError):
        JointPath(t, q)


def test_periods_and_round_up():
    assert periods(2.0, 100) == 200
    assert round_up(0.831, 100) == 0.84
    assert round_up(0.83, 100) == 0.83
    assert round_up(0.0, 100) == 0.01
    with pytest.raises(InputError, match="whole number of periods"):
        periods(0.835, 100)


def test_a_path_on_a_position_limit_is_kept_within_it_and_stays_c2():
    """A plateau on the upper limit (as a reach answer held by its bound): no overshoot."""
    s = np.linspace(0, 1, 40)
    bump = 1.3 * np.sin(np.pi * s) ** 2
    q = np.stack([np.minimum(bump, 1.0), 0.5 * s**2 * (3 - 2 * s)], axis=1)  # j0 sits on 1.0
    lower, upper = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    assert JointPath(s, q).peaks()["max"][0] > 1.0 + 1e-6  # the plain spline overshoots
    path = JointPath(s, q, lower, upper)
    peaks = path.peaks()
    assert peaks["max"][0] <= 1.0 + 1e-6 and list(path.repaired) == ["0"]
    np.testing.assert_allclose(path.spline(s), q, atol=1e-12)  # through every sample
    fine = np.linspace(0, 1, 200_001)
    assert path.spline(fine)[:, 0].max() <= 1.0 + 1e-6
    # the untouched joint keeps the quintic spline; accelerations continuous at the samples
    np.testing.assert_allclose(path.spline(fine)[:, 1], JointPath(s, q).spline(fine)[:, 1])
    eps = 1e-9
    inner = s[1:-1]
    left, right = path.spline(inner - eps, nu=2), path.spline(inner + eps, nu=2)
    assert np.abs(left - right).max() < 1e-4
    # exact peaks still bound a dense sampling
    assert np.all(peaks["acceleration"] >= np.abs(path.spline(fine, nu=2)).max(axis=0) - 1e-9)


def test_the_effort_bound_covers_the_torque_between_grid_points():
    """EffortCurve.peak bounds a 50x denser evaluation of the same torque model, at any T.

    It is conservative by at most its own between-points allowance (h^2/8 |tau''|: ~1e-3 of
    the peak on this rough random path, ~2e-6 on an HRP-2 movement).
    """
    from primopt.robot.timing import EffortCurve

    rng = np.random.default_rng(7)
    t, q = random_path(rng, 12, 2, 1.0)
    path = JointPath(t, q)

    def terms(per):
        _, qs, dq, ddq = path.dense(per)
        inertia = 1.0 + 0.5 * np.cos(qs)  # a configuration-dependent inertia
        return inertia * ddq - 0.25 * np.sin(qs) * dq**2, 0.1 * dq, 3.0 * np.sin(qs)

    curve, fine = EffortCurve(*terms(32)), EffortCurve(*terms(1600))
    for duration in (0.05, 0.3, 1.0, 10.0):
        truth = np.abs(fine._at(fine.terms, duration)).max(axis=0)
        assert np.all(curve.peak(duration) >= truth)
        allowance = curve._at(curve.between, duration).max(axis=0)
        assert np.all(curve.peak(duration) - truth <= allowance)
        assert np.all(allowance <= 1e-2 * truth)
    limit = np.array([5.0, 5.0])
    shortest = curve.shortest(limit)
    assert np.all(curve.peak(shortest) <= limit * (1 + 1e-9))
    assert np.any(curve.peak(shortest * 0.99) > limit)
    for longer in (1.01, 1.5, 4.0, 100.0):
        assert np.all(curve.peak(shortest * longer) <= limit * (1 + 1e-9))
    # gravity alone (the path run infinitely slowly) above a limit: no duration at all
    assert curve.shortest(0.99 * curve.still()) is None
    assert curve.shortest(1.01 * curve.still()) > 0


def test_the_fit_is_the_same_at_any_rate_within_one_period():
    from primopt.robot.timing import EffortCurve, fit

    rng = np.random.default_rng(8)
    t, q = random_path(rng, 30, 3, 1.0)
    path = JointPath(t, q)
    _, qs, dq, ddq = path.dense()
    curve = EffortCurve(2.0 * ddq, 0.2 * dq, np.cos(qs))
    limits = Limits(*(np.full(3, v) for v in (-5.0, 5.0, 100.0, np.inf, 4.0)))
    fits = {
        rate: fit(path.peaks(), limits, curve, rate, ["a", "b", "c"], 60.0)
        for rate in (100.0, 500.0, 2000.0, 10_000.0)
    }
    exact = curve.shortest(limits.effort)
    for rate, f in fits.items():
        assert f.limited_by == "effort"
        assert exact <= f.duration < exact + 1.0 / rate + 1e-12
