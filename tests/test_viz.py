"""The Rerun inspection module: .rrd files read back with Rerun's own reader (rerun.chunk)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from toydb import write_db

from primopt import viz
from primopt.arm import ArmModel
from primopt.database import DatabaseWriter, Plan, read_database
from primopt.errors import DatabaseError, InputError, PrimoptError
from primopt.metrics import min_jerk
from primopt.movement import Movement, Task
from primopt.primitives import extract, load_primitives, save_primitives
from primopt.tasks import REST_POSTURE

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
    from primopt.synthesis import OCPSettings, SynthesisConfig, solve_task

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


def _recorded_db(path: Path, models_dir: str = "nowhere_models") -> Path:
    """A recorded-style database whose per-movement model folder does not exist."""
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
        labels = {"model_name": "human_X_right", "model_sha256": "0" * 64, "participant": "X"}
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
def read_rrd(path: Path) -> dict[str, list]:
    """Record batches of every chunk of the .rrd file's recording, by entity path."""
    reader = rr.chunk.RrdReader(path)
    (store,) = reader.recordings()
    assert store.application_id == "primopt"
    out: dict[str, list] = {}
    for chunk in reader.stream(store=store):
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
    assert "skeleton is not drawn" in text


def test_recorded_database_with_its_models(tmp_path: Path) -> None:
    db_path = _recorded_db(tmp_path / "human.h5", models_dir="human_models")
    (tmp_path / "human_models").mkdir()
    # stand-in for the participant's URDF: the HRP-2 arm with a 'fingertip' frame
    text = (Path(ArmModel.bundled().urdf_path)).read_text().replace('"palm"', '"fingertip"')
    (tmp_path / "human_models" / "human_X_right.urdf").write_text(text)
    with pytest.warns(RuntimeWarning, match="differs from the model"):
        out = viz.view(db_path, save=tmp_path / "human.rrd")
    entities = read_rrd(out)
    assert "/movement/0/arm/segments" in entities
    assert "/movement/0/joints/R_ELBOW_P" in entities


# ------------------------------------------------------------------------------- primitives
def test_primitives_curves(tmp_path: Path) -> None:
    write_db(tmp_path / "toy.h5", 8, 3)
    p_path = tmp_path / "p.h5"
    save_primitives(extract([tmp_path / "toy.h5"], k_max=3), p_path)
    p = load_primitives(p_path)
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

    def broken(path: Path, rec: object, **kwargs: object) -> None:
        rec.log("/movement/0/target", rr.Points3D([[0.0, 0.0, 0.0]]), static=True)
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(viz.record, "log_database", broken)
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
