"""The joint range people used: its bounds, its limit rows, and reach answers inside it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.metrics import min_jerk_profile
from primopt.primitives import fit
from primopt.reach.joint_range import RANGE_MARGIN_RAD, WIDER_MARGIN_RAD, JointRange
from primopt.reach.reacher import Reacher, ReachSettings

ARM = ArmModel.bundled()
J = 20


def test_the_range_is_the_paths_extremes_widened_by_the_margin():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(7, 4, 9))
    r = JointRange.of_paths(q, "seven")
    # independently: each joint's extremes over every movement and sample
    flat = np.moveaxis(q, 1, 2).reshape(-1, 4)
    np.testing.assert_allclose(r.lower, flat.min(axis=0) - RANGE_MARGIN_RAD, atol=1e-15)
    np.testing.assert_allclose(r.upper, flat.max(axis=0) + RANGE_MARGIN_RAD, atol=1e-15)
    assert RANGE_MARGIN_RAD == pytest.approx(np.radians(5.0))
    assert JointRange.of_paths(q, "x", margin=0.0).upper[0] == flat[:, 0].max()


@pytest.mark.parametrize(
    "bounds", [((1.0, 0.0),), ((0.0, np.nan),), ((0.0, 1.0, 2.0),), ()], ids=str
)
def test_bad_ranges_are_refused(bounds):
    with pytest.raises(InputError, match="joint_range"):
        JointRange(bounds)


def test_bad_paths_and_a_range_of_another_arm_are_refused():
    with pytest.raises(InputError, match="q"):
        JointRange.of_paths(np.zeros((0, 6, 5)), "none")
    with pytest.raises(InputError, match="margin"):
        JointRange.of_paths(np.zeros((1, 6, 5)), "one", margin=-1.0)
    with pytest.raises(InputError, match="joint_range"):
        Reacher(ARM, _primitives(), ReachSettings(k=6, prior="none", joint_range=((0, 1),)))


def _primitives():
    """Primitives spanning a minimum-jerk ramp of each joint (6 ramps, +-0.3 rad)."""
    ramp = min_jerk_profile(np.linspace(0.0, 1.0, J))
    d = np.zeros((12, ARM.n, J))
    for h in range(ARM.n):
        d[2 * h, h], d[2 * h + 1, h] = 0.3 * ramp, -0.3 * ramp
    return fit(d, k_max=6, sources=[{"joints": ARM.joint_names}])


def _q0() -> np.ndarray:
    return 0.5 * (ARM.lower + ARM.upper)


@pytest.mark.slow  # the first reacher of the session compiles its kinematics
def test_the_limit_rows_keep_the_range_and_widen_it_to_a_start_outside():
    q0 = _q0()
    lower, upper = q0 - 0.2, q0 + 0.2
    lower[1] = q0[1] + 0.05  # the start below this joint's range: widened down to it
    used = tuple(zip(lower, upper, strict=True))
    reacher = Reacher(ARM, _primitives(), ReachSettings(k=6, prior="none", joint_range=used))
    a, lo, hi = reacher.limit_rows(q0)
    # the rows are the joint at each row sample: bounds + q0 + the mean are the joints' bounds
    mean = reacher.data.mean[reacher.row_samples].reshape(-1)
    n = ARM.n
    low = (lo + mean).reshape(-1, n) + q0
    high = (hi + mean).reshape(-1, n) + q0
    want_low = np.maximum(ARM.lower, np.minimum(lower, q0)) + 1e-7
    want_high = np.minimum(ARM.upper, upper) - 1e-7
    np.testing.assert_allclose(low, np.tile(want_low, (len(low), 1)), atol=1e-12)
    np.testing.assert_allclose(high, np.tile(want_high, (len(high), 1)), atol=1e-12)
    plain = Reacher(ARM, _primitives(), ReachSettings(k=6, prior="none"))
    _, lo_arm, hi_arm = plain.limit_rows(q0)
    np.testing.assert_allclose((lo_arm + mean).reshape(-1, n)[0] + q0, ARM.lower + 1e-7)
    np.testing.assert_allclose((hi_arm + mean).reshape(-1, n)[0] + q0, ARM.upper - 1e-7)
    np.testing.assert_array_equal(a, plain.limit_rows(q0)[0])


@pytest.mark.slow
def test_answers_stay_in_the_range_where_the_target_allows_else_wider_else_the_arm_limits():
    q0 = _q0()
    used = tuple(zip(q0 - 0.15, q0 + 0.15, strict=True))
    settings = ReachSettings(k=6, prior="none", joint_range=used, fallback=False)
    reacher = Reacher(ARM, _primitives(), settings)
    near = ARM.hand(q0 + 0.1)  # reachable with every joint 0.1 rad from the start
    inside = reacher.solve(q0, near)
    assert inside.status == "ok" and inside.limits == "joint range"
    assert inside.to_dict()["limits"] == "joint range"
    assert np.all(inside.q >= q0 - 0.15 - 1e-9) and np.all(inside.q <= q0 + 0.15 + 1e-9)
    mid = q0.copy()
    mid[0] += 0.2  # the shoulder 0.2 rad away: beyond the range, inside it widened
    wider = reacher.solve(q0, ARM.hand(mid))
    assert wider.status == "ok" and wider.limits == "wider joint range"
    assert np.linalg.norm(ARM.hand(wider.q[-1]) - ARM.hand(mid)) <= settings.final_tol_m
    assert np.any(np.abs(wider.q - q0) > 0.15 + 1e-6)
    assert np.all(np.abs(wider.q - q0) <= 0.15 + WIDER_MARGIN_RAD + 1e-9)
    far = q0.copy()
    far[0] += 0.6  # the shoulder 0.6 rad away: not inside the range, nor widened
    outside = reacher.solve(q0, ARM.hand(far))
    assert outside.status == "ok" and outside.limits == "arm"
    # independently: pinocchio's hand of the last posture on the target, joints beyond the
    # range but inside the arm's limits
    assert np.linalg.norm(ARM.hand(outside.q[-1]) - ARM.hand(far)) <= settings.final_tol_m
    assert np.any(np.abs(outside.q - q0) > 0.15 + 1e-6)
    assert np.all(outside.q >= ARM.lower - 1e-9) and np.all(outside.q <= ARM.upper + 1e-9)
    plain = Reacher(ARM, _primitives(), ReachSettings(k=6, prior="none")).solve(q0, near)
    assert plain.limits is None and "limits" not in plain.to_dict()


def test_reachability_inside_a_joint_range_is_that_of_its_box():
    """A target the arm reaches only outside a range is unreachable inside it (and not
    beyond it); one reached by a posture inside the range is reachable inside it."""
    from primopt.tasks.placement import unreachable

    rest = ARM.rest_posture
    box = (rest - 0.05, rest + 0.05)
    inside = ARM.hand(rest + 0.03)  # pinocchio's FK of a posture inside the box
    far_q = np.clip(rest + 0.8, ARM.lower + 0.1, ARM.upper - 0.1)
    far = ARM.hand(far_q)
    assert np.linalg.norm(far - inside) > 0.1  # the case is real
    points = np.stack([inside, far])
    assert unreachable(ARM, points, 0.0) == []
    assert unreachable(ARM, points, 0.0, bounds=box) == [1]


def _fingertip(q: np.ndarray) -> np.ndarray:
    """The hand of posture ``q`` by pinocchio's FK of the model (not the reacher's CasADi)."""
    data = ARM.model.createData()
    pin.framesForwardKinematics(ARM.model, data, q)
    return data.oMf[ARM.tip_id].translation.copy()


@pytest.mark.slow
def test_the_range_start_ends_inside_the_range_on_the_target():
    q0 = _q0()
    used = tuple(zip(q0 - 0.15, q0 + 0.15, strict=True))
    settings = ReachSettings(k=6, prior="none", joint_range=used)
    reacher = Reacher(ARM, _primitives(), settings)
    lower, upper = reacher.data.end_bounds(q0)
    np.testing.assert_allclose(lower, np.maximum(ARM.lower, q0 - 0.15) + 1e-7, atol=1e-12)
    np.testing.assert_allclose(upper, np.minimum(ARM.upper, q0 + 0.15) - 1e-7, atol=1e-12)
    rng = np.random.default_rng(5)
    for _ in range(5):
        target = _fingertip(q0 + rng.uniform(-0.14, 0.14, ARM.n))
        x0 = rng.normal(0.0, 0.2, 6)
        alpha = reacher.range_start(q0, target, x0)
        end = reacher.postures(q0, alpha)[-1]
        assert np.all(end >= lower) and np.all(end <= upper)
        assert np.linalg.norm(_fingertip(end) - target) <= settings.final_tol_m
    far = q0.copy()
    far[0] += 0.6  # the shoulder 0.6 rad away: no posture inside the range on the target
    assert reacher.range_start(q0, _fingertip(far), np.zeros(6)) is None


@pytest.mark.slow
def test_a_target_the_usual_starts_miss_inside_the_range_is_found_from_the_range_start(
    monkeypatch,
):
    q0 = _q0()
    used = tuple(zip(q0 - 0.15, q0 + 0.15, strict=True))
    # 12 iterations: too few from the nearest task's weights, enough from the range start's
    settings = ReachSettings(k=6, prior="none", joint_range=used, fallback=False, max_iter=12)
    reacher = Reacher(ARM, _primitives(), settings)
    target = _fingertip(q0 + 0.14 * np.array([1, -1, 1, -1, 1, -1]))
    found = reacher.solve(q0, target)
    assert found.status == "ok" and found.limits == "joint range"
    assert np.linalg.norm(_fingertip(found.q[-1]) - target) <= settings.final_tol_m
    assert np.all(found.q >= q0 - 0.15) and np.all(found.q <= q0 + 0.15)
    monkeypatch.setattr(reacher, "range_start", lambda *_: None)  # the usual starts alone
    assert reacher.solve(q0, target).status != "ok"
