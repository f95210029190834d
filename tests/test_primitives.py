"""PCA primitives against numpy's own decompositions, on real HDF5 databases."""

from __future__ import annotations

import json
from dataclasses import fields

import h5py
import numpy as np
import pytest
from clirun import primopt
from toydb import J, N, write_db

from primopt.database import read_database
from primopt.errors import DatabaseError, InputError
from primopt.primitives import extract, load_primitives, save_primitives


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    """40 toy movements (3 failed), written once: the tests only read the file."""
    path = tmp_path_factory.mktemp("primitives") / "db.h5"
    return path, write_db(path, m=40, rank=8, failed=3)


def test_uncentred_pca_matches_numpy_eigendecomposition(db):
    path, disp = db
    p = extract([path], k_max=8)
    x = disp[:37].reshape(37, -1)  # the 3 failed movements are excluded
    lam, vec = np.linalg.eigh(x.T @ x / len(x))
    lam, vec = lam[::-1][:8], vec[:, ::-1][:, :8]
    np.testing.assert_allclose(p.eigenvalues, lam, rtol=1e-9)
    overlap = np.abs(np.sum(p.phi.reshape(8, -1) * vec.T, axis=1))
    np.testing.assert_allclose(overlap, 1.0, atol=1e-8)  # same directions, up to sign
    np.testing.assert_allclose(p.coefficients, x @ p.phi.reshape(8, -1).T, atol=1e-12)
    assert p.sources[0]["movements"] == 37 and p.sources[0]["excluded"] == 3
    stored = read_database(path)
    np.testing.assert_array_equal(p.task_q0, stored.q0[stored.converged])
    np.testing.assert_array_equal(p.task_target, stored.target[stored.converged])


def test_full_rank_reconstructs_exactly_and_vaf_is_monotone(db):
    path, disp = db
    p = extract([path], k_max=8)
    assert np.all(np.diff(p.vaf) >= -1e-15)
    assert p.vaf[-1] == pytest.approx(1.0, abs=1e-12)
    assert p.rmse_rad[-1] == pytest.approx(0.0, abs=1e-9)
    assert p.rmse(disp[:37], 8) == pytest.approx(0.0, abs=1e-9)
    # RMSE(K) is the paper's sqrt(E / (M 6 J)) of the reconstruction on K primitives
    for k in (1, 3, 5):
        err = disp[:37] - p.reconstruct(p.project(disp[:37], k), k)
        assert p.rmse_rad[k - 1] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-9)
        assert p.rmse(disp[:37], k) == pytest.approx(p.rmse_rad[k - 1], rel=1e-9)


def test_k_above_rank_is_refused(db):
    path, _ = db
    with pytest.raises(InputError, match="rank of the data, 8"):
        extract([path], k_max=9)


def test_centred_pca_matches_numpy_covariance(db):
    path, disp = db
    p = extract([path], k_max=8, centered=True)
    x = disp[:37].reshape(37, -1)
    np.testing.assert_allclose(p.mean, disp[:37].mean(axis=0), atol=1e-12)
    lam = np.linalg.eigvalsh(np.cov(x.T, bias=True))[::-1][:8]
    np.testing.assert_allclose(p.eigenvalues, lam, rtol=1e-8)
    # the deviations from the mean still span the 8 trajectories (37 random combinations)
    assert p.rmse(disp[:37], 8) == pytest.approx(0.0, abs=1e-9)
    assert p.rmse(disp[:37], 7) > 1e-3


def test_per_joint_pca_matches_numpy_per_joint(db):
    path, disp = db
    p = extract([path], k_max=4, per_joint=True)
    assert p.phi.shape == (4, N, J) and p.coefficients.shape == (37, 4, N)
    for h in range(N):
        xh = disp[:37, h, :]
        s = np.linalg.svd(xh, compute_uv=False)
        np.testing.assert_allclose(p.eigenvalues[:, h], s[:4] ** 2 / 37, rtol=1e-9)
    assert np.all(np.diff(p.vaf) >= -1e-15)


def test_save_load_round_trip(db, tmp_path):
    path, _ = db
    p = extract([path], k_max=5, centered=True)
    out = tmp_path / "p.h5"
    save_primitives(p, out)
    q = load_primitives(out)
    arrays = [f.name for f in fields(p) if isinstance(getattr(p, f.name), np.ndarray)]
    assert {"phi", "eigenvalues", "vaf", "rmse_rad", "coefficients", "task_q0"} <= set(arrays)
    for name in arrays:  # every array the primitives hold, whatever the writer lists
        np.testing.assert_array_equal(getattr(q, name), getattr(p, name))
    assert (q.centered, q.per_joint, q.samples, q.sources) == (True, False, J, p.sources)
    with pytest.raises(DatabaseError, match="exists"):
        save_primitives(p, out)


