"""The core install runs every command: the wheel in a fresh venv, no extras, one call each.

The CI job of a user's ``pip install primopt``: the wheel is built from this repository,
installed with its core dependencies only (from the package registry; pip's cache makes a
second run fast) into a venv that does not see the system's site packages, and every
``primopt`` command is called once with the venv's own ``primopt`` executable on small
inputs, each checked for what it promises (exit code, the file it writes read back, the keys
of its JSON); the demo resumes the session's own demo's robot database, less a movement. ``replay``
needs the ``robot`` extra: the core install answers it with one line naming the extra and exit
code 2. A command of ``primopt --help`` missing from the smoke list fails the test.
"""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
from conftest import UE_ADL

pytestmark = [pytest.mark.install, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
#: What the smoke calls cover: every command, and every subcommand of the grouped ones.
SMOKED = {
    "synthesize": (),
    "build-db": (),
    "db": ("info", "tasks"),
    "import-mocap": (),
    "extract": (),
    "primitives": ("info", "eval"),
    "reach": (),
    "view": (),
    "bench": ("table1", "human"),
    "human-model": (),
    "arm": ("info",),
    "demo": (),
    "report": (),
    "export": (),
    "replay": (),
}
#: The packages of the extras, which a core install must not have.
EXTRA_MODULES = ("mujoco", "pink", "qpsolvers", "movement_primitives")


def _run(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``args`` in ``cwd``, with an environment that points at no checkout of primopt."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(
        args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Path:
    """A fresh venv with the wheel of this repository and its core dependencies only."""
    started = time.perf_counter()
    root = tmp_path_factory.mktemp("install")
    wheels = root / "wheels"
    built = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels),
                  str(REPO)], root)  # fmt: skip
    assert built.returncode == 0, built.stderr
    (wheel,) = wheels.glob("primopt-*.whl")
    made = _run([sys.executable, "-m", "venv", str(root / "venv")], root)
    assert made.returncode == 0, made.stderr
    python = root / "venv" / "bin" / "python"
    installed = _run([str(python), "-m", "pip", "install", "-q", "--no-compile", str(wheel)], root,
                     timeout=900)  # fmt: skip
    assert installed.returncode == 0, installed.stderr
    print(f"\nwheel, venv and core install: {time.perf_counter() - started:.0f} s")
    return root / "venv"


