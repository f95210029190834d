"""Reach queries from primitives of a real (small) energy-optimal database."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from clirun import primopt
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import DatabaseError, InputError
from primopt.metrics import min_jerk
from primopt.primitives import extract
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.solvers.gauss_newton import CONVERGED, UNREACHABLE

ARM = ArmModel.bundled()


@pytest.fixture(scope="module")
def source(small_grid):
    """A 16-movement database (small grid, J = 30) and its primitives."""
    out = small_grid(30)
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
        # close in the space the objective sees: the hand path
        gap = np.linalg.norm(result.hand - db.hand[k].T, axis=1).max()
        amplitude = np.linalg.norm(db.target[k] - db.hand[k][:, 0])
        assert gap < 0.10 * amplitude, (gap, amplitude)  # measured 5.0-5.7 % (timing, bow)
        assert result.joint_limit_margin_rad >= 0.0


def test_the_prior_brings_a_database_task_closer_in_joint_space(source, reacher):
    """The paper's objective leaves the self-motions free; the weight prior pins them."""
    _, db, p = source
    plain = Reacher(ARM, p, ReachSettings(k=15, prior="none"))
    for k in (5, 9, 14):
        with_prior = reacher.solve(db.q0[k], db.target[k])
        without = plain.solve(db.q0[k], db.target[k])
        assert with_prior.status == without.status == "ok"
        rms = [np.sqrt(np.mean((r.q - db.q[k].T) ** 2)) for r in (with_prior, without)]
        # measured 0.030-0.041 rad with the prior, 0.059-0.082 without
        assert rms[0] < 0.05 and rms[0] < 0.8 * rms[1], rms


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
    settings = ReachSettings(k=6, objective="squared", exact_target=False, prior="none")
    reacher = Reacher(ARM, p, settings)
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


#: Ipopt's statuses of a stationary point and of a target it proved out of reach.
IPOPT_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
IPOPT_UNREACHABLE = ("Infeasible_Problem_Detected", "Restoration_Failed")


def assert_status_explained(result, target, settings: ReachSettings | None = None) -> None:
    """A result's status is what its postures and its solver's status say it is.

    The evidence is recomputed here: the final hand error from the returned postures by the
    arm's forward kinematics, the joint limit margin from the postures and the limits.
    ``ok``: the solver converged, inside the limits and (with ``exact_target``) on target.
    ``infeasible``: the solver proved the target out of reach, or it converged inside the
    limits off the target that an exact target needs. ``failed``: neither.
    """
    settings = settings or ReachSettings()
    q = np.asarray(result.q)
    final = float(np.linalg.norm(ARM.hand(q[-1]) - np.asarray(target, dtype=float)))
    margin = float(np.min(np.minimum(q - ARM.lower, ARM.upper - q)))
    assert result.final_error_m == pytest.approx(final, abs=1e-12)
    assert result.joint_limit_margin_rad == pytest.approx(margin, abs=1e-12)
    converged = result.solver_status in {*CONVERGED, *IPOPT_CONVERGED}
    unreachable = result.solver_status in {*UNREACHABLE, *IPOPT_UNREACHABLE}
    on_target = not settings.exact_target or final <= settings.final_tol_m
    why = (result.status, result.solver_status, final, margin)
    if result.status == "ok":
        assert converged and margin >= 0.0 and on_target, why
    elif result.status == "infeasible":
        assert unreachable or (converged and margin >= 0.0 and not on_target), why
    else:
        assert result.status == "failed", why
        assert not unreachable and not (converged and margin >= 0.0), why


def test_an_unreachable_target_is_infeasible_not_a_crash(source, reacher):
    _, db, _ = source
    result = reacher.solve(db.q0[0], [2.0, 0.0, 0.0])
    assert result.status == "infeasible" and result.solver_status in UNREACHABLE
    # a known bound: the hand stays within the arm's length (0.60 m) of the shoulder (origin)
    assert result.final_error_m >= 2.0 - 0.60 - 1e-9
    assert np.all(np.linalg.norm(result.hand, axis=1) <= 0.60 + 1e-9)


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


