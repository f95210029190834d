"""Movement primitives by PCA over whole 6-joint trajectories (the paper's section III).

A movement m is its displacement trajectory D_m = U_m - U_m(0), a 6 x J matrix flattened
joint-major (the paper's Eq. 4) into a vector of N = 6J values, so that
``q(t_j) = q(0) + sum_k alpha_k phi_k(t_j)``: the form the generalisation needs. PCA of the
M x N matrix of these vectors by SVD gives the primitives phi_k (right singular vectors, each a
6 x J trajectory), their eigenvalues lambda_k = s_k^2 / M, the coefficients alpha = <D_m, phi_k>,
the variance accounted for VAF(K) and the reconstruction RMSE(K) = sqrt(E / (M 6 J)) (rad) of
the paper's Eq. (3).

Two variants besides the paper's uncentred one: ``centered`` (the mean displacement is kept as
a fixed extra term and PCA runs on the deviations from it) and ``per_joint`` (PCA of each
joint's J-sample trajectories separately, K primitives per joint, 6K coefficients).
Primitives of recorded human databases also carry the duration model fitted to the
recorded reaches (:mod:`primopt.durations`), and are fitted to the recorded paths made to
start and end at rest (``rest_to_rest``, :func:`primopt.rest.rest_to_rest`): every movement
a reach builds from them then starts and ends at rest by construction.
May use: numpy, h5py, :mod:`primopt.database`, :mod:`primopt.errors`, :mod:`primopt.recorded`,
:mod:`primopt.jsonsafe`, :mod:`primopt.durations`, :mod:`primopt.rest`, :mod:`primopt` (the
version).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from primopt import __version__
from primopt.database import Database, open_hdf5, read_database, write_atomically
from primopt.errors import DatabaseError, InputError
from primopt.jsonsafe import loads
from primopt.recorded import JOINTS, RECORDED_HUMAN_MODEL, convention_refusal
from primopt.rest import rest_to_rest as at_rest

SCHEMA = "primopt-primitives"
SCHEMA_VERSION = 1


def displacements(db: Database) -> np.ndarray:
    """Displacement trajectories of the converged movements, shape (M, n, J), rad."""
    q = db.q[db.converged]
    return q - q[:, :, :1]


@dataclass
class Primitives:
    """Primitives of one or several databases.

    Attributes
    ----------
    phi
        Primitives, shape (k_max, n, J), rad per unit coefficient; for ``per_joint``,
        shape (k_max, n, J) with ``phi[k, h]`` the k-th primitive of joint h alone.
    eigenvalues
        lambda_k, shape (k_max,) (per joint: (k_max, n)), rad^2.
    vaf
        VAF(K) for K = 1..k_max, shape (k_max,), in [0, 1].
    rmse_rad
        RMSE(K) of the source movements, shape (k_max,), rad.
    mean
        Mean displacement, shape (n, J), rad (zeros for the uncentred form).
    coefficients
        alpha of every source movement, shape (M, k_max) (per joint: (M, k_max, n)).
    task_q0, task_target
        Start posture (M, n) rad and hand target (M, 3) m of every source movement (what a
        reach query looks up to warm start from the nearest known task).
    task_group
        (M,) str, the group of every source movement: its participant for a recorded human
        database, the model name for any other source mixed with recorded ones; None when no
        source records participants (robot databases, files written before groups were).
    centered, per_joint
        The PCA variant.
    samples, duration_s
        J and the movement duration T the primitives are sampled on.
    sources
        One dict per source database: path, model_name, model_sha256, movements, excluded.
    duration_model
        The duration model of the recorded source reaches
        (:meth:`primopt.durations.DurationModel.to_dict`) when every source is a recorded
        database with true durations; None otherwise.
    rest_to_rest
        Whether the source paths were made to start and end at rest before the PCA
        (:func:`primopt.rest.rest_to_rest`; then every primitive, the mean and any weighted
        sum have zero first and last steps); False in files written before it was recorded.
    """

    phi: np.ndarray
    eigenvalues: np.ndarray
    vaf: np.ndarray
    rmse_rad: np.ndarray
    mean: np.ndarray
    coefficients: np.ndarray
    task_q0: np.ndarray
    task_target: np.ndarray
    centered: bool
    per_joint: bool
    samples: int
    duration_s: float
    sources: list[dict[str, object]]
    #: The arm the sources were made for (:meth:`primopt.arm.ArmModel.record`), when they all
    #: carry the same one; None otherwise (older files, recorded databases of several people).
    arm: dict[str, object] | None = None
    task_group: np.ndarray | None = None
    duration_model: dict[str, object] | None = None
    rest_to_rest: bool = False

    @property
    def groups(self) -> np.ndarray | None:
        """The source movements' groups (M,) when they are two or more, else None.

        What the weight prior needs to carry a person's start offset
        (:meth:`primopt.reach.prior.WeightPrior.fit`): one person or one robot has none to learn.
        """
        if self.task_group is None or len(set(self.task_group.tolist())) < 2:
            return None
        return self.task_group

    @property
    def joints(self) -> list[str] | None:
        """The joint layout of the sources (names in order), or None when unknown or mixed.

        From the recorded arm when the sources share one, else from the sources' ``joints``
        (databases of several people record one layout); files written before the layout
        was recorded: the human arm's joints for recorded UE-ADL sources, else None.
        """
        if self.arm is not None and self.arm.get("joints_resolved"):
            return [str(j) for j in self.arm["joints_resolved"]]
        layouts = [_source_joints(s) for s in self.sources]
        if not layouts or any(j is None for j in layouts) or any(j != layouts[0] for j in layouts):
            return None
        return layouts[0]

    @property
    def k_max(self) -> int:
        """Number of primitives kept."""
        return int(self.phi.shape[0])

    @property
    def model_sha256(self) -> str:
        """The model of the sources ('mixed' when they differ)."""
        shas = {str(s["model_sha256"]) for s in self.sources}
        return shas.pop() if len(shas) == 1 else "mixed"

    def project(self, d: np.ndarray, k: int) -> np.ndarray:
        """Coefficients of displacements ``d`` (M, n, J) on the first ``k`` primitives."""
        self._check_k(k)
        x = d - self.mean
        if self.per_joint:
            return np.einsum("mhj,khj->mkh", x, self.phi[:k])
        return x.reshape(len(x), -1) @ self.phi[:k].reshape(k, -1).T

    def reconstruct(self, alpha: np.ndarray, k: int) -> np.ndarray:
        """Displacements (M, n, J) rad from coefficients ``alpha`` on the first ``k``."""
        self._check_k(k)
        if self.per_joint:
            return self.mean + np.einsum("mkh,khj->mhj", alpha, self.phi[:k])
        return self.mean + (alpha @ self.phi[:k].reshape(k, -1)).reshape(-1, *self.phi.shape[1:])

    def rmse(self, d: np.ndarray, k: int) -> float:
        """Reconstruction RMSE (rad) of displacements ``d`` (M, n, J) with ``k`` primitives."""
        if d.shape[1:] != self.phi.shape[1:]:
            raise InputError("movements", d.shape[1:], f"n x J = {self.phi.shape[1:]}")
        err = d - self.reconstruct(self.project(d, k), k)
        return float(np.sqrt(np.mean(err**2)))

    def _check_k(self, k: int) -> None:
        if not (isinstance(k, int | np.integer) and 1 <= k <= self.k_max):
            raise InputError("k", k, f"a number of primitives in [1, {self.k_max}]")


def _source_joints(source: dict[str, object]) -> list[str] | None:
    """The joint names a source database records (None when it records none)."""
    joints = source.get("joints")
    if isinstance(joints, list) and joints:
        return [str(j) for j in joints]
    if source.get("model_name") == RECORDED_HUMAN_MODEL:
        return [name for name, _ in JOINTS]
    return None


def database_joints(db: Database) -> list[str] | None:
    """The joint layout of a database: its arm's joints, or its ``joints`` parameter."""
    arm = db.params.get("arm")
    if isinstance(arm, dict) and arm.get("joints_resolved"):
        return [str(j) for j in arm["joints_resolved"]]
    joints = db.params.get("joints")
    if isinstance(joints, list) and joints:
        return [str(j) for j in joints]
    return _source_joints({"model_name": db.attrs.get("model_name")})


