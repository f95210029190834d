"""Leave-one-participant-out benchmark of reach queries on recorded human movements.

numpy and the solvers are imported inside the functions: the CLI parser reads
:data:`METHODS` without them (``primopt --help`` stays fast).

For each participant of a recorded database (``primopt import-mocap``), primitives are
extracted from the movements of the *other* participants and every movement of the left-out
one is generated on that person's own arm model: the task is their recorded start posture
and the forward kinematics of their recorded final posture (a target the model reaches,
whatever the model's 5-10 cm fingertip error, ``docs/mocap.md``). Each generated joint path
is compared with the recorded one. The same tasks go to the baselines:

``paper``
    The paper's objective alone (``prior="none"``): hand distance to the minimum-jerk line.
``prior``
    The paper's objective with the weight prior (``prior="task"``, the robot default).
``human``
    The human-like choice of ``docs/reach.md``: the weight prior with the hand path of the
    prior movement as reference, its scales chosen per fold by leave-one-participant-out
    over the training participants (:meth:`primopt.reach.prior.WeightPrior.select`), fitted by the
    reacher with the training participants as groups (the primitives' ``task_group``, as
    ``primopt extract`` records them and ``primopt reach`` uses them), so that its mean
    carries the left-out person's start-posture offset into the end posture where that
    predicts people better (:class:`primopt.reach.prior.StartOffset`; ``start_offset=False``
    leaves it out).
``ik-min-jerk``
    Minimum-jerk joint interpolation from the start to an IK posture of the target.
``pink``
    Differential IK (pink) of the minimum-jerk straight hand path (:func:`ik_track`).
``promp``
    A ProMP of the training joint paths conditioned on the start and an IK goal posture.
``oracle``
    Minimum-jerk joint interpolation to the TRUE final posture (not a method: the floor of
    joint interpolation).
May use: numpy, :mod:`primopt.reach` (the reacher, prior, baselines, defaults),
:mod:`primopt.database`, :mod:`primopt.errors`, :mod:`primopt.files`, :mod:`primopt.human.model`,
:mod:`primopt.ik`, :mod:`primopt.metrics`, :mod:`primopt.primitives`, :mod:`primopt.progress`,
:mod:`primopt.recorded`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from primopt.errors import DatabaseError, InputError, PrimoptError
from primopt.reach.defaults import HUMAN_PRIOR_WEIGHT

if TYPE_CHECKING:
    import numpy as np

    from primopt.database import Database
    from primopt.primitives import Primitives

#: The methods, in table order.
METHODS = ("human", "prior", "paper", "ik-min-jerk", "pink", "promp", "oracle")


@dataclass
class Row:
    """One generated movement of one method, compared with the recorded one.

    Attributes
    ----------
    method, participant, trial
        What generated it, and the recorded movement of the task.
    joint_rmse_rad
        RMS over samples and joints of q - q_recorded, rad.
    end_rmse_rad
        RMS over joints of the final postures' difference, rad.
    hand_rmse_m
        RMS distance of the hand (FK of the model) to the FK of the recorded path, m.
    final_error_m
        Distance of the final hand from the target, m.
    straightness, peak_speed_time
        Of the generated hand path (FK), :mod:`primopt.metrics`.
    solve_ms
        Wall-clock time of the query, ms (nan for the oracle).
    status
        ``ok`` or why the method gave no movement (then the measures are nan).
    group
        The recorded movement's participant, task and arm (its repetitions share it).
    end_error_rad
        Final posture minus the recorded one, per joint, rad (empty without a movement).
    """

    method: str
    participant: str
    trial: str
    joint_rmse_rad: float
    end_rmse_rad: float
    hand_rmse_m: float
    final_error_m: float
    straightness: float
    peak_speed_time: float
    solve_ms: float
    status: str = "ok"
    group: str = ""
    end_error_rad: tuple[float, ...] = ()


@dataclass
class HumanBench:
    """The rows of every method, the recorded movements' measures and each fold's choices.

    ``scales`` the human prior's scales, ``offset_joints`` the joints whose end posture it
    takes from the start offset (:class:`primopt.reach.prior.StartOffset`), per left-out person.
    """

    rows: list[Row]
    recorded_straightness: list[float]
    recorded_peak_speed_time: list[float]
    measured_straightness: list[float]
    measured_peak_speed_time: list[float]
    k: int
    scales: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    offset_joints: dict[str, list[bool]] = field(default_factory=dict)

    def summary(self) -> dict[str, dict[str, float]]:
        """Per method: medians (p90 of the joint RMSE) over its movements, and counts."""
        import numpy as np

        out = {}
        for method in dict.fromkeys(r.method for r in self.rows):
            rows = [r for r in self.rows if r.method == method]
            good = [r for r in rows if r.status == "ok"]

            def med(name: str, rows: list[Row] = good) -> float:
                values = [v for r in rows if np.isfinite(v := getattr(r, name))]
                return float(np.median(values)) if values else float("nan")

            joint = [r.joint_rmse_rad for r in good]
            out[method] = {
                "movements": len(rows),
                "ok": len(good),
                "joint_rmse_rad": med("joint_rmse_rad"),
                "joint_rmse_p90_rad": float(np.percentile(joint, 90)) if joint else float("nan"),
                "end_rmse_rad": med("end_rmse_rad"),
                "hand_rmse_m": med("hand_rmse_m"),
                "final_error_m": med("final_error_m"),
                "straightness": med("straightness"),
                "peak_speed_time": med("peak_speed_time"),
                "solve_ms": med("solve_ms"),
                "end_bias_share": _bias_share(good),
            }
        out["recorded"] = {
            "movements": len(self.recorded_straightness),
            "straightness": float(np.median(self.recorded_straightness)),
            "peak_speed_time": float(np.median(self.recorded_peak_speed_time)),
            "peak_speed_time_p10": float(np.percentile(self.recorded_peak_speed_time, 10)),
            "peak_speed_time_p90": float(np.percentile(self.recorded_peak_speed_time, 90)),
            "measured_straightness": float(np.median(self.measured_straightness)),
            "measured_peak_speed_time": float(np.median(self.measured_peak_speed_time)),
        }
        return out


def _bias_share(rows: list[Row]) -> float:
    """Share of the end-posture squared error that is each group's mean error.

    The repetitions of one participant, task and arm share a group; a share near 1 says the
    method misses a person's consistent way of ending the movement rather than trial-to-trial
    variation (groups of one movement are left out; nan without any, or when the errors are
    at rounding level, below 1e-12 rad RMS).
    """
    import numpy as np

    groups: dict[str, list[tuple[float, ...]]] = {}
    for r in rows:
        groups.setdefault(r.group, []).append(r.end_error_rad)
    errors = [np.array(e) for e in groups.values() if len(e) > 1]
    total = sum(float(np.sum(e**2)) for e in errors)
    if not errors or total <= 1e-24 * sum(e.size for e in errors):
        return float("nan")
    bias = sum(len(e) * float(np.sum(e.mean(axis=0) ** 2)) for e in errors)
    return bias / total


def _models_dir(db: Database, path: Path, models_dir: str | Path | None) -> Path:
    from primopt.files import check_models_folder, models_folder

    folder = models_folder(db, path, models_dir)
    if not folder.is_dir():
        raise DatabaseError(f"{folder}: models folder of {path} not found (models_dir)")
    if models_dir is None:
        check_models_folder(db, path)  # the database's own: its URDFs have the recorded hashes
    return folder


def _min_jerk_joints(q0: np.ndarray, q_end: np.ndarray, samples: int) -> np.ndarray:
    """Minimum-jerk joint interpolation (J, n) rad from q0 to q_end."""
    import numpy as np

    from primopt.metrics import min_jerk

    tau = np.linspace(0.0, 1.0, samples)
    s = min_jerk(np.zeros(3), np.ones(3), tau)[:, 0]
    return q0 + np.outer(s, q_end - q0)


def fold_primitives(
    q: np.ndarray,
    fk_target: np.ndarray,
    k: int,
    centered: bool = False,
    groups: np.ndarray | None = None,
) -> Primitives:
    """The primitives of a fold's training movements ``q`` (M, n, J) rad.

    Their source tasks are the recorded start postures and ``fk_target`` (M, 3) m, the FK of
    the final postures on each person's model (the task of a benchmark query), and their
    groups ``groups`` (M,) the people (as ``primopt extract`` records them).
    """
    from primopt.primitives import fit
    from primopt.recorded import RECORDED_HUMAN_MODEL

    d = q - q[:, :, :1]
    prims = fit(d, k_max=k, centered=centered, sources=[{"model_name": RECORDED_HUMAN_MODEL}])
    prims.task_q0, prims.task_target, prims.task_group = q[:, :, 0], fk_target, groups
    return prims


def run(
    database: str | Path,
    *,
    k: int = 20,
    methods: tuple[str, ...] = METHODS,
    participants: list[str] | None = None,
    models_dir: str | Path | None = None,
    centered: bool = False,
    prior_weight: float = HUMAN_PRIOR_WEIGHT,
    start_offset: bool = True,
    progress: bool = False,
) -> HumanBench:
    """Leave-one-participant-out over the recorded database at ``database``.

    Parameters
    ----------
    database
        A recorded database (``source = "recorded"``) of two participants or more.
    k
        Number of primitives K of the reach methods.
    methods
        Any of :data:`METHODS`.
    participants
        The participants left out in turn (default: all); the primitives of each fold are
        always those of every other participant.
    models_dir
        The arm models folder (default: the one recorded beside the database).
    centered
        Centred PCA (the mean displacement as a fixed term) instead of the paper's.
    prior_weight
        w of the ``human`` method, m.
    start_offset
        Whether the ``human`` method's prior carries the start-posture offset.
    """
    import numpy as np

    from primopt.database import read_database
    from primopt.human.model import human_arm
    from primopt.ik import solve_ik
    from primopt.metrics import peak_speed_time, straightness
    from primopt.progress import Progress
    from primopt.reach.baselines import ProMPBaseline, ik_track
    from primopt.reach.prior import WeightPrior
    from primopt.reach.reacher import Reacher, ReachSettings

    path = Path(database)
    db = read_database(path)
    if db.attrs.get("source") != "recorded" or "participant" not in db.labels:
        raise DatabaseError(f"{path}: not a recorded database (primopt import-mocap)")
    folder = _models_dir(db, path, models_dir)  # a tampered models folder: refused first
    unknown = sorted(set(methods) - set(METHODS))
    if unknown or not methods:
        raise InputError("methods", list(methods), f"some of {', '.join(METHODS)}")
    keep = db.converged
    who = db.labels["participant"]
    everyone = sorted(set(who[keep].tolist()))
    if len(everyone) < 2:
        raise DatabaseError(f"{path}: leave-one-participant-out needs two participants or more")
    chosen = everyone if participants is None else list(participants)
    if not chosen or set(chosen) - set(everyone):
        raise InputError("participants", chosen, f"some of {', '.join(everyone)}")
    names = db.labels["model_name"]
    arms: dict[str, object] = {}

    def arm_of(name: str):
        if name not in arms:
            arms[name] = human_arm(folder / f"{name}.urdf", name)
        return arms[name]

    q = db.q  # (M, n, J)
    samples = q.shape[2]
    t = np.linspace(0.0, 1.0, samples)
    fk_target = np.array([arm_of(str(names[i])).hand(q[i, :, -1]) for i in range(len(q))])
    rows: list[Row] = []
    bench = HumanBench(rows, [], [], [], [], k)
    folds = [(p, np.flatnonzero(keep & (who == p))) for p in chosen]
    bar = Progress(len(folds), unit="participant", desc="bench human", enabled=progress)
    for left_out, tests in folds:
        train = np.flatnonzero(keep & (who != left_out))
        prims = fold_primitives(q[train], fk_target[train], k, centered, who[train])
        scales, _ = WeightPrior.select(prims, k, prims.task_group)
        bench.scales[left_out] = scales
        settings = {
            "human": ReachSettings(
                k=k,
                reference="prior",
                prior_weight=prior_weight,
                prior_scales=scales,
                start_offset=start_offset,
            ),
            "prior": ReachSettings(k=k, start_offset=False),
            "paper": ReachSettings(k=k, prior="none"),
        }
        reachers: dict[tuple[str, str], Reacher] = {}
        promp = None
        if "promp" in methods:
            promp = ProMPBaseline().fit(q[train].transpose(0, 2, 1), 1.0)
        for i in tests:
            name = str(names[i])
            arm = arm_of(name)
            rec = q[i].T
            q0, target = rec[0], fk_target[i]
            rec_hand = arm.hand(rec)
            bench.recorded_straightness.append(straightness(rec_hand))
            bench.recorded_peak_speed_time.append(peak_speed_time(rec_hand, t))
            bench.measured_straightness.append(straightness(db.hand[i].T))
            bench.measured_peak_speed_time.append(peak_speed_time(db.hand[i].T, t))
            for method in methods:
                start = time.perf_counter()
                try:
                    if method in settings:
                        key = (method, name)
                        if key not in reachers:
                            reachers[key] = Reacher(arm, prims, settings[method])
                            prior = reachers[key].prior if method == "human" else None
                            if prior is not None and prior.start_offset is not None:
                                offset = prior.start_offset
                                bench.offset_joints[left_out] = offset.joints.tolist()
                        result = reachers[key].solve(q0, target)
                        gen, ms = result.q, result.solve_ms
                        if result.status != "ok":
                            raise PrimoptError(f"reach {result.status}")
                    elif method == "oracle":
                        gen, ms = _min_jerk_joints(q0, rec[-1], samples), float("nan")
                    elif method == "ik-min-jerk":
                        ik = solve_ik(arm.model, arm.tip_id, target, q0)
                        if not ik.converged:
                            raise PrimoptError("IK did not converge")
                        gen = _min_jerk_joints(q0, np.array(ik.q), samples)
                        ms = 1e3 * (time.perf_counter() - start)
                    elif method == "pink":
                        gen = ik_track(arm, q0, target, samples=samples)
                        ms = 1e3 * (time.perf_counter() - start)
                    else:
                        gen, _, _ = promp.generate(arm, q0, target)
                        ms = 1e3 * (time.perf_counter() - start)
                except PrimoptError as error:
                    nan = float("nan")
                    rows.append(
                        Row(method, left_out, str(db.labels["trial"][i]), *[nan] * 7, str(error))
                    )
                    continue
                hand = arm.hand(gen)
                group = f"{left_out} {db.labels['task'][i]} {db.labels['arm'][i]}"
                rows.append(
                    Row(
                        method=method,
                        participant=left_out,
                        trial=str(db.labels["trial"][i]),
                        joint_rmse_rad=float(np.sqrt(np.mean((gen - rec) ** 2))),
                        end_rmse_rad=float(np.sqrt(np.mean((gen[-1] - rec[-1]) ** 2))),
                        hand_rmse_m=float(np.sqrt(np.mean(np.sum((hand - rec_hand) ** 2, 1)))),
                        final_error_m=float(np.linalg.norm(hand[-1] - target)),
                        straightness=straightness(hand),
                        peak_speed_time=peak_speed_time(hand, t),
                        solve_ms=float(ms),
                        group=group,
                        end_error_rad=tuple(float(v) for v in gen[-1] - rec[-1]),
                    )
                )
        bar.update()
    bar.close()
    return bench


#: Table columns: (summary key, header, format).
_COLUMNS = (
    ("joint_rmse_rad", "joint RMSE median (rad)", "{:.3f}"),
    ("joint_rmse_p90_rad", "p90 (rad)", "{:.3f}"),
    ("end_rmse_rad", "end posture RMSE (rad)", "{:.3f}"),
    ("hand_rmse_m", "hand path RMSE (cm)", "{:.1f}"),
    ("straightness", "straightness", "{:.3f}"),
    ("peak_speed_time", "peak speed (T)", "{:.2f}"),
    ("solve_ms", "solve (ms)", "{:.1f}"),
    ("end_bias_share", "end bias share", "{:.2f}"),
    ("ok", "ok", "{}"),
)


def markdown(bench: HumanBench) -> str:
    """The summary as a markdown table (one row per method, then the recorded movements)."""
    summary = bench.summary()
    lines = [
        "| method | " + " | ".join(h for _, h, _ in _COLUMNS) + " |",
        "|---" * (len(_COLUMNS) + 1) + "|",
    ]
    for method, s in summary.items():
        if method == "recorded":
            continue
        cells = []
        for key, _, form in _COLUMNS:
            value = s[key] * (100.0 if key == "hand_rmse_m" else 1.0)
            cells.append(form.format(value) if key != "ok" else f"{s['ok']}/{s['movements']}")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    r = summary["recorded"]
    lines.append(
        f"| recorded (FK of the model) | | | | | {r['straightness']:.3f} | "
        f"{r['peak_speed_time']:.2f} | | | {r['movements']} |"
    )
    lines.append(
        f"| recorded (measured fingertip) | | | | | {r['measured_straightness']:.3f} | "
        f"{r['measured_peak_speed_time']:.2f} | | | {r['movements']} |"
    )
    return "\n".join(lines) + "\n"
