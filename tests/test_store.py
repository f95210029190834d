"""primopt.store: atomic commits, fsync before and after the rename, the one-writer lock.

Concurrent readers, killed writers and second writers are real processes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from primopt import store
from primopt.errors import DatabaseError, InputError


def python(code: str, *args: object) -> subprocess.Popen:
    """A Python process running ``code`` (dedented) with ``args`` in ``sys.argv[1:]``."""
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code), *map(str, args)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_line(process: subprocess.Popen, expected: str) -> None:
    """Wait for ``process`` to print ``expected`` (its first line)."""
    line = process.stdout.readline().strip()
    assert line == expected, (line, process.stderr.read() if process.poll() is not None else "")


# ------------------------------------------------------------------------------- names
def test_sibling_names() -> None:
    path = Path("out") / "db.h5"
    assert store.tmp_name(path) == Path("out") / "db.h5.tmp"
    assert store.lock_name(path) == Path("out") / "db.h5.lock"
    assert store.journal_dir(path) == Path("out") / "db.h5.journal"


# ------------------------------------------------------------------------------- atomic commit
def test_the_old_file_stays_until_the_block_ends(tmp_path: Path) -> None:
    path = tmp_path / "table.md"
    path.write_text("old")
    with store.atomic(path) as tmp:
        assert tmp == store.tmp_name(path)
        tmp.write_text("new, half")
        assert path.read_text() == "old"
        tmp.write_text("new, whole")
    assert path.read_text() == "new, whole"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.md"]


@pytest.mark.parametrize("error", [RuntimeError("disk full"), KeyboardInterrupt()])
@pytest.mark.parametrize("old", [None, "old"])
def test_a_failure_mid_write_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, error: BaseException, old: str | None
) -> None:
    path = tmp_path / "out.json"
    if old is not None:
        path.write_text(old)
    with pytest.raises(type(error)), store.atomic(path) as tmp:
        tmp.write_text('{"half": ')
        raise error
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if old is None else ["out.json"])
    assert old is None or path.read_text() == old


def test_a_block_that_writes_nothing_commits_nothing(tmp_path: Path) -> None:
    with pytest.raises(DatabaseError, match="nothing was written"):
        with store.atomic(tmp_path / "empty.csv"):
            pass
    assert list(tmp_path.iterdir()) == []


def test_no_replace_refuses_a_file_that_appeared_meanwhile(tmp_path: Path) -> None:
    path = tmp_path / "db.h5"
    with pytest.raises(DatabaseError, match="already exists"):
        with store.atomic(path, replace=False) as tmp:
            tmp.write_text("mine")
            path.write_text("theirs")  # another process got there first
    assert path.read_text() == "theirs"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db.h5"]
    assert store.write_text(tmp_path / "new.txt", "x", replace=False).read_text() == "x"


def test_fsync_of_the_file_before_the_rename_and_of_the_folder_after(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    events: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        real_fsync(fd)

    def replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        events.append(("rename", f"{Path(src).name} -> {Path(dst).name}"))
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    folder = tmp_path.resolve()
    store.write_text(tmp_path / "report.md", "# Table I\n")
    assert events == [
        ("fsync", str(folder / "report.md.tmp")),
        ("rename", "report.md.tmp -> report.md"),
        ("fsync", str(folder)),
    ]


WRITER = """
    import sys
    from primopt import store
    path, text = sys.argv[1], sys.argv[2]
    for i in range(int(sys.argv[3])):
        store.write_text(path, (text if i % 2 else text.lower()) * 200_000)
    print("done", flush=True)
"""


@pytest.mark.slow
def test_a_reader_never_sees_a_partial_file(tmp_path: Path) -> None:
    """A reader polling while another process rewrites 1.6 MB files sees whole files only."""
    path = tmp_path / "big.txt"
    store.write_text(path, "abcdefgh" * 200_000)
    seen: set[str] = set()
    writer = python(WRITER, path, "ABCDEFGH", 40)
    stop = threading.Event()

    def read() -> None:
        while not stop.is_set():
            text = path.read_text()
            seen.add(text[:8] if text == text[:8] * 200_000 else f"partial ({len(text)} chars)")

    reader = threading.Thread(target=read)
    reader.start()
    try:
        wait_line(writer, "done")
    finally:
        stop.set()
        reader.join()
        writer.wait(timeout=60)
    assert writer.returncode == 0, writer.stderr.read()
    assert seen <= {"abcdefgh", "ABCDEFGH"} and "ABCDEFGH" in seen, seen
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.txt"]


def test_a_killed_writer_leaves_the_old_file_and_its_leftover_is_overwritten(
    tmp_path: Path,
) -> None:
    path = tmp_path / "out.csv"
    store.write_text(path, "old\n")
    killed = python(
        """
        import sys, time
        from primopt import store
        with store.atomic(sys.argv[1]) as tmp:
            tmp.write_text("new, half")
            print("writing", flush=True)
            time.sleep(60)
        """,
        path,
    )
    wait_line(killed, "writing")
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=30)
    leftover = store.tmp_name(path)
    assert path.read_text() == "old\n" and leftover.read_text() == "new, half"
    # the module's promise: a .tmp is a crash's leftover, never read, replaced by the next write
    store.write_text(path, "new\n")
    assert path.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


# ------------------------------------------------------------------------------- one writer
HOLDER = """
    import sys
    from primopt import store
    with store.one_writer(sys.argv[1]):
        print("locked", flush=True)
        sys.stdin.read()
    print("released", flush=True)
