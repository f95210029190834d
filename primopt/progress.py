"""Progress of long jobs: a bar on a terminal, plain periodic lines otherwise, nothing if quiet.

A log file or a CI console gets one line every ``every_s`` seconds (and at the end) instead of
the carriage-return redraws of a progress bar. A failure is one line of its own
(:meth:`Progress.fail`), shown also when quiet: ``--quiet`` never hides a failure.
May use: tqdm, the standard library.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Counts finished units of a job and shows them (a context manager).

    Parameters
    ----------
    total
        Units planned.
    initial
        Units already done (a resumed job).
    unit
        Name of a unit, e.g. ``movement``.
    desc
        What the job is, e.g. ``build-db out/paper.h5``.
    enabled
        False: show nothing (``--quiet``).
    stream
        Where to show it (default stderr); a bar only if it is a terminal.
    every_s
        Seconds between plain lines.
    """

    def __init__(
        self,
        total: int,
        *,
        initial: int = 0,
        unit: str = "item",
        desc: str = "",
        enabled: bool = True,
        stream: TextIO | None = None,
        every_s: float = 10.0,
    ) -> None:
        self.total, self.done, self.unit, self.desc = total, initial, unit, desc
        self.stream = stream or sys.stderr
        self.every_s, self.notes = every_s, ""
        self.enabled = enabled
        self._bar = None
        self._last = time.monotonic()
        if enabled and _is_terminal(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(
                total=total,
                initial=initial,
                unit=unit,
                desc=desc or None,
                file=self.stream,
                dynamic_ncols=True,
            )

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update(self, n: int = 1, **notes: object) -> None:
        """``n`` more units done; ``notes`` (e.g. ``failed=2``) are shown beside the count."""
        self.done += n
        self.notes = ", ".join(f"{k} {v}" for k, v in notes.items())
        if self._bar is not None:
            if notes:
                self._bar.set_postfix(notes, refresh=False)
            self._bar.update(n)
        elif self.enabled and time.monotonic() - self._last >= self.every_s:
            self._line()

    def fail(self, message: str) -> None:
        """Show one line about a failed unit, also when quiet (above the bar on a terminal)."""
        if self._bar is not None:
            self._bar.write(message, file=self.stream)
        else:
            print(message, file=self.stream, flush=True)

    def close(self) -> None:
        """End the display (a last plain line when not on a terminal)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self.enabled and self.done:
            self._line()
            self.enabled = False

    def _line(self) -> None:
        self._last = time.monotonic()
        head = f"{self.desc}: " if self.desc else ""
        tail = f" ({self.notes})" if self.notes else ""
        print(f"{head}{self.done}/{self.total} {self.unit}s{tail}", file=self.stream, flush=True)


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