def test_primitives_drive_another_model_of_the_same_layout_and_refuse_another_layout(
    source, tmp_path
):
    """Compatibility is the joint layout (names or roles, order, count), not the URDF hash."""
    _, db, p = source
    text = ARM.urdf_path.read_text()
    heavier = tmp_path / "heavier.urdf"
    heavier.write_text(text.replace('mass value="1.8"', 'mass value="1.9"'))
    other = ArmModel(heavier, "palm")
    assert other.urdf_sha256 != p.model_sha256
    result = Reacher(other, p, ReachSettings(k=5)).solve(db.q0[4], db.target[4])
    assert result.status == "ok"
    # the left arm's names: the same roles (R_/L_ is the side, not the joint)
    left = tmp_path / "left.urdf"
    left.write_text(text.replace('"R_', '"L_'))
    assert ArmModel(left, "palm").joint_names[0] == "L_SHOULDER_P"
    Reacher(ArmModel(left, "palm"), p, ReachSettings(k=5))
    # two joints swapped: another layout, refused naming both
    swapped = tmp_path / "swapped.urdf"
    swapped.write_text(
        text.replace('"R_WRIST_Y"', '"TMP"')
        .replace('"R_WRIST_P"', '"R_WRIST_Y"')
        .replace('"TMP"', '"R_WRIST_P"')
    )
    arm = ArmModel(swapped, "palm")
    assert arm.joint_names[-2:] == ["R_WRIST_P", "R_WRIST_Y"]
    with pytest.raises(DatabaseError) as error:
        Reacher(arm, p, ReachSettings(k=5))
    message = str(error.value)
    assert str(ARM.joint_names) in message and str(arm.joint_names) in message


def test_layouts_agree_by_name_or_role_in_order():
    from primopt.arm import joint_role, layouts_agree

    assert joint_role("R_SHOULDER_P") == joint_role("l_shoulder_p") == "shoulder_p"
    assert joint_role("left_elbow") == joint_role("elbow_right") == "elbow"
    assert layouts_agree(["a", "b"], ["a", "b"])
    assert not layouts_agree(["a", "b"], ["b", "a"])
    assert not layouts_agree(["a", "b"], ["a", "b", "c"])
    assert not layouts_agree(["R_SHOULDER_P"], ["R_SHOULDER_R"])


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
    assert_status_explained(result, target)
    assert result.q.shape == (30, 6) and result.hand.shape == (30, 3)
    np.testing.assert_allclose(result.hand, ARM.hand(result.q), atol=1e-12)


@st.composite
def reach_inputs(draw):
    """Valid settings and query, then (or not) one field spoilt: (kwargs, q0, target, bad)."""
    kw = {
        "k": draw(st.integers(1, 15)),
        "objective": draw(st.sampled_from(["paper", "squared"])),
        "prior": draw(st.sampled_from(["task", "none"])),
        "prior_weight": draw(st.none() | st.floats(1e-6, 1.0)),
    }
    kw["reference"] = draw(
        st.sampled_from(["min-jerk", "prior"] if kw["prior"] == "task" else ["min-jerk"])
    )
    frac = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6)))
    q0 = list(ARM.lower + frac * (ARM.upper - ARM.lower))
    target = list(draw(st.tuples(st.floats(0.1, 0.5), st.floats(-0.3, 0.2), st.floats(-0.4, 0.1))))
    bad = draw(
        st.sampled_from(
            [
                None,
                None,
                None,
                "k",
                "objective",
                "prior",
                "prior_weight",
                "reference",
                "q0",
                "target",
            ]
        )
    )
    spoilt = {
        "k": st.sampled_from([0, -1, 16, 2.5]),
        "objective": st.sampled_from(["cubic", ""]),
        "prior": st.sampled_from(["gaussian", None]),
        "prior_weight": st.sampled_from([0.0, -1.0, np.nan, np.inf]),
        "reference": st.sampled_from(["straight"]),
    }
    if bad in spoilt:
        kw[bad] = draw(spoilt[bad])
    elif bad == "q0":
        h = draw(st.integers(0, 5))
        q0 = draw(
            st.sampled_from(
                [
                    q0[:5],
                    q0 + [0.0],
                    q0[:h] + [np.nan] + q0[h + 1 :],
                    q0[:h] + [ARM.upper[h] + 0.1] + q0[h + 1 :],
                ]
            )
        )
    elif bad == "target":
        target = draw(
            st.sampled_from([target[:2], target + [0.0], [np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]])
        )
    return kw, q0, target, bad


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(case=reach_inputs())
def test_random_settings_and_queries_give_a_result_or_an_input_error(source, case):
    """Valid inputs always give a result (limits kept when ok); one bad field, an InputError."""
    kw, q0, target, bad = case
    if bad is not None:
        event(f"bad {bad}")
        with pytest.raises(InputError):
            Reacher(ARM, source[2], ReachSettings(**kw)).solve(q0, target)
        return
    result = Reacher(ARM, source[2], ReachSettings(**kw)).solve(q0, target)
    event(result.status)
    assert result.q.shape == (30, 6) and np.all(np.isfinite(result.q))
    # (with few primitives the limits may admit no weights at all: "infeasible", solver
    # status limits_infeasible, a negative margin)
    assert_status_explained(result, target, ReachSettings(**kw))


