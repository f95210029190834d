"""Baselines: SLSQP on the reach NLP, differential-IK tracking, ProMP conditioning."""

from __future__ import annotations

import numpy as np
import pytest

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import InputError, SolverError
from primopt.ik import solve_ik
from primopt.metrics import min_jerk
from primopt.primitives import extract
from primopt.reach.baselines import (
    ProMPBaseline,
    ik_track,
    limit_violation,
    reach_objective,
    slsqp_reach,
)
from primopt.reach.capsules import CapsuleKinematics
from primopt.reach.clearance import AskedClearance, PathCheck
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.scene import ArmBodies, load_scene

ARM = ArmModel.bundled()
J = 30


@pytest.fixture(scope="module")
def source(small_grid):
    """A 16-movement energy-optimal database (small grid, J = 30) and its primitives."""
    out = small_grid(J)
    return read_database(out), extract([out], k_max=8)


@pytest.fixture(scope="module")
def reacher(source):
    return Reacher(ARM, source[1], ReachSettings(k=8))


def inside(q):
    """Smallest distance (rad) of postures q (J, n) to the limits, from the URDF's numbers."""
    return float(np.min(np.minimum(q - ARM.lower, ARM.upper - q)))


# ---------------------------------------------------------------------------------- SLSQP
@pytest.mark.parametrize(
    "task, shift, presses",
    [
        (11, [-0.01, 0.02, 0.0], False),
        # the optimum holds joint 1 on its upper limit: without the limit rows SLSQP's
        # result passes it by 0.057 rad (measured)
        (5, [-0.026, 0.029, 0.003], True),
    ],
)
def test_slsqp_reaches_the_target_inside_the_limits_at_the_gn_optimum(
    source, reacher, task, shift, presses
):
    db, _ = source
    q0, target = db.q0[task], db.target[task] + np.array(shift)
    result = slsqp_reach(reacher, q0, target)
    assert result.status == "ok", result.solver_status
    assert result.q.shape == (J, ARM.n) and result.alpha.shape == (8,)
    assert 0 < result.iterations < 500  # measured 15-21 iterations, 20-70 ms
    # the terminal equality is met to SLSQP's precision (measured <= 3e-11 m)
    assert np.linalg.norm(ARM.hand(result.q[-1]) - target) <= 1e-9
    np.testing.assert_allclose(result.q[0], q0, atol=1e-12)
    assert inside(result.q) >= 0.0
    assert (inside(result.q[1:]) < 1e-6) == presses  # a limit row is active, or none is
    # the fields are those of the movement: hand by pinocchio, the closed-form reference
    np.testing.assert_allclose(result.hand, ARM.hand(result.q), atol=1e-12)
    expected = min_jerk(ARM.hand(q0), target, np.linspace(0.0, 1.0, J))
    np.testing.assert_allclose(result.reference, expected, atol=1e-12)
    # the same optimum as GN from the same warm start, on the same objective (GN stops when
    # the predicted decrease is below gn_tol = 1e-6 relative: measured 0.8-3.6e-6 above
    # SLSQP on 16 queries); Ipopt's agreed with SLSQP's to 1e-8 on the same queries
    gn = reacher.solve(q0, target)
    assert gn.status == "ok"
    ours, theirs = (reach_objective(reacher, q0, target, r.alpha) for r in (result, gn))
    assert ours <= theirs * (1 + 1e-6)
    assert abs(ours - theirs) <= 1e-4 * theirs


def test_slsqp_status_follows_the_reachers_rules(source, reacher):
    db, _ = source
    result = slsqp_reach(reacher, db.q0[11], db.target[11] + 0.02, maxiter=1)
    assert result.status == "failed" and "Iteration limit" in result.solver_status
    assert result.iterations == 1


def test_slsqp_refuses_bad_queries(source, reacher):
    db, _ = source
    with pytest.raises(InputError, match="q0"):
        slsqp_reach(reacher, db.q0[0][:5], db.target[0])
    with pytest.raises(InputError, match="target"):
        slsqp_reach(reacher, db.q0[0], [0.3, 0.0])
    with pytest.raises(InputError, match="warm"):
        slsqp_reach(reacher, db.q0[0], db.target[0], warm=np.zeros(7))
    with pytest.raises(InputError, match="maxiter"):
        slsqp_reach(reacher, db.q0[0], db.target[0], maxiter=0)


