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

The ``reach`` flags each method is (:data:`REACH_FLAGS`; :data:`ALIASES` name them so).

Reach to grasp (``grasp=True``, ``primopt bench human --grasp``): each method of
:data:`GRASP_METHODS` answers every task a second time told the hand's end orientation too,
as a reach-to-grasp task knows the object's: the orientation (``reach --orientation``, exact
to the default tolerance) of the model's tip frame in the recorded final posture, the
forward kinematics of the same posture that gives the target. The reach methods take it as
their terminal rows (:mod:`primopt.handpose`), ``ik-min-jerk`` and ``promp`` reach a pose IK
posture (:func:`primopt.ik.solve_pose_ik`) instead of a position IK one. These rows are the
method's name with :data:`GRASP` (``human+grasp``), beside the position-only rows, with
the median ``final_orientation_error_rad`` (pinocchio's forward kinematics of the answer).
With ``grasp`` the reachers' Ipopt fallback runs uncompiled (``ipopt_compile=False``: the same
iterates, without a gcc run for each fold's and arm's new NLPs).

Two tracks (:data:`TRACKS`). ``calibrated`` is the above. ``new-person`` gives each left-out
person only what a new user has: the de Leva model ``primopt human-model`` writes from their
subjects-table row (stature, mass, sex, that arm's upper-arm and forearm lengths,
:func:`primopt.human.model.subject_model`; anatomical joint limits), their recorded start
angles, and as target the fingertip of that model in their recorded final angles (the place
the new model's hand is at in the posture the person ended in: the recorded reach expressed
for that model, unscaled). A start beyond the model's anatomical limits (the recorded angles'
convention is not the literature's everywhere, ``docs/mocap.md``) is clipped into them, and
counted. The same fold primitives answer. Each answer is also scored for
likeness (:mod:`primopt.reach.likeness`, against the 10-90 % ranges of the training people's
recorded movements, the joint margins to the anatomical limits) and checked against the
limits that pinocchio reads from the model's URDF (:func:`primopt.human.model.urdf_limits`).
May use: numpy, :mod:`primopt.reach` (the reacher, prior, baselines, defaults, likeness, bow),
:mod:`primopt.database`, :mod:`primopt.errors`, :mod:`primopt.files`, :mod:`primopt.human.model`,
:mod:`primopt.ik`, :mod:`primopt.handpose`, :mod:`primopt.metrics`, :mod:`primopt.primitives`,
:mod:`primopt.progress`, :mod:`primopt.recorded`.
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
    from primopt.human.model import Subject
    from primopt.primitives import Primitives

#: The methods, in table order.
METHODS = ("human", "prior", "paper", "ik-min-jerk", "pink", "promp", "oracle")
#: The ``primopt reach`` flags each method is, on recorded primitives ("" for a baseline).
REACH_FLAGS = {
    "human": "(none: reach's default on recorded primitives; the fold's --prior-scales)",
    "prior": "--reference min-jerk --prior-weight 0.01 --prior-scales 0.8,0.2,0.01 "
    "--no-start-offset",
    "paper": "--prior none",
    "ik-min-jerk": "",
    "pink": "",
    "promp": "",
    "oracle": "",
}
#: The methods that also answer told the recorded end orientation (``grasp``).
GRASP_METHODS = ("human", "prior", "paper", "ik-min-jerk", "promp")
#: The suffix of a method's rows told the recorded end orientation.
GRASP = "+grasp"
#: Other names of the reach methods, after their flags: alias -> method.
ALIASES = {"reach-default": "human", "reference-min-jerk": "prior", "prior-none": "paper"}
#: The tracks: the people's own calibrated models, de Leva models of new people, or both.
TRACKS = ("calibrated", "new-person", "both")
#: The likeness measures a new-person summary gives (medians), of :mod:`primopt.reach.likeness`.
LIKENESS = ("start_speed_ratio", "end_speed_ratio", "path_ratio", "peak_speed_time")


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
    track: str = "calibrated"
    likeness: dict[str, float | None] = field(default_factory=dict)
    likeness_inside: bool | None = None
    outside_limits: bool | None = None
    final_orientation_error_rad: float | None = None


