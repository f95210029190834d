"""ArmModel: loading, reduced models, bad input, postures, hand positions and derivatives.

The references are independent of ArmModel: the URDF parsed with ElementTree, closed-form hand
positions of the HRP-2 arm, and pinocchio models built here from the URDF.
"""

import hashlib
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from conftest import HRP2_URDF, SKEW_URDF

from primopt.arm import DAMPING_TIME, ArmModel, ArmSpec, frame_id
from primopt.errors import InputError, ModelError
from primopt.tasks.grids import REST_POSTURE

HRP2_JOINTS = [
    "R_SHOULDER_P",
    "R_SHOULDER_R",
    "R_SHOULDER_Y",
    "R_ELBOW_P",
    "R_WRIST_Y",
    "R_WRIST_P",
]


@pytest.fixture(scope="module")
def hrp2() -> ArmModel:
    return ArmModel.bundled("hrp2")


def urdf_joints(text: str) -> list[tuple[str, float, float]]:
    """(name, lower, upper) of the revolute joints of a URDF, in file order."""
    root = ET.fromstring(text)
    return [
        (j.get("name"), float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
        for j in root.iter("joint")
        if j.get("type") == "revolute"
    ]


def pin_hand(model: pin.Model, frame: str, q: np.ndarray) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)].translation.copy()


# ------------------------------------------------------------------------------ loading


def test_bundled_model_matches_its_urdf(hrp2):
    joints = urdf_joints(HRP2_URDF.read_text())
    assert hrp2.joint_names == [name for name, _, _ in joints] == HRP2_JOINTS
    np.testing.assert_array_equal(hrp2.lower, [lo for _, lo, _ in joints])
    np.testing.assert_array_equal(hrp2.upper, [hi for _, _, hi in joints])
    assert hrp2.n == 6 and hrp2.tip_frame == "palm" and hrp2.name == "hrp2"
    assert hrp2.urdf_sha256 == hashlib.sha256(HRP2_URDF.read_bytes()).hexdigest()
    assert not hrp2.gravity
    np.testing.assert_array_equal(hrp2.model.gravity.linear, 0.0)
    assert ArmModel.from_spec("hrp2").joint_names == HRP2_JOINTS


def test_urdf_model_with_explicit_tip(skew_urdf):
    arm = ArmModel.from_spec(str(skew_urdf), tip_frame="tool", gravity=True)
    assert arm.joint_names == ["j1", "j2", "j3"]
    assert arm.name == "skew3" and arm.gravity
    np.testing.assert_array_equal(arm.lower, [lo for _, lo, _ in urdf_joints(SKEW_URDF)])


@pytest.mark.parametrize(
    ("q", "expected"),
    [
        # closed form: segments of 0.25 + 0.25 + 0.10 m, hanging along -z at q = 0
        (np.zeros(6), [0.0, 0.0, -0.6]),
        (np.array([-np.pi / 2, 0, 0, 0, 0, 0]), [0.6, 0.0, 0.0]),  # arm forward
        (np.array([0, -np.pi / 2, 0, 0, 0, 0]), [0.0, -0.6, 0.0]),  # abducted to the right
        (np.array([0, 0, 0, -np.pi / 2, 0, 0]), [0.35, 0.0, -0.25]),  # elbow at 90 deg
        (np.array([0, 0, np.pi / 2, -np.pi / 2, 0, 0]), [0.0, 0.35, -0.25]),  # + yaw
        (np.array([0, 0, 0, -np.pi / 2, 0, -np.pi / 2]), [0.25, 0.0, -0.15]),  # wrist up
    ],
)
def test_hand_positions_in_closed_form(hrp2, q, expected):
    np.testing.assert_allclose(hrp2.hand(q), expected, atol=1e-12)
    np.testing.assert_allclose(np.array(hrp2.fk(q)).ravel(), expected, atol=1e-12)


def test_hand_of_a_trajectory_is_row_by_row(hrp2):
    rng = np.random.default_rng(3)
    qs = rng.uniform(hrp2.lower, hrp2.upper, size=(25, 6))
    hands = hrp2.hand(qs)
    assert hands.shape == (25, 3)
    for q, h in zip(qs, hands, strict=True):
        np.testing.assert_allclose(h, np.array(hrp2.fk(q)).ravel(), atol=1e-12)


