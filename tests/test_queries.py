"""Batches of reach queries: here and on a real Dask LocalCluster, the same answers in order."""

from __future__ import annotations

import json

import numpy as np
import pytest
from clirun import primopt

from primopt.arm import ArmModel
from primopt.batch import dask_client
from primopt.database import read_database
from primopt.primitives import extract, save_primitives
from primopt.queries import answer_all
from primopt.reach import Reacher, ReachSettings


@pytest.fixture(scope="module")
def source(small_grid, tmp_path_factory):
    db = small_grid(20)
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


def test_dask_workers_give_the_same_answers_in_order(source):
    db_path, prims = source
    db = read_database(db_path)
    items = tasks(db)
    from primopt.primitives import load_primitives

    reacher = Reacher(ArmModel.bundled(), load_primitives(prims), ReachSettings(k=10))
    here = list(answer_all(reacher, items))
    with dask_client(workers=2) as client:
        there = list(answer_all(reacher, items, client=client, primitives=prims, chunk=4))
    assert [a["index"] for a in there] == list(range(len(items)))
    assert [a["status"] for a in there] == [a["status"] for a in here]
    assert here[3]["status"] == "error" and "6 finite numbers" in here[3]["error"]
    assert here[7]["status"] == "error" and "reaches inside its joint limits" in here[7]["error"]
    assert sum(a["status"] == "ok" for a in here) == len(items) - 2
    for a, b in zip(here, there, strict=True):  # the same numbers, but for the timing
        assert {k: v for k, v in a.items() if k != "solve_ms"} == {
            k: v for k, v in b.items() if k != "solve_ms"
        }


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
    assert run.stderr.strip().endswith("2 of 18 tasks failed (status error)")


def test_packed_chunks_give_back_every_result_and_error():
    from primopt.queries import _pack, _unpack
    from primopt.reach import ReachResult

    def result(seed: int, joints: int) -> ReachResult:
        rng = np.random.default_rng(seed)
        return ReachResult(
            status="ok", k=3, final_error_m=1e-9, max_path_error_m=0.01, solve_ms=2.0,
            iterations=4, alpha=rng.normal(size=3), q=rng.normal(size=(5, joints)),
            hand=rng.normal(size=(5, 3)), reference=rng.normal(size=(5, 3)),
            joint_limit_margin_rad=0.1, solver_status="converged", cost=0.5, prior_cost=0.1,
        )  # fmt: skip

    pairs = [(result(0, 6), 1.0), ("a bad task", float("nan")), (result(1, 7), 2.0)]
    bare, stacked = _pack(pairs)
    assert set(stacked) == {"alpha", "hand", "reference"}  # q: 6 and 7 joints, left in place
    assert all(r == "a bad task" or r.alpha is None for r, _ in bare)
    back = _unpack(bare, stacked)
    assert back[1][0] == "a bad task"
    for (a, da), (b, db) in zip(back[::2], pairs[::2], strict=True):
        assert da == db
        assert a.to_dict() == b.to_dict()


def test_chunks_shrink_towards_the_end_and_cover_every_task():
    from primopt.errors import InputError
    from primopt.queries import SMALLEST_CHUNK, chunk_sizes

    sizes = chunk_sizes(1000, slots=2, largest=250)
    assert sum(sizes) == 1000 and sizes[0] == 250
    assert sizes == sorted(sizes, reverse=True)  # big first, small last
    assert min(sizes[:-1]) == SMALLEST_CHUNK
    assert chunk_sizes(18, slots=2, largest=4) == [4, 4, 4, 4, 2]
    assert chunk_sizes(0, slots=2) == []
    assert sum(chunk_sizes(7, slots=0)) == 7  # no worker connected yet
    with pytest.raises(InputError, match="chunk"):
        chunk_sizes(10, slots=2, largest=0)
