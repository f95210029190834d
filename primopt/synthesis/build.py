"""Batch database builds on Dask distributed: workers solve, one writer (this process) stores.

Each movement is one Dask task; a movement that starts where another ended is submitted with
that movement's future as an argument, so Dask itself orders the work (a chain is sequential,
pairs run in parallel). Workers never touch the HDF5 file: results come back to the client,
which writes each one durably as it completes. A worker that dies mid-task has its task
rescheduled by the Dask scheduler; a movement index is written at most once.
May use: numpy, Dask distributed, :mod:`primopt.database`, :mod:`primopt.errors`,
:mod:`primopt.movement`, :mod:`primopt.plan`, :mod:`primopt.progress`, :mod:`primopt.synthesis.ocp`.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import multiprocessing
import os
import re
import shutil
import socket
import sys
import tempfile
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from primopt.database import DatabaseWriter
from primopt.errors import ClusterError, DatabaseError, InputError
from primopt.movement import Movement
from primopt.plan import Plan
from primopt.progress import Progress
from primopt.synthesis.ocp import SynthesisConfig, solve_task, synthesizer

#: A Dask scheduler address as ``--scheduler`` takes it.
_ADDRESS = re.compile(r"^(tcp|tls)://[^\s:/]+:\d{1,5}$")
#: A dashboard address as ``--dashboard`` takes it: ``PORT`` or ``HOST:PORT``.
_DASHBOARD = re.compile(r"^(?:([^\s:/]+):)?(\d{1,5})$")
#: The interface of a LocalCluster's scheduler, workers and (unless told) dashboard.
LOCALHOST = "127.0.0.1"
#: Dask settings of a LocalCluster without a dashboard: no statistical profiler (it samples
#: every thread's stack every 10 ms, for the dashboard's profile page), and the event-loop
#: tick, system monitor and memory monitor every 1-2 s instead of 20 ms, 500 ms and 100 ms:
#: less CPU time spent idle in the client process (the scheduler and the nannies live there)
#: and in the workers (``docs/benchmarks.md``).
QUIET = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}
#: How a LocalCluster starts its worker processes: forked from one server process that has
#: imported Dask and NumPy once (multiprocessing's ``forkserver``), not each a fresh
#: interpreter (``spawn``, Dask's default): the cluster starts and closes faster
#: (``docs/benchmarks.md``, batch reach on Dask workers). The server starts after the nanny
#: has set the one-thread BLAS/OpenMP environment, so the workers keep it (tested on the BLAS
#: library itself). Where there is no forkserver (Windows), Dask's default.
START = (
    {"distributed.worker.multiprocessing-method": "forkserver"}
    if "forkserver" in multiprocessing.get_all_start_methods()
    else {}
)


#: How long ``--scheduler`` waits for the TCP (or TLS) connection, then for the scheduler's
#: first answer (its handshake and the client's registration), s: a scheduler that accepts
#: and stays silent is one line after at most their sum, not a hang.
CONNECT_TIMEOUT_S = 10.0
ANSWER_TIMEOUT_S = 20.0
#: How long a build on ``--scheduler`` waits for a worker to join (at the start, and whenever
#: the scheduler has none left) and for the scheduler to answer while the build runs, s
#: (``--scheduler-timeout``): a cluster without workers or a scheduler that stops answering
#: is one line, not a wait without end.
STALL_TIMEOUT_S = 60.0
#: How often a running build checks on the cluster while no movement completes, s.
CHECK_EVERY_S = 5.0


@dataclass(frozen=True)
class SchedulerTls:
    """Certificates for a ``tls://`` scheduler (PEM files); None: from Dask's security config.

    ``ca`` verifies the scheduler; ``cert`` (with ``key``, unless the cert file holds it) is
    this client's certificate, which a Dask TLS scheduler requires.
    """

    ca: str | None = None
    cert: str | None = None
    key: str | None = None

    def __post_init__(self) -> None:
        for name, path in (("tls-ca", self.ca), ("tls-cert", self.cert), ("tls-key", self.key)):
            if path is not None and not os.path.isfile(path):
                raise InputError(name, path, "a readable PEM file")
        if self.key is not None and self.cert is None:
            raise InputError("tls-key", self.key, "given with --tls-cert")

    @property
    def given(self) -> bool:
        """Whether any certificate was named."""
        return any(v is not None for v in (self.ca, self.cert, self.key))


def scheduler_security(scheduler: str | None, tls: SchedulerTls | None) -> object | None:
    """The ``distributed.Security`` to reach ``scheduler`` with (checked before any work).

    A ``tcp://`` address takes no certificates; a ``tls://`` one needs a CA, from ``tls`` or
    from Dask's configuration (``distributed.comm.tls.ca-file``), and encrypts everything.
    No scheduler (a LocalCluster): None, and no certificates either.
    """
    from distributed.security import Security

    tls = tls or SchedulerTls()
    if scheduler is None:
        if tls.given:
            raise InputError("scheduler", None, "a tls://HOST:PORT address for --tls-*")
        return None
    if not _ADDRESS.match(scheduler):
        raise InputError("scheduler", scheduler, "an address tcp://HOST:PORT or tls://HOST:PORT")
    if not scheduler.startswith("tls://"):
        if tls.given:
            raise InputError("scheduler", scheduler, "a tls://HOST:PORT address with --tls-*")
        return Security()
    if not tls.given:
        security = Security(require_encryption=True)  # Dask's own TLS configuration
    else:
        security = Security(
            tls_ca_file=tls.ca,
            tls_client_cert=tls.cert,
            tls_client_key=tls.key,
            require_encryption=True,
        )
    if not security.tls_ca_file:
        raise InputError("tls-ca", None, "a CA file for a tls:// scheduler (or Dask's tls config)")
    if not security.tls_client_cert:  # Dask makes no TLS context without one
        raise InputError("tls-cert", None, "this client's certificate for a tls:// scheduler")
    try:
        security.get_connection_args("client")
    except (OSError, ValueError) as err:  # ssl.SSLError is an OSError
        files = ", ".join(f for f in (tls.ca, tls.cert, tls.key) if f) or "Dask's tls config"
        raise InputError("tls-*", files, f"PEM files that load ({err})") from err
    return security


@contextlib.contextmanager
def private_scratch() -> Iterator[str]:
    """A fresh private folder (``tempfile.mkdtemp``, mode 0700) for a LocalCluster's files.

    Dask's default local directory is ``$TMPDIR/dask-scratch-space``, shared by every user and
    accepted when someone else made it; every Dask server (the scheduler and the nannies in
    this process, each worker in its own) puts its folder first on ``sys.path``, so a package
    planted there would be imported as this user. Here Dask's folders live inside a folder
    only this user can enter; afterwards they are taken off ``sys.path`` and removed.
    """
    folder = tempfile.mkdtemp(prefix="primopt-dask-")
    try:
        yield folder
    finally:
        sys.path[:] = [p for p in sys.path if not (p == folder or p.startswith(folder + os.sep))]
        shutil.rmtree(folder, ignore_errors=True)


def connect(
    scheduler: str, tls: SchedulerTls | None = None, stall_s: float = STALL_TIMEOUT_S
) -> object:
    """A ``distributed.Client`` on the running ``scheduler``, or one line why not.

    Waits at most :data:`CONNECT_TIMEOUT_S` for the connection, :data:`ANSWER_TIMEOUT_S`
    for the scheduler's answer and ``stall_s`` for a worker to join it. Connecting means
    trusting the scheduler: it sends code that this process runs (``docs/dask.md``).
    """
    client = _connect(scheduler, tls)
    try:
        check_cluster(client, f"the Dask scheduler at {scheduler}", stall_s)
    except BaseException:
        client.close()
        raise
    return client


def check_cluster(client: object, where: str, stall_s: float) -> None:
    """Check that the cluster of ``client`` answers and has a worker, else one line why not.

    The scheduler must answer within ``stall_s`` (s) and have a worker, or get one within
    ``stall_s``; raises :class:`ClusterError` naming ``where`` otherwise.
    """

    async def identity() -> dict:
        return await asyncio.wait_for(client.scheduler.identity(), stall_s)  # type: ignore[attr-defined]

    try:
        workers = client.sync(identity).get("workers") or {}  # type: ignore[attr-defined]
    except TimeoutError as err:
        raise ClusterError(f"{where} stopped answering (nothing within {stall_s:g} s)") from err
    except OSError as err:  # the connection closed or broke
        raise ClusterError(f"{where} is gone: {err}") from err
    if workers:
        return
    try:
        client.wait_for_workers(1, timeout=stall_s)  # type: ignore[attr-defined]
    except TimeoutError as err:
        raise ClusterError(
            f"{where} has no worker: none joined within {stall_s:g} s (start workers for it, "
            "or raise --scheduler-timeout)"
        ) from err


def _connect(scheduler: str, tls: SchedulerTls | None) -> object:
    """The client of :func:`connect`, before its cluster is checked."""
    import dask
    from distributed import Client

    security = scheduler_security(scheduler, tls)
    timeouts = {"distributed.comm.timeouts.connect": f"{CONNECT_TIMEOUT_S}s"}
    where = f"the Dask scheduler at {scheduler}"
    try:
        with dask.config.set(timeouts):
            # Dask's connect waits for the handshake without a time limit: a first exchange
            # of our own, under a deadline, finds a silent or garbled peer (in a thread of its
            # own: the caller may be running an event loop, e.g. in a notebook)
            with concurrent.futures.ThreadPoolExecutor(1) as pool:
                pool.submit(asyncio.run, _handshake(scheduler, security)).result()
            return Client(scheduler, timeout=f"{ANSWER_TIMEOUT_S}s", security=security)
    except TimeoutError as err:
        wait = CONNECT_TIMEOUT_S + ANSWER_TIMEOUT_S
        raise ClusterError(f"{where} did not answer within {wait:g} s") from err
    except OSError as err:  # refused, unreachable, closed, a failed TLS handshake
        raise ClusterError(f"cannot reach {where}: {err}") from err
    except ImportError as err:  # the scheduler's own refusal (e.g. mismatched versions)
        raise ClusterError(f"{where} refused this client: {err}") from err
    except Exception as err:  # garbage on the wire: a MemoryError, a msgpack error, ...
        name = type(err).__name__
        raise ClusterError(f"{where} does not speak Dask's protocol ({name})") from err


async def _handshake(scheduler: str, security: object) -> None:
    """Connect to ``scheduler`` and exchange Dask's handshake, within the two timeouts."""
    from distributed.comm import connect as comm_connect

    args = security.get_connection_args("client")
    comm = await asyncio.wait_for(
        comm_connect(scheduler, timeout=CONNECT_TIMEOUT_S, **args),
        CONNECT_TIMEOUT_S + ANSWER_TIMEOUT_S,
    )
    await comm.close()


