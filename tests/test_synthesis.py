"""The reaching OCP: solutions checked against independent references.

Two tasks of the ``small`` grid from the rest posture (movements 1 and 2 of the ``pairs`` plan:
0.336 m up and a little to the robot's left, and 0.227 m up and to its right) are solved once
per transcription at the paper's J = 100 samples with the default muscles: trapezoidal on 99
intervals and Hermite-Simpson on 33. The references are a pinocchio model built here from the
URDF (not ArmModel's), the muscle filter and the command interpolants written out here, and
scipy's integrator and quadratures.
"""

import os
import time
import warnings
from dataclasses import replace
from functools import cached_property

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import HRP2_URDF
from scipy.integrate import simpson, solve_ivp

from primopt import codegen
from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.movement import CONVERGED_STATUSES, Movement, Task
from primopt.synthesis.muscle import MuscleParams
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig, Synthesizer
from primopt.tasks.grids import REST_POSTURE, grid
from primopt.tasks.sequence import make_plan

SAMPLES = 100
MOVEMENTS = (1, 2)  # of the "pairs" plan of the small grid: rest -> point 1, rest -> point 2
SCHEMES = {
    "trapezoidal": OCPSettings(samples=SAMPLES),
    "hermite-simpson": OCPSettings(samples=SAMPLES, scheme="hermite-simpson"),
}


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return SynthesisConfig().arm()


@pytest.fixture(scope="module")
def muscles(arm) -> MuscleParams:
    return SynthesisConfig().resolved_muscles(arm)


@pytest.fixture(scope="module", params=SCHEMES)
def synth(request, arm, muscles) -> Synthesizer:
    return Synthesizer(arm, muscles, SCHEMES[request.param])


@pytest.fixture(scope="module")
def ref() -> pin.Model:
    model = pin.buildModelFromUrdf(str(HRP2_URDF))
    model.gravity = pin.Motion.Zero()
    return model


def plan_task(i: int) -> Task:
    return make_plan(grid("small"), "pairs", REST_POSTURE).task(i, REST_POSTURE)


@pytest.fixture(scope="module", params=MOVEMENTS, ids=lambda i: f"movement{i}")
def solved(request, synth) -> tuple[Task, Movement, np.ndarray]:
    task = plan_task(request.param)
    movement, w = synth.solve(task)
    return task, movement, w


def hand(ref: pin.Model, q: np.ndarray) -> np.ndarray:
    data, tip = ref.createData(), ref.getFrameId("palm")
    out = []
    for qk in np.atleast_2d(q):
        pin.framesForwardKinematics(ref, data, qk)
        out.append(data.oMf[tip].translation.copy())
    return np.array(out)


def points(synth: Synthesizer, task: Task) -> np.ndarray:
    """Times of the collocation points (nodes, and midpoints for Hermite-Simpson), s."""
    return np.linspace(0.0, task.duration, synth.layout.nodes)


def quadrature(synth: Synthesizer, task: Task, values: np.ndarray) -> float:
    """The scheme's integral over [0, T] of ``values`` given at the collocation points."""
    rule = np.trapezoid if synth.settings.scheme == "trapezoidal" else simpson
    return float(rule(values, points(synth, task)))


def linear(t: np.ndarray, u: np.ndarray):
    """u(t), linear between samples ``u`` at times ``t``."""
    return lambda time: np.array([np.interp(time, t, col) for col in u.T])


def scheme_commands(synth: Synthesizer, task: Task, w: np.ndarray):
    """u(t) as the transcription assumes: linear between trapezoidal nodes, quadratic through
    node, midpoint and node values on each Hermite-Simpson interval."""
    u = synth.layout.split(w)["u"]
    if synth.settings.scheme == "trapezoidal":
        return linear(points(synth, task), u)
    h = task.duration / synth.settings.intervals

    def command(t: float) -> np.ndarray:
        k = min(int(t / h), synth.settings.intervals - 1)
        s = t / h - k
        a, m, c = u[2 * k], u[2 * k + 1], u[2 * k + 2]
        return a + s * (-3 * a + 4 * m - c) + s**2 * (2 * a - 4 * m + 2 * c)

    return command


