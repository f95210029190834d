"""Rerun views of reach results and of any robot (issue 27): K, path error, coefficients,
the ``--against`` distance, the user's names, ``.dae`` meshes. Read back with rerun.chunk."""

from __future__ import annotations

import io
import json
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from clirun import primopt
from test_viz import (
    _quat_matrix,
    assert_the_eye_sees_every_arm_point,
    column,
    query,
    read_blueprint,
    read_rrd,
    real_db,
    recording_name,
    static,
    views,
)

from primopt import viz
from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import InputError
from primopt.metrics import min_jerk

assert real_db  # the fixture of test_viz, shared: two real HRP-2 movements
rr = pytest.importorskip("rerun")

SHARE = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"
PANDA = SHARE / "example-robot-data/robots/panda_description/urdf/panda.urdf"


def _result(arm: ArmModel, q: np.ndarray, target: np.ndarray, alpha: list[float]) -> dict:
    """A reach answer shaped like ReachResult.to_dict(): q (J, n), its hand, a min-jerk line."""
    hand = arm.hand(q)
    reference = min_jerk(hand[0], target, np.linspace(0.0, 1.0, len(q)))
    return {
        "q0": q[0].tolist(),
        "target": list(map(float, target)),
        "status": "ok",
        "k": len(alpha),
        "alpha": alpha,
        "q": q.tolist(),
        "hand": hand.tolist(),
        "reference": reference.tolist(),
        "duration": 1.2,
    }


@pytest.fixture(scope="module")
def db_and_result(
    real_db: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, Path, dict, float]:
    """Two solved HRP-2 movements, and a reach answer 20 mm from the task of movement 1."""
    folder = tmp_path_factory.mktemp("reach_views")
    db_path = real_db
    db = read_database(db_path)
    arm = ArmModel.bundled("hrp2")
    q = db.q[1].T + np.linspace(0.0, 0.05, db.q.shape[2])[:, None]
    target = db.target[1] + np.array([0.0, 0.012, 0.016])  # 20 mm away
    result = _result(arm, q, target, [0.7, -0.3, 0.2, 0.05, -0.01])
    path = folder / "near.json"
    path.write_text(json.dumps([result]))
    return db_path, path, result, float(np.linalg.norm(target - db.target[1]))


def test_reach_views_show_k_path_error_and_coefficients(
    db_and_result: tuple, tmp_path: Path
) -> None:
    _, path, result, _ = db_and_result
    out = viz.view(path, save=tmp_path / "r.rrd")
    entities = read_rrd(out)
    times, error = column(entities["/movement/0/hand/path_error_mm"], "Scalars:scalars")
    expected = 1e3 * np.linalg.norm(np.subtract(result["hand"], result["reference"]), axis=1)
    np.testing.assert_allclose([v[0] for v in error], expected, rtol=1e-6)
    np.testing.assert_allclose(times, np.linspace(0.0, 1.2, len(expected)), atol=1e-9)
    (values,) = static(entities["/movement/0/coefficients"], "BarChart:values")
    (abscissa,) = static(entities["/movement/0/coefficients"], "BarChart:abscissa")
    np.testing.assert_allclose(values[0]["buffer"], result["alpha"])  # type: ignore[index]
    # bar k centred on k: Rerun draws a bar from its abscissa to the next
    np.testing.assert_allclose(abscissa[0]["buffer"], np.arange(1, 6) - 0.5)  # type: ignore[index]
    parts = read_blueprint(out)
    (bars,) = views(parts, "BarChart").values()
    assert bars["space_origin"] == ["/movement/0/coefficients"]
    plots = views(parts, "TimeSeries")
    (err,) = [v for v in plots.values() if "+ /movement/0/hand/path_error_mm" in query(v)]
    assert err["display_name"][0].startswith("path error (mm)")
    # the user's task in the titles: K and the target, not a file name
    x, y, z = result["target"]
    title = f"result 0 (K = 5): to {x:.3f}, {y:.3f}, {z:.3f} m"
    tabs = [e for p, e in parts.items() if e.get("display_name") == [title]]
    assert len(tabs) == 1 and tabs[0]["container_kind"] == [3]  # the result's tab (vertical)
    names = {v["display_name"][0] for v in plots.values()}
    assert "result 0 (K = 5): joint angles (rad)" in names
    ((text,),) = static(entities["/movement/0/info"], "TextDocument:text")
    assert text.startswith(f"# {title}")


