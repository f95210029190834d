"""Shared fixtures: the bundled HRP-2 URDF, a small skewed arm written for the tests, and the
session's databases (HRP-2, example-robot-data arms, UE-ADL) built once and only read."""

import fcntl
import importlib.metadata
import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from clirun import NOT_E2E, primopt
from toydb import build_small

HRP2_URDF = Path(__file__).resolve().parents[1] / "models" / "hrp2_right_arm.urdf"
#: The UE-ADL recordings, beside the project (tests that need them skip without them).
UE_ADL = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "ue-adl"
#: The robots of example-robot-data (pinocchio's models), installed with the test extra.
ROBOTS_DIR = Path(
    importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots"
    )
)

#: A 3-link arm unlike HRP-2 in every convention that an aligned model cannot exercise: two
#: non-aligned revolute axes (pinocchio builds JointModelRevoluteUnaligned for them), non-zero
#: rpy rotations on every joint origin, on every inertial frame and on the fixed tool frame,
#: off-axis centres of mass and non-zero products of inertia.
SKEW_URDF = """<?xml version="1.0"?>
<robot name="skew3">
  <link name="base"/>
  <link name="l1">
    <inertial>
      <origin xyz="0.03 -0.02 0.11" rpy="0.3 -0.2 0.5"/>
      <mass value="1.3"/>
      <inertia ixx="0.012" iyy="0.009" izz="0.004" ixy="0.001" ixz="-0.0007" iyz="0.0005"/>
    </inertial>
  </link>
  <link name="l2">
    <inertial>
      <origin xyz="-0.04 0.05 0.16" rpy="-0.4 0.1 0.2"/>
      <mass value="0.9"/>
      <inertia ixx="0.008" iyy="0.007" izz="0.002" ixy="-0.0006" ixz="0.0004" iyz="-0.0003"/>
    </inertial>
  </link>
  <link name="l3">
    <inertial>
      <origin xyz="0.02 0.03 -0.07" rpy="0.2 0.6 -0.3"/>
      <mass value="0.4"/>
      <inertia ixx="0.002" iyy="0.0015" izz="0.001" ixy="0.0002" ixz="0.0001" iyz="-0.0002"/>
    </inertial>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0.05 -0.1 0.2" rpy="0.1 0.2 -0.3"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-2.0" upper="1.5" effort="10" velocity="5"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.02 0.04 0.3" rpy="-0.5 0.3 0.7"/>
    <axis xyz="0.48 0.6 0.64"/>
    <limit lower="-1.2" upper="2.2" effort="10" velocity="5"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.1 -0.03 0.25" rpy="0.9 -0.4 0.2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="1.0" effort="10" velocity="5"/>
  </joint>
  <joint name="tool_fixed" type="fixed">
    <parent link="l3"/><child link="tool"/>
    <origin xyz="0.03 0.02 -0.15" rpy="0.4 0.1 -0.6"/>
  </joint>
</robot>
"""


#: Session fixtures that run ``primopt`` in a subprocess (a Dask build, an import): a test
#: that uses one, even through another fixture, is end-to-end; the last needs the recordings.
E2E_FIXTURES = {"hrp2_db", "small_grid", "arm_grid", "adl001_forward", "demo_run", "three_people"}
DATASET_FIXTURES = {"adl001_forward", "three_people"}


#: The rest tier's longest files, in the order they start (docs/benchmarks.md, "The test
#: suite"); the other files follow in their usual order. Under ``-n 2 --dist loadfile`` each
#: process takes whole files in collection order, one more as soon as two tests of its own are
#: left: the long ones go first, the short ones fill the end. test_balance_reach (its TALOS
#: whole-body database) on one process while test_reach builds the session's J = 30 database
#: (which most files read) on the other; the demo and the install read no session database but
#: the demo's. A concept's tests apart in two files (test_humanbench and test_human_reach,
#: test_balance_reach and test_balance) let the two processes share it.
FIRST_FILES = (
    "test_balance_reach.py",
    "test_reach.py",
    "test_demo.py",
    "test_install.py",
    "test_humanbench.py",
    "test_human_reach.py",
    "test_scripts.py",
    "test_orientation.py",
    "test_balance.py",
    "test_viz_balance.py",
    "test_own_arm.py",
    "test_hostile.py",
    "test_mocap.py",
)