def resimulate(ref: pin.Model, muscles: MuscleParams, m: Movement, command=None) -> np.ndarray:
    """Open-loop replay of the commands of ``m``: states (J, 4n) at the sample times.

    Forward dynamics by pin.aba, muscle filters written out here, u(t) by ``command``
    (default: linear between the samples of ``m``), from the start state of ``m``.
    """
    n, data = ref.nq, ref.createData()
    b = muscles.torque_matrix()
    te, ta = muscles.te, muscles.ta
    command = command or linear(m.t, m.u)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        q, qd, f, fd = x[:n], x[n : 2 * n], x[2 * n : 4 * n], x[4 * n :]
        u = command(t)
        qdd = pin.aba(ref, data, q, qd, b @ f - ref.damping * qd)  # aba has no damping
        fdd = (u - f - (te + ta) * fd) / (te * ta)
        return np.concatenate([qd, qdd, fd, fdd])

    x0 = np.concatenate([m.q[0], m.qd[0], m.force[0], np.zeros(2 * n)])
    sol = solve_ivp(rhs, (0.0, m.t[-1]), x0, t_eval=m.t, rtol=1e-8, atol=1e-10)
    assert sol.success
    return sol.y.T


# ------------------------------------------------------------------------------ the solution


def test_converged_on_target(solved, ref):
    task, m, _ = solved
    assert m.converged and m.status == "Solve_Succeeded"
    assert m.final_error_m <= 1e-4
    np.testing.assert_allclose(m.t, np.linspace(0.0, task.duration, SAMPLES))
    assert m.q.shape == m.qd.shape == (SAMPLES, 6)
    assert m.u.shape == m.force.shape == (SAMPLES, 12)
    np.testing.assert_allclose(m.hand, hand(ref, m.q), atol=1e-12)
    assert np.linalg.norm(hand(ref, m.q[-1])[0] - task.target) <= 1e-4
    np.testing.assert_allclose(m.q[0], task.q0, rtol=0, atol=1e-15)  # an equality constraint


def test_at_rest_at_both_ends(solved, synth, muscles):
    _, m, w = solved
    raw = synth.layout.split(w)
    # start: q' = 0, muscles at rest (T = T' = 0) (docs/method.md); the command is free at
    # t = 0 and jumps there: T'' = u / (te ta) pulls the forces off zero at once (measured
    # largest u(0): 4.05 and 2.22, Hermite-Simpson 4.08 and 2.24)
    np.testing.assert_array_equal(m.qd[0], 0.0)
    np.testing.assert_array_equal(m.force[0], 0.0)
    np.testing.assert_array_equal(raw["Fd"][0], 0.0)
    assert m.u[0].max() > 1.0
    # end: q' = q'' = 0, T' = T'' = 0
    assert np.abs(m.qd[-1]).max() <= 1e-9
    assert np.abs(raw["qdd"][-1]).max() <= 1e-9
    assert np.abs(raw["Fd"][-1]).max() <= 1e-9
    # consequences visible in the samples alone: T'' = T' = 0 means u = T (filter at steady
    # state), and q'' = 0 without gravity means no net torque (agonist and antagonist balance)
    np.testing.assert_allclose(m.u[-1], m.force[-1], atol=1e-9)
    np.testing.assert_allclose(muscles.torque_matrix() @ m.force[-1], 0.0, atol=1e-9)
    assert m.u.min() >= -1e-9


def test_joint_limits_hold_at_every_sample(solved, ref):
    _, m, _ = solved
    assert np.all(m.q >= ref.lowerPositionLimit - 1e-9)
    assert np.all(m.q <= ref.upperPositionLimit + 1e-9)


def test_cost_is_the_quadrature_of_the_squared_commands(solved, synth):
    task, m, w = solved
    u = synth.layout.split(w)["u"]
    cost = quadrature(synth, task, np.sum(u**2, axis=1))
    assert m.cost == pytest.approx(cost, rel=1e-12)
    assert m.cost > 0
    if synth.settings.scheme == "trapezoidal":  # the collocation nodes are the samples
        assert m.cost == pytest.approx(np.trapezoid(np.sum(m.u**2, axis=1), m.t), rel=1e-12)


