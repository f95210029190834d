"""Run the ``primopt`` command in a subprocess, as a user would: the tests' one way to call it."""

from __future__ import annotations

import subprocess
import sys


def primopt(*args: object, timeout: float = 600, **kwargs: object) -> subprocess.CompletedProcess:
    """``primopt ARGS`` (each argument ``str()``-ed), its output captured as text.

    ``timeout`` (s) guards against a hang; ``kwargs`` go to :func:`subprocess.run` (``env``).
    """
    return subprocess.run(
        [sys.executable, "-m", "primopt.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        **kwargs,
    )
