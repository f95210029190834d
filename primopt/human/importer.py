"""The import of the UE-ADL recordings into one ``source = "recorded"`` movement database.

The UE-ADL folder (``../shared/datasets/ue-adl``, README there) holds, per participant and
trial, a Vicon Nexus marker export ``ADL0NN<T><S><i>.csv`` and the processed joint angles
``...angles.csv``. :func:`import_mocap` maps every usable trial onto the 6-joint arm
(:func:`primopt.human.trials.map_trial`), calibrates one arm model per participant and side
(:mod:`primopt.human.calibration`, :mod:`primopt.human.model`) and writes the database in
the layout of ``docs/hdf5_layout.md``, atomically. Formats, conventions and the measured
numbers: ``docs/mocap.md``.
May use: numpy, the other :mod:`primopt.human` modules except ``bench``, :mod:`primopt.database`,
:mod:`primopt.plan`, :mod:`primopt.movement`, :mod:`primopt.recorded` (the model name),
:mod:`primopt.store`, :mod:`primopt.progress`, :mod:`primopt.errors`, :mod:`primopt.arm`.
"""

from __future__ import annotations

import hashlib
import math
import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from primopt.arm import ArmModel
from primopt.database import RECORDED_STATUS, DatabaseWriter
from primopt.errors import DatabaseError, InputError, TrialRejected
from primopt.human.calibration import CALIBRATIONS, PARAMETERS, fit_arm
from primopt.human.markers import (
    MAX_GAP_S,
    REACH_LABELS,
    MarkerMap,
    check_markers,
    map_marker_trial,
    read_marker_map,
)
from primopt.human.model import (
    JOINTS,
    Subject,
    anatomical_limits,
    human_arm,
    model_name,
    read_subjects,
    read_subjects_csv,
    widened_limits,
    write_human_urdf,
)
from primopt.human.readers import read_angle_csv, read_marker_csv
from primopt.human.segments import (
    MIN_PEAK_FRACTION,
    MIN_PEAK_SPEED,
    MIN_REST_S,
    MIN_TRAVEL_M,
    PHASE_CUTOFF_HZ,
    PHASE_FRACTION,
    PHASES,
    REST_FRACTION,
)
from primopt.human.signals import CUTOFF_HZ, MAX_GAP_FRAMES
from primopt.human.static import StaticPose, read_static_pose
from primopt.human.trials import LEFT_SIGNS, SAMPLES, RecordedTrial, map_trial
from primopt.movement import Movement, Task
from primopt.plan import Plan
from primopt.recorded import JOINT_CONVENTION, RECORDED_HUMAN_MODEL
from primopt.store import check_folder, commit_file, fsync, one_writer

#: Task names and their letter in the trial names.
TASKS = {"forward": "F", "across": "A"}
#: Arm choices and the sides they select.
ARMS = {"right": ("right",), "left": ("left",), "both": ("right", "left")}
#: Label columns of a recorded database.
LABELS = {
    "participant": "str",
    "trial": "str",
    "task": "str",
    "arm": "str",
    "model_name": "str",
    "model_sha256": "str",
    "true_duration_s": "float",
    "onset_frame": "float",
    "speed_fit_residual": "float",
    "fk_rms_error_m": "float",
}


