"""Tests of primopt.database: round trips, refusals, journal and SIGKILL crash safety."""

from __future__ import annotations

import inspect
import random
import signal
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime, timedelta
from importlib.metadata import version
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from primopt.database import DatabaseWriter, Plan, read_database
from primopt.errors import DatabaseError, InputError
from primopt.movement import Movement, Task

ATTRS = {"source": "synthesized", "model_name": "hrp2_right_arm", "model_sha256": "ab" * 32}
PARAMS = {"ocp": {"tau_s": 0.04, "weights": [1.0, 2.5]}, "solver": "ipopt", "samples": 11}
SAMPLES = 11
FAILED = "Maximum_Iterations_Exceeded"


def make_plan(movements: int = 6, n: int = 3, points: int = 4, seed: int = 0) -> Plan:
    """A chain plan: movement i goes from grid point i % P to (i + 1) % P after movement i-1."""
    rng = np.random.default_rng(seed)
    i = np.arange(movements)
    return Plan(
        sequence="chain",
        start_index=i % points,
        target_index=(i + 1) % points,
        depends_on=i - 1,
        duration=np.full(movements, 0.8) + 0.1 * (i % 3),
        grid_points=rng.uniform(-0.5, 0.5, (points, 3)),
        rest_posture=rng.uniform(-1.0, 1.0, n),
    )


def fake_movement(
    plan: Plan,
    i: int,
    samples: int = SAMPLES,
    *,
    seed: int | None = None,
    status: str | None = None,
    q0: np.ndarray | None = None,
) -> Movement:
    """Random arrays of the right shapes for movement ``i`` of ``plan`` (deterministic in seed)."""
    rng = np.random.default_rng(1000 + i if seed is None else seed)
    n = plan.rest_posture.size
    target_index = int(plan.target_index[i])
    task = Task(
        q0=plan.rest_posture if q0 is None else q0,
        target=plan.grid_points[target_index] if target_index >= 0 else rng.normal(size=3),
        duration=float(plan.duration[i]),
        start_index=int(plan.start_index[i]),
        target_index=target_index,
    )
    return Movement(
        task=task,
        t=np.linspace(0.0, task.duration, samples),
        q=rng.normal(size=(samples, n)),
        qd=rng.normal(size=(samples, n)),
        u=rng.uniform(0.0, 5.0, (samples, 2 * n)),
        force=rng.uniform(0.0, 5.0, (samples, 2 * n)),
        hand=rng.normal(size=(samples, 3)),
        status=status or (FAILED if i % 4 == 3 else "Solve_Succeeded"),
        iterations=int(rng.integers(1, 3000)),
        cost=float(rng.uniform(0.0, 100.0)),
        solve_s=float(rng.uniform(0.0, 10.0)),
        final_error_m=float(rng.uniform(0.0, 1e-3)),
    )