# ------------------------------------------------------------------------------ derivatives


@pytest.mark.parametrize("which", ["hrp2", "skew"])
def test_jacobian_matches_central_differences_of_pinocchio_fk(which, skew_urdf):
    path, tip = (HRP2_URDF, "palm") if which == "hrp2" else (skew_urdf, "tool")
    arm = ArmModel(path, tip)
    ref = pin.buildModelFromUrdf(str(path))
    rng = np.random.default_rng(4)
    step = 1e-6  # truncation ~ step^2 * |fk'''| ~ 1e-13, round-off ~ 1e-16 / step = 1e-10
    for _ in range(20):
        q = rng.uniform(arm.lower + step, arm.upper - step)
        fd = np.column_stack(
            [
                (pin_hand(ref, tip, q + step * e) - pin_hand(ref, tip, q - step * e)) / (2 * step)
                for e in np.eye(arm.n)
            ]
        )
        np.testing.assert_allclose(np.array(arm.jacobian(q)), fd, rtol=0, atol=1e-8)


# ------------------------------------------------------------------------------ reduced models


@pytest.mark.parametrize(
    ("which", "kept"),
    [("hrp2", ["R_SHOULDER_P", "R_SHOULDER_R", "R_ELBOW_P"]), ("skew", ["j1", "j3"])],
)
def test_reduced_model_equals_full_model_with_locked_joints_at_zero(which, kept, skew_urdf):
    path, tip = (HRP2_URDF, "palm") if which == "hrp2" else (skew_urdf, "tool")
    arm = ArmModel(path, tip, joints=kept)
    full = pin.buildModelFromUrdf(str(path))
    full.gravity = pin.Motion.Zero()
    data = full.createData()
    names = list(full.names)[1:]
    idx = [names.index(j) for j in kept]
    assert arm.n == len(kept) and arm.joint_names == kept
    np.testing.assert_array_equal(arm.lower, full.lowerPositionLimit[idx])
    np.testing.assert_array_equal(arm.upper, full.upperPositionLimit[idx])

    rng = np.random.default_rng(5)
    for _ in range(30):
        q, qd, qdd = (np.zeros(full.nq) for _ in range(3))
        q[idx] = rng.uniform(arm.lower, arm.upper)
        qd[idx], qdd[idx] = rng.normal(0, 2, len(idx)), rng.normal(0, 10, len(idx))
        np.testing.assert_allclose(arm.hand(q[idx]), pin_hand(full, tip, q), atol=1e-12)
        np.testing.assert_allclose(
            np.array(arm.fk(q[idx])).ravel(), pin_hand(full, tip, q), atol=1e-12
        )
        tau = np.array(arm.inverse_dynamics(q[idx], qd[idx], qdd[idx])).ravel()
        expected = pin.rnea(full, data, q, qd, qdd)[idx] + arm.damping * qd[idx]  # see below
        np.testing.assert_allclose(tau, expected, atol=1e-10)
        mass = pin.crba(full, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        np.testing.assert_allclose(
            np.array(arm.mass_matrix(q[idx])), mass[np.ix_(idx, idx)], atol=1e-12
        )


# ------------------------------------------------------------------------------ bad models


def test_missing_urdf(tmp_path):
    missing = tmp_path / "nowhere.urdf"
    with pytest.raises(ModelError, match="nowhere.urdf"):
        ArmModel(missing, "palm")


@pytest.mark.parametrize(
    "text",
    [
        '<?xml version="1.0"?><robot name="x"><link name="a"><joint',  # truncated XML
        "this is not XML",
        # well-formed XML, invalid URDF: a revolute joint to an undeclared link, without limits
        '<?xml version="1.0"?><robot name="x"><link name="a"/><joint name="j" type="revolute">'
        '<parent link="a"/><child link="zz"/></joint></robot>',
    ],
    ids=["truncated", "not-xml", "bad-joint"],
)
def test_malformed_urdf(tmp_path, text):
    path = tmp_path / "broken.urdf"
    path.write_text(text)
    with pytest.raises(ModelError, match="broken.urdf"):
        ArmModel(path, "palm")


def test_unknown_tip_frame():
    with pytest.raises(ModelError, match="'fingertip'") as info:
        ArmModel(HRP2_URDF, "fingertip")
    assert "palm" in str(info.value)  # lists the frames there are


def test_unknown_joint_name():
    with pytest.raises(ModelError, match="R_KNEE_P") as info:
        ArmModel(HRP2_URDF, "palm", joints=["R_SHOULDER_P", "R_KNEE_P"])
    assert "R_ELBOW_P" in str(info.value)  # lists the joints there are


def test_joints_out_of_chain_order():
    with pytest.raises(ModelError, match="chain order"):
        ArmModel(HRP2_URDF, "palm", joints=["R_ELBOW_P", "R_SHOULDER_P"])


def test_a_continuous_joint_is_an_actuated_joint_without_limits(tmp_path):
    path = tmp_path / "wheel.urdf"
    path.write_text(
        '<?xml version="1.0"?><robot name="w"><link name="a"/><link name="b"><inertial>'
        '<mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'
        '</inertial></link><joint name="spin" type="continuous"><parent link="a"/>'
        '<child link="b"/><axis xyz="0 0 1"/></joint></robot>'
    )
    arm = ArmModel(path, "b")
    assert arm.joint_names == ["spin"] and arm.lower[0] == -np.inf and arm.upper[0] == np.inf
    np.testing.assert_allclose(arm.check_posture("q", [40.0]), [40.0])
    m = np.array(arm.mass_matrix([1.0]))
    np.testing.assert_allclose(m, [[0.01]])  # izz about the axis


def test_model_spec_errors():
    with pytest.raises(InputError, match="hrp3"):
        ArmModel.bundled("hrp3")
    with pytest.raises(InputError, match="hrp3"):
        ArmModel.from_spec("hrp3")
    with pytest.raises(InputError, match="tip_frame"):
        ArmModel.from_spec(str(HRP2_URDF))


# ------------------------------------------------------------------------------ postures


def test_check_posture_accepts_the_rest_posture_and_the_limits(hrp2):
    np.testing.assert_array_equal(hrp2.check_posture("q0", REST_POSTURE), REST_POSTURE)
    np.testing.assert_array_equal(hrp2.check_posture("q0", hrp2.lower), hrp2.lower)
    np.testing.assert_array_equal(hrp2.check_posture("q0", list(hrp2.upper)), hrp2.upper)


def test_check_posture_clips_optimiser_round_off_only(hrp2):
    q = hrp2.upper + 1e-8
    np.testing.assert_array_equal(hrp2.check_posture("q0", q), hrp2.upper)
    with pytest.raises(InputError):
        hrp2.check_posture("q0", hrp2.upper + 1e-4)


@pytest.mark.parametrize("joint", range(6))
@pytest.mark.parametrize("side", ["below", "above"])
def test_check_posture_names_the_joint_out_of_limits(hrp2, joint, side):
    q = REST_POSTURE.copy()
    q[joint] = hrp2.lower[joint] - 0.01 if side == "below" else hrp2.upper[joint] + 0.01
    with pytest.raises(InputError, match=HRP2_JOINTS[joint]) as info:
        hrp2.check_posture("q0", q)
    assert info.value.name == f"q0[{joint}] ({HRP2_JOINTS[joint]})"
    assert info.value.value == pytest.approx(q[joint])


def test_check_posture_margin(hrp2):
    q = REST_POSTURE.copy()
    q[3] = hrp2.upper[3] - 0.05  # elbow 0.05 rad from full extension
    hrp2.check_posture("q0", q, margin=0.04)
    with pytest.raises(InputError, match="R_ELBOW_P"):
        hrp2.check_posture("q0", q, margin=0.06)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_check_posture_refuses_non_finite(hrp2, bad):
    q = REST_POSTURE.copy()
    q[4] = bad
    with pytest.raises(InputError) as info:
        hrp2.check_posture("q0", q)
    assert info.value.name.startswith("q0")


def test_check_posture_names_the_non_finite_joint(hrp2):
    q = REST_POSTURE.copy()
    q[4] = np.nan
    with pytest.raises(InputError, match="R_WRIST_Y"):
        hrp2.check_posture("q0", q)


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros(7), np.zeros((2, 6)), "abc", None])
def test_check_posture_refuses_wrong_shapes(hrp2, bad):
    with pytest.raises(InputError) as info:
        hrp2.check_posture("q0", bad)
    assert info.value.name == "q0"


