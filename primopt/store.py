"""Durable files: atomic commits and the one-writer lock, for every file primopt writes.

A file ``PATH`` is never written in place. It is written under its temporary sibling
``PATH.tmp`` (:func:`tmp_name`), flushed to disk, renamed onto ``PATH`` and the rename is
made durable by flushing the folder (:func:`commit_file`, :func:`atomic`): a reader or a
kill at any moment sees the old file, or no file, or the whole new one, never half of one.
Files ending in ``.tmp`` are leftovers of a crash and are never read.

One writer per output: :func:`one_writer` holds an exclusive ``flock`` on ``PATH.lock``
while a command writes ``PATH`` (a file or a folder); a second writer is refused at once with
a one-line error instead of mixing its output with the first one's. The lock file is removed
on release. :func:`lock_folder` locks a folder itself (the journal of a database).

Shared folders (like ``/tmp``): another user may plant names beside an output. The temporary
file is created exclusively (``O_CREAT | O_EXCL | O_NOFOLLOW``, :func:`temporary`): a link
or another user's file at ``PATH.tmp`` is refused, never followed nor replaced (only this
user's own leftover of a crash is). The lock file is opened with ``O_NOFOLLOW`` and must be
a regular file; a journal folder must be a real folder (not a link) of this user or root.
:func:`check_not_input` refuses an output that is one of the command's inputs.

The disk refusing a write (full, a file-size limit under ``ulimit -f``, a quota, an I/O
error) is a :class:`~primopt.errors.WriteError` naming the output, its temporary file
removed (:func:`atomic`, :func:`disk_errors`). Python ignores ``SIGXFSZ``, so a write over
the file-size limit fails with ``EFBIG`` instead of killing the process.

This module is infrastructure: it knows nothing of HDF5 or of primopt's file schemas.
May use: the standard library (POSIX ``fcntl``) and :mod:`primopt.errors` only.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from primopt.errors import DatabaseError, InputError, WriteError


def fsync(path: Path) -> None:
    """Flush ``path`` (a file or a folder) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _named(path: Path) -> Path:
    """``path`` with a last name to put a suffix on (``.`` or ``..``: the folder's own)."""
    path = Path(path)
    if path.name and path.name != "..":
        return path
    named = Path(os.path.abspath(path))
    if not named.name:
        raise InputError("path", str(path), "a file or folder with a name (not /)")
    return named


def tmp_name(path: Path) -> Path:
    """Return the temporary name ``path`` is written under before its atomic rename."""
    path = _named(path)
    return path.with_name(path.name + ".tmp")


def journal_dir(path: Path) -> Path:
    """Return the journal folder of ``path`` (a database's not yet merged movements)."""
    path = _named(path)
    return path.with_name(path.name + ".journal")


def lock_name(path: Path) -> Path:
    """Return the lock file held while ``path`` is being written."""
    path = _named(path)
    return path.with_name(path.name + ".lock")


#: Flags of an exclusive creation that never follows a link at the name.
_EXCLUSIVE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC


