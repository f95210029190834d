"""A standing robot's balance in Rerun: the whole robot, its CoM, ZMP and support polygon.

The .rrd files are read back with Rerun's own chunk reader (``test_viz``'s helpers); every
value is checked against an independent reference: pinocchio's ``centerOfMass`` and its
visual ``GeometryModel`` of the full URDF (free-flyer root), the balance check's margins,
closed forms of a shrunk rectangle and triangle.
"""

from __future__ import annotations

import importlib.metadata
import re
import uuid
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from fullbody import reference_com
from test_viz import _quat_matrix, column, read_blueprint, read_rrd, static, views

from primopt import viz
from primopt.arm import ArmSpec
from primopt.balance.check import FullRobot, balance_report, com_margin
from primopt.balance.support import SupportPolygon, support_polygon
from primopt.viz.balance import on_ground, shrunk, standing, whole_body
from primopt.viz.entities import time_columns
from primopt.viz.robot import resolve_uri
from primopt.viz.show import save_recording

rr = pytest.importorskip("rerun")

SHARE = Path(
    importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
)
TALOS = SHARE / "example-robot-data/robots/talos_data/robots/talos_full_v2.urdf"
#: A standing start posture of TALOS's torso and right arm (docs/balance.md's command).
Q0 = np.array([0.315, 0.135, 0.79, -1.302, 0.093, -1.488, -0.001, 0.024, -0.097])
MARGIN_M = 0.02
G1_TIP = "right_wrist_yaw_link"


@pytest.fixture(scope="module")
def talos():
    return whole(TALOS, "gripper_right_base_link")


def whole(urdf: Path, tip: str):
    """The torso+arm chain of ``urdf`` (the pelvis its base, the legs locked)."""
    return ArmSpec.resolve(str(urdf), tip_frame=tip, chain="torso+arm").load()