@dataclass
class HumanBench:
    """The rows of every method, the recorded movements' measures and each fold's choices.

    ``scales`` the human prior's scales, ``offset_joints`` the joints whose end posture it
    takes from the start offset (:class:`primopt.reach.prior.StartOffset`), per left-out person.
    ``new_person_recorded`` the new-person track's recorded movements: their likeness
    measures (measured fingertip) and whether their angles leave the new model's limits;
    ``starts_clipped`` how many of their starts were beyond those limits (clipped into them).
    """

    rows: list[Row]
    recorded_straightness: list[float]
    recorded_peak_speed_time: list[float]
    measured_straightness: list[float]
    measured_peak_speed_time: list[float]
    k: int
    scales: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    offset_joints: dict[str, list[bool]] = field(default_factory=dict)
    new_person_recorded: list[tuple[dict[str, float | None], bool]] = field(default_factory=list)
    starts_clipped: int = 0

    def summary(self, track: str = "calibrated") -> dict[str, dict[str, float]]:
        """Per method of ``track``: medians (p90 of the joint RMSE) over its movements, counts.

        Every track: the per-person spread (min, median, max over the people of their median
        joint RMSE) and the ``failed`` count; ``new-person`` also the likeness medians
        (:data:`LIKENESS`), the share of answers inside every recorded range and the answers
        outside the model's joint limits; a method told the end orientation (:data:`GRASP`)
        also the median ``final_orientation_error_rad``.
        """
        import numpy as np

        if track not in TRACKS[:2]:
            raise InputError("track", track, f"one of {', '.join(TRACKS[:2])}")
        out = {}
        of_track = [r for r in self.rows if r.track == track]
        for method in dict.fromkeys(r.method for r in of_track):
            rows = [r for r in of_track if r.method == method]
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
            out[method] |= _spread(rows, good)
            if method.endswith(GRASP):
                out[method]["final_orientation_error_rad"] = med("final_orientation_error_rad")
            if track == "new-person":
                out[method] |= _likeness_summary(good)
        if track == "new-person":
            out["recorded"] = self._recorded_new_person()
            return out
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

    def _recorded_new_person(self) -> dict[str, float]:
        """The new-person track's recorded movements: likeness medians, angles outside limits."""
        import numpy as np

        values = [m for m, _ in self.new_person_recorded]
        out: dict[str, float] = {"movements": len(values)}
        for name in LIKENESS:
            got = [v[name] for v in values if v[name] is not None]
            out[f"{name}_median"] = float(np.median(got)) if got else float("nan")
        out["outside_limits"] = sum(outside for _, outside in self.new_person_recorded)
        out["starts_clipped"] = self.starts_clipped
        return out


def _spread(rows: list[Row], good: list[Row]) -> dict[str, float]:
    """``failed`` (movements without a result) and the per-person spread of the joint RMSE."""
    import numpy as np

    people: dict[str, list[float]] = {}
    for r in good:
        people.setdefault(r.participant, []).append(r.joint_rmse_rad)
    medians = [float(np.median(v)) for v in people.values()]
    nan = float("nan")
    return {
        "failed": len(rows) - len(good),
        "joint_rmse_person_min_rad": min(medians, default=nan),
        "joint_rmse_person_median_rad": float(np.median(medians)) if medians else nan,
        "joint_rmse_person_max_rad": max(medians, default=nan),
    }


