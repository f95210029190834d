"""Which made-up people's targets can be reached inside the recorded angles +-10 deg at all.

``scripts/bench_newpeople.py`` checks every sample of an answer against the recorded
people's joint range widened by 10 deg (intersected here with the model's anatomical
limits). That box is convex and holds the start posture, so a target has an answer inside
it exactly when some posture inside it puts the fingertip on the target. This script
searches for one, per target: box-bounded least squares on the fingertip (pinocchio FK of
the URDF) from the start posture and from random postures in the box, and, as a check of the
local searches, the nearest fingertip of many random postures in the box. Usage:

    python scripts/newpeople_reachable.py out/human_p.h5 out/newpeople/f158_right_anatomical.urdf \
        out/newpeople/f158_right_tasks.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pinocchio as pin
from bench_newpeople import recorded_ranges
from scipy.optimize import least_squares

from primopt.primitives import load_primitives

#: The check's widening of the recorded range, deg.
MARGIN_DEG = 10.0
#: A target counts as reached within this distance, m.
REACHED_M = 1e-4


def nearest(
    urdf: str,
    box: np.ndarray,
    q0: np.ndarray,
    target: np.ndarray,
    starts: int,
    samples: int,
    rng: np.random.Generator,
) -> tuple[float, float, np.ndarray]:
    """(least-squares nearest distance m, sampled nearest distance m, its posture (6,) rad)."""
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    tip = model.getFrameId("fingertip")

    def hand(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[tip].translation.copy()

    lo, hi = box[:, 0], box[:, 1]
    guesses = [np.clip(q0, lo, hi)] + list(rng.uniform(lo, hi, (starts, len(lo))))
    best, best_q = np.inf, q0
    for g in guesses:
        fit = least_squares(
            lambda q: hand(q) - target, g, bounds=(lo, hi), xtol=1e-12, ftol=1e-12, gtol=1e-12
        )
        d = float(np.linalg.norm(hand(fit.x) - target))
        if d < best:
            best, best_q = d, fit.x
    sampled = min(
        float(np.linalg.norm(hand(q) - target)) for q in rng.uniform(lo, hi, (samples, len(lo)))
    )
    return best, sampled, best_q


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("primitives")
    parser.add_argument("urdf")
    parser.add_argument("tasks")
    parser.add_argument("--starts", type=int, default=20)
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    model = pin.buildModelFromUrdf(args.urdf)
    recorded = recorded_ranges(load_primitives(args.primitives)) + np.radians(
        [-MARGIN_DEG, MARGIN_DEG]
    )
    box = np.stack(
        [
            np.maximum(recorded[:, 0], model.lowerPositionLimit),
            np.minimum(recorded[:, 1], model.upperPositionLimit),
        ],
        axis=1,
    )
    print("box (deg):", np.degrees(box).round(1).tolist())
    unreached = 0
    for i, task in enumerate(json.load(open(args.tasks))):
        q0, target = np.array(task["q0"]), np.array(task["target"])
        d, sampled, q = nearest(args.urdf, box, q0, target, args.starts, args.samples, rng)
        if d > REACHED_M:
            unreached += 1
            at = [f"{v:.1f}" for v in np.degrees(q)]
            print(f"#{i}: nearest {1e3 * d:.1f} mm (sampled {1e3 * sampled:.1f} mm), at {at} deg")
    print(
        f"{unreached} of {i + 1} targets not reachable inside the box (least squares from "
        f"{args.starts + 1} starts; nearest > {1e3 * REACHED_M:.1f} mm)"
    )


if __name__ == "__main__":
    main()
