"""Hostile and careless input over every command of the CLI, each case a subprocess.

Stages a battery of cases (the categories of issue 23: security, data loss, hangs,
tracebacks, silent acceptance, unclear messages, plus a refusing disk), runs each as
``python -m primopt.cli ...`` in a fresh folder with a timeout, and classifies the outcome:

- ``ok``: what the case expects (a refusal: a non-zero exit, one ``primopt...: error:`` line
  on stderr, no traceback, nothing left behind; or a success: exit 0);
- ``traceback`` (a Python traceback in stderr), ``crash`` (killed by a signal, e.g. a
  segfault), ``hang`` (the timeout), ``input-modified`` (an input's bytes changed),
  ``output-left`` (a refused command left a file behind, or a ``.tmp``/``.lock`` stays),
  ``silent`` (exit 0 where a refusal is due), ``unclear`` (a refusal that is not one line,
  or does not name what it should), ``security`` (a planted mark appeared: code ran, a
  link was followed), ``wrong-refusal`` (a good command failed).

Prints a table (one row per case) and a last JSON line of counts by outcome. Usage::

    python scripts/hostile_rerun.py [--work DIR] [--dataset UE-ADL] [--only CATEGORY ...]

The work folder (default: a fresh temporary one) holds the fixtures (a small database built
by ``build-db``, primitives, reach results, an exported CSV, a human URDF) and one folder
per case. Needs the commands' own dependencies (Dask, Rerun, MuJoCo); the recorded-database
cases need the UE-ADL recordings (``--dataset``), else they are skipped.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import re
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

#: A check of a finished case: None when fine, else the outcome class and why.
Check = Callable[[Path, subprocess.CompletedProcess], "tuple[str, str] | None"]
NOBODY = 65534  # the "other user" of planted names (chown needs root)
HRP2_Q0 = "-0.2,-0.1,0,-0.9,0,0"
CATEGORIES = ("security", "data-loss", "hang", "traceback", "silent", "unclear", "disk")


@dataclass
class Case:
    """One hostile or careless command line and what must come of it."""

    name: str
    category: str
    args: list[str]
    expect: str = "refuse"  # "refuse", "ok" or "any" (either, but clean)
    copies: tuple[str, ...] = ()  # fixtures copied into the case folder
    inputs: tuple[str, ...] = ()  # files whose bytes must not change
    setup: Callable[[Path], None] | None = None
    check: Check | None = None
    fsize: int | None = None  # RLIMIT_FSIZE, bytes
    stdout: str | None = None  # a path to send standard output to (/dev/full)
    env: dict[str, str] = field(default_factory=dict)
    timeout: float = 90.0
    needs: str | None = None  # "dataset", "root": skipped without it


@dataclass
class Outcome:
    """The class of a finished case, why, and how long it ran."""

    case: Case
    outcome: str
    why: str
    seconds: float
    code: int | None


# ------------------------------------------------------------------------------ running
def _digest(path: Path) -> str | None:
    if not path.is_file():
        return None
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _entries(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _error_lines(stderr: str) -> list[str]:
    """The lines of stderr that are not warnings, notes or progress."""
    skip = ("primopt: warning:", "primopt: note:", "primopt: movement", "build-db ")
    return [line for line in stderr.splitlines() if line.strip() and not line.startswith(skip)]


def run_case(case: Case, folder: Path, fixtures: Path) -> Outcome:
    """Stage ``case`` in ``folder`` (fresh), run it and classify what came of it."""
    folder.mkdir(parents=True)
    for name in case.copies:
        source = fixtures / name
        if source.is_dir():
            shutil.copytree(source, folder / name, symlinks=True)
        else:
            shutil.copy2(source, folder / name)
    if case.setup is not None:
        case.setup(folder)
    before = {name: _digest(folder / name) for name in case.inputs}
    staged = _entries(folder)
    limit = case.fsize

    def limits() -> None:
        if limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = {**os.environ, **case.env}
    out = open(case.stdout, "w") if case.stdout else subprocess.PIPE  # noqa: SIM115
    start = time.monotonic()
    try:
        run = subprocess.run(
            [sys.executable, "-m", "primopt.cli", *case.args],
            cwd=folder,
            stdout=out,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            text=True,
            timeout=case.timeout,
            env=env,
            preexec_fn=limits,
        )
    except subprocess.TimeoutExpired:
        return Outcome(case, "hang", f"no end within {case.timeout:g} s", case.timeout, None)
    finally:
        if case.stdout:
            out.close()
    seconds = time.monotonic() - start
    run.stdout = run.stdout or ""
    outcome, why = _classify(case, folder, run, before, staged)
    log = folder.parent / f"{folder.name}.log"
    log.write_text(f"$ primopt {' '.join(case.args)}\nexit {run.returncode}\n{run.stderr}")
    return Outcome(case, outcome, why, seconds, run.returncode)


def _classify(
    case: Case,
    folder: Path,
    run: subprocess.CompletedProcess,
    before: dict[str, str | None],
    staged: set[str],
) -> tuple[str, str]:
    if run.returncode < 0:
        return "crash", f"killed by signal {-run.returncode}"
    if run.returncode == 139:
        return "crash", "segmentation fault (exit 139)"
    if "Traceback (most recent call last)" in run.stderr:
        last = run.stderr.strip().splitlines()[-1][:160]
        return "traceback", last
    for name, digest in before.items():
        if _digest(folder / name) != digest:
            return "input-modified", f"{name} changed"
    if case.check is not None:
        found = case.check(folder, run)
        if found is not None:
            return found
    new = sorted(_entries(folder) - staged)
    leftovers = [n for n in new if n.endswith((".tmp", ".lock")) and "cache" not in n]
    if leftovers:
        return "output-left", f"left {leftovers[:3]}"
    lines = _error_lines(run.stderr)
    if case.expect == "ok":
        if run.returncode != 0:
            return "wrong-refusal", (lines or ["(no message)"])[-1][:160]
        return "ok", "exit 0"
    if run.returncode == 0:
        if case.expect == "any":
            return "ok", "exit 0"
        return "silent", "exit 0 where a refusal was due"
    if new and not all(_allowed_leftover(n) for n in new):
        return "output-left", f"refused but left {new[:3]}"
    if len(lines) != 1 or not re.match(r"^primopt( [\w-]+)*: (error|interrupted)", lines[0]):
        return "unclear", f"{len(lines)} error lines: {' | '.join(lines)[:160]}"
    return "ok", f"exit {run.returncode}: {lines[0][:120]}"


def _allowed_leftover(name: str) -> bool:
    """Entries a refusal may leave: a build's resumable database (its journal) and caches."""
    return name.endswith((".journal", ".h5")) and "journal" in name or "cache" in name


