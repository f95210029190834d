"""The recorded people's pace and the reference re-timed to it, in both solvers' forms."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from bothsolvers import both_solvers_agree

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import InputError
from primopt.metrics import min_jerk_profile
from primopt.primitives import extract
from primopt.reach.objective import ReachObjective
from primopt.reach.pace import Pace, covered_fraction
from primopt.reach.reacher import Reacher, ReachSettings

ARM = ArmModel.bundled()


def test_the_pace_is_the_median_covered_fraction():
    tau = np.linspace(0.0, 1.0, 11)
    # straight paths of different lengths and timings: covered fraction = their profile
    profiles = [tau, tau**2, np.sqrt(tau)]
    hand = np.stack([np.outer([1.0, 2.0 * i, 0.5], p) for i, p in enumerate(profiles, 1)])
    pace = Pace.of_paths(hand, "three")
    np.testing.assert_allclose(pace.profile, np.median(profiles, axis=0), atol=1e-14)
    np.testing.assert_allclose(covered_fraction(hand[1].T), tau**2, atol=1e-14)
    assert covered_fraction(np.zeros((5, 3))) is None
    # a zero-length path is left out of the median
    still = np.concatenate([hand, np.zeros((1, 3, 11))])
    np.testing.assert_allclose(Pace.of_paths(still, "four").profile, pace.profile, atol=1e-14)
    # resampled by linear interpolation in normalised time
    np.testing.assert_allclose(Pace(tuple(tau)).at(21), np.linspace(0, 1, 21), atol=1e-14)


@pytest.mark.parametrize(
    "profile", [(0.0, 0.6, 0.5, 1.0), (0.1, 1.0), (0.0, 0.9), (0.0,), (0.0, np.nan, 1.0)], ids=str
)
def test_bad_profiles_are_refused(profile):
    with pytest.raises(InputError, match="profile"):
        Pace(profile)
    with pytest.raises(InputError, match="reference_timing"):
        ReachSettings(reference_timing=profile)


def test_bad_paths_are_refused():
    with pytest.raises(InputError, match="hand"):
        Pace.of_paths(np.zeros((2, 2, 5)), "flat")
    with pytest.raises(InputError, match="hand"):
        Pace.of_paths(np.zeros((2, 3, 5)), "still")
    with pytest.raises(InputError, match="timing"):
        ReachObjective(
            "paper", 1e-4, np.linspace(0, 1, 5), "prior", None, 1.0, np.linspace(0, 1, 4)
        )


def test_the_reference_is_retimed_along_its_arc_length_in_both_forms():
    rng = np.random.default_rng(2)
    j = 15
    tau = np.linspace(0.0, 1.0, j)
    shape, timing = min_jerk_profile(tau), tau**1.5
    prior_path = np.cumsum(rng.normal(scale=0.02, size=(j, 3)), axis=0)
    end, target = prior_path[-1], np.array([0.3, -0.2, 0.1])
    own = ReachObjective("paper", 1e-4, shape, "prior", None, 0.75)
    timed = ReachObjective("paper", 1e-4, shape, "prior", None, 0.75, timing)
    path = own.reference_path(prior_path, end, target)
    ref = timed.reference_path(prior_path, end, target)
    # independently: the path's points at those fractions of its length (np.interp)
    covered = covered_fraction(path)
    want = np.stack([np.interp(timing, covered, path[:, c]) for c in range(3)], axis=1)
    np.testing.assert_allclose(ref, want, atol=1e-12)
    np.testing.assert_allclose(ref[[0, -1]], path[[0, -1]], atol=1e-12)
    expr = timed.reference_expr(ca.DM(prior_path.T), ca.DM(end), ca.DM(target))
    np.testing.assert_allclose(np.array(ca.evalf(expr)).T, ref, atol=1e-13)
    # on a straight path the re-timed reference covers exactly the asked fractions
    line = np.outer(shape, [0.2, 0.1, -0.1])
    flat = ReachObjective("paper", 1e-4, shape, "min-jerk", None, 1.0, timing)
    straight = flat.reference_path(np.zeros(3), np.zeros(3), line[-1])
    np.testing.assert_allclose(covered_fraction(straight), timing, atol=1e-12)


@pytest.fixture(scope="module")
def source(small_grid):
    """A 16-movement database (small grid, J = 30) and its primitives."""
    out = small_grid(30)
    return read_database(out), extract([out], k_max=8)


@pytest.mark.slow  # two reachers: the GN kinematics and the Ipopt NLP are compiled
def test_both_solvers_follow_the_retimed_reference(source):
    db, p = source
    pace = Pace.of_paths(db.hand, "the grid")
    ref, q0, target, mean = both_solvers_agree(ARM, db, p, {"reference_timing": pace.profile})
    # the reference differs from the untimed one, so the setting reaches the solvers
    plain = Reacher(ARM, p, ReachSettings(k=8, reference="prior", fallback=False))
    assert np.max(np.abs(plain.problem(q0, target, mean).ref - ref)) > 1e-4
