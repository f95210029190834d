"""A hand orientation in a reach: the asked end orientation's terminal rows, compiled.

The rows c_o(q_J) = 0 of an asked end orientation (:func:`primopt.handpose.residual_expr`,
written once) derived for both of the reach's solvers: their values and Jacobian for
Gauss-Newton (generated C, compiled once), the Hessian of their multiplier-weighted sum for
Ipopt. What is asked, its check by pinocchio and its pre-check are :mod:`primopt.handpose`.

May use: casadi, numpy, :mod:`primopt.arm`, :mod:`primopt.errors`, :mod:`primopt.handpose`,
:mod:`primopt.reach.kinematics` (its compiled calls).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from primopt.arm import ArmModel
from primopt.errors import InputError
from primopt.handpose import KINDS, ROWS, residual_expr
from primopt.reach.kinematics import Compiled


class OrientationRows:
    """The terminal rows of an asked orientation for one arm, as CasADi functions built once.

    Parameters
    ----------
    arm
        The arm (its symbolic tip rotation).
    kind
        ``orientation`` or ``approach``.
    """

    def __init__(self, arm: ArmModel, kind: str) -> None:
        if kind not in KINDS:
            raise InputError("kind", kind, f"one of {', '.join(KINDS)}")
        self.kind, self.rows, self.n = kind, ROWS[kind], arm.n
        q, par = ca.SX.sym("q", arm.n), ca.SX.sym("pose", 9)
        res = residual_expr(kind, arm.fk_rotation(q), ca.reshape(par, 3, 3))
        #: ``rows(q (n), pose (9)) -> (c_o (m), d c_o / d q (m, n))``.
        self.function = ca.Function(
            f"orientation_rows_{kind}", [q, par], [res, ca.jacobian(res, q)]
        )
        lam = ca.SX.sym("lam", self.rows)
        #: ``hessian(q, lam (m), pose) -> d^2 (lam' c_o) / d q^2 (n, n)``.
        self.hessian = ca.Function(
            f"orientation_hess_{kind}", [q, lam, par], [ca.hessian(ca.dot(lam, res), q)[0]]
        )
        # the solver's calls: the generated C, compiled once (the CasADi function without one)
        self._q, self._par = np.zeros(arm.n), np.zeros(9)
        flat = ca.Function(
            f"primopt_orientation_{kind}",
            [q, par],
            [ca.densify(res), ca.densify(ca.vec(ca.jacobian(res, q)))],
        )
        outputs = [np.zeros(self.rows), np.zeros(self.rows * arm.n)]
        self._code = Compiled(
            f"reach_orientation_{kind}",
            [flat],
            [[self._q, self._par]],
            [outputs],
            ("-O2",),
            "reach orientation rows",
        )

    def values(self, q_end: np.ndarray, parameters: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """c_o (m,) and its Jacobian wrt q (m, n) at the end posture ``q_end`` (n,) rad."""
        self._q[...], self._par[...] = q_end, parameters
        res, jac = self._code.call(0)
        return res.copy(), jac.reshape(self.n, self.rows).T.copy()  # column-major (m, n)