def pytest_configure(config: pytest.Config) -> None:
    """Keep :data:`FIRST_FILES`' order: xdist would reorder the files by their test counts.

    pytest-xdist's loadscope/loadfile reorder (on by default) sends the files with the most
    tests first, which leaves the demo's and the install's one or two long tests to the end.
    """
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Put :data:`FIRST_FILES` first; mark ``e2e`` (and ``dataset``) the tests whose fixtures
    build with the command."""
    rank = {name: i for i, name in enumerate(FIRST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: files stay whole
    for item in items:
        used = set(getattr(item, "fixturenames", ()))
        if used & E2E_FIXTURES:
            item.add_marker(pytest.mark.e2e)
        if used & DATASET_FIXTURES:
            item.add_marker(pytest.mark.dataset)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """A tier (``-m``) that selects no test passes: "no tests collected" is not a failure."""
    if exitstatus == pytest.ExitCode.NO_TESTS_COLLECTED and session.config.option.markexpr:
        session.exitstatus = pytest.ExitCode.OK


@pytest.fixture(autouse=True)
def tier_guard(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep the fast tier honest: a test not marked ``e2e`` may not start the command.

    ``clirun.primopt`` refuses to run while ``PRIMOPT_TEST_NOT_E2E`` names the test, and a
    Dask ``LocalCluster`` refuses to start, so a missing marker fails instead of slowing
    the fast tier down.
    """
    if request.node.get_closest_marker("e2e") is not None:
        return
    monkeypatch.setenv(NOT_E2E, request.node.nodeid)
    if {"distributed", "primopt.synthesis.build"} & set(sys.modules):  # dask_client's home
        import distributed

        def refuse(*args: object, **kwargs: object) -> None:
            pytest.fail(f"{request.node.nodeid} starts a Dask LocalCluster: mark it e2e")

        monkeypatch.setattr(distributed.LocalCluster, "__init__", refuse)