def _likeness_summary(good: list[Row]) -> dict[str, float]:
    """Likeness medians, the share inside every recorded range, answers outside the limits."""
    import numpy as np

    out: dict[str, float] = {}
    for name in LIKENESS:
        got = [v for r in good if (v := r.likeness.get(name)) is not None]
        out[f"{name}_median"] = float(np.median(got)) if got else float("nan")
    judged = [r.likeness_inside for r in good if r.likeness_inside is not None]
    out["likeness_inside_share"] = float(np.mean(judged)) if judged else float("nan")
    out["outside_limits"] = sum(bool(r.outside_limits) for r in good)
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
    groups ``groups`` (M,) the people (as ``primopt extract`` records them); fitted to the
    paths made to start and end at rest, as ``primopt extract`` fits recorded sources.
    """
    from primopt.primitives import fit
    from primopt.recorded import RECORDED_HUMAN_MODEL

    d = q - q[:, :, :1]
    prims = fit(
        d,
        k_max=k,
        centered=centered,
        sources=[{"model_name": RECORDED_HUMAN_MODEL}],
        rest_to_rest=True,
    )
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
    track: str = "calibrated",
    subjects: dict[str, Subject] | None = None,
    grasp: bool = False,
) -> HumanBench:
    """Leave-one-participant-out over the recorded database at ``database``.

    Parameters
    ----------
    database
        A recorded database (``source = "recorded"``) of two participants or more.
    k
        Number of primitives K of the reach methods.
    methods
        Any of :data:`METHODS` (or their :data:`ALIASES`).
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
    track
        One of :data:`TRACKS`: the rows of ``calibrated``, ``new-person`` or both
        (:attr:`Row.track`).
    subjects
        The subjects table (:func:`primopt.human.model.read_subjects_csv`): the new-person
        track's only knowledge of a left-out person (needed for it).
    grasp
        Also answer with the recorded end orientation given, each method of
        :data:`GRASP_METHODS` among ``methods`` (rows ``method`` + :data:`GRASP`).
    """
    import tempfile

    import numpy as np

    from primopt.database import read_database
    from primopt.human.model import human_arm

    path = Path(database)
    db = read_database(path)
    if db.attrs.get("source") != "recorded" or "participant" not in db.labels:
        raise DatabaseError(f"{path}: not a recorded database (primopt import-mocap)")
    folder = _models_dir(db, path, models_dir)  # a tampered models folder: refused first
    methods = tuple(ALIASES.get(m, m) for m in methods)
    unknown = sorted(set(methods) - set(METHODS))
    if unknown or not methods:
        raise InputError("methods", list(methods), f"some of {', '.join(METHODS)}")
    if track not in TRACKS:
        raise InputError("track", track, f"one of {', '.join(TRACKS)}")
    keep = db.converged
    who = db.labels["participant"]
    everyone = sorted(set(who[keep].tolist()))
    if len(everyone) < 2:
        raise DatabaseError(f"{path}: leave-one-participant-out needs two participants or more")
    chosen = everyone if participants is None else list(participants)
    if not chosen or set(chosen) - set(everyone):
        raise InputError("participants", chosen, f"some of {', '.join(everyone)}")
    tracks = TRACKS[:2] if track == "both" else (track,)
    if "new-person" in tracks and (subjects is None or set(chosen) - set(subjects)):
        missing = sorted(set(chosen) - set(subjects or {}))
        raise InputError("subjects", missing, "a subjects-table row for every left-out person")
    names = db.labels["model_name"]
    arms: dict[str, object] = {}

    def arm_of(name: str):
        if name not in arms:
            arms[name] = human_arm(folder / f"{name}.urdf", name)
        return arms[name]

    q = db.q  # (M, n, J)
    fk_target = np.array([arm_of(str(names[i])).hand(q[i, :, -1]) for i in range(len(q))])
    bench = HumanBench([], [], [], [], [], k)
    with tempfile.TemporaryDirectory(prefix="primopt-bench-") as scratch:
        new_models = _NewModels(Path(scratch), subjects or {})
        _folds(
            bench,
            db,
            chosen,
            methods,
            tracks,
            arm_of,
            new_models,
            fk_target,
            progress,
            centered=centered,
            prior_weight=prior_weight,
            start_offset=start_offset,
            grasp=grasp,
        )
    return bench


class _NewModels:
    """The new-person track's de Leva models (arm, URDF limits), one per person and side."""

    def __init__(self, folder: Path, subjects: dict[str, Subject]) -> None:
        self.folder, self.subjects, self.models = folder, subjects, {}

    def of(self, participant: str, side: str) -> tuple[object, np.ndarray]:
        """The arm model and its URDF's joint limits (6, 2) rad of one person's arm."""
        from primopt.human.model import human_arm, subject_model, urdf_limits

        key = (participant, side)
        if key not in self.models:
            urdf = self.folder / f"new_{len(self.models)}.urdf"
            urdf.write_text(subject_model(self.subjects[participant], side))
            self.models[key] = (human_arm(urdf, f"new {participant} {side}"), urdf_limits(urdf))
        return self.models[key]


