"""The generic Gauss-Newton/SQP solver against independent references on small problems."""

from __future__ import annotations

import io

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import lsq_linear, minimize

from primopt.solvers import (
    CONVERGED,
    GaussNewton,
    GaussNewtonOptions,
    Model,
    QuadraticPrior,
    ResidualProblem,
    SolverLog,
    gauss_newton_model,
)


class Linear(ResidualProblem):
    """r = (A x - b) in blocks of 2, c = C x - d, rows lower <= R x <= upper."""

    def __init__(self, a, b, rows, lower, upper, c=None, d=None, prior=None, loss="squared"):
        self.a, self.b = a, b
        self.size = a.shape[1]
        self.loss, self.eps = loss, 1e-3
        self.block_weights = np.ones(len(b) // 2)
        self.rows, self.lower, self.upper = rows, lower, upper
        self.cm = np.zeros((0, self.size)) if c is None else c
        self.cd = np.zeros(0) if d is None else d
        self.equalities = len(self.cd)
        self.prior = prior

    def residuals(self, x):
        return (self.a @ x - self.b).reshape(-1, 2), self.cm @ x - self.cd

    def jacobians(self, x):
        res, c = self.residuals(x)
        return res, self.a.reshape(-1, 2, self.size), c, self.cm.copy()


def random_problem(rng, k=6, blocks=8):
    a = rng.normal(size=(2 * blocks, k))
    b = rng.normal(size=2 * blocks)
    return a, b


def qrqp(h, g, a, lba, uba):
    """CasADi's qrqp (not the solver's DAQP) on min 1/2 x'Hx + g'x, lba <= A x <= uba."""
    solver = ca.conic(
        "ref",
        "qrqp",
        {"h": ca.Sparsity.dense(*h.shape), "a": ca.Sparsity.dense(*a.shape)},
        {"print_iter": False, "print_header": False, "print_info": False},
    )
    return np.array(solver(h=h, g=g, a=a, lba=lba, uba=uba)["x"]).ravel()


def test_box_bounded_least_squares_matches_scipy_lsq_linear():
    rng = np.random.default_rng(0)
    a, b = random_problem(rng)
    k = a.shape[1]
    lo, hi = np.full(k, -0.2), np.full(k, 0.3)
    ref = lsq_linear(a, b, bounds=(lo, hi), tol=1e-14, method="bvls").x
    assert np.sum((ref <= lo + 1e-9) | (ref >= hi - 1e-9)) >= 2  # the bounds are active
    out = GaussNewton(GaussNewtonOptions(tol=1e-12)).solve(
        Linear(a, b, np.eye(k), lo, hi), np.zeros(k)
    )
    assert out.status == "converged"
    np.testing.assert_allclose(out.x, ref, atol=1e-7)


def test_equality_rows_and_prior_match_an_independent_qp():
    """With linear residuals the problem is a QP: CasADi's qrqp solves it directly."""
    rng = np.random.default_rng(1)
    a, b = random_problem(rng)
    k = a.shape[1]
    rows = rng.normal(size=(5, k))
    lower, upper = np.full(5, -0.4), np.full(5, 0.25)
    c, d = rng.normal(size=(2, k)), np.array([0.1, -0.2])
    prior = QuadraticPrior(mean=rng.normal(size=k), scale=np.full(k, 0.05))
    h = 2 * a.T @ a + np.diag(2 * prior.scale)
    g = -2 * a.T @ b - 2 * prior.scale * prior.mean
    ref = qrqp(h, g, np.vstack([c, rows]), np.r_[d, lower], np.r_[d, upper])
    assert np.sum(np.abs(rows @ ref - np.clip(rows @ ref, lower + 1e-9, upper - 1e-9)) > 0) >= 1
    problem = Linear(a, b, rows, lower, upper, c, d, prior)
    out = GaussNewton(GaussNewtonOptions(tol=1e-12)).solve(problem, np.zeros(k))
    assert out.status == "converged"
    np.testing.assert_allclose(out.x, ref, atol=1e-7)
    np.testing.assert_allclose(c @ out.x, d, atol=1e-9)
    assert np.all(rows @ out.x >= lower - 1e-9) and np.all(rows @ out.x <= upper + 1e-9)


def test_norm_loss_matches_scipy_on_a_geometric_median():
    """sum_j sqrt(|x - p_j|^2 + eps^2) over a box: the IRLS Gauss-Newton against SLSQP."""
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(7, 2))
    a, b = np.tile(np.eye(2), (7, 1)), pts.ravel()
    problem = Linear(a, b, np.eye(2), np.full(2, -5.0), np.full(2, 5.0), loss="norm")
    out = GaussNewton(GaussNewtonOptions(tol=1e-12)).solve(problem, np.zeros(2))
    assert out.status in CONVERGED

    def f(x):
        return np.sum(np.sqrt(np.sum((x - pts) ** 2, axis=1) + problem.eps**2))

    ref = minimize(f, pts.mean(axis=0), method="BFGS", options={"gtol": 1e-12}).x
    # the sum of distances is flat near its minimum (GN's stationarity test is on the
    # predicted decrease): the costs agree to ~1e-10 relative, the points to ~3e-5
    assert problem.objective(out.x)[0] == pytest.approx(f(ref), rel=1e-9)
    np.testing.assert_allclose(out.x, ref, atol=1e-4)


