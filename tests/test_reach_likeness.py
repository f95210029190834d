"""The likeness report of reach answers, and the Ipopt fallback of a failed Gauss-Newton answer."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from clirun import primopt

from primopt.arm import ArmModel
from primopt.cli.reach import _warn_unlike
from primopt.database import read_database
from primopt.ik import reachable
from primopt.metrics import (
    end_speed_ratios,
    min_jerk,
    path_ratio,
    peak_speed_time,
    speed_peaks,
)
from primopt.primitives import extract
from primopt.reach.likeness import MEASURES, LikenessRanges, report, warning_line
from primopt.reach.reacher import Reacher, ReachSettings

ARM = ArmModel.bundled()


def _line(samples: int) -> tuple[np.ndarray, np.ndarray]:
    tau = np.linspace(0.0, 1.0, samples)
    return min_jerk(np.zeros(3), np.array([0.3, -0.1, 0.2]), tau), tau


# ---------------------------------------------------------------- definitions on known curves
def test_a_minimum_jerk_line_starts_and_ends_at_rest_with_one_peak_at_half_time():
    hand, t = _line(51)
    start, end = end_speed_ratios(hand, t)
    # the one-sided difference of s(tau) = 10 tau^3 ...: 10 d^2 over the peak 1.875 (d = 1/50)
    d = 1.0 / 50
    assert start == pytest.approx(10 * d**2 / 1.875, rel=0.05)
    assert end == pytest.approx(start, rel=1e-9)
    finer = end_speed_ratios(*_line(201))[0]
    assert finer == pytest.approx(start / 16, rel=0.05)  # -> 0 as d^2
    assert speed_peaks(hand, t) == 1
    assert peak_speed_time(hand, t) == pytest.approx(0.5, abs=1e-12)
    assert path_ratio(hand) == pytest.approx(1.0, abs=1e-12)


def test_two_reaches_in_a_row_have_two_peaks_and_a_small_ripple_does_not_count():
    first, t = _line(51)
    twice = np.concatenate([first, first[1:] + first[-1]])
    t2 = np.linspace(0.0, 2.0, len(twice))
    assert speed_peaks(twice, t2) == 2
    assert path_ratio(twice) == pytest.approx(1.0, abs=1e-12)
    # a 4 % ripple of the speed: local maxima whose prominence is below 10 % of the peak
    tau = np.linspace(0.0, 1.0, 401)
    speed = np.sin(np.pi * tau) ** 2 * (1 + 0.04 * np.sin(20 * np.pi * tau))
    x = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(tau))])
    rippled = np.stack([x, 0 * x, 0 * x], axis=1)
    assert speed_peaks(rippled, tau) == 1
    assert speed_peaks(rippled, tau, prominence=0.001) > 1


def test_a_half_circle_and_a_hand_that_ends_at_full_speed():
    theta = np.linspace(0.0, np.pi, 2001)
    circle = np.stack([1 - np.cos(theta), np.sin(theta), 0 * theta], axis=1)
    assert path_ratio(circle) == pytest.approx(np.pi / 2, rel=1e-6)
    tau = np.linspace(0.0, 1.0, 41)
    ramp = np.stack([tau**2, 0 * tau, 0 * tau], axis=1)  # accelerating to the end
    start, end = end_speed_ratios(ramp, tau)
    assert end == pytest.approx(1.0) and start < 0.05
    assert speed_peaks(ramp, tau) == 1  # a peak at the last sample counts


# ---------------------------------------------------------------- the report and its warning
def _ranges(low: float, high: float) -> LikenessRanges:
    return LikenessRanges(dict.fromkeys(MEASURES, low), dict.fromkeys(MEASURES, high), "t", 9)


def test_the_report_flags_what_is_outside_and_the_cli_warns_and_exits_1_when_strict(capsys):
    hand, _ = _line(51)
    q = np.zeros((51, 2)) + np.linspace(0, 0.5, 51)[:, None]
    lower, upper = np.full(2, -1.0), np.full(2, 1.0)
    ranges = LikenessRanges(
        {
            "start_speed_ratio": 0.05,
            "end_speed_ratio": 0.05,
            "speed_peaks": 1.0,
            "path_ratio": 1.1,
            "peak_speed_time": 0.3,
            "joint_limit_margin_rad": 0.2,
        },
        {
            "start_speed_ratio": 0.2,
            "end_speed_ratio": 0.2,
            "speed_peaks": 2.0,
            "path_ratio": 1.6,
            "peak_speed_time": 0.6,
            "joint_limit_margin_rad": 0.9,
        },
        "test ranges",
        10,
    )
    out = report(q, hand, lower, upper, ranges)
    # straighter than people: outside; at rest at the ends: not (only the upper side counts);
    # margin 0.5 rad inside [0.2, ...]; one peak at 0.5 inside
    assert out["outside"] == ["path_ratio"]
    assert out["start_speed_ratio"]["inside"] is True
    assert out["joint_limit_margin_rad"]["value"] == pytest.approx(0.5)
    line = warning_line(out)
    assert line is not None and "path_ratio 1 " in line and "1.1-1.6" in line
    assert _warn_unlike({"likeness": out}, "task 3: ", strict=False) == 0
    assert _warn_unlike({"likeness": out}, "task 3: ", strict=True) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and err[0].startswith("primopt: warning: task 3: not like")
    inside = report(q, hand, lower, upper, _ranges(-10.0, 10.0))
    assert inside["outside"] == [] and warning_line(inside) is None
    assert _warn_unlike({"likeness": inside}, "", strict=True) == 0
    assert capsys.readouterr().err == ""


def test_ranges_of_unreadable_sources_are_unknown_and_checked_by_none(tmp_path):
    ranges = LikenessRanges.from_sources([{"path": str(tmp_path / "gone.h5")}], ARM)
    assert ranges.movements == 0 and "not readable: gone.h5" in ranges.origin
    hand, _ = _line(30)
    out = report(np.zeros((30, 6)), hand, ARM.lower, ARM.upper, ranges)
    assert out["outside"] == [] and all(out[m]["inside"] is None for m in MEASURES)


# ---------------------------------------------------------------- the fallback (real solvers)
@pytest.fixture(scope="module")
def source(small_grid):
    out = small_grid(30)
    return out, read_database(out), extract([out], k_max=15)


def test_a_failed_gn_answer_falls_back_on_ipopt_and_names_it(source):
    _, db, p = source
    q0, target = db.q0[4], db.target[4] + np.array([0.01, 0.0, 0.01])
    tiny = ReachSettings(k=15, max_iter=2, fallback=False)
    alone = Reacher(ARM, p, tiny).solve(q0, target)
    assert alone.status == "failed" and alone.solver_status == "max_iter"
    assert alone.solver == "gn"
    reacher = Reacher(ARM, p, ReachSettings(k=15, max_iter=2))
    assert reacher._nlp is None  # not built until a fallback needs it
    result = reacher.solve(q0, target)
    assert result.status == "ok" and result.solver == "ipopt (fallback)"
    assert result.to_dict()["solver"] == "ipopt (fallback)"
    # the same answer as the Ipopt path alone, from the same start (the prior mean)
    ipopt = Reacher(ARM, p, ReachSettings(k=15, solver="ipopt")).solve(q0, target)
    assert ipopt.status == "ok" and ipopt.solver == "ipopt"
    np.testing.assert_array_equal(result.q, ipopt.q)
    assert result.iterations == alone.iterations + ipopt.iterations
    built = reacher._nlp
    reacher.solve(db.q0[2], db.target[2] + 0.01)
    assert reacher._nlp is built  # built once per reacher


def test_an_infeasible_gn_answer_on_a_reachable_target_falls_back_on_ipopt(source):
    _, db, p = source
    # the paper's problem (no prior) from a start with the elbow on its lower limit: GN's
    # restoration stops 8 cm short with joints on their limits; the target is reachable
    q0 = db.q0[12].copy()
    q0[3] = ARM.lower[3]
    target = db.target[12] + np.array([-0.004, -0.071, 0.040])
    settings = ReachSettings(k=15, prior="none")
    alone = Reacher(ARM, p, replace(settings, fallback=False)).solve(q0, target)
    assert alone.status == "infeasible" and alone.solver == "gn", alone.solver_status
    assert alone.final_error_m > 0.05
    on_limit = np.minimum(alone.q[-1] - ARM.lower, ARM.upper - alone.q[-1]) < 1e-6
    assert on_limit.any()
    # independently of the reach: inverse kinematics puts the hand on the target in the limits
    reach = reachable(ARM.model, ARM.tip_id, target, np.vstack([alone.q[-1], q0]), tol=1e-6)
    assert reach.converged and np.all(reach.q >= ARM.lower) and np.all(reach.q <= ARM.upper)
    result = Reacher(ARM, p, settings).solve(q0, target)
    assert result.status == "ok" and result.solver == "ipopt (fallback)"
    assert result.to_dict()["solver"] == "ipopt (fallback)"
    assert np.linalg.norm(ARM.hand(result.q[-1]) - target) <= settings.final_tol_m
    assert result.joint_limit_margin_rad >= 0.0


def test_an_unreachable_target_does_not_fall_back(source):
    _, db, p = source
    reacher = Reacher(ARM, p, ReachSettings(k=15, prior="none"))
    result = reacher.solve(db.q0[0], [2.0, 0.0, 0.0])  # 2 m from a 0.6 m arm's shoulder
    assert result.status == "infeasible" and result.solver == "gn"
    assert reacher._nlp is None  # Ipopt never built, so never tried


def test_answers_that_gn_solves_are_unchanged_by_the_fallback(source):
    _, db, p = source
    on = Reacher(ARM, p, ReachSettings(k=15))
    off = Reacher(ARM, p, ReachSettings(k=15, fallback=False))
    for k in (1, 4, 9):
        a, b = on.solve(db.q0[k], db.target[k] + 0.01), off.solve(db.q0[k], db.target[k] + 0.01)
        assert a.status == "ok" and a.solver == "gn"
        np.testing.assert_array_equal(a.q, b.q)
        assert on._nlp is None


def test_fallback_settings_are_checked():
    from primopt.errors import InputError

    with pytest.raises(InputError, match="fallback_max_iter"):
        ReachSettings(fallback_max_iter=0)
    for bad in (-1, 2.5, "3"):
        with pytest.raises(InputError, match="detour_starts"):
            ReachSettings(detour_starts=bad)


# ---------------------------------------------------------------- the CLI on recorded people
def test_reach_on_recorded_primitives_reports_likeness_and_strict_exits_1(adl001_forward, tmp_path):
    db_path, _ = adl001_forward
    prims = tmp_path / "p.h5"
    assert primopt("extract", db_path, prims, "--k-max", "4").returncode == 0
    db = read_database(db_path)
    q0 = ",".join(str(v) for v in db.q0[0])
    target = ",".join(str(v) for v in db.target[1])
    args = ["reach", "--primitives", prims, "--q0", q0, "--target", target, "--json"]
    args += ["--subject", "ADL001", "--arm", "right"]  # recorded people's primitives: whose arm
    run = primopt(*args)
    assert run.returncode in (0, 1), run.stderr
    answer = json.loads(run.stdout)
    likeness = answer["likeness"]
    assert set(MEASURES) <= set(likeness) and "source movements" in likeness["ranges"]
    outside = bool(likeness["outside"])
    assert ("not like the recorded people" in run.stderr) == outside
    strict = primopt(*args, "--strict")
    assert strict.returncode == (1 if outside or answer["status"] != "ok" else 0)
    # the joint range people used (the source database's angles +-5 deg, widened to q0)
    q = np.array(answer["q"])
    low = np.minimum(db.q.min(axis=(0, 2)) - np.radians(5.0), db.q0[0]) - 1e-9
    high = np.maximum(db.q.max(axis=(0, 2)) + np.radians(5.0), db.q0[0]) + 1e-9
    inside = bool(np.all(q >= low) and np.all(q <= high))
    assert answer["limits"] in ("joint range", "wider joint range", "arm")
    assert inside or answer["limits"] != "joint range"
