"""The Python front door: lazy public names, and the script of docs/api.md run as written."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def test_import_primopt_is_light_and_names_load_on_use():
    code = (
        "import sys, primopt; heavy = [m for m in ('casadi', 'rerun', 'pinocchio') "
        "if m in sys.modules]; assert not heavy, heavy; "
        "assert primopt.Reacher.__module__ == 'primopt.reach.reacher'; "
        "assert set(primopt.__all__) <= set(dir(primopt)); print('ok')"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr


def test_unknown_names_are_attribute_errors():
    import primopt

    try:
        primopt.nope  # noqa: B018
    except AttributeError as error:
        assert "nope" in str(error)
    else:
        raise AssertionError("primopt.nope did not raise")


@pytest.mark.slow
def test_the_api_doc_script_runs(tmp_path):
    (script,) = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    run = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=600
    )
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0] == "16 movements, 0 failed"
    status, error_mm, _ = lines[1].split(" ", 2)
    assert status == "ok" and float(error_mm) < 0.1
    assert (tmp_path / "small.rrd").stat().st_size > 0


def test_python_dash_m_primopt_cli_is_the_command(monkeypatch, capsys):
    import runpy
    from importlib.metadata import version

    monkeypatch.setattr(sys, "argv", ["primopt", "--version"])
    with pytest.raises(SystemExit) as done:
        runpy.run_module("primopt.cli", run_name="__main__", alter_sys=True)
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"primopt {version('primopt')}"