def dashboard_address(text: str | None) -> str | None:
    """``--dashboard``'s value as Dask takes it: ``PORT`` binds 127.0.0.1; None: no dashboard.

    A port that is already taken is refused here (Dask would warn over several lines and
    serve on another port, not the one asked for); port 0 lets the system choose.
    """
    if text is None:
        return None
    match = _DASHBOARD.match(text)
    if not match or int(match.group(2)) > 65535:
        raise InputError("dashboard", text, "PORT or HOST:PORT (e.g. 8787, 127.0.0.1:8787)")
    host, port = match.group(1) or LOCALHOST, int(match.group(2))
    if port:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
            try:
                probe.bind((host, port))
            except OSError as error:
                raise InputError(
                    "dashboard", text, f"a port free on {host} ({port}: {error.strerror})"
                ) from error
    return f"{host}:{port}"


@dataclass
class BuildReport:
    """What a build did: counts and wall time."""

    path: Path
    planned: int
    already_done: int
    solved: int
    failed: int
    errors: list[str]
    wall_s: float
    failures: dict[int, str] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """Whether every planned movement is now in the file."""
        return self.already_done + self.solved == self.planned

    @property
    def ok(self) -> bool:
        """Whether every planned movement is in the file and converged (this run or before)."""
        return self.complete and not self.failures