def test_samples_follow_the_scheme(solved, synth):
    task, m, w = solved
    raw = synth.layout.split(w)
    if synth.settings.scheme == "trapezoidal":
        np.testing.assert_array_equal(m.u, raw["u"])
        return
    # N = 33 intervals for J = 100: every third sample is a node (every other point)
    assert synth.settings.intervals == 33 and synth.layout.nodes == 67
    for key, field in (("q", "q"), ("qd", "qd"), ("F", "force"), ("u", "u")):
        np.testing.assert_allclose(getattr(m, field)[::3], raw[key][::2], rtol=0, atol=1e-12)
    # between nodes: the commands are the clipped quadratics of the transcription
    command = scheme_commands(synth, task, w)
    expected = np.maximum([command(t) for t in m.t], 0.0)
    np.testing.assert_allclose(m.u, expected, rtol=0, atol=1e-9)


def test_inverse_dynamics_hold_at_every_collocation_point(solved, synth, ref, muscles):
    _, _, w = solved
    raw, data = synth.layout.split(w), ref.createData()
    points_ = zip(raw["q"], raw["qd"], raw["qdd"], strict=True)
    tau = np.array([pin.rnea(ref, data, *x) + ref.damping * x[1] for x in points_])
    np.testing.assert_allclose(tau, raw["F"] @ muscles.torque_matrix().T, rtol=0, atol=1e-8)


def test_inverse_dynamics_hold_at_the_samples(solved, ref, muscles):
    _, m, _ = solved
    data = ref.createData()
    qdd = np.gradient(m.qd, m.t, axis=0, edge_order=2)
    tau = np.array([pin.rnea(ref, data, *s) for s in zip(m.q, m.qd, qdd, strict=True)])
    tau += ref.damping * m.qd  # the URDF's viscous damping, which pin.rnea leaves out
    muscle_tau = m.force @ muscles.torque_matrix().T
    # q'' by finite differences of the sampled q' (h = 10.1 ms) is off by O(h^2 q'''') in the
    # interior and O(h^2) one-sided at the two ends; the muscle forces change on the 30-40 ms
    # scale of the filters, so q'' does too. Measured with J = 100: largest gap 1.1e-2 N*m for
    # torques up to 0.73 N*m (movement 1), 6.1e-3 for 0.41 (movement 2), i.e. <= 1.5 %
    # (Hermite-Simpson: 1.3e-2 and 7.3e-3, 1.8 %). A wrong sign or a missing Coriolis term
    # would give gaps of the size of the torques themselves.
    scale = np.abs(muscle_tau).max()
    assert np.abs(tau - muscle_tau).max() <= 0.04 * scale


