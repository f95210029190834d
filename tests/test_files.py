"""The file resolver: kinds by content, arms (schema 1 and 2 databases), results in memory."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from toydb import write_db

from primopt import files
from primopt.arm import ArmModel, ArmSpec
from primopt.database import ARM_FIELDS, DatabaseWriter, Plan, read_database
from primopt.errors import DatabaseError, InputError, ModelError
from primopt.primitives import extract, save_primitives
from primopt.synthesis.ocp import SynthesisConfig


def _plan(rest: np.ndarray) -> Plan:
    return Plan(
        sequence="pairs",
        start_index=np.full(2, -1),
        target_index=np.arange(2),
        depends_on=np.full(2, -1),
        duration=np.ones(2),
        grid_points=np.array([[0.3, -0.1, -0.2], [0.25, -0.25, -0.1]]),
        rest_posture=rest,
    )


def _create(path: Path, arm: ArmModel, params: dict) -> tuple[dict, Plan]:
    """A new (empty) database of ``arm`` with ``params``; returns its identity and plan."""
    attrs = {"source": "synthesized", "model_name": arm.name, "model_sha256": arm.urdf_sha256}
    plan = _plan(arm.rest_posture)
    DatabaseWriter.create(
        path, plan=plan, attrs=attrs, params=params, samples=10, n_joints=arm.n
    ).close()
    return attrs, plan


def _as_schema_1(path: Path, params: dict) -> None:
    """Rewrite ``path``'s parameters as the schema-1 writer did, and its version to 1.

    That writer wrote ``params`` JSON (sorted keys) and each top-level scalar as an attribute
    of the group ``params``; nothing else of the layout differs between the versions.
    """
    with h5py.File(path, "r+") as f:
        f.attrs["schema_version"] = 1
        f.attrs["params"] = json.dumps(params, sort_keys=True)
        group = f["params"]
        for key in list(group.attrs):
            del group.attrs[key]
        for key, value in params.items():
            if isinstance(value, str | int | float | bool):
                group.attrs[key] = value


def _schema_1_params(config: SynthesisConfig, arm: ArmModel) -> dict:
    """The parameters the schema-1 writer recorded: the arm's fields twice."""
    return {
        **config.params(arm),
        "tip_frame": arm.tip_frame,
        "joints": arm.joint_names,
        "gravity": arm.gravity,
        "rest_posture": config.reference_posture(arm).tolist(),
    }


def _same_arm(a: ArmModel, b: ArmModel, rest: bool = True) -> None:
    assert a.urdf_sha256 == b.urdf_sha256 and a.tip_frame == b.tip_frame
    assert a.joint_names == b.joint_names and a.base_frame == b.base_frame
    assert a.gravity == b.gravity
    if rest:
        np.testing.assert_array_equal(a.rest_posture, b.rest_posture)


# ------------------------------------------------------------------------------ schema 2
def test_a_new_database_records_its_arm_once(tmp_path: Path) -> None:
    config = SynthesisConfig(gravity=True)
    arm = config.arm()
    path = tmp_path / "db.h5"
    _create(path, arm, config.params(arm))
    with h5py.File(path, "r") as f:
        assert int(f.attrs["schema_version"]) == 2
        stored = json.loads(f.attrs["params"])
        group = set(f["params"].attrs)
    assert not set(ARM_FIELDS) & set(stored), "an arm field outside params.arm"
    assert not set(ARM_FIELDS) & group
    assert {k: stored["arm"][k] for k in ("tip_frame", "gravity")} == {
        "tip_frame": "palm",
        "gravity": True,
    }
    assert stored["arm"]["joints_resolved"] == arm.joint_names
    assert stored["arm"]["rest_posture"] == arm.rest_posture.tolist()
    db = read_database(path)
    _same_arm(files.database_arm(db, str(path)), arm)


def test_gains_posture_is_kept_only_when_it_is_not_the_arms(tmp_path: Path) -> None:
    arm = ArmModel.bundled()
    other = (arm.rest_posture + 0.05).tolist()
    params = SynthesisConfig(rest_posture=tuple(other)).params(arm)
    assert params["rest_posture"] == other and params["arm"]["rest_posture"] != other
    assert "rest_posture" not in SynthesisConfig().params(arm)


# ------------------------------------------------------------------------------ schema 1
def test_a_schema_1_database_reads_with_the_same_arm(tmp_path: Path) -> None:
    config = SynthesisConfig(gravity=True)
    arm = config.arm()
    new, old = tmp_path / "new.h5", tmp_path / "old.h5"
    _create(new, arm, config.params(arm))
    attrs, plan = _create(old, arm, config.params(arm))
    _as_schema_1(old, _schema_1_params(config, arm))
    with h5py.File(old, "r") as f:  # the file really holds the fields twice
        assert {"tip_frame", "gravity"} <= set(f["params"].attrs)
        assert set(ARM_FIELDS) <= set(json.loads(f.attrs["params"]))
    db_old, db_new = read_database(old), read_database(new)
    assert db_old.attrs["schema_version"] == 1
    assert db_old.params == db_new.params == json.loads(json.dumps(config.params(arm)))
    arm_old = files.database_arm(db_old, str(old))
    _same_arm(arm_old, files.database_arm(db_new, str(new)))
    _same_arm(arm_old, arm)
    assert arm_old.gravity  # from params.arm, not only from the top-level copy
    # the current parameters resume a schema-1 file, which keeps its version
    DatabaseWriter.resume(old, attrs=attrs, params=config.params(arm), plan=plan).close()
    with h5py.File(old, "r") as f:
        assert int(f.attrs["schema_version"]) == 1