def test_every_command_runs_from_a_core_install(venv, demo_run, tmp_path, request):
    python, exe = venv / "bin" / "python", venv / "bin" / "primopt"
    started = time.perf_counter()
    timings: dict[str, float] = {}
    request.addfinalizer(
        lambda: print(
            f"\nsmoke calls {time.perf_counter() - started:.0f} s: "
            + ", ".join(f"{name} {seconds:.1f}" for name, seconds in timings.items())
        )
    )

    primopt, ok, ok_json = _callers(exe, tmp_path, timings)

    # the venv's primopt is the wheel's, and none of the extras came with it
    where = _run([str(python), "-c", "import primopt; print(primopt.__file__)"], tmp_path)
    assert where.returncode == 0 and Path(where.stdout.strip()).is_relative_to(venv), where
    probe = "import importlib.util as u; print([m for m in %r if u.find_spec(m)])"
    extras = _run([str(python), "-c", probe % (EXTRA_MODULES,)], tmp_path)
    assert extras.stdout.strip() == "[]", f"extras in a core install: {extras.stdout}"

    # --help lists the commands: each of them (and of their subcommands) is smoked below
    listed = _commands(ok("--help").stdout)
    assert set(listed) == set(SMOKED), f"commands without a smoke call: {set(listed) ^ set(SMOKED)}"
    for group, subcommands in SMOKED.items():
        if subcommands:
            assert set(_commands(ok(group, "--help").stdout)) == set(subcommands), group

    synth = ok_json("synthesize", "--q0", _rest_posture(python, tmp_path), "--target",
                    "0.35,-0.15,-0.08", "--samples", "20")  # fmt: skip
    assert {"status", "cost", "iterations", "final_error_m", "q", "hand"} <= set(synth)
    assert synth["status"] == "Solve_Succeeded" and len(synth["q"]) == 20

    db = tmp_path / "db.h5"
    build = ok_json("build-db", db, "--grid", "small", "--samples", "20", "--workers", "1",
                    "--no-compile", "--quiet")  # fmt: skip
    assert build["complete"] is True
    info = ok_json("db", "info", db)
    assert {"movements", "converged", "samples", "model_sha256"} <= set(info)
    assert info["movements"] == info["converged"] >= 10 and info["samples"] == 20
    tasks = json.loads(ok("db", "tasks", db, "--json").stdout)
    assert len(tasks) == info["movements"] and {"q0", "target", "status"} <= set(tasks[0])
    with h5py.File(db, "r") as f:
        assert f["movements/q"].shape == (info["movements"], 6, 20)  # HRP-2's right arm

    # the robot extra is not installed: one line that names it, a usage error
    replay = primopt("replay", db, "--rate", "100")
    assert replay.returncode == 2, replay.stderr
    assert replay.stderr == 'primopt: error: replay needs MuJoCo: pip install "primopt[robot]"\n'

    prims = tmp_path / "p.h5"
    ok("extract", db, prims, "--k-max", "6")
    pinfo = ok_json("primitives", "info", prims)
    assert pinfo["k_max"] == 6 and set(pinfo["vaf"]) == {str(k) for k in range(1, 7)}
    evaluated = ok_json("primitives", "eval", prims, db, "--k", "2", "6")
    assert evaluated["movements"] == info["movements"] and set(evaluated["rmse_rad"]) == {"2", "6"}

    q0 = ",".join(map(str, tasks[4]["q0"]))
    target = ",".join(map(str, tasks[4]["target"]))
    reach = ok_json("reach", "--primitives", prims, "--q0", q0, "--target", target, "--k", "6")
    assert {"status", "k", "final_error_m", "alpha", "q"} <= set(reach) and reach["k"] == 6
    (tmp_path / "reach.json").write_text(json.dumps(reach))

    table = ok("bench", "table1", "--database", db, "--k", "4", "--tasks", "2", "--json")
    rows = [json.loads(line) for line in table.stdout.splitlines()]
    assert rows and all(r["k"] == 4 for r in rows)

    report = ok_json("report", "--robot", db, "--out", tmp_path / "report", "--k-max", "6",
                     "--table1-tasks", "2")  # fmt: skip
    assert report["figures"] and all(Path(f).is_file() for f in report["figures"])
    assert Path(report["table1"]).read_text().startswith("| K |")

    urdf = tmp_path / "anna.urdf"
    model = ok_json("human-model", urdf, "--height", "1.65", "--mass", "60", "--name", "anna")
    assert model["name"] == "human_anna_right" and urdf.read_text().startswith("<")

    arm = ok_json("arm", "info", urdf)  # the made-up person's URDF: her right arm's chain
    assert {"joints", "frames"} <= set(arm) and len(arm["joints"]) == 6

    rrd = tmp_path / "db.rrd"
    ok("view", db, "--movements", "0-2", "--save", rrd, "--quiet")
    assert rrd.read_bytes()[:4] == b"RRF2" and rrd.stat().st_size > 1000

    exported = tmp_path / "traj.csv"
    ok("export", db, "--movements", "0,1", "--rate", "100", "--duration", "2", exported,
       "--quiet")  # fmt: skip
    with exported.open() as f:
        header, *rows = list(csv.reader(f))
    assert header[:2] == ["movement", "time"] and len(rows) == 2 * 201  # 2 s at 100 Hz, each
    assert {row[0] for row in rows} == {"0", "1"}

    # the demo resumes the robot database of the session's demo (conftest ``demo_run``: the
    # same 16 movements, J = 100) less its last movement, which it solves (compiled) on its
    # LocalCluster, and runs every other stage itself
    demo_out, demo_run_result = demo_run
    assert demo_run_result["returncode"] == 0, demo_run_result["stderr"]
    (tmp_path / "demo").mkdir()
    _all_but_the_last(demo_out / "robot_small.h5", tmp_path / "demo" / "robot_small.h5")
    demo = ok_json("demo", "--out", tmp_path / "demo", "--workers", "1", "--quiet", timeout=400)
    assert {"robot_database", "primitives", "reach", "rerun_files", "figures"} <= set(demo)
    assert demo["robot_database"]["converged"] == demo["robot_database"]["movements"] == 16
    assert all(Path(f).is_file() for f in [*demo["rerun_files"].values(), *demo["figures"]])
    assert (tmp_path / "demo" / "summary.json").is_file()


