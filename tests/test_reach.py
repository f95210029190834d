"""Reach queries from primitives of a real (small) energy-optimal database."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import DatabaseError, InputError
from primopt.metrics import min_jerk
from primopt.primitives import extract
from primopt.reach import Reacher, ReachSettings

ARM = ArmModel.bundled()


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A 16-movement database (small grid, J = 30) and its primitives."""
    out = tmp_path_factory.mktemp("reach") / "db.h5"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "primopt.cli",
            "build-db",
            str(out),
            "--grid",
            "small",
            "--samples",
            "30",
            "--workers",
            "1",
            "--quiet",
        ],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    return out, read_database(out), extract([out], k_max=15)


@pytest.fixture(scope="module")
def reacher(source):
    return Reacher(ARM, source[2], ReachSettings(k=15))


def test_a_database_task_is_recovered(source, reacher):
    _, db, _ = source
    for k in (5, 9, 14):
        result = reacher.solve(db.q0[k], db.target[k])
        assert result.status == "ok"
        assert result.final_error_m <= 1e-4
        # close in the space the objective sees: the hand path. (In joint space the arm is
        # redundant and the paper's objective does not look there: measured here 0.1-0.3 rad
        # RMS from the energy-optimal movement, the open question of a weight prior.)
        gap = np.linalg.norm(result.hand - db.hand[k].T, axis=1).max()
        amplitude = np.linalg.norm(db.target[k] - db.hand[k][:, 0])
        assert gap < 0.10 * amplitude, (gap, amplitude)  # measured 5.0-5.7 % (timing, bow)
        assert result.joint_limit_margin_rad >= 0.0


def test_the_reference_is_the_closed_form_minimum_jerk_path(source, reacher):
    _, db, _ = source
    result = reacher.solve(db.q0[3], db.target[3])
    expected = min_jerk(ARM.hand(db.q0[3]), db.target[3], np.linspace(0, 1, 30))
    np.testing.assert_allclose(result.reference, expected, atol=1e-12)
    np.testing.assert_allclose(result.hand, ARM.hand(result.q), atol=1e-12)


def energy(p, q0, target, alpha, k):
    """The squared objective recomputed with numpy and pinocchio (independent of CasADi)."""
    q = q0[:, None] + p.mean + np.tensordot(alpha, p.phi[:k], axes=1)
    model = pin.buildModelFromUrdf(str(ARM.urdf_path))
    data = model.createData()
    fid = model.getFrameId("palm")
    hands = []
    for qj in q.T:
        pin.framesForwardKinematics(model, data, qj)
        hands.append(data.oMf[fid].translation.copy())
    ref = min_jerk(hands[0], target, np.linspace(0, 1, q.shape[1]))
    return float(np.sum((np.array(hands) - ref) ** 2))


def test_squared_optimum_is_stationary_by_finite_differences(source):
    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=6, objective="squared", exact_target=False))
    q0, target = db.q0[7], db.target[7] + np.array([0.02, -0.01, 0.01])
    result = reacher.solve(q0, target)
    assert result.status == "ok"
    if result.joint_limit_margin_rad < 1e-3:
        pytest.skip("a limit is active: the gradient need not vanish")
    f0 = energy(p, q0, target, result.alpha, 6)
    scale = max(f0, 1e-6)
    for i in range(6):
        step = np.zeros(6)
        step[i] = 1e-5
        grad = (
            energy(p, q0, target, result.alpha + step, 6)
            - energy(p, q0, target, result.alpha - step, 6)
        ) / 2e-5
        assert abs(grad) < 1e-3 * scale / 1e-2, (i, grad)
        assert energy(p, q0, target, result.alpha + 100 * step, 6) >= f0


def test_an_unreachable_target_is_infeasible_not_a_crash(source, reacher):
    _, db, _ = source
    result = reacher.solve(db.q0[0], [2.0, 0.0, 0.0])
    assert result.status in ("infeasible", "failed")
    assert result.final_error_m > 0.5


def test_bad_queries(source, reacher):
    _, db, p = source
    with pytest.raises(InputError, match="R_ELBOW_P"):
        reacher.solve([0, 0, 0, 0.5, 0, 0], db.target[0])
    with pytest.raises(InputError, match="3 finite numbers"):
        reacher.solve(db.q0[0], [0.3, np.nan, 0.0])
    with pytest.raises(InputError, match=r"\[1, 15\]"):
        Reacher(ARM, p, ReachSettings(k=16))
    with pytest.raises(InputError, match="objective"):
        ReachSettings(objective="fast")


def test_primitives_of_another_model_are_refused(source, tmp_path):
    _, _, p = source
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(ARM.urdf_path.read_text().replace('mass value="1.8"', 'mass value="1.9"'))
    other = ArmModel(urdf, "palm")
    with pytest.raises(DatabaseError) as error:
        Reacher(other, p, ReachSettings(k=5))
    assert p.model_sha256 in str(error.value) and other.urdf_sha256 in str(error.value)


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    frac=st.lists(st.floats(0.05, 0.95), min_size=6, max_size=6),
    target=st.tuples(st.floats(0.1, 0.5), st.floats(-0.3, 0.2), st.floats(-0.4, 0.1)),
)
def test_random_queries_give_a_result_never_a_crash(reacher, frac, target):
    q0 = ARM.lower + np.array(frac) * (ARM.upper - ARM.lower)
    result = reacher.solve(q0, target)
    assert result.status in ("ok", "infeasible", "failed")
    assert result.q.shape == (30, 6) and result.hand.shape == (30, 3)
    if result.status == "ok":
        assert result.joint_limit_margin_rad >= 0.0 and result.final_error_m <= 1e-4


def test_cli_single_and_batch(source, tmp_path):
    out, db, p = source
    prims = tmp_path / "p.h5"
    subprocess.run(
        [sys.executable, "-m", "primopt.cli", "extract", str(out), str(prims), "--k-max", "15"],
        check=True,
        capture_output=True,
    )
    q0 = ",".join(str(v) for v in db.q0[4])
    target = ",".join(str(v) for v in db.target[4])
    one = subprocess.run(
        [
            sys.executable,
            "-m",
            "primopt.cli",
            "reach",
            "--primitives",
            str(prims),
            "--q0",
            q0,
            "--target",
            target,
            "--k",
            "15",
            "--json",
        ],
        capture_output=True,
        text=True,
    )
    assert one.returncode == 0, one.stderr
    result = json.loads(one.stdout)
    keys = (
        "status k final_error_m max_path_error_m solve_ms iterations alpha q hand "
        "joint_limit_margin_rad"
    ).split()
    assert set(keys) <= set(result) and result["status"] == "ok" and len(result["alpha"]) == 15
    tasks = tmp_path / "tasks.json"
    tasks.write_text(
        json.dumps(
            [
                {"q0": db.q0[k].tolist(), "target": db.target[k].tolist(), "duration": 1.0}
                for k in (2, 6)
            ]
        )
    )
    batch = subprocess.run(
        [
            sys.executable,
            "-m",
            "primopt.cli",
            "reach",
            "--primitives",
            str(prims),
            "--tasks",
            str(tasks),
            "--k",
            "10",
        ],
        capture_output=True,
        text=True,
    )
    assert batch.returncode == 0, batch.stderr
    lines = [json.loads(line) for line in batch.stdout.splitlines()]
    assert len(lines) == 2 and all(r["k"] == 10 for r in lines)
    bad = subprocess.run(
        [sys.executable, "-m", "primopt.cli", "reach", "--primitives", str(prims), "--q0", q0],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "--tasks" in bad.stderr
