"""Smoke tests of the scripts at tiny sizes: they run and report what they measured."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

from toydb import build_small

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_synthesis_tiny(capsys):
    result = load("bench_synthesis").bench(tasks=1, samples=15)
    assert result["tasks"] == 1 and result["samples"] == 15
    assert result["primopt_converged"] == 1
    assert result["median_ratio"] > 0
    assert "primopt s" in capsys.readouterr().out  # the table


def test_multistart_check_tiny(tmp_path):
    out = tmp_path / "db.h5"
    build_small(out, samples=20, sequence="chain")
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
    assert 0.0 <= result["lower_cost_fraction"] <= 1.0


def test_cli_reference_is_up_to_date():
    committed = (SCRIPTS.parent / "docs" / "cli.md").read_text()
    assert committed == load("cli_reference").cli_reference(), (
        "docs/cli.md is stale: run python scripts/cli_reference.py"
    )