def _task_groups(dbs: list[Database]) -> np.ndarray | None:
    """The group (str) of each converged movement of ``dbs``, stacked, or None.

    A recorded database's movements carry their participant; with one such database or more,
    the movements of any other database get its model name (one group per robot model). None
    when no database records participants.
    """
    if not any("participant" in db.labels for db in dbs):
        return None
    groups = [
        db.labels["participant"][db.converged]
        if "participant" in db.labels
        else np.full(int(np.count_nonzero(db.converged)), str(db.attrs["model_name"]))
        for db in dbs
    ]
    return np.concatenate(groups).astype(np.str_)


def _gather(
    dbs: list[Database], paths: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, object]]]:
    """Stack the converged displacements, start postures and targets of ``dbs``.

    Checks first that the databases are compatible (same joints and samples).
    """
    shape, sources, blocks = None, [], []
    for db, path in zip(dbs, paths, strict=True):
        d = displacements(db)
        here = (int(db.attrs["n_joints"]), int(db.attrs["samples"]))
        if shape is None:
            shape = here
        elif here != shape:
            raise DatabaseError(
                f"{path}: {here[0]} joints x {here[1]} samples, but {paths[0]} has "
                f"{shape[0]} x {shape[1]}: primitives need one trajectory size"
            )
        sources.append(
            {
                "path": str(path),
                "model_name": str(db.attrs["model_name"]),
                "model_sha256": str(db.attrs["model_sha256"]),
                "movements": int(len(d)),
                "excluded": int(db.movements - len(d)),
                "joints": database_joints(db),
                "joint_convention": db.params.get("joint_convention"),
                "calibration": db.params.get("calibration"),
            }
        )
        blocks.append(d)
    data = np.concatenate(blocks) if blocks else np.zeros((0, 0, 0))
    if len(data) == 0:
        raise DatabaseError(
            f"no converged movement in {', '.join(map(str, paths))}: nothing to extract from"
        )
    q0 = np.concatenate([db.q0[db.converged] for db in dbs])
    target = np.concatenate([db.target[db.converged] for db in dbs])
    return data, q0, target, sources


