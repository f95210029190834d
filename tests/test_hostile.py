"""Hostile input and shared machines: planted code is never loaded, links are never followed,
nothing of a build listens beyond this machine."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path

import casadi as ca
import h5py
import numpy as np
import psutil
import pytest
from clirun import primopt
from scriptfiles import load_script

from primopt import codegen
from primopt.database import read_database
from primopt.errors import ClusterError, InputError
from primopt.synthesis.build import dashboard_address, dask_client

#: C of a library that leaves a mark when it is loaded (its constructor runs at dlopen).
PLANTED_C = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen(MARK, "w");
    if (f) { fputs("planted code ran", f); fclose(f); }
}
"""


def planted_library(tmp: Path, mark: Path) -> bytes:
    """Bytes of a shared library whose loading writes ``mark``."""
    source = tmp / "planted.c"
    source.write_text(PLANTED_C)
    out = tmp / "planted.so"
    subprocess.run(
        ["gcc", "-shared", "-fPIC", f'-DMARK="{mark}"', str(source), "-o", str(out)], check=True
    )
    return out.read_bytes()


def plant(folder: Path, name: str, payload: bytes) -> Path:
    """Plant ``payload`` as library ``name`` in ``folder``, with its correct digest beside it."""
    import hashlib

    lib = folder / name
    lib.write_bytes(payload)
    (folder / f"{name}.sha256").write_text(hashlib.sha256(payload).hexdigest())
    return lib


def square() -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("hostile_square", [x], [x * x])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("PRIMOPT_CACHE", str(folder))
    codegen._warned.clear()
    return folder


def build(key: str = "hostile_square") -> str | None:
    return codegen.library(key, [square()], what="a test function", one_file=True)


def test_the_cache_folder_is_created_private_and_libraries_are_verified(cache):
    lib = build()
    assert lib is not None and Path(lib).parent == cache
    assert cache.stat().st_mode & 0o777 == 0o700
    assert codegen.verified(Path(lib)) is None
    assert build() == lib  # the second call loads the installed library


@pytest.mark.skipif(os.geteuid() != 0, reason="chown to another user needs root")
def test_planted_libraries_are_never_loaded(cache, tmp_path):
    mark = tmp_path / "mark"
    payload = planted_library(tmp_path, mark)
    cache.mkdir(mode=0o700)
    # a library of another user, with a matching digest, in the private folder
    lib = plant(cache, "hostile_square.so", payload)
    os.chown(lib, 65534, 65534)
    assert "not a regular file of this user" in codegen.verified(lib)
    path = build()
    assert path == str(lib) and codegen.verified(lib) is None  # rebuilt, now ours
    assert not mark.exists()
    # a library whose digest does not match is rebuilt, not loaded
    lib.write_bytes(payload)
    assert "digest" in codegen.verified(lib)
    assert build() == str(lib) and lib.read_bytes() != payload
    assert not mark.exists()


def test_a_shared_cache_folder_is_refused(cache, tmp_path):
    mark = tmp_path / "mark"
    payload = planted_library(tmp_path, mark)
    cache.mkdir()
    os.chmod(cache, 0o1777)  # like /tmp: anyone may plant files here
    plant(cache, "hostile_square.so", payload)
    with pytest.warns(RuntimeWarning, match="not private"):
        assert build() is None
    assert not mark.exists()


def test_links_are_never_followed(cache, tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("root-only content")
    cache.mkdir(mode=0o700)
    (cache / "hostile_square.so").symlink_to(victim)
    (cache / "hostile_square.so.sha256").symlink_to(victim)
    lib = build()
    assert victim.read_text() == "root-only content"
    assert lib is not None and not Path(lib).is_symlink() and codegen.verified(Path(lib)) is None
    # a cache folder that is a link is not used at all
    real = tmp_path / "real"
    real.mkdir(mode=0o700)
    linked = tmp_path / "linked"
    linked.symlink_to(real)
    os.environ["PRIMOPT_CACHE"] = str(linked)
    with pytest.warns(RuntimeWarning, match="not a folder"):
        assert build("other_key") is None
    assert list(real.iterdir()) == []


# ------------------------------------------------------------------- reach, through the CLI
@pytest.fixture(scope="module")
def small(small_grid, tmp_path_factory):
    """A real small database (built by build-db) and primitives extracted from it."""
    db = small_grid(30)
    prims = tmp_path_factory.mktemp("hostile") / "p.h5"
    run = primopt("extract", str(db), str(prims), "--k-max", "10")
    assert run.returncode == 0, run.stderr
    return db, prims


@pytest.fixture(scope="module")
def primitives(small):
    db, prims = small
    return prims, read_database(db)


def reach(prims: Path, db, env: dict[str, str]) -> subprocess.CompletedProcess:
    q0 = ",".join(str(v) for v in db.q0[5])
    target = ",".join(str(v) for v in db.target[5])
    args = ["--primitives", prims, "--q0", q0, "--target", target, "--k", 10, "--json"]
    return primopt("reach", *args, env={**os.environ, **env}, timeout=300)


@pytest.mark.e2e
def test_reach_never_loads_or_writes_code_in_shared_folders(primitives, tmp_path):
    prims, db = primitives
    private, shared, tmpdir = tmp_path / "private", tmp_path / "shared", tmp_path / "tmpdir"
    tmpdir.mkdir()
    os.chmod(tmpdir, 0o1777)
    first = reach(prims, db, {"PRIMOPT_CACHE": str(private), "TMPDIR": str(tmpdir)})
    assert first.returncode == 0, first.stderr
    assert json.loads(first.stdout)["status"] == "ok"
    assert list(tmpdir.iterdir()) == []  # nothing written to the shared temporary folder
    names = sorted(p.name for p in private.glob("reach_points_*.so"))
    assert len(names) == 1
    # the same library name, planted with its digest in a folder others can write to
    mark = tmp_path / "mark"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    plant(shared, names[0], planted_library(tmp_path, mark))
    second = reach(prims, db, {"PRIMOPT_CACHE": str(shared), "TMPDIR": str(tmpdir)})
    assert second.returncode == 0, second.stderr
    assert not mark.exists()
    assert "not private" in second.stderr
    assert json.loads(second.stdout)["status"] == "ok"  # same answer, uncompiled
    assert list(tmpdir.iterdir()) == []


# ------------------------------------------------------------------- the Dask cluster
def listening(process: psutil.Process) -> list[tuple[str, int]]:
    """(address, port) of the TCP sockets that ``process`` and its children listen on."""
    out = []
    for p in [process, *process.children(recursive=True)]:
        for c in p.net_connections(kind="tcp"):
            if c.status == psutil.CONN_LISTEN:
                out.append((c.laddr.ip, c.laddr.port))
    return out


@pytest.mark.e2e
@pytest.mark.parametrize("dashboard", [None, "0"])
def test_a_local_cluster_listens_on_loopback_only(dashboard):
    me = psutil.Process()
    before = set(listening(me))
    with dask_client(workers=1, dashboard=dashboard) as client:
        opened = set(listening(me)) - before
        port = client.scheduler_info()["services"]["dashboard"]
        try:
            status = urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=10).status
        except urllib.error.HTTPError as error:
            status = error.code
    assert opened, "the cluster opened no socket"
    assert all(ip == "127.0.0.1" for ip, _ in opened), opened
    if dashboard is None:
        assert status == 404  # no dashboard pages, only the health and metrics routes


def test_dashboard_addresses_are_checked():
    assert dashboard_address(None) is None
    assert dashboard_address("8787") == "127.0.0.1:8787"
    assert dashboard_address("0.0.0.0:8787") == "0.0.0.0:8787"  # asked for by the user
    for bad in ("http://x", "99999", "a:b", ""):
        with pytest.raises(InputError, match="dashboard"):
            dashboard_address(bad)


def test_a_dashboard_port_in_use_is_refused_not_moved():
    """Dask would warn over several lines and serve elsewhere: one line naming the port."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(InputError, match=f"a port free on 127.0.0.1 \\({port}: "):
            dashboard_address(str(port))
    assert dashboard_address(str(port)) == f"127.0.0.1:{port}"  # free again once closed


@pytest.mark.e2e
def test_build_db_refuses_a_bad_dashboard_before_any_work(tmp_path):
    out = tmp_path / "db.h5"
    run = primopt("build-db", str(out), "--dashboard", "x:y")
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "dashboard" in run.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_compiled_reach_kinematics_match_pinocchio(cache):
    """The compiled hand and Jacobian at the samples against pinocchio's numeric algorithms."""
    import pinocchio as pin

    from primopt.arm import ArmModel
    from primopt.reach.kinematics import ReachKinematics

    arm = ArmModel.bundled()
    points = ReachKinematics(arm, 7)
    assert points.compiled  # compiled, in the private cache
    q = np.random.default_rng(0).uniform(arm.lower, arm.upper, (7, arm.n))
    out = points.full(q)
    np.testing.assert_allclose(out[:, :3], arm.hand(q), atol=1e-12)
    for j, qj in enumerate(q):
        jac = pin.computeFrameJacobian(
            arm.model, arm.data, qj, arm.tip_id, pin.LOCAL_WORLD_ALIGNED
        )[:3]
        np.testing.assert_allclose(out[j, 3:].reshape(arm.n, 3).T, jac, atol=1e-12)