def test_the_distances_own_curvature_ends_the_reweightings_slow_tail():
    """Near the geometric median the reweighting converges linearly; with the distances'
    own curvature (``full_from``) the solver stops at the same point in fewer iterations,
    and a tighter one: its predicted decrease is the true one."""
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(30, 2))
    a, b = np.tile(np.eye(2), (30, 1)), pts.ravel()
    problem = Linear(a, b, np.eye(2), np.full(2, -5.0), np.full(2, 5.0), loss="norm")

    def f(x):
        return np.sum(np.sqrt(np.sum((x - pts) ** 2, axis=1) + problem.eps**2))

    ref = minimize(f, pts.mean(axis=0), method="BFGS", options={"gtol": 1e-12}).x
    runs = {
        v: GaussNewton(GaussNewtonOptions(tol=1e-10, full_from=v)).solve(problem, np.zeros(2))
        for v in (0.0, 1e-2)
    }
    assert all(out.status == "converged" for out in runs.values())
    assert runs[1e-2].iterations < runs[0.0].iterations
    gaps = {v: f(out.x) - f(ref) for v, out in runs.items()}
    assert gaps[1e-2] <= gaps[0.0] + 1e-12 * f(ref)
    np.testing.assert_allclose(runs[1e-2].x, ref, atol=1e-5)


def test_the_model_is_the_gauss_newton_of_the_residuals():
    rng = np.random.default_rng(3)
    a, b = random_problem(rng)
    k = a.shape[1]
    prior = QuadraticPrior(mean=rng.normal(size=k), scale=np.full(k, 0.1))
    problem = Linear(a, b, np.eye(k), -np.ones(k), np.ones(k), prior=prior)
    x = rng.normal(size=k)
    m = gauss_newton_model(problem, x)
    np.testing.assert_allclose(m.hess, 2 * a.T @ a + np.diag(2 * prior.scale), rtol=1e-12)
    expected = 2 * a.T @ (a @ x - b) + 2 * prior.scale * (x - prior.mean)
    np.testing.assert_allclose(m.grad, expected, rtol=1e-12, atol=1e-12)
    assert m.cost == pytest.approx(np.sum((a @ x - b) ** 2) + prior.value(x), rel=1e-12)


def test_a_problem_that_gives_its_model_is_solved_from_it():
    """A problem's own model (here the closed form) replaces the Jacobians' assembly."""
    rng = np.random.default_rng(7)
    a, b = random_problem(rng)
    k = a.shape[1]
    c, d = rng.normal(size=(1, k)), np.array([0.2])
    prior = QuadraticPrior(mean=rng.normal(size=k), scale=np.full(k, 0.05))
    args = (a, b, np.eye(k), -np.ones(k), np.ones(k), c, d, prior)

    class OwnModel(Linear):
        calls = 0

        def model(self, x):
            OwnModel.calls += 1
            r = a @ x - b
            hess = 2 * a.T @ a + np.diag(2 * prior.scale)
            grad = 2 * a.T @ r + prior.gradient(x)
            return Model(r @ r + prior.value(x), c @ x - d, hess, grad, c)

        def jacobians(self, x):
            raise AssertionError("the solver asked for the Jacobians")

    solver = GaussNewton(GaussNewtonOptions(tol=1e-12))
    out = solver.solve(OwnModel(*args), np.zeros(k))
    ref = solver.solve(Linear(*args), np.zeros(k))
    assert OwnModel.calls >= out.iterations >= 1
    assert out.status == ref.status == "converged"
    np.testing.assert_allclose(out.x, ref.x, rtol=0, atol=1e-12)