def rank(d: np.ndarray) -> int:
    """Numerical rank of displacement trajectories ``d`` (M, n, J) as PCA rows (>= 1)."""
    s = np.linalg.svd(np.reshape(d, (len(d), -1)), compute_uv=False)
    return max(1, int(np.sum(s > s[0] * 1e-12))) if s.size and s[0] > 0 else 1


def _pca(x: np.ndarray, k_max: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Uncentred PCA of rows ``x`` (M, N): (components (k, N), eigenvalues, vaf, squared error).

    The squared error E(K) of the rows' reconstruction on the first K components, K = 1..k.
    """
    _, s, vt = np.linalg.svd(x, full_matrices=False)
    rank = int(np.sum(s > s[0] * 1e-12)) if s.size and s[0] > 0 else 0
    if k_max > rank:
        raise InputError(
            "k_max", k_max, f"a number of primitives in [1, {rank}] (the rank of the data, {rank})"
        )
    energy = s**2
    total = float(np.sum(x**2))
    error = total - np.cumsum(energy[:k_max])
    return vt[:k_max], energy[:k_max] / len(x), np.cumsum(energy[:k_max]) / total, error


def extract(
    paths: list[str | Path],
    *,
    k_max: int = 30,
    centered: bool = False,
    per_joint: bool = False,
    allow_partial: bool = True,
) -> Primitives:
    """Extract primitives from the converged movements of the databases at ``paths``.

    Failed movements are excluded and counted (``sources[i]["excluded"]``). With
    ``allow_partial=False`` a database whose plan is not finished is refused. Recorded
    sources (every database ``source = "recorded"``) are fitted ``rest_to_rest``; synthesized
    ones (energy-optimal, already from rest to rest) as they are.
    """
    if not paths:
        raise InputError("databases", paths, "at least one database file")
    dbs = [read_database(p, allow_partial=allow_partial) for p in paths]
    d, q0, target, sources = _gather(dbs, [str(p) for p in paths])
    duration = float(np.median(np.concatenate([db.duration[db.converged] for db in dbs])))
    p = fit(
        d,
        k_max=k_max,
        centered=centered,
        per_joint=per_joint,
        duration_s=duration,
        sources=sources,
        rest_to_rest=all(db.attrs.get("source") == "recorded" for db in dbs),
    )
    p.task_q0, p.task_target, p.task_group = q0, target, _task_groups(dbs)
    arms = [db.params.get("arm") for db in dbs]
    if arms[0] is not None and all(a == arms[0] for a in arms):
        p.arm = arms[0]
    p.duration_model = _duration_model(dbs)
    return p


def _duration_model(dbs: list[Database]) -> dict[str, object] | None:
    """The duration model (plain data) of the recorded reaches of ``dbs``, or None.

    Fitted when every database records each movement's true duration and participant (a
    recorded human database): hand distance = the converged movements' start-to-end hand
    displacement (m).
    """
    from primopt.durations import fit_durations

    if not dbs or not all({"true_duration_s", "participant"} <= set(db.labels) for db in dbs):
        return None
    rows = [(db, db.converged) for db in dbs]
    distance = np.concatenate(
        [np.linalg.norm(db.hand[c, :, -1] - db.hand[c, :, 0], axis=1) for db, c in rows]
    )
    duration = np.concatenate([db.labels["true_duration_s"][c] for db, c in rows])
    people = np.concatenate([db.labels["participant"][c] for db, c in rows])
    try:
        return fit_durations(distance, duration.astype(float), people).to_dict()
    except InputError:  # too few reaches or none of another length: no model to carry
        return None


def fit(
    d: np.ndarray,
    *,
    k_max: int = 30,
    centered: bool = False,
    per_joint: bool = False,
    duration_s: float = 1.0,
    sources: list[dict[str, object]] | None = None,
    rest_to_rest: bool = False,
) -> Primitives:
    """Primitives of displacement trajectories ``d``, shape (M, n, J), rad.

    With ``rest_to_rest`` the paths are first made to start and end at rest
    (:func:`primopt.rest.rest_to_rest`); the coefficients and errors are then those of the
    changed paths.
    """
    if not (isinstance(k_max, int) and k_max >= 1):
        raise InputError("k_max", k_max, "a positive number of primitives")
    d = np.asarray(d, dtype=float)
    if d.ndim != 3 or len(d) == 0:
        raise InputError("displacements", d.shape, "a non-empty array of shape (M, n, J)")
    m, n, j = d.shape
    if rest_to_rest:
        d = at_rest(d)
    mean = d.mean(axis=0) if centered else np.zeros((n, j))
    x = d - mean
    if per_joint:
        parts = [_pca(x[:, h, :], k_max) for h in range(n)]
        phi = np.stack([p[0] for p in parts], axis=1)  # (k, n, J)
        eig = np.stack([p[1] for p in parts], axis=1)
        error = np.sum([p[3] for p in parts], axis=0)
        vaf = 1.0 - error / float(np.sum(x**2))
        alpha = np.einsum("mhj,khj->mkh", x, phi)
    else:
        comps, eig, vaf, error = _pca(x.reshape(m, -1), k_max)
        phi = comps.reshape(k_max, n, j)
        alpha = x.reshape(m, -1) @ comps.T
    return Primitives(
        phi=phi,
        eigenvalues=eig,
        vaf=vaf,
        rmse_rad=np.sqrt(np.maximum(error, 0.0) / (m * n * j)),
        mean=mean,
        coefficients=alpha,
        task_q0=np.full((m, n), np.nan),
        task_target=np.full((m, 3), np.nan),
        centered=centered,
        per_joint=per_joint,
        samples=j,
        duration_s=duration_s,
        sources=sources or [],
        rest_to_rest=rest_to_rest,
    )


_ARRAYS = (
    "phi",
    "eigenvalues",
    "vaf",
    "rmse_rad",
    "mean",
    "coefficients",
    "task_q0",
    "task_target",
)


def save_primitives(p: Primitives, path: str | Path) -> None:
    """Write ``p`` to a new HDF5 file at ``path`` (refuses an existing file; atomic)."""
    path = Path(path)
    if path.exists():
        raise DatabaseError(f"{path}: exists; choose another name for the primitives file")

    def fill(f: h5py.File) -> None:
        f.attrs.update(
            schema=SCHEMA,
            schema_version=SCHEMA_VERSION,
            primopt_version=__version__,
            k_max=p.k_max,
            samples=p.samples,
            n_joints=int(p.phi.shape[1]),
            duration_s=p.duration_s,
            centered=p.centered,
            per_joint=p.per_joint,
            rest_to_rest=p.rest_to_rest,
            model_sha256=p.model_sha256,
            sources=json.dumps(p.sources),
        )
        if p.arm is not None:
            f.attrs["arm"] = json.dumps(p.arm)
        if p.duration_model is not None:
            f.attrs["duration_model"] = json.dumps(p.duration_model)
        for name in _ARRAYS:
            f.create_dataset(name, data=getattr(p, name))
        if p.task_group is not None:
            groups = np.asarray(p.task_group, dtype=object)
            f.create_dataset("task_group", data=groups, dtype=h5py.string_dtype("utf-8"))

    write_atomically(path, fill, replace=False)


def load_primitives(path: str | Path) -> Primitives:
    """Read a primitives file written by :func:`save_primitives`."""
    path = Path(path)
    with open_hdf5(path, "primitives") as f:
        if f.attrs.get("schema") != SCHEMA:
            raise DatabaseError(f"{path}: not a primopt primitives file")
        if int(f.attrs.get("schema_version", 0)) > SCHEMA_VERSION:
            raise DatabaseError(f"{path}: newer schema than primopt {__version__} reads")
        try:
            arrays = {name: np.array(f[name], dtype=float) for name in _ARRAYS}
            _check_finite(path, arrays)
            groups = _read_groups(path, f, len(arrays["task_q0"]))
            sources = _json_attr(f, "sources", list)
            _refuse_older_convention(path, sources)
            return Primitives(
                **arrays,
                centered=bool(f.attrs["centered"]),
                per_joint=bool(f.attrs["per_joint"]),
                samples=int(f.attrs["samples"]),
                duration_s=float(f.attrs["duration_s"]),
                sources=sources,
                arm=_json_attr(f, "arm", dict) if "arm" in f.attrs else None,
                task_group=groups,
                duration_model=_duration_attr(f),
                rest_to_rest=bool(f.attrs.get("rest_to_rest", False)),
            )
        except (KeyError, ValueError, TypeError) as error:
            raise DatabaseError(f"{path}: corrupt primitives file ({error})") from error


def _refuse_older_convention(path: Path, sources: list[dict[str, Any]]) -> None:
    """Refuse primitives of recorded sources in an older joint convention (one line).

    A recorded source without the ``joint_convention`` key was extracted before the
    convention: which calibration it had is not known, so it is refused.
    """
    for source in sources:
        if source.get("model_name") != RECORDED_HUMAN_MODEL:
            continue
        convention = source.get("joint_convention")
        calibration = source.get("calibration") if "joint_convention" in source else "full"
        refusal = convention_refusal(str(path), convention, calibration)
        if refusal:
            raise DatabaseError(refusal)


def _duration_attr(f: h5py.File) -> dict[str, object] | None:
    """The ``duration_model`` attribute of ``f`` checked as one, or None if absent."""
    from primopt.durations import DurationModel

    if "duration_model" not in f.attrs:
        return None
    value = _json_attr(f, "duration_model", dict)
    return DurationModel.from_dict(value).to_dict()  # ValueError if it is not one


def _json_attr(f: h5py.File, name: str, kind: type) -> Any:
    """The JSON attribute ``name`` of ``f``, checked of ``kind`` (a list: of objects).

    Raises ValueError naming the attribute (the caller names the file).
    """
    try:
        value = loads(str(f.attrs[name]))  # depth-bounded
    except ValueError as error:
        raise ValueError(f"{name} attribute is not JSON ({error})") from error
    if not isinstance(value, kind) or (
        kind is list and not all(isinstance(item, dict) for item in value)
    ):
        expected = "a list of objects" if kind is list else "an object"
        got = "a list holding non-objects" if isinstance(value, list) else type(value).__name__
        raise ValueError(f"{name} attribute is JSON {got}, expected JSON {expected}")
    for i, item in enumerate(value if kind is list else ()):
        movements = item.get("movements")
        if not isinstance(item.get("path"), str) or not _is_count(movements):
            raise ValueError(
                f"{name}[{i}] has path {item.get('path')!r} and movements {movements!r}, "
                "expected a path string and a count >= 0"
            )
    return value


def _is_count(value: object) -> bool:
    """Whether ``value`` is an integer >= 0 (not a bool)."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _read_groups(path: Path, f: h5py.File, m: int) -> np.ndarray | None:
    """The optional ``task_group`` dataset: (m,) str, or None in files without it."""
    if "task_group" not in f:
        return None
    dataset = f["task_group"]
    if not isinstance(dataset, h5py.Dataset):
        kind = "a group"
    elif h5py.check_string_dtype(dataset.dtype) is None or dataset.shape != (m,):
        kind = f"{dataset.dtype} of shape {dataset.shape}"
    else:
        return np.asarray(dataset.asstr()[()], dtype=np.str_)
    raise DatabaseError(
        f"{path}: corrupt primitives file (task_group is {kind}, expected ({m},) strings, "
        "one per source movement)"
    )