"""


def test_a_second_writer_is_refused_at_once_and_admitted_after_release(tmp_path: Path) -> None:
    path = tmp_path / "db.h5"
    holder = python(HOLDER, path)
    try:
        wait_line(holder, "locked")
        assert store.lock_name(path).is_file()
        start = time.perf_counter()
        with pytest.raises(DatabaseError, match="another primopt process is writing it"):
            with store.one_writer(path):
                pytest.fail("two writers hold the lock")
        assert time.perf_counter() - start < 1.0  # refused, not waiting
        holder.stdin.close()
        wait_line(holder, "released")
    finally:
        holder.kill()
        holder.wait(timeout=30)
    assert not store.lock_name(path).exists()  # removed on release
    with store.one_writer(path) as locked:
        assert locked == path and store.lock_name(path).is_file()
    assert list(tmp_path.iterdir()) == []


def test_a_killed_writers_lock_file_does_not_block_the_next(tmp_path: Path) -> None:
    path = tmp_path / "out"
    holder = python(HOLDER, path)
    wait_line(holder, "locked")
    holder.send_signal(signal.SIGKILL)
    holder.wait(timeout=30)
    holder.stdin.close()
    assert store.lock_name(path).is_file()  # the leftover: the kernel released its flock
    with store.one_writer(path):
        second = python(HOLDER, path)
        second.stdin.close()
        assert second.wait(timeout=60) == 1
        assert "another primopt process is writing it" in second.stderr.read()
    assert not store.lock_name(path).exists()


def test_a_locked_folder_refuses_a_second_writer_process(tmp_path: Path) -> None:
    journal = store.journal_dir(tmp_path / "db.h5")
    fd = store.lock_folder(journal)
    try:
        assert journal.is_dir()
        second = python(
            """
            import sys
            from pathlib import Path
            from primopt import store
            from primopt.errors import DatabaseError
            try:
                store.lock_folder(Path(sys.argv[1]))
            except DatabaseError as error:
                print("refused:", error, flush=True)
            """,
            journal,
        )
        out, err = second.communicate(timeout=60)
        assert out.startswith("refused:") and "another writer has this database open" in out, err
    finally:
        os.close(fd)
    os.close(store.lock_folder(journal))  # free again once closed
    (tmp_path / "file").write_text("")
    with pytest.raises(DatabaseError, match="is not a folder"):
        store.lock_folder(tmp_path / "file")


# ------------------------------------------------------------------------------- outputs
def test_check_output_names_the_option_and_the_problem(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    assert store.check_output("OUT", tmp_path / "new.h5") == tmp_path / "new.h5"
    assert store.check_output("--out", tmp_path / "a" / "b", folder=True) == tmp_path / "a" / "b"
    cases = {
        (tmp_path / "missing" / "x.h5", False): "existing folder",
        (tmp_path / "file" / "x.h5", False): "is not a folder",
        (tmp_path, False): "a file name",
        (tmp_path / "file", True): "a folder (this is a file)",
    }
    for (path, folder), expected in cases.items():
        with pytest.raises(InputError, match="OUT") as error:
            store.check_output("OUT", path, folder=folder)
        assert expected in error.value.expected and error.value.value == str(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # checks create nothing


# ---------------------------------------------------------- outputs that are inputs, planted names
def test_an_output_that_is_an_input_by_name_inode_or_link_is_refused(tmp_path: Path) -> None:
    source = tmp_path / "r.json"
    source.write_text("[]")
    hard, soft, dangling = tmp_path / "hard.json", tmp_path / "soft.json", tmp_path / "d.json"
    os.link(source, hard)
    soft.symlink_to(source)
    dangling.symlink_to(tmp_path / "new.json")
    for out in (source, hard, soft, Path(os.path.relpath(source))):
        with pytest.raises(InputError, match="not an input of this command"):
            store.check_not_input("OUT", out, None, source)
    with pytest.raises(InputError, match="OUT"):  # the write would remove an input at OUT.tmp
        store.check_not_input("OUT", tmp_path / "x", store.tmp_name(tmp_path / "x"))
    (tmp_path / "x.tmp").write_text("an input")
    with pytest.raises(InputError):
        store.check_not_input("OUT", tmp_path / "x", tmp_path / "x.tmp")
    # new names, other files, options not given: accepted
    other = tmp_path / "other.json"
    other.write_text("[]")
    assert store.check_not_input("OUT", tmp_path / "new.csv", source, None) == tmp_path / "new.csv"
    store.check_not_input("OUT", other, source)
    with pytest.raises(InputError):  # a dangling link at the input's future name
        store.check_not_input("OUT", dangling, tmp_path / "new.json")
    assert source.read_text() == "[]"


def test_a_lock_name_that_is_not_a_regular_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "out.csv"
    os.mkfifo(store.lock_name(path))  # opening it must neither block nor be taken as a lock
    with pytest.raises(DatabaseError, match="not a regular file"):
        with store.one_writer(path):
            pass
    os.unlink(store.lock_name(path))
    os.mkdir(store.lock_name(path))
    with pytest.raises(DatabaseError, match="lock"):
        with store.one_writer(path):
            pass


def test_an_empty_temporary_is_never_committed_and_a_folder_at_its_name_is_refused(
    tmp_path: Path,
) -> None:
    path = tmp_path / "out.csv"
    with pytest.raises(DatabaseError, match="nothing was written"):
        with store.atomic(path) as tmp:
            assert tmp.is_file() and tmp.stat().st_size == 0  # created, exclusively, empty
    assert list(tmp_path.iterdir()) == []
    store.tmp_name(path).mkdir()
    with pytest.raises(DatabaseError, match="not a regular file"):
        store.write_text(path, "x")
    assert not path.exists()
