"""The Rerun inspection module: .rrd files read back with Rerun's own reader (rerun.chunk)."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from clirun import primopt
from toydb import write_db

from primopt import viz
from primopt.arm import ArmModel
from primopt.database import DatabaseWriter, Plan, read_database
from primopt.errors import DatabaseError, InputError, PrimoptError
from primopt.metrics import min_jerk
from primopt.movement import Movement, Task
from primopt.primitives import Primitives, extract, load_primitives, save_primitives
from primopt.tasks.grids import REST_POSTURE

rr = pytest.importorskip("rerun")
pa = pytest.importorskip("pyarrow")

TARGETS = np.array([[0.30, -0.10, -0.20], [0.25, -0.25, -0.10]])
DURATIONS = np.array([1.0, 0.8])


# ------------------------------------------------------------------------------- inputs
@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.bundled("hrp2")


@pytest.fixture(scope="module")
def real_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two real HRP-2 movements (20 samples) solved by the OCP, in a database."""
    from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, solve_task

    config = SynthesisConfig(settings=OCPSettings(samples=20))
    arm = config.arm()
    path = tmp_path_factory.mktemp("viz") / "robot.h5"
    plan = Plan(
        sequence="pairs",
        start_index=np.full(2, -1),
        target_index=np.arange(2),
        depends_on=np.full(2, -1),
        duration=DURATIONS,
        grid_points=TARGETS,
        rest_posture=np.array(REST_POSTURE),
    )
    attrs = {"source": "synthesized", "model_name": arm.name, "model_sha256": arm.urdf_sha256}
    with DatabaseWriter.create(
        path, plan=plan, attrs=attrs, params=config.params(arm), samples=20, n_joints=6
    ) as writer:
        for i in range(2):
            task = Task(np.array(REST_POSTURE), TARGETS[i], float(DURATIONS[i]), -1, i)
            writer.write(i, solve_task(config, task))
    return path


def _recorded_db(
    path: Path, models_dir: str = "nowhere_models", model_sha256: str = "0" * 64
) -> Path:
    """A recorded-style database whose per-movement model folder does not exist.

    ``model_sha256``: the hash its movement records for its model ``human_X_right``.
    """
    arm = ArmModel.bundled("hrp2")
    samples = 15
    t = np.linspace(0.0, 1.0, samples)
    q0 = np.array(REST_POSTURE)
    q = q0 + np.outer(min_jerk(np.zeros(3), np.ones(3), t)[:, 0], [0.3, -0.2, 0.1, 0.4, 0, 0])
    hand = arm.hand(q)
    plan = Plan(
        sequence="recorded",
        start_index=[-1],
        target_index=[0],
        depends_on=[-1],
        duration=[1.0],
        grid_points=hand[-1:],
        rest_posture=q0,
    )
    attrs = {
        "source": "recorded",
        "model_name": "human_ue_adl",
        "model_sha256": "0" * 64,
        "models_dir": models_dir,
    }
    nan = np.full((samples, 12), np.nan)
    with DatabaseWriter.create(
        path,
        plan=plan,
        attrs=attrs,
        params={"dataset": "test"},
        samples=samples,
        n_joints=6,
        labels={"model_name": "str", "model_sha256": "str", "participant": "str"},
    ) as writer:
        movement = Movement(
            task=Task(q[0], hand[-1], 1.0, -1, 0),
            t=t,
            q=q,
            qd=np.gradient(q, t, axis=0),
            u=nan,
            force=nan,
            hand=hand,
            status="recorded",
            iterations=0,
            cost=float("nan"),
            solve_s=float("nan"),
            final_error_m=0.0,
        )
        labels = {"model_name": "human_X_right", "model_sha256": model_sha256, "participant": "X"}
        writer.write(0, movement, labels=labels)
    return path


def _reach_result(arm: ArmModel, samples: int = 12) -> dict[str, object]:
    """A reach result dict built by hand, shaped like ReachResult.to_dict()."""
    tau = np.linspace(0.0, 1.0, samples)
    q0 = np.array(REST_POSTURE)
    q = q0 + np.outer(tau, [0.4, -0.1, 0.2, 0.3, 0.0, 0.1])
    hand = arm.hand(q)
    reference = min_jerk(hand[0], hand[-1], tau)
    return {
        "status": "ok",
        "k": 5,
        "final_error_m": 0.0,
        "max_path_error_m": float(np.max(np.linalg.norm(hand - reference, axis=1))),
        "solve_ms": 1.0,
        "iterations": 3,
        "alpha": [0.0] * 5,
        "q": q.tolist(),
        "hand": hand.tolist(),
        "reference": reference.tolist(),
        "joint_limit_margin_rad": 0.1,
        "solver_status": "Solve_Succeeded",
        "duration": 1.5,
    }


# ------------------------------------------------------------------------------- reading back
def rrd_chunks(path: Path, stores: str = "recordings") -> Iterator:
    """The chunks of the .rrd file's one store of ``stores`` (``recordings``, ``blueprints``)."""
    reader = rr.chunk.RrdReader(path)
    (store,) = getattr(reader, stores)()
    assert store.application_id == "primopt"
    return reader.stream(store=store)


def read_rrd(path: Path) -> dict[str, list]:
    """Record batches of every chunk of the .rrd file's recording, by entity path."""
    out: dict[str, list] = {}
    for chunk in rrd_chunks(path):
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches: list, name: str, timeline: str | None = "time") -> tuple[np.ndarray, list]:
    """Times (s; None for static data) and values of component ``name`` over all chunks."""
    times, values = [], []
    for batch in batches:
        if name not in batch.schema.names:
            continue
        data = batch.column(name).to_pylist()
        if timeline is None:
            assert timeline not in batch.schema.names
            values += data
            continue
        if timeline not in batch.schema.names:
            continue
        ticks = np.asarray(batch.column(timeline).cast(pa.int64()).to_numpy(), dtype=np.int64)
        times += (ticks * 1e-9 if timeline == "time" else ticks).tolist()  # ns -> s
        values += data
    order = np.argsort(times, kind="stable") if times else []
    return np.asarray(times)[order], [values[i] for i in order]


def scalars(batches: list, timeline: str = "time") -> tuple[np.ndarray, np.ndarray]:
    times, values = column(batches, "Scalars:scalars", timeline)
    return times, np.array([v[0] for v in values])


def static(batches: list, name: str) -> list:
    out = []
    for batch in batches:
        if name in batch.schema.names and "time" not in batch.schema.names:
            out += batch.column(name).to_pylist()
    return out


