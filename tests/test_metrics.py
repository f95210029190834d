import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from primopt.errors import InputError
from primopt.metrics import joint_limit_contact, min_jerk, peak_speed_time, straightness

H1 = np.array([0.30, -0.20, -0.25])
HF = np.array([0.40, 0.05, 0.00])


def rotation(angle: float) -> np.ndarray:
    """Rotation about the axis (1, 1, 1) / sqrt(3)."""
    axis = np.ones(3) / np.sqrt(3.0)
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


def test_min_jerk_endpoints_and_paper_form():
    tau = np.linspace(0.0, 1.0, 51)
    path = min_jerk(H1, HF, tau)
    assert path.shape == (51, 3)
    np.testing.assert_allclose(path[0], H1)
    np.testing.assert_allclose(path[-1], HF)
    paper = H1 + np.outer(15 * tau**4 - 6 * tau**5 - 10 * tau**3, H1 - HF)
    np.testing.assert_allclose(path, paper, atol=1e-15)


def test_min_jerk_is_straight():
    assert straightness(min_jerk(H1, HF, np.linspace(0.0, 1.0, 101))) < 1e-12


def test_min_jerk_velocity_is_the_derivative_of_the_closed_form():
    duration = 0.8
    t = np.linspace(0.0, duration, 2001)
    tau = t / duration
    numeric = np.gradient(min_jerk(H1, HF, tau), t, axis=0)
    exact = np.outer((30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration, HF - H1)
    peak = np.max(np.linalg.norm(exact, axis=1))
    np.testing.assert_allclose(numeric[1:-1], exact[1:-1], atol=1e-5 * peak)
    np.testing.assert_allclose(peak, 1.875 * np.linalg.norm(HF - H1) / duration)


def test_min_jerk_peak_speed_time_converges_to_one_half():
    errors = []
    for samples in (100, 1001):
        t = np.linspace(0.0, 1.2, samples)
        fraction = peak_speed_time(min_jerk(H1, HF, t / 1.2), t)
        errors.append(abs(fraction - 0.5))
    assert errors[0] <= 1.0 / 99  # within a sample when the peak falls between two samples
    assert errors[1] < 1e-9  # a sample sits on the peak
    assert errors[1] < errors[0]


def test_peak_speed_time_ignores_rest_before_onset_and_after_offset():
    tau = np.linspace(0.0, 1.0, 1001)
    path = np.vstack([np.repeat(H1[None], 300, axis=0), min_jerk(H1, HF, tau)[1:-1]])
    path = np.vstack([path, np.repeat(HF[None], 50, axis=0)])
    t = np.arange(len(path)) * 1e-3
    assert peak_speed_time(path, t) == pytest.approx(0.5, abs=2e-3)


def test_peak_speed_time_of_a_skewed_profile():
    t = np.linspace(0.0, 1.0, 1001)
    early = min_jerk(H1, HF, np.sqrt(t))  # time warp: the speed peaks before mid-movement
    assert peak_speed_time(early, t) < 0.4


def test_circular_arc_gives_sagitta_over_chord():
    radius, half_angle = 0.3, 0.6
    angles = np.linspace(-half_angle, half_angle, 201)
    arc = np.column_stack([radius * np.sin(angles), radius * np.cos(angles), np.zeros_like(angles)])
    arc = arc @ rotation(0.7).T + np.array([0.3, -0.1, -0.2])
    sagitta = radius * (1 - np.cos(half_angle))
    chord = 2 * radius * np.sin(half_angle)
    assert straightness(arc) == pytest.approx(sagitta / chord, rel=1e-12)


def test_half_circle_gives_one_half():
    angles = np.linspace(0.0, np.pi, 181)
    arc = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
    assert straightness(arc) == pytest.approx(0.5, rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    st.floats(min_value=0.0, max_value=2 * np.pi),
    st.floats(min_value=0.01, max_value=10.0),
    st.lists(st.floats(min_value=-1.0, max_value=1.0), min_size=3, max_size=3),
)
def test_straightness_is_invariant_to_rigid_motion_and_scale(angle, scale, shift):
    tau = np.linspace(0.0, 1.0, 41)
    path = np.column_stack([tau, 0.2 * np.sin(np.pi * tau), 0.05 * tau**2])
    moved = scale * path @ rotation(angle).T + np.array(shift)
    assert straightness(moved) == pytest.approx(straightness(path), rel=1e-9)


def test_zero_chord_raises():
    loop = np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.0], [0.0, 0.0, 0.0]])
    with pytest.raises(InputError):
        straightness(loop)


