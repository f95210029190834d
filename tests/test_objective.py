"""The reach objective written once: each form of it against the formula, written here."""

from __future__ import annotations

import dataclasses
import io

import casadi as ca
import numpy as np
import pytest

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.errors import InputError
from primopt.metrics import min_jerk
from primopt.primitives import extract
from primopt.reach.objective import ReachObjective
from primopt.reach.problem import ReachProblem
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.solvers import CONVERGED, SolverLog

ARM = ArmModel.bundled()
K = 8


@pytest.fixture(scope="module")
def source(small_grid):
    """A 16-movement database (small grid, J = 30) and its primitives."""
    out = small_grid(30)
    return read_database(out), extract([out], k_max=K)


def _independent(p, reacher, q0, target, alpha, mean):
    """The objective per sample and the prior's term, from the formula (pinocchio's hand)."""
    q = q0[:, None] + p.mean + np.tensordot(alpha, p.phi[:K], axes=1)  # (n, J)
    hand = ARM.hand(q.T)
    ref = min_jerk(ARM.hand(q0), target, np.linspace(0, 1, q.shape[1]))
    sq = np.sum((hand - ref) ** 2, axis=1)
    s = reacher.settings
    terms = np.sqrt(sq + s.eps**2) if s.objective == "paper" else sq
    prior = (
        0.0
        if mean is None
        else s.prior_weight * np.sum((alpha - mean) ** 2 / reacher.prior.variance)
    )
    return terms, prior, q


@pytest.mark.parametrize("objective", ["paper", "squared"])
@pytest.mark.parametrize("prior", ["task", "none"])
@pytest.mark.parametrize("exact", [True, False])
def test_every_form_is_the_written_objective(source, objective, prior, exact):
    """Plain evaluation, compiled GN model and Ipopt NLP (cost and Hessian) are one objective."""
    db, p = source
    settings = ReachSettings(k=K, objective=objective, prior=prior, exact_target=exact)
    reacher = Reacher(ARM, p, settings)
    q0, target = db.q0[5], db.target[5] + np.array([0.02, -0.01, 0.01])
    alpha = np.array(p.coefficients[5, :K]) + 0.1
    mean = None if reacher.prior is None else reacher.prior.mean(q0, target)
    terms, prior_term, q = _independent(p, reacher, q0, target, alpha, mean)
    assert prior_term > 0 or prior == "none"
    obj = reacher.objective
    # the plain evaluation: every sample
    traj_q, hand, ref = reacher.trajectory(alpha, q0, target)
    np.testing.assert_allclose(traj_q, q.T, atol=1e-12)
    assert obj.path_cost(hand, ref) == pytest.approx(np.sum(terms), rel=1e-12)
    assert obj.prior_cost(alpha, mean) == pytest.approx(prior_term, rel=1e-12)
    # the GN form: the constrained last sample is not in its model
    gn = reacher.problem(q0, target)
    kept = terms[:-1] if exact else terms
    assert gn.objective(alpha)[0] == pytest.approx(np.sum(kept) + prior_term, rel=1e-12)
    assert gn.loss == ("norm" if objective == "paper" else "squared")
    # the NLP form, on the reacher's public data: cost and lam_f times its Hessian
    data = reacher.data
    x, lam_f = ca.MX.sym("x", K), ca.MX.sym("lam_f")
    j, n = data.mean.shape
    q_x = ca.DM(q0 + data.mean).T + ca.reshape(ca.DM(data.basis).T @ x, j, n).T
    ref_x = ca.DM(ref.T)
    gap = None if mean is None else x - ca.DM(mean)
    cost, hess = obj.nlp_terms(ARM, q_x, ref_x, p.phi[:K], lam_f, gap)
    f = ca.Function("f", [x, lam_f], [cost, hess, ca.hessian(lam_f * cost, x)[0]])
    value, given, expected = (np.array(v) for v in f(alpha, 1.7))
    assert value.item() == pytest.approx(np.sum(terms) + prior_term, rel=1e-12)
    np.testing.assert_allclose(given, np.triu(expected), rtol=1e-9, atol=1e-9 * abs(expected).max())


