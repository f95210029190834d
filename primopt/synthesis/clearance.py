"""Obstacles in the optimum: the arm kept a clearance away at every collocation point.

The energy-optimal movement in the reach's scene (``synthesize --obstacles``), so that a reach
answer can be compared with the optimum under the same constraints. What is asked is the
reach's :class:`primopt.reach.clearance.AskedClearance` (a scene, the clearance c, the
self-collision pairs); :class:`OptimumClearance` states it as NLP rows of the collocation
points' joint angles, written in CasADi from the closed forms
(:mod:`primopt.scene.symbolic`), and checks the solved movement as the reach does.

- **Rows**: for every pair (each moving capsule and each obstacle, then the self pairs; a
  box a pair per point of the capsule, :func:`primopt.scene.symbolic.box_points`) and
  every interval between consecutive collocation points k, k + 1, the distance at both ends
  ``d(q_k) >= c + L_k / 2 + INSIDE_M`` and ``d(q_k+1) >= c + L_k / 2 + INSIDE_M``, with
  ``L_k = sum_h |q_k+1,h - q_k,h| rho_Ch`` (rho the capsule's reach from joint h,
  :attr:`primopt.scene.ArmBodies.reach`; for a self pair one capsule's relative to the
  other, from the joints between them, :meth:`primopt.scene.ArmBodies.pair_reach`): the
  reach's margin between points (:mod:`primopt.reach.clearance`), so that the joint path
  linear between the points keeps c all along. The start posture's own rows are left out
  (it does not move; it is pre-checked, :func:`primopt.reach.clearance.require_clear`).
  ``|x|`` is ``sqrt(x^2 + ABS_SMOOTHING^2)``, never less than it: the rows only get stricter.
- **Check**: the movement's J samples by coal, :data:`primopt.reach.clearance.CHECK_SUBSTEPS`
  times denser (:class:`primopt.reach.clearance.PathCheck`, not the closed forms of the
  rows); a converged movement that comes nearer than c is ``Clearance_Missed``. With the
  trapezoidal scheme and one interval per sample, the collocation points are the samples and
  the rows are the check's bound; otherwise the samples lie on the scheme's polynomials
  between the points and only the check says.

May use: numpy, casadi, :mod:`primopt.arm`, :mod:`primopt.scene`,
:mod:`primopt.reach.clearance` (the asked clearance, its pre-check and its check),
:mod:`primopt.reach.capsules` (the capsules' kinematics those take).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import casadi as ca
import numpy as np

from primopt.arm import ArmModel
from primopt.reach.capsules import CapsuleKinematics
from primopt.reach.clearance import (
    INSIDE_M,
    SUBSTEPS,
    AskedClearance,
    PathCheck,
    require_clear,
    resampling,
)
from primopt.scene.bodies import ArmBodies
from primopt.scene.scene import load_scene
from primopt.scene.symbolic import box_points, capsule_ends, capsule_obstacle, segment_segment

#: Smoothing of |dq| in the margin between points, rad.
ABS_SMOOTHING = 1e-3
#: The status of a converged movement whose check comes nearer than the clearance.
MISSED = "Clearance_Missed"


@dataclass(frozen=True)
class SceneClearance:
    """An asked clearance as plain, hashable data: a synthesis configuration's.

    ``scene`` the scene's JSON text (:meth:`primopt.scene.Scene.to_dict`), ``clearance_m``
    m, ``self_collision`` whether the self pairs count, ``disabled`` the SRDF's disabled link
    pairs (sorted names).
    """

    scene: str
    clearance_m: float
    self_collision: bool
    disabled: tuple[tuple[str, str], ...] = ()

    @classmethod
    def of(cls, asked: AskedClearance) -> SceneClearance:
        """The plain form of ``asked``."""
        scene = {} if asked.scene is None else asked.scene.to_dict()
        pairs = tuple(sorted(tuple(sorted(pair)) for pair in asked.disabled))
        text = json.dumps(scene, sort_keys=True)
        return cls(text, asked.clearance_m, asked.self_collision, pairs)

    def asked(self) -> AskedClearance:
        """The :class:`primopt.reach.clearance.AskedClearance` it holds."""
        scene = load_scene(json.loads(self.scene), "obstacles")
        disabled = frozenset(frozenset(pair) for pair in self.disabled)
        return AskedClearance(scene, self.clearance_m, self.self_collision, disabled)

    def to_dict(self) -> dict[str, object]:
        """For file attributes: ``obstacles`` (the scene), ``clearance_m``, ...."""
        return {
            "obstacles": json.loads(self.scene),
            "clearance_m": self.clearance_m,
            "self_collision": self.self_collision,
            "disabled_pairs": [list(pair) for pair in self.disabled],
        }


class OptimumClearance:
    """The asked clearance of the optimum: its NLP rows, pre-check and check.

    Parameters
    ----------
    arm
        The arm.
    asked
        What is asked: the scene, the clearance (m), the self-collision pairs and the SRDF's
        disabled ones.
    """

    def __init__(self, arm: ArmModel, asked: AskedClearance) -> None:
        self.arm, self.asked = arm, asked
        self.bodies = bodies = ArmBodies.of(arm)
        c = asked.clearance_m
        self.pairs = (
            bodies.self_pairs(arm.rest_posture, c, asked.disabled) if asked.self_collision else []
        )
        self.kinematics = CapsuleKinematics(bodies)
        self.check = PathCheck(self.kinematics, asked, self.pairs)
        #: The lower bound of every row, m.
        self.lower = c + INSIDE_M
        self.distances, reach = self._distances()
        self._reach = ca.DM(reach)  # (Q, n) m: each pair's reach from each joint

    def _distances(self) -> tuple[ca.Function, np.ndarray]:
        """``distances(q) -> d`` (Q,) m of every pair at q (n,) rad, and their reach (Q, n)."""
        bodies = self.bodies
        q = ca.SX.sym("q", self.arm.n)
        ends = capsule_ends(bodies, q)
        length = [float(np.linalg.norm(cap.b - cap.a)) for cap in bodies.capsules]
        obstacles = () if self.asked.scene is None else self.asked.scene.obstacles
        out, reach = [], []
        for ob in obstacles:
            for c in bodies.moving:
                a, b = ends[c]
                radius = float(bodies.radius[c])
                if ob.kind == "box":  # one row per point: smooth where the least would kink
                    parts = [d - radius for d in box_points(a, b, ob, length[c])]
                else:
                    parts = [capsule_obstacle(a, b, radius, ob, length[c])]
                out += parts
                reach += [bodies.reach[c]] * len(parts)
        for i, j in self.pairs:
            gap = segment_segment(*ends[i], *ends[j])
            out.append(gap - bodies.radius[i] - bodies.radius[j])
            reach.append(bodies.pair_reach(i, j))
        reach = np.array(reach).reshape(-1, self.arm.n)
        return ca.Function("clearance_distances", [q], [ca.vertcat(*out)]), reach

    @property
    def count(self) -> int:
        """Q, the number of pairs."""
        return int(self.distances.size1_out(0))

    def rows(self, q: ca.MX) -> ca.MX:
        """The rows (Q (2 R - 3),) m of joint angles ``q`` (n, P) at the P points.

        R = (P - 1) :data:`SUBSTEPS` + 1, the points and the linear path's points between
        them. Each >= :attr:`lower`: the distance at each end of every interval less half the
        interval's margin (the module docstring), the start's own rows left out.
        """
        q = q @ ca.sparsify(ca.DM(resampling(q.shape[1], SUBSTEPS).T))  # (n, R)
        points = q.shape[1]
        dist = self.distances.map(points)(q)  # (Q, R)
        dq = q[:, 1:] - q[:, :-1]
        step = ca.sqrt(dq**2 + ABS_SMOOTHING**2)  # >= |dq|, (n, R - 1)
        half = 0.5 * (self._reach @ step)  # (Q, P - 1)
        after = dist[:, 1:] - half
        before = dist[:, 1:-1] - half[:, 1:]
        return ca.vertcat(ca.vec(after), ca.vec(before))

    def row_count(self, points: int) -> int:
        """The number of :meth:`rows` of P = ``points`` points."""
        return self.count * (2 * ((points - 1) * SUBSTEPS + 1) - 3)

    def check_start(self, q0: np.ndarray, target: np.ndarray, what: str = "target") -> None:
        """Refuse a start posture or a target nearer than the clearance (an InputError).

        ``what`` names the target in the message (``--target``, ``--targets``).
        """
        require_clear(self.kinematics, self.asked, self.pairs, q0, target, what)

    def report(self, q: np.ndarray) -> tuple[dict[str, object], bool]:
        """The clearance keys of the movement's samples ``q`` (J, n) rad and whether it is clear.

        :meth:`primopt.reach.clearance.PathCheck.report`: coal's distances, densely.
        """
        return self.check.report(self.asked, q)