@pytest.mark.slow
def test_open_loop_replay_by_an_independent_integrator(solved, synth, ref, muscles):
    task, m, w = solved
    x = resimulate(ref, muscles, m, scheme_commands(synth, task, w))
    q, qd, force = x[:, :6], x[:, 6:12], x[:, 12:24]
    final_gap = np.linalg.norm(hand(ref, q[-1])[0] - m.hand[-1])
    path_gap = np.linalg.norm(hand(ref, q) - m.hand, axis=1).max()
    joint_gap = np.abs(q - m.q).max()
    # Measured with J = 100 (1 s, 0.34 m and 0.23 m movements), trapezoidal / Hermite-Simpson:
    # final hand gap 0.0088 and 0.0072 / 0.0049 and 0.0033 mm, largest hand gap on the path
    # 0.036 and 0.023 / 0.0049 and 0.0033 mm, joint gap <= 2.6e-4 / 4.6e-5 rad, final speed
    # <= 3.3e-3 / 2.0e-3 rad/s, force gap <= 0.5 / 0.5 % of the largest force. Bounds: ~4x the
    # worst measured. For scale, re-solving with a transcription error gives: no
    # Coriolis/centrifugal terms ~110 mm (test_replay_detects_a_transcription_without_coriolis_
    # terms), one gain 5 % off 5-13 mm, te 30 -> 35 ms 0.2-2.2 mm (undamped arm; these two
    # measured with u(0) = 0 imposed).
    assert final_gap < 0.05e-3
    assert path_gap < 0.15e-3
    assert joint_gap < 1e-3
    assert np.abs(qd[-1]).max() < 0.02
    assert np.abs(force - m.force).max() < 0.03 * np.abs(m.force).max()
    if synth.settings.scheme == "hermite-simpson":
        # The stored samples, linearly interpolated, are another command, close to the
        # scheme's now that u(0) is free (with u(0) = 0 imposed the optimum jumped from 0 to ~6
        # within the first half-interval, which samples 10 ms apart could not follow: the hand
        # missed by 2.9 and 1.5 mm, bound 10 mm). Measured: 0.0055 and 0.011 mm (trapezoidal: the
        # samples are the nodes, the replay above).
        x = resimulate(ref, muscles, m)
        assert np.linalg.norm(hand(ref, x[-1, :6])[0] - m.hand[-1]) < 0.05e-3


class _NoCoriolisArm(ArmModel):
    """A deliberately wrong arm for the transcription: tau = M(q) q'' only."""

    @cached_property
    def inverse_dynamics(self) -> ca.Function:
        q, qd, qdd = (ca.SX.sym(s, self.n) for s in ("q", "qd", "qdd"))
        return ca.Function("inverse_dynamics", [q, qd, qdd], [self.mass_matrix(q) @ qdd])


@pytest.mark.slow
def test_replay_detects_a_transcription_without_coriolis_terms(muscles, ref):
    wrong = _NoCoriolisArm(HRP2_URDF, "palm")
    m, _ = Synthesizer(wrong, muscles, OCPSettings(samples=30)).solve(plan_task(2))
    assert m.converged  # the wrong problem is solved fine...
    x = resimulate(ref, muscles, m)
    gap = np.linalg.norm(hand(ref, x[-1, :6])[0] - m.hand[-1])
    assert gap > 0.01  # ...but the real arm misses by centimetres (measured 114 mm)


# ------------------------------------------------------------------------------ optimality


@pytest.mark.slow
def test_perturbed_warm_start_converges_to_the_same_cost(solved, synth, arm):
    task, m, w = solved
    parts = {k: v.copy() for k, v in synth.layout.split(w).items()}
    bump = np.sin(np.pi * np.linspace(0.0, 1.0, synth.layout.nodes))[:, None] ** 2
    parts["u"] = parts["u"] * (1.0 + 0.3 * bump)  # commands 30 % stronger mid-movement
    parts["q"] = np.clip(parts["q"] + 0.03 * bump, arm.lower, arm.upper)
    warm = synth.layout.join(parts)
    again, _ = synth.solve(task, warm=warm)
    assert again.converged
    # measured: relative cost differences 1.8e-7 and 7.8e-9 (Hermite-Simpson 1.7e-10, 5.1e-10)
    assert again.cost == pytest.approx(m.cost, rel=1e-6)


def test_optimal_cost_is_below_the_initial_guess(solved, synth):
    task, m, _ = solved
    guess = synth.layout.split(synth.initial_guess(task))
    guess_cost = quadrature(synth, task, np.sum(guess["u"] ** 2, axis=1))
    # Measured: 8.01 vs 5.25 (movement 1), 4.02 vs 2.38 (movement 2), both schemes alike. A
    # weak check only: the guess (minimum-jerk path, commands by inverting the filter, clipped
    # at 0) is far from feasible (largest NLP constraint residual ~1e3, and T' != 0 at the
    # start).
    assert m.cost < guess_cost


@pytest.mark.slow
def test_solving_again_gives_identical_results(synth):
    task = plan_task(2)
    first, w1 = synth.solve(task)
    synth.solve(plan_task(1))  # a solve in between leaves no state behind
    second, w2 = synth.solve(task)
    np.testing.assert_array_equal(w1, w2)
    assert first.cost == second.cost and first.iterations == second.iterations
    for key in ("q", "qd", "u", "force", "hand"):
        np.testing.assert_array_equal(getattr(first, key), getattr(second, key))