# ------------------------------------------------------------------- lost work, bad files
def refused(run: subprocess.CompletedProcess, *words: str, code: int = 2) -> str:
    """Assert ``run`` failed with ``code`` and one short stderr line holding ``words``."""
    assert run.returncode == code, (run.returncode, run.stdout[-2000:], run.stderr[-2000:])
    assert "Traceback" not in run.stderr
    assert run.stderr.count("\n") == 1 and len(run.stderr) < 600, run.stderr
    for word in words:
        assert word in run.stderr, (word, run.stderr)
    return run.stderr


def leftovers(folder: Path) -> list[str]:
    """Names of temporary, lock or staging files in ``folder``."""
    return sorted(
        p.name
        for p in folder.iterdir()
        if p.name.endswith((".tmp", ".lock")) or p.name.endswith(".importing")
    )


def copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


def task(db, k: int) -> dict[str, object]:
    return {"q0": db.q0[k].tolist(), "target": db.target[k].tolist(), "duration": 1.0}


@pytest.mark.e2e
def test_a_bad_task_in_a_batch_is_one_error_line_and_the_batch_goes_on(primitives, tmp_path):
    prims, db = primitives
    tasks = [task(db, 1), task(db, 2), {**task(db, 3), "q0": [0.1, 0.2, 0.3]}]
    tasks += [{**task(db, 4), "duration": d} for d in ("abc", [1], -5)]
    tasks += [{**task(db, 5), "q0": [0.0] * 10**6}, task(db, 6), "not a task"]
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(tasks))
    rrd = tmp_path / "out.rrd"
    run = primopt("reach", "--primitives", prims, "--tasks", path, "--k", 10, "--rerun", rrd)
    refused(run, str(path), "6 of 9 tasks failed", code=1)
    lines = [json.loads(line) for line in run.stdout.splitlines()]
    assert len(lines) == 9
    good = {0, 1, 7}
    for i, line in enumerate(lines):
        if i in good:
            assert line["status"] == "ok" and {"q", "hand", "duration", "k"} <= set(line)
        else:
            assert set(line) == {"index", "status", "error"} and len(line["error"]) < 600
            assert line["index"] == i and line["status"] == "error"
    assert "q0" in lines[2]["error"] and "duration" in lines[3]["error"]
    assert all("[0.05, 60]" in lines[i]["error"] for i in (3, 4, 5))
    assert "characters" in lines[6]["error"]  # the 10^6 numbers are cut, not printed
    assert rrd.is_file() and leftovers(tmp_path) == []


@pytest.mark.e2e
def test_an_output_that_cannot_be_written_is_refused_before_any_work(primitives, tmp_path):
    prims, db = primitives
    plain = tmp_path / "plain"
    plain.write_text("a file, not a folder")
    q0, target = ",".join(map(str, db.q0[1])), ",".join(map(str, db.target[1]))
    reach = ["reach", "--primitives", prims, "--q0", q0, "--target", target, "--k", 10]
    for out in (tmp_path / "missing" / "out.rrd", plain / "out.rrd"):
        refused(primopt(*reach, "--rerun", out), "--rerun", str(out))
    refused(primopt("extract", prims, tmp_path / "missing" / "p.h5"), "OUT.h5", "missing")
    refused(primopt("extract", prims, tmp_path), "OUT.h5", "folder")
    refused(primopt("import-mocap", tmp_path, plain / "h.h5"), "OUT.h5", "not a folder")
    refused(primopt("report", "--robot", prims, "--out", plain), "--out", "a file")
    refused(primopt("report", "--robot", prims, "--out", plain / "x"), "--out", "not a folder")
    refused(primopt("demo", "--out", plain / "demo"), "--out", "not a folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain"]


@pytest.mark.e2e
def test_a_read_only_output_folder_is_refused(primitives, tmp_path):
    prims, _ = primitives
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    if os.geteuid() == 0:  # root writes into 0555 folders: a folder no write reaches instead
        locked = Path("/sys")
        try:
            (locked / ".primopt-probe").touch()
            pytest.skip("this machine lets root write into /sys")
        except OSError:
            pass
    before = sorted(p.name for p in locked.iterdir())
    refused(primopt("extract", prims, locked / "p.h5"), "read-only")
    refused(primopt("report", "--robot", prims, "--out", locked / "report"), "read-only")
    assert sorted(p.name for p in locked.iterdir()) == before


def partial_copy(db: Path, out: Path, keep: int) -> Path:
    """A copy of database ``db`` holding its first ``keep`` movements only (a killed build)."""
    copy(db, out)
    with h5py.File(out, "r+") as f:
        f["movements"].visititems(
            lambda _, item: item.resize(keep, axis=0) if isinstance(item, h5py.Dataset) else None
        )
    return out


@pytest.mark.e2e
def test_a_partial_database_is_refused_unless_allowed(small, tmp_path):
    db, prims = small
    part = partial_copy(db, tmp_path / "part.h5", 5)
    planned = len(read_database(db).plan)
    out = tmp_path / "p.h5"
    refused(primopt("extract", part, out), str(part), f"5 of {planned}", "--allow-partial")
    refused(primopt("primitives", "eval", prims, part), "partial database")
    refused(primopt("report", "--robot", part, "--out", tmp_path / "fig"), "partial database")
    refused(primopt("bench", "table1", "--database", part, "--tasks", 1), "partial database")
    assert not out.exists() and not (tmp_path / "fig").exists()  # the folder it made: removed
    info = primopt("db", "info", part, "--json")  # describing it is fine, and says so
    assert info.returncode == 0 and json.loads(info.stdout)["complete"] is False
    assert json.loads(primopt("db", "info", db, "--json").stdout)["complete"] is True
    run = primopt("extract", part, out, "--k-max", 3, "--allow-partial", "--json")
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["sources"][0]["movements"] == 5