def test_steps_out_of_reach_of_every_row_skip_the_row_checks_with_the_same_answers(monkeypatch):
    """Far from the rows a step is the equations' KKT step alone (no row can be reached):
    the same iterates, bit for bit, as with every step checked against every row."""
    from primopt.solvers.qp import BoundedQP

    rng = np.random.default_rng(8)
    # a geometric median: IRLS from next to the lone point creeps towards the cluster, across
    # rows it meets only after a few steps (one of them binding: x_0 <= 1.5)
    pts = np.vstack([[0.0, 0.0], rng.normal(size=(8, 2)) * 0.3 + [3.0, 0.0]])
    a, b = np.tile(np.eye(2), (9, 1)), pts.ravel()
    rows = np.vstack([[1.0, 0.0], rng.normal(size=(30, 2))])
    upper = np.r_[1.5, np.full(30, 50.0)]
    c, d = np.array([[1.0, -1.0]]), np.array([0.0])
    problems = [
        Linear(a, b, rows, -upper, upper, *eq, loss=loss)
        for eq in ((), (c, d))
        for loss in ("norm", "squared")
    ]
    solver = GaussNewton(GaussNewtonOptions(tol=1e-10))
    quick = BoundedQP.equality_step
    used = []

    def counted(self, *args):
        used.append(1)
        return quick(self, *args)

    monkeypatch.setattr(BoundedQP, "equality_step", counted)
    fast = [solver.solve(p, np.array([0.01, 0.0]), trace=True) for p in problems]
    assert used  # the fast path was taken
    monkeypatch.setattr(BoundedQP, "equality_step", lambda self, *args: None)
    checked = [solver.solve(p, np.array([0.01, 0.0]), trace=True) for p in problems]
    for p, f, r in zip(problems, fast, checked, strict=True):
        assert f.status == r.status and f.status in CONVERGED
        assert np.array_equal(f.x, r.x) and len(f.trace) == len(r.trace)
        np.testing.assert_array_equal(  # NaN |d| where no step was computed: equal too
            [(i.cost, i.constraint, i.step, i.mu, i.accepted) for i in f.trace],
            [(i.cost, i.constraint, i.step, i.mu, i.accepted) for i in r.trace],
        )
        ax = p.rows @ f.x
        assert np.all(ax >= p.lower - 1e-9) and np.all(ax <= p.upper + 1e-9)
    assert fast[0].x[0] == pytest.approx(1.5, abs=1e-8)  # the binding row was pressed