def test_joint_limit_contact():
    lower, upper = np.array([-1.0, -2.0]), np.array([1.0, 0.0])
    inside = np.array([[0.0, -1.0], [0.9, -0.1], [-0.99, -1.99]])
    assert not joint_limit_contact(inside, lower, upper)
    assert joint_limit_contact(inside, lower, upper, tol=0.02)
    assert joint_limit_contact(np.array([[0.0, -1.0], [0.0, -0.0005]]), lower, upper)
    assert joint_limit_contact(np.array([[-1.0, -1.0]]), lower, upper)
    assert joint_limit_contact(np.array([[0.0, 0.5]]), lower, upper)  # beyond the limit


@pytest.mark.parametrize(
    "call",
    [
        lambda: straightness(np.zeros((5, 2))),
        lambda: straightness(np.zeros((1, 3))),
        lambda: straightness(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])),
        lambda: peak_speed_time(np.zeros((5, 3)), np.linspace(0, 1, 4)),
        lambda: peak_speed_time(min_jerk(H1, HF, np.linspace(0, 1, 5)), np.ones(5)),
        lambda: peak_speed_time(min_jerk(H1, HF, np.linspace(0, 1, 5)), np.arange(5), 1.5),
        lambda: peak_speed_time(np.zeros((5, 3)), np.arange(5)),  # the hand does not move
        lambda: joint_limit_contact(np.zeros(3), -np.ones(3), np.ones(3)),
        lambda: joint_limit_contact(np.zeros((2, 3)), -np.ones(2), np.ones(2)),
        lambda: joint_limit_contact(np.zeros((2, 2)), np.ones(2), -np.ones(2)),
        lambda: joint_limit_contact(np.full((2, 2), np.inf), -np.ones(2), np.ones(2)),
        lambda: joint_limit_contact(np.zeros((2, 2)), -np.ones(2), np.ones(2), tol=-1.0),
        lambda: min_jerk(H1[:2], HF, np.linspace(0, 1, 5)),
        lambda: min_jerk(H1, HF, np.linspace(0, 1.1, 5)),
        lambda: min_jerk(H1, HF, np.zeros((2, 2))),
    ],
)
def test_bad_input_raises_input_error(call):
    with pytest.raises(InputError):
        call()


def test_min_jerk_profile_and_its_derivatives():
    from primopt.metrics import min_jerk_profile

    tau = np.linspace(0.0, 1.0, 201)
    s = min_jerk_profile(tau)
    np.testing.assert_allclose(s[[0, -1]], [0.0, 1.0])
    np.testing.assert_allclose(s, 10 * tau**3 - 15 * tau**4 + 6 * tau**5, atol=1e-15)
    h = 1e-6
    for d in (1, 2):
        fd = (min_jerk_profile(tau + h, d - 1) - min_jerk_profile(tau - h, d - 1)) / (2 * h)
        np.testing.assert_allclose(min_jerk_profile(tau, d), fd, atol=1e-6)
    np.testing.assert_allclose(min_jerk_profile([0.0, 1.0], 1), 0.0)  # at rest at both ends
    np.testing.assert_allclose(min_jerk_profile([0.0, 1.0], 2), 0.0, atol=1e-12)
    with pytest.raises(InputError, match="derivative"):
        min_jerk_profile(tau, 3)
