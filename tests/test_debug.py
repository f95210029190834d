"""The debug switch: one line for users, the traceback and the chained causes on demand.

``PRIMOPT_DEBUG=1`` or ``primopt --debug COMMAND`` prints the error's traceback and its
causes (``raise ... from err``) before the same one-line message; without it the user gets the
line alone. Run through the command line in a subprocess, as a user would.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest
from clirun import primopt

import primopt as package

PACKAGE = Path(package.__file__).parent


def _env(debug: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PRIMOPT_DEBUG"}
    if debug is not None:
        env["PRIMOPT_DEBUG"] = debug
    return env


@pytest.fixture
def broken_targets(tmp_path: Path) -> Path:
    """A targets file that is not valid JSON: an InputError caused by a JSONDecodeError."""
    path = tmp_path / "targets.json"
    path.write_text('{"targets": [[0.3, 0.1,')
    return path


def _build_db(tmp_path: Path, targets: Path, *words: str, debug: str | None = None):
    out = tmp_path / "out.h5"
    result = primopt(*words, "build-db", out, "--targets", targets, env=_env(debug), timeout=120)
    assert result.returncode == 2, result.stderr
    assert not out.exists()
    return result


@pytest.mark.e2e
def test_a_usage_error_is_one_line_without_the_switch(tmp_path, broken_targets):
    for debug in (None, "0", ""):
        result = _build_db(tmp_path, broken_targets, debug=debug)
        lines = result.stderr.splitlines()
        assert len(lines) == 1, result.stderr
        assert lines[0].startswith("primopt: error: --targets: got ")
        assert "valid JSON (" in lines[0]
        assert "Traceback" not in result.stderr


@pytest.mark.e2e
@pytest.mark.parametrize("switch", ["env", "flag"])
def test_the_switch_shows_the_cause_and_a_traceback(tmp_path, broken_targets, switch):
    plain = _build_db(tmp_path, broken_targets).stderr.strip()
    if switch == "env":
        result = _build_db(tmp_path, broken_targets, debug="1")
    else:
        result = _build_db(tmp_path, broken_targets, "--debug")
    err = result.stderr
    assert err.startswith("Traceback (most recent call last):"), err
    # the cause, its own traceback, and the error it caused, chained by ``from err``
    assert "json.decoder.JSONDecodeError: Expecting value" in err
    assert "The above exception was the direct cause of the following exception" in err
    assert "primopt/tasks/grids.py" in err and "in read_targets" in err
    assert "primopt.errors.InputError: --targets: got " in err
    # the user's line is still there, last and unchanged
    assert err.splitlines()[-1] == plain


@pytest.mark.e2e
def test_the_switch_shows_the_cause_of_a_malformed_option():
    words = ["synthesize", "--q0", "0,abc", "--target", "0.3,0.1,0.2"]
    plain = primopt(*words, env=_env(None), timeout=60)
    assert plain.returncode == 2
    assert len(plain.stderr.splitlines()) == 1, plain.stderr
    assert plain.stderr.startswith("primopt synthesize: error: argument --q0: '0,abc' is not")
    result = primopt("--debug", *words, env=_env(None), timeout=60)
    assert result.returncode == 2
    assert "ValueError: could not convert string to float: 'abc'" in result.stderr
    assert "Traceback (most recent call last):" in result.stderr
    assert result.stderr.splitlines()[-1] == plain.stderr.strip()


@pytest.mark.e2e
def test_the_flag_after_the_command_word_is_not_the_switch(tmp_path, broken_targets):
    out = tmp_path / "out.h5"
    result = primopt("build-db", out, "--targets", broken_targets, "--debug", env=_env(None))
    assert result.returncode == 2
    assert len(result.stderr.splitlines()) == 1 and "unrecognized arguments: --debug" in (
        result.stderr
    )


def test_every_cause_dropped_says_why():
    """``raise ... from None`` only with a comment on the line before saying why."""
    silent = []
    for path in sorted(PACKAGE.rglob("*.py")):
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse("\n".join(lines))):
            if not (isinstance(node, ast.Raise) and isinstance(node.cause, ast.Constant)):
                continue
            if node.cause.value is None and not lines[node.lineno - 2].strip().startswith("#"):
                silent.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert not silent, f"causes dropped without a reason: {silent}"
