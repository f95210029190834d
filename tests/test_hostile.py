"""Hostile input and shared machines: planted code is never loaded, links are never followed,
nothing of a build listens beyond this machine."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import casadi as ca
import numpy as np
import psutil
import pytest
from toydb import build_small

from primopt import codegen
from primopt.batch import dashboard_address, dask_client
from primopt.database import read_database
from primopt.errors import InputError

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
def primitives(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    db = folder / "db.h5"
    build_small(db, samples=20)
    prims = folder / "p.h5"
    run = subprocess.run(
        [sys.executable, "-m", "primopt.cli", "extract", str(db), str(prims), "--k-max", "10"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    return prims, read_database(db)


def reach(prims: Path, db, env: dict[str, str]) -> subprocess.CompletedProcess:
    q0 = ",".join(str(v) for v in db.q0[5])
    target = ",".join(str(v) for v in db.target[5])
    return subprocess.run(
        [sys.executable, "-m", "primopt.cli", "reach", "--primitives", str(prims)]
        + ["--q0", q0, "--target", target, "--k", "10", "--json"],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        timeout=300,
    )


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


def test_build_db_refuses_a_bad_dashboard_before_any_work(tmp_path):
    out = tmp_path / "db.h5"
    run = subprocess.run(
        [sys.executable, "-m", "primopt.cli", "build-db", str(out), "--dashboard", "x:y"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "dashboard" in run.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_compiled_reach_kinematics_match_pinocchio(cache):
    """The compiled hand and Jacobian at the samples against pinocchio's numeric algorithms."""
    import pinocchio as pin

    from primopt.arm import ArmModel
    from primopt.reach import _Points

    arm = ArmModel.bundled()
    points = _Points(arm, 7)
    assert points._calls is not None  # compiled, in the private cache
    q = np.random.default_rng(0).uniform(arm.lower, arm.upper, (7, arm.n))
    out = points.full(q)
    np.testing.assert_allclose(out[:, :3], arm.hand(q), atol=1e-12)
    for j, qj in enumerate(q):
        jac = pin.computeFrameJacobian(
            arm.model, arm.data, qj, arm.tip_id, pin.LOCAL_WORLD_ALIGNED
        )[:3]
        np.testing.assert_allclose(out[j, 3:].reshape(arm.n, 3).T, jac, atol=1e-12)