def test_the_terms_differ_where_the_objective_does(source):
    """Each form follows its settings: a term that changes changes every form of it."""
    db, p = source
    q0, target = db.q0[2], db.target[2] + 0.02
    alpha = np.array(p.coefficients[2, :K]) - 0.05
    costs = {}
    for objective in ("paper", "squared"):
        for eps in (1e-4, 1e-2):
            r = Reacher(ARM, p, ReachSettings(k=K, objective=objective, eps=eps, prior="none"))
            _, hand, ref = r.trajectory(alpha, q0, target)
            costs[objective, eps] = (
                r.path_cost(hand, ref),
                r.problem(q0, target).objective(alpha)[0],
            )
    assert costs["paper", 1e-4] != costs["paper", 1e-2]  # eps is in the paper's distances
    assert costs["squared", 1e-4] == costs["squared", 1e-2]  # and not in the squared ones
    assert costs["paper", 1e-4][0] != costs["squared", 1e-4][0]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("kind", "cubic"),
        ("eps", 0.0),
        ("eps", float("nan")),
        ("reference", "straight"),
        ("shape", np.zeros(1)),
        ("shape", np.array([0.0, np.inf])),
        ("prior_scale", np.array([1.0, -1.0])),
        ("bow", 1.5),
        ("bow", float("nan")),
    ],
)
def test_objective_arguments_are_checked(field, value):
    args = {"kind": "paper", "eps": 1e-4, "shape": np.linspace(0, 1, 5), "prior_scale": None}
    args[field] = value
    with pytest.raises(InputError, match=field if field != "kind" else "objective"):
        ReachObjective(**args)


def test_the_bow_scales_the_prior_paths_departure_from_its_chord_in_both_forms():
    rng = np.random.default_rng(5)
    j = 12
    tau = np.linspace(0.0, 1.0, j)
    shape = min_jerk(np.zeros(3), np.ones(3), tau)[:, 0]
    prior_path = rng.normal(size=(j, 3))
    end, target = prior_path[-1], np.array([0.3, -0.2, 0.1])
    refs = {}
    for bow in (0.0, 0.75, 1.0):
        objective = ReachObjective("paper", 1e-4, shape, "prior", None, bow)
        refs[bow] = objective.reference_path(prior_path, end, target)
        expr = objective.reference_expr(ca.DM(prior_path.T), ca.DM(end), ca.DM(target))
        np.testing.assert_allclose(np.array(ca.evalf(expr)).T, refs[bow], atol=1e-14)
    # 1: the prior path with its end error spread along s (the reference as it was)
    np.testing.assert_allclose(refs[1.0], prior_path + np.outer(shape, target - end), atol=1e-15)
    # 0: the minimum-jerk straight path from the path's first point to the target
    np.testing.assert_allclose(refs[0.0], min_jerk(prior_path[0], target, tau), atol=1e-14)
    # between: the same share of the departure from that straight path at every sample
    np.testing.assert_allclose(refs[0.75] - refs[0.0], 0.75 * (refs[1.0] - refs[0.0]), atol=1e-14)
    # the paper's reference (a start point, not a path) is not changed by it
    flat = ReachObjective("paper", 1e-4, shape, "min-jerk", None, 0.5)
    np.testing.assert_allclose(
        flat.reference_path(prior_path[0], prior_path[0], target),
        min_jerk(prior_path[0], target, tau),
        atol=1e-14,
    )
    with pytest.raises(InputError, match="reference_bow"):
        ReachSettings(reference_bow=-0.1)


def test_the_problem_reads_the_reachers_public_frozen_data(source):
    db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=K))
    data = reacher.data
    with pytest.raises(dataclasses.FrozenInstanceError):
        data.exact_target = False
    q0, target = db.q0[4], db.target[4]
    mean = reacher.prior.mean(q0, target)
    own, mine = reacher.problem(q0, target), ReachProblem(data, q0, target, mean)
    x = mean + 0.01
    for a, b in zip(own.model(x), mine.model(x), strict=True):
        np.testing.assert_array_equal(a, b)
    rows, lower, upper = data.limit_rows(q0)
    q = mine.postures(x)
    # the rows are the limits at samples 2..J (imposed inside them)
    np.testing.assert_allclose(rows @ x - lower, (q[1:] - ARM.lower).reshape(-1) - 1e-7, atol=1e-12)
    np.testing.assert_allclose(upper - rows @ x, (ARM.upper - q[1:]).reshape(-1) - 1e-7, atol=1e-12)
    ipopt = Reacher(ARM, p, ReachSettings(k=K, solver="ipopt"))
    assert ipopt.gauss_newton is None
    with pytest.raises(InputError, match="data"):
        ReachProblem(ipopt.data, q0, target, mean)


def test_a_solve_is_watched_with_the_public_solver(source):
    """docs/reach.md: the reacher's problem and its GN solver, one line per iteration."""
    db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=K))
    q0, target = db.q0[7], db.target[7] + np.array([0.0, 0.02, 0.0])
    problem = reacher.problem(q0, target)
    stream = io.StringIO()
    out = reacher.gauss_newton.solve(
        problem,
        reacher.warm_start(q0, target),
        callback=SolverLog(stream, every=10_000),
        trace=True,
    )
    result = reacher.solve(q0, target)
    assert result.status == "ok" and out.status in CONVERGED
    np.testing.assert_array_equal(out.x, result.alpha)
    assert out.iterations == result.iterations == len(out.trace)
    lines = stream.getvalue().splitlines()
    assert lines[0] == SolverLog.HEADER and len(lines) == out.iterations + 1
