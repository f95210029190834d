"""Human-likeness of generated movements, scored against the energy-optimal movement of each task.

A generated joint path q (J, n) of a task (q0, target) is compared with the optimum of the
same task from the reaching OCP (the lowest-cost solution of a multi-start solve, the optimum
not being unique): joint RMSE to it, and the effort of q itself when the muscle model tracks
it (:meth:`primopt.synthesis.ocp.Synthesizer.track`) relative to the optimum's; next to the
hand-space measures of the paper (final error, straightness, time of peak speed).
May use: numpy, :mod:`primopt.arm`, :mod:`primopt.metrics`, :mod:`primopt.movement`,
:mod:`primopt.synthesis.multistart`, :mod:`primopt.synthesis.ocp`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.arm import ArmModel
from primopt.metrics import min_jerk, peak_speed_time, straightness
from primopt.movement import Movement, Task
from primopt.synthesis.multistart import multistart_solve
from primopt.synthesis.ocp import Synthesizer


@dataclass
class Score:
    """How close one generated movement is to the energy-optimal one of its task.

    Attributes
    ----------
    joint_rmse_rad
        RMS over samples and joints of q - q_opt, rad.
    effort_ratio
        Effort of the tracked movement over the optimum's cost (>= 1 up to the tracking gap).
    tracking_gap_rad
        RMS gap between q and the movement that tracks it, rad.
    final_error_m
        Distance of the hand at the end of q from the target, m.
    path_error_m
        Largest distance of the hand from the minimum-jerk straight path to the target (the
        paper's reference), m.
    straightness, peak_speed_time
        :func:`primopt.metrics.straightness` and :func:`primopt.metrics.peak_speed_time`
        of the hand path of q.
    limit_violation_rad
        Largest excursion of q outside the joint limits, rad (0 inside).
    """

    joint_rmse_rad: float
    effort_ratio: float
    tracking_gap_rad: float
    final_error_m: float
    path_error_m: float
    straightness: float
    peak_speed_time: float
    limit_violation_rad: float


def optimum(syn: Synthesizer, task: Task, rng: np.random.Generator, starts: int = 3) -> Movement:
    """The energy-optimal movement of ``task``: the best of a ``starts``-start solve."""
    return multistart_solve(syn, task, rng, starts=starts).best


def score(q: np.ndarray, best: Movement, arm: ArmModel, tracker: Synthesizer | None) -> Score:
    """Score the joint path ``q`` (J, n) rad against the optimum ``best`` of the same task.

    ``tracker`` (a synthesizer of ``arm`` built with ``track_weight``) measures the effort
    of q clipped into the limits; ``None`` skips it (nan).
    """
    hand = arm.hand(q)
    reference = min_jerk(hand[0], best.task.target, best.t / best.t[-1])
    effort, gap = float("nan"), float("nan")
    if tracker is not None:
        tracked, gap = tracker.track(np.clip(q, arm.lower, arm.upper), best.task.duration)
        effort = tracked.cost / best.cost if tracked.converged else float("nan")
    outside = np.maximum(q - arm.upper, arm.lower - q)
    return Score(
        joint_rmse_rad=float(np.sqrt(np.mean((q - best.q) ** 2))),
        effort_ratio=effort,
        tracking_gap_rad=gap,
        final_error_m=float(np.linalg.norm(hand[-1] - best.task.target)),
        path_error_m=float(np.max(np.linalg.norm(hand - reference, axis=1))),
        straightness=straightness(hand),
        peak_speed_time=peak_speed_time(hand, best.t),
        limit_violation_rad=float(max(np.max(outside), 0.0)),
    )