def database_plan(plan: Plan) -> Plan:
    """The stored form of a plan: the plan itself, checked solvable (:meth:`Plan.check_order`)."""
    return plan.check_order()


def _warning_line(message: Warning | str, *_: object, **__: object) -> None:
    """Show a worker's warning as one line on its stderr, ``primopt: warning: ...``."""
    print(f"primopt: warning: {message}", file=sys.stderr)


def _solve_after(config: SynthesisConfig, plan: Plan, i: int, start: object) -> Movement:
    """Solve movement ``i`` of ``plan`` from ``start``: a posture (n,) rad or a Movement."""
    warnings.showwarning = _warning_line  # a worker's warnings one line, as the command's
    q0 = start.q[-1] if isinstance(start, Movement) else np.asarray(start, dtype=float)
    arm = synthesizer(config).arm  # the worker's cached model, not a fresh URDF load per task
    return solve_task(config, plan.task(i, arm.check_posture("q0", q0)))


@contextlib.contextmanager
def dask_client(
    workers: int = 2,
    scheduler: str | None = None,
    dashboard: str | None = None,
    tls: SchedulerTls | None = None,
    stall_s: float = STALL_TIMEOUT_S,
) -> Iterator[object]:
    """A Dask client: on ``scheduler`` (:func:`connect`, ``tls``, ``stall_s``) or a LocalCluster.

    The LocalCluster has ``workers`` single-threaded worker processes (CasADi/Ipopt release
    no GIL worth sharing, so processes, not threads; their BLAS and OpenMP use one thread, as
    Dask's nanny sets), all listening on 127.0.0.1 only, and no dashboard unless
    ``dashboard`` (``PORT``, on 127.0.0.1, or ``HOST:PORT``) asks for one: nothing of a local
    build is reachable from another machine. Without a dashboard it runs with :data:`QUIET`.
    Its workers start as :data:`START` says. Its scheduler, nannies and workers keep their
    files in a :func:`private_scratch` folder, never in a shared temporary folder.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with connect(scheduler, tls, stall_s) as client:
            yield client
        return
    scheduler_security(None, tls)  # certificates are for a scheduler only
    if not (isinstance(workers, int) and 1 <= workers <= 256):
        raise InputError("workers", workers, "an integer in [1, 256]")
    address = dashboard_address(dashboard)
    with (
        private_scratch() as scratch,
        dask.config.set({**START, **({} if address else QUIET), "temporary-directory": scratch}),
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host=LOCALHOST,
            # the scheduler's HTTP server (health, metrics) always runs: on a free loopback
            # port, and without the dashboard's pages unless asked for
            dashboard_address=address or f"{LOCALHOST}:0",
            scheduler_kwargs={"dashboard": address is not None},
            # CRITICAL only: a build's failures are primopt's own lines (each movement's
            # error, a ClusterError); a cluster closed after an error (a full disk) must not
            # print its workers' heartbeat tracebacks
            silence_logs=50,
            local_directory=scratch,  # the nannies' and workers' (the scheduler's: the config)
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def build_database(
    out: str | Path,
    plan: Plan,
    config: SynthesisConfig,
    *,
    client: object,
    resume: bool = False,
    progress: bool = True,
    stall_s: float = STALL_TIMEOUT_S,
) -> BuildReport:
    """Solve every movement of ``plan`` on the Dask ``client`` and store them in ``out``.

    Parameters
    ----------
    out
        Database path (HDF5). Refused if it exists, unless ``resume``.
    plan
        The movements to build.
    config
        Model, muscles and solver settings (recorded in the file).
    client
        A ``distributed.Client``.
    resume
        Continue an existing database built with the same model, parameters and plan, or
        start it when it does not exist (also when another build creates it meanwhile).
    progress
        Show progress on stderr: a bar on a terminal, a plain line every 10 s otherwise.
    stall_s
        While no movement completes, the cluster is checked every :data:`CHECK_EVERY_S`: a
        scheduler silent for ``stall_s`` s, or without a worker for ``stall_s`` s, stops the
        build with a :class:`ClusterError` (the movements stored so far stay; ``--resume``).

    Returns
    -------
    BuildReport
        Counts of movements solved, failed (stored, marked failed) and errored (not stored;
        a resume retries them).
    """
    start_time = time.perf_counter()
    arm = config.arm()
    out = Path(out)
    stored_plan = database_plan(plan)
    attrs = {
        "source": "synthesized",
        "model_name": arm.name,
        "model_sha256": arm.urdf_sha256,
    }
    params = config.params(arm)
    samples, n = config.settings.samples, arm.n
    if resume and out.exists():
        writer = DatabaseWriter.resume(out, attrs=attrs, params=params, plan=stored_plan)
    else:
        try:
            writer = DatabaseWriter.create(
                out, plan=stored_plan, attrs=attrs, params=params, samples=samples, n_joints=n
            )
        except DatabaseError:
            if not (resume and out.exists()):
                raise
            # another build created it meanwhile: continue it (or be told it is busy)
            writer = DatabaseWriter.resume(out, attrs=attrs, params=params, plan=stored_plan)
    with writer:
        done = writer.done()
        found = writer.failures()  # failed movements of an earlier run (a resume)
        futures: dict[int, object] = {}
        for i in range(len(plan.start_index)):
            if i in done:
                continue
            dep = int(plan.depends_on[i])
            if dep < 0:
                start: object = plan.rest_posture
            elif dep in done:
                start = writer.final_posture(dep)
            else:
                start = futures[dep]
            futures[i] = client.submit(
                _solve_after, config, plan, i, start, key=f"movement-{i}-{out.name}", pure=False
            )
        index_of = {f.key: i for i, f in futures.items()}
        failed, errors = 0, []
        bar = Progress(
            len(plan.start_index),
            initial=len(done),
            unit="movement",
            desc=f"build-db {out.name}",
            enabled=progress,
        )
        with bar:
            for i, status in found.items():
                bar.fail(f"primopt: movement {i} failed in an earlier run: {status}")
            for future in _completed(client, list(futures.values()), stall_s):
                i = index_of[future.key]
                if future.status == "error":
                    errors.append(f"movement {i}: {future.exception()!r}")
                    bar.fail(f"primopt: {errors[-1]}")
                    continue
                movement = future.result()
                writer.write(i, movement)
                if not movement.converged:
                    failed += 1
                    bar.fail(_failure_line(i, movement))
                bar.update(1, failed=failed + len(found), errors=len(errors))
                future.release()
        failures = writer.failures()
    solved = len(futures) - len(errors)
    return BuildReport(
        path=out,
        planned=len(plan.start_index),
        already_done=len(done),
        solved=solved,
        failed=failed,
        errors=errors,
        wall_s=time.perf_counter() - start_time,
        failures=failures,
    )


def _completed(client: object, futures: list[object], stall_s: float) -> Iterator[object]:
    """Each of ``futures`` as it completes; the cluster is checked while none does."""
    from distributed import wait

    pending = set(futures)
    while pending:
        try:
            done = wait(pending, timeout=CHECK_EVERY_S, return_when="FIRST_COMPLETED").done
        except TimeoutError:
            check_cluster(client, "the Dask cluster", stall_s)
            continue
        pending -= done
        yield from done


def _failure_line(i: int, movement: Movement) -> str:
    """One line naming a movement that did not converge: its index, status and task."""
    task = movement.task
    return (
        f"primopt: movement {i} failed: {movement.status} (target "
        f"{np.round(task.target, 4).tolist()} m from q0 {np.round(task.q0, 3).tolist()} rad)"
    )
