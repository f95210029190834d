"""Movements from rest to rest: the change of the source paths, and reach answers built on it."""

from __future__ import annotations

import numpy as np
import pytest

from primopt.arm import ArmModel
from primopt.errors import DatabaseError, InputError
from primopt.metrics import end_speed_ratios, min_jerk_profile, speed_peaks
from primopt.primitives import fit, load_primitives, save_primitives
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.rest import rest_to_rest

ARM = ArmModel.bundled()
J = 40
TAU = np.linspace(0.0, 1.0, J)


def _moving(m: int, seed: int, wave: float = 0.1) -> np.ndarray:
    """Displacements (m, 6, J) rad that leave and arrive at speed: a ramp, a bell, a wave."""
    rng = np.random.default_rng(seed)
    span, waves = rng.uniform(-0.4, 0.4, size=(2, m, 6, 1))
    ramp = rng.uniform(0.2, 0.5, size=(m, 6, 1))
    bell = np.cumsum(min_jerk_profile(TAU))
    bell = (bell - bell[0]) / (bell[-1] - bell[0])
    return span * ((1.0 - ramp) * bell + ramp * TAU) + wave * waves * np.sin(2.0 * np.pi * TAU)


# ---------------------------------------------------------------- the change on known curves
def test_a_path_at_speed_gets_zero_end_steps_and_keeps_its_postures_and_its_middle():
    d = _moving(3, 0)
    at_rest = rest_to_rest(d, window=0.25)
    assert np.all(np.abs(d[:, :, [1, -1]] - d[:, :, [0, -2]]) > 1e-5)  # it moves at its ends
    np.testing.assert_allclose(at_rest[:, :, 1], at_rest[:, :, 0], atol=1e-15)
    np.testing.assert_allclose(at_rest[:, :, -1], at_rest[:, :, -2], atol=1e-15)
    np.testing.assert_array_equal(at_rest[:, :, [0, -1]], d[:, :, [0, -1]])
    middle = (TAU >= 0.25) & (TAU <= 0.75)
    np.testing.assert_array_equal(at_rest[:, :, middle], d[:, :, middle])
    # the closed form: d - v0 w h(tau / w) near the start, h(x) = x (1 - x)^3, with v0 the
    # first step over the first step of w h
    w, x = 0.25, np.minimum(TAU / 0.25, 1.0)
    h = w * x * (1 - x) ** 3
    v0 = (d[:, :, 1] - d[:, :, 0]) / h[1]
    start = TAU < 0.5
    np.testing.assert_allclose(at_rest[:, :, start], (d - v0[:, :, None] * h)[:, :, start])
    # twice differentiable where the change ends: its second difference fades there (a
    # cubic x (1 - x)^2, only once differentiable, would keep half of its largest)
    curvature = np.abs(np.diff((at_rest - d)[:, :, : J // 2], 2))
    edge = int(np.ceil(0.25 * (J - 1)))  # the first sample past the window
    assert curvature[:, :, edge - 2].max() < 0.1 * curvature.max()
    assert curvature[:, :, edge:].max() == 0.0


def test_the_change_is_linear_and_leaves_a_path_at_rest_alone():
    a, b = _moving(2, 1), _moving(2, 2)
    np.testing.assert_allclose(
        rest_to_rest(2.0 * a - 3.0 * b), 2.0 * rest_to_rest(a) - 3.0 * rest_to_rest(b), atol=1e-14
    )
    resting = rest_to_rest(a)
    np.testing.assert_allclose(rest_to_rest(resting), resting, rtol=0, atol=1e-15)


@pytest.mark.slow  # the arm's compiled kinematics
def test_the_hand_of_a_path_from_rest_to_rest_is_at_rest_at_its_ends_with_one_speed_peak():
    q0 = 0.5 * (ARM.lower + ARM.upper)
    moving = _moving(1, 3, wave=0.0)[0]
    hand = ARM.hand(q0 + rest_to_rest(moving[None])[0].T)
    start, end = end_speed_ratios(hand, TAU)
    assert start < 1e-12 and end < 1e-12
    assert speed_peaks(hand, TAU) == 1
    assert min(end_speed_ratios(ARM.hand(q0 + moving.T), TAU)) > 0.1  # before


@pytest.mark.parametrize(
    "d, window",
    [
        (np.zeros((2, 6, J)), 0.6),
        (np.zeros((2, 6, J)), 0.02),  # less than two steps of 1/39
        (np.zeros((2, 6, J)), float("nan")),
        (np.full((2, 6, J), np.nan), 0.5),
        (np.zeros((6, J)), 0.5),
        (np.zeros((2, 6, 3)), 0.5),
    ],
)
def test_bad_paths_and_windows_are_refused(d, window):
    with pytest.raises(InputError):
        rest_to_rest(d, window)


# ---------------------------------------------------------------- primitives and reaches
def _primitives(rest: bool, tmp_path):
    """Primitives of 30 moving source paths on the bundled arm (through their file)."""
    rng = np.random.default_rng(4)
    d = _moving(30, 5)
    q0 = 0.5 * (ARM.lower + ARM.upper) + rng.uniform(-0.2, 0.2, size=(30, 6))
    p = fit(d, k_max=18, rest_to_rest=rest)  # 18: the rank of the paths (6 joints x 3 shapes)
    p.task_q0, p.arm = q0, ARM.record()
    ends = q0 + d[:, :, -1]
    p.task_target = np.array([ARM.hand(q[None])[0] for q in ends])
    path = tmp_path / f"p{int(rest)}.h5"
    save_primitives(p, path)
    return load_primitives(path), q0, d


def test_primitives_of_paths_made_to_rest_start_and_end_at_rest_and_say_so(tmp_path):
    p, _, d = _primitives(True, tmp_path)
    assert p.rest_to_rest and not _primitives(False, tmp_path)[0].rest_to_rest
    steps = np.abs(p.phi[:, :, [1, -1]] - p.phi[:, :, [0, -2]])
    assert steps.max() < 1e-12
    # the coefficients are those of the changed paths: they reconstruct them, not the sources
    assert p.rmse(rest_to_rest(d), 18) < 1e-10 < p.rmse(d, 18)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["gn", "ipopt"])
def test_a_reach_from_rest_to_rest_primitives_starts_and_ends_at_rest(solver, tmp_path):
    p, q0s, d = _primitives(True, tmp_path)
    q0 = q0s[0] + 0.05
    target = ARM.hand((q0 + d[7][:, -1] * 0.9)[None])[0]
    reacher = Reacher(ARM, p, ReachSettings(k=8, solver=solver))
    # the limit rows: every sample but the start and the copies of the start and the end
    np.testing.assert_array_equal(reacher.row_samples, [*range(2, J - 2), J - 1])
    rows, lower, _ = reacher.limit_rows(q0)
    x = np.linspace(-0.1, 0.1, 8)
    moved = reacher.postures(q0, x)[reacher.row_samples] - ARM.lower - 1e-7
    np.testing.assert_allclose(rows @ x - lower, moved.reshape(-1), atol=1e-12)
    for start in (q0, np.where(np.arange(6) == 2, ARM.lower, q0)):  # also from a joint limit
        result = reacher.solve(start, target)
        assert result.status == "ok", result.solver_status
        np.testing.assert_array_equal(result.q[1], result.q[0])
        np.testing.assert_array_equal(result.q[-1], result.q[-2])
        ratios = end_speed_ratios(ARM.hand(result.q), TAU)
        assert max(ratios) == 0.0
        assert np.all(result.q >= ARM.lower - 1e-9) and np.all(result.q <= ARM.upper + 1e-9)
    moving, _, _ = _primitives(False, tmp_path)
    before = Reacher(ARM, moving, ReachSettings(k=8, solver=solver)).solve(q0, target)
    assert before.status == "ok" and min(end_speed_ratios(ARM.hand(before.q), TAU)) > 0.05


def test_primitives_marked_at_rest_that_move_at_their_ends_are_refused():
    p = fit(_moving(30, 5), k_max=18)
    p.arm, p.rest_to_rest = ARM.record(), True  # a file that says what it is not
    with pytest.raises(DatabaseError, match="rest_to_rest"):
        Reacher(ARM, p, ReachSettings(k=8, prior="none"))