@pytest.mark.e2e
def test_cli_single_and_batch(source, tmp_path):
    out, db, p = source
    prims = tmp_path / "p.h5"
    primopt("extract", str(out), str(prims), "--k-max", "15", check=True)
    q0 = ",".join(str(v) for v in db.q0[4])
    target = ",".join(str(v) for v in db.target[4])
    one = primopt(
        "reach", "--primitives", str(prims), "--q0", q0, "--target", target, "--k", "15", "--json"
    )
    assert one.returncode == 0, one.stderr
    result = json.loads(one.stdout)
    keys = (
        "status k final_error_m max_path_error_m solve_ms iterations alpha q hand "
        "joint_limit_margin_rad"
    ).split()
    assert set(keys) <= set(result) and result["status"] == "ok" and len(result["alpha"]) == 15
    # the answer records its query: the start posture and target given, and the duration
    np.testing.assert_array_equal(result["q0"], [float(v) for v in q0.split(",")])
    np.testing.assert_array_equal(result["target"], [float(v) for v in target.split(",")])
    assert result["duration"] == 1.0
    tasks = tmp_path / "tasks.json"
    tasks.write_text(
        json.dumps(
            [
                {"q0": db.q0[k].tolist(), "target": db.target[k].tolist(), "duration": 1.0}
                for k in (2, 6)
            ]
        )
    )
    batch = primopt("reach", "--primitives", str(prims), "--tasks", str(tasks), "--k", "10")
    assert batch.returncode == 0, batch.stderr
    lines = [json.loads(line) for line in batch.stdout.splitlines()]
    assert len(lines) == 2 and all(r["k"] == 10 for r in lines)
    for line, k in zip(lines, (2, 6), strict=True):
        np.testing.assert_array_equal(line["q0"], db.q0[k])
        np.testing.assert_array_equal(line["target"], db.target[k])
    bad = primopt("reach", "--primitives", str(prims), "--q0", q0)
    assert bad.returncode == 2 and "--tasks" in bad.stderr


# ---------------------------------------------------------------- the Gauss-Newton solver
def test_gn_is_the_default_and_bad_solver_settings_are_refused():
    assert ReachSettings().solver == "gn"
    with pytest.raises(InputError, match="solver"):
        ReachSettings(solver="sqp")
    with pytest.raises(InputError, match="gn_tol"):
        ReachSettings(gn_tol=0.0)
    with pytest.raises(InputError, match="max_iter"):
        ReachSettings(max_iter=0)


@pytest.mark.parametrize("objective", ["paper", "squared"])
@pytest.mark.parametrize("exact", [True, False])
@pytest.mark.parametrize("prior", ["task", "none"])
def test_gn_and_ipopt_agree(source, objective, exact, prior):
    _, db, p = source
    settings = ReachSettings(k=15, objective=objective, exact_target=exact, prior=prior)
    gn = Reacher(ARM, p, settings)
    ip = Reacher(ARM, p, replace(settings, solver="ipopt"))
    agree = 0
    for k, shift in ((2, [0.0, 0.0, 0.0]), (7, [0.02, -0.01, 0.01]), (11, [-0.01, 0.02, 0.0])):
        target = db.target[k] + np.array(shift)
        a, b = gn.solve(db.q0[k], target), ip.solve(db.q0[k], target)
        assert a.status == b.status == "ok", (a.solver_status, b.solver_status)
        assert a.joint_limit_margin_rad >= 0.0
        if exact:
            assert a.final_error_m <= 1e-6 and b.final_error_m <= 1e-6
        # the same local optimum (or a better one): costs agree to 1e-4 relative
        # (the objective minimised: the hand's plus the prior's term)
        fa, fb = a.cost + a.prior_cost, b.cost + b.prior_cost
        agree += fa <= fb * (1 + 1e-4) + 1e-12
        # and Ipopt's optimum is one of GN's: from it GN stays at its cost and final error
        c = gn.solve(db.q0[k], target, warm=b.alpha)
        fc = c.cost + c.prior_cost
        assert c.status == "ok" and fc <= fb * (1 + 1e-6) + 1e-14, (fc, fb)
        assert abs(c.final_error_m - b.final_error_m) <= 1e-6
    # the objective is not convex: from the same warm start the two solvers may end in
    # different local optima (measured: 1 of the 12 queries here, Ipopt's the better one)
    assert agree >= 2


