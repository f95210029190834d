"""The recorded people's path ratio at a distance and the reference bowed to it."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from bothsolvers import both_solvers_agree

from primopt.errors import InputError
from primopt.metrics import min_jerk_profile, path_ratio
from primopt.reach.bow import PathBow
from primopt.reach.objective import SHARE_MAX, ReachObjective
from primopt.reach.reacher import ReachSettings


def _arc(distance: float, ratio: float, samples: int = 201) -> np.ndarray:
    """A circular arc (J, 3) m over a straight distance (m) with the path ratio ``ratio``."""
    # the arc of half-angle t over a chord 2 R sin t has length 2 R t: ratio t / sin t
    lo, hi = 1e-6, np.pi - 1e-6
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mid / np.sin(mid) < ratio else (lo, mid)
    t = 0.5 * (lo + hi)
    radius = distance / (2 * np.sin(t))
    angle = np.linspace(-t, t, samples)
    return np.stack(
        [radius * np.sin(angle) + distance / 2, radius * (np.cos(angle) - np.cos(t)), 0 * angle],
        axis=1,
    )


def test_the_fit_recovers_a_power_law_of_known_arcs():
    distance = np.array([0.1, 0.15, 0.2, 0.25, 0.3])
    want = 1 + 0.03 * distance**-1.6
    hand = np.stack([_arc(d, r).T for d, r in zip(distance, want, strict=True)])
    np.testing.assert_allclose([path_ratio(h.T) for h in hand], want, rtol=1e-4)
    fit = PathBow.of_paths(hand, "arcs")
    assert fit.scale == pytest.approx(0.03, rel=1e-3)
    assert fit.exponent == pytest.approx(-1.6, abs=1e-3)
    assert fit.distance_range_m == pytest.approx((0.1, 0.3))
    assert fit.rms < 1e-3 and fit.paths == 5
    # outside the fitted distances the value at the nearest one
    assert fit.ratio(0.05) == pytest.approx(fit.ratio(0.1))
    assert fit.ratio(0.5) == pytest.approx(fit.ratio(0.3))
    expr = fit.ratio(ca.DM([0.05, 0.2, 0.5]))
    np.testing.assert_allclose(np.array(expr).ravel(), fit.ratio(np.array([0.05, 0.2, 0.5])))
    assert PathBow.of_parameters(fit.parameters).ratio(0.2) == pytest.approx(fit.ratio(0.2))


def test_bad_fits_and_settings_are_refused():
    with pytest.raises(InputError, match="hand"):
        PathBow.of_paths(np.zeros((3, 2, 5)), "flat")
    with pytest.raises(InputError, match="hand"):
        PathBow.of_paths(np.stack([_arc(0.2, 1.3).T] * 2), "one length")
    with pytest.raises(InputError, match="distance_range_m"):
        PathBow(0.03, -1.6, (0.3, 0.1))
    with pytest.raises(InputError, match="reference_ratio"):
        ReachSettings(reference_ratio=(0.03, -1.6, 0.1))
    with pytest.raises(InputError, match="reference_bow"):
        ReachSettings(reference_ratio=(0.03, -1.6, 0.1, 0.3), reference_bow=0.75)


def test_the_reference_takes_the_recorded_ratio_of_its_distance_in_both_forms():
    j = 60
    shape = min_jerk_profile(np.linspace(0.0, 1.0, j))
    fit = PathBow(0.03, -1.6, (0.1, 0.3))
    bowed = ReachObjective("paper", 1e-4, shape, "prior", None, 1.0, None, fit)
    # a prior path short of the target and bowed sideways, zero departure at its ends
    prior = np.outer(shape, [0.15, 0.02, 0.0]) + np.outer(np.sin(np.pi * shape), [0, 0.03, 0.01])
    for target in (np.array([0.25, 0.05, 0.0]), np.array([0.12, -0.02, 0.03])):
        ref = bowed.reference_path(prior, prior[-1], target)
        distance = float(np.linalg.norm(target))
        assert path_ratio(ref) == pytest.approx(fit.ratio(distance), rel=1e-9)
        np.testing.assert_allclose(ref[[0, -1]], [prior[0], target], atol=1e-12)
        # the share is that of the plain form: chord + share (prior - chord)
        chord = np.outer(shape, prior[-1])
        line = np.outer(shape, target)
        share = bowed.matched_share(line.T, (prior - chord).T)
        assert 0 < share < SHARE_MAX
        by_hand = chord + share * (prior - chord) + np.outer(shape, target - prior[-1])
        np.testing.assert_allclose(by_hand, ref, atol=1e-12)
        expr = bowed.reference_expr(ca.DM(prior.T), ca.DM(prior[-1]), ca.DM(target))
        np.testing.assert_allclose(np.array(ca.evalf(expr)).T, ref, atol=1e-12)
    # a straight prior path cannot bow: the share is 0, the reference the straight line
    straight = np.outer(shape, [0.1, 0.0, 0.0])
    ref = bowed.reference_path(straight, straight[-1], np.array([0.2, 0.0, 0.0]))
    assert path_ratio(ref) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(InputError, match="bow"):
        ReachObjective("paper", 1e-4, shape, "prior", None, 0.75, None, fit)


@pytest.mark.slow  # two reachers: the GN kinematics and the Ipopt NLP are compiled
def test_both_solvers_take_the_bowed_reference(small_grid):
    from primopt.arm import ArmModel
    from primopt.database import read_database
    from primopt.primitives import extract

    out = small_grid(30)
    db, p = read_database(out), extract([out], k_max=8)
    fit = PathBow.of_paths(db.hand, "the grid")
    arm = ArmModel.bundled()
    ref, q0, target, _ = both_solvers_agree(arm, db, p, {"reference_ratio": fit.parameters})
    assert path_ratio(ref) == pytest.approx(fit.ratio(np.linalg.norm(target - arm.hand(q0))))