def _folds(
    bench: HumanBench,
    db: Database,
    chosen: list[str],
    methods: tuple[str, ...],
    tracks: tuple[str, ...],
    arm_of,
    new_models: _NewModels,
    fk_target: np.ndarray,
    progress: bool,
    *,
    centered: bool,
    prior_weight: float,
    start_offset: bool,
    grasp: bool,
) -> None:
    """Every fold of :func:`run`: its primitives, then each left-out movement on each track."""
    import numpy as np

    from primopt.handpose import HandOrientation, matrix_quaternion
    from primopt.human.model import outside_limits
    from primopt.metrics import peak_speed_time, straightness
    from primopt.progress import Progress
    from primopt.reach.baselines import ProMPBaseline
    from primopt.reach.bow import PathBow
    from primopt.reach.joint_range import JointRange
    from primopt.reach.likeness import PERCENTILES, LikenessRanges, measures, report
    from primopt.reach.pace import Pace
    from primopt.reach.prior import WeightPrior
    from primopt.reach.reacher import ReachSettings

    q, k, keep = db.q, bench.k, db.converged
    who, names = db.labels["participant"], db.labels["model_name"]
    samples = q.shape[2]
    t = np.linspace(0.0, 1.0, samples)
    folds = [(p, np.flatnonzero(keep & (who == p))) for p in chosen]
    bar = Progress(len(folds), unit="participant", desc="bench human", enabled=progress)
    for left_out, tests in folds:
        train = np.flatnonzero(keep & (who != left_out))
        prims = fold_primitives(q[train], fk_target[train], k, centered, who[train])
        scales, _ = WeightPrior.select(prims, k, prims.task_group)
        bench.scales[left_out] = scales
        # grasp: the orientation NLPs of the fallback are new per fold and arm: not compiled
        common = {"k": k, "ipopt_compile": not grasp}
        # the training people's joint range, as reach takes it from recorded primitives' sources
        used = JointRange.of_paths(q[train], f"{len(train)} training movements").bounds
        # and their pace, so the left-out person's movements are never in it
        pace = Pace.of_paths(db.hand[train], f"{len(train)} training movements").profile
        # and how much they bow at a distance (in place of the one share HUMAN_REFERENCE_BOW)
        bow = PathBow.of_paths(db.hand[train], f"{len(train)} training movements").parameters
        # and their 10 % at a distance, the least path ratio of an answer
        least = PathBow.of_paths(
            db.hand[train], f"{len(train)} training movements", quantile=PERCENTILES[0]
        ).parameters
        settings = {
            "human": ReachSettings(
                **common,
                reference="prior",
                reference_ratio=bow,
                reference_timing=pace,
                path_ratio_floor=least,
                prior_weight=prior_weight,
                prior_scales=scales,
                start_offset=start_offset,
                joint_range=used,
            ),
            "prior": ReachSettings(**common, start_offset=False, joint_range=used),
            "paper": ReachSettings(**common, prior="none"),
        }
        answer = _Answers(prims, settings, bench, left_out, samples)
        if "promp" in methods:
            answer.promp = ProMPBaseline().fit(q[train].transpose(0, 2, 1), 1.0)
        ranges = None
        for i in tests:
            rec = q[i].T
            trial = str(db.labels["trial"][i])
            group = f"{left_out} {db.labels['task'][i]} {db.labels['arm'][i]}"
            for track in tracks:
                if track == "calibrated":
                    name = str(names[i])
                    arm, target, limits, q0 = arm_of(name), fk_target[i], None, rec[0]
                    rec_hand = arm.hand(rec)
                    bench.recorded_straightness.append(straightness(rec_hand))
                    bench.recorded_peak_speed_time.append(peak_speed_time(rec_hand, t))
                    bench.measured_straightness.append(straightness(db.hand[i].T))
                    bench.measured_peak_speed_time.append(peak_speed_time(db.hand[i].T, t))
                else:
                    side = str(db.labels["arm"][i])
                    arm, limits = new_models.of(left_out, side)
                    name, target, rec_hand = f"new {side}", arm.hand(rec[-1]), arm.hand(rec)
                    if ranges is None:  # the training people's movements, these limits
                        rows = [
                            measures(db.hand[j].T, q[j].T, limits[:, 0], limits[:, 1], db.t[j])
                            for j in train
                        ]
                        ranges = LikenessRanges.of_measures(
                            rows, f"10-90 % of {len(rows)} training movements"
                        )
                    own = measures(db.hand[i].T, rec, limits[:, 0], limits[:, 1], db.t[i])
                    bench.new_person_recorded.append((own, outside_limits(rec, limits)))
                    # a start beyond the model's limits (a convention mismatch): clipped in
                    q0 = np.clip(rec[0], limits[:, 0], limits[:, 1])
                    bench.starts_clipped += bool(np.any(q0 != rec[0]))
                end = HandOrientation(matrix_quaternion(arm.tip_rotation(rec[-1])))
                asks = [(m, None) for m in methods]
                asks += [(m, end) for m in methods if grasp and m in GRASP_METHODS]
                for method, asked in asks:
                    row = answer.row(method, track, arm, name, q0, rec, target, rec_hand, t, asked)
                    row.trial, row.group = trial, group
                    if row.status == "ok" and limits is not None:
                        gen = answer.last
                        like = report(gen, arm.hand(gen), limits[:, 0], limits[:, 1], ranges)
                        row.likeness = {m: like[m]["value"] for m in LIKENESS}
                        row.likeness_inside = not like["outside"]
                        row.outside_limits = outside_limits(gen, limits)
                    bench.rows.append(row)
        bar.update()
    bar.close()


