"""A reach setting taken by both solvers alike: the GN problem's and the Ipopt NLP's reference."""

from __future__ import annotations

import numpy as np
import pytest

from primopt.arm import ArmModel
from primopt.database import Database
from primopt.primitives import Primitives
from primopt.reach.reacher import Reacher, ReachSettings


def both_solvers_agree(
    arm: ArmModel, db: Database, p: Primitives, setting: dict
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Reach a target near database task 3 by GN and by Ipopt with ``setting`` (K = 8, prior).

    Asserts that the GN problem's reference is the Ipopt NLP's (its CasADi expression), both
    answers ``ok`` with the same cost; returns (reference (J, 3) m, q0 rad, target m, the
    prior mean's weights).
    """
    common = {"k": 8, "reference": "prior", "fallback": False, **setting}
    gn = Reacher(arm, p, ReachSettings(**common))
    ipopt = Reacher(arm, p, ReachSettings(**common, solver="ipopt", ipopt_compile=False))
    q0, target = db.q0[3], db.target[3] + np.array([0.03, -0.02, 0.01])
    mean = gn.prior.mean(q0, target)
    _, _, ref = ipopt.trajectory(mean, q0, target, mean)
    np.testing.assert_allclose(gn.problem(q0, target, mean).ref, ref, atol=1e-12)
    a, b = gn.solve(q0, target), ipopt.solve(q0, target)
    assert a.status == b.status == "ok"
    assert a.cost == pytest.approx(b.cost, rel=1e-3)
    return ref, q0, target, mean