@pytest.mark.skipif(not (UE_ADL / "subjects.csv").is_file(), reason="UE-ADL recordings not present")
def test_import_mocap_and_bench_human_from_a_core_install(venv, tmp_path):
    _, ok, ok_json = _callers(venv / "bin" / "primopt", tmp_path, {})
    # one subject, one task, one arm: every chain parameter fitted
    one = tmp_path / "adl001.h5"
    imported = ok_json("import-mocap", UE_ADL, one, "--subjects", "ADL001", "--tasks",
                       "forward", "--arm", "right", "--quiet")  # fmt: skip
    assert imported["calibration"] == "full" and set(imported["fk_error_cm"]) == {
        "human_ADL001_right"
    }
    with h5py.File(one, "r") as f:
        assert f["movements/q"].shape[:2] == (imported["imported"], 6) and imported["imported"]
    # leave-one-participant-out needs three people (two to train on): the quick rigid fit
    people = tmp_path / "people.h5"
    three = ok_json("import-mocap", UE_ADL, people, "--subjects", "ADL001,ADL002,ADL003",
                    "--tasks", "forward", "--arm", "right", "--calibration", "rigid",
                    "--quiet")  # fmt: skip
    assert three["calibration"] == "rigid" and len(three["fk_error_cm"]) == 3
    bench = ok("bench", "human", people, "--k", "4", "--methods", "oracle", "ik-min-jerk",
               "--participants", "ADL001", "--quiet")  # fmt: skip
    last = json.loads(bench.stdout.splitlines()[-1])
    assert last["k"] == 4 and set(last["summary"]) == {"oracle", "ik-min-jerk", "recorded"}


def _all_but_the_last(source: Path, out: Path) -> None:
    """A copy of the database ``source`` without its last movement (one a resume solves)."""
    from primopt.database import DatabaseWriter, read_database

    db = read_database(source)
    attrs = {key: db.attrs[key] for key in ("source", "model_name", "model_sha256")}
    samples, n_joints = int(db.attrs["samples"]), int(db.attrs["n_joints"])
    with DatabaseWriter.create(
        out, plan=db.plan, attrs=attrs, params=db.params, samples=samples, n_joints=n_joints
    ) as writer:
        for k in range(db.movements - 1):
            writer.write(int(db.index[k]), db.movement(k))


def _callers(exe: Path, cwd: Path, timings: dict[str, float]) -> tuple:
    """(run, ok, ok_json): ``primopt ARGS`` in ``cwd``; the same checked for exit code 0;
    the same with ``--json``, parsed. Each call's wall time is added to ``timings``."""

    def primopt(*args: object, timeout: float = 300) -> subprocess.CompletedProcess:
        start = time.perf_counter()
        result = _run([str(exe), *map(str, args)], cwd, timeout)
        name = " ".join(str(a) for a in args[:2] if not str(a).startswith(("-", "/")))
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - start
        return result

    def ok(*args: object, timeout: float = 300) -> subprocess.CompletedProcess:
        result = primopt(*args, timeout=timeout)
        assert result.returncode == 0, f"primopt {args[0]}: {result.stderr[-2000:]}"
        return result

    def ok_json(*args: object, timeout: float = 300) -> dict:
        return json.loads(ok(*args, "--json", timeout=timeout).stdout)

    return primopt, ok, ok_json


def _commands(help_text: str) -> list[str]:
    """The (sub)command names of an argparse ``--help``: the 4-space indented entries."""
    return re.findall(r"^    ([a-z][\w-]*)", help_text, flags=re.MULTILINE)


def _rest_posture(python: Path, cwd: Path) -> str:
    """The default arm's rest posture, as the installed package defines it."""
    code = "from primopt.tasks.grids import REST_POSTURE; print(','.join(map(str, REST_POSTURE)))"
    result = _run([str(python), "-c", code], cwd)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()
