"""Reaches on people's arm models: by subject or URDF, a new person's, the prior with people.

On the three participants' primitives (``three_people``, tests/conftest.py); apart from
test_humanbench.py (the benchmark's tests) so that the two processes of the rest tier share
the people's work.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from clirun import primopt

from primopt.human.bench import run
from primopt.human.model import human_arm
from primopt.primitives import load_primitives
from primopt.reach.prior import WeightPrior


@pytest.mark.dataset
@pytest.mark.e2e
def test_reach_on_a_persons_model_by_subject_or_by_urdf(three_people):
    out, prims = three_people
    models = out.with_name("people_models")
    arm = human_arm(models / "human_ADL002_right.urdf")
    q0 = [0.1, 0.3, 0.2, 1.2, 0.4, 0.0]
    target = arm.hand(np.array([0.2, 1.0, 0.1, 0.3, 0.4, 0.0]))
    common = ["--primitives", str(prims), "--k", "8", "--json"]
    point = ["--q0=" + ",".join(map(str, q0)), "--target=" + ",".join(map(str, target))]
    by_subject = primopt("reach", *common, *point, "--subject", "ADL002", "--arm", "right")
    assert by_subject.returncode == 0, by_subject.stderr
    result = json.loads(by_subject.stdout)
    assert result["status"] == "ok" and result["model"]["name"] == "human_ADL002_right"
    assert result["model"]["base_frame"] == "arm_frame"
    assert np.linalg.norm(np.array(result["hand"][-1]) - target) <= 1e-4
    by_urdf = primopt("reach", *common, *point, "--model", str(models / "human_ADL002_right.urdf"))
    assert by_urdf.returncode == 0, by_urdf.stderr
    np.testing.assert_allclose(json.loads(by_urdf.stdout)["q"], result["q"], atol=1e-9)
    missing = primopt("reach", *common, *point, "--subject", "ADL009")
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1
    assert "human_ADL001_right" in missing.stderr  # the models there are named
    robot = primopt("reach", *common, *point, "--model", "hrp2")
    assert robot.returncode == 2 and "R_SHOULDER_P" in robot.stderr
    assert "shoulder_flexion" in robot.stderr


@pytest.mark.dataset
@pytest.mark.e2e
def test_human_model_of_a_new_person_and_a_reach_on_it(three_people, tmp_path):
    from primopt.human.model import DE_LEVA, DE_LEVA_LENGTHS_MM

    _, prims = three_people
    out = tmp_path / "anna.urdf"
    made = primopt(
        "human-model", str(out), "--height", "1.65", "--mass", "60", "--sex", "F",
        "--forearm", "250", "--arm", "left", "--name", "anna", "--json",
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    info = json.loads(made.stdout)
    assert info["name"] == "human_anna_left" and info["base_frame"] == "arm_frame"
    arm = human_arm(out)
    lengths = [arm.model.jointPlacements[j].translation[0] for j in (4, 6)]
    upper = DE_LEVA_LENGTHS_MM["F"]["upper_arm"] * 1.65 / DE_LEVA["F"]["stature_mm"]
    assert lengths == pytest.approx([upper, 0.250])
    assert info["masses_kg"]["forearm"] == pytest.approx(60 * 0.0138)
    # q = 0: the straight arm along +x from the shoulder joint centre at the origin
    hand = DE_LEVA["F"]["hand_mm"] * 1.65 / DE_LEVA["F"]["stature_mm"]
    np.testing.assert_allclose(arm.hand(np.zeros(6)), [upper + 0.25 + hand, 0, 0], atol=1e-12)
    again = primopt("human-model", str(out), "--height", "1.65", "--mass", "60")
    assert again.returncode == 2 and again.stderr.count("\n") == 1
    target = arm.hand(np.array([0.2, 1.0, 0.1, 0.3, 0.4, 0.0]))
    # a start far from the three people's: their start offset is not extrapolated
    reach = primopt(
        "reach", "--primitives", str(prims), "--model", str(out), "--k", "8", "--json",
        "--q0=0.1,0.3,0.2,1.2,0.4,0", "--target=" + ",".join(map(str, target)),
    )  # fmt: skip
    assert reach.returncode == 0, reach.stderr
    answer = json.loads(reach.stdout)
    assert answer["status"] == "ok"
    # the floor of its path ratio: the three people's 10 % at the reach's distance, kept
    from primopt.database import read_database
    from primopt.reach.bow import PathBow

    least = PathBow.of_paths(read_database(three_people[0]).hand, "people", quantile=10)
    distance = np.linalg.norm(target - arm.hand(np.array([0.1, 0.3, 0.2, 1.2, 0.4, 0])))
    assert answer["path_ratio_floor"] == pytest.approx(least.ratio(distance))
    assert answer["likeness"]["path_ratio"]["value"] >= 0.999 * answer["path_ratio_floor"]


@pytest.mark.dataset
@pytest.mark.e2e
def test_a_fold_prior_with_people_moves_the_reach_start(three_people):
    from primopt.database import read_database
    from primopt.human.bench import fold_primitives
    from primopt.reach.reacher import Reacher, ReachSettings

    out, _ = three_people
    db = read_database(out)
    who, names = db.labels["participant"], db.labels["model_name"]
    arms = {n: human_arm(out.with_name("people_models") / f"{n}.urdf") for n in set(names)}
    fk = np.array([arms[n].hand(q[:, -1]) for n, q in zip(names, db.q, strict=True)])
    train = who != who[0]
    prims = fold_primitives(db.q[train], fk[train], 6, groups=who[train])
    scales = (1.6, 0.8, 0.1)
    grouped = WeightPrior.fit(prims, 6, scales, groups=who[train])
    plain = WeightPrior.fit(prims, 6, scales)
    settings = ReachSettings(k=6, reference="prior", prior_weight=0.1, prior_scales=scales)
    q0, target = db.q[0, :, 0], fk[0]
    reacher = Reacher(arms[names[0]], prims, settings)  # the fold's groups, as reach does
    np.testing.assert_array_equal(reacher.warm_start(q0, target), grouped.mean(q0, target))
    off = Reacher(arms[names[0]], prims, dataclasses.replace(settings, start_offset=False))
    np.testing.assert_array_equal(off.warm_start(q0, target), plain.mean(q0, target))
    moved = not np.allclose(grouped.mean(q0, target), plain.mean(q0, target))
    assert moved == bool(grouped.start_offset.joints.any())
    np.testing.assert_allclose(grouped.variance, plain.variance)  # only the mean changes
    without = run(out, k=6, methods=("human",), participants=[str(who[0])], start_offset=False)
    assert without.offset_joints == {}


@pytest.mark.dataset
@pytest.mark.e2e
def test_reach_on_recorded_primitives_fits_the_prior_with_their_people(three_people):
    """The groups extract records are the people; reach fits the bench's prior with them."""
    from primopt.database import read_database
    from primopt.reach.bow import PathBow
    from primopt.reach.defaults import HUMAN_PRIOR_WEIGHT
    from primopt.reach.joint_range import JointRange, source_databases
    from primopt.reach.pace import Pace
    from primopt.reach.prior import RECORDED_SCALES
    from primopt.reach.reacher import Reacher, ReachSettings

    out, prims = three_people
    db, p = read_database(out), load_primitives(prims)
    who = db.labels["participant"][db.converged]
    np.testing.assert_array_equal(p.task_group, who)
    arm = human_arm(out.with_name("people_models") / "human_ADL002_right.urdf")
    found = source_databases(p.sources)
    recorded, pace = JointRange.from_databases(found), Pace.from_databases(found)
    settings = ReachSettings(  # what reach takes for recorded primitives (docs/reach.md)
        k=8,
        reference="prior",
        prior_weight=HUMAN_PRIOR_WEIGHT,
        prior_scales=RECORDED_SCALES,
        reference_ratio=PathBow.from_databases(found).parameters,
        reference_timing=pace.profile,
        joint_range=recorded.bounds,
    )
    grouped = WeightPrior.fit(p, 8, RECORDED_SCALES, groups=who)
    plain = WeightPrior.fit(p, 8, RECORDED_SCALES)
    assert grouped.start_offset.joints.any()  # else with and without could not be told apart
    i = int(np.flatnonzero(who == "ADL002")[0])
    q0, target = db.q[i, :, 0], arm.hand(db.q[i, :, -1])
    reacher = Reacher(arm, p, settings)
    np.testing.assert_array_equal(reacher.prior.mean(q0, target), grouped.mean(q0, target))
    off = Reacher(arm, p, dataclasses.replace(settings, start_offset=False))
    np.testing.assert_array_equal(off.prior.mean(q0, target), plain.mean(q0, target))
    assert not np.allclose(grouped.mean(q0, target), plain.mean(q0, target))
    task = {"q0": q0, "target": target}
    point = [f"--{o}={','.join(map(repr, v.tolist()))}" for o, v in task.items()]
    common = ["--primitives", str(prims), "--k", "8", "--subject", "ADL002", "--json", *point]
    answers = {}
    for flag, here in (((), reacher), (("--no-start-offset",), off)):
        made = primopt("reach", *common, *flag)
        assert made.returncode == 0, made.stderr
        answers[flag] = np.array(json.loads(made.stdout)["q"])
        np.testing.assert_allclose(answers[flag], here.solve(q0, target).q, atol=1e-9)
    assert np.max(np.abs(answers[()] - answers[("--no-start-offset",)])) > 1e-3