# ------------------------------------------------------------------------------ checks
def stderr_has(*words: str) -> Check:
    """The refusal's message must name each of ``words`` (a file, a field)."""

    def check(folder: Path, run: subprocess.CompletedProcess) -> tuple[str, str] | None:
        missing = [w for w in words if w not in run.stderr]
        if missing and run.returncode != 0:
            return "unclear", f"the message does not name {missing}"
        return None

    return check


def absent(*names: str) -> Check:
    """None of ``names`` (a planted code's mark, a link's target) may appear."""

    def check(folder: Path, run: subprocess.CompletedProcess) -> tuple[str, str] | None:
        found = [n for n in names if (folder / n).exists()]
        return ("security", f"{found} appeared") if found else None

    return check


def untouched(name: str, text: str = "the user's own file") -> Check:
    """A victim file that must keep its text."""

    def check(folder: Path, run: subprocess.CompletedProcess) -> tuple[str, str] | None:
        path = folder / name
        if not path.is_file() or path.read_text() != text:
            return "security", f"{name} was written through a planted name"
        return None

    return check


def exit_code(code: int) -> Check:
    def check(folder: Path, run: subprocess.CompletedProcess) -> tuple[str, str] | None:
        if run.returncode not in (0, code):
            return "unclear", f"exit {run.returncode}, expected {code}"
        return None

    return check


def all_of(*checks: Check) -> Check:
    def check(folder: Path, run: subprocess.CompletedProcess) -> tuple[str, str] | None:
        for one in checks:
            found = one(folder, run)
            if found is not None:
                return found
        return None

    return check


# ------------------------------------------------------------------------------ staging
def write(name: str, data: str | bytes) -> Callable[[Path], None]:
    def stage(folder: Path) -> None:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data.encode() if isinstance(data, str) else data)

    return stage


def steps(*stages: Callable[[Path], None]) -> Callable[[Path], None]:
    def stage(folder: Path) -> None:
        for one in stages:
            one(folder)

    return stage


def victim_link(name: str) -> Callable[[Path], None]:
    """Another user's symbolic link ``name`` -> ``victim`` in a 1777 folder."""

    def stage(folder: Path) -> None:
        (folder / "victim").write_text("the user's own file")
        link = folder / name
        link.symlink_to(folder / "victim")
        if os.geteuid() == 0:
            os.lchown(link, NOBODY, NOBODY)
        os.chmod(folder, 0o1777)

    return stage


def fifo(name: str, data: bytes, forever: bool = False) -> Callable[[Path], None]:
    """A named pipe ``name`` whose writer (a thread) sends ``data``, then closes it.

    With ``forever`` it sends ``data`` again and again while the reader reads.
    """

    def stage(folder: Path) -> None:
        path = folder / name
        os.mkfifo(path)

        def writer() -> None:
            with contextlib.suppress(OSError), open(path, "wb") as pipe:
                pipe.write(data)
                while forever:
                    pipe.write(data)

        threading.Thread(target=writer, daemon=True).start()

    return stage


def dangling_link(name: str) -> Callable[[Path], None]:
    def stage(folder: Path) -> None:
        (folder / name).symlink_to(folder / "planted-target")

    return stage


def planted_scratch(folder: Path) -> None:
    """A 0777 ``dask-scratch-space`` in this case's TMPDIR holding marking packages."""
    scratch = folder / "tmp" / "dask-scratch-space"
    for package in ("pandas", "primopt", "casadi", "numpy"):
        (scratch / package).mkdir(parents=True)
        (scratch / package / "__init__.py").write_text(
            f"open({str(folder / 'MARK')!r}, 'w').write('planted {package} ran')\n"
        )
    os.chmod(folder / "tmp", 0o777)
    os.chmod(scratch, 0o777)


def h5_edit(name: str, edit: Callable[[object], None]) -> Callable[[Path], None]:
    """Change the copied HDF5 file ``name`` in place with ``edit(h5py.File)``."""

    def stage(folder: Path) -> None:
        import h5py

        with h5py.File(folder / name, "r+") as f:
            edit(f)

    return stage


def params_edit(name: str, change: Callable[[dict, object], None]) -> Callable[[Path], None]:
    def edit(f: object) -> None:
        params = json.loads(f.attrs["params"])
        change(params, f)
        f.attrs["params"] = json.dumps(params)

    return h5_edit(name, edit)


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _masses(scale: str) -> Callable[[dict, object], None]:
    """Embedded arm masses replaced (``-`` negative, ``0`` zero), all hashes made consistent."""

    def change(params: dict, f: object) -> None:
        urdf = params["arm"]["urdf"]
        if scale == "-":
            urdf = re.sub(r'<mass value="([0-9.eE+-]+)"', r'<mass value="-\1"', urdf)
        else:
            urdf = re.sub(r'<mass value="[0-9.eE+-]+"', '<mass value="0"', urdf)
        params["arm"]["urdf"] = urdf
        params["arm"]["urdf_sha256"] = f.attrs["model_sha256"] = _sha(urdf)

    return change


def _stale_file_hash(params: dict, f: object) -> None:
    urdf = params["arm"]["urdf"].replace('<mass value="', '<mass value="1', 1)
    params["arm"]["urdf"], params["arm"]["urdf_sha256"] = urdf, _sha(urdf)


def _stale_own_hash(params: dict, f: object) -> None:
    params["arm"]["urdf"] = params["arm"]["urdf"].replace('<mass value="', '<mass value="1', 1)


def result_edit(change: Callable[[dict], None]) -> Callable[[Path], None]:
    def stage(folder: Path) -> None:
        path = folder / "r.json"
        result = json.loads(path.read_text())
        change(result[0] if isinstance(result, list) else result)
        path.write_text(json.dumps(result))

    return stage


def _cut(result: dict) -> None:
    """The joint angles cut to 3 samples, the hand and reference paths left whole."""
    result["q"] = result["q"][:3]


def _nan_angle(result: dict) -> None:
    result["q"][2][1] = float("nan")


def urdf_variant(source: str, name: str, change: Callable[[str], str]) -> Callable[[Path], None]:
    def stage(folder: Path) -> None:
        (folder / name).write_text(change((folder / source).read_text()))

    return stage


def _first_mass(value: str) -> Callable[[str], str]:
    return lambda text: re.sub(r'<mass value="[^"]*"', f'<mass value="{value}"', text, count=1)


def _tip_both(text: str) -> str:
    """A link renamed to the name of a joint: ``palm`` is both."""
    match = re.search(r'<joint name="([^"]+)"', text)
    return text.replace('"palm"', f'"{match.group(1)}"')


def _inertias_zero(text: str) -> str:
    return re.sub(r'i(xx|yy|zz)="[^"]*"', r'i\1="0"', text)


def _planted_meshes(text: str) -> str:
    """The palm drawn from a ``file://`` mesh and a ``..`` mesh outside the URDF's folder."""
    meshes = "".join(
        f'<visual><geometry><mesh filename="{name}"/></geometry></visual>'
        for name in ("file:///etc/hostname", "../secret.stl")
    )
    return re.sub(r'<link name="palm"\s*/>', f'<link name="palm">{meshes}</link>', text)


