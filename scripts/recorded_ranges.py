"""The recorded reaches against the anatomical ranges, and the duration model's fit quality.

On a recorded database (``primopt import-mocap``, with its ``<stem>_models`` folder):

1. every stored sample (J per movement) of every joint against the anatomical ranges
   (:data:`primopt.human.model.ANATOMICAL_RANGES_DEG`), per side: the recorded extremes and
   how many samples (and movements) fall below / above the range;
2. each calibrated model's limits (the ranges widened to the person's recordings) and its
   geometric elbow flexion (:func:`primopt.human.model.elbow_flexion_angle`) over the
   recorded samples and over its limit box of elbow x pronation angles (the only two joints
   it depends on), deg;
3. the duration model (:func:`primopt.durations.fit_durations`) on the recorded reaches:
   R^2 and RMS residual of the pooled and per-person fits, and the pooled fit's error on
   people it has not seen (leave-one-participant-out), with a constant (the other people's
   mean duration) for comparison.

Prints one JSON line.

    python scripts/recorded_ranges.py out/human.h5
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from primopt.database import read_database
from primopt.durations import fit_durations
from primopt.human.model import (
    ANATOMICAL_RANGES_DEG,
    JOINTS,
    anatomical_limits,
    elbow_flexion_angle,
    human_arm,
)

NAMES = [name for name, _ in JOINTS]


def against_ranges(q: np.ndarray, sides: np.ndarray) -> dict[str, dict[str, object]]:
    """Per side and joint: recorded range (deg) and samples / movements outside the range.

    Sides without movements are left out.
    """
    out: dict[str, dict[str, object]] = {}
    for side in ("right", "left"):
        chosen = q[sides == side]  # (m, 6, J)
        if not len(chosen):
            continue
        rows = {}
        for h, name in enumerate(NAMES):
            lo, hi = ANATOMICAL_RANGES_DEG[name]
            angles = np.degrees(chosen[:, h, :])
            below, above = angles < lo, angles > hi
            rows[name] = {
                "recorded_deg": [float(angles.min()), float(angles.max())],
                "range_deg": [lo, hi],
                "samples_below": int(below.sum()),
                "samples_above": int(above.sum()),
                "movements_outside": int((below | above).any(axis=1).sum()),
            }
        out[side] = {"samples": int(chosen.shape[0] * chosen.shape[2]), "joints": rows}
    return out


def models(db, folder: Path) -> dict[str, dict[str, object]]:
    """Each calibrated model's widened limits and its geometric elbow angle, deg."""
    out = {}
    for urdf in sorted(folder.glob("*.urdf")):
        arm = human_arm(urdf)
        side = "left" if urdf.stem.endswith("_left") else "right"
        q = db.q[db.labels["model_name"] == urdf.stem].transpose(0, 2, 1).reshape(-1, 6)
        grid = np.zeros((60 * 60, 6))
        e, p = np.meshgrid(
            np.linspace(arm.lower[3], arm.upper[3], 60), np.linspace(arm.lower[4], arm.upper[4], 60)
        )
        grid[:, 3], grid[:, 4] = e.ravel(), p.ravel()
        box = np.degrees(elbow_flexion_angle(arm, grid))
        recorded = np.degrees(elbow_flexion_angle(arm, q))
        widened = [
            NAMES[h]
            for h in range(6)
            if arm.lower[h] < anatomical_limits(side)[h, 0]
            or arm.upper[h] > anatomical_limits(side)[h, 1]
        ]
        out[urdf.stem] = {
            "limits_deg": np.degrees(np.c_[arm.lower, arm.upper]).round(2).tolist(),
            "widened": widened,
            "elbow_geometric_recorded_deg": [float(recorded.min()), float(recorded.max())],
            "elbow_geometric_box_min_deg": float(box.min()),
            "box_hyperextended_share": float(np.mean(box < 0.0)),
        }
    return out


def durations(db) -> dict[str, object]:
    """The duration model's fit and its leave-one-participant-out error (s)."""
    distance = np.linalg.norm(db.hand[:, :, -1] - db.hand[:, :, 0], axis=1)
    duration = np.asarray(db.labels["true_duration_s"], dtype=float)
    people = np.asarray(db.labels["participant"]).astype(str)
    model = fit_durations(distance, duration, people)
    pooled, constant = [], []
    for person in sorted(set(people)):
        held = people == person
        other = fit_durations(distance[~held], duration[~held], people[~held])
        pooled.append(duration[held] - (other.intercept_s + other.slope_s_per_m * distance[held]))
        constant.append(duration[held] - duration[~held].mean())
    pooled_e, constant_e = np.concatenate(pooled), np.concatenate(constant)
    return {
        "model": model.to_dict(),
        "duration_range_s": [float(duration.min()), float(duration.max())],
        "lopo_pooled_rms_s": float(np.sqrt(np.mean(pooled_e**2))),
        "lopo_constant_rms_s": float(np.sqrt(np.mean(constant_e**2))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("database", help="recorded database (primopt import-mocap)")
    args = parser.parse_args()
    path = Path(args.database)
    db = read_database(path)
    report = {
        "ranges": against_ranges(db.q, np.asarray(db.labels["arm"]).astype(str)),
        "models": models(db, path.with_name(f"{path.stem}_models")),
        "durations": durations(db),
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