# ------------------------------------------------------------------------------ bad input


def test_start_posture_outside_the_limits(synth):
    q0 = REST_POSTURE.copy()
    q0[3] = 0.2  # elbow hyper-extended: its range is [-2.39, 0] rad
    with pytest.raises(InputError, match="R_ELBOW_P"):
        synth.solve(Task(q0=q0, target=[0.35, -0.15, -0.08]))


def test_start_posture_of_the_wrong_length(synth):
    with pytest.raises(InputError, match="q0"):
        synth.solve(Task(q0=np.zeros(5), target=[0.35, -0.15, -0.08]))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_target(bad):
    with pytest.raises(InputError, match="target"):
        Task(q0=REST_POSTURE, target=[0.35, bad, -0.08])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"scheme": "simpson"}, "scheme"),
        ({"n_intervals": 0}, "n_intervals"),
        ({"n_intervals": 33.0, "scheme": "hermite-simpson"}, "n_intervals"),
        ({"n_intervals": 50}, "n_intervals"),  # trapezoidal: a multiple of J - 1 = 99
        ({"refine": 2, "scheme": "hermite-simpson"}, "refine"),
        ({"refine": 2, "n_intervals": 198}, "refine"),
    ],
)
def test_settings_refuse_a_bad_transcription(kwargs, name):
    with pytest.raises(InputError, match=name):
        OCPSettings(**kwargs)


def test_settings_resolve_the_number_of_intervals():
    assert OCPSettings().intervals == 99 and OCPSettings(refine=2).intervals == 198
    assert OCPSettings(n_intervals=198).points == 199
    hs = OCPSettings(scheme="hermite-simpson")
    assert (hs.intervals, hs.points) == (33, 67)
    assert OCPSettings(samples=30, scheme="hermite-simpson", n_intervals=25).points == 51
    assert hs.to_dict()["scheme"] == "hermite-simpson" and hs.to_dict()["n_intervals"] is None


def test_muscles_must_match_the_arm(arm):
    with pytest.raises(InputError, match="gains"):
        Synthesizer(arm, MuscleParams())  # unresolved gains
    with pytest.raises(InputError, match="gains"):
        Synthesizer(arm, MuscleParams(gains=(1.0, 1.0)))


@pytest.mark.slow
def test_unreachable_target_returns_a_failed_movement(arm, muscles):
    synth = Synthesizer(arm, muscles, OCPSettings(samples=30, max_iter=200))
    task = Task(q0=REST_POSTURE, target=[2.0, 0.0, 0.0])  # 1.4 m beyond a 0.6 m arm
    m, w = synth.solve(task)  # no exception
    # measured: Infeasible_Problem_Detected after 62 iterations, 0.5-2 s here depending on load
    assert not m.converged and m.status not in CONVERGED_STATUSES
    assert m.iterations <= 200
    assert m.final_error_m > 1.0
    assert m.solve_s < 60.0
    assert np.all(np.isfinite(w))


# ------------------------------------------------------------------------------ compiled NLP

SMALL = {  # J = 15: the compile takes the same ~8 s wall at any size, the solves are quick
    "trapezoidal": OCPSettings(samples=15),
    "hermite-simpson": OCPSettings(samples=15, scheme="hermite-simpson"),
}


