"""The paper's primitive analysis as figures and a table (Figs. 2-4, section III).

Figures are PNG files drawn with matplotlib on its headless Agg backend; the numbers behind
them are returned (and written as markdown) so that they can be checked and quoted.
May use: numpy, matplotlib, :mod:`primopt.arm`, :mod:`primopt.database`, :mod:`primopt.errors`,
:mod:`primopt.files`, :mod:`primopt.primitives`, :mod:`primopt.reach.reacher`, :mod:`primopt.store`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from primopt.database import Database, read_database
from primopt.errors import DatabaseError
from primopt.primitives import Primitives, displacements, fit, rank
from primopt.store import atomic

#: Numbers of primitives quoted in the table (the paper's VAF at 8 and 20, RMSE at 16).
QUOTED_K = (8, 16, 20)


@dataclass
class Analysis:
    """Primitives of the robot database and of each recorded participant.

    Attributes
    ----------
    primitives
        Name ("robot", participant ids) -> primitives of that database.
    displacements
        Name -> displacement trajectories (M, n, J), rad.
    lopo_rmse_rad
        Participant -> {K: RMSE (rad) of that participant's movements on primitives
        extracted from all the other participants} (leave one participant out).
    """

    primitives: dict[str, Primitives]
    displacements: dict[str, np.ndarray]
    lopo_rmse_rad: dict[str, dict[int, float]] = field(default_factory=dict)

    @property
    def participants(self) -> list[str]:
        """Recorded participants, sorted."""
        return sorted(k for k in self.primitives if k != "robot")


def _by_participant(db: Database) -> dict[str, np.ndarray]:
    labels = getattr(db, "labels", {}) or {}
    if "participant" not in labels:
        raise DatabaseError("the human database has no per-movement 'participant' label")
    who = np.asarray(labels["participant"])[db.converged]
    d = displacements(db)
    return {str(p): d[who == p] for p in sorted(set(who.tolist()))}


def analyse(
    robot: str | Path | None,
    human: str | Path | None,
    k_max: int = 30,
    *,
    allow_partial: bool = True,
) -> Analysis:
    """Fit primitives to the robot database and to each participant of the human database.

    With ``allow_partial=False`` a database whose plan is not finished is refused.
    """
    groups: dict[str, np.ndarray] = {}
    if robot is not None:
        groups["robot"] = displacements(read_database(robot, allow_partial=allow_partial))
    if human is not None:
        groups.update(_by_participant(read_database(human, allow_partial=allow_partial)))
    if not groups:
        raise DatabaseError("no database given: pass a robot and/or a human database")
    prims = {name: fit(d, k_max=_rank_limited(d, k_max)) for name, d in groups.items()}
    analysis = Analysis(primitives=prims, displacements=groups)
    people = analysis.participants
    for p in people if len(people) > 1 else []:
        others = np.concatenate([groups[o] for o in people if o != p])
        basis = fit(others, k_max=_rank_limited(others, k_max))
        analysis.lopo_rmse_rad[p] = {k: basis.rmse(groups[p], k) for k in range(1, basis.k_max + 1)}
    return analysis


def _rank_limited(d: np.ndarray, k: int) -> int:
    """``k`` reduced to the numerical rank of ``d``'s rows."""
    return min(k, rank(d))