def _foreign(path: Path) -> str | None:
    """What ``path`` is when it is not this user's own regular file (None when it is)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(st.st_mode):
        return "a symbolic link"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if st.st_uid != os.geteuid():
        return f"another user's file (uid {st.st_uid})"
    return None


def temporary(path: str | os.PathLike[str]) -> Path:
    """Create ``path``'s temporary sibling exclusively (empty, this user's) and return it.

    A leftover of this user's own crash is removed first; anything else at the name (a link,
    another user's file, a folder) is refused with a :class:`DatabaseError`, never followed.
    """
    tmp = tmp_name(Path(path))
    for _ in range(2):
        try:
            os.close(os.open(tmp, _EXCLUSIVE, 0o666))
            return tmp
        except FileExistsError:
            what = _foreign(tmp)
            if what is not None:
                # no cause to keep: what is at the name is the whole story
                raise DatabaseError(
                    f"{tmp}: is {what}; not followed, nothing written (remove it or pick "
                    "another name)"
                ) from None
            tmp.unlink(missing_ok=True)  # this user's leftover of a crash
    raise DatabaseError(f"{tmp}: created again by another process meanwhile; nothing written")


def remove_leftover(path: str | os.PathLike[str]) -> None:
    """Remove ``path``'s temporary sibling if it is this user's leftover (else leave it)."""
    tmp = tmp_name(Path(path))
    if _foreign(tmp) is None:
        tmp.unlink(missing_ok=True)


def commit_file(tmp: Path, path: Path, *, replace: bool = True) -> None:
    """Make ``tmp`` durable, rename it atomically onto ``path`` and make the rename durable.

    With ``replace=False`` an existing ``path`` is never overwritten: the commit is a hard
    link (which fails on an existing name) followed by removing ``tmp``, and a
    :class:`DatabaseError` names the file that appeared meanwhile.
    """
    fsync(tmp)
    if replace:
        os.replace(tmp, path)
    else:
        try:
            os.link(tmp, path)
        except FileExistsError:
            tmp.unlink(missing_ok=True)
            # no cause to keep: the race lost is the whole story
            raise DatabaseError(
                f"{path}: already exists (written meanwhile); not overwritten"
            ) from None
        tmp.unlink()
    fsync(path.parent)


#: ``errno`` values of a disk that refuses a write (not a bad name or a missing folder).
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EIO, errno.EROFS})


def is_disk_error(error: BaseException) -> bool:
    """Whether ``error`` is the disk refusing a write (full, file-size limit, quota, I/O)."""
    return isinstance(error, OSError) and error.errno in DISK_ERRNOS


@contextmanager
def disk_errors(path: str | os.PathLike[str]) -> Iterator[None]:
    """Turn the disk refusing a write inside the block into a :class:`WriteError`.

    The error names ``path`` (the output, not its temporary name).
    """
    try:
        yield
    except OSError as error:
        if not is_disk_error(error):
            raise
        raise WriteError(path, error.strerror or str(error)) from error


@contextmanager
def atomic(path: str | os.PathLike[str], *, replace: bool = True) -> Iterator[Path]:
    """Yield the temporary name to write ``path`` under; commit it when the block ends.

    The temporary file exists (empty, created exclusively by :func:`temporary`) when the
    block starts; the block writes it by name. A block that leaves it empty wrote nothing:
    no empty file is ever committed (:class:`DatabaseError`). On any error (or interruption)
    inside the block the temporary file is removed and ``path`` is left as it was; the disk
    refusing a write (inside the block or at the commit) is a :class:`WriteError` naming
    ``path``.
    """
    path = Path(path)
    tmp = temporary(path)
    try:
        with disk_errors(path):
            yield tmp
            if not tmp.is_file() or tmp.stat().st_size == 0:
                raise DatabaseError(f"{path}: nothing was written")
            commit_file(tmp, path, replace=replace)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | os.PathLike[str], text: str, *, replace: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return ``path``."""
    return write_bytes(path, text.encode("utf-8"), replace=replace)


def write_bytes(
    path: str | os.PathLike[str], data: bytes | memoryview, *, replace: bool = True
) -> Path:
    """Write ``data`` to ``path`` atomically; return ``path``.

    The bytes are written by plain ``os.write`` calls: a disk that refuses them is one
    :class:`WriteError` (no library between primopt and the file to fail half-way).
    """
    path = Path(path)
    with atomic(path, replace=replace) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        try:
            view = memoryview(data).cast("B")
            while view:
                view = view[os.write(fd, view) :]
        finally:
            os.close(fd)
    return path


def check_output(name: str, path: str | os.PathLike[str], *, folder: bool = False) -> Path:
    """Check, before any work, that ``path`` can be created: its parent is a writable folder.

    ``folder``: ``path`` is an output folder (created with its parents when missing, so the
    first existing ancestor must be writable; an existing ``path`` must be a folder).
    Raises :class:`InputError` naming the option ``name``, the path and what was expected.
    """
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise InputError(name, str(path), "a folder (this is a file)")
    parent = path if folder else path.parent
    while folder and not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.exists():
        raise InputError(name, str(path), f"a path in an existing folder ({parent} is missing)")
    if not parent.is_dir():
        raise InputError(name, str(path), f"a path in a folder ({parent} is not a folder)")
    if not _writable(parent):
        raise InputError(name, str(path), f"a path in a writable folder ({parent} is read-only)")
    if not folder and path.is_dir():
        raise InputError(name, str(path), "a file name (this is a folder)")
    return path


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file (same inode, or a link to it)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one is missing: a dangling link may still point at the other's name
        return os.path.realpath(a) == os.path.realpath(b)