def movement(arm, samples: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Times (J,) s and postures (J, n) rad: a 1 s min-jerk turn of every joint by 0.4 rad."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    q1 = np.clip(Q0 + 0.4, arm.lower, arm.upper)
    return s[:, 0], Q0 + (q1 - Q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def logged(tmp_path: Path, arm, t: np.ndarray, q: np.ndarray) -> dict[str, list]:
    """The balance of ``q`` logged alone (no meshes) into an .rrd file, read back."""
    from primopt.viz.balance import log_balance

    rec = rr.RecordingStream("primopt", recording_id=str(uuid.uuid4()))
    out = tmp_path / "balance.rrd"
    stand = standing(arm)
    save_recording(
        rec,
        out,
        lambda: log_balance(rec, "/movement/0", stand, t, q, time_columns(t), MARGIN_M, "m 0"),
    )
    return read_rrd(out)


def test_the_com_zmp_and_polygon_logged_are_pinocchios(talos, tmp_path: Path) -> None:
    t, q = movement(talos)
    entities = logged(tmp_path, talos, t, q)
    support = support_polygon(talos)
    times, com = column(entities["/movement/0/balance/com"], "Points3D:positions")
    np.testing.assert_allclose(times, t, atol=1e-9)
    for j in (0, 2, 4):  # pinocchio's centerOfMass of the whole URDF, rebuilt here
        np.testing.assert_allclose(com[j][0], reference_com(TALOS, talos, q[j]), atol=1e-5)
    _, ground = column(entities["/movement/0/balance/com_ground"], "Points3D:positions")
    ground = np.array([g[0] for g in ground])
    np.testing.assert_allclose(ground[:, 2], support.origin[2], atol=1e-5)  # on the soles
    np.testing.assert_allclose(ground[:, :2], np.array([c[0] for c in com])[:, :2], atol=1e-5)
    ((polygon,),) = static(entities["/movement/0/balance/support/polygon"], "LineStrips3D:strips")
    corners = on_ground(support, support.vertices)
    np.testing.assert_allclose(polygon, np.vstack([corners, corners[:1]]), atol=1e-6)
    # TALOS's polygon is a rectangle: shrunk by M, each side moves in by M
    low, high = support.vertices.min(axis=0), support.vertices.max(axis=0)
    ((inner,),) = static(entities["/movement/0/balance/support/shrunk"], "LineStrips3D:strips")
    inner = np.array(inner)[:-1]
    np.testing.assert_allclose(inner[:, :2].min(axis=0), low + MARGIN_M, atol=1e-6)
    np.testing.assert_allclose(inner[:, :2].max(axis=0), high - MARGIN_M, atol=1e-6)
    assert len(inner) == 4
    # the margins over time: their minima are the balance check's
    robot = FullRobot(talos)
    _, com_mm = column(entities["/movement/0/balance/com_margin_mm"], "Scalars:scalars")
    assert min(v[0] for v in com_mm) == pytest.approx(1e3 * com_margin(robot, support, q), abs=1e-6)
    _, zmp_mm = column(entities["/movement/0/balance/zmp_margin_mm"], "Scalars:scalars")
    report = balance_report(robot, support, t, q, MARGIN_M)
    assert min(v[0] for v in zmp_mm) == pytest.approx(1e3 * report.zmp_margin_m, abs=1e-6)
    _, zmp = column(entities["/movement/0/balance/zmp"], "Points3D:positions")
    flat = support.ground(np.array([z[0] for z in zmp]))
    np.testing.assert_allclose(flat[:, 2], 0.0, atol=1e-5)  # on the ground
    np.testing.assert_allclose(1e3 * support.margin(flat[:, :2]), [v[0] for v in zmp_mm], atol=1e-3)
    _, asked = column(entities["/movement/0/balance/asked_margin_mm"], "Scalars:scalars")
    np.testing.assert_allclose([v[0] for v in asked], 1e3 * MARGIN_M)


def polygon(vertices: list[list[float]]) -> SupportPolygon:
    """A support polygon of counter-clockwise ``vertices`` (V, 2) m on the plane z = 0."""
    v = np.array(vertices, dtype=float)
    edges = np.roll(v, -1, axis=0) - v
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    offsets = np.einsum("ij,ij->i", normals, v)
    return SupportPolygon(np.zeros(3), np.eye(3), v, normals, offsets, ("foot",))


def test_a_shrunk_triangle_is_scaled_about_its_incentre() -> None:
    a, b, c = np.array([0.0, 0.0]), np.array([0.4, 0.0]), np.array([0.0, 0.3])
    triangle = polygon([a, b, c])
    sides = np.array([np.linalg.norm(b - c), np.linalg.norm(c - a), np.linalg.norm(a - b)])
    incentre = (sides[0] * a + sides[1] * b + sides[2] * c) / sides.sum()
    radius = 2 * 0.5 * 0.4 * 0.3 / sides.sum()  # area / semi-perimeter
    inner = shrunk(triangle, 0.05)
    expected = incentre + (1 - 0.05 / radius) * (np.array([a, b, c]) - incentre)
    assert len(inner) == 3
    for corner in expected:  # the same corners, in some rotation of the order
        assert np.min(np.linalg.norm(inner - corner, axis=1)) < 1e-9
    np.testing.assert_allclose(triangle.margin(inner), 0.05, atol=1e-12)
    assert len(shrunk(triangle, radius + 1e-6)) == 0  # nothing left past the inscribed circle


def test_package_uris_with_an_empty_authority_name_the_package(tmp_path: Path) -> None:
    """``package:///NAME/...`` (TALOS's) is ``package://NAME/...``, with the same confinement."""
    urdf = tmp_path / "share/robot-data/robots/r.urdf"
    mesh = tmp_path / "share/robot-data/meshes/link.stl"
    for path in (urdf, mesh):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("x")
    assert resolve_uri("package:///robot-data/meshes/link.stl", urdf) == mesh.resolve()
    assert resolve_uri("package://robot-data/meshes/link.stl", urdf) == mesh.resolve()
    assert resolve_uri("package:///elsewhere/meshes/link.stl", urdf) is None
    (tmp_path / "secret.stl").write_text("x")
    with pytest.raises(Exception, match="leaves"):
        resolve_uri("package:///robot-data/../../secret.stl", urdf)


def test_only_a_whole_body_chain_stands(talos) -> None:
    """TALOS's torso+arm and G1's stand; TALOS's arm alone, HRP-2's and the UR5 do not."""
    from primopt.arm import ArmModel

    robots = SHARE / "example-robot-data/robots"
    assert whole_body(talos)
    assert whole_body(whole(robots / "g1_description/urdf/g1_29dof_rev_1_0.urdf", G1_TIP))
    assert not whole_body(ArmSpec.resolve(str(TALOS), tip_frame="gripper_right_base_link").load())
    assert not whole_body(ArmModel.bundled("hrp2"))
    assert not whole_body(ArmModel(robots / "ur_description/urdf/ur5_robot.urdf", "tool0"))


@pytest.mark.slow
def test_the_whole_robot_is_drawn_standing_with_its_balance(talos, tmp_path: Path) -> None:
    """A balanced reach answer of TALOS: every link's mesh posed as pinocchio's full model."""
    t, q = movement(talos, samples=4)
    hand = talos.hand(q)
    answer = {
        "q": q.tolist(),
        "hand": hand.tolist(),
        "reference": hand.tolist(),
        "duration": 1.0,
        "balance_margin_m": MARGIN_M,
        "com_margin_m": com_margin(FullRobot(talos), support_polygon(talos), q),
        "status": "ok",
    }
    out = viz.view(answer, model=talos, save=tmp_path / "talos.rrd")
    entities = read_rrd(out)
    # the full URDF's visuals, placed by pinocchio (locked legs, head, left arm included)
    full = pin.buildModelFromUrdf(str(TALOS), pin.JointModelFreeFlyer())
    geometry = pin.buildGeomFromUrdf(
        full, str(TALOS), pin.GeometryType.VISUAL, package_dirs=[str(SHARE)]
    )
    robot = FullRobot(talos)
    qf = robot.configuration(q[-1])
    data, gdata = full.createData(), pin.GeometryData(geometry)
    pin.framesForwardKinematics(full, data, qf)
    pin.updateGeometryPlacements(full, data, geometry, gdata)
    base = data.oMf[full.getFrameId(talos.base_frame)]
    poses: dict[str, list] = {}  # mesh entity -> its instances' (translation, rotation)
    for entity, batches in entities.items():
        if entity.startswith("/movement/0/arm/links/"):
            _, translations = column(batches, "InstancePoses3D:translations")
            _, quaternions = column(batches, "InstancePoses3D:quaternions")
            poses[entity] = [
                (np.array(t), _quat_matrix(*x))
                for t, x in zip(translations[-1], quaternions[-1], strict=True)
            ]
    checked, links = 0, set()
    for g, obj in enumerate(geometry.geometryObjects):
        if Path(obj.meshPath).suffix.lower() != ".stl":  # cylinders, a box: primopt draws meshes
            continue
        stem = Path(obj.meshPath).stem
        # one entity per mesh file: its stem, numbered when two files share it (base_link_1)
        drawn = [
            pose
            for e, instances in poses.items()
            if re.fullmatch(rf"{stem}(_\d+)?", e.rsplit("/")[-1])
            for pose in instances
        ]
        where = base.actInv(gdata.oMg[g])  # in the arm's base frame (the pelvis)
        gaps = [
            np.linalg.norm(t - where.translation) + np.linalg.norm(r - where.rotation)
            for t, r in drawn
        ]
        assert gaps and min(gaps) < 1e-5, (obj.name, stem, gaps)
        links.add(full.frames[obj.parentFrame].name)
        checked += 1
    assert checked == 48 and {"leg_left_6_link", "head_2_link", "arm_left_4_link"} <= links
    assert {"/movement/0/balance/com", "/movement/0/balance/support/shrunk"} <= set(entities)
    ((text,),) = static(entities["/movement/0/info"], "TextDocument:text")
    assert "drawn com_margin_m" in text and "is not the recorded" not in text
    parts = read_blueprint(out)
    names = {v["display_name"][0] for v in views(parts).values()}
    assert "support polygon from above" in names
    assert "CoM, ZMP margins (mm)" in names


@pytest.mark.e2e
@pytest.mark.slow
def test_cli_view_draws_a_chain_given_on_the_command_line(talos, tmp_path: Path) -> None:
    """``view RESULT.json --model URDF --tip-frame F --chain torso+arm``: the robot standing."""
    import json

    from clirun import primopt

    t, q = movement(talos, samples=3)
    hand = talos.hand(q)
    answer = {"q": q.tolist(), "hand": hand.tolist(), "reference": hand.tolist(), "duration": 1.0}
    path, out = tmp_path / "talos.json", tmp_path / "talos.rrd"
    path.write_text(json.dumps(answer))
    arm_options = ("--model", TALOS, "--tip-frame", "gripper_right_base_link")
    run = primopt("view", path, *arm_options, "--chain", "torso+arm", "--save", out)
    assert run.returncode == 0, run.stderr
    entities = read_rrd(out)
    assert "/movement/0/balance/support/polygon" in entities
    assert "/movement/0/balance/support/shrunk" not in entities  # no margin asked
    # the arm alone has TALOS's 7 arm joints, the file 9: refused in one line, nothing written
    out.unlink()
    run = primopt("view", path, *arm_options, "--save", out)
    assert run.returncode == 2 and not out.exists() and len(run.stderr.splitlines()) == 1
    run = primopt("view", path, "--chain", "torso+arm", "--save", out)
    assert run.returncode == 2 and "--chain" in run.stderr and not out.exists()


@pytest.mark.slow
def test_a_balanced_database_is_drawn_standing_in_every_layout(talos, tmp_path: Path) -> None:
    """A database of the torso+arm chain (``params.balance_margin_m``): balance in overview too."""
    from primopt.database import DatabaseWriter, Plan
    from primopt.movement import Movement, Task

    t, q = movement(talos, samples=3)
    plan = Plan(
        sequence="pairs",
        start_index=np.full(1, -1),
        target_index=np.zeros(1, int),
        depends_on=np.full(1, -1),
        duration=np.ones(1),
        grid_points=talos.hand(q)[-1:],
        rest_posture=Q0,
    )
    attrs = {"source": "synthesized", "model_name": "talos", "model_sha256": talos.spec.sha256}
    params = {"arm": talos.record(), "balance_margin_m": 0.03}
    path = tmp_path / "talos.h5"
    with DatabaseWriter.create(
        path, plan=plan, attrs=attrs, params=params, samples=len(t), n_joints=talos.n
    ) as w:
        w.write(
            0,
            Movement(
                task=Task(Q0, talos.hand(q)[-1], 1.0, -1, 0),
                t=t,
                q=q,
                qd=np.gradient(q, t, axis=0),
                u=np.zeros((len(t), 2 * talos.n)),
                force=np.zeros((len(t), 2 * talos.n)),
                hand=talos.hand(q),
                status="Solve_Succeeded",
                iterations=1,
                cost=1.0,
                solve_s=0.1,
                final_error_m=0.0,
            ),
        )
    out = viz.view(path, layout="overview", save=tmp_path / "talos.rrd")
    entities = read_rrd(out)
    _, com = column(entities["/movement/0/balance/com"], "Points3D:positions")
    np.testing.assert_allclose(com[1][0], reference_com(TALOS, talos, q[1]), atol=1e-5)
    ((inner,),) = static(entities["/movement/0/balance/support/shrunk"], "LineStrips3D:strips")
    support = support_polygon(talos)
    flat = support.ground(np.array(inner))[:, :2]
    np.testing.assert_allclose(support.margin(flat), 0.03, atol=1e-6)  # the recorded margin
    names = {v["display_name"][0] for v in views(read_blueprint(out)).values()}
    assert "CoM and ZMP margins (mm), every movement" in names


def test_a_recorded_margin_that_is_not_the_drawn_one_is_noted(talos, tmp_path: Path) -> None:
    """A reach answer whose ``com_margin_m`` is not its postures' is drawn with a note."""
    from primopt.viz.record import log_movement, reach_movements

    t, q = movement(talos, samples=3)
    true = com_margin(FullRobot(talos), support_polygon(talos), q)
    hand = talos.hand(q)
    answer = {"q": q.tolist(), "hand": hand.tolist(), "reference": hand.tolist()}
    for recorded, noted in ((true, False), (true + 0.01, True)):
        (m,) = reach_movements(answer | {"com_margin_m": recorded}, talos)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            save_recording(  # faded: capsules, no meshes (fast)
                rec := rr.RecordingStream("primopt", recording_id=str(uuid.uuid4())),
                tmp_path / "m.rrd",
                lambda m=m, rec=rec: log_movement(rec, m, urdf=False, faded=True),
            )
        said = [str(w.message) for w in caught if "is not the recorded" in str(w.message)]
        assert bool(said) == noted, said
    ((text,),) = static(read_rrd(tmp_path / "m.rrd")["/movement/0/info"], "TextDocument:text")
    assert f"drawn com_margin_m**: {true:.6g}" in text and "is not the recorded" in text


def test_the_other_movements_show_only_their_balance_paths() -> None:
    """The 3D view follows one standing robot: the others' CoM and ZMP paths, no markers."""
    from primopt.viz.layout import Shown, hidden

    eye = ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    shown = Shown(kind="database", movements=(4, 7, 9), balance=((4, eye), (7, eye)))
    left_out = {x for x in hidden(shown) if "/balance/" in x}
    assert left_out == {
        f"- /movement/7/balance/{part}" for part in ("com", "com_drop", "zmp", "support/**")
    }
