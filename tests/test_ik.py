from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from primopt.errors import InputError, ModelError
from primopt.ik import IKResult, reachable, solve_ik

URDF = Path(__file__).resolve().parents[1] / "models" / "hrp2_right_arm.urdf"
TARGET = np.array([0.3, -0.1, -0.2])
Q_INIT = np.zeros(6)


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return pin.buildModelFromUrdf(str(URDF))


@pytest.fixture(scope="module")
def palm(model: pin.Model) -> int:
    return model.getFrameId("palm")


def fk(model: pin.Model, frame_id: int, q: np.ndarray) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[frame_id].translation.copy()


def limits(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    return model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()


def test_hits_random_reachable_targets_from_nearby_postures(model, palm):
    rng = np.random.default_rng(0)
    lower, upper = limits(model)
    for _ in range(40):
        q_true = rng.uniform(lower, upper)
        target = fk(model, palm, q_true)
        q_init = np.clip(q_true + rng.normal(0.0, 0.3, model.nq), lower, upper)
        result = solve_ik(model, palm, target, q_init)
        assert result.converged
        assert result.error_m <= 1e-6
        assert np.linalg.norm(fk(model, palm, result.q) - target) <= 1e-6
        assert np.all(result.q >= lower) and np.all(result.q <= upper)


@pytest.mark.slow
def test_reachable_hits_random_targets_from_far_seeds(model, palm):
    rng = np.random.default_rng(1)
    lower, upper = limits(model)
    seeds = rng.uniform(lower, upper, size=(8, model.nq))
    for _ in range(40):
        target = fk(model, palm, rng.uniform(lower, upper))
        result = reachable(model, palm, target, seeds)
        assert result.converged
        assert np.linalg.norm(fk(model, palm, result.q) - target) <= 1e-6


def test_result_respects_limits_with_margin(model, palm):
    rng = np.random.default_rng(2)
    margin = 0.1
    lower, upper = limits(model)
    seeds = rng.uniform(lower + margin, upper - margin, size=(8, model.nq))
    for _ in range(20):
        target = fk(model, palm, rng.uniform(lower + margin, upper - margin))
        result = reachable(model, palm, target, seeds, margin)
        assert result.converged
        assert np.linalg.norm(fk(model, palm, result.q) - target) <= 1e-6
        assert np.all(result.q >= lower + margin) and np.all(result.q <= upper - margin)


def test_q_init_outside_the_margin_is_clamped(model, palm):
    lower, upper = limits(model)
    result = solve_ik(model, palm, TARGET, upper, margin=0.2)
    assert result.converged
    assert np.all(result.q >= lower + 0.2) and np.all(result.q <= upper - 0.2)


def test_unreachable_target_reports_its_error(model, palm):
    lower, upper = limits(model)
    target = np.array([2.0, 0.0, 0.0])
    result = solve_ik(model, palm, target, np.zeros(model.nq), margin=0.1)
    assert not result.converged
    assert result.iterations == 200
    assert result.error_m == pytest.approx(np.linalg.norm(fk(model, palm, result.q) - target))
    assert 2.0 - 0.6 <= result.error_m < 1.45  # the arm points at the target, 0.6 m long
    assert np.all(result.q >= lower + 0.1) and np.all(result.q <= upper - 0.1)
    seeds = np.array([np.zeros(model.nq), (lower + upper) / 2])
    best = reachable(model, palm, target, seeds)
    assert not best.converged and best.error_m >= 1.4 - 1e-9


def test_already_on_target_takes_no_step(model, palm):
    q_init = np.array([-0.5, -0.2, 0.3, -1.0, 0.2, 0.1])
    result = solve_ik(model, palm, fk(model, palm, q_init), q_init)
    assert result.converged and result.iterations == 0
    np.testing.assert_array_equal(result.q, q_init)


def test_redundancy_is_resolved_toward_q_init(model, palm):
    q_init = np.array([-0.5, -0.2, 0.3, -1.0, 0.2, 0.1])
    target = fk(model, palm, q_init) + np.array([0.01, -0.01, 0.01])
    result = solve_ik(model, palm, target, q_init)
    assert result.converged
    assert np.linalg.norm(result.q - q_init) < 0.1


def test_deterministic(model, palm):
    q_init = np.array([-0.5, -0.2, 0.3, -1.0, 0.2, 0.1])
    target = np.array([0.35, -0.2, -0.1])
    first = solve_ik(model, palm, target, q_init, margin=0.05)
    second = solve_ik(model, palm, target, q_init, margin=0.05)
    np.testing.assert_array_equal(first.q, second.q)
    assert first.iterations == second.iterations and first.error_m == second.error_m


def test_result_is_read_only(model, palm):
    result = solve_ik(model, palm, TARGET, Q_INIT)
    with pytest.raises(ValueError):
        result.q[0] = 1.0


def test_a_box_keeps_the_posture_inside_it_and_reaches_targets_inside_it(model, palm):
    rng = np.random.default_rng(4)
    lower, upper = limits(model)
    for _ in range(20):
        q_true = rng.uniform(lower + 0.3, upper - 0.3)
        box = (q_true - rng.uniform(0.02, 0.3, model.nq), q_true + rng.uniform(0.02, 0.3, model.nq))
        target = fk(model, palm, q_true)
        result = reachable(model, palm, target, rng.uniform(*box, (4, model.nq)), bounds=box)
        assert result.converged
        assert np.linalg.norm(fk(model, palm, result.q) - target) <= 1e-6  # pinocchio's FK
        assert np.all(result.q >= box[0]) and np.all(result.q <= box[1])
    # a target reached only beyond the box: not converged, the posture still inside it
    q_mid = 0.5 * (lower + upper)
    box = (q_mid - 0.01, q_mid + 0.01)
    far = fk(model, palm, q_mid + 0.5)
    inside = solve_ik(model, palm, far, q_mid, bounds=box)
    assert not inside.converged and inside.error_m > 0.01
    assert np.all(inside.q >= box[0]) and np.all(inside.q <= box[1])
    assert solve_ik(model, palm, far, q_mid + 0.4).converged  # the joint limits alone


@pytest.mark.parametrize(
    "box",
    [
        (np.zeros(5), np.ones(5)),  # another arm's
        (np.ones(6), np.zeros(6)),  # lower above upper
        (np.full(6, np.nan), np.ones(6)),
        (np.full(6, 10.0), np.full(6, 11.0)),  # beyond the joint limits
    ],
    ids=["size", "order", "nan", "outside"],
)
def test_bad_boxes_raise_input_error(model, palm, box):
    with pytest.raises(InputError, match="bounds"):
        solve_ik(model, palm, TARGET, Q_INIT, bounds=box)


@pytest.mark.parametrize(
    ("target", "q_init", "options"),
    [
        (np.zeros(2), Q_INIT, {}),
        (np.array([0.3, np.nan, 0.0]), Q_INIT, {}),
        (TARGET, np.zeros(5), {}),
        (TARGET, np.array([0.0, 0.0, np.inf, 0.0, 0.0, 0.0]), {}),
        (TARGET, Q_INIT, {"margin": -0.1}),
        (TARGET, Q_INIT, {"margin": np.nan}),
        (TARGET, Q_INIT, {"margin": 1.0}),
        (TARGET, Q_INIT, {"tol": 0.0}),
        (TARGET, Q_INIT, {"max_iter": 0}),
        (TARGET, Q_INIT, {"max_iter": 1.5}),
    ],
)
def test_bad_input_raises_input_error(model, palm, target, q_init, options):
    with pytest.raises(InputError):
        solve_ik(model, palm, target, q_init, **options)


def test_frame_name_instead_of_index_raises_input_error(model):
    with pytest.raises(InputError):
        solve_ik(model, "palm", TARGET, Q_INIT)


@pytest.mark.parametrize(
    "seeds",
    [np.zeros(6), np.zeros((0, 6)), np.zeros((2, 5)), np.full((2, 6), np.nan)],
)
def test_bad_seeds_raise_input_error(model, palm, seeds):
    with pytest.raises(InputError):
        reachable(model, palm, TARGET, seeds)


def test_missing_frame_raises_model_error(model):
    with pytest.raises(ModelError):
        solve_ik(model, len(model.frames), np.zeros(3), np.zeros(model.nq))


def test_joint_with_two_coordinates_raises_model_error():
    model = pin.Model()
    model.addJoint(0, pin.JointModelRUBX(), pin.SE3.Identity(), "continuous")
    with pytest.raises(ModelError):
        solve_ik(model, 0, np.zeros(3), np.array([1.0, 0.0]))


def test_ik_result_validation():
    with pytest.raises(InputError):
        IKResult(q=np.zeros(3), error_m=-1.0, converged=False, iterations=0)
    with pytest.raises(InputError):
        IKResult(q=np.array([np.nan]), error_m=0.0, converged=True, iterations=0)
    with pytest.raises(InputError):
        IKResult(q=np.zeros(3), error_m=0.0, converged=True, iterations=-1)