@pytest.mark.parametrize(
    ("objective", "exact", "prior", "reference"),
    [
        ("paper", True, "task", "min-jerk"),
        ("squared", False, "none", "min-jerk"),
        ("squared", True, "task", "prior"),
    ],
)
def test_ipopt_hessian_is_the_lagrangian_hessian(source, objective, exact, prior, reference):
    """The Hessian Ipopt is given (per sample, compiled) against CasADi's of the whole NLP."""
    import casadi as ca

    _, db, p = source
    settings = ReachSettings(
        k=8, objective=objective, exact_target=exact, prior=prior, reference=reference
    )
    reacher = Reacher(ARM, p, replace(settings, solver="ipopt"))
    # the Lagrangian written from the module docstring (the limit rows are linear)
    x, par = ca.MX.sym("x", 8), ca.MX.sym("p", len(reacher.parameters(db.q0[0], db.target[0])))
    q, ref = reacher._path(x, par)
    dist2 = ca.sum1((ARM.fk.map(q.shape[1])(q) - ref) ** 2)
    f = ca.sum2(ca.sqrt(dist2 + settings.eps**2) if objective == "paper" else dist2)
    if prior == "task":
        f += ca.dot(ca.DM(reacher.prior_scale), (x - par[-8:]) ** 2)
    lam_f, lam_c = ca.MX.sym("lam_f"), ca.MX.sym("lam_c", 3)
    lagrangian = lam_f * f
    if exact:
        lagrangian += ca.dot(lam_c, ARM.fk(q[:, -1]) - par[ARM.n : ARM.n + 3])
    whole = ca.Function("whole", [x, par, lam_f, lam_c], [ca.hessian(lagrangian, x)[0]])
    rng = np.random.default_rng(4)
    for size, solver in reacher._nlp._solvers.items():  # every working-set size, as loaded
        given = solver.get_function("nlp_hess_l")
        for i in (3, 10):
            q0, target = db.q0[i], db.target[i] + rng.uniform(-0.03, 0.03, 3)
            alpha = np.array(p.coefficients[i, :8]) + rng.normal(0, 0.3, 8)
            values = [
                alpha,
                reacher.parameters(q0, target),
                rng.uniform(0.5, 2.0),
                rng.normal(0, 1, 3),
            ]
            rows = rng.normal(0, 1, size * 8)  # the rows' data and multipliers: no curvature
            lam_g = np.concatenate([rng.normal(0, 1, size), values[3][: 3 if exact else 0]])
            h = np.array(
                ca.densify(given(alpha, np.concatenate([values[1], rows]), values[2], lam_g))
            )
            expected = np.array(whole(*values))
            np.testing.assert_allclose(
                np.triu(h), np.triu(expected), rtol=1e-9, atol=1e-9 * np.abs(expected).max()
            )
            assert np.all(np.tril(h, -1) == 0)  # Ipopt reads the upper triangle


def test_ipopt_rounds_add_the_limit_rows_the_first_working_set_left_out(source, monkeypatch):
    """Started without any limit row, Ipopt's answer still meets them all, as with every row."""
    import primopt.reach.ipopt as reach_ipopt

    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=15, objective="squared", solver="ipopt"))
    outcomes, solve = [], reacher._nlp.solve

    def spied(*args, **kwargs):
        outcomes.append(solve(*args, **kwargs))
        return outcomes[-1]

    monkeypatch.setattr(reacher._nlp, "solve", spied)
    pressed = 0
    for i, (q0, target) in enumerate(pressing_queries(db, 6)):
        monkeypatch.setattr(reach_ipopt, "SCREEN_RAD", -np.inf)  # no row in the first round
        late = reacher.solve(q0, target)
        monkeypatch.setattr(reach_ipopt, "SCREEN_RAD", np.inf)  # every row from the start
        full = reacher.solve(q0, target)
        # every bounded row: no duration, so the spline's velocity rows are unbounded
        bounded = reacher.limit_row_count - reacher.data.path.velocity_rows
        assert outcomes[-1].rounds == 1 and outcomes[-1].rows == bounded
        assert_status_explained(late, target, reacher.settings)
        assert late.status == full.status
        assert late.joint_limit_margin_rad >= 0.0, (i, late.solver_status)
        if full.joint_limit_margin_rad < 1e-6:  # a limit is active: a second round added it
            pressed += 1
            assert outcomes[-2].rounds >= 2 and outcomes[-2].rows > 0
        a, b = late.cost + late.prior_cost, full.cost + full.prior_cost
        assert abs(a - b) <= 1e-6 * abs(b), (i, a, b)
    assert pressed >= 3  # the queries did press against the limits


