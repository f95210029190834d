"""The least path ratio of an answer at its distance: the quantile trend and its row."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from test_bow import _arc

from primopt.errors import InputError
from primopt.metrics import path_ratio
from primopt.reach.bow import PathBow
from primopt.reach.floor import TOLERANCE, RatioFloor
from primopt.reach.reacher import ReachSettings


def test_the_quantile_trend_is_the_fit_moved_to_that_share_of_the_paths():
    # at each distance four arcs, bowing 1/2, 1/1.25, 1.25 and 2 times the trend's excess:
    # the least-squares trend is the planted one, its residuals +-log 2 and +-log 1.25
    distance = np.array([0.1, 0.15, 0.2, 0.25, 0.3])
    factors = np.array([0.5, 0.8, 1.25, 2.0])
    arcs = [_arc(d, 1 + f * 0.03 * d**-1.6).T for d in distance for f in factors]
    hand = np.stack(arcs)
    trend = PathBow.of_paths(hand, "arcs")
    assert trend.scale == pytest.approx(0.03, rel=1e-3)
    assert trend.exponent == pytest.approx(-1.6, abs=1e-3)
    residual = np.log(np.tile(factors, len(distance)))
    for q in (10, 25, 50, 90):
        low = PathBow.of_paths(hand, "arcs", quantile=q)
        want = 0.03 * np.exp(np.percentile(residual, q))
        assert low.scale == pytest.approx(want, rel=2e-3)
        assert low.exponent == pytest.approx(trend.exponent)
        assert low.distance_range_m == pytest.approx(trend.distance_range_m)
    # the 10 % trend (2 of the 20 residuals lower: it lies in the lowest quarter) passes
    # through the arcs bowing half the trend, and every other arc bows more
    low = PathBow.of_paths(hand, "arcs", quantile=10)
    ratios = np.array([path_ratio(h.T) for h in hand]).reshape(len(distance), len(factors))
    floor = low.ratio(distance)
    np.testing.assert_allclose(ratios[:, 0], floor, rtol=1e-3)
    assert np.all(ratios[:, 1:] > floor[:, None] + 0.01)
    for bad in (0, 100, -5, "10"):
        with pytest.raises(InputError, match="quantile"):
            PathBow.of_paths(hand, "arcs", quantile=bad)
    with pytest.raises(InputError, match="path_ratio_floor"):
        ReachSettings(path_ratio_floor=(0.03, -1.6, 0.1))


def test_the_floor_row_is_the_path_length_linearised():
    # a hand path linear in the weights: h_j = a_j + B_j alpha (3, J), a bowed start
    j, k = 40, 3
    rng = np.random.default_rng(4)
    tau = np.linspace(0.0, 1.0, j)
    start = np.outer([0.2, 0.0, 0.0], tau) + np.outer([0.0, 0.03, 0.0], np.sin(np.pi * tau))
    basis = rng.normal(0.0, 0.01, (3, j, k)) * np.sin(np.pi * tau)[None, :, None]
    par_size = 2

    def hand_path(alpha, par):
        return ca.DM(start) + ca.horzcat(*[ca.DM(basis[:, i, :]) @ alpha for i in range(j)])

    bow = PathBow(0.03, -1.6, (0.1, 0.3))
    floor = RatioFloor(bow, hand_path, k, par_size)
    par = np.zeros(par_size)

    def length(alpha):
        h = start + basis @ alpha
        return float(np.sum(np.linalg.norm(np.diff(h, axis=1), axis=0)))

    alpha = rng.normal(0.0, 1.0, k)
    goal = floor.goal(np.zeros(3), np.array([0.2, 0.0, 0.0]))
    assert goal == pytest.approx(bow.ratio(0.2) * 0.2)
    a, lower = floor.row(alpha, par, goal)
    assert a.shape == (1, k) and lower.shape == (1,)
    # at the linearisation point the row's margin is the length minus the goal
    assert float(a[0] @ alpha - lower[0]) == pytest.approx(length(alpha) - goal, abs=1e-12)
    # its slope is the length's (central differences)
    step = 1e-6
    fd = [(length(alpha + step * e) - length(alpha - step * e)) / (2 * step) for e in np.eye(k)]
    np.testing.assert_allclose(a[0], fd, rtol=1e-6, atol=1e-9)
    h = (start + basis @ alpha).T
    assert floor.met(h, length(alpha)) and floor.met(h, length(alpha) * (1 + 0.5 * TOLERANCE))
    assert not floor.met(h, length(alpha) * (1 + 2 * TOLERANCE))
    with pytest.raises(InputError, match="bow"):
        RatioFloor((0.03, -1.6, 0.1, 0.3), hand_path, k, par_size)


@pytest.mark.slow  # a Gauss-Newton reacher is compiled
def test_a_reach_answer_is_held_at_the_floor(small_grid):
    from primopt.arm import ArmModel
    from primopt.database import read_database
    from primopt.primitives import extract
    from primopt.reach.reacher import Reacher

    out = small_grid(30)
    db, p = read_database(out), extract([out], k_max=8)
    arm = ArmModel.bundled()
    i = int(np.argmax(np.linalg.norm(db.hand[:, :, -1] - db.hand[:, :, 0], axis=1)))
    q0, target = db.q[i, :, 0], db.hand[i, :, -1]
    plain = Reacher(arm, p, ReachSettings(k=8)).solve(q0, target)
    assert plain.status == "ok" and plain.path_ratio_floor is None
    # a floor 5 % above the plain answer's ratio at every distance (b = 0): about 20 times
    # the nearly straight answer's excess (its length's slope is small there: rounds)
    least = 1.05 * path_ratio(plain.hand)
    bow = PathBow(least - 1.0, 0.0, (0.05, 1.0))
    held = Reacher(arm, p, ReachSettings(k=8, path_ratio_floor=bow.parameters)).solve(q0, target)
    assert held.status == "ok" and held.iterations > plain.iterations
    assert held.path_ratio_floor == pytest.approx(least)
    assert path_ratio(held.hand) >= least * (1 - TOLERANCE)
    assert held.final_error_m <= 1e-4
    assert held.to_dict()["path_ratio_floor"] == pytest.approx(least)
    # a floor the plain answer meets changes nothing
    low = PathBow(0.5 * (path_ratio(plain.hand) - 1.0), 0.0, (0.05, 1.0))
    same = Reacher(arm, p, ReachSettings(k=8, path_ratio_floor=low.parameters)).solve(q0, target)
    np.testing.assert_array_equal(same.alpha, plain.alpha)