def test_a_schema_1_gains_posture_survives_the_conversion(tmp_path: Path) -> None:
    arm = ArmModel.bundled()
    config = SynthesisConfig()
    params = _schema_1_params(config, arm)
    params["rest_posture"] = (arm.rest_posture + 0.05).tolist()
    path = tmp_path / "old.h5"
    _create(path, arm, config.params(arm))
    _as_schema_1(path, params)
    db = read_database(path)
    assert db.params["rest_posture"] == params["rest_posture"]
    assert not {"tip_frame", "joints", "gravity"} & set(db.params)


def test_a_schema_1_database_from_before_params_arm(tmp_path: Path) -> None:
    arm = ArmModel.bundled()
    path = tmp_path / "older.h5"
    legacy = {"model": "hrp2", "tip_frame": "palm", "joints": arm.joint_names, "gravity": False}
    _create(path, arm, legacy)
    _as_schema_1(path, legacy)
    db = read_database(path)
    assert db.params == legacy  # the only record of its arm: kept
    _same_arm(files.database_arm(db, str(path)), arm)
    five = ArmSpec.resolve("hrp2", joints=tuple(arm.joint_names[:5])).load()
    with pytest.raises(ModelError, match="joints"):
        files.database_arm(db, str(path), five)  # an override must have the file's layout


# ------------------------------------------------------------------------------ kinds
def test_kinds_by_content_not_by_extension(tmp_path: Path) -> None:
    db = tmp_path / "movements.json"  # an HDF5 database, whatever its name says
    write_db(db, 12, 3)
    p = tmp_path / "prims.dat"
    save_primitives(extract([db], k_max=3), p)
    reach = tmp_path / "reach.h5"
    two = [[0, 0, 0]] * 2
    reach.write_text(json.dumps({"q": [[0.0], [1.0]], "hand": two, "reference": two}))
    assert [files.file_kind(x) for x in (db, p, reach)] == ["database", "primitives", "reach"]
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.attrs["schema"] = "someone-else"
    notes = tmp_path / "notes.json"
    notes.write_text(json.dumps({"q": [1]}))
    for path, message in ((foreign, "someone-else"), (notes, "reach-result"), (tmp_path, "not a")):
        with pytest.raises(DatabaseError, match=message):
            files.file_kind(path)
    assert files.item_count(db) == 12 and files.item_count(p) == 3
    assert files.item_count(reach) == 1


def test_reach_results_in_memory_and_from_files(tmp_path: Path) -> None:
    one = {"q": [[0.0], [1.0]], "hand": [[0, 0, 0]] * 2, "reference": [[0, 0, 0]] * 2}

    class Result:
        def to_dict(self) -> dict:
            return {**one, "status": "ok"}

    assert files.reach_results(one) == [one]
    assert files.reach_results([one, Result()]) == [one, {**one, "status": "ok"}]
    lines = tmp_path / "r.jsonl"
    lines.write_text(json.dumps(one) + "\n" + json.dumps(one) + "\n")
    assert files.reach_results(lines) == [one, one]
    for bad in ({"q": []}, [], [one, {"hand": []}]):
        with pytest.raises(InputError):
            files.reach_results(bad)


def test_reach_arm_from_the_recorded_identity(tmp_path: Path) -> None:
    arm = ArmModel.bundled()
    result = {"q": [], "hand": [], "reference": [], "model": arm.identity()}
    # the identity holds no rest posture (drawing and export do not use it)
    _same_arm(files.reach_arm([result], "r.json"), arm, rest=False)
    wrong = {**result, "model": {**arm.identity(), "urdf_sha256": "0" * 64}}
    with pytest.raises(DatabaseError, match="--model"):
        files.reach_arm([wrong], "r.json")
    assert files.reach_arm([wrong], "r.json", model=arm) is arm  # the override wins
    assert files.reach_arm([{"q": [], "hand": [], "reference": []}], "r").name == "hrp2"


def test_selections() -> None:
    assert files.parse_selection("0-2,7", 8) == [0, 1, 2, 7]
    assert files.check_indices("m", [3, 1, 3], [1, 2, 3]) == [1, 3]
    assert files.ranges([0, 1, 2, 5]) == "0-2,5"
    with pytest.raises(InputError, match="0-2"):
        files.check_indices("m", [4], [0, 1, 2])