def test_ipopt_stops_a_round_whose_iterate_stalled():
    """The iteration callback asks Ipopt to stop after STALL_ITERS steps that move nothing."""
    from primopt.reach.ipopt import STALL_ITERS, STALL_STEP, _StallWatch

    watch = _StallWatch("stall_test", 2, 1, 1)

    def told(x) -> bool:
        return bool(watch(x, 0.0, 0.0, [0.0, 0.0], 0.0, 0.0))

    x = np.array([3.0, -1.0])
    assert not any(told(x + [0.01 * i, 0.0]) for i in range(5))  # moving
    last = x + [0.04, 0.0]  # the last iterate; then steps of 0.9 STALL_STEP |x| (|x| about 3)
    tiny = np.array([0.0, 0.9 * STALL_STEP * 3.0])
    assert not any(told(last + tiny * (i % 2)) for i in range(1, STALL_ITERS))
    assert not watch.stalled  # STALL_ITERS - 1 still steps: not yet
    assert told(last + tiny * (STALL_ITERS % 2)) and watch.stalled
    watch.reset()  # a new solve: its first iterate has no step
    assert not watch.stalled and not told(last)
    assert not any(told(last) for _ in range(1, STALL_ITERS))
    moved = last + 1.2 * tiny / 0.9  # a step of 1.2 STALL_STEP |x|: the count starts anew
    assert not any(told(moved) for _ in range(STALL_ITERS))
    assert told(moved) and watch.stalled


