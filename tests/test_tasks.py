from collections import Counter
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from primopt.errors import InputError
from primopt.ik import reachable
from primopt.movement import Task
from primopt.plan import PLAN_ARRAYS, Plan
from primopt.tasks.grids import GRID_NAMES, REST_POSTURE, Grid, grid
from primopt.tasks.sequence import make_plan

URDF = Path(__file__).resolve().parents[1] / "models" / "hrp2_right_arm.urdf"
MARGIN = 0.1


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return pin.buildModelFromUrdf(str(URDF))


def amplitudes(points: np.ndarray) -> np.ndarray:
    distances = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    return distances[np.triu_indices(len(points), 1)]


def test_paper_grid_is_two_vertical_4x4_grids_in_front_of_the_shoulder():
    points = grid("paper").points
    assert points.shape == (32, 3)
    planes = np.unique(points[:, 0])
    np.testing.assert_allclose(planes, [0.30, 0.40])
    for x in planes:
        in_plane = points[points[:, 0] == x]
        assert len(in_plane) == 16
        assert len(np.unique(in_plane[:, 1])) == 4 and len(np.unique(in_plane[:, 2])) == 4
    np.testing.assert_allclose(points[1:16, 0], points[0, 0])  # near plane first
    assert points[0, 2] > points[4, 2] and points[0, 1] < points[1, 1]  # top row, right first
    assert np.all(np.linalg.norm(points, axis=1) <= 0.56 + 1e-12)


def test_amplitude_ranges():
    paper = amplitudes(grid("paper").points)
    assert paper.min() == pytest.approx(0.10)
    assert 0.50 <= paper.max() <= 0.56
    small = amplitudes(grid("small").points)
    assert 0.1 <= small.min() and small.max() <= 0.3


@pytest.mark.parametrize("name", GRID_NAMES)
def test_every_point_reachable_with_margin(model, name):
    frame_id = model.getFrameId("palm")
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    rng = np.random.default_rng(0)
    seeds = np.vstack([REST_POSTURE, rng.uniform(lower + MARGIN, upper - MARGIN, (3, model.nq))])
    data = model.createData()
    for point in grid(name).points:
        result = reachable(model, frame_id, point, seeds, MARGIN)
        assert result.converged, point
        assert np.all(result.q >= lower + MARGIN) and np.all(result.q <= upper - MARGIN)
        pin.framesForwardKinematics(model, data, result.q)
        assert np.linalg.norm(data.oMf[frame_id].translation - point) <= 1e-6


def test_rest_posture_is_inside_the_limits_below_the_paper_grid(model):
    assert REST_POSTURE.shape == (model.nq,)
    assert np.all(REST_POSTURE >= model.lowerPositionLimit + MARGIN)
    assert np.all(REST_POSTURE <= model.upperPositionLimit - MARGIN)
    data = model.createData()
    pin.framesForwardKinematics(model, data, REST_POSTURE)
    hand = data.oMf[model.getFrameId("palm")].translation
    points = grid("paper").points
    assert hand[2] <= points[:, 2].min() - 0.09
    assert points[:, 0].min() <= hand[0] <= points[:, 0].max()
    assert np.linalg.norm(points - hand, axis=1).min() >= 0.1
    with pytest.raises(ValueError):
        REST_POSTURE[0] = 0.0


def test_unknown_grid_names_the_valid_ones():
    with pytest.raises(InputError, match="paper, small"):
        grid("huge")


@pytest.mark.parametrize(
    "points",
    [np.zeros((3, 2)), np.zeros((1, 3)), np.array([[0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])],
)
def test_bad_grid_points_raise(points):
    with pytest.raises(InputError):
        Grid(name="bad", points=points)


def check_chain(plan: Plan) -> None:
    n_points = len(plan.grid_points)
    assert len(plan.target_index) == 1 + n_points * (n_points - 1)
    assert (plan.start_index[0], plan.target_index[0], plan.depends_on[0]) == (-1, 0, -1)
    np.testing.assert_array_equal(plan.depends_on[1:], np.arange(len(plan.target_index) - 1))
    np.testing.assert_array_equal(plan.start_index[1:], plan.target_index[:-1])
    pairs = Counter(zip(plan.start_index[1:], plan.target_index[1:], strict=True))
    expected = {(i, j) for i in range(n_points) for j in range(n_points) if i != j}
    assert set(pairs) == expected and set(pairs.values()) == {1}


def test_chain_visits_every_ordered_pair_once_on_the_paper_grid():
    plan = make_plan(grid("paper"), "chain", REST_POSTURE)
    assert len(plan.target_index) == 993
    check_chain(plan)


@settings(max_examples=25, deadline=None)
@given(
    st.integers(min_value=2, max_value=7).flatmap(
        lambda n: st.lists(
            st.tuples(*[st.integers(min_value=-20, max_value=20)] * 3),
            min_size=n,
            max_size=n,
            unique=True,
        )
    )
)
def test_chain_is_eulerian_on_any_grid(cells):
    check_chain(make_plan(Grid("random", 0.05 * np.array(cells)), "chain", REST_POSTURE))


def test_chain_alternates_long_and_short_movements():
    plan = make_plan(grid("paper"), "chain", REST_POSTURE)
    points = plan.grid_points
    moves = points[plan.target_index[1:]] - points[plan.start_index[1:]]
    lengths = np.linalg.norm(moves, axis=1)
    assert np.corrcoef(lengths[:-1], lengths[1:])[0, 1] < -0.3


def test_pairs_plan():
    paper = grid("paper")
    plan = make_plan(paper, "pairs", REST_POSTURE, duration=0.8)
    n_points = len(paper.points)
    assert len(plan.target_index) == 1024
    np.testing.assert_array_equal(plan.start_index[:n_points], -1)
    np.testing.assert_array_equal(plan.depends_on[:n_points], -1)
    np.testing.assert_array_equal(plan.target_index[:n_points], np.arange(n_points))
    later = plan.depends_on[n_points:]
    assert np.all((0 <= later) & (later < n_points))
    assert np.all(plan.depends_on[later] == -1)  # they depend on movements from rest only
    np.testing.assert_array_equal(plan.target_index[later], plan.start_index[n_points:])
    pairs = set(zip(plan.start_index[n_points:], plan.target_index[n_points:], strict=True))
    assert len(pairs) == n_points * (n_points - 1)
    assert np.all(plan.start_index[n_points:] != plan.target_index[n_points:])


@pytest.mark.parametrize("sequence", ["chain", "pairs"])
def test_plans_are_deterministic(sequence):
    first = make_plan(grid("paper"), sequence, REST_POSTURE)
    second = make_plan(grid("paper"), sequence, REST_POSTURE)
    for name in ("start_index", "target_index", "depends_on"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))