def _check_finite(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Refuse inconsistent shapes and nan/inf in a primitives file.

    The task arrays may be all nan (primitives fitted without known tasks).
    """
    phi, coefficients = arrays["phi"], arrays["coefficients"]
    if phi.ndim != 3 or 0 in phi.shape:
        raise DatabaseError(f"{path}: corrupt primitives file (phi has shape {phi.shape})")
    k, n, j = phi.shape
    m = coefficients.shape[0] if coefficients.ndim else -1
    expected = {
        "vaf": [(k,)],
        "rmse_rad": [(k,)],
        "eigenvalues": [(k,), (k, n)],
        "mean": [(n, j)],
        "coefficients": [(m, k), (m, k, n)],
        "task_q0": [(m, n)],
        "task_target": [(m, 3)],
    }
    for name, shapes in expected.items():
        if arrays[name].shape not in shapes:
            raise DatabaseError(
                f"{path}: corrupt primitives file ({name} has shape {arrays[name].shape}, "
                f"expected {' or '.join(map(str, shapes))} for phi of shape {phi.shape})"
            )
    for name, arr in arrays.items():
        if name in ("task_q0", "task_target") and np.all(np.isnan(arr)):
            continue
        if not np.all(np.isfinite(arr)):
            raise DatabaseError(
                f"{path}: corrupt primitives file ({name} has nan or inf values, "
                "expected finite numbers)"
            )
