"""Anatomical joint limits of the human arm models: in every URDF written, honoured by reach."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from clirun import primopt

from primopt.database import read_database
from primopt.errors import InputError
from primopt.human.model import (
    ANATOMICAL_RANGES_DEG,
    JOINTS,
    BasePlacement,
    anatomical_limits,
    arm_segments,
    elbow_flexion_angle,
    human_arm,
    human_urdf,
    new_person,
    widened_limits,
)

NAMES = [name for name, _ in JOINTS]


def _urdf_limits(path) -> np.ndarray:
    """(6, 2) limits of the six joints as pinocchio reads the file, rad."""
    model = pin.buildModelFromUrdf(str(path))
    rows = []
    for name in NAMES:
        i = model.idx_qs[model.getJointId(name)]
        rows.append((model.lowerPositionLimit[i], model.upperPositionLimit[i]))
    return np.array(rows)


def test_the_ranges_are_in_the_package_convention():
    limits = np.degrees(anatomical_limits("right"))
    assert np.array_equal(anatomical_limits("left"), anatomical_limits("right"))
    assert limits[NAMES.index("elbow_flexion")].tolist() == [0.0, 150.0]  # no hyperextension
    # the straight arm pointing forward (q = 0) is inside every range
    assert np.all(limits[:, 0] <= 0.0) and np.all(limits[:, 1] >= 0.0)
    with pytest.raises(InputError):
        anatomical_limits("middle")


@pytest.mark.parametrize("sex", ["F", "M"])
@pytest.mark.parametrize("side", ["right", "left"])
def test_a_de_leva_model_has_the_anatomical_limits(sex, side, tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(human_urdf(new_person(1.7, 70.0, sex), side, BasePlacement.identity()))
    expected = np.radians([ANATOMICAL_RANGES_DEG[name] for name in NAMES])
    assert np.allclose(_urdf_limits(path), expected, rtol=0, atol=1e-12)
    arm = human_arm(path)  # and the reach arm reads them
    assert np.allclose(np.c_[arm.lower, arm.upper], expected, rtol=0, atol=1e-12)


def test_limits_are_checked_and_widened_only_where_recorded(tmp_path):
    person = new_person(1.7, 70.0, "F")
    base = anatomical_limits("right")
    with pytest.raises(InputError):
        human_urdf(person, "right", BasePlacement.identity(), base[:5])
    with pytest.raises(InputError):
        human_urdf(person, "right", BasePlacement.identity(), base[:, ::-1])
    q = np.zeros((3, 6))
    q[0, 3], q[1, 5] = math.radians(-6.0), math.radians(-75.0)
    wide = widened_limits(base, q)
    assert wide[3, 0] == pytest.approx(math.radians(-6.0)) and wide[5, 0] == q[1, 5]
    unchanged = np.ones(6, bool)
    unchanged[[3, 5]] = False
    assert np.array_equal(wide[unchanged], base[unchanged]) and np.array_equal(
        wide[:, 1], base[:, 1]
    )


def test_the_elbow_angle_by_fk_is_q3_on_the_nominal_chain(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(human_urdf(new_person(1.8, 80.0, "M"), "right", BasePlacement.identity()))
    arm = human_arm(path)
    q = np.random.default_rng(3).uniform(arm.lower, arm.upper, (50, 6))
    assert np.allclose(elbow_flexion_angle(arm, q), q[:, 3], atol=1e-12)
    q[:, 3] = -0.2  # a hyperextended elbow is negative (the limits forbid it, the angle does not)
    assert np.allclose(elbow_flexion_angle(arm, q), -0.2, atol=1e-12)


@pytest.mark.e2e
def test_human_model_command_writes_the_anatomical_limits(tmp_path):
    out = tmp_path / "f158.urdf"
    run = primopt("human-model", out, "--height", "1.58", "--mass", "52", "--sex", "F", "--json")
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["out"] == str(out)
    expected = np.radians([ANATOMICAL_RANGES_DEG[name] for name in NAMES])
    assert np.allclose(_urdf_limits(out), expected, rtol=0, atol=1e-12)


def test_calibrated_models_hold_the_ranges_and_the_recorded_angles(adl001_forward):
    db_path, summary = adl001_forward
    db = read_database(db_path)
    models = db_path.with_name(f"{db_path.stem}_models")
    urdfs = sorted(models.glob("*.urdf"))
    assert urdfs and len(urdfs) == len(summary["fk_error_cm"])
    for urdf in urdfs:
        limits = _urdf_limits(urdf)
        side = "left" if urdf.stem.endswith("_left") else "right"
        q = db.q[db.labels["model_name"] == urdf.stem].transpose(0, 2, 1).reshape(-1, 6)
        assert np.allclose(limits, widened_limits(anatomical_limits(side), q), rtol=0, atol=1e-12)
        assert np.all(q >= limits[:, 0]) and np.all(q <= limits[:, 1])
        # widened no further than the person went: an extreme recorded angle is the limit
        widened = limits[:, 0] < anatomical_limits(side)[:, 0]
        assert np.allclose(limits[widened, 0], q.min(axis=0)[widened], rtol=0, atol=0)


def test_an_elbow_answer_never_goes_beyond_extension(adl001_forward, tmp_path):
    """A reach on a new person's model whose +-pi model hyperextends the elbow stays >= 0."""
    from primopt.primitives import extract
    from primopt.reach.defaults import HUMAN_PRIOR_WEIGHT
    from primopt.reach.prior import RECORDED_SCALES
    from primopt.reach.reacher import Reacher, ReachSettings

    primitives = extract([adl001_forward[0]], k_max=5)
    person = new_person(1.58, 52.0, "F")
    settings = ReachSettings(
        k=5, reference="prior", prior_weight=HUMAN_PRIOR_WEIGHT, prior_scales=RECORDED_SCALES
    )
    q0 = np.median(primitives.task_q0, axis=0)
    length = sum(s.length_m for s in arm_segments(person, "right"))
    # 80 % of the arm's length, 20 deg inward and 20 deg up from the shoulder (in the joint
    # convention's angles the rest-to-rest ADL001 primitives reach it only by hyperextending a
    # +-pi elbow; at 70 % they no longer do)
    az, el = math.radians(20.0), math.radians(20.0)
    target = (
        0.8
        * length
        * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    )
    answers = {}
    for name, limits in (("anatomical", None), ("pi", np.tile([-math.pi, math.pi], (6, 1)))):
        path = tmp_path / f"{name}.urdf"
        path.write_text(human_urdf(person, "right", BasePlacement.identity(), limits))
        arm = human_arm(path)
        result = Reacher(arm, primitives, settings).solve(q0, target)
        answers[name] = (result, elbow_flexion_angle(arm, result.q))
    loose, loose_elbow = answers["pi"]
    assert loose.status == "ok" and loose_elbow.min() < -0.05  # the query needs the limit
    result, elbow = answers["anatomical"]
    assert result.status == "ok" and result.final_error_m < 1e-4
    assert elbow.min() >= -1e-7  # the limit rows hold between as well as at the samples' ends
    assert result.joint_limit_margin_rad >= 0.0


