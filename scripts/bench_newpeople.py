"""Reaches on the arms of people who were never recorded, as a new user makes them.

The two made-up people of issue 24 (``primopt human-model``: 1.58 m 52 kg F and 1.92 m 95 kg
M), both arms, primitives of the shared recordings (``primopt extract`` of an
``import-mocap`` database), 36 targets in front of the shoulder at 60-90 % of the arm's
length (4 distances x 3 azimuths x 3 elevations, :func:`targets`) from the recorded median
start posture. Each arm is run twice through ``primopt reach --tasks ... --json`` (a
subprocess, the command a user runs): on the model ``human-model`` writes (anatomical joint
limits) and on the same model with the former +-pi placeholder limits, for comparison.

Every answer is checked independently of the reach code: the fingertip of its last posture
by pinocchio's FK of the URDF against the target; every sample against the anatomical ranges
(:data:`primopt.human.model.ANATOMICAL_RANGES_DEG`) and against the recorded people's angles
+-10 deg (the primitives' source databases); the geometric elbow flexion
(:func:`primopt.human.model.elbow_flexion_angle`, < 0 is hyperextension); the likeness block
and the duration the command reports. Prints a table and one JSON line.

    python scripts/bench_newpeople.py out/primitives.h5 --out out/newpeople
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pinocchio as pin

from primopt.database import read_database
from primopt.human.model import (
    ANATOMICAL_RANGES_DEG,
    JOINTS,
    LIMIT_SLACK_RAD,
    BasePlacement,
    arm_segments,
    elbow_flexion_angle,
    human_arm,
    human_urdf,
    new_person,
    outside_limits,
)
from primopt.primitives import load_primitives

#: The made-up people: (code, stature m, mass kg, sex).
PEOPLE = (("f158", 1.58, 52.0, "F"), ("m192", 1.92, 95.0, "M"))
#: Target distances from the shoulder, fractions of the arm's length (shoulder to fingertip).
FRACTIONS = (0.6, 0.7, 0.8, 0.9)
#: Target directions from the shoulder: azimuth (toward the midline +) and elevation, deg.
AZIMUTHS, ELEVATIONS = (-20.0, 0.0, 20.0), (-20.0, 0.0, 20.0)
#: The likeness measures summarised (medians over the answers).
MEASURES = ("start_speed_ratio", "end_speed_ratio", "speed_peaks", "path_ratio", "peak_speed_time")
#: Slack of the limit checks (rad): a solver meets its bounds to this.
SLACK = LIMIT_SLACK_RAD


def targets(arm_length_m: float) -> np.ndarray:
    """The 36 targets (36, 3) m in the arm frame: shoulder at the origin, x forward, y left."""
    out = []
    for fraction in FRACTIONS:
        for az in np.radians(AZIMUTHS):
            for el in np.radians(ELEVATIONS):
                direction = [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
                out.append(fraction * arm_length_m * np.array(direction))
    return np.array(out)


def recorded_ranges(primitives) -> np.ndarray:
    """The recorded people's joint ranges (6, 2) rad over the primitives' source databases."""
    qs = [read_database(s["path"]).q for s in primitives.sources]
    q = np.concatenate([np.moveaxis(x, 1, 2).reshape(-1, 6) for x in qs])
    return np.stack([q.min(axis=0), q.max(axis=0)], axis=1)


def _reach(primitives: Path, urdf: Path, tasks: Path) -> list[dict]:
    """The JSON answers of ``primopt reach --tasks`` on the model ``urdf``."""
    command = [sys.executable, "-m", "primopt.cli", "reach", "--primitives", str(primitives)]
    command += ["--model", str(urdf), "--tasks", str(tasks), "--json"]
    run = subprocess.run(command, capture_output=True, text=True, timeout=3600, check=False)
    answers = [json.loads(line) for line in run.stdout.splitlines() if line.startswith("{")]
    if not answers:
        raise RuntimeError(f"reach gave no answer (exit {run.returncode}): {run.stderr[-500:]}")
    return answers


def check(answers: list[dict], urdf: Path, recorded: np.ndarray) -> dict[str, object]:
    """The independent checks and the likeness summary of one arm's answers."""
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    tip = model.getFrameId("fingertip")
    anatomy = np.radians([ANATOMICAL_RANGES_DEG[name] for name, _ in JOINTS])
    arm = human_arm(urdf)
    final, outside_anatomy, outside_recorded, elbow, wrist = [], 0, 0, [], []
    errors = sum(a["status"] == "error" for a in answers)
    answers = [a for a in answers if a["status"] != "error"]
    for a in answers:
        q = np.array(a["q"])
        pin.framesForwardKinematics(model, data, q[-1])
        final.append(float(np.linalg.norm(data.oMf[tip].translation - np.array(a["target"]))))
        outside_anatomy += outside_limits(q, anatomy, SLACK)
        outside_recorded += outside_limits(q, recorded + np.radians([-10.0, 10.0]), SLACK)
        elbow.append(float(np.min(elbow_flexion_angle(arm, q))))
        wrist.append(float(np.max(np.abs(q[:, 5]))))
    likeness = {
        name: float(np.median([a["likeness"][name]["value"] for a in answers if "likeness" in a]))
        for name in MEASURES
        if any("likeness" in a for a in answers)
    }
    statuses = [a["status"] for a in answers]
    return {
        "answers": len(answers) + errors,
        "errors": errors,
        "ok": statuses.count("ok"),
        "statuses": {s: statuses.count(s) for s in sorted(set(statuses))},
        "fk_final_error_max_m": max(final),
        "outside_anatomical": outside_anatomy,
        "outside_recorded_10deg": outside_recorded,
        "elbow_min_deg": float(np.degrees(min(elbow))),
        "hyperextended": int(sum(e < -SLACK for e in elbow)),
        "wrist_abs_max_deg": float(np.degrees(max(wrist))),
        "likeness_median": likeness,
        "likeness_outside": sum(bool(a.get("likeness", {}).get("outside")) for a in answers),
        "likeness_outside_by_measure": _outside_by_measure(answers),
        "limits_used": dict(sorted(Counter(str(a.get("limits")) for a in answers).items())),
        "duration_s": [
            min(a["duration_s"] for a in answers),
            max(a["duration_s"] for a in answers),
        ],
        "duration_source": sorted({a["duration_source"] for a in answers}),
    }