@pytest.mark.slow
@pytest.mark.parametrize("scheme", SMALL)
def test_compiled_nlp_gives_identical_iterates(scheme, arm, muscles, tmp_path, monkeypatch):
    monkeypatch.setenv("PRIMOPT_CACHE", str(tmp_path))  # cold, private cache
    settings = SMALL[scheme]
    plain = Synthesizer(arm, muscles, settings)
    start = time.perf_counter()
    compiled = Synthesizer(arm, muscles, replace(settings, compile=True))
    compile_s = time.perf_counter() - start
    assert plain.compiled is None and compiled.compiled is not None
    assert os.path.dirname(compiled.compiled) == str(tmp_path)
    name = os.path.basename(compiled.compiled)
    assert sorted(os.listdir(tmp_path)) == [name, f"{name}.sha256"]  # no debris
    # measured: 8-12 s wall on 2 loaded cores (parallel gcc -O1 per function)
    assert compile_s < 120.0
    for i in MOVEMENTS:
        (m1, w1), (m2, w2) = plain.solve(plan_task(i)), compiled.solve(plan_task(i))
        assert m1.converged and m2.converged
        assert m1.iterations == m2.iterations
        # the same operations in C as in CasADi's virtual machine: measured bit-identical
        np.testing.assert_allclose(w2, w1, rtol=0, atol=1e-12)
        assert m2.cost == pytest.approx(m1.cost, rel=1e-13)
    # a second build (another worker, another process) loads the cached library
    start = time.perf_counter()
    again = Synthesizer(arm, muscles, replace(settings, compile=True, max_iter=500))
    assert again.compiled == compiled.compiled  # Ipopt options are not part of the key
    assert time.perf_counter() - start < 5.0
    assert os.path.basename(again.compiled) == f"reach_ocp_{plain.key}.so"
    assert Synthesizer(arm, muscles, replace(settings, samples=18)).key != plain.key