#: The literature's amplitudes (AAOS, Norkin & White Table A.1), deg, by anatomical direction.
ROTATION_AMPLITUDES_DEG = {
    "shoulder_internal_rotation": {"internal": 70.0, "external": 90.0},
    "forearm_pronation": {"pronation": 80.0, "supination": 80.0},
}


def _fingertip(model, data, q: np.ndarray) -> np.ndarray:
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId("fingertip")].translation.copy()


def _palm_normal(model, data, q: np.ndarray) -> np.ndarray:
    """Unit direction the fingertip moves for +q5 (flexion: toward the palm), model frame."""
    step = np.zeros(model.nq)
    step[model.idx_qs[model.getJointId("wrist_flexion")]] = 1e-6
    move = _fingertip(model, data, q + step) - _fingertip(model, data, q)
    return move / np.linalg.norm(move)


def _positive_directions(path) -> dict[str, str]:
    """The anatomical direction of +q2 and +q4, by pinocchio FK of the URDF.

    Posture: the upper arm hanging at the side (q1 = -90 deg), the elbow at 90 deg (the
    forearm pointing forward, the thumb up), the model frame's +y toward the midline.
    """
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    index = {name: model.idx_qs[model.getJointId(name)] for name in NAMES}
    q = np.zeros(model.nq)
    q[index["shoulder_flexion"]], q[index["elbow_flexion"]] = -math.pi / 2, math.pi / 2
    forward = _fingertip(model, data, q)
    assert forward[0] > 0.3 and abs(forward[1]) < 1e-9  # the hand in front, in line
    rotated = q.copy()
    rotated[index["shoulder_internal_rotation"]] += 0.1
    move = _fingertip(model, data, rotated) - forward
    assert abs(move[1]) > 10 * abs(move[2])  # a swing about the vertical upper arm
    palm = _palm_normal(model, data, q)
    assert np.allclose(palm, [0.0, 1.0, 0.0], atol=1e-6)  # thumb up: the palm medial
    turned = q.copy()
    turned[index["forearm_pronation"]] += 0.1
    up = _palm_normal(model, data, turned)[2]
    return {
        "shoulder_internal_rotation": "internal" if move[1] > 0 else "external",
        "forearm_pronation": "supination" if up > 0 else "pronation",
    }


@pytest.mark.parametrize("side", ["right", "left"])
def test_the_rotation_ranges_apply_to_the_directions_fk_shows(side, tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(human_urdf(new_person(1.7, 70.0, "F"), side, BasePlacement.identity()))
    positive = _positive_directions(path)
    # the documented signs (docs/mocap.md, the joint table): +q2 external, +q4 supination
    assert positive == {
        "shoulder_internal_rotation": "external",
        "forearm_pronation": "supination",
    }
    limits = np.degrees(_urdf_limits(path))
    for name, amplitudes in ROTATION_AMPLITUDES_DEG.items():
        (negative,) = set(amplitudes) - {positive[name]}
        lower, upper = limits[NAMES.index(name)]
        assert upper == pytest.approx(amplitudes[positive[name]], abs=1e-9)
        assert lower == pytest.approx(-amplitudes[negative], abs=1e-9)
