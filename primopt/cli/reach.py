"""The command that answers reach queries (reach): one query, or a tasks file on Dask.

May use: :mod:`primopt.cli.options`, :mod:`primopt.cli.output`, :mod:`primopt.store`,
:mod:`primopt.errors`, :mod:`primopt.jsonsafe`; inside the functions :mod:`primopt.reach`,
:mod:`primopt.primitives`, :mod:`primopt.synthesis.build`, :mod:`primopt.arm`,
:mod:`primopt.files`, :mod:`primopt.recorded`, :mod:`primopt.human`, :mod:`primopt.viz`,
:mod:`primopt.database` (a models folder checked against its database).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from collections import Counter
from pathlib import Path

from primopt.cli.options import (
    ARM_OPTIONS,
    add_balance_option,
    add_model_options,
    add_orientation_options,
    add_scene_options,
    add_scheduler_tls,
    arm_spec,
    asked_orientation_of,
    check_reachable,
    duration_s,
    number_list,
    positive_float,
    positive_int,
)
from primopt.cli.output import clearance_words, print_json
from primopt.errors import BoundError, InputError
from primopt.jsonsafe import MAX_DEPTH, finite, loads, read_bounded
from primopt.store import check_not_input, check_output

#: Most tasks in one ``reach --tasks`` file, and the largest such file (bytes).
MAX_TASKS = 100_000


MAX_TASKS_BYTES = 64 * 2**20


def cmd_reach(args: argparse.Namespace) -> int:
    """Reach queries from primitives."""
    from primopt.primitives import load_primitives
    from primopt.reach.queries import duration_fields
    from primopt.reach.reacher import Reacher, ReachSettings

    if (args.tasks is None) == (args.q0 is None or args.target is None):
        raise InputError("--q0/--target/--tasks", None, "--q0 and --target, or --tasks FILE")
    asked = _asked_orientation(args)  # before any loading
    items = None if args.tasks is None else _reach_tasks(args.tasks, args.orientation_tolerance)
    if items is not None:
        _scene_defaults(items, args)
    primitives = load_primitives(args.primitives)
    arm = _primitives_arm(args, primitives)
    k = args.k if args.k is not None else min(20, primitives.k_max)
    settings = ReachSettings(
        k=k,
        objective=args.objective,
        exact_target=args.exact_target,
        prior=args.prior,
        solver=args.solver,
        start_offset=not args.no_start_offset,
        likeness=_recorded_human(primitives),
        balance_margin=args.balance_margin,
        **_reach_defaults(args, primitives),
    )
    reacher = Reacher(arm, primitives, settings)
    if args.rerun is not None:
        if not args.rerun.endswith(".rrd"):
            raise InputError("--rerun", args.rerun, "a file name ending in .rrd")
        check_output("--rerun", args.rerun)
        check_not_input("--rerun", args.rerun, args.primitives, args.tasks, args.model)
    if args.tasks is None:
        from primopt.reach.clearance import asked_clearance

        clear = asked_clearance(arm, args.obstacles, args.clearance, args.self_collision, args.srdf)
        # with an asked orientation, a pose the arm cannot take is refused first (pre-check);
        # with a clearance, a start or target nearer than it to an obstacle
        timing = duration_fields(reacher, args.q0, args.target, args.duration, _person(args, arm))
        result = reacher.solve(
            args.q0, args.target, orientation=asked, clearance=clear, duration=timing["duration_s"]
        )
        if result.status == "infeasible":
            # out of reach of the arm itself (not only of its primitives): a usage error
            check_reachable(arm, args.target, "--target")
        logged = [{**result.to_dict(), **timing, "model": arm.identity()}]
        if args.json:
            print_json(logged[0])
        else:
            angle = result.final_orientation_error_rad
            turned = "" if angle is None else f", orientation error {math.degrees(angle):.3g} deg"
            turned += clearance_words(result.clearance)
            print(
                f"{result.status}: K = {k}, final error {result.final_error_m * 1e3:.3f} mm"
                f"{turned}, max path error {result.max_path_error_m * 1e3:.2f} mm, "
                f"{result.solve_ms:.1f} ms, {result.iterations} iterations, "
                f"limit margin {result.joint_limit_margin_rad:.3f} rad{_balance_text(result)}"
            )
        worst = 0 if result.status == "ok" else 1
        _warn_limits(logged[0], "")
        worst = max(worst, _warn_unlike(logged[0], "", args.strict))
    else:
        worst, logged = _reach_batch(reacher, items, args)
    if args.rerun is not None and logged:
        _save_reach_rerun(logged, args.rerun, arm, _rerun_title(args, len(logged)))
    return worst


def _balance_text(result: object) -> str:
    """The balance of a reach answer for the text output ("" without one)."""
    if result.balance is None:
        return ""
    com, zmp = (result.balance.get(k, math.nan) * 1e3 for k in ("com_margin_m", "zmp_margin_m"))
    return f", CoM margin {com:.1f} mm, ZMP margin {zmp:.1f} mm"


def _asked_orientation(args: argparse.Namespace) -> object:
    """The single query's asked orientation (``--orientation`` or ``--approach``), or None.

    With ``--tasks`` they are per-task keys, refused here; ``--orientation-tolerance`` alone
    is refused too (it goes with an orientation).
    """
    given = [f for f in ("orientation", "approach") if getattr(args, f) is not None]
    if args.tasks is not None and given:
        raise InputError(f"--{given[0]}", getattr(args, given[0]), "a key of each task (--tasks)")
    return None if args.tasks is not None else asked_orientation_of(args)


def _scene_defaults(items: list[object], args: argparse.Namespace) -> None:
    """The scene options as the tasks' defaults: ``obstacles``, ``clearance``, ...

    A task's own keys win; a scene file named by a task is relative to the tasks file's
    folder, ``--obstacles`` and ``--srdf`` to the working directory.
    """
    folder = Path(args.tasks).parent
    given = {
        "obstacles": None if args.obstacles is None else str(Path(args.obstacles).absolute()),
        "clearance": args.clearance,
        "self_collision": args.self_collision,
        "srdf": None if args.srdf is None else str(Path(args.srdf).absolute()),
    }
    for item in items:
        if not isinstance(item, dict):
            continue
        for key in ("obstacles", "srdf"):
            if isinstance(item.get(key), str):
                item[key] = str(folder / item[key])
        for key, value in given.items():
            if value is not None:
                item.setdefault(key, value)


def _reach_defaults(args: argparse.Namespace, primitives: object) -> dict[str, object]:
    """Reference, prior weight and scales: the options', else the primitives' defaults.

    Primitives of recorded people (every source a recorded database) get the human-like
    choice of docs/reach.md when the prior is on: the prior movement's hand path, its bow
    matched to the recorded people's path ratio at the reach's distance
    (:class:`primopt.reach.bow.PathBow`; scaled by
    :data:`primopt.reach.defaults.HUMAN_REFERENCE_BOW` when their databases are not
    readable), w = 0.1 m (paper objective), :data:`primopt.reach.prior.RECORDED_SCALES`, the
    joint range the recorded people used (:class:`primopt.reach.joint_range.JointRange`) and,
    for that reference, their pace (:class:`primopt.reach.pace.Pace`) and the floor of the
    answer's path ratio at its distance, their 10 % trend (:mod:`primopt.reach.floor`; the
    fits, the range and the pace when their databases are readable); others the paper's line.
    """
    from primopt.reach.defaults import HUMAN_PRIOR_WEIGHT, HUMAN_REFERENCE_BOW
    from primopt.reach.prior import RECORDED_SCALES

    human = args.prior == "task" and _recorded_human(primitives)
    reference = args.reference or ("prior" if human else "min-jerk")
    weight = args.prior_weight
    if weight is None and human and reference == "prior" and args.objective == "paper":
        weight = HUMAN_PRIOR_WEIGHT
    scales = args.prior_scales or (RECORDED_SCALES if human else None)
    joint_range = timing = ratio = floor = None
    bow = 1.0
    if human:
        from primopt.reach.bow import PathBow
        from primopt.reach.joint_range import JointRange, source_databases
        from primopt.reach.likeness import PERCENTILES
        from primopt.reach.pace import Pace

        found = source_databases(primitives.sources)  # read once for the range, pace and bow
        recorded = JointRange.from_databases(found)
        joint_range = None if recorded is None else recorded.bounds
        if reference == "prior":
            pace, fit = Pace.from_databases(found), PathBow.from_databases(found)
            timing = None if pace is None else pace.profile
            ratio = None if fit is None else fit.parameters
            least = PathBow.from_databases(found, quantile=PERCENTILES[0])
            floor = None if least is None else least.parameters
            bow = HUMAN_REFERENCE_BOW if fit is None else 1.0
    return {
        "reference": reference,
        "reference_bow": bow,
        "reference_ratio": ratio,
        "reference_timing": timing,
        "path_ratio_floor": floor,
        "prior_weight": weight,
        "prior_scales": scales,
        "joint_range": joint_range,
    }


def _recorded_human(primitives: object) -> bool:
    """Whether every source of the primitives is a recorded human database."""
    from primopt.recorded import RECORDED_HUMAN_MODEL

    return bool(primitives.sources) and all(
        s.get("model_name") == RECORDED_HUMAN_MODEL for s in primitives.sources
    )


def _person(args: argparse.Namespace, arm: object) -> str | None:
    """The recorded person whose arm answers, for the duration model (or None).

    ``--subject``, else the participant of a human model's name (``human_<CODE>_<side>``, a
    ``--model`` of the importer's models folder); the duration model ignores unknown people.
    """
    if args.subject is not None:
        return args.subject
    name = str(getattr(arm, "name", ""))
    for side in ("right", "left"):
        if name.startswith("human_") and name.endswith(f"_{side}"):
            return name[len("human_") : -len(side) - 1] or None
    return None


def _warn_unlike(answer: dict[str, object], where: str, strict: bool) -> int:
    """Warn (one line on stderr) when an answer's likeness report is outside its ranges.

    Returns the exit code it calls for: 1 with ``strict`` when outside, else 0.
    """
    from primopt.reach.likeness import warning_line

    likeness = answer.get("likeness")
    line = warning_line(likeness) if isinstance(likeness, dict) else None
    if line is None:
        return 0
    print(f"primopt: warning: {where}{line}", file=sys.stderr)
    return 1 if strict else 0


def _warn_limits(answer: dict[str, object], where: str) -> None:
    """One line on stderr for an answer not ``ok`` because of a joint limit on its path.

    Its ``limits_failure`` (the joint, its speed and limit, the shortest duration that keeps
    them: :mod:`primopt.reach.path_limits`), whatever ``--quiet`` or ``--json`` say.
    """
    failure = answer.get("limits_failure")
    if answer.get("status") != "ok" and failure:
        print(f"primopt: error: {where}{failure}", file=sys.stderr)


def _reach_batch(
    reacher: object, items: list[object], args: argparse.Namespace
) -> tuple[int, list[dict[str, object]]]:
    """Answer each task of a tasks file on its own, one JSON line each, in file order.

    A bad task is one line ``{"index", "status": "error", "error"}`` and the batch goes on.
    With ``--workers`` > 1 or ``--scheduler`` the tasks are answered on Dask workers, which
    write the lines; this process passes them on. Returns the exit code (0 all ok, 1 any task
    not ok or in error) and, with ``--rerun``, the good results (read back from their lines).
    """
    from primopt.reach.queries import answer_lines

    worst, logged, counts = 0, [], Counter()
    person = _person(args, reacher.arm)
    with contextlib.ExitStack() as stack:
        if args.workers > 1 or args.scheduler is not None:
            from primopt.synthesis.build import SchedulerTls, dask_client

            tls = SchedulerTls(args.tls_ca, args.tls_cert, args.tls_key)
            client = stack.enter_context(
                dask_client(args.workers, args.scheduler, tls=tls, stall_s=args.scheduler_timeout)
            )
            lines = answer_lines(
                reacher, items, client=client, primitives=args.primitives, person=person
            )
        else:
            lines = answer_lines(reacher, items, person=person)
        for status, line in lines:  # printed as they come: the workers solve the next chunks
            counts[status] += 1
            worst = max(worst, 0 if status == "ok" else 1)
            answer = json.loads(line) if status != "error" else {}
            if status != "error" and args.rerun is not None:
                logged.append(answer)
            sys.stdout.write(line + "\n")
            where = f"{args.tasks}[{answer.get('index')}]: "
            _warn_limits(answer, where)
            worst = max(worst, _warn_unlike(answer, where, args.strict))
    bad = {status: n for status, n in sorted(counts.items()) if status != "ok"}
    if bad:  # one line whatever the output: a batch's failures are never quiet
        shown = ", ".join(f"status {status}: {n}" for status, n in bad.items())
        print(
            f"primopt: error: {args.tasks}: {sum(bad.values())} of {len(items)} tasks failed "
            f"({shown})",
            file=sys.stderr,
        )
    return worst, logged


def _primitives_arm(args: argparse.Namespace, primitives: object) -> object:
    """The arm of a reach: ``--subject``'s model, ``--model``, or the primitives file's own.

    The Reacher then checks that its joint layout is the primitives' (not its URDF hash), so
    one person's or several people's primitives drive another person's arm model.
    """
    from primopt.files import primitives_arm

    where = args.primitives
    given = [f"--{o.replace('_', '-')}" for o in ARM_OPTIONS if getattr(args, o, None) is not None]
    if args.model is None and args.subject is None and given:
        raise InputError(given[0], getattr(args, given[0][2:].replace("-", "_")), "--model too")
    if args.subject is not None:
        if args.model is not None:
            raise InputError("--subject", args.subject, "either --subject or --model, not both")
        return _subject_arm(args, primitives)
    if args.model is not None:
        from primopt.human.model import human_arm, is_human_urdf

        if args.model.endswith(".urdf") and is_human_urdf(Path(args.model)):
            if args.tip_frame is None and args.base_frame is None and args.joints is None:
                return human_arm(args.model)  # a participant's model: fingertip in arm_frame
        return arm_spec(args).load()
    return primitives_arm(primitives, where)


def _subject_arm(args: argparse.Namespace, primitives: object) -> object:
    """The arm model of ``--subject`` and ``--arm`` from the models folder of a human database.

    The folder is ``--models`` if given, else ``<database stem>_models`` beside each source
    database of the primitives (where ``primopt import-mocap`` writes it).
    """
    from primopt.human.model import human_arm, model_name

    name = model_name(args.subject, args.arm)
    if args.models is not None:
        folders = [Path(args.models)]
    else:
        folders = []
        for source in primitives.sources:
            path = Path(str(source.get("path", "")))
            folders.append(path.with_name(f"{path.stem}_models"))
    for folder in folders:
        urdf = folder / f"{name}.urdf"
        if urdf.is_file():
            _check_subject_model(primitives, folder)
            return human_arm(urdf, name)
    known = sorted({u.stem for f in folders if f.is_dir() for u in f.glob("*.urdf")})
    raise InputError(
        "--subject/--arm",
        f"{args.subject} {args.arm}",
        f"a model in {', '.join(map(str, folders)) or 'a models folder (--models)'}"
        + (f": one of {', '.join(known)}" if known else " (none found)"),
    )


def _check_subject_model(primitives: object, folder: Path) -> None:
    """Refuse a tampered models folder of the primitives' sources.

    Its URDFs must have the hashes a source database of the primitives records, when that
    database is at hand beside it (else a warning says they are not checked).
    """
    import warnings

    from primopt.database import read_database
    from primopt.files import check_models_folder, models_folder

    for source in primitives.sources:
        path = Path(str(source.get("path", "")))
        if not path.is_file():
            continue
        db = read_database(path, allow_partial=True)
        if models_folder(db, path).resolve() == folder.resolve():
            check_models_folder(db, path)
            return
    warnings.warn(
        f"{folder}: no source database of the primitives beside it; its models' hashes are "
        "not checked",
        stacklevel=2,
    )


def _save_reach_rerun(results: list[dict[str, object]], out: str, arm: object, title: str) -> None:
    """Log reach results (with their reference paths) into the Rerun file ``out``.

    The results go to the viewer in memory; the recording is named ``title``.
    """
    from primopt.viz import view

    view(finite(results), save=out, model=arm, title=title)


def _rerun_title(args: argparse.Namespace, count: int) -> str:
    """The user's names for a ``reach --rerun`` recording: the output and the query.

    ``near.rrd: reach to 0.300, -0.100, -0.200 m`` (one query, its ``--target``), or
    ``out.rrd: tasks.json, 12 results`` (a ``--tasks`` file).
    """
    name = Path(args.rerun).name
    if args.tasks is None:
        return f"{name}: reach to {', '.join(f'{v:.3f}' for v in args.target)} m"
    return f"{name}: {Path(args.tasks).name}, {count} result{'s' if count != 1 else ''}"


def _reach_tasks(path: str, tolerance_deg: float | None = None) -> list[object]:
    """The items of a tasks file: a JSON list of ``{q0, target, duration}`` (unchecked).

    ``tolerance_deg`` (``--orientation-tolerance``) becomes the ``orientation_tolerance_deg``
    of the tasks that ask for an orientation or an approach without their own.
    """
    try:
        items = loads(read_bounded(path, MAX_TASKS_BYTES))  # a device or a pipe too
    except BoundError as error:
        bound = f"a file of at most {MAX_TASKS_BYTES} bytes, {MAX_DEPTH} levels deep"
        raise InputError("--tasks", path, f"{bound} ({error})") from error
    except (OSError, ValueError) as error:
        raise InputError("--tasks", path, f"a readable JSON file ({error})") from error
    if not isinstance(items, list) or not items:
        raise InputError("--tasks", path, "a non-empty JSON list of {q0, target, duration}")
    if len(items) > MAX_TASKS:
        raise InputError("--tasks", f"{path} ({len(items)} tasks)", f"at most {MAX_TASKS} tasks")
    if tolerance_deg is not None:
        for item in items:
            if isinstance(item, dict) and {"orientation", "approach"} & set(item):
                item.setdefault("orientation_tolerance_deg", tolerance_deg)
    return items


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that answer reach queries (reach)."""
    p = sub.add_parser("reach", help="new movements from primitives (reach queries)")
    p.add_argument("--primitives", required=True, metavar="P.h5", help="primitives file")
    p.add_argument("--q0", type=number_list, help="start posture Q1,...,Qn (rad)")
    p.add_argument("--target", type=number_list, help="hand target X,Y,Z (m)")
    p.add_argument(
        "--tasks",
        metavar="TASKS.json",
        help="JSON list of {q0, target, duration} (each may ask for orientation [w,x,y,z] or "
        "approach [x,y,z], and orientation_tolerance_deg; obstacles (a scene file or its "
        "object), clearance, self_collision, srdf)",
    )
    add_scene_options(p)
    add_orientation_options(p, "the pre-check")
    p.add_argument("--k", type=positive_int, help="number of primitives [min(20, k_max)]")
    p.add_argument(
        "--duration",
        type=duration_s,
        help="movement duration (s) [primitives of recorded people: their duration model at "
        "the reach's distance (--subject's own fit); else 1]",
    )
    p.add_argument("--objective", choices=("paper", "squared"), default="paper")
    p.add_argument(
        "--prior",
        choices=("task", "none"),
        default="task",
        help="weight prior learned from the source movements, or none (the paper's) [task]",
    )
    p.add_argument(
        "--reference",
        choices=("min-jerk", "prior"),
        default=None,
        help="hand path of the objective: the minimum-jerk line (the paper's) or the prior "
        "movement's [min-jerk; prior for primitives of recorded people]",
    )
    p.add_argument(
        "--prior-scales",
        type=number_list,
        metavar="LQ,LX,S",
        help="prior kernel scales l_q (rad), l_x (m) and noise ratio [0.8,0.2,0.01; "
        "1.6,0.8,0.1 for primitives of recorded people]",
    )
    p.add_argument(
        "--prior-weight",
        type=positive_float,
        metavar="W",
        help="prior weight (m for paper, m^2 for squared) [1e-2 paper, 1e-4 squared; 0.1 "
        "for primitives of recorded people with the prior reference]",
    )
    p.add_argument(
        "--no-start-offset",
        action="store_true",
        help="the prior without the start-posture offset of primitives that record their "
        "people (recorded human sources) [with it]",
    )
    p.add_argument(
        "--exact-target",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="hard terminal constraint f(q_J) = target [on]",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 when an answer's likeness report (primitives of recorded people) is "
        "outside the recorded people's range (a warning line on stderr either way)",
    )
    p.add_argument("--rerun", metavar="OUT.rrd", help="also log the result(s) to a Rerun file")
    p.add_argument(
        "--solver",
        choices=("gn", "ipopt"),
        default="gn",
        help="Gauss-Newton (fast) or Ipopt with the exact Hessian (the reference) [gn]",
    )
    p.add_argument(
        "--workers", type=positive_int, default=1, help="Dask workers for --tasks [1: here]"
    )
    p.add_argument("--scheduler", help="answer --tasks on a running Dask scheduler")
    add_scheduler_tls(p)
    add_model_options(p, override=True)
    add_balance_option(p, synthesis=False)
    p.add_argument(
        "--subject",
        metavar="CODE",
        help="arm model of this participant (e.g. ADL005), from the models folder of a human "
        "database",
    )
    p.add_argument("--arm", choices=("right", "left"), default="right", help="with --subject")
    p.add_argument(
        "--models",
        metavar="DIR",
        help="with --subject: models folder [<db stem>_models beside the primitives' sources]",
    )
    p.set_defaults(func=cmd_reach)