@dataclass(frozen=True)
class ImportReport:
    """Outcome of :func:`import_mocap`.

    Parameters
    ----------
    out_path
        The database written.
    models_dir
        The folder of the per-participant URDFs.
    imported
        Names of the imported trials, in database (plan) order: one per movement (a C3D
        trial with several reaches is named once per reach).
    rejected
        Rejected trial name -> reason.
    fk_error_cm
        RMS fingertip error of each model, FK(model, measured q) vs the measured path,
        over its imported trials (the trials it was calibrated on), by model name, cm.
    calibration
        The calibration of the models (:data:`primopt.human.calibration.CALIBRATIONS`).
    trial_fk_error_cm
        RMS fingertip error of each imported trial, by trial name, cm.
    trials
        C3D imports: each imported trial's participant and how it was found, its body
        frame and its FK error (:meth:`primopt.human.bodyframe.BodyFrame.describe`).
    static_segments_m
        C3D imports: the segment lengths measured on each participant's static trial, m.
    """

    out_path: Path
    models_dir: Path
    imported: tuple[str, ...]
    rejected: dict[str, str] = field(default_factory=dict)
    fk_error_cm: dict[str, float] = field(default_factory=dict)
    calibration: str = CALIBRATIONS[0]
    trial_fk_error_cm: dict[str, float] = field(default_factory=dict)
    trials: dict[str, dict] = field(default_factory=dict)
    static_segments_m: dict[str, dict[str, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if set(self.imported) & set(self.rejected):
            raise InputError("imported/rejected", self.imported, "disjoint trial names")


def _choices(name: str, given: Iterable[str] | str | None, valid: Iterable[str]) -> list[str]:
    """``given`` (None: all of ``valid``) checked against ``valid``, in ``valid`` order."""
    valid = list(valid)
    if given is None:
        return valid
    chosen = [given] if isinstance(given, str) else list(given)
    unknown = [g for g in chosen if g not in valid]
    if unknown or not chosen:
        raise InputError(name, unknown or chosen, f"a non-empty selection of {valid}")
    return [v for v in valid if v in chosen]


def _movement(trial: RecordedTrial, i: int, model: ArmModel, samples: int) -> Movement:
    """``trial`` as the :class:`Movement` of plan index ``i`` (neutral solver columns)."""
    t = np.linspace(0.0, 1.0, samples)
    nan = np.full((samples, 12), np.nan)
    return Movement(
        task=Task(q0=trial.q[0], target=trial.hand[-1], duration=1.0, target_index=i),
        t=t,
        q=trial.q,
        qd=np.gradient(trial.q, t, axis=0),
        u=nan,
        force=nan.copy(),
        hand=trial.hand,
        status=RECORDED_STATUS,
        iterations=0,
        cost=math.nan,
        solve_s=math.nan,
        final_error_m=0.0,
    )


def _fit_models(
    trials: list[RecordedTrial], subjects: dict[str, Subject], folder: Path, calibration: str
) -> tuple[
    dict[tuple[str, str], tuple[ArmModel, str]], dict[str, list[float]], list[RecordedTrial]
]:
    """Calibrate and write one URDF per (participant, side).

    Returns the models and their sha256, each model's angle offsets (rad, by model name) and
    the trials with their angles converted into the joint convention
    (:class:`primopt.human.convention.AngleConversion`). Joint limits: the anatomical ranges,
    widened to the converted angles the person recorded with that arm where they went beyond
    them (:func:`primopt.human.model.widened_limits`).
    """
    models, offsets, converted = {}, {}, list(trials)
    for key in sorted({(t.participant, t.side) for t in trials}):
        subject, side = subjects[key[0]], key[1]
        members = [i for i, t in enumerate(trials) if (t.participant, t.side) == key]
        fitted = fit_arm([trials[i] for i in members], subject, side, calibration)
        for i in members:
            converted[i] = replace(trials[i], q=fitted.conversion.apply(trials[i].q))
        q = np.concatenate([converted[i].q for i in members])
        limits = widened_limits(anatomical_limits(side), q)
        path, sha = write_human_urdf(subject, side, fitted.geometry, folder, limits)
        models[key] = (human_arm(path, model_name(*key)), sha)
        offsets[model_name(*key)] = fitted.conversion.offsets_rad.tolist()
    return models, offsets, converted


def import_mocap(
    dataset_dir: str | Path,
    out_path: str | Path,
    *,
    subjects: Iterable[str] | str | None = None,
    tasks: Iterable[str] | str = ("forward", "across"),
    arm: str = "both",
    calibration: str = CALIBRATIONS[0],
    progress: bool = False,
) -> ImportReport:
    """Import the UE-ADL reaching trials into one recorded database.

    Parameters
    ----------
    dataset_dir
        The UE-ADL folder (``subjects.csv`` and one folder per participant).
    out_path
        Database file to create; the URDFs go to the sibling folder ``<stem>_models``.
    subjects
        Participant codes to import (default: every row of ``subjects.csv``).
    tasks
        Any of ``"forward"``, ``"across"``.
    arm
        ``"right"``, ``"left"`` or ``"both"``.
    calibration
        ``"full"`` (default): each arm's chain calibrated on its trials, the hand path in
        the shoulder frame of the participant's static trial (a participant without a usable
        static trial has every trial rejected); ``"rigid"``: the measured chain placed by a
        rigid fit, the hand path in the trial's arm frame (:mod:`primopt.human.calibration`).
    progress
        Show a progress bar over the trials.

    Returns
    -------
    ImportReport
        Imported and rejected trials (with reasons) and the models' FK errors.

    Raises
    ------
    DatabaseError
        If the folder is not a UE-ADL folder, a participant folder is missing, the output
        or its models folder exists, or no trial is usable. Nothing is left behind.
        The import is atomic: trials are written into the hidden staging folder
        ``.<name>.importing`` beside ``out_path``; the models folder and then the database
        appear only when every trial is written. A killed import leaves only the staging
        folder, which the next import to the same name removes.
    InputError
        For unknown subjects, tasks, arm or calibration, or an empty selection.
    """
    dataset_dir, out_path = Path(dataset_dir), Path(out_path)
    if calibration not in CALIBRATIONS:
        raise InputError("calibration", calibration, f"one of {', '.join(CALIBRATIONS)}")
    table = read_subjects(dataset_dir)
    chosen = _choices("subjects", subjects, table)
    letters = [TASKS[t] for t in _choices("tasks", tasks, TASKS)]
    if arm not in ARMS:
        raise InputError("arm", arm, f"one of {', '.join(ARMS)}")
    if not out_path.parent.is_dir():
        raise DatabaseError(f"{out_path.parent}: output folder does not exist")
    models_dir = out_path.with_name(f"{out_path.stem}_models")
    with one_writer(out_path):
        _clear_staging(out_path, models_dir)
        for taken in (out_path, models_dir):
            if taken.exists():
                raise DatabaseError(f"{taken}: already exists; pick another output name")
        return _import(
            dataset_dir, out_path, models_dir, table, chosen, letters, arm, calibration, progress
        )


def _staging(out_path: Path) -> Path:
    """The hidden folder an import writes into before its outputs appear (atomic import)."""
    return out_path.with_name(f".{out_path.name}.importing")


def _clear_staging(out_path: Path, models_dir: Path) -> None:
    """Remove what a killed import left behind.

    Its staging folder, and a models folder it had already moved into place when it was
    killed before the database appeared (its staging folder then holds ``COMMITTING``).
    """
    staging = _staging(out_path)
    if not staging.is_symlink() and not staging.exists():
        return
    check_folder(staging, f"the import of {out_path}")  # not a link nor another user's
    if (staging / "COMMITTING").exists() and not out_path.exists() and models_dir.is_dir():
        shutil.rmtree(models_dir)
    shutil.rmtree(staging)


def _import(
    dataset_dir: Path,
    out_path: Path,
    models_dir: Path,
    table: dict[str, Subject],
    chosen: list[str],
    letters: list[str],
    arm: str,
    calibration: str,
    progress: bool,
) -> ImportReport:
    """Read, map and write the trials under the staging folder, then move them into place."""
    poses = _static_poses(dataset_dir, chosen, ARMS[arm]) if calibration == "full" else None
    names = [
        (p, f"{p}{letter}{side[0].upper()}{i}", task, side)
        for p in chosen
        for task, letter in TASKS.items()
        if letter in letters
        for side in ARMS[arm]
        for i in range(1, 6)
    ]
    trials, rejected = _read_trials(dataset_dir, names, poses, progress)
    params = {"calibration": calibration, "calibration_parameters": PARAMETERS[calibration]}
    return _commit(dataset_dir, out_path, models_dir, trials, rejected, table, params)


def _static_poses(
    dataset_dir: Path, participants: list[str], sides: tuple[str, ...]
) -> dict[tuple[str, str], StaticPose | str]:
    """Each (participant, side)'s static pose, or the reason it is unusable."""
    poses: dict[tuple[str, str], StaticPose | str] = {}
    for participant in participants:
        if not (dataset_dir / participant).is_dir():
            raise DatabaseError(f"{dataset_dir / participant}: participant folder missing")
        path = dataset_dir / participant / f"{participant}_static.csv"
        for side in sides:
            try:
                if not path.is_file():
                    raise TrialRejected(f"no static trial {path.name}")
                poses[participant, side] = read_static_pose(read_marker_csv(path), side, path.name)
            except (TrialRejected, DatabaseError, InputError) as error:
                poses[participant, side] = f"{error} (needed by the full calibration)"
    return poses


def _commit(
    dataset_dir: Path,
    out_path: Path,
    models_dir: Path,
    trials: list[RecordedTrial],
    rejected: dict[str, str],
    table: dict[str, Subject],
    params: dict,
    labels: dict[str, str] = LABELS,
) -> ImportReport:
    """Write ``trials`` under the staging folder, then move the models and database into place.

    ``labels``: the label columns (:data:`LABELS` and those the trials carry).
    """
    if not trials:
        raise DatabaseError(f"{dataset_dir}: no usable trial in the selection ({rejected})")
    staging = _staging(out_path)
    staging.mkdir()
    try:
        (staging / models_dir.name).mkdir()
        report = _write(
            trials,
            rejected,
            table,
            staging / out_path.name,
            staging / models_dir.name,
            params,
            labels,
        )
        # the commit: the models folder, then the database (the database appears last)
        (staging / "COMMITTING").touch()
        fsync(staging)
        (staging / models_dir.name).rename(models_dir)
        commit_file(staging / out_path.name, out_path, replace=False)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return replace(report, out_path=out_path, models_dir=models_dir)


def _read_trials(
    dataset_dir: Path,
    names: list[tuple[str, str, str, str]],
    poses: dict[tuple[str, str], StaticPose | str] | None,
    progress: bool,
) -> tuple[list[RecordedTrial], dict[str, str]]:
    """Read and map the named trials; return the usable ones and the rejected with reasons.

    ``poses``: the static pose (or the reason there is none) of each (participant, side),
    for the shoulder-frame hand path; None: the trials' arm frames.
    """
    from primopt.progress import Progress

    trials, rejected = [], {}
    with Progress(len(names), unit="trial", desc="import-mocap", enabled=progress) as shown:
        for entry in names:
            pose = None if poses is None else poses[entry[0], entry[3]]
            if isinstance(pose, str):
                rejected[entry[1]] = pose
            else:
                _read_trial(dataset_dir, entry, pose, trials, rejected)
            shown.update(1, rejected=len(rejected))
    return trials, rejected


def _read_trial(
    dataset_dir: Path,
    entry: tuple[str, str, str, str],
    pose: StaticPose | None,
    trials: list[RecordedTrial],
    rejected: dict[str, str],
) -> None:
    """Read and map one named trial into ``trials``, or its reason into ``rejected``."""
    participant, name, task, side = entry
    folder = dataset_dir / participant
    if not folder.is_dir():
        raise DatabaseError(f"{folder}: participant folder missing")
    files = folder / f"{name}.csv", folder / f"{name}angles.csv"
    absent = [f.name for f in files if not f.is_file()]
    if absent:
        rejected[name] = f"missing file(s) {absent}"
        return
    try:
        trials.append(
            map_trial(
                read_marker_csv(files[0]),
                read_angle_csv(files[1]),
                participant=participant,
                name=name,
                task=task,
                side=side,
                static=pose,
            )
        )
    except (TrialRejected, DatabaseError, InputError) as error:
        rejected[name] = str(error)


def _write(
    trials: list[RecordedTrial],
    rejected: dict[str, str],
    table: dict[str, Subject],
    out_path: Path,
    models_dir: Path,
    extra_params: dict,
    label_columns: dict[str, str] = LABELS,
) -> ImportReport:
    """Calibrate the models, then write the database of ``trials``; return the report.

    ``extra_params`` are added to (and may override) the UE-ADL import parameters; their
    ``calibration`` is the models' (:data:`CALIBRATIONS`). ``label_columns``: :data:`LABELS`
    and the columns of the trials' own ``labels``.
    """
    calibration = extra_params["calibration"]
    models, offsets, trials = _fit_models(trials, table, models_dir, calibration)
    manifest = "".join(f"{model_name(*k)} {sha}\n" for k, (_, sha) in sorted(models.items()))
    targets = np.array([t.hand[-1] for t in trials])
    m = len(trials)
    plan = Plan(
        sequence="recorded",
        start_index=np.full(m, -1),
        target_index=np.arange(m),
        depends_on=np.full(m, -1),
        duration=np.ones(m),
        grid_points=targets,
        rest_posture=np.mean([t.q[0] for t in trials], axis=0),
    )
    attrs = {
        "source": "recorded",
        "model_name": RECORDED_HUMAN_MODEL,
        "model_sha256": hashlib.sha256(manifest.encode()).hexdigest(),
        "models_manifest": manifest,
        "models_dir": models_dir.name,
    }
    params = {
        "dataset": "ue-adl",
        "samples": SAMPLES,
        "cutoff_hz": CUTOFF_HZ,
        "max_gap_frames": MAX_GAP_FRAMES,
        "left_signs": list(LEFT_SIGNS),
        "joints": [name for name, _ in JOINTS],
        "joint_convention": JOINT_CONVENTION,
        "angle_offsets_rad": offsets,
        **extra_params,
    }
    errors: dict[str, list[np.ndarray]] = {}
    per_trial: dict[str, list[np.ndarray]] = {}
    with DatabaseWriter.create(
        out_path,
        plan=plan,
        attrs=attrs,
        params=params,
        samples=SAMPLES,
        n_joints=6,
        labels=label_columns,
        checkpoint_every=10_000,
        checkpoint_s=3600.0,
    ) as writer:
        for i, trial in enumerate(trials):
            model, sha = models[(trial.participant, trial.side)]
            err = np.linalg.norm(model.hand(trial.q) - trial.hand, axis=1)
            errors.setdefault(model.name, []).append(err)
            per_trial.setdefault(trial.name, []).append(err)
            labels = {
                "participant": trial.participant,
                "trial": trial.name,
                "task": trial.task,
                "arm": trial.side,
                "model_name": model.name,
                "model_sha256": sha,
                "true_duration_s": trial.duration_s,
                "onset_frame": float(trial.onset_frame),
                "speed_fit_residual": trial.speed_fit_residual,
                "fk_rms_error_m": float(np.sqrt(np.mean(err**2))),
                **trial.labels,
            }
            writer.write(i, _movement(trial, i, model, SAMPLES), labels=labels)
    fk_cm = _rms_cm(errors)
    return ImportReport(
        out_path,
        models_dir,
        tuple(t.name for t in trials),
        rejected,
        fk_cm,
        calibration,
        _rms_cm(per_trial),
    )


def _rms_cm(errors: dict[str, list[np.ndarray]]) -> dict[str, float]:
    """RMS of each key's distances (m), cm."""
    return {k: float(100 * np.sqrt(np.mean(np.concatenate(v) ** 2))) for k, v in errors.items()}


def import_c3d(
    c3d_dir: str | Path,
    out_path: str | Path,
    marker_map: str | Path | MarkerMap,
    *,
    subjects_csv: str | Path | None = None,
    subjects: Iterable[str] | str | None = None,
    progress: bool = False,
    up: str | None = None,
    forward: str | None = None,
    subject: str | None = None,
    static: str | None = None,
    phases: Iterable[str] | str = PHASES[:1],
    max_gap_s: float = MAX_GAP_S,
) -> ImportReport:
    """Import a folder of C3D trials of one arm, joint angles from the file or the markers.

    Parameters
    ----------
    c3d_dir
        Folder of ``*.c3d`` files: marker points, and the joint angles of the map's
        ``angles`` channels if it names them (else computed from the markers). The person
        of a file: :func:`primopt.human.persons.file_person` (its C3D subject, else its
        name); its body frame: :func:`primopt.human.bodyframe.body_frame`.
    out_path
        Database file to create; the URDFs go to the sibling folder ``<stem>_models``.
    marker_map
        A :class:`primopt.human.markers.MarkerMap` or its JSON file (``docs/mocap.md``).
    subjects_csv
        Subjects table (layout of UE-ADL's ``subjects.csv``) [``c3d_dir/subjects.csv``].
    subjects
        Participant codes to import [every row of the table].
    progress
        Show a progress bar over the trials.
    up, forward
        The lab's vertical and the person's forward direction, ``X,Y,Z`` or ``+Z``
        (``--up``, ``--forward``), overriding the file and the markers.
    subject
        The participant of every file (``--subject``), overriding the file.
    static
        Name pattern of the static trials (``--static``) [the map's ``static``].
    phases
        The reaches kept (:data:`primopt.human.segments.PHASES`): ``outbound`` (default)
        and/or ``return``; each trial is cut into its reaches
        (:func:`primopt.human.markers.map_marker_trial`), a trial without one of ``phases``
        is rejected with what it holds.
    max_gap_s
        Longest marker gap filled (cubic spline), s; a longer one rejects the trial.

    Raises
    ------
    InputError
        A bad marker map, a file lacking one of its markers (naming the file's labels), a
        body frame that cannot be found, unknown subjects or phases, a ``max_gap_s`` not
        finite and >= 0.
    DatabaseError
        No C3D file or usable trial, a missing subjects table, an unreadable C3D file, an
        existing output. Nothing is written then (the import is atomic as
        :func:`import_mocap`'s).
    """
    from fnmatch import fnmatch

    from primopt.human.bodyframe import body_frame, parse_axis
    from primopt.human.persons import file_person
    from primopt.human.readers import read_c3d_recording

    c3d_dir, out_path = Path(c3d_dir), Path(out_path)
    if not isinstance(marker_map, MarkerMap):
        marker_map = read_marker_map(marker_map)
    forced = {
        "up": None if up is None else parse_axis(up, "--up"),
        "forward": None if forward is None else parse_axis(forward, "--forward"),
    }
    table = read_subjects_csv(
        subjects_csv if subjects_csv is not None else c3d_dir / "subjects.csv"
    )
    chosen = _choices("subjects", subjects, table)
    pattern = static if static is not None else marker_map.static
    kept = tuple(_choices("phases", phases, PHASES))
    if not (math.isfinite(max_gap_s) and max_gap_s >= 0.0):
        raise InputError("max_gap_s", max_gap_s, "a gap length >= 0 s")
    files = sorted(c3d_dir.glob("*.c3d")) if c3d_dir.is_dir() else []
    statics = [f for f in files if pattern is not None and fnmatch(f.name, pattern)]
    files = [f for f in files if f not in statics]
    if not files:
        raise DatabaseError(f"{c3d_dir}: no *.c3d movement file")
    if pattern is not None and static is not None and not statics:
        raise InputError("--static", static, f"a pattern matching a *.c3d file of {c3d_dir}")
    if not out_path.parent.is_dir():
        raise DatabaseError(f"{out_path.parent}: output folder does not exist")
    # every file read and checked before writing: its markers, the map's angle channels,
    # its body frame
    recordings = {
        f: read_c3d_recording(f, marker_map.angles, marker_map.angle_unit) for f in files + statics
    }
    frames = {}
    for path, recording in recordings.items():
        check_markers(marker_map, recording.trial, path.name)
        if path in statics:
            continue
        frames[path] = body_frame(
            recording.trial,
            side=marker_map.side,
            shoulder=marker_map.points["shoulder"],
            opposite_shoulder=marker_map.opposite_shoulder,
            trunk=marker_map.trunk,
            up=forced["up"],
            forward=forced["forward"],
            y_screen=recording.y_screen,
            where=path.name,
        )
    table, static_lengths = _c3d_segments(
        table, marker_map, {f: recordings[f] for f in statics}, subject
    )
    models_dir = out_path.with_name(f"{out_path.stem}_models")
    with one_writer(out_path):
        _clear_staging(out_path, models_dir)
        for taken in (out_path, models_dir):
            if taken.exists():
                raise DatabaseError(f"{taken}: already exists; pick another output name")
        from primopt.progress import Progress

        trials, rejected, info = [], {}, {}
        with Progress(len(files), unit="trial", desc="import-mocap", enabled=progress) as shown:
            for path in files:
                recording = recordings[path]
                try:
                    participant, source = file_person(
                        path.stem, recording, marker_map.names(), table, subject
                    )
                    if participant in chosen:
                        reaches = map_marker_trial(
                            recording.trial,
                            marker_map,
                            participant=participant,
                            name=path.stem,
                            angles=recording.angles,
                            frame=frames[path].axes,
                            phases=kept,
                            max_gap_s=max_gap_s,
                        )
                        for reach in reaches:
                            _check_start(reach, forced)
                        trials.extend(reaches)
                        info[path.stem] = {
                            "participant": participant,
                            "participant_from": source,
                            **frames[path].describe(),
                        }
                except TrialRejected as error:
                    rejected[path.stem] = str(error)
                shown.update(1, rejected=len(rejected))
        params = {
            "dataset": "c3d",
            "calibration": "rigid",
            "calibration_parameters": PARAMETERS["rigid"],
            "angles": "from the file's channels (marker_map.angles)"
            if marker_map.angles
            else "from markers (primopt.human.markers.angles_from_points)",
            "phases": list(kept),
            "max_gap_s": max_gap_s,
            "max_gap_frames": "max_gap_s x the file's rate",
            "gap_fill": "cubic spline of each coordinate (scipy CubicSpline); ends held",
            "segmentation": {
                "rest_fraction": REST_FRACTION,
                "min_rest_s": MIN_REST_S,
                "min_peak_speed": MIN_PEAK_SPEED,
                "min_peak_fraction": MIN_PEAK_FRACTION,
                "phase_fraction": PHASE_FRACTION,
                "phase_cutoff_hz": PHASE_CUTOFF_HZ,
                "min_travel_m": MIN_TRAVEL_M,
            },
            "marker_map": _map_params(marker_map),
            "body_frames": info,
            "static_segments_m": static_lengths,
        }
        labels = {**LABELS, **REACH_LABELS}
        report = _commit(c3d_dir, out_path, models_dir, trials, rejected, table, params, labels)
        for name, fk in report.trial_fk_error_cm.items():
            info[name]["fk_rms_error_cm"] = fk
        return replace(report, trials=info, static_segments_m=static_lengths)


def _map_params(marker_map: MarkerMap) -> dict:
    """The marker map as the database's ``params.marker_map``."""
    return {
        "side": marker_map.side,
        "task": marker_map.task,
        "opposite_shoulder": list(marker_map.opposite_shoulder),
        "target": list(marker_map.target),
        **{k: list(v) for k, v in marker_map.points.items()},
        **(
            {
                "angles": [[label, i] for label, i in marker_map.angles],
                "angle_unit": marker_map.angle_unit,
            }
            if marker_map.angles
            else {}
        ),
        **(
            {"trunk": {k: list(v) for k, v in marker_map.trunk.items()}} if marker_map.trunk else {}
        ),
        **(
            {"hand_offset_m": marker_map.hand_offset_m}
            if marker_map.hand_offset_m is not None
            else {}
        ),
        **({"static": marker_map.static} if marker_map.static else {}),
    }


def _c3d_segments(
    table: dict[str, Subject],
    marker_map: MarkerMap,
    statics: dict[Path, object],
    forced: str | None,
) -> tuple[dict[str, Subject], dict[str, dict[str, float]]]:
    """The subjects table with the map's hand offset and each static trial's lengths.

    The map's ``hand_offset_m`` sets every person's hand on the map's side; a person's
    static trial then sets their upper arm, forearm and hand on that side (measured on
    them). Returns the table and the static lengths by participant, m.
    """
    from primopt.human.persons import file_person, static_segments

    side = marker_map.side
    if marker_map.hand_offset_m is not None:
        table = {
            code: replace(s, hand_m={**(s.hand_m or {}), side: marker_map.hand_offset_m})
            for code, s in table.items()
        }
    measured = {}
    for path, recording in statics.items():
        try:
            code, _ = file_person(path.stem, recording, marker_map.names(), table, forced)
        except TrialRejected as error:
            raise InputError(f"static trial {path.name}", "no person", str(error)) from error
        lengths = static_segments(recording, marker_map.points, path.name)
        measured[code] = lengths
        s = table[code]
        table[code] = replace(
            s,
            upper_arm_m={**s.upper_arm_m, side: lengths["upper_arm"]},
            forearm_m={**s.forearm_m, side: lengths["forearm"]},
            hand_m={**(s.hand_m or {}), side: lengths["hand"]},
        )
    return table, measured


def _check_start(trial: RecordedTrial, forced: dict[str, np.ndarray | None]) -> None:
    """The start-posture checks of a mapped reach (its points in the body frame).

    A problem rejects the trial, or only warns if the user set the frame (``--up`` or
    ``--forward``: their word stands).
    """
    import warnings

    from primopt.human.bodyframe import start_posture_problems

    problems = start_posture_problems(np.zeros(3), trial.elbow[0], trial.wrist[0], trial.hand[0])
    if not problems:
        return
    if forced["up"] is None and forced["forward"] is None:
        raise TrialRejected(problems[0])
    for problem in problems:
        warnings.warn(f"{trial.name}: {problem}", stacklevel=3)
