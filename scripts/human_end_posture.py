"""Where the human method's remaining error lies, and how much of it a reach query can predict.

On a recorded database (``primopt import-mocap``), leave-one-participant-out as in
``primopt bench human``:

1. the human method's end-posture error per joint (RMS, rad) and the share of its squared
   error that is each person's mean for one arm over both tasks (a person's habit);
2. each joint's end posture predicted from the other people (nested: a person's offsets are
   always taken from people other than them): the target alone (the GP of the end postures on
   the target) against the target and the person's start-posture offset (the slope of the
   other people, :class:`primopt.reach.prior.StartOffset`), RMS rad;
3. the person's arm model: how well any single parameter of its joint placements (each
   translation and rotation-vector component, m and rad) predicts a model's mean end error
   of the human method, leave-one-participant-out (ratio of RMS to the error's own RMS);
4. bounds: the human method with its prior mean's end posture set to the RECORDED one on
   some joints (not a method: how far knowing them would go), median joint RMSE.

Prints one JSON line.

    OPENBLAS_NUM_THREADS=1 python scripts/human_end_posture.py out/human.h5 --k 20
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import pinocchio as pin

from primopt.database import read_database
from primopt.human.bench import fold_primitives, run
from primopt.human.model import human_arm
from primopt.reach.prior import StartOffset, WeightPrior
from primopt.reach.reacher import Reacher, ReachSettings

#: Joint subsets of the bounds (indices in the recorded joint order).
BOUNDS = {"wrist": [5], "the other five": [0, 1, 2, 3, 4], "all six": [0, 1, 2, 3, 4, 5]}


@dataclasses.dataclass(frozen=True)
class RecordedEnd(StartOffset):
    """A StartOffset whose predicted end posture is the recorded one (``current[0]``, rad)."""

    current: list = dataclasses.field(default_factory=list)

    def end_posture(self, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The recorded end posture of the query being solved."""
        return self.current[0]


def _gp_residuals(x: np.ndarray, y: np.ndarray, groups: np.ndarray, noise: float) -> np.ndarray:
    """Residuals of y (M, m) on x (M, d) by a unit-scale GP, each group predicted by the others."""
    out = np.empty_like(y)
    d2 = np.sum((x[:, None] - x[None]) ** 2, axis=-1)
    for g in set(groups.tolist()):
        rows = groups == g
        mean = y[~rows].mean(axis=0)
        gram = np.exp(-0.5 * d2[np.ix_(~rows, ~rows)]) + noise * np.eye(np.count_nonzero(~rows))
        fitted = np.exp(-0.5 * d2[np.ix_(rows, ~rows)]) @ np.linalg.solve(gram, y[~rows] - mean)
        out[rows] = y[rows] - mean - fitted
    return out


def predictability(q, target, who, scales: dict) -> dict[str, list[float]]:
    """RMS (rad, per joint) of the end posture predicted from others: target alone / + offset.

    ``scales`` the prior scales of each left-out person's fold (its l_x and noise are used).
    """
    n = q.shape[1]
    none, offset = [], []
    for person in sorted(set(who.tolist())):
        _, length_x, noise = scales[person]
        train, test = who != person, who == person
        x = target / length_x
        postures = np.hstack([q[:, :, 0], q[:, :, -1]])
        inner = _gp_residuals(x[train], postures[train], who[train], noise)
        start, finish = inner[:, :n], inner[:, n:]
        slope = np.sum(start * finish, 0) / np.sum(start**2, 0)
        both = np.vstack([x[train], x[test]])
        labels = np.concatenate([who[train], who[test]])
        outer = _gp_residuals(both, np.vstack([postures[train], postures[test]]), labels, noise)
        outer = outer[np.count_nonzero(train) :]
        none.append(outer[:, n:])
        offset.append(outer[:, n:] - slope * outer[:, :n])
    return {
        "target": np.sqrt(np.mean(np.vstack(none) ** 2, 0)).round(3).tolist(),
        "target + start offset": np.sqrt(np.mean(np.vstack(offset) ** 2, 0)).round(3).tolist(),
    }


