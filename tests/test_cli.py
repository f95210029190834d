"""The primopt command line: outputs, exit codes, and no traceback or file on bad input."""

from __future__ import annotations

import json
import re
import time
from importlib.metadata import version
from pathlib import Path

import pytest
from clirun import primopt
from conftest import UE_ADL

from primopt.tasks.grids import REST_POSTURE

pytestmark = pytest.mark.e2e  # the command in a subprocess, every test

REST = ",".join(str(v) for v in REST_POSTURE)


README = Path(__file__).resolve().parents[1] / "README.md"


def test_version_and_help():
    assert primopt("--version").stdout.strip() == f"primopt {version('primopt')}"
    # every command of the README's table is in the top-level help, and each command's help
    # offers every option the table documents for it
    table = [line for line in README.read_text().splitlines() if line.startswith("| `primopt ")]
    commands: dict[tuple[str, ...], set[str]] = {}
    for line in table:
        usage = line.split("`")[1]  # the command's usage, as the table writes it
        words = [w for w in usage.split()[1:] if re.fullmatch(r"[a-z][a-z0-9-]*", w)]
        grouped = words[0] in ("db", "primitives", "bench", "arm")
        command = tuple(words[:2] if grouped else words[:1])
        commands.setdefault(command, set()).update(re.findall(r"--[a-z][a-z0-9-]*", usage))
    assert ("synthesize",) in commands and ("db", "info") in commands and len(commands) >= 15
    top = primopt("--help")
    assert top.returncode == 0 and top.stdout.startswith("usage: primopt")
    for command, options in commands.items():
        assert command[0] in top.stdout, command
        result = primopt(*command, "--help")
        assert result.returncode == 0 and result.stdout.startswith("usage: primopt"), command
        missing = {o for o in options if o not in result.stdout}
        assert not missing, (command, missing)


def test_synthesize_json():
    result = primopt(
        "synthesize", "--q0", REST, "--target", "0.35,-0.15,-0.08", "--samples", "30", "--json"
    )
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    for key in ("status", "cost", "iterations", "solve_s", "final_error_m", "q", "hand"):
        assert key in out
    assert out["status"] == "Solve_Succeeded"
    assert len(out["q"]) == 30 and len(out["q"][0]) == 6
    assert len(out["hand"]) == 30 and len(out["hand"][0]) == 3
    assert out["final_error_m"] <= 1e-4


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--q0", "0,0,0", "--target", "0.3,0,-0.2"], "6 finite numbers"),
        (["--q0", REST.replace("-0.9", "0.9"), "--target", "0.3,0,-0.2"], "R_ELBOW_P"),
        (["--q0", REST, "--target", "0.3,nan,-0.2"], "non-finite"),
        (["--q0", REST, "--target", "0.3,x,-0.2"], "not a comma-separated list"),
        (["--q0", REST, "--target", "0.3,0"], "3 finite numbers"),
        (["--q0", REST, "--target", "0.3,0,-0.2", "--duration", "-1"], "outside"),
        (["--q0", REST, "--target", "0.3,0,-0.2", "--model", "nosuch"], "hrp2"),
        (
            [
                "--q0",
                REST,
                "--target",
                "0.3,0,-0.2",
                "--model",
                "missing.urdf",
                "--tip-frame",
                "palm",
            ],
            "not found",
        ),
    ],
)
def test_synthesize_usage_errors(args, needle):
    result = primopt("synthesize", *args)
    assert result.returncode == 2
    assert needle in result.stderr
    assert "Traceback" not in result.stderr


def test_an_unreachable_target_is_refused_before_any_solve():
    start = time.perf_counter()
    result = primopt("synthesize", "--q0", REST, "--target", "2,0,0", "--samples", "20", "--json")
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and "reaches inside its joint limits" in result.stderr
    assert time.perf_counter() - start < 10.0  # measured ~0.6 s, Python's start-up included


def test_build_db_bad_input_writes_nothing(tmp_path):
    out = tmp_path / "db.h5"
    result = primopt("build-db", str(out), "--grid", "huge")
    assert result.returncode == 2 and "invalid choice" in result.stderr
    result = primopt("build-db", str(out), "--workers", "0")
    assert result.returncode == 2 and "positive integer" in result.stderr
    result = primopt("build-db", str(out), "--scheduler", "notanaddress")
    assert result.returncode == 2 and "tcp://HOST:PORT" in result.stderr
    result = primopt("build-db", str(out), "--model", "missing.urdf", "--tip-frame", "palm")
    assert result.returncode == 2 and "not found" in result.stderr
    assert "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_db_info_and_tasks(tmp_path):
    out = tmp_path / "db.h5"
    build = primopt(
        "build-db",
        str(out),
        "--grid",
        "small",
        "--sequence",
        "chain",
        "--samples",
        "30",
        "--workers",
        "2",
        "--quiet",
        "--json",
    )
    assert build.returncode == 0, build.stderr
    assert json.loads(build.stdout)["complete"] is True
    info = json.loads(primopt("db", "info", str(out), "--json").stdout)
    keys = (
        "movements converged failed samples duration_s model model_sha256 "
        "solve_seconds_median final_error_max_m straightness_median "
        "peak_speed_time_median joint_limit_contact_fraction"
    ).split()
    assert set(keys) <= set(info)
    assert info["movements"] == 13 and info["converged"] == 13 and info["samples"] == 30
    assert info["final_error_max_m"] <= 1e-4
    tasks = json.loads(primopt("db", "tasks", str(out), "--json").stdout)
    assert len(tasks) == 13
    assert set(tasks[0]) >= {"q0", "target", "duration", "status"}
    # chain: each movement starts where the previous one ended
    for prev, nxt in zip(tasks, tasks[1:], strict=False):
        assert nxt["start_index"] == prev["target_index"]
    rrd = tmp_path / "db.rrd"
    shown = primopt("view", str(out), "--movements", "0-2", "--save", str(rrd))
    assert shown.returncode == 0, shown.stderr
    assert rrd.stat().st_size > 1000
    for bad, needle in (([], "--save"), (["--movements", "99", "--save", "x.rrd"], "99")):
        result = primopt("view", str(out), *bad)
        assert result.returncode == 2 and needle in result.stderr
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.parametrize("content", [b"", b"not an hdf5 file"])
def test_db_info_foreign_files(tmp_path, content):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(content)
    result = primopt("db", "info", str(bad))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    missing = primopt("db", "info", str(tmp_path / "missing.h5"))
    assert missing.returncode == 2 and "missing.h5" in missing.stderr


@pytest.mark.dataset
def test_import_mocap(adl001_forward, tmp_path):
    out, summary = adl001_forward
    assert summary["imported"] == 5 and summary["rejected"] == 0
    info = json.loads(primopt("db", "info", str(out), "--json").stdout)
    assert info["movements"] == 5 and info["source"] == "recorded"
    assert info["solve_seconds_median"] is None  # no solver: JSON null, not NaN
    for bad, needle in ((["--subjects", "ADL099"], "ADL001"), (["--tasks", "drink"], "forward")):
        other = tmp_path / "other.h5"
        result = primopt("import-mocap", str(UE_ADL), str(other), *bad)
        assert result.returncode == 2 and needle in result.stderr
        assert not other.exists()
    again = primopt("import-mocap", str(UE_ADL), str(out))
    assert again.returncode == 2 and "new file name" in again.stderr
