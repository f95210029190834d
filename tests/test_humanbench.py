"""The leave-one-participant-out benchmark of three people (test_human_reach.py: reaches on
their models)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from clirun import primopt
from conftest import THREE_PEOPLE as PEOPLE
from conftest import UE_ADL

from primopt.database import read_database
from primopt.human.bench import run
from primopt.human.model import JOINTS, human_arm
from primopt.primitives import fit, load_primitives
from primopt.reach.prior import WeightPrior, _kernel


@pytest.mark.dataset
@pytest.mark.e2e
def test_primitives_of_several_people_record_their_layout(three_people):
    out, prims = three_people
    p = load_primitives(prims)
    one = human_arm(out.with_name("people_models") / "human_ADL001_right.urdf")
    assert p.model_sha256 != one.urdf_sha256  # the manifest's hash: no URDF has it
    assert p.joints == [name for name, _ in JOINTS]
    assert p.sources[0]["joints"] == p.joints


@pytest.mark.dataset
@pytest.mark.e2e
def test_group_leave_out_of_the_prior_is_the_refit_without_the_group(three_people):
    """The closed form of WeightPrior.select against refitting the GP without each group."""
    out, _ = three_people
    from primopt.database import read_database

    db = read_database(out)
    d = db.q - db.q[:, :, :1]
    p = fit(d, k_max=6)
    p.task_q0, p.task_target = db.q0, db.target
    groups = db.labels["participant"]
    scales = (1.6, 0.4, 0.1)
    chosen, rmse = WeightPrior.select(p, 6, groups, grid=(scales,))
    assert chosen == scales
    sq = 0.0
    for g in PEOPLE:
        rest, held = groups != g, groups == g
        z = np.hstack([p.task_q0 / scales[0], p.task_target / scales[1]])
        alpha = p.coefficients[:, :6]
        offset = alpha.mean(axis=0)  # the full-data offset, as in the closed form
        gram = _kernel(z[rest], z[rest]) + scales[2] * np.eye(int(rest.sum()))
        # the held-out rows' own noise stays in the joint Gaussian: condition on the rest
        pred = _kernel(z[held], z[rest]) @ np.linalg.solve(gram, alpha[rest] - offset)
        sq += float(np.sum((alpha[held] - offset - pred) ** 2))
    assert rmse == pytest.approx(np.sqrt(sq / (len(d) * 6 * d.shape[2])), rel=1e-8)


@pytest.mark.dataset
@pytest.mark.e2e
def test_leave_one_participant_out_bench(three_people):
    out, _ = three_people
    bench = run(out, k=8, methods=("human", "paper", "oracle"))
    summary = bench.summary()
    assert {m: summary[m]["movements"] for m in ("human", "paper", "oracle")} == {
        "human": 15,
        "paper": 15,
        "oracle": 15,
    }
    assert set(bench.scales) == set(PEOPLE)
    assert set(bench.offset_joints) == set(PEOPLE)
    assert all(len(joints) == len(JOINTS) for joints in bench.offset_joints.values())
    oracle = [r for r in bench.rows if r.method == "oracle"]
    assert all(r.end_rmse_rad <= 1e-12 for r in oracle)  # the true final posture
    human = [r for r in bench.rows if r.method == "human" and r.status == "ok"]
    assert len(human) >= 14 and all(r.final_error_m <= 1e-4 for r in human)
    # the human-like choice is closer to what the people did than the paper's objective
    assert summary["human"]["joint_rmse_rad"] < summary["paper"]["joint_rmse_rad"]


@pytest.mark.dataset
@pytest.mark.e2e
def test_bench_grasp_rows_reach_the_recorded_end_orientation(three_people):
    """``grasp``: rows METHOD+grasp end in the recorded end orientation (pinocchio here)."""
    import pinocchio as pin

    from primopt.human.model import TIP_FRAME

    out, _ = three_people
    methods = ("human", "ik-min-jerk", "oracle")
    # K = 10, every component of the 10 training reaches: a grasp adds 3 end rows to the 3 of
    # the position, and rest-to-rest K = 8 primitives leave 3 of the 5 poses out of their span
    bench = run(out, k=10, methods=methods, participants=["ADL002"], grasp=True)
    summary = bench.summary()
    assert set(summary) == {*methods, "human+grasp", "ik-min-jerk+grasp", "recorded"}
    assert all(summary[m]["movements"] == 5 for m in summary if m != "recorded")
    assert "final_orientation_error_rad" not in summary["human"]
    db = read_database(out)
    at = {str(t): i for i, t in enumerate(db.labels["trial"])}
    models = out.with_name("people_models")
    checked = 0
    for row in bench.rows:
        if not row.method.endswith("+grasp") or row.status != "ok":
            continue
        i = at[row.trial]
        model = pin.buildModelFromUrdf(str(models / f"{db.labels['model_name'][i]}.urdf"))
        data, frame = model.createData(), model.getFrameId(TIP_FRAME)

        def rotation(q, model=model, data=data, frame=frame):
            pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
            return data.oMf[frame].rotation.copy()

        recorded = db.q[i][:, -1]
        angle = np.linalg.norm(
            pin.log3(rotation(recorded).T @ rotation(recorded + row.end_error_rad))
        )
        assert angle <= np.radians(0.5) + 1e-9
        assert row.final_orientation_error_rad == pytest.approx(angle, abs=1e-7)
        checked += 1
    assert checked >= 8  # of the 10 grasp rows
    # told the end orientation, the end posture comes nearer the recorded one
    assert summary["human+grasp"]["end_rmse_rad"] < summary["human"]["end_rmse_rad"]
    assert summary["human+grasp"]["final_orientation_error_rad"] <= np.radians(0.5)
    # the command: the grasp rows in the table and the JSON line, their reach flags named
    res = primopt(
        "bench", "human", str(out), "--k", "8", "--methods", "oracle", "ik-min-jerk",
        "--participants", "ADL002", "--grasp", "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    last = json.loads(res.stdout.splitlines()[-1])
    assert set(last["summary"]) == {"oracle", "ik-min-jerk", "ik-min-jerk+grasp", "recorded"}
    assert "--orientation" in last["reach_flags"]["ik-min-jerk+grasp"]
    assert any(line.startswith("| ik-min-jerk+grasp |") for line in res.stdout.splitlines())
    told = summary["ik-min-jerk+grasp"]["joint_rmse_rad"]
    assert last["summary"]["ik-min-jerk+grasp"]["joint_rmse_rad"] == pytest.approx(told, rel=1e-9)


@pytest.mark.dataset
@pytest.mark.e2e
def test_bench_human_cli_prints_a_table_and_a_json_line(three_people):
    out, _ = three_people
    res = primopt(
        "bench", "human", str(out), "--k", "6", "--methods", "oracle", "ik-min-jerk", "--quiet"
    )
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    last = json.loads(lines[-1])
    assert last["k"] == 6 and set(last["summary"]) == {"oracle", "ik-min-jerk", "recorded"}
    summary = last["summary"]
    # the printed table is the JSON line's summary, cell by cell, one row per method
    table = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines[1:-1]]
    rows = {row[0]: dict(zip(table[0], row, strict=True)) for row in table[2:]}
    assert list(rows) == [
        "oracle",
        "ik-min-jerk",
        "recorded (FK of the model)",
        "recorded (measured fingertip)",
    ]
    for method in ("oracle", "ik-min-jerk"):
        s, row = summary[method], rows[method]
        assert s["movements"] == 15 and row["ok"] == f"{s['ok']}/15"
        for column, key, scale, digits in (
            ("joint RMSE median (rad)", "joint_rmse_rad", 1.0, 3),
            ("end posture RMSE (rad)", "end_rmse_rad", 1.0, 3),
            ("hand path RMSE (cm)", "hand_rmse_m", 100.0, 1),
            ("straightness", "straightness", 1.0, 3),
        ):
            assert float(row[column]) == pytest.approx(scale * s[key], abs=0.51 * 10**-digits)
    assert summary["oracle"]["end_rmse_rad"] <= 1e-12  # the oracle ends on the recorded posture
    assert summary["recorded"]["movements"] == read_database(out).movements == 15
    assert float(rows["recorded (FK of the model)"]["straightness"]) == pytest.approx(
        summary["recorded"]["straightness"], abs=5.1e-4
    )
    # and the summary is the library's bench of the same database (timings aside)
    library = run(out, k=6, methods=("oracle", "ik-min-jerk")).summary()
    assert set(library) == set(summary)
    for method, values in library.items():
        for key, value in values.items():
            if not np.isfinite(value):
                assert summary[method][key] is None, key  # JSON's null
            elif not key.endswith("_ms"):
                assert summary[method][key] == pytest.approx(value, rel=1e-9), key
    bad = primopt("bench", "human", str(out), "--participants", "ADL099", "--quiet")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1


def test_end_bias_share_splits_each_group_mean_from_the_scatter():
    """Two groups: one a pure offset (all bias), one a zero-mean scatter (no bias)."""
    from primopt.human.bench import HumanBench, Row

    def row(group: str, error: tuple[float, ...]) -> Row:
        return Row("m", "p", "t", *[0.1] * 7, group=group, end_error_rad=error)

    offset = [row("a", (0.2, 0.0)), row("a", (0.2, 0.0))]
    scatter = [row("b", (0.0, 0.1)), row("b", (0.0, -0.1))]
    lone = [row("c", (5.0, 5.0))]  # a group of one says nothing: left out
    bench = HumanBench(offset + scatter + lone, [0.1], [0.4], [0.1], [0.4], 2)
    errors = np.array([r.end_error_rad for r in offset + scatter])
    bias = np.array([[0.2, 0.0]] * 2 + [[0.0, 0.0]] * 2)  # each group's mean, by hand
    expected = np.sum(bias**2) / np.sum(errors**2)
    assert bench.summary()["m"]["end_bias_share"] == pytest.approx(expected)
    assert 0.0 < expected < 1.0
    assert bench.summary()["m"]["end_bias_share"] == pytest.approx(0.08 / 0.10)
    exact = HumanBench(
        [row("a", (1e-17, 0.0)), row("a", (0.0, 2e-17))], [0.1], [0.4], [0.1], [0.4], 2
    )
    assert np.isnan(exact.summary()["m"]["end_bias_share"])  # the oracle's rounding: no share


@pytest.mark.dataset
@pytest.mark.e2e
def test_new_person_track_on_de_leva_models_of_the_left_out(three_people):
    """The new-person track: de Leva models from the subjects table, likeness and limits."""
    from primopt.human.model import anatomical_limits, outside_limits, read_subjects

    out, _ = three_people
    subjects = read_subjects(UE_ADL)
    methods = ("human", "oracle")
    both = run(out, k=6, methods=methods, participants=["ADL002"], track="both", subjects=subjects)
    alone = run(out, k=6, methods=methods, participants=["ADL002"])
    # the calibrated track's rows are today's, field by field but the solve times
    calibrated = [r for r in both.rows if r.track == "calibrated"]
    strip = [dataclasses.replace(r, solve_ms=0.0) for r in calibrated]
    assert strip == [dataclasses.replace(r, solve_ms=0.0) for r in alone.rows]
    assert both.summary()["human"]["joint_rmse_rad"] == alone.summary()["human"]["joint_rmse_rad"]
    new = [r for r in both.rows if r.track == "new-person"]
    assert [r.trial for r in new] == [r.trial for r in calibrated]
    db = read_database(out)
    recorded = {str(t): db.q[i].T for i, t in enumerate(db.labels["trial"])}
    limits = anatomical_limits("right")
    for r in new:
        assert r.status == "ok", r.status
        assert r.final_error_m <= 1e-4  # the target: the new model's hand in the final posture
        if r.method == "oracle":
            # min-jerk joints from the (clipped) start to the recorded end: at rest at both
            # ends, and outside the limits exactly when the recorded end posture is
            assert r.likeness["start_speed_ratio"] < 0.01
            assert r.likeness["end_speed_ratio"] < 0.01
            assert r.outside_limits == outside_limits(recorded[r.trial][-1], limits)
        else:  # primitives from rest to rest: the hand's first and last steps are zero
            assert r.likeness["start_speed_ratio"] == 0.0
            assert r.likeness["end_speed_ratio"] == 0.0
    summary = both.summary("new-person")
    human = summary["human"]
    assert human["movements"] == 5 and human["failed"] == 5 - human["ok"]
    assert human["joint_rmse_person_min_rad"] == human["joint_rmse_person_max_rad"]
    assert human["joint_rmse_person_median_rad"] == pytest.approx(human["joint_rmse_rad"])
    assert 0.0 <= human["likeness_inside_share"] <= 1.0
    assert summary["recorded"]["movements"] == 5
    assert 1.0 <= summary["recorded"]["path_ratio_median"] < 3.0
    # the de Leva arm is not the calibrated one: the same task differs in target
    hands = {(r.trial, r.track): r.hand_rmse_m for r in both.rows if r.method == "oracle"}
    assert any(hands[t, "new-person"] != hands[t, "calibrated"] for t, _ in hands)


@pytest.mark.dataset
@pytest.mark.e2e
def test_bench_human_new_person_track_by_the_command(three_people):
    out, _ = three_people
    res = primopt("bench", "human", str(out), "--track", "new-person", "--quiet")
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "--subjects" in res.stderr
    subjects = str(UE_ADL / "subjects.csv")
    args = ["--track", "both", "--subjects", subjects, "--participants", "ADL002", "--k", "6"]
    res = primopt("bench", "human", str(out), *args, "--methods", "prior-none", "--json")
    assert res.returncode == 0, res.stderr
    line = json.loads(res.stdout)
    # the alias is the method of its flags; today's keys kept, the new track's added
    assert set(line["summary"]) == set(line["new_person"]) == {"paper", "recorded"}
    assert line["reach_flags"] == {"prior-none": "--prior none"}
    assert line["new_person"]["paper"]["movements"] == 5