def test_bad_databases(tmp_path):
    only_failed = tmp_path / "failed.h5"
    write_db(only_failed, m=5, rank=2, failed=5)
    with pytest.raises(DatabaseError, match="no converged movement"):
        extract([only_failed])
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    write_db(a, m=5, rank=2)
    write_db(b, m=5, rank=2, samples=J + 1)
    with pytest.raises(DatabaseError, match="samples"):
        extract([a, b], k_max=2)
    foreign = tmp_path / "foreign.h5"
    foreign.write_bytes(b"\x89HDF not really")
    with pytest.raises(DatabaseError):
        extract([foreign])
    with pytest.raises(DatabaseError, match="not a primopt primitives file"):
        load_primitives(a)


@pytest.mark.e2e
def test_cli_extract_info_eval(db, tmp_path):
    path, _ = db
    out = tmp_path / "p.h5"
    made = primopt("extract", str(path), str(out), "--k-max", "6", "--json")
    assert made.returncode == 0, made.stderr
    info = json.loads(primopt("primitives", "info", str(out), "--json").stdout)
    assert set(info) >= {"k_max", "samples", "vaf", "rmse_rad", "sources"}
    assert info["k_max"] == 6 and info["samples"] == J and set(info["vaf"]) == set("123456")
    ev = json.loads(
        primopt("primitives", "eval", str(out), str(path), "--k", "2", "6", "--json").stdout
    )
    assert ev["movements"] == 37
    for k in ("2", "6"):  # a database evaluated on its own primitives: the info RMSE
        assert ev["rmse_rad"][k] == pytest.approx(info["rmse_rad"][k], rel=1e-9)
    again = primopt("extract", str(path), str(out))
    assert again.returncode == 2 and "new file name" in again.stderr
    too_many = primopt("primitives", "eval", str(out), str(path), "--k", "7")
    assert too_many.returncode == 2 and "[1, 6]" in too_many.stderr
    nothing = primopt("extract", str(out))
    assert nothing.returncode == 2


@pytest.mark.e2e
def test_recorded_sources_record_each_movements_person_and_mixed_sources_keep_theirs(tmp_path):
    people, robot = tmp_path / "people.h5", tmp_path / "robot.h5"
    write_db(people, m=12, rank=4, failed=2, participants=3, seed=1)  # P0 P1 P2 P0 ...
    write_db(robot, m=5, rank=3, seed=2)
    p = extract([people, robot], k_max=5)
    stored = read_database(people)
    expected = [*stored.labels["participant"][stored.converged].tolist(), *["toy"] * 5]
    assert p.task_group.tolist() == expected  # the failed two (P1, P2) left out, in order
    out = tmp_path / "p.h5"
    save_primitives(p, out)
    back = load_primitives(out)
    np.testing.assert_array_equal(back.task_group, p.task_group)
    assert back.task_group.dtype.kind == "U" and back.groups is not None
    info = json.loads(primopt("primitives", "info", str(out), "--json").stdout)
    assert info["groups"] == {"P0": 4, "P1": 3, "P2": 3, "toy": 5}


def test_robot_sources_record_no_groups_and_files_without_groups_still_read(db, tmp_path):
    path, _ = db
    robot = extract([path], k_max=5)
    assert robot.task_group is None and robot.groups is None
    save_primitives(robot, tmp_path / "robot.h5")
    with h5py.File(tmp_path / "robot.h5") as f:
        assert "task_group" not in f
    assert load_primitives(tmp_path / "robot.h5").task_group is None
    people = tmp_path / "people.h5"
    write_db(people, m=10, rank=4, participants=2)
    grouped = extract([people], k_max=4)
    old = tmp_path / "old.h5"
    save_primitives(grouped, old)
    with h5py.File(old, "a") as f:
        del f["task_group"]  # the layout of the files written before groups were
    before = load_primitives(old)
    assert before.task_group is None and before.groups is None
    np.testing.assert_array_equal(before.coefficients, grouped.coefficients)
    with h5py.File(old, "a") as f:
        f.create_dataset("task_group", data=["P0"] * 9, dtype=h5py.string_dtype("utf-8"))
    with pytest.raises(DatabaseError, match=r"task_group .* expected \(10,\) strings"):
        load_primitives(old)
    with h5py.File(old, "a") as f:
        del f["task_group"]
        f.create_group("task_group")
    with pytest.raises(DatabaseError, match=r"task_group is a group, expected \(10,\)"):
        load_primitives(old)
    one = tmp_path / "one.h5"
    write_db(one, m=6, rank=3, participants=1)
    alone = extract([one], k_max=3)
    assert alone.task_group.tolist() == ["P0"] * 6 and alone.groups is None  # nothing across