def test_against_is_labelled_with_the_task_distance(db_and_result: tuple, tmp_path: Path) -> None:
    db_path, path, _, distance = db_and_result
    out = viz.view(path, against=db_path, save=tmp_path / "c.rrd")
    entities = read_rrd(out)
    (label,) = static(entities["/against/0/task_distance"], "Points3D:labels")
    assert label == [f"optimal task {1e3 * distance:.1f} mm away"]
    ((where,),) = static(entities["/against/0/task_distance"], "Points3D:positions")
    np.testing.assert_allclose(where, read_database(db_path).target[1], atol=1e-6)
    parts = read_blueprint(out)
    ((_, space),) = views(parts, "3D").items()
    assert space["display_name"][0].endswith(f"{1e3 * distance:.1f} mm away")
    joints = [
        v for v in views(parts, "TimeSeries").values() if "joint angles" in v["display_name"][0]
    ]
    assert joints[0]["display_name"][0].endswith(f"(task {1e3 * distance:.1f} mm away)")
    # beyond max_distance: refused, nothing written
    with pytest.raises(InputError, match=f"{1e3 * distance:.1f} mm away"):
        viz.view(path, against=db_path, max_distance=0.01, save=tmp_path / "no.rrd")
    assert not list(tmp_path.glob("no.rrd*"))


def test_against_camera_sees_both_arms_at_every_sample(tmp_path: Path) -> None:
    # `view RESULT.json --against OTHER` (the layout of `--against DB.h5`): the result's arm
    # and the compared arm, at every sample, inside the compare layout's wide 3D view given
    # Rerun's 55 deg field of view (the camera before issue 27's fix: a hand at 1.02, cut off)
    arm = ArmModel.bundled("hrp2")
    # a reach of the small grid's shape, from the rest posture forward and up (1 s): the arm
    # hangs low at the start, the hand ends high and in front
    start = np.array([-0.2, -0.1, 0.0, -0.9, 0.0, 0.0])
    end = np.array([-0.13, -0.21, 0.25, -1.59, 0.03, -0.31])
    s = min_jerk(np.zeros(3), np.ones(3), np.linspace(0.0, 1.0, 30))[:, :1]
    q = start + s * (end - start)
    path, other = tmp_path / "reach.json", tmp_path / "other.json"
    path.write_text(json.dumps([_result(arm, q, arm.hand(q)[-1], [1.1, -2.9, 0.1])]))
    q = start + s * (end + [0.05, -0.1, 0.13, 0.01, 0.0, -0.19] - start)  # a task 42 mm away
    other.write_text(json.dumps([_result(arm, q, arm.hand(q)[-1], [1.0, -2.7, 0.2])]))
    out = viz.view(path, against=other, save=tmp_path / "c.rrd")
    entities = read_rrd(out)
    assert {"/movement/0/arm/segments", "/against/0/arm/segments"} <= set(entities)
    assert_the_eye_sees_every_arm_point(out)


@pytest.mark.e2e
def test_cli_max_distance_refuses_in_one_line(db_and_result: tuple, tmp_path: Path) -> None:
    db_path, path, _, distance = db_and_result
    out = tmp_path / "c.rrd"
    run = primopt("view", str(path), "--against", str(db_path), "--max-distance", "10",
                  "--save", str(out))  # fmt: skip
    assert run.returncode == 2 and not out.exists()
    (line,) = run.stderr.strip().splitlines()
    assert f"{1e3 * distance:.1f} mm away" in line and "--max-distance 10 mm" in line
    run = primopt("view", str(path), "--against", str(db_path), "--max-distance", "25",
                  "--save", str(out))  # fmt: skip
    assert run.returncode == 0, run.stderr
    run = primopt("view", "--help")
    assert f"[{1e3 * viz.MAX_DISTANCE_M:g}:" in " ".join(run.stdout.split())