def _outside_by_measure(answers: list[dict]) -> dict[str, dict[str, int]]:
    """Per likeness measure, the answers below its recorded p10 and above its p90."""
    counts: dict[str, dict[str, int]] = {}
    for a in answers:
        block = a.get("likeness", {})
        for name in block.get("outside", []):
            entry = block[name]
            side = (
                "below" if entry["p10"] is not None and entry["value"] < entry["p10"] else "above"
            )
            counts.setdefault(name, {"below": 0, "above": 0})[side] += 1
    return counts


def bench(
    primitives_path: str | Path,
    out: str | Path,
    fractions: tuple[float, ...] = FRACTIONS,
    people: tuple[tuple[str, float, float, str], ...] = PEOPLE,
) -> list[dict]:
    """Run every person, side and limit variant; return one row per (person, side, limits).

    ``fractions``: the target distances kept (a subset of :data:`FRACTIONS`, 9 targets each);
    ``people``: the people run (a subset of :data:`PEOPLE`).
    """
    primitives_path, out = Path(primitives_path), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    primitives = load_primitives(primitives_path)
    recorded = recorded_ranges(primitives)
    q0 = np.median(primitives.task_q0, axis=0)
    rows = []
    for code, height, mass, sex in people:
        person = new_person(height, mass, sex, code=code)
        for side in ("right", "left"):
            length = sum(s.length_m for s in arm_segments(person, side))
            chosen = [
                t
                for t, f in zip(targets(length), np.repeat(FRACTIONS, 9), strict=True)
                if f in fractions
            ]
            tasks = out / f"{code}_{side}_tasks.json"
            tasks.write_text(
                json.dumps([{"q0": q0.tolist(), "target": t.tolist()} for t in chosen])
            )
            for limits in ("anatomical", "pi"):
                bounds = None if limits == "anatomical" else np.tile([-np.pi, np.pi], (6, 1))
                urdf = out / f"{code}_{side}_{limits}.urdf"
                urdf.write_text(human_urdf(person, side, BasePlacement.identity(), bounds))
                answers = _reach(primitives_path, urdf, tasks)
                rows.append(
                    {"person": code, "side": side, "limits": limits}
                    | check(answers, urdf, recorded)
                )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("primitives", help="primitives of a recorded database (primopt extract)")
    parser.add_argument("--out", default="newpeople", help="folder for the models and tasks")
    args = parser.parse_args()
    rows = bench(args.primitives, args.out)
    print(
        "person side limits      ok  outside-anat  outside-rec+-10  elbow-min  wrist|max|  like-out"
    )
    for r in rows:
        print(
            f"{r['person']:6} {r['side']:5} {r['limits']:10} {r['ok']:2}/{r['answers']:2} "
            f"{r['outside_anatomical']:6} {r['outside_recorded_10deg']:12} "
            f"{r['elbow_min_deg']:12.1f} {r['wrist_abs_max_deg']:10.1f} {r['likeness_outside']:6}"
        )
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