class Sphere(ResidualProblem):
    """min |x|^2 on the sphere |x - p| = R: x* = p (1 - R / |p|), multiplier (|p| - R) / R."""

    def __init__(self, p, radius, rows=None, lower=None, upper=None):
        self.p, self.radius, self.size = p, radius, len(p)
        self.loss, self.block_weights, self.equalities = "squared", np.ones(len(p) // 2), 1
        self.rows = np.eye(self.size) if rows is None else rows
        self.lower = np.full(len(self.rows), -100.0) if lower is None else lower
        self.upper = np.full(len(self.rows), 100.0) if upper is None else upper

    def residuals(self, x):
        return x.reshape(-1, 2), np.array([(x - self.p) @ (x - self.p) - self.radius**2])

    def jacobians(self, x):
        res, c = self.residuals(x)
        return res, np.eye(self.size).reshape(-1, 2, self.size), c, 2.0 * (x - self.p)[None, :]


def test_the_equations_curvature_ends_the_slide_along_a_curved_equation():
    """A large multiplier on a curved equation (about 13 here) and Gauss-Newton's Hessian,
    which leaves its curvature out, slide along it at a linear rate; the secant estimate of
    that curvature (``secant``) reaches the closed-form optimum tighter in fewer iterations."""
    p = np.array([9.0, -6.0, 7.5, 4.5])
    problem = Sphere(p, 1.0)
    ref = p * (1.0 - 1.0 / np.linalg.norm(p))
    x0 = 0.1 * p - np.array([0.0, 0.0, 0.0, 1.0])
    runs = {
        on: GaussNewton(GaussNewtonOptions(tol=1e-12, secant=on)).solve(problem, x0)
        for on in (False, True)
    }
    assert all(out.status == "converged" for out in runs.values())
    assert 2 * runs[True].iterations < runs[False].iterations
    np.testing.assert_allclose(runs[True].x, ref, atol=1e-7)
    assert np.abs(runs[True].x - ref).max() < np.abs(runs[False].x - ref).max()


def test_a_start_outside_the_rows_enters_them_by_the_models_step():
    """A start outside its rows moves in by the model's QP step there (objective and
    equation linearised), not the least move: on the sphere problem with a row x_0 >= 2
    the entry lands nearer the optimum than the least move does, and the solve ends on
    the optimum inside the row (SLSQP's)."""
    p = np.array([6.0, -4.0, 5.0, 3.0])
    rows = np.vstack([np.eye(4), [1.0, 0.0, 0.0, 0.0]])
    lower, upper = np.r_[np.full(4, -100.0), 5.5], np.r_[np.full(4, 100.0), np.inf]
    problem = Sphere(p, 1.0, rows, lower, upper)
    x0 = np.array([0.0, 0.0, 0.0, 0.0])
    out = GaussNewton(GaussNewtonOptions(tol=1e-12)).solve(problem, x0, trace=True)
    assert out.status == "converged"

    def f(x):
        return x @ x

    sphere = {"type": "eq", "fun": lambda x: problem.residuals(x)[1]}
    row = {"type": "ineq", "fun": lambda x: x[0] - 5.5}
    ref = minimize(
        f,
        np.array([5.5, -3.0, 4.0, 2.0]),
        constraints=[sphere, row],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    ).x
    np.testing.assert_allclose(out.x, ref, atol=1e-6)
    least = x0.copy()
    least[0] = 5.5  # the least move inside the row
    first = out.trace[0]
    assert first.constraint < np.abs(problem.residuals(least)[1]).max()


def test_rows_that_admit_no_point_are_reported():
    rng = np.random.default_rng(4)
    a, b = random_problem(rng, k=3)
    rows = np.array([[1.0, 0, 0], [-1.0, 0, 0]])  # x0 >= 1 and x0 <= -1
    out = GaussNewton().solve(
        Linear(a, b, rows, np.array([1.0, 1.0]), np.full(2, np.inf)), np.zeros(3)
    )
    assert out.status == "limits_infeasible" and out.iterations == 0


def test_unreachable_equations_end_at_the_closest_point_inside_the_rows():
    rng = np.random.default_rng(5)
    a, b = random_problem(rng, k=3)
    c, d = np.array([[1.0, 0.0, 0.0]]), np.array([5.0])  # x0 = 5, but x0 <= 1
    problem = Linear(a, b, np.eye(3), -np.ones(3), np.ones(3), c, d)
    out = GaussNewton().solve(problem, np.zeros(3))
    assert out.status == "converged_elastic"
    assert out.x[0] == pytest.approx(1.0, abs=1e-6)


def test_the_callback_reports_every_iteration_and_the_trace_keeps_them():
    rng = np.random.default_rng(6)
    pts = rng.normal(size=(9, 2))
    a, b = np.tile(np.eye(2), (9, 1)), pts.ravel()
    c, d = np.array([[1.0, 1.0]]), np.array([0.3])
    problem = Linear(a, b, np.eye(2), np.full(2, -5.0), np.full(2, 5.0), c, d, loss="norm")
    seen, stream = [], io.StringIO()
    log = SolverLog(stream)

    def callback(it):
        seen.append(it)
        log(it)

    solver = GaussNewton(GaussNewtonOptions(tol=1e-10))
    out = solver.solve(problem, np.array([2.0, -1.0]), callback=callback, trace=True)
    assert out.status == "converged"
    assert out.trace == seen and len(seen) == out.iterations >= 2
    assert [it.iteration for it in seen] == list(range(1, out.iterations + 1))
    # the first iterate is the start: its cost and |c| are the problem's there
    f0, c0 = problem.objective(np.array([2.0, -1.0]))
    assert seen[0].cost == pytest.approx(f0) and seen[0].constraint == pytest.approx(abs(c0[0]))
    assert seen[-1].constraint <= 1e-9
    lines = stream.getvalue().splitlines()
    assert lines[0] == SolverLog.HEADER and len(lines) == out.iterations + 1
    # without a callback or trace the same answer and an empty trace
    plain = solver.solve(problem, np.array([2.0, -1.0]))
    assert plain.trace == [] and np.array_equal(plain.x, out.x)