@pytest.mark.e2e
def test_reach_rerun_is_titled_with_the_users_names(small_grid, tmp_path: Path) -> None:
    db_path = small_grid(30)  # the session's real small database, only read
    p_path = tmp_path / "p.h5"
    assert primopt("extract", str(db_path), str(p_path), "--k-max", "6").returncode == 0
    db = read_database(db_path)
    target = db.target[2] + 0.01
    out = tmp_path / "my_reach.rrd"
    run = primopt("reach", "--primitives", str(p_path),
                  "--q0", ",".join(f"{v:.6f}" for v in db.q0[2]),
                  "--target", ",".join(f"{v:.6f}" for v in target),
                  "--k", "6", "--rerun", str(out))  # fmt: skip
    assert run.returncode == 0, run.stderr
    entities = read_rrd(out)
    where = ", ".join(f"{v:.3f}" for v in target)
    assert recording_name(entities) == [f"my_reach.rrd: reach to {where} m"]
    ((text,),) = static(entities["/info"], "TextDocument:text")
    assert text.startswith(f"# my_reach.rrd: reach to {where} m (reach)")
    ((info,),) = static(entities["/movement/0/info"], "TextDocument:text")
    assert info.startswith(f"# result 0 (K = 6): to {where} m")


# ------------------------------------------------------------------------------- meshes
def test_dae_meshes_are_converted_once_per_file(tmp_path: Path) -> None:
    """The Panda's COLLADA visuals, converted to GLB, posed like pinocchio's GeometryModel."""
    import pinocchio as pin

    if not PANDA.is_file():
        pytest.skip("example-robot-data is not installed")
    trimesh = pytest.importorskip("trimesh")
    pytest.importorskip("collada")
    panda = ArmModel(PANDA, "panda_hand")
    tau = np.linspace(0.0, 1.0, 8)
    q = np.array([0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]) + np.outer(
        tau, [0.6, 0.5, 0.2, 0.6, 0.3, -0.3, 0.2]
    )
    results = [_result(panda, q + d, panda.hand(q + d)[-1], [0.1, 0.2]) for d in (0.0, 0.15)]
    path = tmp_path / "panda.json"
    path.write_text(json.dumps(results))
    out = viz.view(path, model=str(PANDA), tip_frame="panda_hand", save=tmp_path / "panda.rrd")
    entities = read_rrd(out)
    assets = {e: b for e, b in entities.items() if any("Asset3D:blob" in x.schema.names for x in b)}
    # the arm to follow only (the other is a faded skeleton), each mesh file once
    assert all(e.startswith("/movement/0/arm/links/") for e in assets)
    stems = sorted(e.rsplit("/", 1)[1] for e in assets)
    assert stems == ["finger", "hand", *(f"link{k}" for k in range(8))]
    geometry = pin.buildGeomFromUrdf(
        panda.model, str(PANDA), pin.GeometryType.VISUAL, package_dirs=[str(SHARE)]
    )
    data, gdata = panda.model.createData(), pin.GeometryData(geometry)
    pin.forwardKinematics(panda.model, data, q[-1])
    pin.updateGeometryPlacements(panda.model, data, geometry, gdata)
    users: dict[str, list[int]] = {}
    for g, obj in enumerate(geometry.geometryObjects):
        users.setdefault(Path(obj.meshPath).stem, []).append(g)
    assert len(users["finger"]) == 2  # one file, two fingers
    for entity, batches in assets.items():
        (media,) = static(batches, "Asset3D:media_type")
        assert media == ["model/gltf-binary"]
        (blob,) = static(batches, "Asset3D:blob")
        mesh = trimesh.load(io.BytesIO(bytes(blob[0])), file_type="glb", force="scene")
        stem = entity.rsplit("/", 1)[1]
        g0 = geometry.geometryObjects[users[stem][0]].geometry
        g0.computeLocalAABB()  # pinocchio's (assimp's) reading of the .dae
        np.testing.assert_allclose(mesh.bounds[0], g0.aabb_local.min_, atol=1e-5)
        np.testing.assert_allclose(mesh.bounds[1], g0.aabb_local.max_, atol=1e-5)
        _, translations = column(batches, "InstancePoses3D:translations")
        _, quaternions = column(batches, "InstancePoses3D:quaternions")
        assert len(translations) == len(q)
        assert len(translations[-1]) == len(users[stem])
        for k, g in enumerate(users[stem]):
            np.testing.assert_allclose(translations[-1][k], gdata.oMg[g].translation, atol=1e-5)
            rotation = _quat_matrix(*quaternions[-1][k])
            np.testing.assert_allclose(rotation, gdata.oMg[g].rotation, atol=1e-5)
    assert "/movement/1/arm/links" in entities  # the faded arm: capsules, hidden by the layout