@pytest.mark.parametrize("objective", ["paper", "squared"])
@pytest.mark.parametrize("prior", ["task", "none"])
def test_gn_derivatives_match_finite_differences(source, objective, prior):
    """The GN model against central differences of pinocchio's hand.

    Both the compiled one (the solver's) and the one assembled from the Jacobians: objective,
    gradient, terminal Jacobian, J'WJ and, for the paper's distances, the full Hessian
    against the distance's own Hessian in r (central differences of sqrt(|r|^2 + eps^2)).
    """
    from primopt.solvers import gauss_newton_model

    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=8, objective=objective, prior=prior))
    q0, target = db.q0[5], db.target[5] + np.array([0.03, 0.0, -0.02])
    gn = reacher.problem(q0, target)
    x = np.array(p.coefficients[5, :8]) + 0.05
    assembled = gauss_newton_model(gn, x)
    compiled = gn.model(x)
    assert (compiled.full_hess is None) == (assembled.full_hess is None) == (objective == "squared")
    for a, b in zip(compiled, assembled, strict=True):
        if a is not None:
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    assert gn.objective(x)[0] == pytest.approx(compiled.cost, rel=1e-15)
    cost, c, hess, grad, cjac, full_hess = compiled

    def residuals(y):
        return ARM.hand(gn.postures(y)) - gn.ref  # pinocchio, independent of the C code

    np.testing.assert_allclose(residuals(x)[-1], c, atol=1e-12)
    sq = np.sum(residuals(x)[:-1] ** 2, axis=1)  # the constrained sample is not in it
    path = np.sum(np.sqrt(sq + reacher.settings.eps**2)) if objective == "paper" else np.sum(sq)
    mean = None if gn.prior is None else gn.prior.mean
    assert cost == pytest.approx(path + reacher.prior_term(x, mean), rel=1e-12)
    h = 1e-6
    fd_grad, fd_c, fd_r = [], [], []
    for i in range(8):
        e = np.zeros(8)
        e[i] = h
        fd_grad.append((gn.objective(x + e)[0] - gn.objective(x - e)[0]) / (2 * h))
        fd_c.append((gn.objective(x + e)[1] - gn.objective(x - e)[1]) / (2 * h))
        fd_r.append((residuals(x + e) - residuals(x - e)) / (2 * h))
    np.testing.assert_allclose(grad, fd_grad, rtol=1e-5, atol=1e-9 * np.abs(grad).max())
    np.testing.assert_allclose(cjac, np.array(fd_c).T, rtol=1e-6, atol=1e-9)
    jr = np.array(fd_r).transpose(1, 2, 0)  # (J, 3, K)
    sq = np.sum(residuals(x) ** 2, axis=1)
    w = 1 / np.sqrt(sq + reacher.settings.eps**2) if objective == "paper" else 2 * np.ones(len(sq))
    w[-1] = 0.0  # the constrained sample is not in the model
    expected = np.einsum("j,jak,jal->kl", w, jr, jr)
    curvature = np.zeros((8, 8))
    if prior == "task":  # plus the prior's curvature, 2 w / v_k
        curvature = np.diag(2 * reacher.settings.prior_weight / reacher.prior.variance)
    expected += curvature
    np.testing.assert_allclose(hess, expected, rtol=1e-5, atol=1e-7 * np.abs(expected).max())
    if objective == "paper":  # the distance's Hessian in r, by differences of the distance

        def distance(r):
            return np.sqrt(r @ r + reacher.settings.eps**2)

        full = curvature.copy()
        step = 1e-4 * (np.sqrt(sq) + reacher.settings.eps)
        for r, jj, hr in zip(residuals(x)[:-1], jr[:-1], step[:-1], strict=True):
            d2 = np.empty((3, 3))
            for a_, b_ in np.ndindex(3, 3):
                ea, eb = hr * np.eye(3)[a_], hr * np.eye(3)[b_]
                d2[a_, b_] = (
                    distance(r + ea + eb)
                    - distance(r + ea - eb)
                    - distance(r - ea + eb)
                    + distance(r - ea - eb)
                ) / (4 * hr * hr)
            full += jj.T @ d2 @ jj
        np.testing.assert_allclose(full_hess, full, rtol=1e-4, atol=1e-6 * np.abs(full).max())


def pressing_queries(db, count: int):
    """``count`` queries (q0, target) near database tasks whose start is on a joint limit."""
    rng = np.random.default_rng(3)
    for i in range(count):
        k = int(rng.integers(len(db.q0)))
        q0 = db.q0[k].copy()
        h = int(rng.integers(ARM.n))
        q0[h] = ARM.lower[h] if i % 2 else ARM.upper[h]  # start on a limit
        yield q0, db.target[k] + rng.uniform(-0.05, 0.05, 3)


def test_gn_respects_the_limits_on_queries_that_press_against_them(source):
    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=15))
    pressed = 0
    for i, (q0, target) in enumerate(pressing_queries(db, 8)):
        result = reacher.solve(q0, target)
        assert_status_explained(result, target, reacher.settings)
        assert result.joint_limit_margin_rad >= 0.0, (i, result.solver_status)
        pressed += result.joint_limit_margin_rad < 1e-6
    assert pressed >= 4  # the queries did press against the limits


def test_gn_unreachable_target_is_infeasible_in_bounded_time(source, reacher):
    _, db, p = source
    ip = Reacher(ARM, p, ReachSettings(k=15, solver="ipopt"))
    for target in ([2.0, 0.0, 0.0], [0.0, 0.0, 0.0]):
        result = reacher.solve(db.q0[0], target)
        assert result.status == "infeasible", result.solver_status
        assert result.solve_ms < 2000 and result.iterations <= reacher.settings.max_iter
        assert result.joint_limit_margin_rad >= 0.0
        # the closest result: as close as Ipopt's
        reference = ip.solve(db.q0[0], target)
        assert result.final_error_m <= reference.final_error_m + 1e-3


