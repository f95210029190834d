"""Whether a reach task among obstacles can be done with the clearance at all (bench_scenes).

The reach answers from a span of primitives; whether a task it does not answer ``ok`` has a
clear movement at all is told apart from the primitives, by the energy optimum with the same
scene (``synthesize --obstacles``: :class:`primopt.synthesis.ocp.Synthesizer` with the scene's
:class:`primopt.synthesis.clearance.OptimumClearance`, its answer checked by coal as the
reach's). The rule, one for every arm and scene (:func:`shown_reachable`): a task is *shown
reachable* when the constrained optimum converges with the clearance kept (coal's check)

1. from its usual initial guess (the minimum-jerk joint path to an IK posture at the target),
2. else from the minimum-jerk joint path to each end posture found with the clearance
   (:func:`clear_end_postures`: SLSQP on the end posture alone, the hand on the target, every
   moving capsule's closed-form distance to the obstacles at least the clearance plus
   :data:`END_EXTRA_M`, inside the joint limits; from the free answer's end posture, the
   optimum's IK posture and :data:`END_SEEDS` uniform ones), at most :data:`END_STARTS` of
   them,

or when the reach's own answer is ``ok`` (a movement checked clear by coal is a witness too:
the bench asks the optimum only of the tasks the reach does not answer ``ok``). A task where
neither finds one is *not shown reachable*: counted apart, not dropped, and not proven
unreachable (Ipopt's infeasibility and SLSQP's are local).

    from scene_reachability import shown_reachable  # (a script beside bench_scenes.py)
"""

from __future__ import annotations

import json

import numpy as np
from scipy.optimize import minimize

from primopt.movement import Task
from primopt.reach.clearance import AskedClearance, PairColumns
from primopt.reach.reacher import Reacher
from primopt.synthesis.clearance import OptimumClearance
from primopt.synthesis.ocp import Synthesizer, end_posture

#: End postures asked this much more than the clearance (m): room for the path's margin.
END_EXTRA_M = 0.005
#: Uniform seeds of the end-posture search besides the free end and the IK posture.
END_SEEDS = 8
#: End postures with the clearance tried as the optimum's starts at most.
END_STARTS = 2
#: A found end posture's hand is this near the target at most, m.
END_TOL_M = 1e-6


def clear_end_postures(
    reacher: Reacher,
    asked: AskedClearance,
    target: np.ndarray,
    seeds: list[np.ndarray],
    uniform: int = END_SEEDS,
    most: int = END_STARTS,
) -> list[np.ndarray]:
    """End postures (n,) rad with the hand on ``target`` and the clearance kept, distinct.

    SLSQP from each seed (then ``uniform`` postures drawn uniformly in the limits, seeded):
    the least squared distance from the seed, the hand on the target (to :data:`END_TOL_M`),
    every moving capsule at least the clearance plus :data:`END_EXTRA_M` from every
    obstacle (the closed forms of :class:`primopt.reach.clearance.PairColumns`), inside the
    joint limits. At most ``most`` found, each 0.1 rad (max norm) from the others.
    """
    arm = reacher.arm
    columns = PairColumns(reacher.capsules, asked, [])
    bound = asked.clearance_m + END_EXTRA_M
    rng = np.random.default_rng(0)
    uniform = rng.uniform(arm.lower, arm.upper, size=(uniform, arm.n))
    found: list[np.ndarray] = []
    for seed in [*seeds, *uniform]:
        seed = np.clip(seed, arm.lower, arm.upper)
        out = minimize(
            lambda q, s=seed: float(np.sum((q - s) ** 2)),
            seed,
            method="SLSQP",
            bounds=list(zip(arm.lower, arm.upper, strict=True)),
            constraints=[
                {"type": "eq", "fun": lambda q: arm.hand(q) - target},
                {"type": "ineq", "fun": lambda q: columns.contacts(q[None]).distance[0] - bound},
            ],
            options={"maxiter": 200},
        )
        q = np.clip(out.x, arm.lower, arm.upper)
        on = np.linalg.norm(arm.hand(q) - target) <= END_TOL_M
        clear = columns.contacts(q[None]).distance[0].min() >= asked.clearance_m
        if on and clear and all(np.abs(q - other).max() > 0.1 for other in found):
            found.append(q)
            if len(found) == most:
                break
    return found


def shown_reachable(
    reacher: Reacher,
    synthesizers: dict,
    asked: AskedClearance,
    task: Task,
    free_end: np.ndarray,
) -> dict[str, object]:
    """Whether ``task`` is shown reachable with ``asked`` (the module's rule), and how.

    ``synthesizers`` a cache of the scene's constrained optimum by scene (filled here: the
    keys its JSON text) with ``"muscles"`` and ``"settings"`` of the free optimum;
    ``free_end`` (n,) rad the free reach's end posture (a seed of the end-posture search).
    Returns ``reachable`` (bool), ``by`` (``optimum``, ``optimum from a clear end posture``
    or None),
    ``optimum_statuses`` (each start's), ``clear_end_postures`` (how many found; None when
    not searched) and ``optimum_s`` (s, the optimum's solves).
    """
    key = json.dumps(asked.scene.to_dict(), sort_keys=True)
    if key not in synthesizers:
        synthesizers[key] = Synthesizer(
            reacher.arm,
            synthesizers["muscles"],
            synthesizers["settings"],
            clearance=OptimumClearance(reacher.arm, asked),
        )
    solver = synthesizers[key]
    statuses, seconds = [], 0.0
    best = solver.solve(task)[0]
    statuses.append(best.status)
    seconds += best.solve_s
    verdict = {"reachable": False, "by": None, "clear_end_postures": None}
    if best.converged:
        verdict |= {"reachable": True, "by": "optimum"}
    else:
        seeds = [free_end, end_posture(reacher.arm, task)]
        ends = clear_end_postures(reacher, asked, task.target, seeds)
        verdict["clear_end_postures"] = len(ends)
        for q_end in ends:
            best = solver.solve(task, solver.initial_guess(task, q_end))[0]
            statuses.append(best.status)
            seconds += best.solve_s
            if best.converged:
                verdict |= {"reachable": True, "by": "optimum from a clear end posture"}
                break
    return verdict | {"optimum_statuses": statuses, "optimum_s": seconds}
