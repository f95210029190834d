"""The weight prior: closed-form leave-one-out against refits, the mean against the GP."""

import numpy as np
import pytest

from primopt.errors import InputError
from primopt.primitives import fit
from primopt.reach.prior import WeightPrior


def _primitives(m=24, seed=0):
    """Primitives of random smooth displacements whose weights depend on the task."""
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-1, 1, (m, 6))
    target = rng.uniform(-0.3, 0.3, (m, 3))
    tau = np.linspace(0, 1, 20)
    shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    amp = np.sin(0.5 * q0[:, :3] + 2 * target)  # (m, 3): a smooth function of the task
    d = np.zeros((m, 6, 20))
    d[:, :3] = amp[:, :, None] * shape
    d[:, 3:] = amp[:, :, None] ** 2 * np.sin(np.pi * tau)
    d += 1e-3 * rng.standard_normal(d.shape)
    p = fit(d, k_max=8)
    p.task_q0, p.task_target = q0, target
    return p


def _gp_mean(z_train, y, z, noise):
    """The GP posterior mean, written out independently of primopt.reach.prior."""
    k = np.exp(-0.5 * np.sum((z_train[:, None] - z_train[None]) ** 2, axis=-1))
    ks = np.exp(-0.5 * np.sum((z[None] - z_train) ** 2, axis=-1))
    mu = y.mean(axis=0)
    return mu + ks @ np.linalg.solve(k + noise * np.eye(len(y)), y - mu)


def test_the_mean_is_the_gaussian_process_posterior_mean():
    p = _primitives()
    prior = WeightPrior.fit(p, 5, scales=(0.7, 0.2, 0.05))
    z = np.hstack([p.task_q0 / 0.7, p.task_target / 0.2])
    q0, target = np.full(6, 0.1), np.array([0.05, -0.1, 0.2])
    query = np.concatenate([q0 / 0.7, target / 0.2])
    expected = _gp_mean(z, p.coefficients[:, :5], query, 0.05)
    np.testing.assert_allclose(prior.mean(q0, target), expected, rtol=1e-10, atol=1e-12)


def test_leave_one_out_is_the_refit_without_each_movement():
    p = _primitives()
    scales = (0.7, 0.2, 0.05)
    prior = WeightPrior.fit(p, 8, scales=scales)
    z = np.hstack([p.task_q0 / 0.7, p.task_target / 0.2])
    alpha = p.coefficients[:, :8]
    residuals = []
    for i in range(len(z)):
        keep = np.arange(len(z)) != i
        # the closed form keeps the mean of all movements: refit with that same offset
        mu = alpha.mean(axis=0)
        k = np.exp(-0.5 * np.sum((z[keep][:, None] - z[keep][None]) ** 2, axis=-1))
        ks = np.exp(-0.5 * np.sum((z[i] - z[keep]) ** 2, axis=-1))
        pred = mu + ks @ np.linalg.solve(k + 0.05 * np.eye(len(k)), alpha[keep] - mu)
        residuals.append(alpha[i] - pred)
    residuals = np.array(residuals)
    np.testing.assert_allclose(prior.variance, np.mean(residuals**2, axis=0), rtol=1e-8)
    size = p.phi.shape[1] * p.phi.shape[2]
    expected = np.sqrt(np.mean(np.sum(residuals**2, axis=1)) / size)
    assert prior.loo_rmse_rad == pytest.approx(expected, rel=1e-8)
    # with one group per movement, the group selection scores the same leave-one-out RMSE
    chosen, rmse = WeightPrior.select(p, 8, np.arange(len(z)), grid=(scales,))
    assert chosen == scales and rmse == pytest.approx(expected, rel=1e-8)


def test_the_prior_predicts_held_out_weights_better_than_their_mean():
    p = _primitives(m=60)
    prior = WeightPrior.fit(p, 3, scales=(1.0, 0.3, 1e-3))
    spread = np.var(p.coefficients[:, :3], axis=0)
    assert np.all(prior.variance < 0.5 * spread), (prior.variance, spread)


def test_bad_prior_inputs():
    p = _primitives()
    with pytest.raises(InputError, match="prior scales"):
        WeightPrior.fit(p, 3, scales=(0.0, 0.2, 0.01))
    p.task_q0 = np.full_like(p.task_q0, np.nan)
    with pytest.raises(InputError, match="source tasks"):
        WeightPrior.fit(p, 3)


def _people(people=8, each=10, slopes=(0.5, 0.5, 0.5, 0.0, 0.0, 0.8), seed=1):
    """Primitives of people whose start offset is kept at the end by ``slopes`` per joint."""
    rng = np.random.default_rng(seed)
    m = people * each
    groups = np.repeat(np.arange(people), each)
    offset = rng.normal(0.0, 0.3, (people, 6))[groups]
    target = rng.uniform(-0.3, 0.3, (m, 3))
    base = np.hstack([np.sin(2 * target), np.cos(2 * target)])  # (m, 6), smooth in the target
    q0 = 0.5 * base + offset + 0.01 * rng.standard_normal((m, 6))
    end = base[:, ::-1] + np.array(slopes) * offset + 0.02 * rng.standard_normal((m, 6))
    tau = np.linspace(0, 1, 20)
    shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    p = fit((end - q0)[:, :, None] * shape, k_max=6)
    p.task_q0, p.task_target = q0, target
    return p, groups


