"""The paper's Table I protocol and command, on a small real database."""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np
import pytest
from clirun import primopt

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import InputError
from primopt.paper.table1 import Row, markdown, paper_queries, table1
from primopt.primitives import extract
from primopt.reach.reacher import Reacher, ReachSettings


@pytest.fixture(scope="module")
def db_path(small_grid):
    return small_grid(30)


def test_queries_follow_the_paper_protocol(db_path):
    db, arm = read_database(db_path), ArmModel.bundled()
    queries = paper_queries(db, arm, 200, np.random.default_rng(0))
    points = db.plan.grid_points  # the database's own grid (the paper's for a paper database)
    for q0, target in queries:
        assert np.all(q0 >= arm.lower) and np.all(q0 <= arm.upper)
        nearest = np.abs(points - target).max(axis=1).min()
        assert nearest <= 0.10 + 1e-12  # within +-10 cm of a grid point on every axis
        start = np.abs(db.q0 - q0).max(axis=1).min()
        assert start <= np.deg2rad(5.0) + 1e-12  # within +-5 deg of a database start
    with pytest.raises(InputError):
        paper_queries(db, arm, 0, np.random.default_rng(0))


def test_table_rows(db_path):
    rows = table1(db_path, ks=(4, 8), tasks=3, rng=np.random.default_rng(1))
    assert [(r.k, r.objective, r.exact_target, r.prior) for r in rows][:3] == [
        (4, "paper", True, "none"),
        (4, "paper", True, "task"),
        (4, "paper", False, "none"),
    ]
    assert len(rows) == 2 * 2 * 2 * 2
    # each row against an independent recomputation: the same queries, the final hand error
    # by pinocchio's forward kinematics of the returned postures
    db, arm = read_database(db_path), ArmModel.bundled()
    queries = paper_queries(db, arm, 3, np.random.default_rng(1))
    p = extract([db_path], k_max=8)
    for r in rows:
        settings = ReachSettings(
            k=r.k, objective=r.objective, exact_target=r.exact_target, prior=r.prior
        )
        results = [Reacher(arm, p, settings).solve(q0, t) for q0, t in queries]
        errors = [
            np.linalg.norm(arm.hand(x.q[-1]) - t)
            for x, (_, t) in zip(results, queries, strict=True)
        ]
        assert r.mean_error_cm == pytest.approx(100 * np.mean(errors), abs=1e-9)
        assert r.ok == sum(x.status == "ok" for x in results)
        if r.exact_target:  # with the terminal constraint, every ok result is on its target
            ok = [e for e, x in zip(errors, results, strict=True) if x.status == "ok"]
            assert all(e <= settings.final_tol_m for e in ok)
    assert markdown(rows).count("\n") == len(rows) + 2


PRIORS = ("task", "none")  # the command's default order


@pytest.mark.e2e
def test_cli(db_path, tmp_path):
    run = primopt(
        "bench", "table1", "--database", str(db_path), "--k", "4", "--tasks", "2", "--json"
    )
    assert run.returncode == 0, run.stderr
    rows = [json.loads(line) for line in run.stdout.splitlines()]
    assert len(rows) == 8 and all(r["k"] == 4 for r in rows)
    # each line is the row the library computes for the same queries (the default seed 0);
    # only the timings differ from one run to the next
    expected = table1(db_path, ks=(4,), tasks=2, rng=np.random.default_rng(0), priors=PRIORS)
    key = ("k", "objective", "exact_target", "prior")
    by_key = {tuple(getattr(r, f) for f in key): r for r in expected}
    assert {tuple(r[f] for f in key) for r in rows} == set(by_key)
    for line in rows:
        row = by_key[tuple(line[f] for f in key)]
        assert set(line) == {f.name for f in fields(row)}
        assert (line["ok"], line["infeasible"], line["failed"]) == (
            row.ok,
            row.infeasible,
            row.failed,
        )
        assert line["ok"] + line["infeasible"] + line["failed"] == 2
        assert line["mean_error_cm"] == pytest.approx(row.mean_error_cm, abs=1e-6)
        assert 0 < line["median_ms"] <= line["p95_ms"] and line["mean_ms"] > 0
    assert {r["prior"] for r in rows} == {"task", "none"}
    missing = primopt("bench", "table1", "--database", str(tmp_path / "none.h5"))
    assert missing.returncode == 2 and "build_paper_db" in missing.stderr


@pytest.mark.e2e
def test_report_writes_table1_and_fig5(db_path, tmp_path):
    out = tmp_path / "report"
    run = primopt(
        "report",
        "--robot",
        str(db_path),
        "--out",
        str(out),
        "--k-max",
        "12",
        "--table1-tasks",
        "2",
        "--json",
    )
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["table1"] == str(out / "table1.md")
    assert (out / "table1.md").read_text().startswith("| K | objective")
    assert any(f.endswith("fig5_generalisation.png") for f in result["figures"])
    assert set(result["fig5_final_error_m"]) == {"6", "8", "10", "12"}


def test_markdown_is_one_line_per_row_with_its_numbers():
    rows = [
        Row(6, "paper", True, "task", 0.012345, 3.25, 2.95, 8.05, 97, 2, 1),
        Row(20, "squared", False, "none", 1.5, 10.0, 9.0, 12.0, 100, 0, 0),
    ]
    lines = markdown(rows).splitlines()
    assert len(lines) == 4 and lines[1].count("|") == lines[0].count("|") == 8
    assert lines[2] == "| 6 | paper | yes | task | 0.0123 | 3.2 / 3.0 / 8.1 | 97 / 2 / 1 |"
    assert lines[3] == "| 20 | squared | no | none | 1.5000 | 10.0 / 9.0 / 12.0 | 100 / 0 / 0 |"