def geometry(arms: dict, names: np.ndarray, error: np.ndarray) -> list[float]:
    """Per joint: the best single model parameter's LOPO RMS over the mean error's RMS."""
    models = sorted(arms)
    features = []
    for name in models:
        model = arms[name].model
        placements = [model.jointPlacements[j] for j in range(1, model.njoints)]
        placements.append(model.frames[arms[name].tip_id].placement)
        values = [np.r_[p.translation, pin.log3(p.rotation)] for p in placements]
        features.append(np.concatenate(values))
    features = np.array(features)
    features = features[:, np.ptp(features, axis=0) > 1e-9]  # those that vary across models
    bias = np.array([error[names == m].mean(axis=0) for m in models])
    person = np.array([m.split("_")[1] for m in models])
    best = []
    for j in range(bias.shape[1]):
        ratios = []
        for f in features.T:
            pred = np.zeros(len(models))
            for p in set(person.tolist()):
                train = person != p
                coef = np.polyfit(f[train], bias[train, j], 1)
                pred[~train] = np.polyval(coef, f[~train])
            ratios.append(np.sqrt(np.mean((bias[:, j] - pred) ** 2) / np.mean(bias[:, j] ** 2)))
        best.append(round(float(np.min(ratios)), 2))
    return best


def bounds(db, arms, fk_target, k: int) -> dict[str, float]:
    """Median joint RMSE of the human method with recorded end postures on joint subsets."""
    q, who, names = db.q, db.labels["participant"], db.labels["model_name"]
    rmse = {label: [] for label in BOUNDS}
    for person in sorted(set(who.tolist())):
        train = who != person
        prims = fold_primitives(q[train], fk_target[train], k)
        scales, _ = WeightPrior.select(prims, k, who[train])
        fitted = WeightPrior.fit(prims, k, scales, groups=who[train])
        settings = ReachSettings(k=k, reference="prior", prior_weight=0.1, prior_scales=scales)
        offset = fitted.start_offset
        fields = {f.name: getattr(offset, f.name) for f in dataclasses.fields(StartOffset)}
        for label, joints in BOUNDS.items():
            fields["joints"] = np.isin(np.arange(q.shape[1]), joints)
            end = RecordedEnd(**fields, current=[None])
            prior = dataclasses.replace(fitted, start_offset=end)
            for i in np.flatnonzero(who == person):
                end.current[0] = q[i, :, -1]
                reacher = Reacher(arms[str(names[i])], prims, settings, prior)
                result = reacher.solve(q[i, :, 0], fk_target[i])
                rmse[label].append(float(np.sqrt(np.mean((result.q - q[i].T) ** 2))))
    return {label: round(float(np.median(v)), 4) for label, v in rmse.items()}


def main() -> None:
    """Parse the arguments, print the analysis as one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("database", metavar="DB.h5")
    parser.add_argument("--k", type=int, default=20, help="primitives K [20]")
    args = parser.parse_args()
    db = read_database(args.database)
    bench = run(args.database, k=args.k, methods=("human",))
    folder = f"{args.database[: -len('.h5')]}_models"
    names = np.asarray(db.labels["model_name"]).astype(str)
    arms = {m: human_arm(f"{folder}/{m}.urdf", m) for m in set(names.tolist())}
    fk_target = np.array([arms[names[i]].hand(db.q[i, :, -1]) for i in range(len(db.q))])
    index = {t: i for i, t in enumerate(db.labels["trial"].tolist())}
    error = np.zeros((len(db.q), db.q.shape[1]))
    for row in bench.rows:
        error[index[row.trial]] = row.end_error_rad
    habit = np.zeros_like(error)
    for m in set(names.tolist()):
        habit[names == m] = error[names == m].mean(axis=0)
    who = np.asarray(db.labels["participant"]).astype(str)
    out = {
        "joint_rmse_rad": round(bench.summary()["human"]["joint_rmse_rad"], 4),
        "end_error_rms_rad": np.sqrt(np.mean(error**2, 0)).round(3).tolist(),
        "person_arm_share": (np.sum(habit**2, 0) / np.sum(error**2, 0)).round(2).tolist(),
        "end_posture_from_others_rms_rad": predictability(db.q, fk_target, who, bench.scales),
        "best_model_parameter_ratio": geometry(arms, names, error),
        "bounds_joint_rmse_rad": bounds(db, arms, fk_target, args.k),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