# ------------------------------------------------------------------------------ URDF numbers


def _cylinder(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """(ixx, iyy, izz) of a solid cylinder along z about its centre."""
    side = mass * (3 * radius**2 + length**2) / 12
    return side, side, mass * radius**2 / 2


def _box(mass: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    return mass * (y**2 + z**2) / 12, mass * (x**2 + z**2) / 12, mass * (x**2 + y**2) / 12


#: The link geometries of models/README.md: (mass kg, centre of mass z m, principal inertias).
HRP2_LINKS = {
    "shoulder_pitch_link": (0.6, 0.0, _cylinder(0.6, 0.05, 0.08)),
    "shoulder_roll_link": (0.6, 0.0, _cylinder(0.6, 0.05, 0.08)),
    "upper_arm_link": (1.8, -0.125, _cylinder(1.8, 0.045, 0.25)),
    "forearm_link": (1.1, -0.125, _cylinder(1.1, 0.04, 0.25)),
    "wrist_yaw_link": (0.3, 0.0, _cylinder(0.3, 0.035, 0.05)),
    "hand_link": (0.5, -0.05, _box(0.5, 0.08, 0.03, 0.10)),
}


def test_urdf_inertias_are_the_geometric_estimates_of_the_readme():
    root = ET.fromstring(HRP2_URDF.read_text())
    links = {ln.get("name"): ln.find("inertial") for ln in root.iter("link")}
    assert {k for k, v in links.items() if v is not None} == set(HRP2_LINKS)
    total = 0.0
    for name, (mass, com_z, principal) in HRP2_LINKS.items():
        inertial = links[name]
        assert float(inertial.find("mass").get("value")) == mass
        assert [float(x) for x in inertial.find("origin").get("xyz").split()] == [0, 0, com_z]
        inertia = inertial.find("inertia")
        urdf = [float(inertia.get(k)) for k in ("ixx", "iyy", "izz")]
        # the URDF rounds to 3 significant digits
        np.testing.assert_allclose(urdf, principal, rtol=3e-3, err_msg=name)
        assert [float(inertia.get(k)) for k in ("ixy", "ixz", "iyz")] == [0, 0, 0]
        total += mass
    assert total == pytest.approx(4.9)


# ------------------------------------------------------------------------------ frames by name

#: A 2-joint arm whose joints carry their child links' names (``l1``, ``l2``), with a fixed
#: joint ``tip`` to a link ``tip``: every name of the chain is carried by two frames.
CLASH_URDF = """<?xml version="1.0"?>
<robot name="clash">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="1.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/>
    <inertia ixx="0.001" iyy="0.004" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip"/>
  <joint name="l1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="3"/></joint>
  <joint name="l2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="3"/>
    <dynamics damping="0.25"/></joint>
  <joint name="tip" type="fixed"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.25 0 0.02"/></joint>
</robot>
"""


@pytest.fixture()
def clash_urdf(tmp_path):
    path = tmp_path / "clash.urdf"
    path.write_text(CLASH_URDF)
    return path


def test_pinocchio_alone_refuses_the_shared_names():
    """The premise: pinocchio's own lookup fails on these names."""
    full = pin.buildModelFromXML(CLASH_URDF)
    for name in ("l1", "l2", "tip"):
        with pytest.raises(ValueError, match="Several frames"):
            full.getFrameId(name)


@pytest.mark.parametrize("tip", ["tip", "l2"])
def test_a_name_shared_by_a_joint_and_a_link_is_the_link(clash_urdf, tip):
    arm = ArmModel(clash_urdf, tip, base_frame="base")
    assert arm.joint_names == ["l1", "l2"] and arm.tip_frame == tip
    full = pin.buildModelFromXML(CLASH_URDF)
    data = full.createData()
    link = full.getFrameId(tip, pin.FrameType.BODY)
    for q in np.random.default_rng(2).uniform(-2, 2, (5, 2)):
        pin.framesForwardKinematics(full, data, q)
        np.testing.assert_allclose(arm.hand(q), data.oMf[link].translation, atol=1e-12)
    # the link l1 as base frame: the arm is the joint below it
    short = ArmModel(clash_urdf, "tip", base_frame="l1")
    assert short.joint_names == ["l2"] and short.base_frame == "l1"


def test_a_name_that_no_link_carries_and_several_frames_do_is_one_clear_error():
    model = pin.buildModelFromXML(CLASH_URDF)
    for kind in (pin.FrameType.OP_FRAME, pin.FrameType.SENSOR):
        model.addFrame(pin.Frame("marker", 2, 0, pin.SE3.Identity(), kind))
    with pytest.raises(ModelError) as info:
        frame_id(model, "marker", "clash.urdf")
    message = str(info.value)
    assert "\n" not in message and "several frames are named 'marker'" in message
    assert "op_frame" in message and "sensor" in message
    with pytest.raises(ModelError, match="frame 'nope' not in clash.urdf"):
        frame_id(model, "nope", "clash.urdf")
    assert frame_id(model, "l1") == model.getFrameId("l1", pin.FrameType.BODY)


# ------------------------------------------------------------------------------ damping default


def independent_default(path, tip, q, joints=None):
    """sqrt(M_hh M_max) / DAMPING_TIME from the full URDF model's CRBA at posture ``q``."""
    full = pin.buildModelFromUrdf(str(path))
    names = list(full.names)[1:]
    idx = [names.index(j) for j in (joints or names)]
    qf = pin.neutral(full)
    qf[idx] = q
    diag = np.diag(pin.crba(full, full.createData(), qf))[idx]
    return np.sqrt(diag * diag.max()) / DAMPING_TIME


def test_joints_without_urdf_damping_get_the_inertia_scaled_default(skew_urdf):
    arm = ArmModel(skew_urdf, "tool")
    assert np.all(arm.urdf_damping == 0)
    expected = independent_default(skew_urdf, "tool", arm.rest_posture)
    np.testing.assert_allclose(arm.damping, expected, rtol=1e-12)
    assert np.all(arm.damping > 0)
    # the dynamics carry it: tau = rnea + D qd (pinocchio's RNEA has no damping)
    full = pin.buildModelFromUrdf(str(skew_urdf))
    full.gravity = pin.Motion.Zero()
    q, qd, qdd = np.array([0.3, -0.2, 0.5]), np.array([1.0, -2.0, 0.5]), np.array([0.4, 1.0, -3.0])
    tau = np.array(arm.inverse_dynamics(q, qd, qdd)).ravel()
    ref = pin.rnea(full, full.createData(), q, qd, qdd) + expected * qd
    np.testing.assert_allclose(tau, ref, atol=1e-12)
    np.testing.assert_allclose(arm.model.damping, expected, rtol=1e-12)
    assert arm.record()["damping_resolved"] == arm.damping.tolist()


def test_the_urdf_damping_and_an_explicit_damping_are_kept(hrp2, clash_urdf, skew_urdf):
    # HRP-2 has damping on every joint: exactly the URDF's, as before
    root = ET.fromstring(HRP2_URDF.read_text())
    urdf = [
        float(j.find("dynamics").get("damping"))
        for j in root.iter("joint")
        if j.get("type") == "revolute"
    ]
    np.testing.assert_array_equal(hrp2.damping, urdf)
    # a mixed URDF: the damped joint keeps its 0.25, the other gets the default
    arm = ArmModel(clash_urdf, "tip", base_frame="base")
    assert arm.damping[1] == 0.25
    default = independent_default(clash_urdf, "tip", arm.rest_posture)[0]
    assert arm.damping[0] == pytest.approx(default, rel=1e-12) and default > 0
    # --damping is taken as given, zeros included (the damping-free model of before)
    bare = ArmModel(skew_urdf, "tool", damping=(0.0, 0.0, 0.0))
    np.testing.assert_array_equal(bare.damping, 0.0)


def test_files_made_before_the_default_keep_their_dynamics(skew_urdf):
    spec = ArmSpec.resolve(str(skew_urdf), tip_frame="tool")
    new = ArmModel.from_spec(spec)
    # what the file records round-trips, with the default
    again = ArmSpec.from_dict(new.record())
    np.testing.assert_array_equal(again.load().damping, new.damping)
    # an arm record without the key was written before the default: no damping, as then
    old = {k: v for k, v in spec.to_dict().items() if k != "default_damping"}
    np.testing.assert_array_equal(ArmSpec.from_dict(old).load().damping, 0.0)
