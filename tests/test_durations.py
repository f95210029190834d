"""The duration model of recorded reaches: the fits on known data, the file round trip, reach."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from clirun import primopt

from primopt.durations import DurationModel, fit_durations, reach_duration
from primopt.errors import InputError
from primopt.primitives import extract, load_primitives, save_primitives


def _reaches(rng: np.random.Generator, noise: float = 0.0):
    """Three people with their own pace, one slope within a person: T = a_p + 0.8 D."""
    pace = {"P1": 0.5, "P2": 0.8, "P3": 1.1}
    who = np.repeat(list(pace), 12)
    distance = rng.uniform(0.1, 0.3, who.size)
    duration = np.array([pace[p] for p in who]) + 0.8 * distance + noise * rng.normal(size=who.size)
    return distance, duration, who


def test_the_fits_find_known_coefficients():
    distance, duration, who = _reaches(np.random.default_rng(1))
    model = fit_durations(distance, duration, who)
    assert model.within_slope_s_per_m == pytest.approx(0.8, abs=1e-12)
    assert model.person_intercepts_s == pytest.approx({"P1": 0.5, "P2": 0.8, "P3": 1.1}, abs=1e-12)
    assert model.r2["person"] == pytest.approx(1.0) and model.rms_s["person"] < 1e-12
    # the pooled line is the least-squares line of all the reaches (numpy's polyfit)
    slope, intercept = np.polyfit(distance, duration, 1)
    assert model.slope_s_per_m == pytest.approx(slope) and model.intercept_s == pytest.approx(
        intercept
    )
    assert model.r2["pooled"] < 0.5  # the people's pace is not in the pooled line
    assert model.movements == 36 and model.distance_range_m == (distance.min(), distance.max())


def test_predictions_per_person_pooled_and_without_extrapolation():
    distance, duration, who = _reaches(np.random.default_rng(2))
    model = fit_durations(distance, duration, who)
    assert model.predict(0.2, "P2") == (pytest.approx(0.8 + 0.8 * 0.2), "fit:P2")
    pooled = model.intercept_s + model.slope_s_per_m * 0.2
    assert model.predict(0.2, "nobody") == (pytest.approx(pooled), "fit:pooled")
    assert model.predict(0.2) == model.predict(0.2, "nobody")
    far, near = model.distance_range_m[1], model.distance_range_m[0]
    assert model.predict(5.0, "P1") == model.predict(far, "P1")  # held at the fitted end
    assert model.predict(0.0) == model.predict(near)
    with pytest.raises(InputError):
        model.predict(float("nan"))
    assert reach_duration(model, 0.2, 1.7, "P1") == (1.7, "given")
    assert reach_duration(None, 0.2, None, None) == (1.0, "default")
    assert reach_duration(model, 0.2, None, "P3") == model.predict(0.2, "P3")


def test_bad_inputs_and_the_round_trip():
    distance, duration, who = _reaches(np.random.default_rng(3), noise=0.05)
    model = fit_durations(distance, duration, who)
    assert DurationModel.from_dict(json.loads(json.dumps(model.to_dict()))) == model
    with pytest.raises(ValueError):
        DurationModel.from_dict({"form": "fitts"})
    with pytest.raises(ValueError):
        DurationModel.from_dict(model.to_dict() | {"intercept_s": float("nan")})
    with pytest.raises(InputError):
        fit_durations(distance[:2], duration[:2], who[:2])
    with pytest.raises(InputError):
        fit_durations(np.full(5, 0.2), duration[:5], who[:5])  # no distance spread: no slope


def test_robot_primitives_carry_no_duration_model(small_grid, tmp_path):
    primitives = extract([small_grid(30)], k_max=4)  # the suite's shared J = 30 build
    assert primitives.duration_model is None
    save_primitives(primitives, tmp_path / "p.h5")
    with h5py.File(tmp_path / "p.h5") as f:
        assert "duration_model" not in f.attrs
    assert load_primitives(tmp_path / "p.h5").duration_model is None


def test_recorded_primitives_carry_the_fit_and_reach_reports_it(adl001_forward, tmp_path):
    from primopt.database import read_database

    db_path, _ = adl001_forward
    db = read_database(db_path)
    out = tmp_path / "p.h5"
    run = primopt("extract", db_path, out, "--k-max", "4", "--json")
    assert run.returncode == 0, run.stderr
    stored = load_primitives(out).duration_model
    distance = np.linalg.norm(db.hand[:, :, -1] - db.hand[:, :, 0], axis=1)
    expected = fit_durations(distance, db.labels["true_duration_s"], db.labels["participant"])
    assert DurationModel.from_dict(stored) == expected  # the file's fit is the recordings'
    q0, target = db.q0[0], db.target[0]
    args = ["reach", "--primitives", out, "--q0", ",".join(map(str, q0))]
    args += ["--target", ",".join(map(str, target)), "--json", "--subject", "ADL001"]
    answer = json.loads(primopt(*args).stdout)
    hand0 = np.array(answer["hand"][0])
    own, source = expected.predict(float(np.linalg.norm(target - hand0)), "ADL001")
    assert answer["duration_source"] == source == "fit:ADL001"
    assert answer["duration_s"] == pytest.approx(own) and answer["duration"] == answer["duration_s"]
    own_model = db_path.with_name(f"{db_path.stem}_models") / "human_ADL001_right.urdf"
    by_model = [a if a != "--subject" else "--model" for a in args]
    by_model[-1] = own_model  # the person's model given as a file: their fit too
    assert json.loads(primopt(*by_model).stdout)["duration_source"] == "fit:ADL001"
    given = json.loads(primopt(*args, "--duration", "1.3").stdout)
    assert (given["duration_s"], given["duration_source"]) == (1.3, "given")
    # a new person's model (de Leva, anatomical limits): the fit does not know them
    from primopt.human.model import (
        BasePlacement,
        anatomical_limits,
        arm_segments,
        human_urdf,
        new_person,
    )

    person, model = new_person(1.70, 96.0, "F"), tmp_path / "new.urdf"
    model.write_text(human_urdf(person, "right", BasePlacement.identity()))
    start = np.clip(q0, *anatomical_limits("right").T)
    target = 0.75 * sum(s.length_m for s in arm_segments(person, "right")) * np.array([1, 0, 0])
    tasks = tmp_path / "tasks.json"
    tasks.write_text(json.dumps([{"q0": start.tolist(), "target": target.tolist()}]))
    batch = primopt("reach", "--primitives", out, "--tasks", tasks, "--model", model, "--json")
    line = json.loads(batch.stdout.splitlines()[0])
    assert line["duration_source"] == "fit:pooled"
    distance = float(np.linalg.norm(target - np.array(line["hand"][0])))
    assert line["duration_s"] == pytest.approx(expected.predict(distance)[0])
