"""Batch builds on real Dask clusters give the same database as a serial build."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from primopt.database import read_database
from primopt.errors import DatabaseError
from primopt.synthesis.build import build_database, dask_client
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, solve_task
from primopt.tasks.grids import REST_POSTURE, grid
from primopt.tasks.sequence import make_plan

pytestmark = pytest.mark.e2e  # Dask clusters and build-db processes, every test

SAMPLES = 30
CONFIG = SynthesisConfig(settings=OCPSettings(samples=SAMPLES))
PLAN = make_plan(grid("small"), "pairs", REST_POSTURE)


@pytest.fixture(scope="module")
def serial():
    """Every movement of the plan solved in this process, dependencies in plan order."""
    done = {}
    for i in range(len(PLAN.start_index)):
        dep = int(PLAN.depends_on[i])
        q0 = REST_POSTURE if dep < 0 else done[dep].q[-1]
        done[i] = solve_task(CONFIG, PLAN.task(i, q0))
    return done


def assert_same_as_serial(path: Path, serial) -> None:
    db = read_database(path)
    assert db.movements == len(serial)
    assert sorted(db.index.tolist()) == sorted(serial)
    assert len(set(db.index.tolist())) == db.movements  # nothing duplicated
    for k, i in enumerate(db.index):
        ref = serial[int(i)]
        np.testing.assert_allclose(db.q[k].T, ref.q, atol=1e-9)
        np.testing.assert_allclose(db.u[k].T, ref.u, atol=1e-9)
        np.testing.assert_allclose(db.q0[k], ref.task.q0, atol=1e-12)
        assert db.status[k] == ref.status


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The plan built on a LocalCluster of 2 worker processes."""
    out = tmp_path_factory.mktemp("built") / "db.h5"
    with dask_client(workers=2) as client:
        report = build_database(out, PLAN, CONFIG, client=client, progress=False)
    return out, report


def test_local_cluster_matches_serial(built, serial):
    out, report = built
    assert report.complete and not report.errors
    assert report.solved == len(serial)
    assert_same_as_serial(out, serial)


def test_resume_refuses_other_parameters(built):
    out, _ = built
    before = out.read_bytes()
    other = SynthesisConfig(settings=OCPSettings(samples=SAMPLES + 1))
    with dask_client(workers=1) as client, pytest.raises(DatabaseError, match="samples"):
        build_database(out, PLAN, other, client=client, resume=True, progress=False)
    assert out.read_bytes() == before


def _worker_setup() -> tuple[object, ...]:
    import dask

    return (
        dask.config.get("distributed.worker.profile.enabled"),
        dask.config.get("distributed.worker.memory.monitor-interval"),
        os.environ.get("OPENBLAS_NUM_THREADS"),
        os.environ.get("OMP_NUM_THREADS"),
    )


def test_local_cluster_workers_run_quiet_with_one_blas_thread():
    # (not tested with a dashboard here: once one has run, Dask's later schedulers in the
    # process serve its pages too, which test_hostile checks they do not)
    with dask_client(workers=1) as client:
        [quiet] = client.run(_worker_setup).values()
    assert quiet == (False, "1s", "1", "1")


def _blas_threads() -> int | None:
    """The threads of the OpenBLAS library NumPy loaded in this process (None: not found)."""
    import ctypes
    import re

    import numpy as np

    np.ones((2, 2)) @ np.ones((2, 2))
    maps = Path("/proc/self/maps").read_text() if Path("/proc/self/maps").exists() else ""
    for lib in sorted(set(re.findall(r"(/\S*openblas\S*\.so\S*)", maps))):
        blas = ctypes.CDLL(lib)
        for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads"):
            if hasattr(blas, name):
                return int(getattr(blas, name)())
    return None


def test_local_cluster_workers_use_one_blas_thread(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)  # the nanny's setting, not ours
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    with dask_client(workers=2) as client:
        threads = set(client.run(_blas_threads).values())
    if threads == {None}:
        pytest.skip("NumPy's BLAS is not an OpenBLAS this test can ask")
    assert threads == {1}


def test_worker_killed_mid_build(tmp_path, serial):
    out = tmp_path / "db.h5"
    with dask_client(workers=2) as client:
        pids = list(client.run(os.getpid).values())

        def kill_one_worker() -> None:
            time.sleep(4.0)  # the first movements are in flight by then
            os.kill(pids[0], signal.SIGKILL)

        killer = threading.Thread(target=kill_one_worker)
        killer.start()
        report = build_database(out, PLAN, CONFIG, client=client, progress=False)
        killer.join()
    assert report.complete and not report.errors
    assert_same_as_serial(out, serial)


def test_scheduler_and_worker_as_separate_processes(tmp_path, serial):
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    scheduler = subprocess.Popen(
        [
            *dask,
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(scheduler_file),
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists():
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.2)
        import json

        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                address,
                "--nthreads",
                "1",
                "--nworkers",
                "1",
                "--no-dashboard",
                "--host",
                "127.0.0.1",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        out = tmp_path / "db.h5"
        with dask_client(scheduler=address) as client:
            client.wait_for_workers(1, timeout=60)
            report = build_database(out, PLAN, CONFIG, client=client, progress=False)
        assert report.complete
        assert_same_as_serial(out, serial)
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=30)


def test_resume_after_sigkill(tmp_path, serial):
    out = tmp_path / "db.h5"
    cmd = [
        sys.executable,
        "-m",
        "primopt.cli",
        "build-db",
        str(out),
        "--grid",
        "small",
        "--samples",
        str(SAMPLES),
        "--workers",
        "1",
        "--quiet",
    ]
    proc = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 120
    stored = 0
    while stored < 3:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no movement stored in time"
        time.sleep(0.3)
        try:
            stored = read_database(out).movements
        except DatabaseError:
            stored = 0  # not created yet
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed = read_database(out)  # still readable after SIGKILL
    assert 3 <= killed.movements < len(serial)
    rerun = subprocess.run(cmd, capture_output=True, text=True)
    assert rerun.returncode == 2 and "--resume" in rerun.stderr  # never overwritten
    assert read_database(out).movements >= killed.movements
    resumed = subprocess.run([*cmd, "--resume", "--json"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert_same_as_serial(out, serial)


def test_failed_movements_are_never_quiet_and_a_resume_reports_them(tmp_path):
    import json
    import re

    from clirun import primopt

    out = tmp_path / "failing.h5"
    args = (out, "--grid", "small", "--samples", 20, "--max-iter", 3, "--workers", 1)
    first = primopt("build-db", *args, "--quiet")
    assert first.returncode == 1 and first.stdout == ""
    db = read_database(out)
    assert not db.converged.any()  # 3 Ipopt iterations solve none of them
    lines = re.findall(r"^primopt: movement (\d+) failed: (\S+) \(target", first.stderr, re.M)
    assert sorted(int(i) for i, _ in lines) == sorted(db.index.tolist())
    assert {status for _, status in lines} == set(db.status.tolist())
    assert f"{out}: {len(PLAN.start_index)} failed movements" in first.stderr
    again = primopt("build-db", *args, "--resume", "--json")
    assert again.returncode == 1
    summary = json.loads(again.stdout)
    assert summary["solved"] == 0 and summary["already_done"] == len(PLAN.start_index)
    assert summary["failed_in_file"] == len(PLAN.start_index)
    assert [f["index"] for f in summary["failures"]] == sorted(db.index.tolist())
    earlier = re.findall(r"^primopt: movement (\d+) failed in an earlier run", again.stderr, re.M)
    assert sorted(map(int, earlier)) == sorted(db.index.tolist())