def test_small_grid_plan_sizes():
    assert len(make_plan(grid("small"), "chain", REST_POSTURE).target_index) == 13
    assert len(make_plan(grid("small"), "pairs", REST_POSTURE).target_index) == 16


def test_unknown_sequence_raises():
    with pytest.raises(InputError, match="chain, pairs"):
        make_plan(grid("small"), "random", REST_POSTURE)


def test_task_of_a_movement():
    plan = make_plan(grid("small"), "chain", REST_POSTURE, duration=0.7)
    q0 = np.linspace(-0.5, 0.0, 6)
    task = plan.task(3, q0)
    assert isinstance(task, Task)
    np.testing.assert_array_equal(task.q0, q0)
    np.testing.assert_array_equal(task.target, plan.grid_points[plan.target_index[3]])
    assert task.start_index == plan.start_index[3] and task.target_index == plan.target_index[3]
    assert task.duration == 0.7
    first = plan.task(0, plan.rest_posture)
    assert first.start_index == -1 and first.target_index == 0


@pytest.mark.parametrize(("i", "q0"), [(13, REST_POSTURE), (-1, REST_POSTURE), (0, np.zeros(5))])
def test_task_bad_input_raises(i, q0):
    plan = make_plan(grid("small"), "chain", REST_POSTURE)
    with pytest.raises(InputError):
        plan.task(i, q0)


def test_plan_arrays_are_read_only():
    plan = make_plan(grid("small"), "pairs", REST_POSTURE)
    with pytest.raises(ValueError):
        plan.depends_on[0] = 3
    with pytest.raises(ValueError):
        plan.grid_points[0, 0] = 1.0


@pytest.mark.parametrize(
    "change",
    [
        {"start_index": [-1, 1, 0]},  # does not start where movement 0 ended
        {"depends_on": [-1, 2, 1]},  # depends on a later movement
        {"target_index": [0, 1, 4]},  # no such grid point
        {"target_index": [0.0, 1.0, 0.0]},  # not integers
        {"depends_on": [-1, 0]},  # lengths differ
        {"sequence": "tree"},
        {"duration": 0.0},
        {"rest_posture": [0.0, np.nan]},
    ],
)
def test_inconsistent_plan_raises(change):
    fields = {
        "sequence": "chain",
        "grid_points": grid("small").points,
        "rest_posture": REST_POSTURE,
        "duration": 1.0,
        "start_index": [-1, 0, 1],
        "target_index": [0, 1, 0],
        "depends_on": [-1, 0, 1],
    }
    Plan(**fields).check_order()
    with pytest.raises(InputError):
        Plan(**(fields | change)).check_order()


@pytest.mark.parametrize("duration", [0.0, 0.01, 61.0, np.nan])
def test_make_plan_refuses_durations_outside_the_range(duration):
    with pytest.raises(InputError, match="duration"):
        make_plan(grid("small"), "pairs", REST_POSTURE, duration=duration)


def test_one_plan_type_is_what_a_database_stores(tmp_path):
    from primopt import database

    assert database.Plan is Plan
    plan = make_plan(grid("small"), "chain", REST_POSTURE, duration=0.7)
    np.testing.assert_array_equal(plan.duration, np.full(13, 0.7))
    attrs = {"source": "synthesized", "model_name": "hrp2", "model_sha256": "ab" * 32}
    path = tmp_path / "db.h5"
    with database.DatabaseWriter.create(
        path, plan=plan, attrs=attrs, params={}, samples=5, n_joints=6
    ):
        pass
    stored = database.read_database(path, allow_partial=True).plan
    assert stored.sequence == "chain"
    for name in PLAN_ARRAYS:
        np.testing.assert_array_equal(getattr(stored, name), getattr(plan, name))
        assert getattr(stored, name).dtype == getattr(plan, name).dtype