def test_the_prior_reference_is_the_prior_movement_path_ending_on_the_target(source):
    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=15, reference="prior"))
    q0, target = db.q0[6], db.target[6] + np.array([0.02, 0.01, -0.02])
    result = reacher.solve(q0, target)
    assert result.status == "ok" and result.final_error_m <= 1e-4
    # independently: the prior mean's movement through pinocchio, its end error spread
    # along the minimum-jerk profile
    mean = reacher.prior.mean(q0, target)
    q_m = q0[:, None] + p.mean + np.tensordot(mean, p.phi[:15], axes=1)
    h_m = ARM.hand(q_m.T)
    tau = np.linspace(0, 1, q_m.shape[1])
    expected = h_m + np.outer(10 * tau**3 - 15 * tau**4 + 6 * tau**5, target - h_m[-1])
    np.testing.assert_allclose(result.reference, expected, atol=1e-12)
    ip = Reacher(ARM, p, ReachSettings(k=15, reference="prior", solver="ipopt"))
    other = ip.solve(q0, target)
    np.testing.assert_allclose(other.reference, expected, atol=1e-12)
    assert other.status == "ok"
    total = [r.cost + r.prior_cost for r in (result, other)]
    assert total[0] <= total[1] * (1 + 1e-4), total


def test_reference_settings_are_checked():
    with pytest.raises(InputError, match="reference"):
        ReachSettings(reference="straight")
    with pytest.raises(InputError, match="reference"):
        ReachSettings(reference="prior", prior="none")


def test_a_result_not_ok_from_the_prior_mean_is_solved_again_from_the_nearest_task(
    source, monkeypatch
):
    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=15))
    q0, target = db.q0[4], db.target[4] + np.array([0.01, 0.0, 0.01])
    starts, attempt = [], reacher._attempt

    def spoiled(q0, target, par, m, x0):
        starts.append(np.array(x0))
        result = attempt(q0, target, par, m, x0)
        if len(starts) == 1:  # as if the first solve had stalled
            result.status, result.final_error_m = "failed", 1.0
        return result

    monkeypatch.setattr(reacher, "_attempt", spoiled)
    result = reacher.solve(q0, target)
    assert len(starts) == 2
    np.testing.assert_array_equal(starts[0], reacher.prior.mean(q0, target))
    np.testing.assert_array_equal(starts[1], reacher._nearest(q0, target))
    assert result.status == "ok" and result.final_error_m <= 1e-4
    starts.clear()
    given = reacher._nearest(q0, target)
    reacher.solve(q0, target, warm=given)  # a given warm start is the only one
    assert len(starts) == 1 and np.array_equal(starts[0], given)


@pytest.mark.parametrize("objective", ["paper", "squared"])
def test_the_uncompiled_gn_model_is_the_compiled_one(source, objective, monkeypatch):
    """Without a compiler the GN model is CasADi's own evaluation of the same functions."""
    from primopt import codegen
    from primopt.reach.kinematics import ReachModel

    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=8, objective=objective))
    gn = reacher.problem(db.q0[2], db.target[2] + 0.02)
    x = np.array(p.coefficients[2, :8]) - 0.03
    compiled = reacher.data.model
    assert compiled._code.compiled
    monkeypatch.setattr(codegen, "library", lambda *args, **kwargs: None)
    plain = ReachModel(ARM, reacher.data.phi, reacher.data.block_weights, reacher.objective)
    assert not plain._code.compiled
    for model in (compiled, plain):
        model.load(gn, gn.start, gn.ref, gn.prior.mean)
    assert len(plain.model(x)) == len(compiled.model(x)) == 6
    for a, b in zip(plain.model(x), compiled.model(x), strict=True):
        if a is None:
            assert b is None and objective == "squared"
        else:
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
    for a, b in zip(plain.objective(x), compiled.objective(x), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)


@pytest.mark.slow
def test_the_ipopt_path_does_not_wait_for_gcc(source, tmp_path, monkeypatch):
    """The first Ipopt reach runs uncompiled while gcc builds; later ones load the library."""
    import time

    from primopt import codegen

    monkeypatch.setenv("PRIMOPT_CACHE", str(tmp_path / "cache"))
    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=15, solver="ipopt"))
    first = reacher.solve(db.q0[3], db.target[3] + 0.03)
    nlp = reacher._nlp
    assert not nlp.compiled and nlp._building  # nothing was waited for
    deadline = time.monotonic() + 300
    while any(codegen.built(key) is None for key, *_ in nlp._building.values()):
        assert time.monotonic() < deadline
        time.sleep(0.1)
    again = reacher.solve(db.q0[3], db.target[3] + 0.03)
    assert not nlp._building and len(nlp.compiled) == len(nlp._sizes)
    assert first.status == again.status == "ok"
    np.testing.assert_allclose(again.alpha, first.alpha, rtol=1e-8, atol=1e-10)
