"""Progress of long jobs: plain lines when not on a terminal, a bar on one, silence if quiet."""

from __future__ import annotations

import io

from primopt.progress import Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_off_a_terminal_no_redraws():
    out = io.StringIO()
    with Progress(5, unit="movement", desc="build-db x.h5", stream=out, every_s=0.0) as p:
        for i in range(5):
            p.update(1, failed=i)
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert lines[0] == "build-db x.h5: 1/5 movements (failed 0)"
    assert lines[-1] == "build-db x.h5: 5/5 movements (failed 4)"


def test_lines_are_periodic():
    out = io.StringIO()
    with Progress(1000, stream=out, every_s=3600.0) as p:
        for _ in range(1000):
            p.update(1)
    assert out.getvalue().splitlines() == ["1000/1000 items"]  # only the closing line


def test_quiet_shows_nothing_and_a_terminal_gets_a_bar():
    out = io.StringIO()
    with Progress(3, stream=out, enabled=False) as p:
        p.update(3)
    assert out.getvalue() == ""
    tty = Terminal()
    with Progress(3, stream=tty, unit="trial") as p:
        p.update(3)
    assert "\r" in tty.getvalue() and "3/3" in tty.getvalue()  # tqdm's redraws
