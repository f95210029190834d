"""MuscleParams: validation, the torque matrix, the gain rule and the second-order filter."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import HRP2_URDF
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from primopt.errors import InputError
from primopt.synthesis.muscle import MuscleParams
from primopt.synthesis.ocp import SynthesisConfig
from primopt.tasks.grids import REST_POSTURE

# ------------------------------------------------------------------------------ validation


def test_defaults_are_guigons_time_constants():
    m = MuscleParams()
    assert (m.te, m.ta, m.gains) == (0.030, 0.040, None)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"te": 0.0},
        {"te": -0.03},
        {"te": 5e-5},
        {"ta": 1.5},
        {"te": np.nan},
        {"ta": np.inf},
        {"ta": -np.inf},
    ],
)
def test_bad_time_constants(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(InputError, match=name) as info:
        MuscleParams(**kwargs)
    assert info.value.name == name


@pytest.mark.parametrize(
    "gains",
    [(), (1.0, 0.0), (1.0, -0.5), (1.0, np.nan), (np.inf,), [0.2, -1e-9, 0.3]],
)
def test_bad_gains(gains):
    with pytest.raises(InputError, match="gains") as info:
        MuscleParams(gains=gains)
    assert info.value.name == "gains"


@pytest.mark.parametrize(
    "kwargs", [{"te": "fast"}, {"ta": None}, {"gains": 3.0}, {"gains": "ab"}, {"gains": [[1, 2]]}]
)
def test_non_numeric_parameters_raise_input_error(kwargs):
    with pytest.raises(InputError):
        MuscleParams(**kwargs)


def test_gains_are_stored_as_float_tuple():
    m = MuscleParams(gains=np.array([1, 2.5]))
    assert m.gains == (1.0, 2.5) and all(type(g) is float for g in m.gains)


# ------------------------------------------------------------------------------ torques


def test_torque_matrix_maps_agonist_minus_antagonist():
    gains = (0.4, 0.3, 0.1)
    b = MuscleParams(gains=gains).torque_matrix()
    assert b.shape == (3, 6)
    force = np.array([1.0, 0.25, 0.0, 2.0, 3.0, 3.0])  # agonist of joint h at 2h, antagonist 2h+1
    np.testing.assert_allclose(b @ force, [0.4 * 0.75, 0.3 * -2.0, 0.0], atol=1e-15)
    for h, g in enumerate(gains):
        np.testing.assert_array_equal(b @ np.eye(6)[2 * h], g * np.eye(3)[h])
        np.testing.assert_array_equal(b @ np.eye(6)[2 * h + 1], -g * np.eye(3)[h])


def test_torque_matrix_needs_resolved_gains():
    with pytest.raises(InputError, match="gains"):
        MuscleParams().torque_matrix()


# ------------------------------------------------------------------------------ gain rule


def test_inertia_gains_follow_the_documented_rule():
    # the rule of MuscleParams.with_inertia_gains and docs/method.md: G_h = sqrt(M_hh max_k M_kk)
    mass = np.array([[4.0, 0.3, 0.1], [0.3, 1.0, 0.2], [0.1, 0.2, 0.25]])
    gains = MuscleParams().with_inertia_gains(mass).gains
    np.testing.assert_allclose(gains, [4.0, 2.0, 1.0], rtol=1e-15)


def test_inertia_gains_keep_gains_already_set():
    m = MuscleParams(te=0.02, gains=(1.0, 2.0))
    assert m.with_inertia_gains(np.diag([5.0, 6.0])) is m


def test_default_config_gains_come_from_pinocchio_at_the_rest_posture():
    config = SynthesisConfig()
    arm = config.arm()
    muscles = config.resolved_muscles(arm)
    ref = pin.buildModelFromUrdf(str(HRP2_URDF))
    diag = np.diag(pin.crba(ref, ref.createData(), REST_POSTURE))
    np.testing.assert_allclose(muscles.gains, np.sqrt(diag * diag.max()), rtol=1e-12)
    assert (muscles.te, muscles.ta) == (0.030, 0.040)
    # the numbers of models/README.md
    np.testing.assert_allclose(
        muscles.gains, [0.3562, 0.3297, 0.1414, 0.1770, 0.01318, 0.02624], rtol=1e-3
    )


# ------------------------------------------------------------------------------ filter


@given(
    u=st.floats(0, 100),
    force=st.floats(-100, 100),
    rate=st.floats(-1e3, 1e3),
    te=st.floats(1e-3, 0.5),
    ta=st.floats(1e-3, 0.5),
)
def test_force_acceleration_solves_the_filter_equation(u, force, rate, te, ta):
    acc = MuscleParams(te=te, ta=ta).force_acceleration(u, force, rate)
    assert te * ta * acc + (te + ta) * rate + force == pytest.approx(u, rel=1e-9, abs=1e-9)


def test_force_acceleration_works_on_arrays_and_casadi():
    m = MuscleParams()
    u, f, fd = np.array([1.0, 2.0]), np.array([0.5, 0.0]), np.array([0.0, -1.0])
    expected = (u - f - 0.07 * fd) / 0.0012
    np.testing.assert_allclose(m.force_acceleration(u, f, fd), expected, rtol=1e-14)
    us, fs, fds = ca.SX.sym("u", 2), ca.SX.sym("f", 2), ca.SX.sym("fd", 2)
    fun = ca.Function("acc", [us, fs, fds], [m.force_acceleration(us, fs, fds)])
    np.testing.assert_allclose(np.array(fun(u, f, fd)).ravel(), expected, rtol=1e-14)


def _step_response(m: MuscleParams, amplitude: float, t: np.ndarray) -> np.ndarray:
    """Force T(t) from rest for a step command u = amplitude, by scipy's integrator."""
    sol = solve_ivp(
        lambda _, x: [x[1], m.force_acceleration(amplitude, x[0], x[1])],
        (0.0, t[-1]),
        [0.0, 0.0],
        t_eval=t,
        rtol=1e-12,
        atol=1e-13,
        method="DOP853",
    )
    assert sol.success
    return sol.y[0]


@pytest.mark.parametrize(("te", "ta"), [(0.030, 0.040), (0.040, 0.030), (0.005, 0.2)])
def test_step_response_is_the_closed_form(te, ta):
    m = MuscleParams(te=te, ta=ta)
    t = np.linspace(0.0, 0.5, 501)
    analytic = 1.0 - (te * np.exp(-t / te) - ta * np.exp(-t / ta)) / (te - ta)
    for amplitude in (1.0, 3.5):
        np.testing.assert_allclose(
            _step_response(m, amplitude, t), amplitude * analytic, rtol=0, atol=1e-8 * amplitude
        )


def test_step_response_with_equal_time_constants_is_critically_damped():
    tau = 0.035
    t = np.linspace(0.0, 0.5, 501)
    analytic = 1.0 - (1.0 + t / tau) * np.exp(-t / tau)
    np.testing.assert_allclose(
        _step_response(MuscleParams(te=tau, ta=tau), 1.0, t), analytic, atol=1e-8
    )


def test_default_filter_timing():
    """With 30 and 40 ms the force reaches half the command at 58 ms and 99% by 0.3 s."""
    t = np.linspace(0.0, 0.4, 4001)
    response = _step_response(MuscleParams(), 1.0, t)
    assert 0.0580 <= t[np.argmax(response >= 0.5)] <= 0.0590  # closed form: 58.48 ms
    assert response[t >= 0.3].min() > 0.99
    assert np.all(np.diff(response) >= -1e-12)  # no overshoot: overdamped