def check_not_input(
    name: str, path: str | os.PathLike[str], *inputs: str | os.PathLike[str] | None
) -> Path:
    """Refuse, before any work, an output ``path`` that is one of the command's ``inputs``.

    The same file, a hard link to it (same inode) or a symbolic link to it are refused, and
    so is an input at the output's temporary or lock name (the write would remove it).
    ``None`` inputs (options not given) are skipped. Raises :class:`InputError` naming the
    option ``name``.
    """
    path = Path(path)
    for source in inputs:
        if source is None:
            continue
        source = Path(source)
        for own in (path, tmp_name(path), lock_name(path)):
            if _same_file(own, source):
                raise InputError(
                    name, str(path), f"a file that is not an input of this command ({source})"
                )
    return path


def check_folder_not_input(
    name: str, folder: str | os.PathLike[str], *inputs: str | os.PathLike[str] | None
) -> Path:
    """Refuse, before any work, an output ``folder`` that is, holds or lies in an input.

    Links are resolved: an output folder that is one of the ``inputs`` (a file or a folder),
    that contains one (its files could be replaced by the outputs) or that lies inside an
    input folder (a dataset is never written into) is an :class:`InputError` naming the option
    ``name``. ``None`` inputs are skipped.
    """
    folder = Path(folder)
    out = Path(os.path.realpath(folder))
    for source in inputs:
        if source is None:
            continue
        real = Path(os.path.realpath(source))
        if real == out or out in real.parents or (real.is_dir() and real in out.parents):
            raise InputError(
                name,
                str(folder),
                f"a folder apart from the inputs of this command ({source} is, or is in, or "
                "holds it)",
            )
    return folder


def _writable(folder: Path) -> bool:
    """Whether a file can be created in ``folder``: tried, not guessed from its mode bits.

    (``os.access`` says yes to root even where the file system refuses every write.)
    """
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".primopt-probe-")
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def check_folder(folder: Path, what: str = "this database") -> os.stat_result:
    """Check that ``folder`` is a real folder (not a link) of this user or root; return its stat.

    Raises :class:`DatabaseError` otherwise (another user's folder could hold planted
    entries, a link would send the entries elsewhere).
    """
    st = os.lstat(folder)
    if stat.S_ISLNK(st.st_mode):
        raise DatabaseError(
            f"{folder}: is a symbolic link, expected the journal/lock folder of {what}; "
            "not followed"
        )
    if not stat.S_ISDIR(st.st_mode):
        raise DatabaseError(
            f"{folder}: is not a folder, expected the journal/lock folder of {what}"
        )
    if st.st_uid not in (os.geteuid(), 0):
        raise DatabaseError(
            f"{folder}: is owned by uid {st.st_uid}, not by this user ({os.geteuid()}) or "
            f"root; not used as the journal/lock folder of {what}"
        )
    return st


def lock_folder(folder: Path, what: str = "this database") -> int:
    """Create ``folder`` if needed and lock it for this writer; return the lock descriptor.

    Release with ``os.close``. Raises :class:`DatabaseError` if another writer holds it.
    """
    try:
        folder.mkdir()
    except FileExistsError:
        pass
    st = check_folder(folder, what)
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
    if (os.fstat(fd).st_dev, os.fstat(fd).st_ino) != (st.st_dev, st.st_ino):
        os.close(fd)
        raise DatabaseError(f"{folder}: was replaced while being opened; not used")
    _lock_or_refuse(fd, f"{folder}: another writer has {what} open")
    return fd


def _lock_or_refuse(fd: int, message: str) -> None:
    """Take the exclusive lock on ``fd`` at once, else close it and refuse with ``message``."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        # no cause to keep: a held lock is the whole story
        raise DatabaseError(message) from None


@contextmanager
def one_writer(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the exclusive lock on ``PATH.lock`` while the block writes ``path``.

    Refuses at once (:class:`DatabaseError`) when another process holds it. The lock file
    is removed on release; a lock file that was replaced while waiting is retried, so two
    writers never hold locks on two different files of the same name.
    """
    path = Path(path)
    name = lock_name(path)
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    while True:
        try:
            fd = os.open(name, flags, 0o600)
        except OSError as err:
            what = _foreign(name) or err.strerror
            raise DatabaseError(f"{name}: is {what}; not followed, {path} not written") from err
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise DatabaseError(f"{name}: is not a regular file; {path} not written")
        _lock_or_refuse(
            fd,
            f"{path}: another primopt process is writing it (lock {name.name}); "
            "wait for it or pick another name",
        )
        try:
            same = os.stat(name).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder removed the file before we locked it: lock the new one
    try:
        yield path
    finally:
        name.unlink(missing_ok=True)
        os.close(fd)