def built_once(
    tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], None]
) -> Path:
    """The folder ``name`` of this run, filled by ``build(folder)`` once for all its processes.

    Under pytest-xdist every worker has its own session, so a session fixture would build its
    database once per worker: the folder lives in the run's base temporary folder, which the
    workers share (``getbasetemp().parent`` for a worker), and the first worker to ask builds
    it under an exclusive lock (a private folder, mode 0700, as the compile cache must be) while
    the others wait and then only read it. A build that fails leaves no ``.built`` mark, and
    the next asker builds again.
    """
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent
    folder = root / f"shared_{name}"
    with open(root / f"shared_{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (folder / ".built").is_file():
            folder.mkdir(mode=0o700, exist_ok=True)
            build(folder)
            (folder / ".built").touch()
    return folder


@pytest.fixture(scope="session", autouse=True)
def compile_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh cache of compiled NLP libraries for the run (its workers and subprocesses)."""
    folder = built_once(tmp_path_factory, "primopt_cache", lambda folder: None)
    os.environ["PRIMOPT_CACHE"] = str(folder)
    return folder


@pytest.fixture(scope="session")
def skew_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Path of :data:`SKEW_URDF` written to a temporary folder (tip frame ``tool``)."""
    path = tmp_path_factory.mktemp("skew") / "skew3.urdf"
    path.write_text(SKEW_URDF)
    return path


@pytest.fixture(scope="session")
def adl001_forward(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """ADL001's five forward reaches of the right arm, imported by ``primopt import-mocap``.

    Returns the recorded database and the command's JSON summary; tests only read them.
    """
    if not (UE_ADL / "subjects.csv").is_file():
        pytest.skip(f"UE-ADL dataset not found at {UE_ADL}")

    def build(folder: Path) -> None:
        args = ["--subjects", "ADL001", "--tasks", "forward", "--arm", "right"]
        run = primopt("import-mocap", UE_ADL, folder / "human.h5", *args, "--quiet", "--json")
        assert run.returncode == 0, run.stderr
        (folder / "summary.json").write_text(run.stdout)

    folder = built_once(tmp_path_factory, "adl001", build)
    return folder / "human.h5", json.loads((folder / "summary.json").read_text())


#: The participants of the people's reaches and benchmark (test_humanbench, test_human_reach).
THREE_PEOPLE = ("ADL001", "ADL002", "ADL003")


@pytest.fixture(scope="module")
def three_people(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """15 forward right-arm reaches of :data:`THREE_PEOPLE`, and their primitives file (each
    module its own: the import takes seconds, and the tests write beside it)."""
    from primopt.human.importer import import_mocap

    if not UE_ADL.is_dir():
        pytest.skip("UE-ADL recordings not present")
    folder = tmp_path_factory.mktemp("people")
    out = folder / "people.h5"
    import_mocap(UE_ADL, out, subjects=list(THREE_PEOPLE), tasks=("forward",), arm="right")
    prims = folder / "people_p.h5"
    assert primopt("extract", str(out), str(prims), "--k-max", "8").returncode == 0
    return out, prims


#: The participants of the demo's human stage here: two, so that it fits leave-one-out too.
DEMO_PARTICIPANTS = ("ADL001", "ADL002")


def two_participants(folder: Path) -> Path:
    """A UE-ADL folder of :data:`DEMO_PARTICIPANTS` alone (their rows, their recordings)."""
    folder.mkdir(exist_ok=True)
    header, *rows = (UE_ADL / "subjects.csv").read_text().splitlines(keepends=True)
    kept = [r for r in rows if r.split(",", 1)[0] in DEMO_PARTICIPANTS]
    (folder / "subjects.csv").write_text("".join([header, *kept]))
    for name in DEMO_PARTICIPANTS:
        if not (folder / name).is_symlink():
            (folder / name).symlink_to(UE_ADL / name, target_is_directory=True)
    return folder


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """``primopt demo --quiet`` run once: its output folder and its ``returncode``, ``stdout``
    and ``stderr``; its human stage on :data:`DEMO_PARTICIPANTS` when the recordings are at
    hand. test_demo checks the outputs, test_install's demo resumes its robot database. A run
    that fails or times out is recorded as it is (a non-zero or None ``returncode``), not
    run again for the next test."""

    def build(folder: Path) -> None:
        recorded = (UE_ADL / "subjects.csv").is_file()
        dataset = ["--dataset", two_participants(folder / "ue-adl")] if recorded else []
        try:
            run = primopt("demo", "--out", folder / "demo", *dataset, "--quiet")
            result = {"returncode": run.returncode, "stdout": run.stdout, "stderr": run.stderr}
        except subprocess.TimeoutExpired as error:
            result = {"returncode": None, "stdout": "", "stderr": f"timed out: {error}"}
        (folder / "run.json").write_text(json.dumps(result))

    folder = built_once(tmp_path_factory, "demo", build)
    return folder / "demo", json.loads((folder / "run.json").read_text())


@pytest.fixture(scope="session")
def small_grid(tmp_path_factory: pytest.TempPathFactory) -> Callable[[int], Path]:
    """Real HRP-2 databases of the ``small`` grid (16 movements, ``primopt build-db``).

    ``small_grid(samples)`` builds the one of ``samples`` samples J once per session; tests
    only read it (they change copies).
    """

    def database(samples: int) -> Path:
        def build(folder: Path) -> None:
            build_small(folder / "db.h5", samples=samples)

        return built_once(tmp_path_factory, f"small_grid_{samples}", build) / "db.h5"

    return database


@pytest.fixture(scope="session")
def hrp2_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small HRP-2 database (grid ``small``, 16 movements of 1 s, 100 samples), built once."""

    def build(folder: Path) -> None:
        args = ["--grid", "small", "--no-compile", "--workers", "2", "--quiet"]
        run = primopt("build-db", folder / "hrp2.h5", *args)
        assert run.returncode == 0, run.stderr

    return built_once(tmp_path_factory, "hrp2_db", build) / "hrp2.h5"


@pytest.fixture(scope="session")
def arm_grid(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str, str], tuple[Path, dict]]:
    """Databases of the ``small`` grid (16 movements, J = 12) of example-robot-data arms.

    ``arm_grid(urdf, tip)`` (``urdf`` under :data:`ROBOTS_DIR`) runs ``primopt build-db
    --model`` once per arm and session; returns the database and the command's JSON summary.
    Tests only read them.
    """

    def database(urdf: str, tip: str) -> tuple[Path, dict]:
        def build(folder: Path) -> None:
            model = ["--model", ROBOTS_DIR / urdf, "--tip-frame", tip, "--grid", "small"]
            args = ["--samples", 12, "--no-compile", "--workers", 2, "--quiet", "--json"]
            run = primopt("build-db", folder / "db.h5", *model, *args)
            assert run.returncode == 0, run.stderr
            (folder / "summary.json").write_text(run.stdout)

        folder = built_once(tmp_path_factory, f"arm_grid_{Path(urdf).stem}_{tip}", build)
        return folder / "db.h5", json.loads((folder / "summary.json").read_text())

    return database