# ------------------------------------------------------------------------------- selection
def test_parse_selection() -> None:
    assert viz.parse_selection("0-9,15", 20) == [*range(10), 15]
    assert viz.parse_selection(" 3 , 1-2,2 ", 4) == [1, 2, 3]
    assert viz.parse_selection("7", 8) == [7]
    for bad in ("", "  ", ",", "a", "1-", "-1", "3-1", "1.5", "0-9,x"):
        with pytest.raises(InputError):
            viz.parse_selection(bad, 20)
    with pytest.raises(InputError, match="out of range"):
        viz.parse_selection("0-10", 10)


def test_import_keeps_rerun_out() -> None:
    code = "import sys, primopt.viz; print('rerun' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------------------------------------- databases
@pytest.fixture(scope="module")
def real_rrd(real_db: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, list]:
    out = tmp_path_factory.mktemp("rrd") / "robot.rrd"
    assert viz.view(real_db, save=out) == out
    assert out.is_file() and not out.with_name("robot.rrd.tmp").exists()
    return read_rrd(out)


def test_database_entities_and_values(real_db: Path, real_rrd: dict, arm: ArmModel) -> None:
    db = read_database(real_db)
    for k, i in enumerate(db.index.tolist()):
        base = f"/movement/{i}"
        for leaf in (
            "arm/segments",
            "arm/joints",
            "hand/path",
            "hand/reference",
            "hand/position",
            "hand/speed",
            "hand/reference_speed",
            "target",
            "info",
        ):
            assert f"{base}/{leaf}" in real_rrd, leaf
        for h, name in enumerate(arm.joint_names):
            t, q = scalars(real_rrd[f"{base}/joints/{name}"])
            assert t[0] == 0.0 and t[-1] == pytest.approx(db.duration[k], abs=1e-9)
            np.testing.assert_allclose(t, db.t[k], atol=1e-9)
            assert q[0] == db.q[k, h, 0] and q[-1] == db.q[k, h, -1]
            np.testing.assert_array_equal(q, db.q[k, h])
            _, sample_q = scalars(real_rrd[f"{base}/joints/{name}"], timeline="sample")
            np.testing.assert_array_equal(sample_q, db.q[k, h])
        (path,) = static(real_rrd[f"{base}/hand/path"], "LineStrips3D:strips")[0:1]
        np.testing.assert_allclose(np.array(path[0]), db.hand[k].T, atol=1e-6)
        (ref,) = static(real_rrd[f"{base}/hand/reference"], "LineStrips3D:strips")
        ref = np.array(ref[0])
        np.testing.assert_allclose(ref[0], db.hand[k, :, 0], atol=1e-6)
        np.testing.assert_allclose(ref[-1], db.target[k], atol=1e-6)
        (target,) = static(real_rrd[f"{base}/target"], "Points3D:positions")
        np.testing.assert_allclose(target[0], db.target[k], atol=1e-6)
        t, speed = scalars(real_rrd[f"{base}/hand/speed"])
        expected = np.linalg.norm(np.gradient(db.hand[k].T, db.t[k], axis=0), axis=1)
        np.testing.assert_allclose(speed, expected, rtol=1e-12)


def test_skeleton_follows_forward_kinematics(real_db: Path, real_rrd: dict) -> None:
    db = read_database(real_db)
    t, strips = column(real_rrd["/movement/1/arm/segments"], "LineStrips3D:strips")
    np.testing.assert_allclose(t, db.t[1], atol=1e-9)
    assert len(strips) == db.t.shape[1]
    for j in (0, len(strips) - 1):
        (strip,) = strips[j]
        strip = np.array(strip)
        assert strip.shape == (8, 3)  # base, 6 joint origins, palm
        np.testing.assert_allclose(strip[0], 0.0, atol=1e-7)
        np.testing.assert_allclose(strip[-1], db.hand[1, :, j], atol=1e-5)
    _, points = column(real_rrd["/movement/1/arm/joints"], "Points3D:positions")
    assert np.array(points[0]).shape == (8, 3)


def _quat_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_urdf_frames_compose_to_the_hand(real_db: Path, real_rrd: dict, arm: ArmModel) -> None:
    """The URDF joint transforms logged by Rerun's URDF support chain up to the palm."""
    db = read_database(real_db)
    prefix = "/movement/0/urdf/joints/"
    joints = sorted(e for e in real_rrd if e.startswith(prefix))
    assert {e[len(prefix) :] for e in joints} == {*arm.joint_names, "PALM_FIXED"}
    (root,) = static(real_rrd["/movement/0/urdf/root"], "Transform3D:child_frame")
    assert root == ["movement0/shoulder_base"]
    assert "/movement/0/urdf/links/palm" in real_rrd
    j = db.t.shape[1] - 1
    edges = {}

    def at(batches: list, name: str) -> object:
        """The first instance of ``name`` at sample j (static or on the time line)."""
        rows = static(batches, name) or column(batches, name)[1][j : j + 1]
        return rows[0][0]

    for entity in joints:
        batches = real_rrd[entity]
        quat = at(batches, "Transform3D:quaternion")
        edges[at(batches, "Transform3D:child_frame")] = (
            at(batches, "Transform3D:parent_frame"),
            _quat_matrix(*quat),
            np.array(at(batches, "Transform3D:translation")),
        )
    frame, position = "movement0/palm", np.zeros(3)
    while frame in edges:
        parent, rotation, translation = edges[frame]
        position = rotation @ position + translation
        frame = parent
    assert frame == "movement0/shoulder_base"
    np.testing.assert_allclose(position, db.hand[0, :, j], atol=1e-5)


