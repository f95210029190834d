"""Why reach answers on a new person's arm peak late or early: the answer, its reference, the prior.

For each answer of ``primopt reach --tasks ... --json`` (one JSON object a line) on a
human model: the answer's peak-speed time and path ratio (its ``likeness`` block), those of
its reference path g (the prior movement's hand path with its end error spread along the
minimum-jerk profile, docs/reach.md) and those of the prior mean's own movement (the hand
path of the prior mean weights, recomputed here with ``reach``'s defaults for recorded
primitives), with the prior movement's length and end error over the straight distance.
Prints one row per answer and a summary; ``--figure`` writes the hand speed profiles of the
answers outside their recorded range (answer, reference, minimum-jerk) as a PNG.

    python scripts/newpeople_profiles.py out/human_p.h5 MODEL.urdf ANSWERS.jsonl --figure out.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from primopt.human.model import human_arm
from primopt.metrics import hand_speed, min_jerk, path_ratio, peak_speed_time
from primopt.primitives import load_primitives
from primopt.reach.defaults import HUMAN_PRIOR_WEIGHT
from primopt.reach.prior import RECORDED_SCALES
from primopt.reach.reacher import Reacher, ReachSettings


def rows(primitives: Path, urdf: Path, answers: Path) -> list[dict]:
    """One row of measures per answer (see the module docstring)."""
    arm = human_arm(urdf)
    settings = ReachSettings(
        k=20, reference="prior", prior_weight=HUMAN_PRIOR_WEIGHT, prior_scales=RECORDED_SCALES
    )
    reacher = Reacher(arm, load_primitives(primitives), settings)
    out = []
    for line in answers.read_text().splitlines():
        answer = json.loads(line)
        q0, target = np.array(answer["q0"]), np.array(answer["target"])
        hand, ref = np.array(answer["hand"]), np.array(answer["reference"])
        t = np.linspace(0.0, 1.0, len(hand))
        prior = np.array(
            [arm.hand(q) for q in reacher.postures(q0, reacher.prior.mean(q0, target))]
        )
        straight = float(np.linalg.norm(target - hand[0]))
        likeness = answer["likeness"]
        out.append(
            {
                "index": answer["index"],
                "straight_m": straight,
                "outside": likeness["outside"],
                "answer": (likeness["peak_speed_time"]["value"], likeness["path_ratio"]["value"]),
                "reference": (peak_speed_time(ref, t), path_ratio(ref)),
                "prior": (peak_speed_time(prior, t), path_ratio(prior)),
                "prior_length": float(np.linalg.norm(prior[-1] - prior[0])) / straight,
                "prior_end_error": float(np.linalg.norm(target - prior[-1])) / straight,
                "speeds": (hand, ref, t),
            }
        )
    return out


def figure(measured: list[dict], path: Path) -> None:
    """The hand speed profiles of the answers outside their range, one panel each (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bad = [r for r in measured if r["outside"]] or measured[:1]
    cols = min(4, len(bad))
    fig, axes = plt.subplots(
        -(-len(bad) // cols), cols, figsize=(4 * cols, 3 * -(-len(bad) // cols))
    )
    for ax, r in zip(np.ravel(axes), bad, strict=False):
        hand, ref, t = r["speeds"]
        for path_, label in (
            (hand, "answer"),
            (ref, "reference"),
            (min_jerk(hand[0], hand[-1], t), "min-jerk"),
        ):
            ax.plot(t, hand_speed(path_, t), label=label)
        ax.axvspan(0.25, 0.59, color="g", alpha=0.08)
        ax.set_title(
            f"#{r['index']} {r['straight_m']:.2f} m: {', '.join(r['outside'])}", fontsize=8
        )
    np.ravel(axes)[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=70)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("primitives", type=Path)
    parser.add_argument("model", type=Path, help="the human model URDF the answers are on")
    parser.add_argument("answers", type=Path, help="primopt reach --tasks ... --json output")
    parser.add_argument("--figure", type=Path, help="write the speed profiles (PNG) here")
    args = parser.parse_args()
    measured = rows(args.primitives, args.model, args.answers)
    print(
        "index straight_m answer pt/pr reference pt/pr prior pt/pr prior length/end-error outside"
    )
    for r in measured:
        print(
            f"{r['index']:5d} {r['straight_m']:.3f}  {r['answer'][0]:.2f}/{r['answer'][1]:.2f}  "
            f"{r['reference'][0]:.2f}/{r['reference'][1]:.2f}  "
            f"{r['prior'][0]:.2f}/{r['prior'][1]:.2f}"
            f"  {r['prior_length']:.2f}/{r['prior_end_error']:.2f}  {','.join(r['outside'])}"
        )
    follow = sum(abs(r["answer"][0] - r["reference"][0]) <= 0.1 for r in measured)
    summary = {
        "answers": len(measured),
        "outside": sum(bool(r["outside"]) for r in measured),
        "peak_time_within_0.1_of_reference": follow,
        "prior_length_median": float(np.median([r["prior_length"] for r in measured])),
        "prior_end_error_median": float(np.median([r["prior_end_error"] for r in measured])),
    }
    print(json.dumps(summary))
    if args.figure is not None:
        figure(measured, args.figure)


if __name__ == "__main__":
    main()
