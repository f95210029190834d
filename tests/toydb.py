"""A toy database writer for tests: real HDF5 files of low-rank joint trajectories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from clirun import primopt

from primopt.database import DatabaseWriter, Plan
from primopt.movement import Movement, Task

N, J = 6, 25


def write_db(
    path: Path,
    m: int,
    rank: int,
    *,
    samples: int = J,
    failed: int = 0,
    seed: int = 0,
    participants: int = 0,
) -> np.ndarray:
    """A database of m movements whose displacements span ``rank`` fixed trajectories.

    Returns the displacement trajectories (m - failed converged ones first), shape (m, n, J).
    With ``participants``, movements are labelled P0, P1, ... in turn, like a recorded database.
    """
    rng = np.random.default_rng(seed)
    basis = rng.normal(size=(rank, N, samples))
    basis[:, :, 0] = 0.0  # displacements start at 0
    plan = Plan(
        sequence="pairs",
        start_index=np.full(m, -1),
        target_index=np.zeros(m, int),
        depends_on=np.full(m, -1),
        duration=np.ones(m),
        grid_points=np.zeros((1, 3)),
        rest_posture=np.zeros(N),
    )
    attrs = {"source": "synthesized", "model_name": "toy", "model_sha256": "ab" * 32}
    disp = np.einsum("mr,rhj->mhj", rng.normal(size=(m, rank)), basis)
    labels = {"participant": "str"} if participants else None
    with DatabaseWriter.create(
        path,
        plan=plan,
        attrs=attrs,
        params={"toy": 1},
        samples=samples,
        n_joints=N,
        labels=labels,
    ) as w:
        for i in range(m):
            q0 = rng.uniform(-1, 1, N)
            w.write(
                i,
                Movement(
                    task=Task(q0, np.zeros(3), 1.0, -1, 0),
                    t=np.linspace(0, 1, samples),
                    q=(q0[:, None] + disp[i]).T,
                    qd=np.zeros((samples, N)),
                    u=np.zeros((samples, 2 * N)),
                    force=np.zeros((samples, 2 * N)),
                    hand=np.zeros((samples, 3)),
                    status="Maximum_Iterations_Exceeded" if i >= m - failed else "Solve_Succeeded",
                    iterations=1,
                    cost=1.0,
                    solve_s=0.1,
                    final_error_m=0.0,
                ),
                labels={"participant": f"P{i % participants}"} if participants else None,
            )
    return disp


def build_small(
    out: Path,
    *,
    samples: int,
    sequence: str = "pairs",
    workers: int = 1,
    targets: Path | None = None,
) -> None:
    """Build a real database of the ``small`` grid (or of ``targets``, a JSON file of X,Y,Z
    points, m) with ``primopt build-db`` (a subprocess)."""
    args = ["--targets", targets] if targets is not None else ["--grid", "small"]
    args += ["--sequence", sequence, "--samples", samples, "--workers", workers]
    run = primopt("build-db", out, *args, "--quiet")
    assert run.returncode == 0, run.stderr
