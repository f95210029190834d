"""Run the ``primopt`` command in a subprocess, as a user would: the tests' one way to call it."""

from __future__ import annotations

import os
import subprocess
import sys

#: Set (to the test's id) by ``conftest.tier_guard`` while a test not marked ``e2e`` runs.
NOT_E2E = "PRIMOPT_TEST_NOT_E2E"


def primopt(*args: object, timeout: float = 600, **kwargs: object) -> subprocess.CompletedProcess:
    """``primopt ARGS`` (each argument ``str()``-ed), its output captured as text.

    ``timeout`` (s) guards against a hang; ``kwargs`` go to :func:`subprocess.run` (``env``).
    A test not marked ``e2e`` that calls it fails: the fast tier never runs the command.
    """
    if os.environ.get(NOT_E2E):
        raise AssertionError(f"{os.environ[NOT_E2E]} runs the primopt command: mark it e2e")
    return subprocess.run(
        [sys.executable, "-m", "primopt.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        **kwargs,
    )