# ------------------------------------------------------------------------ differential IK
def test_ik_track_follows_the_minimum_jerk_path_inside_the_limits(source):
    db, _ = source
    q0, target = db.q0[11], db.target[11]
    q = ik_track(ARM, q0, target, duration=1.0, samples=J, substeps=10)
    assert q.shape == (J, ARM.n)
    np.testing.assert_array_equal(q[0], q0)
    path = min_jerk(ARM.hand(q0), target, np.linspace(0.0, 1.0, J))
    deviation = np.linalg.norm(ARM.hand(q) - path, axis=1)
    # one linearised step per ms: its second-order error, corrected at the next step
    # (measured 1.3e-6 m at J = 30 and 1.2e-7 m at J = 100 with 10 substeps)
    assert deviation.max() <= 1e-5, deviation.max()
    assert deviation[-1] <= 1e-9  # measured 8e-13 m
    assert inside(q) >= 0.0
    # joint 1 runs into its upper limit on the way (without the limit it passes it)
    assert ARM.upper[1] - q[:, 1].max() <= 1e-6


def test_ik_track_with_a_barrier_keeps_the_clearance_that_the_free_track_breaks(source):
    """pink's collision barrier on a sphere beside the path: coal's check at every step."""
    db, _ = source
    q0, target = db.q0[11], db.target[11]
    steps = 60  # one IK step per returned sample: the check sees every posture pink took
    free = ik_track(ARM, q0, target, 1.0, steps + 1, substeps=1, velocity_limits=True)
    hand = ARM.hand(free)
    across = np.cross(hand[-1] - hand[0], [0.0, 0.0, 1.0])
    centre = hand[steps // 2] + 0.03 * across / np.linalg.norm(across)
    scene = load_scene({"spheres": [{"center": centre.tolist(), "radius": 0.02}]})
    asked = AskedClearance(scene, 0.02)
    capsules = CapsuleKinematics(ArmBodies.of(ARM))
    check = PathCheck(capsules, asked, [])
    assert check.nearest(free)[0].distance_m < 0.0  # the free track goes through it
    q = ik_track(
        ARM,
        q0,
        target,
        1.0,
        steps + 1,
        substeps=1,
        clearance=asked,
        capsules=capsules,
        velocity_limits=True,
    )
    # the barrier holds to first order at each step (measured 20.6 mm)
    assert check.nearest(q)[0].distance_m >= 0.02 - 1e-4
    assert np.linalg.norm(ARM.hand(q[-1]) - target) <= 1e-4  # around it, to the target
    assert inside(q) >= 0.0
    with pytest.raises(InputError, match="barrier_rate"):
        ik_track(ARM, q0, target, clearance=asked, barrier_rate=0.0)
    with pytest.raises(InputError, match="velocity_limits"):
        ik_track(ARM, q0, target, velocity_limits="yes")
    with pytest.raises(InputError, match="clearance"):
        ik_track(ARM, q0, target, clearance=0.02)


def test_ik_track_refuses_bad_arguments(source):
    db, _ = source
    with pytest.raises(InputError, match="samples"):
        ik_track(ARM, db.q0[0], db.target[0], samples=1)
    with pytest.raises(InputError, match="substeps"):
        ik_track(ARM, db.q0[0], db.target[0], substeps=0)
    with pytest.raises(InputError, match="q0"):
        ik_track(ARM, db.q0[0][:4], db.target[0])
    with pytest.raises(InputError, match="duration"):
        ik_track(ARM, db.q0[0], db.target[0], duration=0.0)


# --------------------------------------------------------------------------------- ProMP
def rbf_projection(y, weights):
    """Least-squares fit (numpy) of y (J, n) on the normalised RBFs of movement_primitives."""
    tau = np.linspace(0.0, 1.0, len(y))
    centres = np.linspace(0.0, 1.0, weights)
    h = -1.0 / (8.0 * weights**2 * np.log(0.7))
    phi = np.exp(-((tau[:, None] - centres[None]) ** 2) / (2.0 * h))
    phi /= phi.sum(axis=1, keepdims=True)
    return phi @ np.linalg.lstsq(phi, y, rcond=None)[0]


# the library's EM inverts M (nJ x nJ) matrices per iteration (multi-threaded OpenBLAS SVDs,
# measured 0.6 s single-threaded but 17-70 s on a loaded 2-core machine with 20 weights):
# it is tested with 10 weights per joint (0.1-0.3 s)
@pytest.mark.parametrize(
    "method, weights, above",
    [
        # the mean of least-squares weights is the least-squares fit of the mean
        ("regression", 20, 1e-9),
        # EM's weight mean is not exactly the least-squares one (measured 3.4e-4 rad above)
        ("imitate", 10, 5e-4),
    ],
)
def test_promp_mean_is_the_mean_of_the_training_trajectories(source, method, weights, above):
    db, _ = source
    y = db.q[db.converged].transpose(0, 2, 1)  # (M, J, n)
    promp = ProMPBaseline(weights, method=method).fit(y, 1.0)
    mean, expected = promp.mean_trajectory(), y.mean(axis=0)
    best = rbf_projection(expected, weights)  # the closest the RBFs come
    floor = np.abs(best - expected).max()  # measured 2.0e-4 rad (20), 1.5e-3 rad (10)
    error = np.abs(mean - expected).max()
    assert error <= floor + above, (error, floor)
    assert floor < 2e-3
    if method == "regression":
        np.testing.assert_allclose(mean, best, atol=1e-9)
        # and the batched weights are the library's, demonstration by demonstration
        from movement_primitives.promp import ProMP

        library = ProMP(n_dims=ARM.n, n_weights_per_dim=weights)
        w = np.mean([library.weights(np.linspace(0.0, 1.0, J), traj) for traj in y], axis=0)
        np.testing.assert_allclose(promp.promp.weight_mean, w, atol=1e-10)


def test_promp_conditioned_on_start_and_goal_postures(source):
    db, _ = source
    promp = ProMPBaseline.from_database(db)
    for task in (2, 11):
        q0, target = db.q0[task], db.target[task] + np.array([0.01, -0.01, 0.01])
        q, goal, ms = promp.generate(ARM, q0, target)
        assert q.shape == (J, ARM.n) and ms > 0.0
        # exact Gaussian conditioning up to the round-off of inverting the posture covariance:
        # measured <= 3e-11 rad at the start, <= 1.2e-14 rad at the goal (EM fit: 1.5e-9 and
        # 9e-14 rad; 1e-7 rad is 6e-8 m at the hand)
        np.testing.assert_allclose(q[0], q0, rtol=0, atol=1e-7)
        np.testing.assert_allclose(q[-1], goal, rtol=0, atol=1e-10)
        # the goal is the IK posture seeded at q0 (2 cm inside the limits): hand on target
        expected = solve_ik(ARM.model, ARM.tip_id, target, q0, margin=0.02)
        np.testing.assert_allclose(goal, expected.q, atol=1e-12)
        assert np.linalg.norm(ARM.hand(q[-1]) - target) <= 1e-6
        # the prior mean starts elsewhere: the conditioning moved it
        assert np.abs(promp.mean_trajectory()[0] - q0).max() > 1e-2
        assert limit_violation(ARM, q) <= 0.0  # measured 0.02-0.27 rad inside


def test_promp_refuses_bad_use(source):
    db, _ = source
    with pytest.raises(InputError, match="not fitted"):
        ProMPBaseline().generate(ARM, db.q0[0], db.target[0])
    with pytest.raises(InputError, match="method"):
        ProMPBaseline(method="em")
    with pytest.raises(InputError, match="q_trajectories"):
        ProMPBaseline().fit(np.zeros((1, J, ARM.n)), 1.0)
    promp = ProMPBaseline.from_database(db)
    with pytest.raises(SolverError, match="IK"):
        promp.generate(ARM, db.q0[0], [2.0, 0.0, 0.0])


def test_limit_violation():
    q = np.vstack([ARM.lower, ARM.upper, 0.5 * (ARM.lower + ARM.upper)])
    assert limit_violation(ARM, q) == 0.0
    q[2, 3] = ARM.upper[3] + 0.1
    assert limit_violation(ARM, q) == pytest.approx(0.1)