class _Answers:
    """One fold's methods: each answers a task on an arm with a :class:`Row` (reachers cached)."""

    def __init__(
        self, prims: Primitives, settings: dict, bench: HumanBench, left_out: str, samples: int
    ) -> None:
        self.prims, self.settings, self.bench = prims, settings, bench
        self.left_out, self.samples = left_out, samples
        self.reachers: dict[tuple[str, str], object] = {}
        self.promp = None
        self.last: np.ndarray | None = None

    def generate(
        self, method: str, arm, name: str, q0, target, q_end, asked=None
    ) -> tuple[np.ndarray, float]:
        """The joint path (J, n) rad of ``method`` and its time, ms; PrimoptError if none.

        ``asked`` the end orientation (:class:`primopt.handpose.HandOrientation`), or None.
        """
        import numpy as np

        from primopt.ik import solve_ik, solve_pose_ik
        from primopt.reach.baselines import ik_track
        from primopt.reach.reacher import Reacher

        start = time.perf_counter()
        if method in self.settings:
            key = (method, name)
            if key not in self.reachers:
                self.reachers[key] = Reacher(arm, self.prims, self.settings[method])
                prior = self.reachers[key].prior if method == "human" else None
                if prior is not None and prior.start_offset is not None:
                    self.bench.offset_joints[self.left_out] = prior.start_offset.joints.tolist()
            result = self.reachers[key].solve(q0, target, orientation=asked)
            if result.status != "ok":
                raise PrimoptError(f"reach {result.status}")
            return result.q, result.solve_ms
        if method == "oracle":
            return _min_jerk_joints(q0, q_end, self.samples), float("nan")
        if method == "ik-min-jerk":
            if asked is None:
                ik = solve_ik(arm.model, arm.tip_id, target, q0)
            else:
                ik = solve_pose_ik(arm.model, arm.tip_id, target, q0, rotation=asked.rotation)
            if not ik.converged:
                raise PrimoptError("IK did not converge")
            gen = _min_jerk_joints(q0, np.array(ik.q), self.samples)
        elif method == "pink":
            gen = ik_track(arm, q0, target, samples=self.samples)
        else:
            rotation = None if asked is None else asked.rotation
            gen, _, _ = self.promp.generate(arm, q0, target, rotation=rotation)
        return gen, 1e3 * (time.perf_counter() - start)

    def row(self, method, track, arm, name, q0, rec, target, rec_hand, t, asked=None) -> Row:
        """The :class:`Row` of ``method`` from ``q0`` to ``target`` (its path in :attr:`last`).

        Compared with the recorded path ``rec`` (J, n) rad and its hand ``rec_hand`` (J, 3) m.
        With ``asked`` (the end orientation) the row is ``method`` + :data:`GRASP` and has the
        end orientation's error, by pinocchio's forward kinematics of the answer.
        """
        import numpy as np

        from primopt.handpose import orientation_error
        from primopt.metrics import peak_speed_time, straightness

        self.last = None
        label = method if asked is None else method + GRASP
        try:
            gen, ms = self.generate(method, arm, f"{track} {name}", q0, target, rec[-1], asked)
        except PrimoptError as error:
            nan = float("nan")
            return Row(label, self.left_out, "", *[nan] * 7, str(error), track=track)
        self.last = gen
        hand = arm.hand(gen)
        turned = None if asked is None else orientation_error(arm, gen[-1], asked)
        return Row(
            method=label,
            participant=self.left_out,
            trial="",
            joint_rmse_rad=float(np.sqrt(np.mean((gen - rec) ** 2))),
            end_rmse_rad=float(np.sqrt(np.mean((gen[-1] - rec[-1]) ** 2))),
            hand_rmse_m=float(np.sqrt(np.mean(np.sum((hand - rec_hand) ** 2, 1)))),
            final_error_m=float(np.linalg.norm(hand[-1] - target)),
            straightness=straightness(hand),
            peak_speed_time=peak_speed_time(hand, t),
            solve_ms=float(ms),
            end_error_rad=tuple(float(v) for v in gen[-1] - rec[-1]),
            track=track,
            final_orientation_error_rad=turned,
        )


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