@pytest.mark.skipif(shutil.which("rerun") is None, reason="no rerun executable")
def test_rerun_verifies_the_file(real_db: Path, tmp_path: Path) -> None:
    out = viz.view(real_db, save=tmp_path / "robot.rrd")
    done = subprocess.run(
        ["rerun", "rrd", "verify", str(out)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    # Rerun's own reader (the viewer's, in Rust) sees what the SDK reader sees: the same chunks
    # of the same entities with the same rows and columns, and the samples of every joint
    printed = subprocess.run(
        ["rerun", "rrd", "print", str(out)], capture_output=True, text=True, timeout=120
    )
    assert printed.returncode == 0, printed.stderr
    line = re.compile(r"^Chunk\(\w+\) with (\d+) rows \(.*?\) - (\S+) - data columns: \[(.*)\]$")
    chunks = [
        (n, e, " ".join(sorted(c.split())))
        for n, e, c in (m.groups() for m in map(line.match, printed.stdout.splitlines()) if m)
    ]

    def sdk(stores: str) -> list[tuple[str, str, str]]:
        batches = [(c.entity_path, c.to_record_batch()) for c in rrd_chunks(out, stores)]
        return [
            (str(b.num_rows), e, " ".join(sorted(n for n in b.schema.names if ":" in n)))
            for e, b in batches
        ]

    # the file's two stores (the recording and its blueprint), chunk for chunk
    assert sorted(chunks) == sorted(sdk("recordings") + sdk("blueprints"))
    entities = read_rrd(out)
    db = read_database(real_db)
    for k, i in enumerate(db.index.tolist()):
        for h, name in enumerate(ArmModel.bundled().joint_names):
            entity = f"/movement/{i}/joints/{name}"
            rows = [int(n) for n, e, c in chunks if e == entity and c == "Scalars:scalars"]
            assert sum(rows) == db.t.shape[1]  # every sample, once
            np.testing.assert_array_equal(scalars(entities[entity])[1], db.q[k, h])


def test_selection_logs_only_the_chosen_movement(real_db: Path, tmp_path: Path) -> None:
    out = viz.view(real_db, movements="1", save=tmp_path / "one.rrd")
    entities = read_rrd(out)
    assert any(e.startswith("/movement/1/") for e in entities)
    assert not any(e.startswith("/movement/0") for e in entities)


def test_recorded_database_without_its_models(tmp_path: Path) -> None:
    db_path = _recorded_db(tmp_path / "human.h5")
    with pytest.warns(RuntimeWarning, match="could not be loaded"):
        out = viz.view(db_path, save=tmp_path / "human.rrd")
    entities = read_rrd(out)
    assert "/movement/0/arm/segments" not in entities
    assert "/movement/0/hand/path" in entities
    db = read_database(db_path)
    # no model: the joint names fall back to joint_h
    _, q = scalars(entities["/movement/0/joints/joint_3"])
    np.testing.assert_array_equal(q, db.q[0, 3])
    ((text,),) = static(entities["/movement/0/info"], "TextDocument:text")
    assert "could not be loaded" in text and "human_X_right" in text
    assert "arm is not drawn" in text


def test_recorded_database_with_its_models(tmp_path: Path) -> None:
    (tmp_path / "human_models").mkdir()
    # the participant's URDF: a human arm model in the one joint convention (the importer's)
    from primopt.human.model import BasePlacement, human_urdf, new_person

    person = new_person(1.75, 70.0, "M", code="X")
    text = human_urdf(person, "right", BasePlacement.identity())
    (tmp_path / "human_models" / "human_X_right.urdf").write_text(text)
    # a models folder whose URDF is not the one the movement records is refused, not drawn
    stale = _recorded_db(tmp_path / "stale.h5", models_dir="human_models")
    with pytest.raises(DatabaseError, match="model_sha256"):
        viz.view(stale, save=tmp_path / "stale.rrd")
    assert not (tmp_path / "stale.rrd").exists()
    sha = hashlib.sha256(text.encode()).hexdigest()
    db_path = _recorded_db(tmp_path / "human.h5", models_dir="human_models", model_sha256=sha)
    out = viz.view(db_path, save=tmp_path / "human.rrd")
    entities = read_rrd(out)
    assert "/movement/0/arm/segments" in entities
    assert "/movement/0/joints/elbow_flexion" in entities  # named by the human model


# ------------------------------------------------------------------------------- primitives
def toy_primitives(folder: Path, m: int, rank: int) -> tuple[Path, Primitives]:
    """A primitives file of ``rank`` primitives from a toy database of ``m`` movements."""
    write_db(folder / "toy.h5", m, rank)
    path = folder / "p.h5"
    save_primitives(extract([folder / "toy.h5"], k_max=rank), path)
    return path, load_primitives(path)


def test_primitives_curves(tmp_path: Path) -> None:
    p_path, p = toy_primitives(tmp_path, 8, 3)
    out = viz.view(p_path, save=tmp_path / "p.rrd")
    entities = read_rrd(out)
    for k in range(3):
        for h in range(6):
            t, values = scalars(entities[f"/primitives/{k}/joint_{h}"])
            np.testing.assert_array_equal(values, p.phi[k, h])
            assert t[0] == 0.0 and t[-1] == pytest.approx(p.duration_s)
    ks, vaf = scalars(entities["/primitives/vaf"], timeline="K")
    np.testing.assert_array_equal(ks, [1, 2, 3])
    np.testing.assert_array_equal(vaf, p.vaf)
    out = viz.view(p_path, movements="2", save=tmp_path / "p2.rrd")
    entities = read_rrd(out)
    assert "/primitives/2/joint_0" in entities and "/primitives/0/joint_0" not in entities
    with pytest.raises(InputError):
        viz.view(p_path, movements="3", save=tmp_path / "p3.rrd")
    assert not (tmp_path / "p3.rrd").exists()


# ------------------------------------------------------------------------------- reach results
def test_reach_result_json(tmp_path: Path, arm: ArmModel) -> None:
    result = _reach_result(arm)
    path = tmp_path / "reach.json"
    path.write_text(json.dumps(result))
    out = viz.view(path, save=tmp_path / "reach.rrd")
    entities = read_rrd(out)
    q = np.array(result["q"])
    for h, name in enumerate(arm.joint_names):
        t, values = scalars(entities[f"/movement/0/joints/{name}"])
        assert t[0] == 0.0 and t[-1] == pytest.approx(1.5)
        assert values[0] == q[0, h] and values[-1] == q[-1, h]
    (ref,) = static(entities["/movement/0/hand/reference"], "LineStrips3D:strips")
    np.testing.assert_allclose(np.array(ref[0]), result["reference"], atol=1e-6)
    (target,) = static(entities["/movement/0/target"], "Points3D:positions")
    np.testing.assert_allclose(target[0], result["reference"][-1], atol=1e-6)
    _, strips = column(entities["/movement/0/arm/segments"], "LineStrips3D:strips")
    np.testing.assert_allclose(np.array(strips[-1][0])[-1], result["hand"][-1], atol=1e-5)


def test_the_target_shown_is_the_one_the_result_records(tmp_path: Path, arm: ArmModel) -> None:
    """A reference that does not end at the target (``--reference prior``): the query's own."""
    result = _reach_result(arm)
    target = (np.array(result["reference"][-1]) + [0.0, 0.02, 0.0]).tolist()
    path = tmp_path / "reach.json"
    path.write_text(json.dumps({**result, "q0": result["q"][0], "target": target}))
    entities = read_rrd(viz.view(path, save=tmp_path / "reach.rrd"))
    (shown,) = static(entities["/movement/0/target"], "Points3D:positions")
    np.testing.assert_allclose(shown[0], target, atol=1e-6)
    (info,) = static(entities["/movement/0/info"], "TextDocument:text")
    assert np.array2string(np.array(target), precision=4, separator=", ") in str(info)


def test_reach_json_lines_and_dict(tmp_path: Path, arm: ArmModel) -> None:
    result = _reach_result(arm)
    path = tmp_path / "reach.jsonl"
    path.write_text(json.dumps(result) + "\n" + json.dumps({**result, "duration": 2.0}) + "\n")
    entities = read_rrd(viz.view(path, movements="1", save=tmp_path / "r.rrd"))
    t, _ = scalars(entities["/movement/1/hand/speed"])
    assert t[-1] == pytest.approx(2.0)
    assert not any(e.startswith("/movement/0") for e in entities)
    # a dict logged directly into a caller's recording
    rec = rr.RecordingStream("primopt", recording_id="dict")
    rec.save(tmp_path / "d.rrd")
    assert viz.log_reach(result, rec, arm, index=7, urdf=False) == [7]
    rec.flush()
    rec.disconnect()
    entities = read_rrd(tmp_path / "d.rrd")
    assert "/movement/7/arm/segments" in entities
    assert not any("/urdf/" in e for e in entities)


def recording_name(entities: dict[str, list]) -> list[str]:
    return [n for (n,) in static(entities["/__properties"], "RecordingInfo:name")]


def test_reach_results_in_memory_are_shown_like_a_file(tmp_path: Path, arm: ArmModel) -> None:
    result = _reach_result(arm)
    second = {**result, "duration": 2.0}
    path = tmp_path / "reach.jsonl"
    path.write_text(json.dumps(result) + "\n" + json.dumps(second) + "\n")
    from_file = read_rrd(viz.view(path, save=tmp_path / "file.rrd"))
    in_memory = read_rrd(viz.view([result, second], save=tmp_path / "mem.rrd", title="mine"))
    for entity in ("/movement/1/hand/speed", "/movement/0/joints/R_ELBOW_P"):
        np.testing.assert_array_equal(scalars(in_memory[entity]), scalars(from_file[entity]))
    assert recording_name(in_memory) == ["mine"] and recording_name(from_file) == [path.name]
    ((text,),) = static(in_memory["/info"], "TextDocument:text")
    assert text.startswith("# mine (reach)")
    ((text,),) = static(in_memory["/movement/0/info"], "TextDocument:text")
    assert "- **file**: (in memory)" in text
    untitled = read_rrd(viz.view(result, movements="0", save=tmp_path / "one.rrd"))
    assert recording_name(untitled) == ["reach"]
    with pytest.raises(InputError, match="results"):
        viz.view([{"q": []}], save=tmp_path / "bad.rrd")
    _nothing_left(tmp_path / "bad.rrd")


# ------------------------------------------------------------------------------- bad inputs
def _nothing_left(out: Path) -> None:
    assert not out.exists()
    assert not out.with_name(out.name + ".tmp").exists()


def test_missing_and_foreign_files(tmp_path: Path) -> None:
    out = tmp_path / "out.rrd"
    with pytest.raises(DatabaseError, match="no such file"):
        viz.view(tmp_path / "missing.h5", save=out)
    _nothing_left(out)
    text = tmp_path / "notes.txt"
    text.write_text("hello\n")
    with pytest.raises(DatabaseError, match="not a primopt"):
        viz.view(text, save=out)
    _nothing_left(out)
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    with pytest.raises(DatabaseError, match="not a primopt database or primitives"):
        viz.view(tmp_path / "foreign.h5", save=out)
    _nothing_left(out)
    binary = tmp_path / "blob.bin"
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(DatabaseError):
        viz.view(binary, save=out)
    _nothing_left(out)
    (tmp_path / "other.json").write_text(json.dumps({"q": [[0.0]]}))
    with pytest.raises(DatabaseError, match="reach-result"):
        viz.view(tmp_path / "other.json", save=out)
    _nothing_left(out)


def test_bad_selections(real_db: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.rrd"
    for selection in ("", "2", "0-2", "x", []):
        with pytest.raises(InputError):
            viz.view(real_db, movements=selection, save=out)
        _nothing_left(out)
    rec = rr.RecordingStream("primopt", recording_id="bad")
    with pytest.raises(InputError, match="stored"):
        viz.log_database(real_db, rec, movements=[5])


def test_bad_output_options(real_db: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match=".rrd"):
        viz.view(real_db, save=tmp_path / "out.txt")
    with pytest.raises(InputError, match="existing folder"):
        viz.view(real_db, save=tmp_path / "no" / "out.rrd")
    with pytest.raises(InputError, match="exactly one"):
        viz.view(real_db)
    assert list(tmp_path.iterdir()) == []


def test_failure_while_logging_leaves_no_file(
    real_db: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out.rrd"
    out.write_bytes(b"previous")

    def broken(rec: object, m: object, **kwargs: object) -> None:
        rec.log("/movement/0/target", rr.Points3D([[0.0, 0.0, 0.0]]), static=True)
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(viz.record, "log_movement", broken)
    with pytest.raises(RuntimeError, match="disk on fire"):
        viz.view(real_db, save=out)
    assert out.read_bytes() == b"previous"  # the old file is untouched
    assert not out.with_name("out.rrd.tmp").exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="display check is for Linux")
def test_spawn_without_display(real_db: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(viz.ViewerError, match="--save") as caught:
        viz.view(real_db, spawn=True)
    assert isinstance(caught.value, PrimoptError) and caught.value.exit_code == 2


# ------------------------------------------------------------------------------- layouts
KIND = {1: "tabs", 2: "horizontal", 3: "vertical", 4: "grid"}


def read_blueprint(path: Path) -> dict[str, dict]:
    """The blueprint of an .rrd file: its views, containers and panels by blueprint path."""
    parts: dict[str, dict] = {}
    for chunk in rrd_chunks(path, "blueprints"):
        batch = chunk.to_record_batch()
        entry = parts.setdefault(chunk.entity_path.lstrip("/"), {})
        for name in batch.schema.names:
            if ":" in name:
                values = batch.column(name).to_pylist()[-1]
                entry[name.split(":", 1)[1]] = values
    return parts


def views(parts: dict[str, dict], cls: str | None = None) -> dict[str, dict]:
    """Views (``view/<id>``) with their contents query and properties, of one class."""
    out = {}
    for path, entry in parts.items():
        if path.startswith("view/") and path.count("/") == 1:
            if cls is None or entry["class_identifier"] == [cls]:
                props = {
                    p.rsplit("/", 1)[1]: e for p, e in parts.items() if p.startswith(path + "/")
                }
                out[path] = {**entry, **props}
    return out


def extent(parts: dict[str, dict], target: str) -> tuple[float, float]:
    """(width, height) fraction of the window a view gets (tabs and grids: all of theirs)."""
    (root,) = parts["viewport"]["root_container"]
    import uuid as _uuid

    def walk(node: str, width: float, height: float) -> tuple[float, float] | None:
        if node == target:
            return width, height
        entry = parts.get(node, {})
        kids = entry.get("contents") or []
        kind = KIND.get(entry.get("container_kind", [0])[0])
        shares = entry.get("col_shares" if kind == "horizontal" else "row_shares")
        weights = shares or [1.0] * len(kids)
        for kid, weight in zip(kids, weights, strict=True):
            w = width * weight / sum(weights) if kind == "horizontal" else width
            h = height * weight / sum(weights) if kind == "vertical" else height
            found = walk(kid, w, h)
            if found is not None:
                return found
        return None

    found = walk(f"container/{_uuid.UUID(bytes=bytes(root))}", 1.0, 1.0)
    assert found is not None, target
    return found


def share(parts: dict[str, dict], target: str) -> float:
    """Fraction of the window a view or container gets (tabs give all of theirs)."""
    width, height = extent(parts, target)
    return width * height


def query(view: dict) -> list[str]:
    return view["ViewContents"]["query"]


def one_3d_view(parts: dict) -> tuple[str, dict]:
    ((path, view),) = views(parts, "3D").items()
    assert {"+ /movement/**", "+ /against/**"} <= set(query(view))
    return path, view


@pytest.fixture(scope="module")
def small_db(small_grid) -> Path:
    """The demo's database: 16 real HRP-2 movements of the small grid (the session's build)."""
    return small_grid(30)


def test_single_layout(real_db: Path, tmp_path: Path) -> None:
    out = viz.view(real_db, layout="single", save=tmp_path / "single.rrd")
    parts = read_blueprint(out)
    path, space = one_3d_view(parts)
    assert share(parts, path) >= 0.5
    grid = space["LineGrid3D"]
    assert grid["visible"] == [True]
    assert grid["plane"][0][:3] == [0.0, 0.0, 1.0]
    assert grid["plane"][0][3] == pytest.approx(-0.45)
    plots = views(parts, "TimeSeries")
    for i in (0, 1):
        (joints,) = [v for v in plots.values() if query(v) == [f"+ /movement/{i}/joint_angles"]]
        assert joints["display_name"] == [f"movement {i}: joint angles (rad)"]
        (speed,) = [v for v in plots.values() if f"+ /movement/{i}/hand/speed" in query(v)]
        assert f"+ /movement/{i}/hand/reference_speed" in query(speed)
        assert "min-jerk" in speed["display_name"][0]
    texts = {v["space_origin"][0] for v in views(parts, "TextDocument").values()}
    assert texts == {"/info", "/movement/0/info", "/movement/1/info"}
    panel = parts["time_panel"]
    assert panel["timeline"] == ["time"] and panel["play_state"] == [1]  # paused
    # the 3D camera looks at the middle of the arm's workspace (the base, the hand paths and
    # the arm at the start and the end of each movement), from in front
    eye = space["EyeControls3D"]
    db = read_database(real_db)
    arm = ArmModel.bundled("hrp2")
    ends = [viz.skeleton(arm, q.T[[0, -1]]).reshape(-1, 3) for q in db.q]
    points = np.vstack([np.zeros((1, 3)), *db.hand.transpose(0, 2, 1), *ends])
    middle = (points.min(axis=0) + points.max(axis=0)) / 2
    np.testing.assert_allclose(eye["look_target"][0], middle, atol=1e-6)
    assert eye["position"][0][0] > middle[0] + 0.3  # x forward: the camera is in front


#: Rerun 0.41's vertical field of view of a 3D view (re_view_spatial ``Eye::DEFAULT_FOV_Y``).
FOV_Y_DEG = 55.0
#: The screenshots' window, px, less the top bar and the collapsed time panel (70 px), and a
#: view's title bar (28 px): measured on docs/figures/rerun_compare.png (1600 x 1000).
WINDOW = (1600.0, 1000.0 - 70.0)
TITLE = 28.0


def arm_points(entities: dict[str, list]) -> np.ndarray:
    """Every point of the recording's arms (every sample), hand paths, references, targets."""
    points = []
    for entity, batches in entities.items():
        if not entity.startswith(("/movement/", "/against/")):
            continue
        if entity.endswith("/arm/segments"):
            _, strips = column(batches, "LineStrips3D:strips")
            points += [p for row in strips for strip in row for p in strip]
        elif entity.endswith(("/hand/path", "/hand/reference")):
            points += [p for row in static(batches, "LineStrips3D:strips") for s in row for p in s]
        elif entity.endswith("/target"):
            points += [p for row in static(batches, "Points3D:positions") for p in row]
    return np.asarray(points, dtype=float)


def on_screen(eye: dict, points: np.ndarray, aspect: float) -> np.ndarray:
    """Points (P, 3) m in normalised view coordinates (P, 2) of the blueprint's 3D eye.

    Rerun's orbit eye: ``look_at_rh(position, look_target, eye_up)`` and a perspective of
    :data:`FOV_Y_DEG` vertically, ``aspect`` (width / height) times wider; inside the view
    is |x|, |y| <= 1.
    """
    position = np.asarray(eye["position"][0], dtype=float)
    forward = np.asarray(eye["look_target"][0], dtype=float) - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, eye["eye_up"][0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - position
    depth = rel @ forward
    assert np.all(depth > 0.0), "a point behind the eye"
    half = np.tan(np.radians(FOV_Y_DEG) / 2)
    return np.c_[rel @ right / (depth * half * aspect), rel @ up / (depth * half)]


def eye_reach(out: Path) -> float:
    """How far out the arm points of ``out`` are seen in its 3D view (1: at its edge).

    The largest normalised coordinate of :func:`arm_points` seen by the blueprint's eye, in
    the view's aspect in the :data:`WINDOW`.
    """
    parts = read_blueprint(out)
    path, space = one_3d_view(parts)
    width, height = extent(parts, path)
    aspect = WINDOW[0] * width / (WINDOW[1] * height - TITLE)
    xy = on_screen(space["EyeControls3D"], arm_points(read_rrd(out)), aspect)
    return float(np.max(np.abs(xy)))


def assert_the_eye_sees_every_arm_point(out: Path) -> float:
    """The 3D view's eye sees every arm point of ``out``, and they fill the view."""
    reach = eye_reach(out)
    assert reach <= 0.95, f"an arm point at {reach:.2f} of the half-view (cut off beyond 1)"
    assert reach >= 0.5, f"the arm fills {reach:.2f} of the half-view: a small blob"
    return reach


def test_compare_camera_sees_the_whole_arm_at_every_sample(real_db: Path, tmp_path: Path) -> None:
    # `view DB.h5 --layout compare`: a wide 3D view on top, the arm moving at every sample
    out = viz.view(real_db, layout="compare", save=tmp_path / "compare.rrd")
    parts = read_blueprint(out)
    path, _ = one_3d_view(parts)
    width, height = extent(parts, path)
    assert width == 1.0 and height >= 0.5
    assert_the_eye_sees_every_arm_point(out)


@pytest.mark.parametrize("layout", ["single", "overview"])
def test_other_layouts_see_the_whole_arm_too(real_db: Path, tmp_path: Path, layout: str) -> None:
    out = viz.view(real_db, layout=layout, save=tmp_path / f"{layout}.rrd")
    assert eye_reach(out) <= 0.95  # their cameras (1.3 times the extent away) unchanged


@pytest.mark.e2e
@pytest.mark.parametrize("layout", viz.LAYOUTS)
def test_every_layout_gives_the_3d_view_half_the_window(
    small_db: Path, tmp_path: Path, layout: str
) -> None:
    out = viz.view(small_db, layout=layout, save=tmp_path / f"{layout}.rrd")
    parts = read_blueprint(out)
    path, _ = one_3d_view(parts)
    assert share(parts, path) >= 0.5
    plots = views(parts, "TimeSeries")
    shown = set()
    for view in plots.values():
        for q in query(view):
            if q.endswith("/hand/speed"):
                shown.add(int(q.split("/")[2]))
                assert q.replace("speed", "reference_speed") in query(view)
    assert shown == set(range(16))  # every movement's speed beside its min-jerk speed
    containers = [e for p, e in parts.items() if p.startswith("container/")]
    kinds = {KIND[e["container_kind"][0]] for e in containers}
    if layout == "overview":
        joint_plots = [v for v in plots.values() if "every movement" in v["display_name"][0]]
        assert len(joint_plots) == 7  # 6 joints + the speed of every movement
        r_elbow = [v for v in joint_plots if v["display_name"][0].startswith("R_ELBOW_P")]
        assert query(r_elbow[0]) == [f"+ /movement/{i}/joints/R_ELBOW_P" for i in range(16)]
    else:
        per_movement = [v for v in plots.values() if v["display_name"][0].endswith("(rad)")]
        assert len(per_movement) == 16
    if layout == "compare":
        assert "grid" in kinds


def test_palette_is_the_same_in_3d_and_plots(real_db: Path, real_rrd: dict) -> None:
    from primopt.viz import style

    def rgb(packed: int) -> tuple[int, int, int]:
        return (packed >> 24 & 255, packed >> 16 & 255, packed >> 8 & 255)

    seen = []
    for position, i in enumerate((0, 1)):
        base = f"/movement/{i}"
        (path,) = static(real_rrd[f"{base}/hand/path"], "LineStrips3D:colors")
        (speed,) = static(real_rrd[f"{base}/hand/speed"], "SeriesLines:colors")
        (target,) = static(real_rrd[f"{base}/target"], "Points3D:colors")
        (marker,) = static(real_rrd[f"{base}/hand/position"], "Points3D:colors")
        (links,) = static(real_rrd[f"{base}/arm/links"], "Capsules3D:colors")
        colours = {rgb(c[0]) for c in (path, speed, target, marker, links)}
        assert colours == {style.colour(position)}
        (radius,) = static(real_rrd[f"{base}/hand/position"], "Points3D:radii")
        assert radius[0] >= 0.015  # a hand marker one sees
        (ref,) = static(real_rrd[f"{base}/hand/reference_speed"], "SeriesLines:colors")
        assert rgb(ref[0]) == style.REFERENCE
        names = [
            static(b, "SeriesLines:names")[0][0]
            for e, b in real_rrd.items()
            if f"{base}/joints/" in e
        ]
        assert all(n.startswith(f"movement {i} ") and n.endswith(" (rad)") for n in names)
        seen.append(style.colour(position))
    assert seen[0] != seen[1]


def test_link_axes_only_when_asked(real_db: Path, real_rrd: dict, tmp_path: Path) -> None:
    def axes(entities: dict) -> list[str]:
        return [
            e
            for e, batches in entities.items()
            if any("TransformAxes3D:axis_length" in b.schema.names for b in batches)
        ]

    assert axes(real_rrd) == []
    assert "/movement/0/urdf/links/palm" in real_rrd  # the frames are there, without axes
    shown = read_rrd(viz.view(real_db, movements="0", axes=True, save=tmp_path / "axes.rrd"))
    assert "/movement/0/urdf/links/palm" in axes(shown)


def test_capsules_between_the_joints(real_db: Path, real_rrd: dict, arm: ArmModel) -> None:
    db = read_database(real_db)
    batches = real_rrd["/movement/0/arm/links"]
    _, lengths = column(batches, "Capsules3D:lengths")
    _, starts = column(batches, "Capsules3D:translations")
    _, quats = column(batches, "Capsules3D:quaternions")
    j = db.t.shape[1] - 1
    ends = [
        np.array(s) + _quat_matrix(*qq) @ np.array([0.0, 0.0, length])
        for s, qq, length in zip(starts[j], quats[j], lengths[j], strict=True)
    ]
    # upper arm, forearm, wrist to palm: the last capsule ends at the hand
    assert len(ends) == 3
    np.testing.assert_allclose(ends[-1], db.hand[0, :, j], atol=1e-5)
    np.testing.assert_allclose(np.array(starts[j][0]), 0.0, atol=1e-7)
    np.testing.assert_allclose(lengths[j], [0.25, 0.25, 0.05 + 0.05], atol=0.06)
    (torso,) = static(real_rrd["/scene/torso"], "Boxes3D:half_sizes")
    assert len(torso) == 1
    (coords,) = static(real_rrd["/"], "ViewCoordinates:xyz")
    assert coords  # z up


@pytest.mark.slow
def test_big_database_gets_a_default_selection(tmp_path: Path) -> None:
    write_db(tmp_path / "big.h5", 40, 3)
    with pytest.warns(RuntimeWarning, match="showing 16 of 40"):
        out = viz.view(tmp_path / "big.h5", save=tmp_path / "big.rrd")
    entities = read_rrd(out)
    shown = sorted({int(e.split("/")[2]) for e in entities if e.startswith("/movement/")})
    assert len(shown) == 16 and shown[0] == 0 and shown[-1] == 39
    ((text,),) = static(entities["/info"], "TextDocument:text")
    assert "16 of 40" in text and "--movements" in text
    explicit = read_rrd(viz.view(tmp_path / "big.h5", movements="0-19", save=tmp_path / "m.rrd"))
    assert {int(e.split("/")[2]) for e in explicit if e.startswith("/movement/")} == set(range(20))


@pytest.mark.slow
def test_primitives_layout(tmp_path: Path) -> None:
    p_path, p = toy_primitives(tmp_path, 20, 8)
    out = viz.view(p_path, save=tmp_path / "p.rrd")
    entities = read_rrd(out)
    for entity, expected in (
        ("/primitives/by_k/vaf", p.vaf),
        ("/primitives/by_k/rmse_rad", p.rmse_rad),
    ):
        (values,) = static(entities[entity], "BarChart:values")
        (abscissa,) = static(entities[entity], "BarChart:abscissa")
        np.testing.assert_allclose(np.array(values[0]["buffer"]), expected)  # type: ignore[index]
        np.testing.assert_array_equal(np.array(abscissa[0]["buffer"]), np.arange(1, 9))  # type: ignore[index]
    parts = read_blueprint(out)
    charts = {v["space_origin"][0] for v in views(parts, "2D").values()}
    assert {"/primitives/by_k/vaf_chart", "/primitives/by_k/rmse_chart"} <= charts
    origins = {v["space_origin"][0] for v in views(parts, "TimeSeries").values()}
    assert {f"/primitives/{k}" for k in range(8)} <= origins  # every primitive, not 8 of 30
    tabs = [
        e for p_, e in parts.items() if e.get("display_name", [""])[0].startswith("primitives ")
    ]
    assert sorted(t["display_name"][0] for t in tabs) == ["primitives 0-5", "primitives 6-7"]


def test_against_overlays_the_optimal_movement(
    real_db: Path, tmp_path: Path, arm: ArmModel
) -> None:
    db = read_database(real_db)
    k = 1  # a reach result towards the target of movement 1
    q = db.q[k].T + 0.01
    hand = arm.hand(q)
    reference = min_jerk(hand[0], db.target[k], np.linspace(0, 1, len(q)))
    result = {
        "status": "ok",
        "q": q.tolist(),
        "hand": hand.tolist(),
        "reference": reference.tolist(),
    }
    path = tmp_path / "r.json"
    path.write_text(json.dumps([result]))
    out = viz.view(path, against=real_db, save=tmp_path / "against.rrd")
    entities = read_rrd(out)
    _, q_against = scalars(entities["/against/0/joints/R_ELBOW_P"])
    np.testing.assert_array_equal(q_against, db.q[k, 3])  # the optimal movement of that task
    ((text,),) = static(entities["/against/0/info"], "TextDocument:text")
    assert "plan index 1" in text
    (name,) = static(entities["/against/0/hand/speed"], "SeriesLines:names")
    assert name == ["optimal 0 hand speed (m/s)"]
    parts = read_blueprint(out)
    path3d, _ = one_3d_view(parts)
    assert share(parts, path3d) >= 0.5
    plots = views(parts, "TimeSeries")
    assert any(
        set(query(v)) == {"+ /movement/0/joint_angles", "+ /against/0/joint_angles"}
        for v in plots.values()
    )
    assert any("+ /against/0/hand/speed" in query(v) for v in plots.values())
    with pytest.raises(InputError, match="layout"):
        viz.view(path, layout="nope", save=tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()


def test_urdf_meshes_follow_pinocchio_geometry(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """UR5 (example-robot-data): its link meshes, posed like pinocchio's GeometryModel."""
    import sysconfig

    import pinocchio as pin

    share_dir = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"
    urdf = share_dir / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    if not urdf.is_file():
        pytest.skip("example-robot-data is not installed")
    ur5 = ArmModel(urdf, "tool0")
    tau = np.linspace(0.0, 1.0, 10)
    q = np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0]) + np.outer(
        tau, [0.8, -0.6, 0.9, -0.5, 0.4, 0.3]
    )
    hand = ur5.hand(q)
    result = {
        "q": q.tolist(),
        "hand": hand.tolist(),
        "reference": min_jerk(hand[0], hand[-1], tau).tolist(),
    }
    path = tmp_path / "ur5.json"
    path.write_text(json.dumps(result))
    # without the meshes extra (COLLADA visuals not converted): the STL collision meshes
    monkeypatch.setattr("primopt.viz.meshes.convertible", lambda path: False)
    out = viz.view(path, model=str(urdf), tip_frame="tool0", save=tmp_path / "ur5.rrd")
    entities = read_rrd(out)
    assert "/movement/0/arm/links" not in entities  # meshes, not capsules
    # pinocchio's own reading of the URDF's (readable, STL) collision meshes
    geometry = pin.buildGeomFromUrdf(
        ur5.model, str(urdf), pin.GeometryType.COLLISION, package_dirs=[str(share_dir)]
    )
    data, gdata = ur5.model.createData(), pin.GeometryData(geometry)
    pin.forwardKinematics(ur5.model, data, q[-1])
    pin.updateGeometryPlacements(ur5.model, data, geometry, gdata)
    checked = 0
    for g, obj in enumerate(geometry.geometryObjects):
        if not obj.meshPath.endswith(".stl"):
            continue
        entity = f"/movement/0/arm/links/{Path(obj.meshPath).stem}"  # one per mesh file
        (media,) = static(entities[entity], "Asset3D:media_type")
        assert media == ["model/stl"]
        _, translation = column(entities[entity], "InstancePoses3D:translations")
        _, quat = column(entities[entity], "InstancePoses3D:quaternions")
        np.testing.assert_allclose(translation[-1][0], gdata.oMg[g].translation, atol=1e-5)
        np.testing.assert_allclose(_quat_matrix(*quat[-1][0]), gdata.oMg[g].rotation, atol=1e-5)
        checked += 1
    assert checked == 7


@pytest.mark.e2e
def test_cli_view_and_reach_rerun_carry_their_blueprint(small_db: Path, tmp_path: Path) -> None:
    p_path = tmp_path / "p.h5"
    assert primopt("extract", str(small_db), str(p_path), "--k-max", "8").returncode == 0
    db = read_database(small_db)
    q0 = ",".join(f"{v:.6f}" for v in db.q0[3])
    target = ",".join(f"{v:.6f}" for v in db.target[3] + 0.01)
    reach_rrd = tmp_path / "near3.rrd"
    run = primopt(
        "reach",
        "--primitives",
        str(p_path),
        "--q0",
        q0,
        "--target",
        target,
        "--rerun",
        str(reach_rrd),
    )
    assert run.returncode == 0, run.stderr
    entities = read_rrd(reach_rrd)  # the results went to the viewer in memory, named by OUT
    where = ", ".join(f"{v:.3f}" for v in db.target[3] + 0.01)
    assert recording_name(entities) == [f"near3.rrd: reach to {where} m"]
    ((text,),) = static(entities["/movement/0/info"], "TextDocument:text")
    assert "- **file**: (in memory)" in text
    parts = read_blueprint(reach_rrd)
    path3d, _ = one_3d_view(parts)
    assert share(parts, path3d) >= 0.5
    names = {v["display_name"][0] for v in views(parts, "TimeSeries").values()}
    assert names == {
        "result 0 (K = 8): joint angles (rad)",
        "result 0 (K = 8): hand speed vs min-jerk (grey) (m/s)",
        "path error (mm)",
    }
    out = tmp_path / "view.rrd"
    run = primopt(
        "view", str(small_db), "--movements", "0-5", "--layout", "compare", "--save", str(out)
    )
    assert run.returncode == 0, run.stderr
    parts = read_blueprint(out)
    grids = [
        e for p, e in parts.items() if p.startswith("container/") and e["container_kind"] == [4]
    ]
    assert len(grids) == 1 and len(grids[0]["contents"]) == 6
    run = primopt("view", str(small_db), "--layout", "nope", "--save", str(out))
    assert run.returncode == 2 and "--layout" in run.stderr


# ------------------------------------------------------------------------------- issue 27
def _static_points(batches: list, name: str) -> np.ndarray:
    ((values,),) = [static(batches, name)]
    return np.array(values, dtype=float)


def test_vaf_and_rmse_are_lines_against_k_with_a_tick_per_k(tmp_path: Path) -> None:
    p_path, p = toy_primitives(tmp_path, 20, 8)
    entities = read_rrd(viz.view(p_path, save=tmp_path / "p.rrd"))
    k = np.arange(1, 9)
    for chart, values in (("vaf_chart", 100 * p.vaf), ("rmse_chart", p.rmse_rad)):
        base = f"/primitives/by_k/{chart}"
        markers = _static_points(entities[f"{base}/line/markers"], "Points2D:positions")
        ((labels,),) = [static(entities[f"{base}/ticks"], "Points2D:labels")]
        where = _static_points(entities[f"{base}/ticks"], "Points2D:positions")
        assert labels[:8] == [str(v) for v in k]  # one tick per K, then the value ticks
        y_ticks = np.array([float(v) for v in labels[8:-2]])
        ((frame, *grid),) = static(entities[f"{base}/axes"], "LineStrips2D:strips")
        # read the markers as a user would: K by the K tick under each, the value by the
        # grid lines of the value ticks (one per tick, in order)
        kx = np.polyfit(where[:8, 0], k, 1)
        vy = np.polyfit([line[0][1] for line in grid], y_ticks, 1)
        bottom = np.polyval(vy, frame[1][1])  # the frame's lower left corner
        shown = values >= bottom - 1e-9  # a value below the plot has no marker
        np.testing.assert_allclose(np.polyval(kx, markers[:, 0]), k[shown], atol=1e-6)
        read = np.polyval(vy, markers[:, 1])
        np.testing.assert_allclose(read, values[shown], rtol=1e-5, atol=1e-9 * values.max())
        if chart == "vaf_chart":  # zoomed to where VAF changes: from K = 2 on, not from 0
            assert values[1] - 2 <= bottom <= values[1] and bottom > 0
            if values[0] < bottom:  # K = 1 below the plot: its value named in the title
                assert f"{values[0]:.4g} at K = 1" in labels[-1]


def test_joint_legends_are_in_a_corner_above_the_curves_in_chain_order(
    real_db: Path, real_rrd: dict, arm: ArmModel, tmp_path: Path
) -> None:
    from primopt.viz import layout, style

    db = read_database(real_db)
    for k, i in enumerate(db.index.tolist()):
        (names,) = static(real_rrd[f"/movement/{i}/joint_angles"], "SeriesLines:names")
        assert names == [f"{h + 1} {n}" for h, n in enumerate(arm.joint_names)]  # chain order
        (colours,) = static(real_rrd[f"/movement/{i}/joint_angles"], "SeriesLines:colors")
        assert len(set(colours)) == arm.n  # a distinct hue per joint
        _, q = column(real_rrd[f"/movement/{i}/joint_angles"], "Scalars:scalars")
        np.testing.assert_array_equal(np.array(q), db.q[k].T)
    for name in layout.LAYOUTS:
        parts = read_blueprint(viz.view(real_db, layout=name, save=tmp_path / f"{name}.rrd"))
        for view in views(parts, "TimeSeries").values():
            legend = view.get("PlotLegend", {})
            if name == "compare":  # small plots: the joint key beside them, no legends
                assert legend["visible"] == [False], view["display_name"]
                keys = {v["space_origin"][0] for v in views(parts, "2D").values()}
                assert keys == {"/joint_key"}
            elif any(q.endswith("/joint_angles") for q in query(view)):
                assert legend["visible"] == [True] and legend["corner"] == [2]  # RightTop
                # the y axis leaves the top of the plot to the legend: the curves stay below
                i = int(query(view)[0].split("/")[2])
                low, high = view["ScalarAxis"]["range"][0]
                top = float(np.max(db.q[db.index.tolist().index(i)]))
                assert (high - top) / (high - low) >= 0.45
            else:  # speeds and every-movement plots: their titles say what colours mean
                assert legend["visible"] == [False], view["display_name"]
    assert style.HAND_MARKER_RADIUS_M > style.LINK_RADIUS_M  # the hand shows around its link
    # the key outside the plots names the joints in chain order, in their plot colours
    entities = read_rrd(tmp_path / "compare.rrd")
    ((labels,),) = [static(entities["/joint_key"], "Points2D:labels")]
    assert labels == [f"{h + 1} {n}" for h, n in enumerate(arm.joint_names)]
    ((key,),) = [static(entities["/joint_key"], "Points2D:colors")]
    (plot,) = static(real_rrd["/movement/0/joint_angles"], "SeriesLines:colors")
    assert key == plot


def test_one_arm_to_follow_the_others_as_skeletons(real_db: Path, tmp_path: Path) -> None:
    from primopt.viz import style

    out = viz.view(real_db, layout="single", save=tmp_path / "s.rrd")
    _, space = one_3d_view(read_blueprint(out))
    excluded = {q for q in query(space) if q.startswith("- ")}
    assert excluded == {"- /movement/1/arm/links/**", "- /movement/1/arm/joints"}
    entities = read_rrd(out)
    (fill,) = static(entities["/movement/0/arm/links"], "Capsules3D:fill_mode")
    assert fill == [3]  # FillMode.Solid, not a wire frame
    (first,) = static(entities["/movement/0/arm/segments"], "LineStrips3D:colors")
    (other,) = static(entities["/movement/1/arm/segments"], "LineStrips3D:colors")
    assert first[0] & 255 == 255 and other[0] & 255 == style.FADED_ALPHA  # see-through
    assert other[0] >> 8 == int("".join(f"{c:02x}" for c in style.colour(1)), 16)