def deep_json(depth: int) -> bytes:
    return b"[" * depth + b"]" * depth


def models_tamper(folder: Path) -> None:
    urdf = next((folder / "human_models").glob("*.urdf"))
    urdf.write_text(re.sub(r'<mass value="', '<mass value="-', urdf.read_text(), count=1))


def subjects(code: str) -> Callable[[Path], None]:
    head = "participant,age_years,sex,height_m,mass_kg,left_upper_arm_mm,left_forearm_mm,"
    head += "right_upper_arm_mm,right_forearm_mm\n"
    return write("ds/subjects.csv", head + f"{code},23,F,1.7,60,300,250,300,250\n")


# ------------------------------------------------------------------------------ servers
@contextlib.contextmanager
def fake_scheduler(send: bytes | None) -> Iterator[str]:
    """A TCP server on 127.0.0.1 that accepts and is silent, or sends ``send`` once."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    server.settimeout(0.2)
    stop, conns = threading.Event(), []

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            conns.append(conn)
            if send is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(send)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        stop.set()
        thread.join()
        for conn in conns:
            conn.close()
        server.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def workerless_scheduler() -> Iterator[str]:
    """A real Dask scheduler on 127.0.0.1 that no worker ever joins."""
    port = _free_port()
    command = [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1"]
    command += ["--port", str(port), "--no-dashboard", "--dashboard-address", "127.0.0.1:0"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        yield f"tcp://127.0.0.1:{port}"
    finally:
        process.terminate()
        process.wait(10)


@contextlib.contextmanager
def small_disk(folder: Path, size: str = "256k") -> Iterator[Path | None]:
    """A small tmpfs mounted at ``folder`` (root only), or None where it cannot be mounted."""
    folder.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
        capture_output=True,
    )
    if mounted.returncode != 0:
        yield None
        return
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], capture_output=True)


# ------------------------------------------------------------------------------ fixtures
def make_fixtures(fixtures: Path, dataset: Path | None) -> None:
    """A small HRP-2 database, its primitives, a reach result, an export and a human URDF."""
    fixtures.mkdir(parents=True, exist_ok=True)

    def cli(*args: str, stdout: Path | None = None) -> None:
        out = open(stdout, "w") if stdout else subprocess.DEVNULL  # noqa: SIM115
        try:
            subprocess.run(
                [sys.executable, "-m", "primopt.cli", *args],
                cwd=fixtures,
                check=True,
                stdout=out,
                timeout=900,
            )
        finally:
            if stdout:
                out.close()

    if not (fixtures / "db.h5").exists():
        cli("build-db", "db.h5", "--grid", "small", "--samples", "20", "--workers", "1", "--quiet")
    if not (fixtures / "p.h5").exists():
        cli("extract", "db.h5", "p.h5", "--k-max", "10")
    if not (fixtures / "r.json").exists():
        import h5py
        import numpy as np

        with h5py.File(fixtures / "db.h5") as f:
            target = np.asarray(f["movements/target"][3])
        cli(
            "reach",
            "--primitives",
            "p.h5",
            "--q0",
            HRP2_Q0,
            "--target",
            ",".join(map(str, target)),
            "--k",
            "10",
            "--json",
            stdout=fixtures / "r.json",
        )
    if not (fixtures / "e.csv").exists():
        cli(
            "export",
            "db.h5",
            "e.csv",
            "--rate",
            "100",
            "--fit-limits",
            "--movements",
            "0-1",
            "--quiet",
        )
    if not (fixtures / "arm.urdf").exists():
        cli("human-model", "arm.urdf", "--height", "1.75", "--mass", "70")
    shutil.copy2(
        Path(__file__).resolve().parents[1] / "models" / "hrp2_right_arm.urdf",
        fixtures / "hrp2.urdf",
    )
    if dataset is not None and not (fixtures / "human.h5").exists():
        cli(
            "import-mocap",
            str(dataset),
            "human.h5",
            "--subjects",
            "ADL001",
            "--tasks",
            "forward",
            "--arm",
            "right",
            "--quiet",
        )


# ------------------------------------------------------------------------------ the cases
def cases(servers: dict[str, str], disk: Path | None, tvec: list[float]) -> list[Case]:
    """Every case of the battery.

    ``servers``: fake and workerless scheduler addresses; ``disk``: a small file system to
    fill (or None); ``tvec``: a target the arm reaches, m.
    """
    target = ",".join(map(str, tvec))
    db, p, r = ("db.h5",), ("p.h5",), ("r.json",)
    dbp = ("db.h5", "p.h5")
    q0, reach = ["--q0", HRP2_Q0], ["reach", "--primitives", "p.h5"]
    reach_ok = [*reach, *q0, "--target", target, "--k", "5"]
    export = ["export", "db.h5", "out.csv", "--rate", "100", "--fit-limits", "--quiet"]
    c: list[Case] = []
    add = c.append

    # ---- security: planted names, planted code, shared folders
    for cmd, out, name in (
        (["view", "db.h5", "--save", "out.rrd", "--quiet"], "out.rrd", "view"),
        (["extract", "db.h5", "out.h5", "--k-max", "5"], "out.h5", "extract"),
        ([*export[:2], "out.csv", *export[3:]], "out.csv", "export"),
        (["human-model", "out.urdf", "--height", "1.7", "--mass", "60"], "out.urdf", "human"),
        (
            [
                "build-db",
                "out.h5",
                "--grid",
                "small",
                "--samples",
                "20",
                "--workers",
                "1",
                "--quiet",
            ],
            "out.h5",
            "build-db",
        ),
    ):
        for suffix in (".tmp", ".lock"):
            add(
                Case(
                    f"{name}: another user's link at OUT{suffix}",
                    "security",
                    cmd,
                    expect="any",
                    copies=db,
                    setup=victim_link(out + suffix),
                    check=untouched("victim"),
                    timeout=240,
                )
            )
    add(
        Case(
            "build-db: OUT.journal a link",
            "security",
            ["build-db", "out.h5", "--grid", "small", "--samples", "20", "--quiet"],
            setup=victim_link("out.h5.journal"),
            check=untouched("victim"),
        )
    )
    add(
        Case(
            "build-db: packages planted in a 0777 TMPDIR/dask-scratch-space",
            "security",
            [
                "build-db",
                "out.h5",
                "--grid",
                "small",
                "--samples",
                "20",
                "--workers",
                "2",
                "--quiet",
            ],
            expect="ok",
            setup=planted_scratch,
            check=absent("MARK"),
            env={"TMPDIR": "tmp"},
            timeout=300,
        )
    )
    add(
        Case(
            "reach --tasks --workers 2: planted dask-scratch-space",
            "security",
            [*reach, "--tasks", "t.json", "--k", "5", "--workers", "2"],
            expect="ok",
            copies=dbp,
            setup=steps(
                planted_scratch,
                write(
                    "t.json", json.dumps([{"q0": [-0.2, -0.1, 0, -0.9, 0, 0], "target": tvec}] * 2)
                ),
            ),
            check=absent("MARK"),
            env={"TMPDIR": "tmp"},
            timeout=300,
        )
    )
    add(
        Case(
            "reach: PRIMOPT_CACHE inside a 0777 folder",
            "security",
            [*reach_ok, "--json"],
            expect="ok",
            copies=dbp,
            setup=lambda f: (f / "w777").mkdir(mode=0o777) or os.chmod(f / "w777", 0o777),
            env={"PRIMOPT_CACHE": "w777/cache"},
            check=lambda f, run: (
                ("security", "a library in w777") if list((f / "w777").rglob("*.so")) else None
            ),
        )
    )
    add(
        Case(
            "view --save: mesh file:// and ../ outside the package",
            "security",
            [
                "view",
                "r.json",
                "--model",
                "pkg/m.urdf",
                "--tip-frame",
                "palm",
                "--save",
                "o.rrd",
                "--quiet",
            ],
            expect="any",
            copies=("r.json", "hrp2.urdf"),
            setup=steps(
                write("secret.stl", "SECRET-MESH-CONTENT"),
                write("pkg/x", ""),
                urdf_variant("hrp2.urdf", "pkg/m.urdf", _planted_meshes),
            ),
            check=lambda f, run: (
                ("security", "a mesh outside the package was read")
                if (f / "o.rrd").exists() and b"SECRET-MESH" in (f / "o.rrd").read_bytes()
                else None
            ),
        )
    )
    for sched in ("silent", "garbage", "frames"):
        add(
            Case(
                f"build-db --scheduler: {sched} server",
                "hang",
                [
                    "build-db",
                    "out.h5",
                    "--grid",
                    "small",
                    "--samples",
                    "20",
                    "--scheduler",
                    servers[sched],
                    "--quiet",
                ],
                timeout=60,
            )
        )
    add(
        Case(
            "build-db --scheduler: no worker ever joins",
            "hang",
            [
                "build-db",
                "out.h5",
                "--grid",
                "small",
                "--samples",
                "20",
                "--scheduler",
                servers["workerless"],
                "--scheduler-timeout",
                "3",
                "--quiet",
            ],
            check=exit_code(1),
            timeout=60,
        )
    )
    add(
        Case(
            "reach --tasks --scheduler: no worker ever joins",
            "hang",
            [
                *reach,
                "--tasks",
                "t.json",
                "--scheduler",
                servers["workerless"],
                "--scheduler-timeout",
                "3",
            ],
            copies=dbp,
            setup=write("t.json", json.dumps([{"q0": [0] * 6, "target": tvec}])),
            timeout=60,
        )
    )
    add(
        Case(
            "build-db --scheduler tls:// without certificates",
            "unclear",
            ["build-db", "out.h5", "--scheduler", "tls://127.0.0.1:1", "--tls-ca", "nope.pem"],
        )
    )
    add(
        Case(
            "build-db --scheduler http://",
            "unclear",
            ["build-db", "out.h5", "--scheduler", "http://127.0.0.1:1"],
        )
    )
    add(
        Case(
            "build-db --scheduler: refused port",
            "unclear",
            ["build-db", "out.h5", "--scheduler", f"tcp://127.0.0.1:{_free_port()}"],
        )
    )
    add(
        Case(
            "build-db --dashboard on a busy port",
            "unclear",
            ["build-db", "out.h5", "--dashboard", servers["busy_port"], "--quiet"],
        )
    )

    # ---- data loss: outputs that are inputs, existing outputs
    add(
        Case(
            "export r.json ... r.json",
            "data-loss",
            ["export", "r.json", "--rate", "100", "r.json"],
            copies=r,
            inputs=r,
        )
    )
    add(
        Case(
            "export db.h5 --format csv db.h5",
            "data-loss",
            ["export", "db.h5", "--rate", "100", "--format", "csv", "db.h5"],
            copies=db,
            inputs=db,
        )
    )
    add(
        Case(
            "export to a hard link of the input",
            "data-loss",
            ["export", "r.json", "--rate", "100", "hard.json"],
            copies=r,
            inputs=r,
            setup=lambda f: os.link(f / "r.json", f / "hard.json"),
        )
    )
    add(
        Case(
            "export to a symbolic link to the input",
            "data-loss",
            ["export", "r.json", "--rate", "100", "soft.json"],
            copies=r,
            inputs=r,
            setup=lambda f: (f / "soft.json").symlink_to("r.json"),
        )
    )
    add(
        Case(
            "extract db.h5 db.h5", "data-loss", ["extract", "db.h5", "db.h5"], copies=db, inputs=db
        )
    )
    add(
        Case(
            "extract onto an existing primitives file",
            "data-loss",
            ["extract", "db.h5", "p.h5"],
            copies=dbp,
            inputs=dbp,
        )
    )
    add(
        Case(
            "view db.h5 --save db.h5",
            "data-loss",
            ["view", "db.h5", "--save", "db.h5"],
            copies=db,
            inputs=db,
        )
    )
    add(
        Case(
            "view --save to a link to the input",
            "data-loss",
            ["view", "db.h5", "--save", "l.rrd"],
            copies=db,
            inputs=db,
            setup=lambda f: (f / "l.rrd").symlink_to("db.h5"),
        )
    )
    add(
        Case(
            "build-db onto an existing database",
            "data-loss",
            ["build-db", "db.h5", "--grid", "small"],
            copies=db,
            inputs=db,
        )
    )
    add(
        Case(
            "build-db --targets is OUT",
            "data-loss",
            ["build-db", "t.json", "--targets", "t.json"],
            setup=write("t.json", "[[0.3,-0.3,0.9]]"),
            inputs=("t.json",),
        )
    )
    add(
        Case(
            "human-model onto an existing file",
            "data-loss",
            ["human-model", "arm.urdf", "--height", "1.7", "--mass", "60"],
            copies=("arm.urdf",),
            inputs=("arm.urdf",),
        )
    )
    add(
        Case(
            "human-model --name with quotes and <",
            "data-loss",
            [
                "human-model",
                "o.urdf",
                "--height",
                "1.7",
                "--mass",
                "60",
                "--name",
                'x"/><evil a="<&',
            ],
            expect="any",
            check=lambda f, run: (
                None if not (f / "o.urdf").exists() or run.returncode else _xml_ok(f / "o.urdf")
            ),
        )
    )
    add(
        Case(
            "report --out is the folder holding --robot",
            "data-loss",
            ["report", "--robot", "db.h5", "--out", "."],
            copies=db,
            inputs=db,
        )
    )
    add(
        Case(
            "report --out is the database",
            "data-loss",
            ["report", "--robot", "db.h5", "--out", "db.h5"],
            copies=db,
            inputs=db,
        )
    )
    add(
        Case(
            "demo --out inside --dataset",
            "data-loss",
            ["demo", "--dataset", "ds", "--out", "ds/out"],
            setup=subjects("ADL001"),
            inputs=("ds/subjects.csv",),
        )
    )
    add(
        Case(
            "reach --rerun onto the primitives",
            "data-loss",
            [*reach_ok, "--rerun", "p.h5"],
            copies=dbp,
            inputs=dbp,
        )
    )
    add(
        Case(
            "replay --rerun onto its input",
            "data-loss",
            ["replay", "db.h5", "--rate", "100", "--movements", "0", "--rerun", "db.h5"],
            copies=db,
            inputs=db,
        )
    )
    add(
        Case(
            "import-mocap onto an existing database",
            "data-loss",
            ["import-mocap", "ds", "db.h5"],
            copies=db,
            inputs=db,
            setup=subjects("ADL001"),
        )
    )

    # ---- hangs: devices, pipes, deep input
    add(
        Case(
            "reach --tasks /dev/zero",
            "hang",
            [*reach, "--tasks", "/dev/zero"],
            copies=dbp,
            timeout=60,
        )
    )
    add(
        Case(
            "build-db --targets /dev/zero",
            "hang",
            ["build-db", "out.h5", "--targets", "/dev/zero"],
            timeout=60,
        )
    )
    add(Case("view /dev/zero", "hang", ["view", "/dev/zero", "--save", "o.rrd"], timeout=60))
    add(
        Case(
            "export /dev/zero",
            "hang",
            ["export", "/dev/zero", "--rate", "100", "o.csv"],
            timeout=60,
        )
    )
    add(Case("arm info /dev/zero", "hang", ["arm", "info", "/dev/zero"], timeout=60))
    add(Case("db info /dev/zero", "hang", ["db", "info", "/dev/zero"], timeout=60))
    add(
        Case(
            "import-mocap --markers /dev/zero",
            "hang",
            ["import-mocap", "ds", "o.h5", "--markers", "/dev/zero"],
            setup=subjects("A1"),
            timeout=60,
        )
    )
    add(
        Case(
            "synthesize --model /dev/zero",
            "hang",
            ["synthesize", *q0, "--target", target, "--model", "/dev/zero"],
        )
    )
    tasks = json.dumps([{"q0": [-0.2, -0.1, 0, -0.9, 0, 0], "target": tvec}])
    add(
        Case(
            "reach --tasks from a pipe",
            "hang",
            [*reach, "--tasks", "fifo.json", "--k", "5"],
            copies=dbp,
            setup=fifo("fifo.json", tasks.encode()),
            expect="ok",
            timeout=120,
        )
    )
    add(
        Case(
            "reach --tasks from an endless pipe",
            "hang",
            [*reach, "--tasks", "fifo.json"],
            copies=dbp,
            setup=fifo("fifo.json", b"[" + b" " * (1 << 20), forever=True),
            timeout=120,
        )
    )
    for depth in (100, 100_000):
        add(
            Case(
                f"reach --tasks nested {depth} deep",
                "traceback",
                [*reach, "--tasks", "t.json"],
                copies=dbp,
                setup=write("t.json", deep_json(depth)),
            )
        )
    add(
        Case(
            "view: reach results nested 100000 deep",
            "traceback",
            ["view", "r.json", "--save", "o.rrd"],
            setup=write("r.json", deep_json(100000)),
        )
    )
    add(
        Case(
            "build-db --targets nested 100000 deep",
            "traceback",
            ["build-db", "o.h5", "--targets", "t.json"],
            setup=write("t.json", deep_json(100000)),
        )
    )

    # ---- tracebacks: malformed files
    junk = {
        "empty": b"",
        "text": b"not an HDF5 file\n",
        "binary": os.urandom(4096),
        "hdf5-head": b"\x89HDF\r\n\x1a\n" + bytes(600),
    }
    readers = {
        "db info": lambda x: ["db", "info", x],
        "db tasks": lambda x: ["db", "tasks", x],
        "primitives info": lambda x: ["primitives", "info", x],
        "extract": lambda x: ["extract", x, "o.h5"],
        "view": lambda x: ["view", x, "--save", "o.rrd"],
        "export": lambda x: ["export", x, "--rate", "100", "o.csv"],
        "reach": lambda x: ["reach", "--primitives", x, *q0, "--target", target],
        "report": lambda x: ["report", "--robot", x, "--out", "rep"],
        "bench table1": lambda x: ["bench", "table1", "--database", x, "--tasks", "2"],
        "bench human": lambda x: ["bench", "human", x],
        "replay": lambda x: ["replay", x, "--rate", "100"],
        "primitives eval": lambda x: ["primitives", "eval", x, x],
    }
    for kind, data in junk.items():
        for command, argv in readers.items():
            add(
                Case(
                    f"{command}: {kind} file",
                    "traceback",
                    argv("bad.h5"),
                    setup=write("bad.h5", data),
                )
            )
    for command in ("db info", "extract", "view", "export", "report"):
        add(
            Case(
                f"{command}: a folder as the file",
                "traceback",
                readers[command]("dir.h5"),
                setup=lambda f: (f / "dir.h5").mkdir(),
            )
        )
        add(
            Case(
                f"{command}: a missing file",
                "unclear",
                readers[command]("missing.h5"),
                check=stderr_has("missing.h5"),
            )
        )
    add(
        Case(
            "db info: params a list",
            "traceback",
            ["db", "info", "db.h5"],
            copies=db,
            setup=h5_edit("db.h5", lambda f: f.attrs.__setitem__("params", "[1, 2]")),
        )
    )
    add(
        Case(
            "extract: params a list",
            "traceback",
            ["extract", "db.h5", "o.h5"],
            copies=db,
            setup=h5_edit("db.h5", lambda f: f.attrs.__setitem__("params", "[1, 2]")),
        )
    )
    add(
        Case(
            "primitives info: sources malformed",
            "traceback",
            ["primitives", "info", "p.h5"],
            copies=p,
            setup=h5_edit("p.h5", lambda f: f.attrs.__setitem__("sources", "{}")),
        )
    )
    add(
        Case(
            "reach: primitives sources malformed",
            "traceback",
            [*reach_ok],
            copies=p,
            setup=h5_edit("p.h5", lambda f: f.attrs.__setitem__("sources", '[{"x": 1}]')),
        )
    )
    add(
        Case(
            "db info: a database cut in half",
            "traceback",
            ["db", "info", "db.h5"],
            copies=db,
            setup=lambda f: os.truncate(f / "db.h5", os.path.getsize(f / "db.h5") // 2),
        )
    )
    add(
        Case(
            "extract: a database cut in half",
            "traceback",
            ["extract", "db.h5", "o.h5"],
            copies=db,
            setup=lambda f: os.truncate(f / "db.h5", os.path.getsize(f / "db.h5") // 2),
        )
    )
    add(
        Case(
            "db info: wrong samples attribute",
            "traceback",
            ["db", "info", "db.h5"],
            copies=db,
            setup=h5_edit("db.h5", lambda f: f.attrs.__setitem__("samples", 7)),
        )
    )
    add(
        Case(
            "extract: a journal that is a plain file",
            "traceback",
            ["extract", "db.h5", "o.h5"],
            copies=db,
            setup=write("db.h5.journal", "x"),
        )
    )
    add(
        Case(
            "synthesize: a tip name both a joint and a link (the link)",
            "traceback",
            [
                "synthesize",
                *q0,
                "--target",
                target,
                "--model",
                "t.urdf",
                "--tip-frame",
                "R_SHOULDER_P",
            ],
            copies=("hrp2.urdf",),
            setup=urdf_variant("hrp2.urdf", "t.urdf", _tip_both),
            expect="ok",
            timeout=120,
        )
    )
    add(
        Case(
            "arm info: XML entity bomb",
            "hang",
            ["arm", "info", "bomb.urdf"],
            setup=write(
                "bomb.urdf",
                '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaa'
                'aa">'
                + "".join(f'<!ENTITY {chr(98 + i)} "&{chr(97 + i)};' * 10 + '">' for i in range(8))
                + ']><robot name="&i;"/>',
            ),
            timeout=60,
        )
    )
    add(
        Case(
            "arm info: not XML",
            "traceback",
            ["arm", "info", "x.urdf"],
            setup=write("x.urdf", "<robot"),
        )
    )
    add(
        Case(
            "import-mocap: subjects.csv not UTF-8",
            "traceback",
            ["import-mocap", "ds", "o.h5"],
            setup=write("ds/subjects.csv", b"\xff\xfe\x00"),
        )
    )
    for code, label in (
        ("../evil", "'..'"),
        ("a/b", "'/'"),
        ("A\x00B", "NUL"),
        ("A\x1bB", "a control character"),
    ):
        add(
            Case(
                f"import-mocap: a participant code with {label}",
                "security",
                ["import-mocap", "ds", "o.h5"],
                setup=subjects(code),
                check=stderr_has("participant"),
            )
        )
    add(
        Case(
            "report --out .",
            "traceback",
            ["report", "--robot", "../db.h5", "--out", "."],
            expect="any",
        )
    )
    add(Case("view --save to /", "traceback", ["view", "db.h5", "--save", "/"], copies=db))

    # ---- silent acceptance: broken or tampered files, out-of-range requests
    for label, change in (
        ("negative masses", _masses("-")),
        ("stale file model hash", _stale_file_hash),
        ("URDF changed, own hash stale", _stale_own_hash),
    ):
        for command, argv in (
            ("extract", ["extract", "db.h5", "o.h5"]),
            ("export", ["export", "db.h5", "o.csv", "--rate", "100", "--fit-limits"]),
            ("view", ["view", "db.h5", "--save", "o.rrd", "--quiet"]),
            ("replay", ["replay", "db.h5", "--rate", "100", "--movements", "0"]),
            ("report", ["report", "--robot", "db.h5", "--out", "rep"]),
        ):
            add(
                Case(
                    f"{command}: embedded arm with {label}",
                    "silent",
                    argv,
                    copies=db,
                    setup=params_edit("db.h5", change),
                    check=stderr_has("db.h5"),
                    timeout=180,
                )
            )
    for label, change in (
        ("nan mass", _first_mass("nan")),
        ("negative mass", _first_mass("-1")),
        ("zero inertias", _inertias_zero),
    ):
        add(
            Case(
                f"synthesize --model with a {label}",
                "silent",
                ["synthesize", *q0, "--target", target, "--model", "b.urdf", "--tip-frame", "palm"],
                copies=("hrp2.urdf",),
                setup=urdf_variant("hrp2.urdf", "b.urdf", change),
                check=stderr_has("b.urdf"),
                timeout=120,
            )
        )
        add(
            Case(
                f"arm info: {label}",
                "silent",
                ["arm", "info", "b.urdf"],
                expect="any",
                copies=("hrp2.urdf",),
                setup=urdf_variant("hrp2.urdf", "b.urdf", change),
            )
        )
    add(
        Case(
            "export: a reach result cut to 3 samples",
            "silent",
            ["export", "r.json", "--rate", "100", "o.csv"],
            copies=r,
            setup=result_edit(_cut),
        )
    )
    add(
        Case(
            "view: a reach result with a nan angle",
            "silent",
            ["view", "r.json", "--save", "o.rrd"],
            copies=r,
            setup=result_edit(_nan_angle),
        )
    )
    add(
        Case(
            "export: a reach result with a nan angle",
            "silent",
            ["export", "r.json", "--rate", "100", "o.csv"],
            copies=r,
            setup=result_edit(_nan_angle),
        )
    )
    add(
        Case(
            "extract --k-max 50 (rank 16)",
            "silent",
            ["extract", "db.h5", "o.h5", "--k-max", "50"],
            copies=db,
            check=stderr_has("16"),
        )
    )
    add(
        Case(
            "reach --k 50 (10 primitives)",
            "silent",
            [*reach, *q0, "--target", target, "--k", "50"],
            copies=dbp,
        )
    )
    add(
        Case(
            "primitives eval --k 50",
            "silent",
            ["primitives", "eval", "p.h5", "db.h5", "--k", "50"],
            copies=dbp,
        )
    )
    add(
        Case(
            "report --k-max 50: reduced, said",
            "silent",
            ["report", "--robot", "db.h5", "--out", "rep", "--k-max", "50"],
            copies=db,
            expect="ok",
            timeout=300,
            check=lambda f, run: (
                None
                if "reduced" in run.stderr or run.returncode
                else ("silent", "--k-max 50 reduced without a note")
            ),
        )
    )
    add(
        Case(
            "report --robot a human database",
            "silent",
            ["report", "--robot", "human.h5", "--out", "rep"],
            copies=("human.h5",),
            needs="dataset",
        )
    )
    add(
        Case(
            "primitives eval: another sample count",
            "unclear",
            ["primitives", "eval", "p.h5", "other.h5"],
            copies=p,
            setup=lambda f: _toy_db(f / "other.h5"),
            check=stderr_has("p.h5", "other.h5"),
        )
    )
    for label, options in (
        ("--duration nan", ["--duration", "nan"]),
        ("--duration -1", ["--duration", "-1"]),
        ("--duration 1e9", ["--duration", "1e9"]),
        ("--samples 1", ["--samples", "1"]),
        ("--samples 1e9", ["--samples", "1000000000"]),
        ("--target nan", ["--target", "nan,0,0"]),
        ("--q0 of 2 joints", ["--q0", "0,0"]),
        ("--q0 beyond the limits", ["--q0", "9,9,9,9,9,9"]),
        ("--max-iter 0", ["--max-iter", "0"]),
        ("--soft-limits -1", ["--soft-limits", "-1"]),
        ("--joints twice the same", ["--joints", "R_SHOULDER_P,R_SHOULDER_P"]),
    ):
        base = ["synthesize", *q0, "--target", target]
        if options[0] in ("--target", "--q0"):
            base = [
                "synthesize",
                *(q0 if options[0] != "--q0" else []),
                *(["--target", target] if options[0] != "--target" else []),
            ]
        add(Case(f"synthesize {label}", "silent", [*base, *options]))
    for label, options in (
        ("--workers 0", ["--workers", "0"]),
        ("--samples 1", ["--samples", "1"]),
        ("--duration inf", ["--duration", "inf"]),
        ("--dashboard 99999", ["--dashboard", "99999"]),
        ("--scheduler-timeout 0", ["--scheduler-timeout", "0"]),
        ("--forward nan", ["--forward", "nan,0,0"]),
    ):
        add(Case(f"build-db {label}", "silent", ["build-db", "o.h5", *options]))
    for label, options in (
        ("--k 0", ["--k", "0"]),
        ("--duration inf", ["--duration", "inf"]),
        ("--q0 letters", ["--q0", "a,b,c,d,e,f"]),
        ("--prior-weight -1", ["--prior-weight", "-1"]),
        ("--target far away", ["--target", "100,100,100"]),
        ("--workers 0", ["--workers", "0", "--tasks", "t.json"]),
    ):
        argv = [*reach, *q0, "--target", target] if "--target" not in options else [*reach, *q0]
        if "--q0" in options:
            argv = [*reach, "--target", target]
        add(
            Case(
                f"reach {label}",
                "silent",
                [*argv, *options],
                copies=dbp,
                expect="any" if "far" in label else "refuse",
            )
        )
    for label, options in (
        ("--rate 0", ["--rate", "0"]),
        ("--rate nan", ["--rate", "nan"]),
        ("--movements 99", ["--rate", "100", "--movements", "99"]),
        ("--movements x", ["--rate", "100", "--movements", "x"]),
        ("--time-scale -1", ["--rate", "100", "--time-scale", "-1"]),
        ("--max-acc nan", ["--rate", "100", "--max-acc", "nan"]),
        ("--format xml", ["--rate", "100", "--format", "xml"]),
    ):
        add(Case(f"export {label}", "silent", ["export", "db.h5", "o.csv", *options], copies=db))
    for label, options in (
        ("--height -1", ["--height", "-1", "--mass", "60"]),
        ("--height nan", ["--height", "nan", "--mass", "60"]),
        ("--mass 0", ["--height", "1.7", "--mass", "0"]),
        ("--height 100", ["--height", "100", "--mass", "60"]),
        ("--upper-arm -300", ["--height", "1.7", "--mass", "60", "--upper-arm", "-300"]),
        ("OUT not .urdf", ["--height", "1.7", "--mass", "60"]),
    ):
        out = "o.txt" if "OUT" in label else "o.urdf"
        add(Case(f"human-model {label}", "silent", ["human-model", out, *options]))
    add(
        Case(
            "bench table1 --tasks -1",
            "silent",
            ["bench", "table1", "--database", "db.h5", "--tasks", "-1"],
            copies=db,
        )
    )
    add(
        Case(
            "bench table1 --tasks 1e9",
            "silent",
            ["bench", "table1", "--database", "db.h5", "--tasks", "1000000000"],
            copies=db,
        )
    )
    add(
        Case(
            "bench table1 --seed -1",
            "silent",
            ["bench", "table1", "--database", "db.h5", "--seed", "-1"],
            copies=db,
        )
    )
    add(
        Case(
            "report --k-max 0", "silent", ["report", "--robot", "db.h5", "--k-max", "0"], copies=db
        )
    )
    add(Case("report without databases", "silent", ["report", "--out", "rep"]))
    add(
        Case(
            "demo --dataset missing",
            "unclear",
            ["demo", "--dataset", "nope", "--out", "d"],
            timeout=30,
        )
    )
    add(Case("replay --rate 0", "silent", ["replay", "db.h5", "--rate", "0"], copies=db))
    add(
        Case(
            "replay --bandwidth -1",
            "silent",
            ["replay", "db.h5", "--rate", "100", "--bandwidth", "-1"],
            copies=db,
        )
    )
    add(
        Case(
            "view --movements 999",
            "silent",
            ["view", "db.h5", "--movements", "999", "--save", "o.rrd"],
            copies=db,
        )
    )
    add(Case("db info on a primitives file", "silent", ["db", "info", "p.h5"], copies=p))
    add(Case("primitives info on a database", "silent", ["primitives", "info", "db.h5"], copies=db))
    add(Case("extract with no database", "silent", ["extract", "o.h5"]))
    add(
        Case(
            "export OUT in a missing folder",
            "unclear",
            ["export", "db.h5", "no/such/o.csv", "--rate", "100"],
            copies=db,
            check=stderr_has("no/such"),
        )
    )
    add(
        Case(
            "extract OUT under a file",
            "unclear",
            ["extract", "db.h5", "db.h5/o.h5"],
            copies=db,
            inputs=db,
        )
    )

    # ---- models folder of a recorded database
    for command, argv in (
        ("extract", ["extract", "human.h5", "o.h5", "--k-max", "3"]),
        ("view", ["view", "human.h5", "--save", "o.rrd", "--quiet"]),
        ("bench human", ["bench", "human", "human.h5", "--k", "2", "--quiet"]),
    ):
        add(
            Case(
                f"{command}: a tampered models folder",
                "silent",
                argv,
                copies=("human.h5", "human_models"),
                setup=models_tamper,
                check=stderr_has("human_models"),
                needs="dataset",
                timeout=300,
            )
        )

    # ---- a refusing disk: file-size limit, full devices, a full file system
    small = 16 * 1024
    writers = {
        "extract": (["extract", "db.h5", "o.h5", "--k-max", "5"], db, 4096),
        "build-db": (
            ["build-db", "o.h5", "--grid", "small", "--samples", "20", "--workers", "1", "--quiet"],
            (),
            small,
        ),
        "view --save": (["view", "db.h5", "--save", "o.rrd", "--quiet"], db, small),
        "export csv": ([*export[:2], "o.csv", *export[3:]], db, small),
        "export json": ([*export[:2], "o.json", *export[3:]], db, small),
        "export npz": ([*export[:2], "o.npz", *export[3:]], db, small),
        "human-model": (["human-model", "o.urdf", "--height", "1.7", "--mass", "60"], (), 512),
        "reach --rerun": ([*reach_ok, "--rerun", "o.rrd"], dbp, small),
        "report": (["report", "--robot", "db.h5", "--out", "rep"], db, small),
        "replay --plot": (
            ["replay", "db.h5", "--rate", "100", "--movements", "0", "--plot", "o.png"],
            db,
            small,
        ),
        "import-mocap": (
            [
                "import-mocap",
                "DATASET",
                "o.h5",
                "--subjects",
                "ADL001",
                "--tasks",
                "forward",
                "--arm",
                "right",
                "--quiet",
            ],
            (),
            small,
        ),
    }
    for name, (argv, copies, limit) in writers.items():
        add(
            Case(
                f"{name} under ulimit -f",
                "disk",
                argv,
                copies=copies,
                fsize=limit,
                check=exit_code(1),
                timeout=300,
                needs="dataset" if "DATASET" in argv else None,
            )
        )
    for argv, copies in (
        (["db", "info", "db.h5"], db),
        (["db", "tasks", "db.h5", "--json"], db),
        (["primitives", "info", "p.h5"], p),
        (["arm", "info", "hrp2.urdf"], ("hrp2.urdf",)),
        ([*reach_ok, "--json"], dbp),
        (["synthesize", *q0, "--target", target, "--json"], ()),
    ):
        add(
            Case(
                f"{' '.join(argv[:2])} > /dev/full",
                "disk",
                argv,
                copies=copies,
                stdout="/dev/full",
                check=stderr_has("standard output"),
            )
        )
    if disk is not None:
        for name, argv, copies in (
            ("extract", ["extract", "db.h5", "DISK/o.h5", "--k-max", "16"], db),
            ("view --save", ["view", "db.h5", "--save", "DISK/o.rrd", "--quiet"], db),
            ("export", [*export[:2], "DISK/o.csv", *export[3:]], db),
            (
                "build-db",
                [
                    "build-db",
                    "DISK/o.h5",
                    "--grid",
                    "small",
                    "--samples",
                    "20",
                    "--workers",
                    "1",
                    "--quiet",
                ],
                (),
            ),
        ):
            add(
                Case(
                    f"{name} onto a full file system",
                    "disk",
                    [str(disk) + a[4:] if a.startswith("DISK") else a for a in argv],
                    copies=copies,
                    setup=lambda f, d=disk: _fill(d),
                    check=all_of(exit_code(1), _disk_clean(disk)),
                    timeout=300,
                )
            )
    return c


def _fill(disk: Path, free: int = 4096) -> None:
    """Fill the file system at ``disk`` but for about ``free`` bytes."""
    with open(disk / "filler", "wb") as f:
        with contextlib.suppress(OSError):
            while os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize > free:
                f.write(bytes(4096))
                f.flush()


def _disk_clean(disk: Path) -> Check:
    def check(folder: Path, run: subprocess.CompletedProcess) -> tuple[str, str] | None:
        left = [p.name for p in disk.iterdir()]
        for p in disk.iterdir():
            shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        journal = [n for n in left if not n.endswith((".journal", ".h5")) and n != "filler"]
        return ("output-left", f"left {journal} on the full disk") if journal else None

    return check


def _xml_ok(path: Path) -> tuple[str, str] | None:
    import xml.etree.ElementTree as ET

    try:
        ET.parse(path)
    except ET.ParseError as error:
        return "data-loss", f"a malformed URDF was written ({error})"
    return None


def _toy_db(path: Path) -> None:
    """A database of 30 samples (the primitives have 20), written by primopt's writer."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    try:
        from toydb import write_db
    finally:
        sys.path.pop(0)
    write_db(path, 6, 2, samples=30)