def test_dae_without_the_extra_says_so_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not PANDA.is_file():
        pytest.skip("example-robot-data is not installed")
    import importlib.util

    from primopt.viz import meshes, robot

    real = importlib.util.find_spec
    monkeypatch.setattr(
        meshes.importlib.util, "find_spec", lambda m, *a: None if m == "trimesh" else real(m, *a)
    )
    panda = ArmModel(PANDA, "panda_hand")
    notes: list[str] = []
    visuals = robot.link_visuals(panda, notes)
    assert {v.mesh.suffix for v in visuals} == {".stl"}  # the collision meshes instead
    assert notes == [meshes.MISSING_NOTE.format(formats=".dae")]
    assert 'pip install "primopt[meshes]"' in notes[0] and "\n" not in notes[0]


# ------------------------------------------------------------------------------- the human body
@pytest.mark.dataset
@pytest.mark.e2e
def test_human_database_has_a_body_and_the_arms_at_their_shoulders(tmp_path: Path) -> None:
    """ADL001's forward reaches of both arms: the trunk, and each arm at its own shoulder."""
    from conftest import UE_ADL

    from primopt.human.model import human_arm
    from primopt.human.readers import read_marker_csv
    from primopt.human.trials import marker_mean
    from primopt.viz import robot

    if not (UE_ADL / "subjects.csv").is_file():
        pytest.skip(f"UE-ADL dataset not found at {UE_ADL}")
    db_path = tmp_path / "human.h5"
    args = ["--subjects", "ADL001", "--tasks", "forward", "--arm", "both", "--quiet"]
    assert primopt("import-mocap", UE_ADL, db_path, *args).returncode == 0
    db = read_database(db_path)
    sides = [str(s) for s in db.labels["arm"]]
    assert {"left", "right"} <= set(sides)
    out = viz.view(db_path, save=tmp_path / "human.rrd")
    entities = read_rrd(out)
    assert "/scene/body/trunk" in entities and "/scene/body/shoulders" in entities
    ((shoulders,),) = [static(entities["/scene/body/shoulders"], "LineStrips3D:strips")]
    width = float(np.linalg.norm(np.subtract(shoulders[0][1], shoulders[0][0])))
    # the model's estimate of the shoulder-marker distance against ADL001's own markers
    trial = read_marker_csv(next((UE_ADL / "ADL001").glob("ADL001*1.csv")))
    left, right = (
        marker_mean(trial, [f"{s}SHO{i}" for i in range(1, 5)]).mean(axis=0) for s in "LR"
    )
    assert width == pytest.approx(float(np.linalg.norm((left - right)[:2])), rel=0.1)
    for k, i in enumerate(db.index.tolist()):
        placed = f"/movement/{i}"
        if sides[k] == "right":  # at the origin, the right shoulder
            assert placed not in entities
            continue
        name = str(db.labels["model_name"][k])
        arm = human_arm(db_path.parent / db.attrs["models_dir"] / f"{name}.urdf", name)
        (translation,) = static(entities[placed], "Transform3D:translation")
        width_k = robot.human_body(arm).shoulder_width
        np.testing.assert_allclose(np.ravel(translation), [0.0, width_k, 0.0])
        (matrix,) = static(entities[placed], "Transform3D:mat3x3")
        np.testing.assert_allclose(np.reshape(matrix, (3, 3)), np.diag([1.0, -1.0, 1.0]))
        # a left arm reaching forward, mirrored back: its hand ends on the left (+y) side
        # of its shoulder, in front of it
        end = robot.place(db.hand[k].T[-1:], robot.side_placement("left", robot.human_body(arm)))
        assert end[0, 0] > 0.1 and end[0, 1] > width / 2


def test_overview_of_reach_results_has_their_path_errors(
    db_and_result: tuple, tmp_path: Path
) -> None:
    _, path, result, _ = db_and_result
    many = tmp_path / "many.json"
    many.write_text(json.dumps([result] * 5))
    parts = read_blueprint(viz.view(many, layout="overview", save=tmp_path / "o.rrd"))
    (errors,) = [
        v for v in views(parts, "TimeSeries").values() if "path error" in v["display_name"][0]
    ]
    assert query(errors) == [f"+ /movement/{i}/hand/path_error_mm" for i in range(5)]
