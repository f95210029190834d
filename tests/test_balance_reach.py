"""Reaches of TALOS's torso and arm with balance: the CoM and ZMP margins they keep.

On primitives of a small whole-body database built by the command (``whole_body_primitives``);
every margin checked by pinocchio on the full URDF (test_balance.py has the model's checks).
Apart from test_balance.py so that the two processes of the rest tier share the file's work.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from clirun import primopt
from fullbody import reference_com
from test_balance import TALOS, whole_body

from primopt.errors import InputError


@pytest.fixture(scope="module")
def talos():
    return whole_body()


@pytest.fixture(scope="module")
def whole_body_primitives(tmp_path_factory):
    """Primitives of a small TALOS torso+arm database (3 targets, J = 11), built by the CLI."""
    folder = tmp_path_factory.mktemp("whole_body")
    targets = folder / "targets.json"
    targets.write_text(json.dumps([[0.6, -0.17, 0.36], [0.6, 0.17, 0.36], [0.6, -0.17, 0.15]]))
    db, prims = folder / "wb.h5", folder / "wb_p.h5"
    arm = ["--model", TALOS, "--tip-frame", "gripper_right_base_link", "--chain", "torso+arm"]
    build = primopt(
        "build-db", db, *arm, "--targets", targets, "--samples", "11", "--workers", "1",
        "--no-compile", "--quiet", "--json",
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    summary = json.loads(build.stdout)
    assert summary["complete"] and summary["failed"] == 0
    run = primopt("extract", db, prims, "--k-max", "6")
    assert run.returncode == 0, run.stderr
    return prims


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.parametrize("solver", ["gn", "ipopt"])
def test_a_reach_keeps_the_asked_margin(whole_body_primitives, talos, solver):
    """Both solvers keep the CoM margin the unbalanced answer does not (pinocchio's check)."""
    from primopt.primitives import load_primitives
    from primopt.reach.reacher import Reacher, ReachSettings

    primitives = load_primitives(whole_body_primitives)
    q0, target, margin = talos.rest_posture, np.array([0.7, -0.15, 0.2]), 0.06
    # Ipopt uncompiled: the same iterates, without a gcc run per NLP for one solve each
    common = {"k": 6, "solver": solver, "ipopt_compile": False}
    free = Reacher(talos, primitives, ReachSettings(**common)).solve(q0, target)
    reacher = Reacher(talos, primitives, ReachSettings(**common, balance_margin=margin))
    kept = reacher.solve(q0, target)
    assert free.status == "ok" and kept.status == "ok", (free.status, kept.status)

    def lowest(q):
        com = np.array([reference_com(TALOS, talos, qj) for qj in q])
        return float(
            reacher.balance.support.margin(com[:, :2] - reacher.balance.support.origin[:2]).min()
        )

    assert lowest(free.q) < margin - 0.002  # the rows have work to do
    assert lowest(kept.q) >= margin - 1e-6
    assert kept.balance["com_margin_m"] == pytest.approx(lowest(kept.q), abs=1e-12)
    assert kept.final_error_m <= 1e-4
    rushed = replace(kept, balance=dict(kept.balance))
    reacher.check_balance(kept, 1.0)
    assert kept.balance["zmp_margin_m"] > 0 and kept.status == "ok"
    reacher.check_balance(rushed, 0.1)  # the same path in 0.1 s: the ZMP leaves the feet
    assert rushed.balance["zmp_margin_m"] < 0 and rushed.status == "failed"
    with pytest.raises(InputError, match="CoM margin"):
        Reacher(talos, primitives, ReachSettings(**common, balance_margin=0.08)).solve(q0, target)


@pytest.mark.e2e
@pytest.mark.slow
def test_the_reach_command_reports_the_margins(whole_body_primitives, talos):
    q0 = ",".join(map(str, np.round(talos.rest_posture, 4)))
    query = ["reach", "--primitives", whole_body_primitives, "--q0", q0, "--k", "6"]
    run = primopt(*query, "--target", "0.7,-0.15,0.2", "--balance-margin", "0.06", "--json")
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["status"] == "ok" and out["balance_margin_m"] == 0.06
    assert out["com_margin_m"] >= 0.06 - 1e-6 and out["zmp_margin_m"] > 0
    bad = primopt(*query, "--target", "0.7,-0.15,0.2", "--balance-margin", "-1")
    assert bad.returncode == 2 and "[0, 0.1050) m" in bad.stderr and not bad.stdout


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.parametrize("solver", ["gn", "ipopt"])
def test_a_reach_with_its_duration_keeps_the_zmp_margin(whole_body_primitives, talos, solver):
    """With the duration, the ZMP rows keep the margin the CoM rows alone do not (check.py)."""
    from primopt.primitives import load_primitives
    from primopt.reach.reacher import Reacher, ReachSettings

    primitives = load_primitives(whole_body_primitives)
    q0, target, margin = talos.rest_posture, np.array([0.7, -0.15, 0.2]), 0.06
    settings = ReachSettings(k=6, solver=solver, balance_margin=margin, ipopt_compile=False)
    reacher = Reacher(talos, primitives, settings)
    com_only = reacher.solve(q0, target)
    reacher.check_balance(com_only, 1.0)
    kept = reacher.solve(q0, target, duration=1.0)
    assert com_only.status == "ok" and kept.status == "ok", (com_only.status, kept.status)
    assert com_only.balance["zmp_margin_m"] < margin - 1e-3  # the ZMP rows have work to do
    # the rows hold the margin on the spline export executes, the check's grid: the check
    # (pinocchio, on the spline export repairs where it crosses a limit) keeps it
    assert kept.balance["zmp_margin_m"] >= margin - 1e-5
    assert kept.balance["com_margin_m"] >= margin - 1e-6 and kept.final_error_m <= 1e-4
    t = np.linspace(0.0, 1.0, len(kept.q))
    assert kept.balance == reacher.balance.report(t, kept.q).to_dict()  # pinocchio's check
    with pytest.raises(InputError, match="inverse kinematics with balance"):
        reacher.solve(q0, np.array([0.9, -0.2, 0.0]), duration=1.0)  # the pre-check's