def test_the_start_offset_is_carried_where_people_keep_it():
    slopes = np.array([0.5, 0.5, 0.5, 0.0, 0.0, 0.8])
    p, groups = _people(slopes=tuple(slopes))
    prior = WeightPrior.fit(p, 6, scales=(1.0, 0.5, 0.01), groups=groups)
    offset = prior.start_offset
    np.testing.assert_allclose(offset.slope, slopes, atol=0.1)
    assert offset.joints[slopes > 0].all()  # where no offset is kept, the slope is ~0 (above)
    # its regressions are the GP of the start and end postures on the target, and the slope
    # is that of the residuals of each person refitted without them
    end = p.task_q0 + p.coefficients @ p.phi[:, :, -1]
    postures = np.hstack([p.task_q0, end])
    z = p.task_target / 0.5
    mu = postures.mean(axis=0)
    residual = np.empty_like(postures)
    for g in set(groups.tolist()):
        out = groups == g
        k = np.exp(-0.5 * np.sum((z[~out][:, None] - z[~out][None]) ** 2, axis=-1))
        ks = np.exp(-0.5 * np.sum((z[out][:, None] - z[~out][None]) ** 2, axis=-1))
        fitted = mu + ks @ np.linalg.solve(k + 0.01 * np.eye(len(k)), postures[~out] - mu)
        residual[out] = postures[out] - fitted
    start, finish = residual[:, :6], residual[:, 6:]
    np.testing.assert_allclose(
        offset.slope, np.sum(start * finish, 0) / np.sum(start**2, 0), rtol=1e-6
    )
    q0, target = p.task_q0[0] + 0.2, np.array([0.1, -0.2, 0.05])
    expected_mu = _gp_mean(z, postures, target / 0.5, 0.01)
    # the offset clipped to the largest of the source movements' (no extrapolation)
    bound = np.max(np.abs(start), axis=0)
    np.testing.assert_allclose(offset.start_range_rad, bound, rtol=1e-6)
    shift = np.clip(q0 - expected_mu[:6], -bound, bound)
    predicted = expected_mu[6:] + offset.slope * shift
    np.testing.assert_allclose(offset.end_posture(q0, target), predicted, atol=1e-8)
    far = expected_mu[:6] + 10 * bound  # 10x past every person's start offset
    at_bound = expected_mu[6:] + offset.slope * bound
    np.testing.assert_allclose(offset.end_posture(far, target), at_bound, atol=1e-8)
    # the prior mean ends there on the chosen joints (the primitives span the ramp) and
    # where the plain GP ends on the others
    plain = WeightPrior.fit(p, 6, scales=(1.0, 0.5, 0.01))
    moved = q0 + prior.mean(q0, target) @ p.phi[:, :, -1]
    kept = q0 + plain.mean(q0, target) @ p.phi[:, :, -1]
    np.testing.assert_allclose(moved[offset.joints], predicted[offset.joints], atol=1e-8)
    np.testing.assert_allclose(moved[~offset.joints], kept[~offset.joints], atol=1e-8)


def test_the_start_offset_needs_two_groups():
    p, groups = _people()
    with pytest.raises(InputError, match="groups"):
        WeightPrior.fit(p, 6, groups=np.zeros_like(groups))
    with pytest.raises(InputError, match="groups"):
        WeightPrior.fit(p, 6, groups=groups[:-1])


@pytest.mark.slow
def test_robot_primitives_keep_the_plain_prior_in_a_reach():
    """No groups (a robot database), or the start offset switched off: the prior as before."""
    import dataclasses

    from primopt.arm import ArmModel
    from primopt.reach.prior import DEFAULT_SCALES
    from primopt.reach.reacher import Reacher, ReachSettings

    p, groups = _people()
    arm = ArmModel.bundled("hrp2")
    p.sources = [{"model_name": arm.name, "model_sha256": arm.urdf_sha256, "joints": None}]
    settings = ReachSettings(k=6)
    plain = WeightPrior.fit(p, 6, DEFAULT_SCALES)
    q0, target = p.task_q0[3] + 0.1, np.array([0.1, -0.2, 0.05])
    robot = Reacher(arm, p, settings)
    assert robot.prior.start_offset is None
    np.testing.assert_array_equal(robot.prior.mean(q0, target), plain.mean(q0, target))
    p.task_group = groups.astype(str)
    people = Reacher(arm, p, settings)
    grouped = WeightPrior.fit(p, 6, DEFAULT_SCALES, groups=p.task_group)
    np.testing.assert_array_equal(people.prior.mean(q0, target), grouped.mean(q0, target))
    assert not np.allclose(grouped.mean(q0, target), plain.mean(q0, target))
    off = Reacher(arm, p, dataclasses.replace(settings, start_offset=False))
    np.testing.assert_array_equal(off.prior.mean(q0, target), plain.mean(q0, target))
    p.task_group = np.full(len(groups), "hrp2")  # one group: nothing to learn across groups
    alone = Reacher(arm, p, settings)
    np.testing.assert_array_equal(alone.prior.mean(q0, target), plain.mean(q0, target))