@pytest.mark.e2e
def test_concurrent_extracts_to_one_output_one_wins_and_the_file_is_its_own(small, tmp_path):
    db, _ = small
    out = tmp_path / "p.h5"
    command = [sys.executable, "-m", "primopt.cli", "extract", str(db), str(out), "--json"]
    runs = [
        subprocess.Popen(
            [*command, "--k-max", str(k)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for k in (3, 4, 5)
    ]
    results = [(p, *p.communicate(timeout=300)) for p in runs]
    won = [json.loads(stdout) for p, stdout, _ in results if p.returncode == 0]
    assert len(won) == 1, [(p.returncode, err) for p, _, err in results]
    for p, _, stderr in results:
        if p.returncode != 0:
            assert p.returncode == 2 and stderr.count("\n") == 1 and "Traceback" not in stderr
            assert str(out) in stderr
    from primopt.primitives import load_primitives

    assert load_primitives(out).k_max == won[0]["k_max"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.h5"]


@pytest.mark.e2e
def test_nan_in_input_files_is_refused_at_read_time(small, tmp_path):
    db, prims = small
    good = read_database(db)
    k = int(np.flatnonzero(good.converged)[0])
    bad_db = copy(db, tmp_path / "nan_db.h5")
    with h5py.File(bad_db, "r+") as f:
        f["movements/q"][k, 2, 5] = np.nan
    bad_p = copy(prims, tmp_path / "nan_p.h5")
    with h5py.File(bad_p, "r+") as f:
        f["phi"][0, 0, 3] = np.inf
    refused(primopt("extract", bad_db, tmp_path / "out.h5"), str(bad_db), "movements/q", "nan")
    refused(primopt("primitives", "eval", prims, bad_db), str(bad_db), "nan")
    refused(primopt("primitives", "info", bad_p), str(bad_p), "phi", "nan or inf")
    q0, target = ",".join(map(str, good.q0[1])), ",".join(map(str, good.target[1]))
    reach = primopt("reach", "--primitives", bad_p, "--q0", q0, "--target", target, "--k", 5)
    refused(reach, str(bad_p), "phi")
    assert not (tmp_path / "out.h5").exists()


@pytest.mark.e2e
def test_corrupt_database_attributes_and_indices_are_one_line(small, tmp_path):
    db, _ = small
    samples = copy(db, tmp_path / "samples.h5")
    with h5py.File(samples, "r+") as f:
        f.attrs["samples"] = 7
    refused(primopt("db", "info", samples), str(samples), "samples", "expected")
    index = copy(db, tmp_path / "index.h5")
    with h5py.File(index, "r+") as f:
        f["movements/index"][0] = 10**9
    planned = len(read_database(db).plan)
    refused(primopt("db", "info", index), str(index), "1000000000", f"[0, {planned})")
    folder = tmp_path / "folder.h5"
    folder.mkdir()
    refused(primopt("db", "info", folder), str(folder), "is a folder")
    refused(primopt("primitives", "info", folder), str(folder))
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    refused(primopt("db", "tasks", empty), str(empty), "not an HDF5 file")


@pytest.mark.e2e
def test_a_journal_that_is_a_plain_file_is_one_line(small, tmp_path):
    db, _ = small
    target = copy(db, tmp_path / "db.h5")
    (tmp_path / "db.h5.journal").write_text("not a folder")
    run = primopt("build-db", target, "--grid", "small", "--samples", 30, "--resume", "--quiet")
    refused(run, "db.h5.journal", "not a folder")
    assert target.read_bytes() == db.read_bytes()


@pytest.mark.e2e
def test_bench_and_count_bounds_are_checked_before_work(small, tmp_path):
    db, _ = small
    refused(primopt("bench", "table1", "--tasks", "99999999999999999999"), "--tasks", "100000")
    refused(primopt("bench", "table1", "--seed", -1), "--seed")
    refused(
        primopt("synthesize", "--q0", "0,0,0,0,0,0", "--target", "0,0,0", "--samples", 10**9),
        "--samples",
    )
    refused(primopt("build-db", tmp_path / "x.h5", "--samples", 10**9), "--samples")
    refused(primopt("report", "--robot", db, "--table1-tasks", -1), "--table1-tasks")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.e2e
def test_bench_table1_on_a_recorded_database_is_one_line(tmp_path):
    from toydb import write_db

    recorded = tmp_path / "toy.h5"
    write_db(recorded, 6, 2)  # a database without an arm model in its parameters
    refused(primopt("bench", "table1", "--database", recorded, "--tasks", 1), "synthesized")


@pytest.mark.e2e
def test_model_errors_name_the_real_fault(primitives, tmp_path):
    prims, db = primitives
    q0, target = ",".join(map(str, db.q0[1])), ",".join(map(str, db.target[1]))
    reach = ["reach", "--primitives", prims, "--q0", q0, "--target", target]
    refused(primopt(*reach, "--model", tmp_path / "missing.urdf"), "missing.urdf", "not found")
    from conftest import HRP2_URDF

    text = HRP2_URDF.read_text()
    inverted = tmp_path / "inverted.urdf"
    first = text.index('lower="')
    lower = text[first + 7 : text.index('"', first + 7)]
    up = text.index('upper="', first)
    upper = text[up + 7 : text.index('"', up + 7)]
    inverted.write_text(
        text[:first]
        + f'lower="{upper}"'
        + text[first + 8 + len(lower) : up]
        + f'upper="{lower}"'
        + text[up + 8 + len(upper) :]
    )
    refused(primopt(*reach, "--model", inverted, "--tip-frame", "palm"), "lower limit", "upper")


@pytest.fixture
def dataset():
    from conftest import UE_ADL

    if not (UE_ADL / "subjects.csv").is_file():
        pytest.skip(f"UE-ADL dataset not found at {UE_ADL}")
    return UE_ADL


@pytest.mark.dataset
@pytest.mark.e2e
def test_a_killed_import_leaves_no_database_and_a_rerun_completes(dataset, tmp_path):
    import signal
    import time

    out = tmp_path / "human.h5"
    command = [sys.executable, "-m", "primopt.cli", "import-mocap", str(dataset), str(out)]
    command += ["--subjects", "ADL001,ADL002", "--quiet", "--json"]
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    staging = tmp_path / ".human.h5.importing"
    deadline = time.monotonic() + 300
    while not (staging / "human_models").is_dir() and run.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.005)
    assert run.poll() is None, "the import ended before it could be killed"
    run.send_signal(signal.SIGKILL)
    run.communicate()
    assert not out.exists() and not (tmp_path / "human_models").exists()
    refused(primopt("extract", out, tmp_path / "p.h5"), str(out), "no such database")
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    summary = json.loads(again.stdout)
    db = read_database(out, allow_partial=False)
    assert db.movements == len(db.plan) == summary["imported"] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["human.h5", "human_models"]


@pytest.mark.dataset
@pytest.mark.e2e
def test_one_corrupt_trial_is_rejected_not_the_import(dataset, tmp_path):
    data = tmp_path / "ue-adl"
    (data / "ADL001").mkdir(parents=True)
    copy(dataset / "subjects.csv", data / "subjects.csv")
    copy(dataset / "ADL001" / "ADL001_static.csv", data / "ADL001" / "ADL001_static.csv")
    for i in range(1, 6):
        for suffix in ("", "angles"):
            name = f"ADL001FR{i}{suffix}.csv"
            copy(dataset / "ADL001" / name, data / "ADL001" / name)
    markers = data / "ADL001" / "ADL001FR3.csv"
    lines = markers.read_text().splitlines(keepends=True)
    cells = lines[10].split(",")
    cells[3] = "1e308"
    lines[10] = ",".join(cells)
    markers.write_text("".join(lines))
    out = tmp_path / "h.h5"
    args = ("--subjects", "ADL001", "--tasks", "forward", "--arm", "right", "--json")
    run = primopt("import-mocap", data, out, *args)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert "1e308" in summary["rejected_trials"]["ADL001FR3"]
    good = json.loads(primopt("import-mocap", dataset, tmp_path / "all.h5", *args).stdout)
    assert summary["imported"] == good["imported"] - 1 > 0


@pytest.mark.dataset
@pytest.mark.e2e
def test_readers_of_a_partial_import_refuse_it(dataset, small, tmp_path):
    """A database left by an import killed in an older version: extract and demo refuse it."""
    out = tmp_path / "human.h5"
    run = primopt("import-mocap", dataset, out, "--subjects", "ADL001", "--tasks", "forward")
    assert run.returncode == 0, run.stderr
    m = read_database(out).movements
    partial_copy(out, tmp_path / "part.h5", 2)
    refused(primopt("extract", tmp_path / "part.h5", tmp_path / "p.h5"), f"2 of {m}")
    refused(
        primopt("report", "--human", tmp_path / "part.h5", "--out", tmp_path / "f"), f"2 of {m}"
    )
    assert not (tmp_path / "p.h5").exists()


# ------------------------------------------- another user's links, outputs that are inputs
NOBODY = 65534  # "another owner": the tests run as root, so a file is chown-ed to nobody


@pytest.fixture
def shared(tmp_path):
    """A folder like /tmp (mode 1777), where another user can plant names beside ours."""
    folder = tmp_path / "shared"
    folder.mkdir()
    os.chmod(folder, 0o1777)
    return folder


def planted_link(link: Path, target: Path) -> Path:
    """A symbolic link ``link`` -> ``target`` made by another user (owner: nobody)."""
    link.symlink_to(target)
    os.lchown(link, NOBODY, NOBODY)
    return link


@pytest.fixture
def victim(tmp_path):
    """A file of this user that another user would like overwritten."""
    path = tmp_path / "victim"
    path.write_text("the user's own file")
    return path


def untouched(victim: Path) -> None:
    assert victim.read_text() == "the user's own file" and not victim.is_symlink()


def test_a_planted_link_at_a_temporary_or_lock_name_is_never_followed(shared, victim):
    from primopt import store
    from primopt.errors import DatabaseError

    out = shared / "out.txt"
    for planted in (store.tmp_name(out), store.lock_name(out)):
        planted_link(planted, victim)
        with pytest.raises(DatabaseError, match="link"):
            with store.one_writer(out):
                store.write_text(out, "written")
        untouched(victim)
        assert planted.is_symlink() and not out.exists()
        planted.unlink()
    # a dangling link at the lock name: no empty file appears at its target
    ghost = shared.parent / "ghost"
    planted_link(store.lock_name(out), ghost)
    with pytest.raises(DatabaseError, match="link"):
        with store.one_writer(out):
            pass
    assert not ghost.exists()


def test_another_users_file_at_a_temporary_name_is_not_taken_over(shared, victim):
    from primopt import store
    from primopt.errors import DatabaseError

    out = shared / "out.txt"
    theirs = store.tmp_name(out)
    theirs.write_text("another user's file")
    os.chown(theirs, NOBODY, NOBODY)
    with pytest.raises(DatabaseError, match="another user"):
        store.write_text(out, "written")
    assert theirs.read_text() == "another user's file" and not out.exists()
    theirs.unlink()
    # this user's own leftover (a crash) is replaced as before
    theirs.write_text("a leftover of a crash")
    store.write_text(out, "written")
    assert out.read_text() == "written" and not theirs.exists()


def test_a_journal_folder_that_is_a_link_or_another_users_is_refused(shared, tmp_path):
    from primopt import store
    from primopt.errors import DatabaseError

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    journal = store.journal_dir(shared / "db.h5")
    planted_link(journal, elsewhere)
    with pytest.raises(DatabaseError, match="link"):
        store.lock_folder(journal)
    journal.unlink()
    journal.mkdir()
    os.chown(journal, NOBODY, NOBODY)
    with pytest.raises(DatabaseError, match="owned by uid 65534"):
        store.lock_folder(journal)
    assert list(elsewhere.iterdir()) == [] and list(journal.iterdir()) == []


def test_a_cache_folder_inside_a_world_writable_or_foreign_folder_is_refused(cache, tmp_path):
    for mode, owner, why in ((0o777, 0, "writable by others"), (0o1777, NOBODY, "owned by uid")):
        parent = tmp_path / f"parent{mode:o}{owner}"
        parent.mkdir()
        os.chmod(parent, mode)
        os.chown(parent, owner, owner)
        folder = parent / "cache"
        os.environ["PRIMOPT_CACHE"] = str(folder)
        codegen._warned.clear()
        with pytest.warns(RuntimeWarning, match=why):
            assert build() is None
        assert not folder.exists() or list(folder.iterdir()) == []
    # a sticky folder of root (like /tmp) cannot be swapped by others: accepted
    sticky = tmp_path / "sticky"
    sticky.mkdir()
    os.chmod(sticky, 0o1777)
    os.environ["PRIMOPT_CACHE"] = str(sticky / "cache")
    codegen._warned.clear()
    assert build() is not None


@pytest.mark.e2e
def test_view_extract_and_export_never_follow_a_planted_temporary_link(small, shared, victim):
    db, prims = small
    commands = {  # the output goes in place of OUT
        "out.rrd": ("view", db, "--movements", "0", "--save", "OUT"),
        "p.h5": ("extract", db, "OUT", "--k-max", "3"),
        "e.csv": ("export", db, "--rate", 100, "--movements", "0", "OUT"),
    }
    for name, command in commands.items():
        out = shared / name
        planted_link(out.with_name(name + ".tmp"), victim)
        run = primopt(*(out if word == "OUT" else word for word in command))
        refused(run, f"{name}.tmp", "link")
        untouched(victim)
        assert not out.exists()


@pytest.mark.e2e
def test_build_db_and_extract_never_follow_a_planted_journal_or_lock(small, shared, tmp_path):
    db, _ = small
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = shared / "db.h5"
    planted_link(shared / "db.h5.journal", elsewhere)
    run = primopt("build-db", out, "--grid", "small", "--samples", 20, "--quiet")
    refused(run, "db.h5.journal", "link")
    assert list(elsewhere.iterdir()) == [] and not out.exists()
    ghost = tmp_path / "ghost"
    planted_link(shared / "p.h5.lock", ghost)
    refused(primopt("extract", db, shared / "p.h5"), "p.h5.lock", "link")
    assert not ghost.exists() and not (shared / "p.h5").exists()


@pytest.mark.e2e
def test_an_output_that_is_an_input_is_refused_before_any_work(small, tmp_path):
    db, prims = small
    own = copy(db, tmp_path / "db.h5")
    before = own.read_bytes()
    result = tmp_path / "r.json"
    run = primopt("view", own, "--movements", "0", "--save", tmp_path / "first.rrd")
    assert run.returncode == 0, run.stderr
    solved = reach(prims, read_database(db), {})
    assert solved.returncode == 0, solved.stderr
    result.write_text(solved.stdout)
    kept = result.read_bytes()
    hard = tmp_path / "hard.h5"
    os.link(own, hard)
    soft, rrd = tmp_path / "soft.csv", tmp_path / "soft.rrd"
    soft.symlink_to(own)
    rrd.symlink_to(own)
    linked = tmp_path / "result.rrd"
    linked.symlink_to(result)
    cases = [
        ("export", result, "--rate", 100, result),
        ("export", own, "--rate", 100, "--format", "csv", own),
        ("export", own, "--rate", 100, "--format", "csv", soft),
        ("export", hard, "--rate", 100, "--format", "csv", own),
        ("view", own, "--save", rrd),
        ("view", own, "--against", result, "--save", linked),
    ]
    for command in cases:
        refused(primopt(*command), "an input of this command")
        assert own.read_bytes() == before and result.read_bytes() == kept
    assert soft.is_symlink() and rrd.is_symlink() and hard.stat().st_ino == own.stat().st_ino


@pytest.mark.e2e
def test_concurrent_view_saves_to_one_file_one_writes_and_the_file_verifies(small, tmp_path):
    db, _ = small
    out = tmp_path / "same.rrd"
    command = [sys.executable, "-m", "primopt.cli", "view", str(db), "--save", str(out)]
    runs = [
        subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(3)
    ]
    results = [(p, *p.communicate(timeout=300)) for p in runs]
    codes = sorted(p.returncode for p, _, _ in results)
    for p, _, stderr in results:
        if p.returncode != 0:
            assert p.returncode == 2 and stderr.count("\n") == 1 and "Traceback" not in stderr
            assert str(out) in stderr and "another primopt process" in stderr
    assert codes[0] == 0, [(p.returncode, err) for p, _, err in results]
    verify = subprocess.run(["rerun", "rrd", "verify", str(out)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr[-2000:]
    assert leftovers(tmp_path) == []


@pytest.mark.e2e
def test_a_human_model_name_never_makes_a_malformed_urdf(tmp_path):
    import xml.etree.ElementTree as ET

    for i, name in enumerate(['x"<y>', "a&b", "</robot>"]):
        out = tmp_path / f"m{i}.urdf"
        run = primopt("human-model", out, "--height", 1.75, "--mass", 70, "--name", name)
        if run.returncode == 0:
            root = ET.parse(out).getroot()  # well formed
            assert root.tag == "robot" and name in root.get("name")
        else:
            refused(run, "--name")
            assert not out.exists()
    assert leftovers(tmp_path) == []


def test_a_reader_refuses_a_journal_that_is_a_link(shared, tmp_path):
    from toydb import write_db

    from primopt.errors import DatabaseError

    db = shared / "db.h5"
    write_db(db, 4, 2)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "00000001.h5").write_bytes(b"planted entry")
    (shared / "db.h5.journal").rmdir()  # the writer's own, empty once it closed
    planted_link(shared / "db.h5.journal", elsewhere)
    with pytest.raises(DatabaseError, match="symbolic link"):
        read_database(db)


# ------------------------------------------------------------------- meshes and model loads
#: The bundled HRP-2 arm's URDF text (its links carry no mesh).
HRP2_URDF = (Path(__file__).resolve().parents[1] / "primopt/models/hrp2_right_arm.urdf").read_text()


def stl(path: Path, mark: str) -> Path:
    """An ASCII STL file of one triangle named ``mark`` (the name is a searchable mark)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        f"solid {mark}\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\n"
        f"vertex 0 0.1 0\nendloop\nendfacet\nendsolid {mark}\n"
    )
    return path


def with_meshes(text: str, link: str, *names: str) -> str:
    """``text`` with one ``<visual>`` mesh per name on ``link``."""
    visuals = "".join(
        f'<visual><geometry><mesh filename="{name}"/></geometry></visual>' for name in names
    )
    old = f'<link name="{link}">'
    assert old in text
    return text.replace(old, old + visuals)


def reach_file(arm, path: Path) -> Path:
    from primopt.metrics import min_jerk

    tau = np.linspace(0.0, 1.0, 5)
    q = np.outer(1 - tau, arm.rest_posture) + np.outer(tau, arm.rest_posture + 0.2)
    hand = arm.hand(q)
    reference = min_jerk(hand[0], hand[-1], tau)
    body = {"q": q.tolist(), "hand": hand.tolist(), "reference": reference.tolist()}
    path.write_text(json.dumps(body))
    return path


def test_meshes_outside_the_urdf_package_are_never_read(tmp_path):
    from primopt import viz
    from primopt.arm import ArmModel

    secret = stl(tmp_path / "home" / "secret.stl", "SECRETMESHMARK")
    package = tmp_path / "pkg"
    (package / "urdf").mkdir(parents=True)
    (package / "package.xml").write_text("<package><name>pkg</name></package>")
    stl(package / "meshes" / "arm.stl", "OWNMESHMARK")
    (package / "urdf" / "link.stl").symlink_to(secret)
    urdf = package / "urdf" / "arm.urdf"
    text = with_meshes(
        HRP2_URDF, "forearm_link", "../meshes/arm.stl", "package://pkg/meshes/arm.stl"
    )
    hostile = [
        f"file://{secret}",
        "../../home/secret.stl",
        str(secret),
        "link.stl",
        "package://pkg/../home/secret.stl",
        "package://home/secret.stl",
    ]
    urdf.write_text(with_meshes(text, "upper_arm_link", *hostile))
    arm = ArmModel(urdf, "palm")
    with pytest.warns(RuntimeWarning) as warned:
        out = viz.view(
            reach_file(arm, tmp_path / "r.json"),
            model=str(urdf),
            tip_frame="palm",
            save=tmp_path / "r.rrd",
        )
    recording = Path(out).read_bytes()
    assert b"OWNMESHMARK" in recording  # the package's own mesh is drawn (the mark is findable)
    assert b"SECRETMESHMARK" not in recording
    said = " ".join(str(w.message) for w in warned)
    for name in hostile[:5]:
        assert f"{name!r}" in said and "not read" in said, said  # each refusal says so


def test_a_database_arm_draws_meshes_only_from_the_file_holding_its_embedded_text(tmp_path):
    from primopt.arm import ArmModel, ArmSpec
    from primopt.viz.robot import link_visuals

    stl(tmp_path / "meshes" / "arm.stl", "OWNMESHMARK")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(with_meshes(HRP2_URDF, "forearm_link", "meshes/arm.stl"))
    spec = ArmSpec.from_dict(ArmSpec.resolve(str(urdf), tip_frame="palm").to_dict())
    assert [v.link for v in link_visuals(ArmModel.from_spec(spec))] == ["forearm_link"]
    # the file the database names is swapped for one drawing a secret: its meshes are not read
    stl(tmp_path / "secret.stl", "SECRETMESHMARK")
    urdf.write_text(with_meshes(HRP2_URDF, "forearm_link", "secret.stl"))
    arm = ArmModel.from_spec(spec)
    assert arm.urdf_path is None and link_visuals(arm) == []
    assert "secret" not in arm.spec.urdf


def broken_inertial(link: str, mass: str, inertia: str) -> str:
    """HRP-2's URDF with ``link``'s mass value and inertia element replaced."""
    start = HRP2_URDF.index(f'<link name="{link}">')
    end = HRP2_URDF.index("</link>", start)
    body = re.sub(r'<mass value="[^"]*"/>', f'<mass value="{mass}"/>', HRP2_URDF[start:end])
    body = re.sub(r"<inertia [^>]*/>", inertia, body)
    return HRP2_URDF[:start] + body + HRP2_URDF[end:]


def inertia(ixx: str = "0.01", ixy: str = "0", izz: str = "0.002") -> str:
    return f'<inertia ixx="{ixx}" iyy="0.01" izz="{izz}" ixy="{ixy}" ixz="0" iyz="0"/>'


POSITIVE = inertia()


@pytest.mark.parametrize(
    ("mass", "inertia", "words"),
    [
        ("nan", POSITIVE, "mass nan"),
        ("-1.8", POSITIVE, "mass -1.8"),
        ("abc", POSITIVE, "cannot be read"),
        ("1.8", inertia(ixx="nan"), "not finite"),
        ("1.8", inertia(ixy="0.05"), "positive semi-definite"),
        ("1.8", inertia(izz="-0.002"), "positive semi-definite"),
        ("0", POSITIVE, "mass 0 kg with a non-zero inertia"),
    ],
)
def test_bad_masses_and_inertias_on_a_moving_link_name_the_urdf_and_the_link(
    tmp_path, mass, inertia, words
):
    from primopt.arm import ArmModel
    from primopt.errors import ModelError

    urdf = tmp_path / "broken.urdf"
    urdf.write_text(broken_inertial("upper_arm_link", mass, inertia))
    with pytest.raises(ModelError, match=re.escape(words)) as error:
        ArmModel(urdf, "palm")
    assert "broken.urdf" in str(error.value) and "'upper_arm_link'" in str(error.value)


def test_a_joint_moving_no_mass_is_refused_but_off_arm_links_are_not_checked(tmp_path):
    from primopt.arm import ArmModel
    from primopt.errors import ModelError

    zero = '<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>'
    text = HRP2_URDF
    for link in (
        "shoulder_pitch_link",
        "shoulder_roll_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_yaw_link",
        "hand_link",
    ):
        start = text.index(f'<link name="{link}">')
        end = text.index("</link>", start)
        body = re.sub(r'<mass value="[^"]*"/>', '<mass value="0"/>', text[start:end])
        text = text[:start] + re.sub(r"<inertia [^>]*/>", zero, body) + text[end:]
    urdf = tmp_path / "massless.urdf"
    urdf.write_text(text)
    with pytest.raises(ModelError, match="massless.urdf: joint 'R_SHOULDER_P' moves no inertia"):
        ArmModel(urdf, "palm")
    # masses kept, every inertia zero: the point masses lie on the shoulder yaw's axis
    points = tmp_path / "points.urdf"
    points.write_text(re.sub(r"<inertia [^>]*/>", zero, HRP2_URDF))
    with pytest.raises(ModelError, match="points.urdf: joint 'R_SHOULDER_Y' moves no inertia"):
        ArmModel(points, "palm")
    # a broken link the arm does not move (above its base) is left to the replay's repair
    off = tmp_path / "off.urdf"
    off.write_text(broken_inertial("shoulder_pitch_link", "nan", POSITIVE))
    joints = ["R_SHOULDER_R", "R_SHOULDER_Y", "R_ELBOW_P", "R_WRIST_Y", "R_WRIST_P"]
    arm = ArmModel(off, "palm", joints=joints)
    assert arm.n == 5


# ------------------------------------------------------------------- bounded reading
def test_devices_and_deep_json_are_refused_with_one_bounded_read(tmp_path):
    from primopt.cli.reach import _reach_tasks
    from primopt.errors import DatabaseError
    from primopt.files import read_reach_results
    from primopt.tasks.grids import read_targets

    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    nested = tmp_path / "nested.json"
    nested.write_text("[" * 65 + "]" * 65)  # parses, but deeper than the bound
    for path in ("/dev/zero", deep, nested):
        with pytest.raises(InputError, match=r"--tasks.*(bytes|levels)"):
            _reach_tasks(str(path))
        with pytest.raises(DatabaseError, match=rf"{re.escape(str(path))}: .*(bytes|levels)"):
            read_reach_results(path)
    with pytest.raises(InputError, match=r"--targets.*more than \d+ bytes"):
        read_targets("/dev/zero")
    with pytest.raises(InputError, match=r"--targets.*levels"):
        read_targets(deep)


@pytest.mark.e2e
def test_reach_tasks_from_a_device_is_one_line_not_a_hang(primitives, tmp_path):
    prims, _ = primitives
    run = primopt("reach", "--primitives", prims, "--tasks", "/dev/zero", timeout=120)
    refused(run, "--tasks", "/dev/zero", "bytes")


# ------------------------------------------------------------------- malformed fields, one line
@pytest.mark.e2e
def test_malformed_database_and_primitives_fields_are_one_line_naming_file_and_field(
    small, tmp_path
):
    from toydb import write_db

    db, prims = small
    listed = copy(db, tmp_path / "listed.h5")
    with h5py.File(listed, "r+") as f:
        f.attrs["params"] = json.dumps([1, 2, 3])
    refused(primopt("db", "info", listed), str(listed), "params", "list")
    refused(primopt("extract", listed, tmp_path / "out.h5"), str(listed), "params", "list")
    deep = copy(db, tmp_path / "deep.h5")
    with h5py.File(deep, "r+") as f:
        f.attrs["params"] = "[" * 100_000 + "]" * 100_000
    refused(primopt("db", "info", deep), str(deep), "params", "levels")
    for i, sources in enumerate(['{"path": "x"}', "[1, 2]", '[{"path": 3}]', "[[[["]):
        bad = copy(prims, tmp_path / f"sources{i}.h5")
        with h5py.File(bad, "r+") as f:
            f.attrs["sources"] = sources
        refused(primopt("primitives", "info", bad), str(bad), "sources")
    other = tmp_path / "other.h5"
    write_db(other, 12, 3, samples=15)
    refused(primopt("primitives", "eval", prims, other), str(other), str(prims), "samples")
    assert not (tmp_path / "out.h5").exists()


@pytest.mark.e2e
def test_reach_results_cut_short_or_nan_are_refused_by_view_and_export(primitives, tmp_path):
    prims, db = primitives
    q0, target = ",".join(map(str, db.q0[1])), ",".join(map(str, db.target[1]))
    args = ("--primitives", prims, "--q0", q0, "--target", target, "--k", 5, "--json")
    run = primopt("reach", *args)
    assert run.returncode == 0, run.stderr
    good = json.loads(run.stdout)
    cut = tmp_path / "cut.json"
    cut.write_text(json.dumps({**good, "q": good["q"][:3]}))
    nan = tmp_path / "nan.json"
    q = np.array(good["q"])
    q[4, 2] = np.nan
    nan.write_text(json.dumps({**good, "q": q.tolist()}))  # Python's JSON writes NaN
    for bad, words in ((cut, ("q", "(3,")), (nan, ("q", "nan"))):
        refused(primopt("export", bad, "--rate", 100, tmp_path / "e.json"), str(bad), *words)
        refused(primopt("view", bad, "--save", tmp_path / "v.rrd"), str(bad), *words)
    assert not (tmp_path / "e.json").exists() and not (tmp_path / "v.rrd").exists()


def test_duplicate_joints_are_named(tmp_path):
    from primopt.arm import ArmModel

    joints = ["R_SHOULDER_P", "R_SHOULDER_R", "R_SHOULDER_R", "R_ELBOW_P"]
    with pytest.raises(InputError, match=r"distinct joint names \(\['R_SHOULDER_R'\] twice\)"):
        ArmModel.from_spec("hrp2", joints=tuple(joints))


@pytest.mark.e2e
def test_report_refuses_a_recorded_database_as_the_robot_one(tmp_path):
    from toydb import write_db

    human = tmp_path / "human.h5"
    write_db(human, 12, 3, participants=3)
    with h5py.File(human, "r+") as f:
        f.attrs["source"] = "recorded"
    run = primopt("report", "--robot", human, "--out", tmp_path / "out")
    refused(run, "--robot", str(human), "synthesized")
    assert not (tmp_path / "out").exists()


@pytest.mark.e2e
def test_report_says_when_k_max_is_reduced_to_the_rank(tmp_path):
    from toydb import write_db

    db = tmp_path / "db.h5"
    write_db(db, 12, 3)
    run = primopt("report", "--robot", db, "--out", tmp_path / "out", "--k-max", 50)
    assert run.returncode == 0, run.stderr
    assert "--k-max 50 reduced to the rank of: robot 3" in run.stderr, run.stderr


# ------------------------------------------------------------------- Dask's scratch folder
#: Modules a build or a batch reach may import after its LocalCluster started: in the client
#: (the scheduler and the nannies live there) or in a worker process.
PLANTED_MODULES = ("pandas", "casadi", "pinocchio", "scipy", "primopt", "bokeh", "lz4")


#: A planted package: it leaves a mark, then steps aside for the real module (so that the
#: command runs on and the test sees the mark rather than a hang).
PLANTED_INIT = """import importlib, os, sys
with open({mark!r}, "a") as f:
    f.write({name!r} + "\\n")
_scratch = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:] = [p for p in sys.path if not os.path.abspath(p or ".").startswith(_scratch)]
del sys.modules[{name!r}]
sys.modules[{name!r}] = importlib.import_module({name!r})
"""


@pytest.fixture
def short_tmp() -> Iterator[Path]:
    """A fresh folder with a short path, removed after the test.

    A ``TMPDIR`` under pytest's ``tmp_path`` (longer still in a pytest-xdist worker's
    ``popen-gw0``) puts the forkserver's socket that Dask's workers start from beyond the 107
    characters a Unix socket's path may have, and the workers fail to start.
    """
    folder = Path(tempfile.mkdtemp(prefix="po"))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def shared_scratch(tmp_path: Path, mark: Path) -> Path:
    """A private ``TMPDIR`` (mode 1777, like /tmp) holding ``dask-scratch-space`` as another user
    would make it: mode 0777, owned by nobody (when the tests run as root), and in it packages
    that append their name to ``mark`` when imported (:data:`PLANTED_INIT`)."""
    tmpdir = tmp_path / "t"
    tmpdir.mkdir()
    os.chmod(tmpdir, 0o1777)
    scratch = tmpdir / "dask-scratch-space"
    scratch.mkdir()
    for name in PLANTED_MODULES:
        (scratch / name).mkdir()
        (scratch / name / "__init__.py").write_text(PLANTED_INIT.format(mark=str(mark), name=name))
    if os.geteuid() == 0:
        for path in [scratch, *scratch.rglob("*")]:
            os.chown(path, 65534, 65534)
    for path in [scratch, *scratch.iterdir()]:
        os.chmod(path, 0o777)
    return tmpdir


def open_to_others(path: str) -> str | None:
    """The first of ``path`` and its parents that others may write to (no sticky bit), if any."""
    folder = os.path.abspath(path or ".")
    while os.path.exists(folder):
        mode = os.stat(folder).st_mode
        if mode & 0o002 and not mode & 0o1000:
            return folder
        if folder == "/":
            return None
        folder = os.path.dirname(folder)
    return None


@pytest.mark.e2e
def test_nothing_on_sys_path_of_a_local_cluster_is_writable_by_others():
    before = list(sys.path)
    with dask_client(workers=2) as client:
        paths = {"client": list(sys.path)}
        paths.update(client.run(lambda: __import__("sys").path[:]))
        added = sorted({p for ps in paths.values() for p in ps} - set(before))
        assert added and all("dask-scratch-space" in p for p in added), added
        scratch = Path(added[0].split(os.sep + "dask-scratch-space")[0])
        assert scratch.stat().st_mode & 0o777 == 0o700 and scratch.stat().st_uid == os.geteuid()
        assert all(Path(p).is_relative_to(scratch) for p in added), (scratch, added)
        for who, ps in paths.items():
            assert [p for p in ps if open_to_others(p)] == [], who
    assert sys.path == before and not scratch.exists()  # taken off sys.path, removed


@pytest.mark.e2e
def test_build_db_never_imports_from_a_shared_dask_scratch_folder(tmp_path, short_tmp):
    mark = tmp_path / "mark"
    tmpdir = shared_scratch(short_tmp, mark)
    out, targets = tmp_path / "db.h5", tmp_path / "targets.json"
    targets.write_text(json.dumps([[0.35, -0.15, -0.08], [0.35, 0.05, -0.2]]))  # 4 movements
    env = {**os.environ, "TMPDIR": str(tmpdir)}
    args = ["--targets", targets, "--samples", 20, "--workers", 2, "--quiet"]
    run = primopt("build-db", out, *args, env=env, timeout=300)
    assert not mark.exists(), mark.read_text()
    assert run.returncode == 0, run.stderr[-3000:]
    assert len(read_database(out).index) == 4  # every movement stored
    # nothing of the build was left in, or made beside, the planted folder
    assert sorted(p.name for p in tmpdir.iterdir()) == ["dask-scratch-space"]
    assert sorted(p.name for p in (tmpdir / "dask-scratch-space").iterdir()) == sorted(
        PLANTED_MODULES
    )


@pytest.mark.e2e
def test_batch_reach_never_imports_from_a_shared_dask_scratch_folder(
    primitives, tmp_path, short_tmp
):
    prims, db = primitives
    mark = tmp_path / "mark"
    tmpdir = shared_scratch(short_tmp, mark)
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps([task(db, k) for k in range(4)]))
    env = {**os.environ, "TMPDIR": str(tmpdir)}
    args = ["--primitives", prims, "--tasks", path, "--k", 10, "--workers", 2]
    run = primopt("reach", *args, env=env, timeout=300)
    assert not mark.exists(), mark.read_text()
    assert run.returncode == 0, run.stderr[-3000:]
    lines = [json.loads(line) for line in run.stdout.splitlines()]
    assert [line["status"] for line in lines] == ["ok"] * 4
    assert sorted(p.name for p in tmpdir.iterdir()) == ["dask-scratch-space"]


# ------------------------------------------------------------------- a scheduler you name
#: A server on 127.0.0.1 that accepts and then stays silent (``send`` None) or sends ``send``
#: and keeps the connection open; yields its ``tcp://`` address (the re-run script's own).
fake_scheduler = load_script("hostile_rerun").fake_scheduler


def build_on(
    scheduler: str, out: Path, *extra: object, timeout: float = 120
) -> subprocess.CompletedProcess:
    args = ["--grid", "small", "--samples", 20, "--quiet", "--scheduler", scheduler, *extra]
    return primopt("build-db", out, *args, timeout=timeout)


@pytest.mark.e2e
@pytest.mark.parametrize(
    "send, words",
    [
        (None, ("did not answer within 30 s",)),
        (np.random.default_rng(23).bytes(1 << 16), ("does not speak Dask's protocol",)),
        # a frame count of 2^60: the length Dask would allocate for (1.43 EiB in the issue)
        ((1 << 60).to_bytes(8, "little") * 64, ("does not speak Dask's protocol",)),
    ],
    ids=["silent", "random-bytes", "huge-frame"],
)
def test_a_silent_or_garbled_scheduler_is_one_line_within_the_timeout(send, words, tmp_path):
    out = tmp_path / "db.h5"
    with fake_scheduler(send) as address:
        start = time.monotonic()
        run = build_on(address, out)
        wall = time.monotonic() - start
    refused(run, address, *words, code=ClusterError.exit_code)
    assert wall < 60, wall
    assert not out.exists()


@pytest.mark.e2e
def test_scheduler_certificates_are_checked_before_any_work(tmp_path):
    out, pem = tmp_path / "db.h5", tmp_path / "ca.pem"
    pem.write_text("not a certificate\n")
    refused(build_on("tls://127.0.0.1:9", out), "tls-ca")  # no CA: neither option nor config
    refused(build_on("tcp://127.0.0.1:9", out, "--tls-ca", pem), "tls://")
    refused(build_on("tls://127.0.0.1:9", out, "--tls-ca", tmp_path / "missing.pem"), "tls-ca")
    refused(build_on("tls://127.0.0.1:9", out, "--tls-ca", pem), "tls-cert")  # none given
    refused(build_on("tls://127.0.0.1:9", out, "--tls-ca", pem, "--tls-cert", pem), "PEM")
    refused(build_on("tls://127.0.0.1:9", out, "--tls-key", pem), "tls-cert")
    no_scheduler = primopt("build-db", out, "--grid", "small", "--tls-ca", pem)
    refused(no_scheduler, "scheduler", "tls://")
    assert not out.exists()


def self_signed(folder: Path) -> dict[str, Path]:
    """A CA and a certificate it signs for 127.0.0.1 (PEM files; scheduler, worker, client)."""
    import datetime
    import ipaddress

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    def name(text: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, text)])

    now = datetime.datetime.now(datetime.UTC)
    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder(
            subject_name=name("primopt test CA"), issuer_name=name("primopt test CA")
        )
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    leaf = (
        x509.CertificateBuilder(subject_name=name("127.0.0.1"), issuer_name=ca.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(
            x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    files = {"ca": folder / "ca.pem", "cert": folder / "cert.pem", "key": folder / "key.pem"}
    files["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    files["cert"].write_bytes(leaf.public_bytes(serialization.Encoding.PEM))
    files["key"].write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )
    os.chmod(files["key"], 0o600)
    return files


@pytest.mark.e2e
def test_build_db_on_a_tls_scheduler(tmp_path):
    pytest.importorskip("cryptography")
    pem = self_signed(tmp_path)
    dask_tls = ["--tls-ca-file", pem["ca"], "--tls-cert", pem["cert"], "--tls-key", pem["key"]]
    ours = ["--tls-ca", pem["ca"], "--tls-cert", pem["cert"], "--tls-key", pem["key"]]
    file = tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1"]
        + ["--port", "0", "--protocol", "tls", "--no-dashboard", "--scheduler-file", file]
        + dask_tls,
        **quiet,
    )
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not file.exists():
            assert time.monotonic() < deadline and scheduler.poll() is None, "no scheduler"
            time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tls://127.0.0.1:")
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1"]
            + ["--no-dashboard", "--host", "127.0.0.1", "--local-directory", tmp_path / "w"]
            + dask_tls,
            **quiet,
        )
        out = tmp_path / "db.h5"
        plain = build_on(address.replace("tls://", "tcp://"), out)  # no TLS: refused, one line
        refused(plain, "tcp://", code=ClusterError.exit_code)
        run = build_on(address, out, *ours, timeout=600)
        assert run.returncode == 0, run.stderr[-3000:]
        assert len(read_database(out).index) == 16
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=30)


@pytest.mark.e2e
def test_a_journal_entry_whose_name_lies_is_never_read_and_blocks_nothing(tmp_path):
    """Named movement 2, holding movement 1: one warning line, movement 2 counts as not stored."""
    import shutil

    from primopt.database import DatabaseWriter
    from primopt.store import journal_dir
    from primopt.synthesis.build import database_plan
    from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, solve_task
    from primopt.tasks.grids import REST_POSTURE, grid
    from primopt.tasks.sequence import make_plan

    config = SynthesisConfig(settings=OCPSettings(samples=20))
    plan, arm = make_plan(grid("small"), "pairs", REST_POSTURE), config.arm()
    out = tmp_path / "d.h5"
    attrs = {"source": "synthesized", "model_name": arm.name, "model_sha256": arm.urdf_sha256}
    writer = DatabaseWriter.create(
        out, plan=database_plan(plan), attrs=attrs, params=config.params(arm), samples=20,
        n_joints=arm.n, checkpoint_every=100, checkpoint_s=1e9,
    )  # fmt: skip
    for i in (0, 1):
        writer.write(i, solve_task(config, plan.task(i, REST_POSTURE)))
    writer._unlock()  # killed before its checkpoint: the movements are journal entries
    journal = journal_dir(out)
    shutil.copy(journal / "00000001.h5", journal / "00000002.h5")
    with pytest.warns(RuntimeWarning, match="00000002.h5: holds movement 1, not the one its"):
        db = read_database(out, allow_partial=True)
    assert sorted(db.index.tolist()) == [0, 1]
    info = primopt("db", "info", out, "--json")
    assert info.returncode == 0 and json.loads(info.stdout)["movements"] == 2
    assert info.stderr.splitlines() == [
        f"primopt: warning: {journal / '00000002.h5'}: holds movement 1, not the one its name "
        "says; not read"
    ]
    args = ("--grid", "small", "--samples", 20, "--workers", 1, "--no-compile", "--quiet")
    resumed = primopt("build-db", out, *args, "--resume", "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout)["solved"] == len(plan.start_index) - 2
    rebuilt = read_database(out)
    assert sorted(rebuilt.index.tolist()) == list(range(len(plan.start_index)))
    k = rebuilt.index.tolist().index(2)
    np.testing.assert_allclose(rebuilt.target[k], plan.grid_points[plan.target_index[2]])


# ------------------------------------------------- round two: a refusing disk, tampered arms
def under_file_limit(limit: int) -> Callable[[], None]:
    """A ``preexec_fn`` that limits the files the command writes to ``limit`` bytes."""
    import resource

    def limits() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return limits


@pytest.mark.e2e
@pytest.mark.parametrize(
    "command, out, limit",
    [
        (("extract", "{db}", "{out}", "--k-max", 5), "p.h5", 4096),
        (("view", "{db}", "--save", "{out}", "--quiet"), "v.rrd", 4096),
        (("export", "{db}", "{out}", "--rate", 100, "--fit-limits", "--quiet"), "e.npz", 4096),
        (("human-model", "{out}", "--height", 1.7, "--mass", 60), "h.urdf", 512),
    ],
    ids=["extract", "view-save", "export", "human-model"],
)
def test_a_file_size_limit_is_one_line_naming_the_file_and_leaves_nothing(
    small, tmp_path, command, out, limit
):
    """Under ``ulimit -f`` (HDF5 used to print dozens of tracebacks, then segfault)."""
    db, _ = small
    out = tmp_path / out
    args = [str(a).format(db=db, out=out) for a in command]
    run = primopt(*args, preexec_fn=under_file_limit(limit), timeout=300)
    refused(run, f"{out}: not written (File too large", code=1)
    assert not out.exists() and leftovers(tmp_path) == []
    assert primopt(*args, timeout=300).returncode == 0  # the same command, no limit: written
    assert out.stat().st_size > limit


@pytest.mark.e2e
def test_a_build_under_a_file_size_limit_stops_with_one_line_and_resumes(tmp_path):
    out = tmp_path / "db.h5"
    args = ("--grid", "small", "--samples", 20, "--workers", 1, "--no-compile", "--quiet")
    run = primopt("build-db", out, *args, preexec_fn=under_file_limit(48 * 1024), timeout=300)
    refused(run, f"{out}: not written (File too large", code=1)
    assert leftovers(tmp_path) == []
    # what fitted is stored: journal entries (small files) whose merge into db.h5 failed
    assert 0 < read_database(out, allow_partial=True).movements <= 16
    assert out.stat().st_size <= 48 * 1024
    resumed = primopt("build-db", out, *args, "--resume", timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert read_database(out).movements == 16 and out.stat().st_size > 48 * 1024


@pytest.mark.e2e
def test_standard_output_on_a_full_device_is_one_line(small):
    db, prims = small
    for args in (("db", "info", db), ("primitives", "info", prims, "--json")):
        with open("/dev/full", "w") as full:
            run = subprocess.run(
                [sys.executable, "-m", "primopt.cli", *map(str, args)],
                stdout=full,
                stderr=subprocess.PIPE,
                text=True,
                timeout=120,
            )
        assert run.stderr == "primopt: error: standard output: No space left on device\n"
        assert run.returncode == 1


def tamper(src: Path, dst: Path, change: Callable[[dict, h5py.File], None]) -> Path:
    """A copy of database ``src`` whose embedded arm ``change(params, file)`` edits."""
    copy(src, dst)
    with h5py.File(dst, "r+") as f:
        params = json.loads(f.attrs["params"])
        change(params, f)
        f.attrs["params"] = json.dumps(params)
    return dst


def sha(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()


def heavier(params: dict, f: h5py.File) -> str:
    """The embedded URDF's first mass changed; returns the new text."""
    urdf = params["arm"]["urdf"].replace('<mass value="', '<mass value="1', 1)
    params["arm"]["urdf"] = urdf
    return urdf


def stale_file_hash(params: dict, f: h5py.File) -> None:
    params["arm"]["urdf_sha256"] = sha(heavier(params, f))  # the file's model_sha256 is stale


def negative_masses(params: dict, f: h5py.File) -> None:
    urdf = re.sub(r'<mass value="([0-9.]+)"', r'<mass value="-\1"', params["arm"]["urdf"])
    params["arm"]["urdf"] = urdf
    params["arm"]["urdf_sha256"] = f.attrs["model_sha256"] = sha(urdf)  # every hash agrees


@pytest.mark.e2e
@pytest.mark.parametrize(
    "change, words",
    [
        (heavier, ("params.arm.urdf is not the text of params.arm.urdf_sha256",)),
        (stale_file_hash, ("params.arm.urdf has sha256", "model_sha256")),
        (negative_masses, ("params.arm", "the embedded arm does not load", "mass -")),
    ],
    ids=["own-hash-stale", "file-hash-stale", "negative-masses"],
)
def test_a_tampered_embedded_arm_is_refused_by_every_command_that_uses_it(
    small, tmp_path, change, words
):
    """extract used to write primitives of it (that reach refused later); export used it."""
    db = tamper(small[0], tmp_path / "t.h5", change)
    outs = {"extract": tmp_path / "p.h5", "export": tmp_path / "e.csv", "view": tmp_path / "v.rrd"}
    runs = {
        "extract": primopt("extract", db, outs["extract"], "--k-max", 5),
        "export": primopt("export", db, outs["export"], "--rate", 100, "--fit-limits"),
        "view": primopt("view", db, "--save", outs["view"], "--quiet"),
    }
    for name, run in runs.items():
        refused(run, str(db), *words)
        assert not outs[name].exists(), name
    assert leftovers(tmp_path) == []


@pytest.mark.dataset
@pytest.mark.e2e
def test_a_tampered_models_folder_is_refused_naming_the_urdf(adl001_forward, tmp_path):
    recorded, _ = adl001_forward
    db = copy(recorded, tmp_path / "human.h5")
    models = tmp_path / "human_models"
    shutil.copytree(recorded.with_name("human_models"), models)
    urdf = next(models.glob("*.urdf"))
    urdf.write_text(urdf.read_text().replace('<mass value="', '<mass value="-', 1))
    for args, out in (
        (("extract", db, tmp_path / "p.h5", "--k-max", 3), tmp_path / "p.h5"),
        (("view", db, "--save", tmp_path / "v.rrd", "--quiet"), tmp_path / "v.rrd"),
    ):
        refused(primopt(*args), str(urdf), "differs from the model_sha256")
        assert not out.exists()


@contextlib.contextmanager
def dask_process(*args: str) -> Iterator[subprocess.Popen]:
    """A ``dask`` scheduler or worker process (``python -m distributed.cli.dask_<args>``)."""
    process = subprocess.Popen(
        [sys.executable, "-m", f"distributed.cli.dask_{args[0]}", *args[1:]],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        yield process
    finally:
        process.kill()
        process.wait(30)


def wait_listening(port: int, timeout: float = 30) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"nothing listens on port {port}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.e2e
def test_a_scheduler_no_worker_joins_or_that_stalls_mid_build_is_one_line(tmp_path):
    """A real scheduler: with no worker, then stopped (SIGSTOP) once the build has begun."""
    import signal

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    options = ("--host", "127.0.0.1", "--port", str(port), "--no-dashboard")
    options += ("--dashboard-address", "127.0.0.1:0")  # its HTTP routes: not on 0.0.0.0:8787
    with dask_process("scheduler", *options) as scheduler:
        wait_listening(port)
        start = time.monotonic()
        run = build_on(address, tmp_path / "a.h5", "--scheduler-timeout", 2, timeout=60)
        refused(run, address, "has no worker: none joined within 2 s", code=1)
        assert time.monotonic() - start < 30
        worker = ("worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard")
        with dask_process(*worker):
            out = tmp_path / "b.h5"
            args = ["build-db", out, "--grid", "small", "--samples", 20, "--no-compile"]
            args += ["--quiet", "--scheduler", address, "--scheduler-timeout", 3]
            with subprocess.Popen(
                [sys.executable, "-m", "primopt.cli", *map(str, args)],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            ) as build:
                journal = tmp_path / "b.h5.journal"
                deadline = time.monotonic() + 120
                while not (journal.is_dir() and any(journal.iterdir())):
                    assert build.poll() is None and time.monotonic() < deadline, build.stderr
                    time.sleep(0.05)
                scheduler.send_signal(signal.SIGSTOP)  # the handshake done, then silence
                try:
                    _, stderr = build.communicate(timeout=60)
                finally:
                    scheduler.send_signal(signal.SIGCONT)
    assert build.returncode == 1, stderr
    assert stderr.strip().splitlines()[-1] == (
        "primopt: error: the Dask cluster stopped answering (nothing within 3 s)"
    )
    assert "Traceback" not in stderr
    done = read_database(out, allow_partial=True).movements
    assert 0 < done < 16  # what was stored stays (build-db --resume continues it)


@pytest.mark.e2e
def test_report_and_demo_outputs_apart_from_their_inputs(small, tmp_path):
    db = copy(small[0], tmp_path / "db.h5")
    before = db.read_bytes()
    for out in (tmp_path, ".", ".."):  # the folder holding the input, or one above it
        run = primopt("report", "--robot", db, "--out", out, cwd=tmp_path)
        refused(run, "--out", "a folder apart from the inputs")
    refused(primopt("report", "--robot", db, "--out", db), "--out", "a folder (this is a file)")
    dataset = tmp_path / "ds"
    dataset.mkdir()
    (dataset / "subjects.csv").write_text("participant,sex\n")
    refused(primopt("demo", "--dataset", dataset, "--out", dataset / "out"), "apart from")
    refused(primopt("demo", "--dataset", tmp_path / "none", "--out", tmp_path / "d"), "none")
    assert db.read_bytes() == before and not (dataset / "out").exists()
    assert not (tmp_path / "d").exists()


@pytest.mark.e2e
@pytest.mark.parametrize("code", ["../evil", "a/b", "A\x00B", "A\x1bB", "A\nB"])
def test_a_participant_code_that_is_not_a_plain_name_is_refused(tmp_path, code):
    """The code names the models and their folders: never a path, NUL or control character."""
    dataset = tmp_path / "ds"
    dataset.mkdir()
    head = "participant,sex,height_m,mass_kg,left_upper_arm_mm,left_forearm_mm"
    head += ",right_upper_arm_mm,right_forearm_mm\n"
    quoted = '"' + code.replace('"', '""') + '"'
    (dataset / "subjects.csv").write_text(head + f"{quoted},F,1.7,60,300,250,300,250\n")
    run = primopt("import-mocap", dataset, tmp_path / "o.h5")
    refused(run, "subjects.csv: line 2, participant")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
    (dataset / "subjects.csv").write_bytes(b"\xff\xfe\x00")
    refused(primopt("import-mocap", dataset, tmp_path / "o.h5"), "not a UTF-8 CSV table")


@pytest.mark.e2e
def test_extract_k_max_above_the_rank_names_the_valid_range(small, tmp_path):
    run = primopt("extract", small[0], tmp_path / "p.h5", "--k-max", 50)
    refused(run, "k_max: got 50", "in [1, 16]")
    assert not (tmp_path / "p.h5").exists()


def _built(key: str, seconds: float = 120.0) -> str | None:
    """The background build of ``key`` once installed (None after ``seconds``)."""
    deadline = time.monotonic() + seconds
    while codegen.built(key) is None and time.monotonic() < deadline:
        time.sleep(0.05)
    return codegen.built(key)


def test_a_background_build_is_not_waited_for(cache):
    """``wait=False``: None at once, the verified library once gcc has built it."""
    key = "hostile_square_background"
    assert codegen.library(key, [square()], what="a test", one_file=True, wait=False) is None
    lib = _built(key)
    assert lib is not None and Path(lib).parent == cache and codegen.verified(Path(lib)) is None
    assert codegen.library(key, [square()], what="a test", one_file=True, wait=False) == lib
    f = ca.external("hostile_square", lib)
    np.testing.assert_array_equal(np.array(f([1.0, 2.0, 3.0])).ravel(), [1.0, 4.0, 9.0])
    assert not list(cache.glob(".build-*"))  # its build folder is gone


def test_the_exit_stops_a_background_build(cache):
    """A process that exits while gcc builds in the background leaves no gcc, no folder."""
    script = (
        "import casadi as ca\n"
        "from primopt import codegen\n"
        "x = ca.SX.sym('x', 200)\n"
        "y = x\n"
        "for i in range(300):\n"
        "    y = ca.sin(y * (i + 1.5)) + ca.cos(y[::-1])\n"
        "f = ca.Function('slow_build', [x], [y])\n"
        "assert codegen.library('slow_build', [f], what='a test', wait=False) is None\n"
        "import time; time.sleep(0.5)\n"
        "assert codegen.built('slow_build') is None\n"
    )
    env = {**os.environ, "PRIMOPT_CACHE": str(cache)}
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, timeout=120)
    assert run.returncode == 0, run.stderr.decode()
    assert not list(cache.glob(".build-*")) and not list(cache.glob("*.so"))
    gcc = subprocess.run(["pgrep", "-f", str(cache)], capture_output=True, text=True)
    assert gcc.stdout.strip() == ""  # no compiler left running on its files
