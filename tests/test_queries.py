"""Batches of reach queries: here and on a real Dask LocalCluster, the same answers in order."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from clirun import primopt

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.primitives import extract, save_primitives
from primopt.reach.queries import answer_lines
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.synthesis.build import dask_client


@pytest.fixture(scope="module")
def source(small_grid, tmp_path_factory):
    db = small_grid(30)
    prims = tmp_path_factory.mktemp("queries") / "p.h5"
    save_primitives(extract([db], k_max=10), prims)
    return db, prims


def tasks(db) -> list[object]:
    rng = np.random.default_rng(2)
    items = [
        {"q0": db.q0[i].tolist(), "target": (db.target[i] + rng.uniform(-0.01, 0.01, 3)).tolist()}
        for i in range(db.movements)
    ]
    items.insert(3, {"q0": [0.0, 0.0, 0.0], "target": [0.3, 0, 0]})  # a bad task
    items.insert(7, {"q0": db.q0[0].tolist(), "target": [3.0, 0.0, 0.0]})  # out of reach
    return items


@pytest.mark.e2e
def test_dask_workers_give_the_same_answers_in_order(source):
    db_path, prims = source
    db = read_database(db_path)
    items = tasks(db)
    from primopt.primitives import load_primitives

    reacher = Reacher(ArmModel.bundled(), load_primitives(prims), ReachSettings(k=10))
    here = list(answer_lines(reacher, items))
    with dask_client(workers=2) as client:
        there = list(answer_lines(reacher, items, client=client, primitives=prims, chunk=4))
    answers = [json.loads(line) for _, line in here]
    assert [json.loads(line)["index"] for _, line in there] == list(range(len(items)))
    assert [s for s, _ in there] == [s for s, _ in here] == [a["status"] for a in answers]
    assert answers[3]["status"] == "error" and "6 finite numbers" in answers[3]["error"]
    assert (
        answers[7]["status"] == "error" and "reaches inside its joint limits" in answers[7]["error"]
    )
    assert sum(a["status"] == "ok" for a in answers) == len(items) - 2
    for (_, a), (_, b) in zip(here, there, strict=True):  # the same text, but for the timing
        assert _timeless(a) == _timeless(b)


def test_an_answer_line_is_its_answer_as_one_compact_json_line(source):
    from primopt.primitives import load_primitives

    db_path, prims = source
    items = tasks(read_database(db_path))[:8]  # three answers, the bad task, the out of reach
    reacher = Reacher(ArmModel.bundled(), load_primitives(prims), ReachSettings(k=10))
    arm = reacher.arm
    lines = list(answer_lines(reacher, items))
    assert [status for status, _ in lines] == ["ok"] * 3 + ["error"] + ["ok"] * 3 + ["error"]

    def no_constant(name: str) -> None:
        raise AssertionError(f"{name} is not JSON")

    for i, (status, line) in enumerate(lines):
        got = json.loads(line, parse_constant=no_constant)
        assert line == json.dumps(got, separators=(",", ":"))  # one compact line, no newline
        assert got["index"] == i and got["status"] == status
        if status == "error":
            assert set(got) == {"index", "status", "error"}
            assert ("6 finite numbers" if i == 3 else f"--tasks[{i}].target") in got["error"]
            continue
        # the line holds what the reacher answers to the same task, solved again here
        item = items[i]
        result = reacher.solve(item["q0"], item["target"], duration=got["duration_s"]).to_dict()
        assert set(got) == {"index", *result, "duration", "duration_s", "duration_source", "model"}
        assert got["duration"] == 1.0 and got["model"] == arm.identity()
        # robot primitives carry no duration model: a task without a duration gets 1 s
        assert (got["duration_s"], got["duration_source"]) == (1.0, "default")
        for key, value in result.items():
            if key == "solve_ms":
                assert got[key] > 0
            elif isinstance(value, float) and not np.isfinite(value):
                assert got[key] is None, key  # JSON has no nan: null
            else:
                np.testing.assert_array_equal(np.asarray(got[key], dtype=object), value, key)
        q = np.array(got["q"])
        error = np.linalg.norm(arm.hand(q[-1]) - item["target"])
        assert got["final_error_m"] == pytest.approx(error, abs=1e-12)
        np.testing.assert_array_equal(q[0], item["q0"])


def _timeless(line: str) -> str:
    """A JSON line without its solve time (the one field that differs from run to run)."""
    return re.sub(r'"solve_ms":[^,]*,', "", line)


@pytest.mark.e2e
def test_reach_tasks_on_workers_through_the_cli(source, tmp_path):
    db_path, prims = source
    items = tasks(read_database(db_path))
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(items))
    run = primopt("reach", "--primitives", prims, "--k", 10, "--tasks", path, "--workers", 2)
    assert run.returncode == 1  # two tasks in error
    lines = [json.loads(line) for line in run.stdout.splitlines()]
    assert [line["index"] for line in lines] == list(range(len(items)))
    assert [line["status"] for line in lines].count("error") == 2
    assert run.stderr.strip().endswith("2 of 18 tasks failed (status error: 2)")


def test_chunks_shrink_towards_the_end_and_cover_every_task():
    from primopt.errors import InputError
    from primopt.reach.queries import SMALLEST_CHUNK, chunk_sizes

    sizes = chunk_sizes(1000, slots=2, largest=250)
    assert sum(sizes) == 1000 and sizes[0] == 250
    assert sizes == sorted(sizes, reverse=True)  # big first, small last
    assert min(sizes[:-1]) == SMALLEST_CHUNK
    assert chunk_sizes(18, slots=2, largest=4) == [4, 4, 4, 4, 2]
    assert chunk_sizes(0, slots=2) == []
    assert sum(chunk_sizes(7, slots=0)) == 7  # no worker connected yet
    with pytest.raises(InputError, match="chunk"):
        chunk_sizes(10, slots=2, largest=0)
