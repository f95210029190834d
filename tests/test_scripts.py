"""Smoke tests of the scripts at tiny sizes: they run and report what they measured."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
from scriptfiles import SCRIPTS
from scriptfiles import load_script as load
from toydb import build_small

from primopt.tasks.grids import grid


@pytest.mark.slow
def test_bench_synthesis_tiny(capsys):
    result = load("bench_synthesis").bench(tasks=1, samples=15)
    assert result["tasks"] == 1 and result["samples"] == 15
    assert result["primopt_converged"] == 1
    # the independent reference: the same task built and solved with casadi.Opti
    assert result["baseline_converged"] == 1
    assert result["max_cost_rel_diff"] < 1e-6  # measured 6e-11
    assert result["final_error_max_m"] < 1e-9  # the hard terminal constraint
    assert result["median_ratio"] == result["baseline_median_s"] / result["compiled_median_s"]
    assert "primopt s" in capsys.readouterr().out  # the table


@pytest.mark.slow
def test_bench_synthesis_stage_form_is_the_same_nlp():
    """fatrop on the stage form lands on Ipopt's optimum (J = 100; coarser grids it solves
    along other iterates, J = 15 not within 1000 iterations)."""
    from primopt.movement import Task
    from primopt.synthesis.ocp import SynthesisConfig, Synthesizer
    from primopt.tasks.grids import REST_POSTURE

    bench = load("bench_synthesis")
    config = SynthesisConfig()
    arm = config.arm()
    syn = Synthesizer(arm, config.resolved_muscles(arm), config.settings)
    form = bench.StageForm(syn, compile=False)
    task = Task(REST_POSTURE, grid("paper").points[3], 1.0)
    x0 = syn.initial_guess(task)
    # the change of variables and back: x from (s, w) inverts s = x - h/2 f(x, w)
    assert abs(form.from_stages(form.to_stages(x0, 1.0), 1.0) - x0).max() < 1e-12
    fatrop, ipopt = form.solve(task, x0), bench._ipopt(syn, task, x0, None)
    assert fatrop["ok"] and ipopt["ok"]
    assert abs(fatrop["cost"] - ipopt["cost"]) < 1e-8 * ipopt["cost"]  # measured 9e-14
    assert bench._gap(syn, fatrop, ipopt) < 1e-6  # rad, measured 1e-9


@pytest.mark.e2e
def test_multistart_check_tiny(tmp_path):
    out, targets = tmp_path / "db.h5", tmp_path / "targets.json"
    targets.write_text(json.dumps(grid("small").points[:2].tolist()))  # a chain of 3 movements
    build_small(out, samples=20, sequence="chain", targets=targets)
    check = subprocess.run(
        [
            sys.executable,
            str(SCRIPTS / "multistart_check.py"),
            str(out),
            "--sample",
            "2",
            "--starts",
            "2",
        ],
        capture_output=True,
        text=True,
    )
    assert check.returncode == 0, check.stderr
    result = json.loads(check.stdout.strip().splitlines()[-1])
    assert result["sampled"] == 2 and result["starts"] == 2
    # the table's stored costs are the file's (read here with h5py, by plan index)
    with h5py.File(out) as f:
        stored = dict(zip(f["movements/index"][()], f["movements/cost"][()], strict=True))
    rows = [line.split() for line in check.stdout.splitlines()[1:-1]]
    assert len(rows) == 2
    for index, stored_cost, best_cost, *_ in rows:
        assert float(stored_cost) == pytest.approx(stored[int(index)], abs=5e-5)  # 4 decimals
        assert float(best_cost) <= float(stored_cost)
    # the first start re-solves the stored movement from its default guess: nothing is worse,
    # and without a lower optimum the best one is the stored movement itself
    assert result["improvement_max"] >= -1e-9
    assert result["lower_cost_fraction"] == result["lower_cost_found"] / 2
    if result["lower_cost_found"] == 0:
        assert result["joint_rms_to_stored_max_rad"] < 1e-6


def test_cli_reference_is_up_to_date():
    committed = (SCRIPTS.parent / "docs" / "cli.md").read_text()
    assert committed == load("cli_reference").cli_reference(), (
        "docs/cli.md is stale: run python scripts/cli_reference.py"
    )


@pytest.mark.e2e
def test_cli_reference_is_what_each_command_prints():
    """Each section of docs/cli.md is the --help a user gets from the command, and no command
    is left out (the parser's commands, counted from the top-level help's list)."""
    import os
    import re

    from clirun import primopt

    text = (SCRIPTS.parent / "docs" / "cli.md").read_text()
    sections = re.findall(r"^## `([^`]+)`\n\n```\n(.*?)\n```$", text, re.M | re.S)
    env = {**os.environ, "COLUMNS": "100"}
    top = primopt("--help", env=env).stdout
    listed = re.findall(r"^    ([a-z][a-z0-9-]*)", top, re.M)
    assert {words.split()[1] for words, _ in sections[1:]} == set(listed)
    for words, block in sections:
        run = primopt(*words.split()[1:], "--help", env=env)
        assert run.returncode == 0 and run.stdout.rstrip() == block, words


def test_recorded_ranges_counts_the_samples_outside(adl001_forward):
    from primopt.database import read_database
    from primopt.human.model import ANATOMICAL_RANGES_DEG

    script = load("recorded_ranges")
    db = read_database(adl001_forward[0])
    report = script.against_ranges(db.q, np.asarray(db.labels["arm"]).astype(str))
    elbow = np.degrees(db.q[:, 3, :])  # ADL001 right: the files' elbow zero is the static pose
    lo, hi = ANATOMICAL_RANGES_DEG["elbow_flexion"]
    row = report["right"]["joints"]["elbow_flexion"]
    assert (row["samples_below"], row["samples_above"]) == ((elbow < lo).sum(), (elbow > hi).sum())
    assert row["recorded_deg"] == [elbow.min(), elbow.max()] and report["right"]["samples"] == 500
    models = script.models(db, adl001_forward[0].with_name(f"{adl001_forward[0].stem}_models"))
    [(name, model)] = models.items()
    assert name == "human_ADL001_right"
    assert ("elbow_flexion" in model["widened"]) == (row["samples_below"] > 0)


def test_bench_newpeople_tiny(three_people, tmp_path):
    primitives = three_people[1]  # three people's 15 reaches: a prior that refuses few
    bench = load("bench_newpeople")
    # one person (both arms, both limits): each person's model is compiled on its first reach
    rows = bench.bench(primitives, tmp_path / "out", fractions=(0.7,), people=bench.PEOPLE[:1])
    assert len(rows) == 4 and all(r["answers"] == 9 for r in rows)
    assert {(r["person"], r["side"]) for r in rows} == {("f158", "right"), ("f158", "left")}
    for r in rows:
        if r["limits"] == "anatomical":  # whatever their status: inside the anatomical ranges
            assert r["outside_anatomical"] == 0 and r["hyperextended"] == 0
            assert r["elbow_min_deg"] > -1e-4
        assert r["duration_source"] == ["fit:pooled"]
    assert sum(r["outside_anatomical"] for r in rows if r["limits"] == "pi") > 0


@pytest.mark.slow
@pytest.mark.e2e
def test_hostile_rerun_tiny(tmp_path, capsys, small_grid):
    """Three cases of the battery: each classified from what the command did.

    Its fixture database is a copy of the session's (the battery builds one only when its
    work folder has none): the cases read it, none depends on how it was built."""
    import shutil

    rerun = load("hostile_rerun")
    (tmp_path / "fixtures").mkdir()
    shutil.copy2(small_grid(30), tmp_path / "fixtures" / "db.h5")
    names = r"^(db info: empty file|export r\.json \.\.\. r\.json|extract under ulimit -f)$"
    results, counts = rerun.rerun(tmp_path, names=names, progress=False)
    assert {o.case.name for o in results} == {
        "db info: empty file",
        "export r.json ... r.json",
        "extract under ulimit -f",
    }
    assert counts == {"cases": 3, "ok": 3}, rerun.table(results)
    by_name = {o.case.name: o for o in results}
    assert by_name["extract under ulimit -f"].code == 1  # the disk refused: exit 1
    assert by_name["db info: empty file"].code == 2


def test_joint_convention_figure_is_drawn(tmp_path):
    script = load("joint_convention_figure")
    out = script.draw(tmp_path / "jcs.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    # the legend's signs are the chain's: a positive q2 turns the forearm laterally (-y)
    frames, _ = script._frames(np.radians([0.0, -90.0, 45.0, 90.0, 0.0, 0.0]))
    wrist = frames[5].translation
    assert wrist[1] < -0.1 and "laterally" in script.POSITIVE[2]