def test_without_gcc_the_nlp_is_solved_uncompiled(arm, muscles, tmp_path, monkeypatch):
    monkeypatch.setenv("PRIMOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    monkeypatch.setattr(codegen, "_warned", set())
    settings = OCPSettings(samples=15, compile=True)
    with pytest.warns(RuntimeWarning, match="gcc"):
        syn = Synthesizer(arm, muscles, settings)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once per process
        Synthesizer(arm, muscles, settings)
    assert syn.compiled is None and os.listdir(tmp_path) == []
    m, _ = syn.solve(plan_task(2))
    assert m.converged
    assert settings.to_dict()["compile"] is True


@pytest.fixture(scope="module")
def tracker(arm, muscles) -> Synthesizer:
    return Synthesizer(arm, muscles, SCHEMES["trapezoidal"], track_weight=1e6)


@pytest.mark.slow
def test_tracking_an_optimal_movement_gives_back_its_effort(arm, muscles, tracker):
    """The least effort that follows the optimum is the optimum's cost, and no other path's."""
    syn = Synthesizer(arm, muscles, SCHEMES["trapezoidal"])
    optimum, _ = syn.solve(plan_task(1))
    tracked, gap = tracker.track(optimum.q, optimum.task.duration)
    assert tracked.converged
    assert gap < 1e-6  # measured 5e-11 rad
    assert tracked.cost == pytest.approx(optimum.cost, rel=1e-5)  # measured 2e-11
    np.testing.assert_allclose(tracked.hand[-1], optimum.hand[-1], atol=1e-9)
    # a detour by 0.05 rad on every joint needs more effort (measured 2.3x, gap 5e-4 rad)
    bump = 0.05 * np.sin(np.linspace(0, np.pi, SAMPLES)) ** 2
    detour, gap = tracker.track(optimum.q + bump[:, None], optimum.task.duration)
    assert detour.converged and gap < 0.01
    assert detour.cost > 1.5 * optimum.cost


def test_tracking_refuses_bad_paths(tracker, arm, muscles):
    with pytest.raises(InputError, match="q_ref"):
        tracker.track(np.zeros((SAMPLES - 1, arm.n)))
    with pytest.raises(InputError, match="q_ref"):
        tracker.track(np.full((SAMPLES, arm.n), np.nan))
    with pytest.raises(InputError, match="track"):
        tracker.solve(plan_task(1))
    with pytest.raises(InputError, match="track_weight"):
        Synthesizer(arm, muscles, SCHEMES["trapezoidal"], track_weight=-1.0)
    with pytest.raises(InputError, match="track"):
        Synthesizer(arm, muscles, SCHEMES["trapezoidal"]).track(np.zeros((SAMPLES, arm.n)))


def test_soft_limit_depth_is_the_closed_form_ramp():
    arm = ArmModel.bundled()
    syn = Synthesizer(arm, SynthesisConfig().resolved_muscles(arm), OCPSettings(samples=5))
    q = np.random.default_rng(4).uniform(arm.lower - 0.05, arm.upper + 0.05, (7, arm.n)).T
    depth = np.array(syn._limit_depth(ca.DM(q)))
    zone = np.minimum(0.15, (arm.upper - arm.lower) / 4)[:, None]
    lo, hi = arm.lower[:, None] + zone, arm.upper[:, None] - zone
    expected = (np.maximum(0, lo - q) + np.maximum(0, q - hi)) / zone
    np.testing.assert_allclose(depth, expected, atol=1e-12)
    assert np.all(depth[(q > lo) & (q < hi)] == 0)


@pytest.mark.slow
def test_soft_limits_keep_a_movement_off_the_limit_it_touched():
    from primopt.metrics import joint_limit_contact
    from primopt.tasks.grids import grid
    from primopt.tasks.sequence import make_plan

    arm = ArmModel.bundled()
    muscles = SynthesisConfig().resolved_muscles(arm)
    plan = make_plan(grid("small"), "pairs", arm.rest_posture)
    plain = Synthesizer(arm, muscles, OCPSettings(samples=30))
    soft = Synthesizer(arm, muscles, OCPSettings(samples=30, soft_limits=3.0))
    first, _ = plain.solve(plan.task(0, arm.rest_posture))
    task = plan.task(5, first.q[-1])  # point 0 -> point 2: presses on the shoulder roll limit
    a, _ = plain.solve(task)
    b, _ = soft.solve(task)
    assert a.converged and b.converged and b.final_error_m < 1e-4
    assert joint_limit_contact(a.q, arm.lower, arm.upper)
    assert not joint_limit_contact(b.q, arm.lower, arm.upper)
    # b's cost is its effort alone, which the plain optimum minimises: never lower
    assert b.cost >= a.cost * (1 - 1e-6)
    assert b.cost <= 1.5 * a.cost


@pytest.mark.parametrize("scheme", ["trapezoidal", "hermite-simpson"])
def test_the_symbolic_samples_are_the_stored_ones(scheme):
    """The samples the spline rows see (CasADi) are the movement's stored samples (numpy)."""
    from primopt.synthesis.ocp import synthesizer

    settings = OCPSettings(samples=8, scheme=scheme, refine=1 if scheme != "trapezoidal" else 2)
    synth = synthesizer(SynthesisConfig(settings=settings))
    w, duration = np.random.default_rng(3).normal(size=synth.layout.size), 0.9
    stored = synth._samples(w, duration)[0]
    parts = {key: ca.DM(value.T) for key, value in synth.layout.split(w).items()}
    symbolic = np.array(synth._sample_angles(parts, duration / settings.intervals)).T
    assert np.abs(stored).max() > 0.1 and stored.shape == (8, synth.arm.n)
    np.testing.assert_allclose(symbolic, stored, atol=1e-12)


def test_the_spline_limit_rows_keep_their_margin_unless_the_start_is_nearer():
    from primopt.synthesis.ocp import SPLINE_LIMIT_MARGIN, synthesizer

    synth = synthesizer(SynthesisConfig(settings=OCPSettings(samples=8, scheme="hermite-simpson")))
    arm = synth.arm
    q0 = (arm.lower + arm.upper) / 2
    q0[0], q0[1] = arm.lower[0], arm.upper[1] - SPLINE_LIMIT_MARGIN / 4
    lower, upper = synth._spline_limits(q0)
    np.testing.assert_allclose(lower[1:], arm.lower[1:] + SPLINE_LIMIT_MARGIN)
    np.testing.assert_allclose(
        upper[[0, *range(2, arm.n)]], arm.upper[[0, *range(2, arm.n)]] - SPLINE_LIMIT_MARGIN
    )
    assert lower[0] == arm.lower[0] and upper[1] == pytest.approx(q0[1], abs=1e-12)
