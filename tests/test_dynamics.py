"""The CasADi kinematics and dynamics of ArmModel against pinocchio's numeric algorithms.

The reference is a pinocchio model built here, straight from the URDF (gravity set by the test),
not ArmModel's own model, on 100 random states per model: q uniform in the joint limits, random
q' and q''. Two models: the bundled HRP-2 arm (aligned axes, no joint rotations, centres of mass
on the segment axes) and the skewed 3-link arm of conftest.py, which exercises the conventions
HRP-2 cannot (unaligned axes, rotated joint and inertial frames, products of inertia).
"""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import HRP2_URDF

from primopt.arm import ArmModel
from primopt.errors import ModelError

N_STATES = 100
#: Agreement asked for, relative to max(1, size of the reference value). Measured: <= 4e-15.
TOL = 1e-9


def close(actual: np.ndarray, expected: np.ndarray) -> None:
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape
    scale = max(1.0, float(np.abs(expected).max()))
    assert np.abs(actual - expected).max() <= TOL * scale


@pytest.fixture(
    scope="module",
    params=[("hrp2", False), ("hrp2", True), ("skew", False), ("skew", True)],
    ids=lambda p: f"{p[0]}-{'gravity' if p[1] else 'no_gravity'}",
)
def case(request, skew_urdf):
    name, gravity = request.param
    path, tip = (HRP2_URDF, "palm") if name == "hrp2" else (skew_urdf, "tool")
    arm = ArmModel(path, tip, gravity=gravity)
    ref = pin.buildModelFromUrdf(str(path))
    if gravity:
        np.testing.assert_array_equal(ref.gravity.linear, [0.0, 0.0, -9.81])
    else:
        ref.gravity = pin.Motion.Zero()
    rng = np.random.default_rng(12345)
    lower, upper = ref.lowerPositionLimit, ref.upperPositionLimit
    q = rng.uniform(lower, upper, size=(N_STATES, ref.nq))
    qd = rng.normal(0.0, 2.0, size=(N_STATES, ref.nv))
    qdd = rng.normal(0.0, 10.0, size=(N_STATES, ref.nv))
    return arm, ref, ref.createData(), ref.getFrameId(tip), q, qd, qdd


def evaluate(fun: ca.Function, *args: np.ndarray) -> np.ndarray:
    """Evaluate a vector-valued ``fun`` on N states at once: args (N, n) -> output (N, m)."""
    return np.array(fun.map(N_STATES)(*[a.T for a in args])).T


def test_reference_model_is_the_arm(case):
    arm, ref, *_ = case
    assert arm.n == ref.nq
    assert arm.joint_names == list(ref.names)[1:]


def test_fk_matches_frame_placement(case):
    arm, ref, data, tip, q, _, _ = case
    expected = []
    for qk in q:
        pin.framesForwardKinematics(ref, data, qk)
        expected.append(data.oMf[tip].translation.copy())
    close(evaluate(arm.fk, q), np.array(expected))


def test_jacobian_matches_local_world_aligned_frame_jacobian(case):
    arm, ref, data, tip, q, _, _ = case
    for qk in q:
        pin.computeJointJacobians(ref, data, qk)  # also runs the forward kinematics
        pin.updateFramePlacements(ref, data)
        close(arm.jacobian(qk), pin.getFrameJacobian(ref, data, tip, pin.LOCAL_WORLD_ALIGNED)[:3])


def test_inverse_dynamics_matches_rnea(case):
    """pin.rnea plus the URDF's viscous damping D qd (pinocchio's RNEA leaves damping out)."""
    arm, ref, data, _, q, qd, qdd = case
    expected = np.array([pin.rnea(ref, data, *s) for s in zip(q, qd, qdd, strict=True)])
    close(evaluate(arm.inverse_dynamics, q, qd, qdd), expected + arm.damping * qd)  # test_arm


def test_damping_is_read_from_the_urdf(case):
    arm, ref, *_ = case
    np.testing.assert_array_equal(arm.urdf_damping, ref.damping)  # zeros: a default, test_arm


def test_mass_matrix_matches_crba(case):
    arm, ref, data, _, q, _, _ = case
    for qk in q:
        upper = pin.crba(ref, data, qk)  # pinocchio fills the upper triangle only
        expected = np.triu(upper) + np.triu(upper, 1).T
        mass = np.array(arm.mass_matrix(qk))
        close(mass, expected)
        close(mass, mass.T)  # symmetric to round-off (the Jacobian of the RNEA in q'')
        assert np.linalg.eigvalsh(mass).min() > 0.0


def test_nonlinear_effects_matches_pin(case):
    arm, ref, data, _, q, qd, _ = case
    expected = np.array([pin.nonLinearEffects(ref, data, a, b) for a, b in zip(q, qd, strict=True)])
    close(evaluate(arm.nonlinear_effects, q, qd), expected)


def test_gravity_flag(case):
    arm, ref, data, _, q, _, _ = case
    zero = np.zeros(arm.n)
    static = np.array([np.array(arm.nonlinear_effects(qk, zero)).ravel() for qk in q])
    expected = np.array([pin.computeGeneralizedGravity(ref, data, qk) for qk in q])
    close(static, expected)
    if arm.gravity:
        assert np.abs(static).max() > 1.0  # N*m: a ~1-5 kg arm under 9.81 m/s^2
    else:
        np.testing.assert_array_equal(static, 0.0)


def test_power_balance_of_the_symbolic_dynamics(case):
    """d/dt of the kinetic energy equals the power q'.(tau - g - D q'), independent of pinocchio.

    Along q(t) = q0 + v t + a t^2 / 2, by central differences of E(t) = q'^T M(q) q' / 2 with the
    symbolic mass matrix (step 1e-5 s: truncation ~1e-10, round-off ~1e-11).
    """
    arm, _, _, _, q, qd, qdd = case
    zero = np.zeros(arm.n)
    dt = 1e-5

    def energy(t, q0, v, a):
        qt, vt = q0 + v * t + 0.5 * a * t**2, v + a * t
        return 0.5 * vt @ np.array(arm.mass_matrix(qt)) @ vt

    for q0, v, a in list(zip(q, qd, qdd, strict=True))[:20]:
        tau = np.array(arm.inverse_dynamics(q0, v, a)).ravel()
        grav = np.array(arm.nonlinear_effects(q0, zero)).ravel()
        rate = (energy(dt, q0, v, a) - energy(-dt, q0, v, a)) / (2 * dt)
        assert rate == pytest.approx(v @ (tau - grav - arm.damping * v), rel=1e-6, abs=1e-7)


def test_prismatic_joint_is_refused(tmp_path):
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(
        '<?xml version="1.0"?><robot name="s"><link name="a"/><link name="b"><inertial>'
        '<mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'
        '</inertial></link><joint name="slide" type="prismatic"><parent link="a"/>'
        '<child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    # refused at load time or, at the latest, when the symbolic functions are first built
    with pytest.raises(ModelError, match="slide"):
        ArmModel(urdf, "b").fk  # noqa: B018