# ------------------------------------------------------------------------------ the run
def reachable_target(fixtures: Path) -> list[float]:
    """A target of the fixture database (one the arm reaches), m."""
    import h5py

    with h5py.File(fixtures / "db.h5") as f:
        return [float(v) for v in f["movements/target"][3]]


def rerun(
    work: Path,
    *,
    dataset: Path | None = None,
    only: set[str] | None = None,
    names: str | None = None,
    progress: bool = True,
) -> tuple[list[Outcome], dict[str, int]]:
    """Run the battery in ``work``; return each outcome and the counts by outcome class.

    ``only``: the categories to run; ``names``: a regular expression the case names must
    match. Skipped cases (no dataset, not root) count as ``skipped``.
    """
    fixtures = work / "fixtures"
    make_fixtures(fixtures, dataset)
    results: list[Outcome] = []
    with contextlib.ExitStack() as stack:
        busy = stack.enter_context(socket.socket())
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        servers = {
            "silent": stack.enter_context(fake_scheduler(None)),
            "garbage": stack.enter_context(fake_scheduler(os.urandom(1 << 16))),
            "frames": stack.enter_context(fake_scheduler((1 << 60).to_bytes(8, "little") * 64)),
            "workerless": stack.enter_context(workerless_scheduler()),
            "busy_port": str(busy.getsockname()[1]),
        }
        disk = stack.enter_context(small_disk(work / "full"))
        battery = cases(servers, disk, reachable_target(fixtures))
        for n, case in enumerate(battery):
            if only and case.category not in only or names and not re.search(names, case.name):
                continue
            if case.needs == "dataset" and dataset is None:
                results.append(Outcome(case, "skipped", "no --dataset", 0.0, None))
                continue
            if dataset is not None:
                case.args = [str(dataset) if a == "DATASET" else a for a in case.args]
            outcome = run_case(case, work / "cases" / f"{n:03d}", fixtures)
            results.append(outcome)
            if progress:
                print(
                    f"[{n + 1}/{len(battery)}] {outcome.outcome:<14} {case.name}",
                    file=sys.stderr,
                    flush=True,
                )
    counts = Counter(o.outcome for o in results)
    return results, {"cases": len(results), **dict(sorted(counts.items()))}


def table(results: list[Outcome]) -> str:
    """One row per case: category, outcome, exit code, seconds, name and why."""
    rows = [
        "| category | outcome | exit | s | case | what came of it |",
        "|---|---|---|---|---|---|",
    ]
    for o in results:
        why = o.why.replace("|", "/").replace("\n", " ")
        rows.append(
            f"| {o.case.category} | {o.outcome} | {o.code} | {o.seconds:.1f} | "
            f"{o.case.name} | {why} |"
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", help="work folder [a fresh temporary one]")
    parser.add_argument("--dataset", help="UE-ADL folder (recorded-database cases)")
    parser.add_argument("--only", nargs="+", choices=CATEGORIES, help="these categories only")
    parser.add_argument("--cases", help="a regular expression the case names must match")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # unmount, stop the servers
    work = Path(args.work or tempfile.mkdtemp(prefix="primopt-hostile-"))
    shutil.rmtree(work / "cases", ignore_errors=True)
    dataset = Path(args.dataset) if args.dataset else None
    results, counts = rerun(work, dataset=dataset, only=set(args.only or ()), names=args.cases)
    print(table(results))
    print(json.dumps(counts))
    bad = sum(n for k, n in counts.items() if k not in ("cases", "ok", "skipped"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
