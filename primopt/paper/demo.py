"""The end-to-end demonstration: every stage of primopt on small, bundled inputs.

A small energy-optimal HRP-2 database (Dask LocalCluster), its primitives, a few reach
queries, the recorded human database when the UE-ADL recordings are at hand, Rerun files,
the paper's figures and a short text summary. Re-running it reuses what is already built.
May use: numpy, :mod:`primopt.arm`, :mod:`primopt.synthesis` (the OCP, the build),
:mod:`primopt.database`, :mod:`primopt.human.importer`, :mod:`primopt.primitives`,
:mod:`primopt.reach.reacher`, :mod:`primopt.paper.report`, :mod:`primopt.paper.summary`,
:mod:`primopt.store`, :mod:`primopt.tasks` (grids, sequence), :mod:`primopt.viz`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from primopt.arm import ArmModel
from primopt.database import read_database
from primopt.paper.summary import summarize
from primopt.primitives import extract, load_primitives, save_primitives
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.store import write_text
from primopt.synthesis.build import build_database, dask_client
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig
from primopt.tasks.grids import REST_POSTURE, grid
from primopt.tasks.sequence import make_plan

#: Where the UE-ADL recordings are looked for, relative to the working directory and to the
#: project root: the shared folder beside the checkout.
DATASET_CANDIDATES = ("../shared/datasets/ue-adl", "shared/datasets/ue-adl")


def find_dataset(explicit: str | None = None) -> Path | None:
    """The UE-ADL folder: ``explicit``, else the first candidate that has ``subjects.csv``."""
    if explicit is not None:
        return Path(explicit)
    roots = [Path.cwd(), Path(__file__).resolve().parents[1]]
    for root in roots:
        for candidate in DATASET_CANDIDATES:
            path = (root / candidate).resolve()
            if (path / "subjects.csv").is_file():
                return path
    return None


def run_demo(
    out: str | Path = "out/demo",
    *,
    workers: int = 2,
    dataset: str | None = None,
    queries: int = 3,
    progress: bool = True,
    rng: np.random.Generator | None = None,
    allow_partial: bool = False,
) -> dict[str, object]:
    """Run every stage into ``out``; return the summary (also written to ``summary.json``).

    Outputs of an earlier run in ``out`` are reused; a database whose plan is not finished
    (an interrupted import) is refused unless ``allow_partial``.
    """
    from primopt.human.importer import import_mocap
    from primopt.paper.report import analyse, draw_fig5, draw_figures, table
    from primopt.viz import view

    rng = rng if rng is not None else np.random.default_rng(0)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    robot = out / "robot_small.h5"
    config = SynthesisConfig(settings=OCPSettings(compile=True))
    plan = make_plan(grid("small"), "pairs", REST_POSTURE)
    with dask_client(workers) as client:
        build = build_database(
            robot, plan, config, client=client, resume=robot.exists(), progress=progress
        )
    db_info = summarize(read_database(robot))

    prims_path = out / "primitives_small.h5"
    if not prims_path.exists():
        save_primitives(extract([robot], k_max=min(15, db_info["converged"] - 1)), prims_path)
    prims = load_primitives(prims_path)

    arm = ArmModel.bundled()
    reacher = Reacher(arm, prims, ReachSettings(k=min(10, prims.k_max)))
    db = read_database(robot)
    results = []
    for k in rng.choice(db.movements, size=min(queries, db.movements), replace=False):
        q0 = np.clip(db.q0[k] + np.radians(rng.uniform(-5, 5, arm.n)), arm.lower, arm.upper)
        target = db.target[k] + rng.uniform(-0.03, 0.03, 3)
        results.append(reacher.solve(q0, target).to_dict())
    reach_path = out / "reach.json"
    write_text(reach_path, json.dumps(results))

    human_info, human = None, None
    folder = find_dataset(dataset)
    if folder is not None:
        human = out / "human.h5"
        if not human.exists():
            import_mocap(folder, human, progress=progress)
        human_info = summarize(read_database(human, allow_partial=allow_partial))

    rrd = {}
    for name, path, sel in (
        ("robot", robot, None),
        ("primitives", prims_path, None),
        ("reach", reach_path, None),
    ):
        target_rrd = out / f"{name}.rrd"
        target_rrd.unlink(missing_ok=True)
        rrd[name] = str(view(path, movements=sel, save=target_rrd))
    analysis = analyse(robot, human, k_max=30, allow_partial=allow_partial)
    figures = [str(p) for p in draw_figures(analysis, out / "figures")]
    figures.append(str(draw_fig5(robot, out / "figures")[0]))
    write_text(out / "figures" / "primitives_table.md", table(analysis))

    summary = {
        "out": str(out),
        "robot_database": {"path": str(robot), "wall_s": build.wall_s, **db_info},
        "primitives": {
            "path": str(prims_path),
            "k_max": prims.k_max,
            "vaf": prims.vaf.tolist(),
            "rmse_rad": prims.rmse_rad.tolist(),
        },
        "reach": [
            {key: r[key] for key in ("status", "k", "final_error_m", "solve_ms")} for r in results
        ],
        "human_database": human_info,
        "rerun_files": rrd,
        "figures": figures,
    }
    write_text(out / "summary.json", json.dumps(summary, indent=1, default=_plain))
    return summary


def _plain(value: object) -> object:
    """JSON form of numpy scalars (and nan as null)."""
    value = float(value)
    return value if np.isfinite(value) else None


def summary_text(summary: dict[str, object]) -> str:
    """A few lines a person reads after the demo."""
    db = summary["robot_database"]
    p = summary["primitives"]
    lines = [
        f"robot database  {db['path']}: {db['converged']}/{db['movements']} energy-optimal "
        f"movements converged in {db['wall_s']:.0f} s, final hand error <= "
        f"{db['final_error_max_m'] * 1e3:.2g} mm, straightness {db['straightness_median']:.3f}, "
        f"peak speed at {db['peak_speed_time_median']:.2f} T",
        f"primitives      {p['path']}: K_max = {p['k_max']}, VAF(K=4) = "
        f"{100 * p['vaf'][min(3, p['k_max'] - 1)]:.2f} %",
    ]
    for r in summary["reach"]:
        lines.append(
            f"reach query     {r['status']}: K = {r['k']}, final error "
            f"{r['final_error_m'] * 1e3:.3f} mm, {r['solve_ms']:.1f} ms"
        )
    human = summary["human_database"]
    if human is None:
        lines.append("human database  skipped (UE-ADL recordings not found; see --dataset)")
    else:
        lines.append(
            f"human database  {human['movements']} recorded reaches, straightness "
            f"{human['straightness_median']:.3f}, peak speed at "
            f"{human['peak_speed_time_median']:.2f} T"
        )
    lines.append("rerun files     " + ", ".join(summary["rerun_files"].values()))
    lines.append("figures         " + ", ".join(summary["figures"]))
    return "\n".join(lines) + "\n"