def _head(columns: tuple[tuple[str, str, str], ...]) -> list[str]:
    """The header and rule lines of a markdown table of ``columns`` after the method."""
    return [
        "| method | " + " | ".join(h for _, h, _ in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]


def markdown(bench: HumanBench) -> str:
    """The summary as a markdown table (one row per method, then the recorded movements)."""
    summary = bench.summary()
    lines = _head(_COLUMNS)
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


#: The new-person table's columns: (summary key, header, format).
_NEW_PERSON_COLUMNS = (
    ("joint_rmse_rad", "joint RMSE median (rad)", "{:.3f}"),
    ("joint_rmse_p90_rad", "p90 (rad)", "{:.3f}"),
    ("joint_rmse_person_min_rad", "per person min", "{:.3f}"),
    ("joint_rmse_person_median_rad", "per person median", "{:.3f}"),
    ("joint_rmse_person_max_rad", "per person max", "{:.3f}"),
    ("failed", "failed", "{}"),
    ("start_speed_ratio_median", "start speed / peak", "{:.3f}"),
    ("end_speed_ratio_median", "end speed / peak", "{:.3f}"),
    ("path_ratio_median", "path / straight", "{:.3f}"),
    ("peak_speed_time_median", "peak speed (T)", "{:.2f}"),
    ("likeness_inside_share", "inside recorded 10-90 %", "{:.2f}"),
    ("outside_limits", "outside limits", "{}"),
)


def markdown_new_person(bench: HumanBench) -> str:
    """The new-person track's summary as a markdown table (methods, then the recorded)."""
    summary = bench.summary("new-person")
    lines = _head(_NEW_PERSON_COLUMNS)
    for method, s in summary.items():
        if method == "recorded":
            continue
        cells = [form.format(s[key]) for key, _, form in _NEW_PERSON_COLUMNS]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    r = summary["recorded"]
    cells = [form.format(r[key]) if key in r else "" for key, _, form in _NEW_PERSON_COLUMNS]
    lines.append("| recorded (measured fingertip) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
