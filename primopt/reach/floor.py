"""The least path ratio of a human-like answer: the recorded people's 10 % at its distance.

The human-like reach's reference bows as people bow at the reach's distance
(:mod:`primopt.reach.bow`), but the weight prior can hold the answer's hand straighter than
its reference: far from the recorded targets, the prior's cheapest correction onto the target
cuts the bow (``docs/benchmarks.md``). A :class:`RatioFloor` makes the recorded people's
lower bound at that distance a requirement of the answer: its hand path's length

    L(alpha) = sum_j |f(q_(j+1)) - f(q_j)|  >=  r_10(D) D,     D = |H_f - f(q_1)|

with r_10 the 10 % trend of the recorded path ratios on distance
(:meth:`primopt.reach.bow.PathBow.of_paths` at ``quantile=10``). The row is linear in the
weights, linearised at an answer, ``L(a) + L'(a) (alpha - a) >= r_10(D) D``, and joins the
solvers' rows in rounds (:meth:`primopt.reach.reacher.Reacher.solve`) as the clearance rows do;
each round keeps the rows of the rounds before (L is not linear in the weights: near a
straight path its slope is small, and a round's answer can meet its own row while the length
falls on the other side of the bow).

May use: casadi, numpy, :mod:`primopt.errors`, :mod:`primopt.reach.bow`.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from primopt.errors import InputError
from primopt.reach.bow import PathBow

#: Rounds of the floor's rows at most (each a solve from the answer before, with one more row).
ROUNDS = 8
#: An answer meets the floor within this share of its goal length.
TOLERANCE = 1e-3
#: Added to each squared step (m^2): the length's gradient is defined on the zero steps of
#: primitives from rest to rest.
_TINY_STEP2 = 1e-18


class RatioFloor:
    """The floor r_10(D) D of an answer's hand path length, and its row on the weights.

    Parameters
    ----------
    bow
        The trend r_10(D) (:class:`~primopt.reach.bow.PathBow`, fitted at the 10 %).
    hand_path
        The CasADi function of the reacher's hand path: weights (K,) and parameters (q0,
        target and, with a prior, its mean) to the hand (3, J) m, symbolic in the weights.
    size
        K, the number of weights.
    parameters
        The parameters' length.
    """

    def __init__(self, bow: PathBow, hand_path: Callable, size: int, parameters: int) -> None:
        if not isinstance(bow, PathBow):
            raise InputError("bow", bow, "a PathBow (the 10 % trend of the path ratio)")
        self.bow = bow
        alpha, par = ca.SX.sym("alpha", size), ca.SX.sym("p", parameters)
        hand = hand_path(alpha, par)
        steps = hand[:, 1:] - hand[:, :-1]
        length = ca.sum2(ca.sqrt(ca.sum1(steps**2) + _TINY_STEP2))
        self._length = ca.Function(
            "path_length", [alpha, par], [length, ca.gradient(length, alpha)]
        )

    def goal(self, start_hand: np.ndarray, target: np.ndarray) -> float:
        """The least path length r_10(D) D (m) from the start hand (3,) m to ``target`` (3,) m."""
        distance = float(np.linalg.norm(np.asarray(target) - np.asarray(start_hand)))
        return float(self.bow.ratio(distance)) * distance

    @staticmethod
    def met(hand: np.ndarray, goal: float) -> bool:
        """Whether a hand path (J, 3) m is at least ``goal`` m long (within :data:`TOLERANCE`)."""
        length = float(np.sum(np.linalg.norm(np.diff(hand, axis=0), axis=1)))
        return length >= (1.0 - TOLERANCE) * goal

    def row(self, alpha: np.ndarray, par: np.ndarray, goal: float) -> tuple[np.ndarray, np.ndarray]:
        """The row ``A alpha >= lower`` (A (1, K), lower (1,)) linearised at weights ``alpha``."""
        length, gradient = (np.array(v, dtype=float).ravel() for v in self._length(alpha, par))
        a = gradient[None, :]
        return a, np.array([goal - length[0] + float(gradient @ alpha)])