def assert_same_movement(a: Movement, b: Movement) -> None:
    for name in ("t", "q", "qd", "u", "force", "hand"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert getattr(a, name).shape == getattr(b, name).shape, name
    np.testing.assert_array_equal(a.task.q0, b.task.q0)
    np.testing.assert_array_equal(a.task.target, b.task.target)
    task = ("duration", "start_index", "target_index")
    assert [getattr(a.task, k) for k in task] == [getattr(b.task, k) for k in task]
    record = ("status", "iterations", "cost", "solve_s", "final_error_m", "converged")
    assert [getattr(a, k) for k in record] == [getattr(b, k) for k in record]


def create(path: Path, plan: Plan, **kwargs) -> DatabaseWriter:
    n = plan.rest_posture.size
    return DatabaseWriter.create(
        path, plan=plan, attrs=ATTRS, params=PARAMS, samples=SAMPLES, n_joints=n, **kwargs
    )


def assert_same_plan(a: Plan, b: Plan) -> None:
    assert a.sequence == b.sequence
    for name in ("start_index", "target_index", "depends_on", "duration"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in ("grid_points", "rest_posture"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_create_commits_file_with_plan_and_no_movement(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    with create(path, plan):
        db = read_database(path)
        assert db.movements == 0
        assert db.q.shape == (0, 3, SAMPLES) and db.u.shape == (0, 6, SAMPLES)
        assert_same_plan(db.plan, plan)
        assert db.params == PARAMS
        assert db.attrs["schema"] == "primopt-database" and db.attrs["schema_version"] == 2
        assert {k: db.attrs[k] for k in ATTRS} == ATTRS
        assert (db.attrs["samples"], db.attrs["n_joints"]) == (SAMPLES, 3)
        assert db.attrs["primopt_version"] == version("primopt")  # the installed release
        created = datetime.strptime(db.attrs["created_utc"], "%Y-%m-%dT%H:%M:%SZ")
        age = datetime.now(UTC).replace(tzinfo=None) - created
        assert timedelta(0) <= age < timedelta(minutes=5)  # UTC, when the file was created
    with h5py.File(path, "r") as f:
        assert dict(f["params"].attrs) == {"solver": "ipopt", "samples": 11}
        assert f["plan"].attrs["sequence"] == "chain"
        assert f["plan/grid_points"].shape == (4, 3)
        assert f["movements/q"].shape == (0, 3, SAMPLES)
        assert h5py.check_string_dtype(f["movements/status"].dtype).encoding == "utf-8"


@st.composite
def scenarios(draw: st.DrawFn) -> tuple[Plan, int, list[int], list[str], int, bool]:
    movements = draw(st.integers(1, 7))
    n = draw(st.integers(1, 7))
    points = draw(st.integers(0, 4))
    pick = st.integers(-1, points - 1)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    plan = Plan(
        sequence=draw(st.sampled_from(["chain", "pairs", "recorded"])),
        start_index=[draw(pick) for _ in range(movements)],
        target_index=[draw(pick) for _ in range(movements)],
        depends_on=[draw(st.integers(-1, i - 1)) for i in range(movements)],
        duration=[draw(st.floats(0.05, 60.0)) for _ in range(movements)],
        grid_points=rng.normal(size=(points, 3)),
        rest_posture=rng.normal(size=n),
    )
    order = draw(st.permutations(range(movements)))
    order = order[: draw(st.integers(0, movements))]
    statuses = st.sampled_from(["Solve_Succeeded", "Solved_To_Acceptable_Level", FAILED, "é✓"])
    return (
        plan,
        draw(st.integers(2, 12)),
        order,
        [draw(statuses) for _ in order],
        draw(st.integers(1, 4)),
        draw(st.booleans()),
    )


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(scenario=scenarios())
def test_round_trip_identity(scenario: tuple[Plan, int, list[int], list[str], int, bool]) -> None:
    plan, samples, order, statuses, every, close = scenario
    n = plan.rest_posture.size
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "db.h5"
        writer = DatabaseWriter.create(
            path,
            plan=plan,
            attrs=ATTRS,
            params=PARAMS,
            samples=samples,
            n_joints=n,
            checkpoint_every=every,
            checkpoint_s=1e9,
        )
        written = {
            i: fake_movement(plan, i, samples, status=s)
            for i, s in zip(order, statuses, strict=True)
        }
        for i, movement in written.items():
            writer.write(i, movement)
        assert writer.done() == set(written)
        if close:
            writer.close()
        db = read_database(path)
        writer.close()
    assert db.movements == len(written)
    np.testing.assert_array_equal(db.index, sorted(written))
    assert db.q.shape == (len(written), n, samples)
    assert db.force.shape == (len(written), 2 * n, samples)
    assert db.hand.shape == (len(written), 3, samples) and db.t.shape == (len(written), samples)
    assert_same_plan(db.plan, plan)
    for k, i in enumerate(db.index):
        assert_same_movement(db.movement(k), written[int(i)])
        assert db.converged[k] == written[int(i)].converged


def test_failed_movements_are_kept_and_marked(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    failed = fake_movement(plan, 1, status="Infeasible_Problem_Detected")
    failed.q[3] = np.nan
    with create(path, plan) as writer:
        writer.write(0, fake_movement(plan, 0))
        writer.write(1, failed)
    db = read_database(path)
    np.testing.assert_array_equal(db.converged, [True, False])
    assert list(db.status) == ["Solve_Succeeded", "Infeasible_Problem_Detected"]
    assert_same_movement(db.movement(1), failed)
    assert np.isnan(db.q[1, :, 3]).all()


def test_duplicates_are_refused(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    with create(path, plan, checkpoint_every=2) as writer:
        writer.write(0, fake_movement(plan, 0))
        with pytest.raises(DatabaseError, match="movement 0 is already stored"):
            writer.write(0, fake_movement(plan, 0))  # in the journal
        writer.write(1, fake_movement(plan, 1))  # checkpoint
        with pytest.raises(DatabaseError, match="movement 1 is already stored"):
            writer.write(1, fake_movement(plan, 1))  # in the main file
    with DatabaseWriter.resume(path, attrs=ATTRS, params=PARAMS, plan=plan) as writer:
        assert writer.done() == {0, 1}
        with pytest.raises(DatabaseError, match="already stored"):
            writer.write(1, fake_movement(plan, 1))
    assert read_database(path).movements == 2


def test_bad_write_arguments_are_input_errors(tmp_path: Path) -> None:
    plan = make_plan()
    with create(tmp_path / "db.h5", plan) as writer:
        with pytest.raises(InputError, match="plan index"):
            writer.write(len(plan), fake_movement(make_plan(7), 6))
        with pytest.raises(InputError, match="movement.q"):
            writer.write(0, fake_movement(plan, 0, SAMPLES + 1))
        with pytest.raises(InputError, match="task.start_index"):
            writer.write(0, fake_movement(plan, 1))
        assert writer.done() == set()
        with pytest.raises(DatabaseError, match="not stored"):
            writer.final_posture(0)


def test_create_refuses_existing_file(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    create(path, plan).close()
    with pytest.raises(DatabaseError, match="resume") as info:
        create(path, plan)
    assert str(path) in str(info.value) and "another name" in str(info.value)


def test_create_refuses_leftover_journal_with_movements(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    writer = create(path, plan, checkpoint_every=100)
    writer.write(0, fake_movement(plan, 0))
    path.unlink()  # the file is gone, its journal is not
    with pytest.raises(DatabaseError, match="journal"):
        create(path, plan)


def test_second_writer_is_refused(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    with create(path, plan):
        with pytest.raises(DatabaseError, match="another writer"):
            DatabaseWriter.resume(path, attrs=ATTRS, params=PARAMS, plan=plan)


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (
            {"params": {**PARAMS, "ocp": {"tau_s": 0.05, "weights": [1.0, 2.5]}}},
            "params.ocp.tau_s: file has 0.04, given 0.05",
        ),
        ({"params": {**PARAMS, "extra": 1}}, "params.extra: file has <missing>, given 1"),
        (
            {"attrs": {**ATTRS, "model_sha256": "cd" * 32}},
            f"model_sha256: file has {'ab' * 32!r}, given {'cd' * 32!r}",
        ),
        (
            {"attrs": {**ATTRS, "model_name": "other"}},
            "model_name: file has 'hrp2_right_arm', given 'other'",
        ),
        ({"samples": 12}, "samples: file has 11, given 12"),
        ({"n_joints": 6}, "n_joints: file has 3, given 6"),
        ({"plan": make_plan(seed=1)}, "plan.grid_points: file has"),
        ({"plan": make_plan(movements=7)}, "plan.start_index: file has shape (6,), given (7,)"),
    ],
)
def test_resume_refuses_a_different_database(tmp_path: Path, change: dict, expected: str) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    create(path, plan).close()
    kwargs = {"attrs": ATTRS, "params": PARAMS, "plan": plan} | change
    with pytest.raises(DatabaseError, match="cannot resume") as info:
        DatabaseWriter.resume(path, **kwargs)
    assert expected in str(info.value)


def test_resume_names_every_difference(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    create(path, plan).close()
    with pytest.raises(DatabaseError) as info:
        DatabaseWriter.resume(
            path,
            attrs={**ATTRS, "model_name": "x"},
            params={"solver": "snopt"},
            plan=make_plan(seed=3),
        )
    for key in ("model_name", "params.ocp.tau_s", "params.solver", "plan.grid_points"):
        assert key in str(info.value)


def test_foreign_files_are_database_errors(tmp_path: Path) -> None:
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5\n")
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("x", data=[1, 2])
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["schema"] = "primopt-primitives"
    broken = tmp_path / "broken.h5"
    with h5py.File(broken, "w") as f:
        f.attrs["schema"], f.attrs["schema_version"] = "primopt-database", 1
    cases = [
        (tmp_path / "missing.h5", "no such"),
        (text, "not an HDF5 file"),
        (foreign, "not a primopt database"),
        (other, "not a primopt database"),
        (broken, "corrupt"),
    ]
    for path, message in cases:
        with pytest.raises(DatabaseError, match=message):
            read_database(path)
        with pytest.raises(DatabaseError, match=message):
            DatabaseWriter.resume(path, attrs=ATTRS, params=PARAMS, plan=make_plan())
    assert not (tmp_path / "foreign.h5.journal").exists()


def test_newer_schema_version_is_refused(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    create(path, plan).close()
    with h5py.File(path, "r+") as f:
        f.attrs["schema_version"] = 3
    with pytest.raises(DatabaseError, match="schema_version 3"):
        read_database(path)
    with pytest.raises(DatabaseError, match="schema_version 3"):
        DatabaseWriter.resume(path, attrs=ATTRS, params=PARAMS, plan=plan)


def test_journal_entries_are_read_before_a_checkpoint(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    writer = create(path, plan, checkpoint_every=100, checkpoint_s=1e9)
    movements = {i: fake_movement(plan, i) for i in (2, 0, 4)}
    for i, movement in movements.items():
        writer.write(i, movement)
    with h5py.File(path, "r") as f:
        assert f["movements/index"].shape == (0,)  # nothing merged yet
    assert sorted(p.name for p in (tmp_path / "db.h5.journal").iterdir()) == [
        "00000000.h5",
        "00000002.h5",
        "00000004.h5",
    ]
    db = read_database(path)
    np.testing.assert_array_equal(db.index, [0, 2, 4])
    for k, i in enumerate(db.index):
        assert_same_movement(db.movement(k), movements[int(i)])
    writer.close()
    assert list((tmp_path / "db.h5.journal").iterdir()) == []
    with h5py.File(path, "r") as f:
        assert sorted(f["movements/index"][()]) == [0, 2, 4]


def test_checkpoint_every_seconds(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    with create(path, plan, checkpoint_every=100, checkpoint_s=0.0) as writer:
        writer.write(0, fake_movement(plan, 0))
        assert list((tmp_path / "db.h5.journal").iterdir()) == []
        with h5py.File(path, "r") as f:
            assert list(f["movements/index"]) == [0]


def test_merged_journal_entry_is_not_duplicated_and_main_wins(tmp_path: Path) -> None:
    """A crash between the checkpoint's replace and its journal deletion leaves stale entries."""
    path, plan = tmp_path / "db.h5", make_plan()
    journal = tmp_path / "db.h5.journal"
    writer = create(path, plan, checkpoint_every=100)
    original = fake_movement(plan, 0)
    writer.write(0, original)
    stale = (journal / "00000000.h5").read_bytes()
    writer.write(1, fake_movement(plan, 1))
    writer.close()
    (journal / "00000000.h5").write_bytes(stale)
    with h5py.File(journal / "00000000.h5", "r+") as f:
        f["cost"][()] = -1.0  # the stale copy differs: the main file must win
    db = read_database(path)
    np.testing.assert_array_equal(db.index, [0, 1])
    assert_same_movement(db.movement(0), original)
    with DatabaseWriter.resume(path, attrs=ATTRS, params=PARAMS, plan=plan) as writer:
        assert writer.done() == {0, 1}
        assert list(journal.iterdir()) == []
    np.testing.assert_array_equal(read_database(path).index, [0, 1])


def test_crash_leftovers_are_ignored_then_removed(tmp_path: Path) -> None:
    path, plan = tmp_path / "db.h5", make_plan()
    journal = tmp_path / "db.h5.journal"
    writer = create(path, plan, checkpoint_every=100)
    movement = fake_movement(plan, 0)
    writer.write(0, movement)
    writer._unlock()  # the writer "dies" without closing
    (tmp_path / "db.h5.tmp").write_bytes(b"\x89HDF\r\n\x1a\n truncated")
    (journal / "00000001.h5.tmp").write_bytes(b"half a movement")
    db = read_database(path)
    np.testing.assert_array_equal(db.index, [0])
    with DatabaseWriter.resume(path, attrs=ATTRS, params=PARAMS, plan=plan) as writer:
        assert writer.done() == {0}
        np.testing.assert_array_equal(writer.final_posture(0), movement.q[-1])
        assert not (tmp_path / "db.h5.tmp").exists() and list(journal.iterdir()) == []
        writer.write(1, fake_movement(plan, 1, q0=writer.final_posture(0)))
    np.testing.assert_array_equal(read_database(path).index, [0, 1])


# ---------------------------------------------------------------------------------------
# SIGKILL: a child writes movements in a loop, printing each index once ``write`` returned.

KILL_MOVEMENTS = 80
CHILD_LOOP = """
path, plan = Path(sys.argv[1]), make_plan(KILL_MOVEMENTS)
kwargs = dict(attrs=ATTRS, params=PARAMS, plan=plan, checkpoint_every=4)
if path.exists():
    writer = DatabaseWriter.resume(path, **kwargs)
else:
    writer = DatabaseWriter.create(path, samples=SAMPLES, n_joints=3, **kwargs)
print("ready", flush=True)
for i in range(len(plan)):
    if i not in writer.done():
        dep = int(plan.depends_on[i])
        q0 = writer.final_posture(dep) if dep >= 0 else None
        writer.write(i, fake_movement(plan, i, q0=q0))
        print(i, flush=True)
writer.close()
print("closed", flush=True)
"""


def child_script() -> str:
    """The child's source: this module's constants and movement helpers, then the loop."""
    head = [
        "from __future__ import annotations",
        "import sys",
        "from pathlib import Path",
        "import numpy as np",
        "from primopt.database import DatabaseWriter, Plan",
        "from primopt.movement import Movement, Task",
    ]
    constants = {"ATTRS": ATTRS, "PARAMS": PARAMS, "SAMPLES": SAMPLES, "FAILED": FAILED}
    head += [f"{name} = {value!r}" for name, value in constants.items()]
    head += [f"KILL_MOVEMENTS = {KILL_MOVEMENTS}"]
    helpers = [inspect.getsource(make_plan), inspect.getsource(fake_movement)]
    return "\n".join(head) + "\n\n" + "\n".join(helpers) + CHILD_LOOP


def expected_movement(plan: Plan, i: int) -> Movement:
    dep = int(plan.depends_on[i])
    return fake_movement(plan, i, q0=fake_movement(plan, dep).q[-1] if dep >= 0 else None)


def run_child(script: Path, path: Path, kill_after_s: float | None) -> tuple[list[int], bool]:
    """Run the writer child, SIGKILL it ``kill_after_s`` after it is ready; printed indices."""
    child = subprocess.Popen(
        [sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True
    )
    assert child.stdout is not None
    assert child.stdout.readline() == "ready\n"
    if kill_after_s is None:
        assert child.wait(timeout=60) == 0
    else:
        time.sleep(kill_after_s)
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    lines = child.stdout.read().split()
    child.stdout.close()
    return [int(line) for line in lines if line != "closed"], "closed" in lines


@pytest.mark.slow
def test_sigkill_at_random_moments_loses_nothing_written(tmp_path: Path) -> None:
    script, path = tmp_path / "child.py", tmp_path / "db.h5"
    script.write_text(child_script())
    plan = make_plan(KILL_MOVEMENTS)
    rng = random.Random(1234)
    printed: set[int] = set()
    stored: set[int] = set()
    for kill_after_s in [rng.uniform(0.0, 0.12) for _ in range(6)] + [None]:
        indices, closed = run_child(script, path, kill_after_s)
        db = read_database(path)  # readable after every kill
        now = set(db.index.tolist())
        assert len(now) == db.movements, "a movement stored twice"
        assert stored <= now, "a movement stored before was lost"
        assert set(indices) <= now, "a movement printed after write() returned was lost"
        assert len(now - stored - set(indices)) <= 1, "more than the one in flight"
        assert not printed & set(indices), "a movement written twice"
        printed |= set(indices)
        stored = now
        if closed:
            break
    assert closed
    db = read_database(path)
    np.testing.assert_array_equal(db.index, np.arange(KILL_MOVEMENTS))
    for k in range(KILL_MOVEMENTS):
        assert_same_movement(db.movement(k), expected_movement(plan, k))
    assert list((tmp_path / "db.h5.journal").iterdir()) == []
    assert not (tmp_path / "db.h5.tmp").exists()


LABELS = {"participant": "str", "true_duration_s": "float"}


def test_label_columns_round_trip_through_journal_and_checkpoint(tmp_path):
    plan, path = make_plan(), tmp_path / "db.h5"
    with DatabaseWriter.create(
        path,
        plan=plan,
        attrs=ATTRS,
        params=PARAMS,
        samples=SAMPLES,
        n_joints=3,
        labels=LABELS,
        checkpoint_every=2,
    ) as writer:
        for i in (2, 0, 1):
            writer.write(
                i,
                fake_movement(plan, i),
                labels={"participant": f"P{i}", "true_duration_s": 0.5 + i},
            )
        journal_read = read_database(path)  # entry 1 is still in the journal
    assert journal_read.labels["participant"].tolist() == ["P0", "P1", "P2"]
    with DatabaseWriter.resume(path, attrs=ATTRS, params=PARAMS, plan=plan) as writer:
        writer.write(
            3, fake_movement(plan, 3), labels={"participant": "P3", "true_duration_s": 9.0}
        )
    db = read_database(path)
    assert db.labels["participant"].tolist() == ["P0", "P1", "P2", "P3"]
    np.testing.assert_array_equal(db.labels["true_duration_s"], [0.5, 1.5, 2.5, 9.0])
    with h5py.File(path) as f:
        assert f["movements/labels/participant"].shape == (4,)


def test_labels_are_absent_for_synthesized_databases_and_checked_on_write(tmp_path):
    plan, path = make_plan(), tmp_path / "db.h5"
    with DatabaseWriter.create(
        path, plan=plan, attrs=ATTRS, params=PARAMS, samples=SAMPLES, n_joints=3
    ) as writer:
        writer.write(0, fake_movement(plan, 0))
    assert read_database(path).labels == {}
    with pytest.raises(InputError, match="labels"):
        DatabaseWriter.create(
            tmp_path / "bad.h5",
            plan=plan,
            attrs=ATTRS,
            params=PARAMS,
            samples=SAMPLES,
            n_joints=3,
            labels={"a/b": "str"},
        )
    with DatabaseWriter.create(
        tmp_path / "l.h5",
        plan=plan,
        attrs=ATTRS,
        params=PARAMS,
        samples=SAMPLES,
        n_joints=3,
        labels=LABELS,
    ) as writer:
        with pytest.raises(InputError, match="keys"):
            writer.write(0, fake_movement(plan, 0), labels={"participant": "P0"})
        with pytest.raises(InputError, match="float"):
            writer.write(
                0, fake_movement(plan, 0), labels={"participant": "P0", "true_duration_s": "x"}
            )


def test_recorded_status_is_stored_as_converged(tmp_path):
    plan, path = make_plan(), tmp_path / "db.h5"
    with DatabaseWriter.create(
        path, plan=plan, attrs=ATTRS, params=PARAMS, samples=SAMPLES, n_joints=3
    ) as writer:
        writer.write(0, fake_movement(plan, 0, status="recorded"))
    db = read_database(path)
    assert db.status[0] == "recorded" and bool(db.converged[0])