def table(analysis: Analysis) -> str:
    """Markdown table of VAF(8), VAF(20), RMSE(8, 16, 20) per database, and LOPO RMSE."""
    rows = [
        "| database | movements | VAF K=8 (%) | VAF K=20 (%) | RMSE K=8 (rad) | RMSE K=16 (rad) "
        "| RMSE K=20 (rad) | leave-one-out RMSE K=16 (rad) |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def at(values: np.ndarray, k: int, scale: float = 1.0, fmt: str = ".4f") -> str:
        return format(values[k - 1] * scale, fmt) if k <= len(values) else "-"

    for name, p in analysis.primitives.items():
        lopo = analysis.lopo_rmse_rad.get(name, {}).get(16)
        rows.append(
            f"| {name} | {len(analysis.displacements[name])} | {at(p.vaf, 8, 100, '.2f')} "
            f"| {at(p.vaf, 20, 100, '.2f')} | {at(p.rmse_rad, 8)} | {at(p.rmse_rad, 16)} "
            f"| {at(p.rmse_rad, 20)} | {'-' if lopo is None else format(lopo, '.4f')} |"
        )
    return "\n".join(rows) + "\n"


def draw_figures(analysis: Analysis, out: str | Path) -> list[Path]:
    """Write the paper's Figs. 2, 3 and 4 as PNG files into ``out``; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = list(analysis.primitives)
    paths = []

    fig, ax = plt.subplots(figsize=(6, 4))
    for name in names:
        p = analysis.primitives[name]
        k = min(p.k_max, len(analysis.displacements[name]) - 1)  # in-sample RMSE is 0 at rank
        style = {"lw": 2.5, "color": "k"} if name == "robot" else {"lw": 0.8, "alpha": 0.6}
        ax.semilogy(np.arange(1, k + 1), p.rmse_rad[:k], label=name, **style)
    people = analysis.participants
    if people:
        k = min(
            min(analysis.primitives[p].k_max, len(analysis.displacements[p]) - 1) for p in people
        )
        mean = np.mean([analysis.primitives[p].rmse_rad[:k] for p in people], axis=0)
        ax.semilogy(np.arange(1, k + 1), mean, "b", lw=2.5, label="participants' mean")
    if analysis.lopo_rmse_rad:
        k = min(len(v) for v in analysis.lopo_rmse_rad.values())
        lopo = np.mean(
            [[v[i] for i in range(1, k + 1)] for v in analysis.lopo_rmse_rad.values()], axis=0
        )
        ax.semilogy(np.arange(1, k + 1), lopo, "b--", lw=2, label="left-out participant (mean)")
    ax.set(xlabel="number of primitives K", ylabel="RMSE (rad)", title="Fig. 2: RMSE vs K")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    paths.append(_save(fig, out / "fig2_rmse_vs_k.png", plt))

    shown = names[:2]
    fig, axes = plt.subplots(1, len(shown), figsize=(5 * len(shown), 3.5), squeeze=False)
    for ax, name in zip(axes[0], shown, strict=True):
        p, d = analysis.primitives[name], analysis.displacements[name]
        k = min(16, p.k_max)
        rebuilt = p.reconstruct(p.project(d[:1], k), k)[0]
        t = np.linspace(0.0, 1.0, d.shape[2])
        for h in range(d.shape[1]):
            (line,) = ax.plot(t, np.degrees(rebuilt[h]), lw=1.5, label=f"joint {h + 1}")
            ax.plot(t, np.degrees(d[0, h]), ":", color=line.get_color(), lw=2)
        ax.legend(fontsize=6)
        ax.set(xlabel="t (normalised)", ylabel="displacement (deg)", title=f"{name}, K = {k}")
    fig.suptitle("Fig. 3: original (dotted) and reconstructed joint trajectories")
    paths.append(_save(fig, out / "fig3_reconstruction_k16.png", plt))

    columns = names[:4]
    fig, axes = plt.subplots(8, len(columns), figsize=(3 * len(columns), 12), squeeze=False)
    for c, name in enumerate(columns):
        p = analysis.primitives[name]
        t = np.linspace(0.0, 1.0, p.samples)
        for k in range(min(8, p.k_max)):
            ax = axes[k, c]
            ax.plot(t, np.degrees(p.phi[k].T), lw=1)
            ax.tick_params(labelsize=6)
            if k == 0:
                ax.set_title(name, fontsize=9)
    fig.suptitle("Fig. 4: the first 8 primitives (deg per unit weight; one colour per joint)")
    paths.append(_save(fig, out / "fig4_primitives.png", plt))
    return paths


#: The numbers of primitives of the paper's Fig. 5.
FIG5_K = (6, 8, 10, 12, 20)


def draw_fig5(
    robot: str | Path,
    out: str | Path,
    shift: tuple[float, float, float] = (0.03, -0.03, 0.03),
    *,
    allow_partial: bool = True,
    arm: object | None = None,
) -> tuple[Path, dict[int, float]]:
    """The paper's Fig. 5: one new task generated with K = 6, 8, 10, 12, 20 primitives.

    The arm is rebuilt from the database unless ``arm`` (an ArmModel of the same joints).

    The task starts where the database's longest movement starts and aims at its target
    moved by ``shift`` (m). Returns the PNG path and the final hand error (m) for each K.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from primopt.files import database_arm
    from primopt.primitives import extract
    from primopt.reach.reacher import Reacher, ReachSettings

    db = read_database(robot, allow_partial=allow_partial)
    if not ({"arm", "model"} & set(db.params)):
        raise DatabaseError(f"{robot}: no arm model recorded; Fig. 5 needs a synthesized database")
    ok = np.flatnonzero(db.converged)
    amplitude = np.linalg.norm(db.hand[ok, :, -1] - db.hand[ok, :, 0], axis=1)
    k0 = int(ok[np.argmax(amplitude)])
    q0, target = db.q0[k0], db.target[k0] + np.asarray(shift)
    k_max = _rank_limited(displacements(db), max(FIG5_K))
    p = extract([robot], k_max=k_max, allow_partial=allow_partial)
    arm = database_arm(db, str(robot), arm)
    ks = [k for k in FIG5_K if k <= p.k_max]
    fig, axes = plt.subplots(len(ks), 4, figsize=(14, 2.6 * len(ks)), squeeze=False)
    errors = {}
    for row, k in zip(axes, ks, strict=True):
        r = Reacher(arm, p, ReachSettings(k=k)).solve(q0, target)
        errors[k] = r.final_error_m
        t = np.linspace(0.0, float(db.duration[k0]), len(r.q))
        row[0].plot(t, r.hand)
        row[0].plot(t, r.reference, ":", color="grey")
        row[0].set_ylabel(f"K = {k}\nhand (m)")
        speed = np.linalg.norm(np.gradient(r.hand, t, axis=0), axis=1)
        row[1].plot(t, speed)
        row[1].plot(
            t, np.linalg.norm(np.gradient(r.reference, t, axis=0), axis=1), ":", color="grey"
        )
        row[1].set_ylabel("speed (m/s)")
        row[2].plot(t, np.degrees(r.q))
        row[2].set_ylabel("joints (deg)")
        row[3].plot(r.hand[:, 0], r.hand[:, 2])
        row[3].plot(r.reference[:, 0], r.reference[:, 2], ":", color="grey")
        row[3].set(
            xlabel="x (m)",
            ylabel="z (m)",
            title=f"{r.status}, error {100 * r.final_error_m:.2f} cm",
        )
    fig.suptitle(
        f"Fig. 5: a task of amplitude {100 * np.linalg.norm(target - arm.hand(q0)):.0f} cm with "
        "K primitives, paper objective + learned weight prior (dotted: the minimum-jerk reference)"
    )
    return _save(fig, Path(out) / "fig5_generalisation.png", plt), errors


def _save(fig: object, path: Path, plt: object) -> Path:
    """Save ``fig`` as PNG ``path`` atomically (a reader never sees half a figure)."""
    fig.tight_layout()
    try:
        with atomic(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path
