r"""Why a made-up person's reach leaves the joint range: its start, primitives or objective.

For the given targets of a tasks file (``scripts/bench_newpeople.py`` writes them), the reach
as ``primopt reach`` makes it (its defaults for recorded people's primitives) solved inside
each joint-range stage alone (the recorded range +-5 deg, then +-10 deg) from one start at a
time: the prior mean, the nearest source task's weights, and the range start
(:meth:`primopt.reach.reacher.Reacher.range_start`: the end posture that inverse kinematics
finds inside the stage's box on the target, made the end of the prior mean's movement by
least squares on the primitives' end rows). Per start: the answer's status, its final error
and iterations, its prior and path terms; for the range start also how far its own end
posture puts the fingertip from the target (pinocchio FK: whether the K primitives express
that posture) or that no posture inside the box reaches it. Usage:

    python scripts/newpeople_range_start.py out/human_p.h5 \
        out/newpeople/f158_right_anatomical.urdf out/newpeople/f158_right_tasks.json --targets 1,6,9
"""

from __future__ import annotations

import argparse
import copy
import json

import numpy as np
import pinocchio as pin

from primopt.cli import build_parser
from primopt.cli.reach import _primitives_arm, _reach_defaults, _recorded_human
from primopt.primitives import load_primitives
from primopt.reach.queries import duration_fields
from primopt.reach.reacher import Reacher, ReachSettings


def reacher_of(primitives: str, urdf: str, tasks: str) -> Reacher:
    """The reacher ``primopt reach --primitives ... --model ... --tasks ...`` builds."""
    args = build_parser().parse_args(
        ["reach", "--primitives", primitives, "--model", urdf, "--tasks", tasks]
    )
    prims = load_primitives(primitives)
    settings = ReachSettings(
        k=min(20, prims.k_max),
        likeness=_recorded_human(prims),
        **_reach_defaults(args, prims),
    )
    return Reacher(_primitives_arm(args, prims), prims, settings)


def stages(reacher: Reacher) -> list[tuple[str, Reacher]]:
    """The joint-range stages, each a reacher that answers inside its own range only."""
    alone = copy.copy(reacher)
    alone._wide = []  # noqa: SLF001 - no stage after it
    return [("joint range", alone)] + [s for s in reacher._stages() if s[0] != "arm"]  # noqa: SLF001


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("primitives")
    parser.add_argument("urdf")
    parser.add_argument("tasks")
    parser.add_argument("--targets", default="1,6,9", help="task indices, comma-separated")
    args = parser.parse_args()
    reacher = reacher_of(args.primitives, args.urdf, args.tasks)
    model = pin.buildModelFromUrdf(args.urdf)
    data, tip = model.createData(), model.getFrameId("fingertip")
    items = json.load(open(args.tasks))
    for i in (int(v) for v in args.targets.split(",")):
        q0, target = np.array(items[i]["q0"]), np.array(items[i]["target"])
        timing = duration_fields(reacher, q0, target, items[i].get("duration"), None)
        duration = timing["duration_s"]
        m = reacher.prior.mean(q0, target)
        for name, stage in stages(reacher):
            box = stage.range_start(q0, target, m)
            starts = {"prior mean": m, "nearest task": stage._nearest(q0, target)}  # noqa: SLF001
            line = f"#{i} {name}:"
            if box is None:
                line += " no posture inside the box on the target (inverse kinematics)"
            else:
                pin.framesForwardKinematics(model, data, stage.postures(q0, box)[-1])
                off = np.linalg.norm(data.oMf[tip].translation - target)
                line += f" the range start's own end {1e3 * off:.2g} mm from the target"
                starts["range start"] = box
            print(line)
            for label, x0 in starts.items():
                a = stage.solve(q0, target, x0, duration=duration)
                print(
                    f"    from the {label}: {a.status} ({a.solver}), final error "
                    f"{1e3 * a.final_error_m:.3g} mm, {a.iterations} iterations, path term "
                    f"{a.cost:.3f}, prior term {a.prior_cost:.3f} m"
                )


if __name__ == "__main__":
    main()
