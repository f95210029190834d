"""The ``primopt`` command line: synthesize movements, build and inspect databases.

Exit codes: 0 success, 1 runtime failure (a solve that did not converge, a build with
failures), 2 usage errors (bad values, bad files). User errors print one line, no traceback.
May use: every primopt module (imported inside the commands, so that ``primopt --help`` stays
fast), numpy, scipy (a check of the robot extra).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from primopt import __version__
from primopt.errors import DatabaseError, InputError, PrimoptError
from primopt.jsonsafe import finite
from primopt.store import check_output, one_writer


def _floats(text: str) -> list[float]:
    """Parse ``'a,b,c'`` into finite floats (argparse type)."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers"
        ) from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} has a non-finite number")
    return values


def _parse(text: str, convert: type, what: str) -> int | float:
    """``convert(text)``, or the argparse error that ``text`` is not ``what``."""
    try:
        return convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None


def _positive_int(text: str) -> int:
    value = _parse(text, int, "an integer")
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not a positive integer")
    return value


def _count(high: int, low: int = 1) -> object:
    """Argparse type: an integer in [low, high] (a bound on memory, checked before any work)."""

    def parse(text: str) -> int:
        value = _parse(text, int, "an integer")
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} is outside [{low}, {high}]")
        return value

    parse.__name__ = f"count in [{low}, {high}]"
    return parse


#: Largest sample count J of a synthesized movement (``--samples``).
MAX_SAMPLES = 10_000
#: Most queries per setting of Table I (``bench table1 --tasks``, ``report --table1-tasks``).
MAX_QUERIES = 100_000


def _positive_float(text: str) -> float:
    value = _parse(text, float, "a number")
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is not a positive finite number")
    return value


def _weight(text: str) -> float:
    value = _parse(text, float, "a number")
    if not (math.isfinite(value) and 0 <= value <= 1e6):
        raise argparse.ArgumentTypeError(f"{text} is outside [0, 1e6]")
    return value


def _duration(text: str) -> float:
    from primopt.movement import DURATION_RANGE_S

    value = _parse(text, float, "a number of seconds")
    lo, hi = DURATION_RANGE_S
    if not (math.isfinite(value) and lo <= value <= hi):
        raise argparse.ArgumentTypeError(f"{text} s is outside [{lo:g}, {hi:g}] s")
    return value


def _print_json(obj: object) -> None:
    json.dump(finite(obj), sys.stdout, separators=(",", ":"), allow_nan=False)
    sys.stdout.write("\n")


def _locked(text: str) -> list[tuple[str, float]]:
    """Parse ``'NAME=VALUE,...'`` into (name, value) pairs (argparse type)."""
    out = []
    for item in (x.strip() for x in text.split(",") if x.strip()):
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name or not math.isfinite(number):
            raise argparse.ArgumentTypeError(f"{item!r} is not NAME=VALUE (a finite number)")
        out.append((name, number))
    if not out:
        raise argparse.ArgumentTypeError(f"{text!r} locks nothing")
    return out


#: The arm options besides ``--model`` (they select inside the URDF ``--model`` names).
ARM_OPTIONS = ("tip_frame", "joints", "base_frame", "locked", "damping")


def _add_model_options(p: argparse.ArgumentParser, *, override: bool = False) -> None:
    """The arm selection options; ``override``: the file's own arm unless given."""
    default = "the file's" if override else "hrp2"
    p.add_argument("--model", help=f"bundled model name or URDF path [{default}]")
    p.add_argument("--tip-frame", help="hand frame of a URDF model")
    p.add_argument(
        "--joints", type=_names, help="actuated joints J1,...,Jn [the chain base -> tip]"
    )
    p.add_argument(
        "--base-frame", help="frame of targets and hand positions [parent link of the chain]"
    )
    p.add_argument(
        "--locked", type=_locked, help="values of locked joints NAME=VALUE,... [0, in limits]"
    )
    p.add_argument(
        "--damping", type=_floats, help="joint damping D1,...,Dn (N*m*s/rad) [the URDF's]"
    )
    if not override:
        p.add_argument(
            "--rest-posture", type=_floats, help="rest posture Q1,...,Qn (rad) [the model's]"
        )
        p.add_argument("--gravity", action="store_true", help="include gravity in the dynamics")
        p.add_argument(
            "--soft-limits",
            type=_weight,
            default=0.0,
            metavar="W",
            help="weight of the soft joint limits that keep movements off them [0: off]",
        )


def _arm_spec(args: argparse.Namespace) -> object:
    """The :class:`~primopt.arm.ArmSpec` of the model options."""
    from primopt.arm import ArmSpec

    rest = getattr(args, "rest_posture", None)
    return ArmSpec.resolve(
        args.model or "hrp2",
        tip_frame=args.tip_frame,
        joints=None if args.joints is None else tuple(args.joints),
        base_frame=args.base_frame,
        locked=tuple(args.locked or ()),
        damping=None if args.damping is None else tuple(args.damping),
        rest_posture=None if rest is None else tuple(rest),
        gravity=bool(getattr(args, "gravity", False)),
    )


def _override_arm(args: argparse.Namespace) -> object | None:
    """The arm of the model options when ``--model`` is given (files are checked against it)."""
    return None if args.model is None else _arm_spec(args).load()


def _config(args: argparse.Namespace, samples: int = 100, compile: bool = False) -> object:
    """The synthesis configuration of the model options; ``compile`` for batch builds."""
    from primopt.synthesis import OCPSettings, SynthesisConfig

    settings = OCPSettings(samples=samples, compile=compile, soft_limits=args.soft_limits)
    return SynthesisConfig(model=_arm_spec(args), settings=settings)


def _check_reachable(arm: object, points: object, what: str) -> None:
    """Refuse targets that no posture inside the joint limits reaches (IK, < 1 s)."""
    from primopt.geometry import require_reachable

    require_reachable(arm, points, what)


# ------------------------------------------------------------------------------- commands
def cmd_synthesize(args: argparse.Namespace) -> int:
    """Solve one energy-optimal movement."""
    from primopt.movement import Task, as_vector
    from primopt.synthesis import synthesizer

    config = _config(args, args.samples)
    arm = config.arm()
    q0 = arm.check_posture("--q0", args.q0)
    _check_reachable(arm, as_vector("--target", args.target, 3), "--target")
    movement, _ = synthesizer(config).solve(Task(q0, args.target, args.duration))
    result = {
        "status": movement.status,
        "converged": movement.converged,
        "cost": movement.cost,
        "iterations": movement.iterations,
        "solve_s": movement.solve_s,
        "final_error_m": movement.final_error_m,
        "t": movement.t.tolist(),
        "q": movement.q.tolist(),
        "hand": movement.hand.tolist(),
        "u": movement.u.tolist(),
    }
    if args.json:
        _print_json(result)
    else:
        print(
            f"{movement.status}: cost {movement.cost:.4g}, {movement.iterations} iterations, "
            f"{movement.solve_s:.2f} s, final hand error {movement.final_error_m * 1e3:.4f} mm"
        )
    return 0 if movement.converged else 1


def cmd_build_db(args: argparse.Namespace) -> int:
    """Build a database of optimal movements on Dask."""
    from primopt.batch import build_database, dashboard_address, dask_client
    from primopt.geometry import task_grid
    from primopt.tasks import make_plan, read_targets

    dashboard_address(args.dashboard)  # a bad address fails before any work
    out = Path(args.out)
    if out.exists() and not args.resume:
        raise InputError("OUT", str(out), "a new file name (or --resume to continue this one)")
    resume = args.resume
    # a batch amortises the one-off ~8 s compile of the NLP functions (cached on disk)
    config = _config(args, args.samples, compile=args.compile)
    arm = config.arm()  # a bad model fails here, before a cluster is started
    if args.targets is not None:
        targets = read_targets(args.targets)
        _check_reachable(arm, targets.points, "--targets")
    else:
        targets = task_grid(arm, args.grid, forward=args.forward, up=args.up)
    plan = make_plan(targets, args.sequence, arm.rest_posture, duration=args.duration)
    out.parent.mkdir(parents=True, exist_ok=True)
    with dask_client(args.workers, args.scheduler, args.dashboard) as client:
        report = build_database(
            out, plan, config, client=client, resume=resume, progress=not args.quiet
        )
    summary = {
        "path": str(report.path),
        "planned": report.planned,
        "already_done": report.already_done,
        "solved": report.solved,
        "failed": report.failed,
        "errors": report.errors,
        "complete": report.complete,
        "wall_s": report.wall_s,
    }
    if args.json:
        _print_json(summary)
    elif not args.quiet:
        print(
            f"{out}: {report.already_done + report.solved}/{report.planned} movements "
            f"({report.failed} failed, {len(report.errors)} errors) in {report.wall_s:.1f} s"
        )
    for error in report.errors:
        print(f"primopt: {error}", file=sys.stderr)
    return 0 if report.complete and report.failed == 0 else 1


def cmd_db_info(args: argparse.Namespace) -> int:
    """Summarize a database."""
    from primopt.database import read_database
    from primopt.summary import summarize

    info = summarize(read_database(args.file))
    if args.json:
        _print_json(info)
    else:
        width = max(len(k) for k in info)
        for key, value in info.items():
            shown = f"{value:.6g}" if isinstance(value, float) else value
            print(f"{key:<{width}}  {shown}")
    return 0


def cmd_db_tasks(args: argparse.Namespace) -> int:
    """List the tasks of a database."""
    from primopt.database import read_database

    db = read_database(args.file)
    rows = [
        {
            "index": int(db.index[k]),
            "q0": db.q0[k].tolist(),
            "target": db.target[k].tolist(),
            "duration": float(db.duration[k]),
            "start_index": int(db.start_index[k]),
            "target_index": int(db.target_index[k]),
            "status": str(db.status[k]),
        }
        for k in range(db.movements)
    ]
    if args.json:
        _print_json(rows)
    else:
        for r in rows:
            q0 = " ".join(f"{v:+.3f}" for v in r["q0"])
            target = " ".join(f"{v:+.3f}" for v in r["target"])
            print(f"{r['index']:5d}  q0 [{q0}]  target [{target}]  {r['status']}")
    return 0


def _names(text: str) -> list[str]:
    """Parse ``'a,b'`` into names (argparse type)."""
    names = [x.strip() for x in text.split(",") if x.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r} names nothing")
    return names


def cmd_import_mocap(args: argparse.Namespace) -> int:
    """Import the recorded human reaching trials."""
    from primopt.human.importer import import_mocap

    check_output("OUT.h5", args.out)
    if Path(args.out).exists():
        raise InputError("OUT.h5", args.out, "a new file name (databases are not overwritten)")
    if args.markers is not None:
        from primopt.human.importer import import_c3d

        if args.calibration == "full":
            raise InputError("--calibration", "full", "rigid with --markers (no static trial)")
        report = import_c3d(
            args.dir,
            args.out,
            args.markers,
            subjects_csv=args.subjects_csv,
            subjects=args.subjects,
            progress=not args.quiet,
        )
    elif args.subjects_csv is not None:
        raise InputError("--subjects-csv", args.subjects_csv, "used with --markers (C3D folders)")
    else:
        report = import_mocap(
            args.dir,
            args.out,
            subjects=args.subjects,
            tasks=args.tasks,
            arm=args.arm,
            calibration=args.calibration or "full",
            progress=not args.quiet,
        )
    summary = {
        "path": str(report.out_path),
        "models_dir": str(report.models_dir),
        "imported": len(report.imported),
        "rejected": len(report.rejected),
        "rejected_trials": report.rejected,
        "fk_error_cm": report.fk_error_cm,
        "calibration": report.calibration,
    }
    if args.json:
        _print_json(summary)
    else:
        print(
            f"{report.out_path}: {len(report.imported)} trials imported, "
            f"{len(report.rejected)} rejected"
        )
        for trial, reason in report.rejected.items():
            print(f"  rejected {trial}: {reason}")
        for model, cm in report.fk_error_cm.items():
            print(f"  model {model}: FK error {cm:.1f} cm RMS")
    return 0


def cmd_extract(args: argparse.Namespace) -> int:
    """Extract primitives from databases."""
    from primopt.primitives import extract, save_primitives

    *sources, out = args.files
    if not sources:
        raise InputError("DB.h5", args.files, "at least one database, then OUT.h5")
    check_output("OUT.h5", out)
    with one_writer(out):
        if Path(out).exists():
            raise InputError(
                "OUT.h5", out, "a new file name (primitives files are not overwritten)"
            )
        p = extract(
            sources,
            k_max=args.k_max,
            centered=args.centered,
            per_joint=args.per_joint,
            allow_partial=args.allow_partial,
        )
        save_primitives(p, out)
    info = _primitives_info(p)
    if args.json:
        _print_json({"path": out, **info})
    else:
        used = sum(int(s["movements"]) for s in p.sources)
        excluded = sum(int(s["excluded"]) for s in p.sources)
        print(f"{out}: {p.k_max} primitives from {used} movements ({excluded} failed excluded)")
        _print_vaf_table(info)
    return 0


def _primitives_info(p: object) -> dict[str, object]:
    return {
        "k_max": p.k_max,
        "samples": p.samples,
        "duration_s": p.duration_s,
        "centered": p.centered,
        "per_joint": p.per_joint,
        "model_sha256": p.model_sha256,
        "vaf": {str(k + 1): float(v) for k, v in enumerate(p.vaf)},
        "rmse_rad": {str(k + 1): float(v) for k, v in enumerate(p.rmse_rad)},
        "sources": p.sources,
    }


def _print_vaf_table(info: dict[str, object]) -> None:
    print(f"{'K':>3} {'VAF %':>9} {'RMSE rad':>9}")
    for k, vaf in info["vaf"].items():
        print(f"{k:>3} {100 * vaf:9.4f} {info['rmse_rad'][k]:9.5f}")


def cmd_primitives_info(args: argparse.Namespace) -> int:
    """Describe a primitives file."""
    from primopt.primitives import load_primitives

    info = _primitives_info(load_primitives(args.file))
    if args.json:
        _print_json(info)
    else:
        for key in ("k_max", "samples", "duration_s", "centered", "per_joint", "model_sha256"):
            print(f"{key:<13} {info[key]}")
        for source in info["sources"]:
            print(f"source        {source['path']} ({source['movements']} movements)")
        _print_vaf_table(info)
    return 0


def cmd_primitives_eval(args: argparse.Namespace) -> int:
    """Reconstruction RMSE of another database on a primitives file."""
    from primopt.database import read_database
    from primopt.primitives import displacements, load_primitives

    p = load_primitives(args.primitives)
    d = displacements(read_database(args.database, allow_partial=args.allow_partial))
    if len(d) == 0:
        raise InputError("DB.h5", args.database, "a database with converged movements")
    ks = args.k or list(range(1, p.k_max + 1))
    result = {"movements": int(len(d)), "rmse_rad": {str(k): p.rmse(d, k) for k in ks}}
    if args.json:
        _print_json(result)
    else:
        print(f"{result['movements']} movements")
        for k, value in result["rmse_rad"].items():
            print(f"K = {k:>3}  RMSE {value:.5f} rad")
    return 0


def cmd_reach(args: argparse.Namespace) -> int:
    """Reach queries from primitives."""
    from primopt.primitives import load_primitives
    from primopt.reach import Reacher, ReachSettings

    if (args.tasks is None) == (args.q0 is None or args.target is None):
        raise InputError("--q0/--target/--tasks", None, "--q0 and --target, or --tasks FILE")
    items = None if args.tasks is None else _reach_tasks(args.tasks)  # before any loading
    primitives = load_primitives(args.primitives)
    arm = _primitives_arm(args, primitives)
    k = args.k if args.k is not None else min(20, primitives.k_max)
    settings = ReachSettings(
        k=k,
        objective=args.objective,
        exact_target=args.exact_target,
        prior=args.prior,
        solver=args.solver,
        **_reach_defaults(args, primitives),
    )
    reacher = Reacher(arm, primitives, settings)
    if args.rerun is not None:
        if not args.rerun.endswith(".rrd"):
            raise InputError("--rerun", args.rerun, "a file name ending in .rrd")
        check_output("--rerun", args.rerun)
    if args.tasks is None:
        result = reacher.solve(args.q0, args.target)
        if result.status == "infeasible":
            # out of reach of the arm itself (not only of its primitives): a usage error
            _check_reachable(arm, args.target, "--target")
        logged = [{**result.to_dict(), "duration": args.duration, "model": arm.identity()}]
        if args.json:
            _print_json(logged[0])
        else:
            print(
                f"{result.status}: K = {k}, final error {result.final_error_m * 1e3:.3f} mm, "
                f"max path error {result.max_path_error_m * 1e3:.2f} mm, "
                f"{result.solve_ms:.1f} ms, {result.iterations} iterations, "
                f"limit margin {result.joint_limit_margin_rad:.3f} rad"
            )
        worst = 0 if result.status == "ok" else 1
    else:
        worst, logged = _reach_batch(reacher, items, args)
    if args.rerun is not None and logged:
        _save_reach_rerun(logged, args.rerun, arm)
    return worst


def _reach_defaults(args: argparse.Namespace, primitives: object) -> dict[str, object]:
    """Reference, prior weight and scales: the options', else the primitives' defaults.

    Primitives of recorded people (every source a recorded database) get the human-like
    choice of docs/reach.md when the prior is on: the prior movement's hand path, w = 0.1 m
    (paper objective) and :data:`primopt.prior.RECORDED_SCALES`; others the paper's line.
    """
    from primopt.human.bench import HUMAN_PRIOR_WEIGHT
    from primopt.primitives import RECORDED_HUMAN_MODEL
    from primopt.prior import RECORDED_SCALES

    human = (
        args.prior == "task"
        and bool(primitives.sources)
        and all(s.get("model_name") == RECORDED_HUMAN_MODEL for s in primitives.sources)
    )
    reference = args.reference or ("prior" if human else "min-jerk")
    weight = args.prior_weight
    if weight is None and human and reference == "prior" and args.objective == "paper":
        weight = HUMAN_PRIOR_WEIGHT
    scales = args.prior_scales or (RECORDED_SCALES if human else None)
    return {"reference": reference, "prior_weight": weight, "prior_scales": scales}


def _reach_batch(
    reacher: object, items: list[object], args: argparse.Namespace
) -> tuple[int, list[dict[str, object]]]:
    """Answer each task of a tasks file on its own, one JSON line each, in file order.

    A bad task is one line ``{"index", "status": "error", "error"}`` and the batch goes on.
    With ``--workers`` > 1 or ``--scheduler`` the tasks are answered on Dask workers.
    Returns the exit code (0 all ok, 1 any task not ok or in error) and the good results.
    """
    from primopt.queries import answer_all

    worst, logged, errors = 0, [], 0
    if args.workers > 1 or args.scheduler is not None:
        from primopt.batch import dask_client

        with dask_client(args.workers, args.scheduler) as client:
            lines = list(answer_all(reacher, items, client=client, primitives=args.primitives))
    else:
        lines = answer_all(reacher, items)
    for line in lines:
        if line["status"] == "error":
            errors += 1
            worst = 1
        else:
            worst = max(worst, 0 if line["status"] == "ok" else 1)
            logged.append(line)
        _print_json(line)
    if errors:
        print(
            f"primopt: error: {args.tasks}: {errors} of {len(items)} tasks failed (status error)",
            file=sys.stderr,
        )
    return worst, logged


def _primitives_arm(args: argparse.Namespace, primitives: object) -> object:
    """The arm of a reach: ``--subject``'s model, ``--model``, or the primitives file's own.

    The Reacher then checks that its joint layout is the primitives' (not its URDF hash), so
    one person's or several people's primitives drive another person's arm model.
    """
    from primopt.arm import BUNDLED, ArmModel, arm_from_params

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
        return _arm_spec(args).load()
    if primitives.arm is not None:
        return arm_from_params({"arm": primitives.arm}, where)
    names = {str(s.get("model_name")) for s in primitives.sources}
    if len(names) == 1 and (name := names.pop()) in BUNDLED:
        return ArmModel.bundled(name)  # files from before the arm travelled with the data
    raise InputError(
        "--model", None, f"the arm of {where} (the file records none): --model or --subject"
    )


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
            return human_arm(urdf, name)
    known = sorted({u.stem for f in folders if f.is_dir() for u in f.glob("*.urdf")})
    raise InputError(
        "--subject/--arm",
        f"{args.subject} {args.arm}",
        f"a model in {', '.join(map(str, folders)) or 'a models folder (--models)'}"
        + (f": one of {', '.join(known)}" if known else " (none found)"),
    )


def _save_reach_rerun(results: list[dict[str, object]], out: str, arm: object) -> None:
    """Log reach results (with their reference paths) into the Rerun file ``out``."""
    import tempfile

    from primopt.viz import view

    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "reach.json"
        source.write_text(json.dumps(finite(results)))
        view(source, save=out, model=arm)


def cmd_view(args: argparse.Namespace) -> int:
    """Log a database, primitives file or reach result to Rerun."""
    from primopt.viz import view

    if args.save is None and not args.spawn:
        raise InputError("--save/--spawn", None, "one of --save OUT.rrd or --spawn")
    saved = view(
        args.file,
        movements=args.movements,
        save=args.save,
        spawn=args.spawn,
        model=args.model,
        tip_frame=args.tip_frame,
        layout=args.layout,
        against=args.against,
        axes=args.axes,
    )
    if saved is not None and not args.quiet:
        print(f"wrote {saved}")
    return 0


#: Most tasks in one ``reach --tasks`` file, and the largest such file (bytes).
MAX_TASKS = 100_000
MAX_TASKS_BYTES = 64 * 2**20


def _reach_tasks(path: str) -> list[object]:
    """The items of a tasks file: a JSON list of ``{q0, target, duration}`` (unchecked)."""
    try:
        size = Path(path).stat().st_size
        if size > MAX_TASKS_BYTES:
            raise InputError("--tasks", path, f"a file of at most {MAX_TASKS_BYTES} bytes")
        items = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        if isinstance(error, InputError):
            raise
        raise InputError("--tasks", path, f"a readable JSON file ({error})") from None
    if not isinstance(items, list) or not items:
        raise InputError("--tasks", path, "a non-empty JSON list of {q0, target, duration}")
    if len(items) > MAX_TASKS:
        raise InputError("--tasks", f"{path} ({len(items)} tasks)", f"at most {MAX_TASKS} tasks")
    return items


def cmd_bench_table1(args: argparse.Namespace) -> int:
    """The paper's Table I on our primitives."""
    from dataclasses import asdict

    import numpy as np

    from primopt.table1 import markdown, table1

    if not Path(args.database).exists():
        raise InputError(
            "--database",
            args.database,
            "an existing database (build it: python scripts/build_paper_db.py out/paper.h5)",
        )
    rows = table1(
        args.database,
        primitives=args.primitives,
        ks=tuple(args.k),
        tasks=args.tasks,
        rng=np.random.default_rng(args.seed),
        priors=tuple(args.prior),
        allow_partial=args.allow_partial,
        arm=_override_arm(args),
    )
    if args.json:
        for row in rows:
            _print_json(asdict(row))
    else:
        print(markdown(rows), end="")
    return 0


def cmd_bench_human(args: argparse.Namespace) -> int:
    """Leave-one-participant-out reaches on a recorded database."""
    from primopt.human.bench import markdown, run

    if not Path(args.database).exists():
        raise InputError("DB.h5", args.database, "an existing recorded database")
    for k in args.k:
        bench = run(
            args.database,
            k=k,
            methods=tuple(args.methods),
            participants=args.participants,
            models_dir=args.models,
            centered=args.centered,
            prior_weight=args.prior_weight,
            progress=not args.quiet and not args.json,
        )
        line = {"k": k, "summary": bench.summary(), "scales": bench.scales}
        if not args.json:
            print(f"K = {k}, leave-one-participant-out over {args.database}")
            print(markdown(bench), end="")
        _print_json(line)
    return 0


def cmd_human_model(args: argparse.Namespace) -> int:
    """A 6-joint arm URDF for a person who was not recorded (de Leva's segments)."""
    from primopt.human.model import BasePlacement, arm_segments, human_arm, human_urdf, new_person

    if not args.out.endswith(".urdf"):
        raise InputError("OUT.urdf", args.out, "a file name ending in .urdf")
    check_output("OUT.urdf", args.out)
    if Path(args.out).exists():
        raise InputError("OUT.urdf", args.out, "a new file (it exists; choose another name)")
    if not (10.0 < args.mass < 300.0):
        raise InputError("--mass", args.mass, "a body mass in (10, 300) kg")
    lengths = {}
    for name in ("upper_arm", "forearm"):
        value = getattr(args, name)
        if value is not None and not (100.0 < value < 600.0):
            raise InputError(f"--{name.replace('_', '-')}", value, "a length in (100, 600) mm")
        lengths[f"{name}_m"] = None if value is None else value / 1000.0
    person = new_person(args.height, args.mass, args.sex, code=args.name, **lengths)
    text = human_urdf(person, args.arm, BasePlacement.identity())
    with open(args.out, "x", encoding="utf-8") as f:
        f.write(text)
    arm = human_arm(args.out)
    upper, fore, hand = arm_segments(person, args.arm)
    info = {
        "out": args.out,
        "name": arm.name,
        "urdf_sha256": arm.urdf_sha256,
        "joints": arm.joint_names,
        "tip_frame": arm.tip_frame,
        "base_frame": arm.base_frame,
        "segments_m": {
            "upper_arm": upper.length_m,
            "forearm": fore.length_m,
            "hand": hand.length_m,
        },
        "masses_kg": {"upper_arm": upper.mass_kg, "forearm": fore.mass_kg, "hand": hand.mass_kg},
    }
    if args.json:
        _print_json(info)
    else:
        print(
            f"wrote {args.out} ({arm.name}): upper arm {upper.length_m:.3f} m, forearm "
            f"{fore.length_m:.3f} m, hand {hand.length_m:.3f} m"
        )
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the end-to-end demonstration."""
    from primopt.demo import run_demo, summary_text
    from primopt.store import write_text

    check_output("--out", args.out, folder=True)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    with one_writer(args.out):
        summary = run_demo(
            args.out,
            workers=args.workers,
            dataset=args.dataset,
            progress=not args.quiet,
            allow_partial=args.allow_partial,
        )
        text = summary_text(summary)
        write_text(Path(args.out) / "summary.txt", text)
    if args.json:
        _print_json(json.loads(json.dumps(summary, default=float)))
    else:
        print(text, end="")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Figures and table of the primitive analysis."""
    if args.robot is None and args.human is None:
        raise InputError("--robot/--human", None, "at least one database")
    out = check_output("--out", args.out, folder=True)
    out.mkdir(parents=True, exist_ok=True)
    with one_writer(out):
        return _report(args, out)


def _report(args: argparse.Namespace, out: Path) -> int:
    """The body of ``report``, run while holding the output folder's lock."""
    from primopt.report import analyse, draw_fig5, draw_figures, table
    from primopt.store import write_text

    partial = args.allow_partial
    analysis = analyse(args.robot, args.human, k_max=args.k_max, allow_partial=partial)
    figures = draw_figures(analysis, out)
    fig5_errors = {}
    if args.robot is not None:
        try:
            fig5, fig5_errors = draw_fig5(
                args.robot, out, allow_partial=partial, arm=_override_arm(args)
            )
            figures.append(fig5)
        except DatabaseError as error:
            print(f"primopt: Fig. 5 skipped: {error}", file=sys.stderr)
    table1_path = None
    if args.robot is not None and args.table1_tasks > 0 and fig5_errors:
        import numpy as np

        from primopt.database import read_database
        from primopt.primitives import displacements, rank
        from primopt.table1 import PAPER_K, table1
        from primopt.table1 import markdown as table1_markdown

        top = rank(displacements(read_database(args.robot, allow_partial=partial)))
        ks = tuple(k for k in PAPER_K if k <= top)  # the paper's Ks this database supports
        rows = table1(
            args.robot,
            arm=_override_arm(args),
            ks=ks,
            tasks=args.table1_tasks,
            rng=np.random.default_rng(0),
            allow_partial=partial,
        )
        table1_path = write_text(out / "table1.md", table1_markdown(rows))
    markdown = table(analysis)
    write_text(out / "primitives_table.md", markdown)
    if args.json:
        _print_json(
            {
                "figures": [str(f) for f in figures],
                "table": str(out / "primitives_table.md"),
                "rmse_rad": {n: p.rmse_rad.tolist() for n, p in analysis.primitives.items()},
                "vaf": {n: p.vaf.tolist() for n, p in analysis.primitives.items()},
                "lopo_rmse_rad": analysis.lopo_rmse_rad,
                "fig5_final_error_m": fig5_errors,
                "table1": None if table1_path is None else str(table1_path),
            }
        )
    else:
        print(markdown, end="")
        for f in figures:
            print(f"wrote {f}")
    return 0


def _add_timing_options(p: argparse.ArgumentParser) -> None:
    """The source and timing options of ``export`` and ``replay``."""
    p.add_argument("file", metavar="RESULT.json|DB.h5", help="reach results or a database")
    p.add_argument(
        "--movements",
        metavar="SEL",
        help="plan indices of a database or positions of reach results, e.g. 0-9,15 [all "
        "converged]",
    )
    p.add_argument("--rate", type=_positive_float, required=True, metavar="HZ", help="control rate")
    when = p.add_mutually_exclusive_group()
    when.add_argument(
        "--duration", type=_positive_float, metavar="S", help="duration of each movement (s)"
    )
    when.add_argument(
        "--time-scale", type=_positive_float, metavar="F", help="duration x F (2: twice as slow)"
    )
    when.add_argument(
        "--fit-limits",
        action="store_true",
        help="the shortest duration within the velocity, acceleration and effort limits",
    )
    p.add_argument(
        "--max-acc",
        type=_floats,
        metavar="A|A1,...,An",
        help="acceleration limit of every joint or of each (rad/s^2) [none]",
    )


def _timing(args: argparse.Namespace) -> object:
    from primopt.export import Timing

    return Timing(
        rate=args.rate,
        duration=args.duration,
        time_scale=args.time_scale,
        fit_limits=args.fit_limits,
        max_acc=None if args.max_acc is None else tuple(args.max_acc),
    )


def _needs_robot_extra() -> None:
    """Refuse at once when the ``robot`` extra (SciPy) is missing."""
    try:
        import scipy.interpolate  # noqa: F401
    except ImportError:
        raise PrimoptError("export and replay need SciPy: pip install primopt[robot]") from None


def _limits_line(report: dict) -> str:
    """One line of margins of a trajectory's report."""
    parts = []
    for kind in ("position", "velocity", "acceleration", "effort"):
        entry = report[kind]
        margin = entry["min_margin"]
        if math.isfinite(margin):
            parts.append(f"{kind} {margin:.4g} {entry['unit']} ({entry['worst_joint']})")
        else:
            parts.append(f"{kind} no limit")
    return "margins: " + ", ".join(parts)


def _print_export_report(reports: list[dict], as_json: bool, path: str | None) -> None:
    for r in reports:
        if as_json:
            _print_json({"path": path, **r})
            continue
        fit = r["fit_duration_s"]
        fit = "none up to 60 s" if fit is None else f"{fit:.4g} s"
        print(
            f"movement {r['movement']}: {r['duration_s']:.4g} s at {r['rate_hz']:g} Hz, "
            f"{r['samples']} samples (time scale {r['time_scale']:.4g}; shortest within "
            f"limits {fit}); {_limits_line(r)}"
        )
        for violation in r["violations"]:
            print(f"  VIOLATED {violation}")


def cmd_export(args: argparse.Namespace) -> int:
    """Export movements as joint trajectories for a robot controller."""
    _needs_robot_extra()
    from primopt.export import LimitError, export, format_of, write_trajectories

    fmt = format_of(args.out, args.format)
    check_output("OUT", args.out)
    timing = _timing(args)
    with one_writer(args.out):
        arm, trajectories = export(args.file, timing, movements=args.movements)
        reports = [tr.report for tr in trajectories]
        bad = [tr for tr in trajectories if not tr.within_limits]
        if bad and not args.allow_violations:
            _print_export_report(reports, args.json, None)
            first = bad[0].report["violations"][0]
            raise LimitError(
                f"{len(bad)} of {len(trajectories)} movements break a joint limit (movement "
                f"{bad[0].movement}: {first}); nothing written: slow down (--fit-limits, "
                "--duration, --time-scale) or pass --allow-violations",
                reports,
            )
        write_trajectories(trajectories, args.out, fmt, arm, timing)
    _print_export_report(reports, args.json, args.out)
    if not args.json and not args.quiet:
        print(f"wrote {args.out} ({len(trajectories)} movements, {fmt})")
    return 1 if bad else 0


def cmd_replay(args: argparse.Namespace) -> int:
    """Track exported trajectories in MuJoCo."""
    _needs_robot_extra()
    from primopt.export import export
    from primopt.replay import (
        mujoco_model,
        plot_replay,
        replay,
        save_rerun,
        summary,
    )

    for option, path, suffix in (("--rerun", args.rerun, ".rrd"), ("--plot", args.plot, ".png")):
        if path is not None:
            if not path.endswith(suffix):
                raise InputError(option, path, f"a file name ending in {suffix}")
            check_output(option, path)
    timing = _timing(args)
    arm, trajectories = export(args.file, timing, movements=args.movements)
    model = mujoco_model(arm)
    results = []
    for tr in trajectories:
        result = replay(arm, tr, controller=args.controller, bandwidth=args.bandwidth, model=model)
        results.append(result)
        info = summary(result, tr)
        if args.json:
            _print_json(info)
        else:
            print(
                f"movement {tr.movement} ({info['duration_s']:.4g} s, {args.controller}): "
                f"joint error RMS {info['joint_rms_error_rad']:.3g} rad, max "
                f"{info['joint_max_error_rad']:.3g} rad; hand error RMS "
                f"{1e3 * info['hand_rms_error_m']:.3g} mm, final "
                f"{1e3 * info['final_hand_error_m']:.3g} mm; saturated "
                f"{info['saturation_s']:.3g} s"
                + ("" if tr.within_limits else "; the plan breaks a limit (see export)")
            )
    if args.rerun is not None:
        save_rerun(results, args.rerun)
    if args.plot is not None:
        plot_replay(results[0], args.plot)
    broken = [tr.movement for tr in trajectories if not tr.within_limits]
    if broken:  # replayed as planned, but the robot's limits do not allow it: a failure
        print(
            f"primopt: error: movements {broken} break the robot's limits at this timing "
            "(see primopt export; --fit-limits gives the shortest timing that fits)",
            file=sys.stderr,
        )
    return 1 if broken else 0


# ------------------------------------------------------------------------------- parser
class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``primopt CMD: error: ...``)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print one line naming the command and the bad argument; exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _file_command(
    sub: argparse._SubParsersAction, name: str, help: str, metavar: str, func: object
) -> None:
    """Add subcommand ``name`` taking one file and ``--json``."""
    q = sub.add_parser(name, help=help)
    q.add_argument("file", metavar=metavar)
    q.add_argument("--json", action="store_true", help="machine-readable output")
    q.set_defaults(func=func)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``primopt`` command."""
    parser = _Parser(
        prog="primopt",
        description="Human-like reaching from energy-optimal movement primitives.",
    )
    parser.add_argument("--version", action="version", version=f"primopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_synthesis_commands(sub)
    _add_database_commands(sub)
    _add_primitives_commands(sub)
    _add_reach_commands(sub)
    _add_view_commands(sub)
    _add_bench_commands(sub)
    _add_human_commands(sub)
    _add_end_to_end_commands(sub)
    _add_robot_commands(sub)
    return parser


def _add_synthesis_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that solve movements: one (synthesize) or a database of them (build-db)."""
    p = sub.add_parser("synthesize", help="solve one energy-optimal reaching movement")
    p.add_argument("--q0", type=_floats, required=True, help="start posture Q1,...,Qn (rad)")
    p.add_argument("--target", type=_floats, required=True, help="hand target X,Y,Z (m)")
    p.add_argument("--duration", type=_duration, default=1.0, help="movement duration (s) [1]")
    p.add_argument("--samples", type=_count(MAX_SAMPLES, 2), default=100, help="samples J [100]")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    _add_model_options(p)
    p.set_defaults(func=cmd_synthesize)

    p = sub.add_parser("build-db", help="build a database of optimal movements (Dask)")
    p.add_argument("out", metavar="OUT.h5", help="database file to create")
    p.add_argument("--grid", choices=("paper", "small"), default="paper", help="task grid")
    p.add_argument(
        "--sequence", choices=("pairs", "chain"), default="pairs", help="task sequencing"
    )
    p.add_argument("--duration", type=_duration, default=1.0, help="movement duration (s) [1]")
    p.add_argument("--samples", type=_count(MAX_SAMPLES, 2), default=100, help="samples J [100]")
    p.add_argument("--workers", type=_positive_int, default=2, help="LocalCluster workers [2]")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:PORT)")
    p.add_argument(
        "--dashboard",
        metavar="[HOST:]PORT",
        help="serve the LocalCluster's Dask dashboard (PORT alone: on 127.0.0.1) [off]",
    )
    p.add_argument("--resume", action="store_true", help="continue OUT.h5 (or start it)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument(
        "--targets", metavar="FILE.json|FILE.csv", help="your own targets X,Y,Z (m) [--grid]"
    )
    p.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="compile the NLP functions once (~8 s, cached; worth it from ~20 movements) [on]",
    )
    p.add_argument("--forward", type=_floats, help="forward axis X,Y,Z of the grid [base x]")
    p.add_argument("--up", type=_floats, help="up axis X,Y,Z of the grid [against gravity]")
    _add_model_options(p)
    p.set_defaults(func=cmd_build_db)


def _add_database_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that inspect databases (db) and import human recordings (import-mocap)."""
    p = sub.add_parser("db", help="inspect a database")
    dbsub = p.add_subparsers(dest="db_command", required=True, metavar="DB_COMMAND")
    _file_command(dbsub, "info", "summary of a database", "FILE.h5", cmd_db_info)
    _file_command(dbsub, "tasks", "the tasks of a database", "FILE.h5", cmd_db_tasks)

    p = sub.add_parser(
        "import-mocap", help="human database from the UE-ADL recordings or C3D trials"
    )
    p.add_argument("dir", metavar="DIR", help="dataset folder (with subjects.csv) or C3D folder")
    p.add_argument("out", metavar="OUT.h5", help="database file to create")
    p.add_argument("--subjects", type=_names, help="participants, e.g. ADL001,ADL002 [all]")
    p.add_argument(
        "--tasks", type=_names, default=["forward", "across"], help="tasks [forward,across]"
    )
    p.add_argument("--arm", choices=("right", "left", "both"), default="both", help="[both]")
    p.add_argument(
        "--markers",
        metavar="MAP.json",
        help="DIR is a folder of *.c3d trials; MAP names their shoulder, elbow, wrist, hand "
        "markers and the side (docs/mocap.md); angles from the markers [UE-ADL CSV layout]",
    )
    p.add_argument(
        "--subjects-csv",
        metavar="FILE",
        help="subjects table for --markers (layout of UE-ADL subjects.csv) [DIR/subjects.csv]",
    )
    p.add_argument(
        "--calibration",
        choices=("full", "rigid"),
        help="arm models: full = every chain parameter fitted to the markers, rigid = the "
        "measured chain placed by a rigid fit (docs/mocap.md) [full; rigid with --markers]",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.set_defaults(func=cmd_import_mocap)


def _add_primitives_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that extract primitives (extract) and inspect them (primitives)."""
    p = sub.add_parser("extract", help="primitives by PCA from databases")
    p.add_argument("files", nargs="+", metavar="DB.h5 [DB2.h5 ...] OUT.h5")
    p.add_argument("--k-max", type=_positive_int, default=30, help="primitives kept [30]")
    p.add_argument("--centered", action="store_true", help="centred PCA (mean as fixed term)")
    p.add_argument("--per-joint", action="store_true", help="PCA of each joint separately")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    _add_allow_partial(p)
    p.set_defaults(func=cmd_extract)

    p = sub.add_parser("primitives", help="inspect and evaluate primitives files")
    psub = p.add_subparsers(dest="primitives_command", required=True, metavar="COMMAND")
    _file_command(psub, "info", "VAF and RMSE by K, sources", "P.h5", cmd_primitives_info)
    q = psub.add_parser("eval", help="reconstruction RMSE of a database on these primitives")
    q.add_argument("primitives", metavar="P.h5")
    q.add_argument("database", metavar="DB.h5")
    q.add_argument("--k", type=_positive_int, nargs="+", help="numbers of primitives [all]")
    q.add_argument("--json", action="store_true", help="machine-readable output")
    _add_allow_partial(q)
    q.set_defaults(func=cmd_primitives_eval)


def _add_reach_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that answer reach queries (reach)."""
    p = sub.add_parser("reach", help="new movements from primitives (reach queries)")
    p.add_argument("--primitives", required=True, metavar="P.h5", help="primitives file")
    p.add_argument("--q0", type=_floats, help="start posture Q1,...,Qn (rad)")
    p.add_argument("--target", type=_floats, help="hand target X,Y,Z (m)")
    p.add_argument("--tasks", metavar="TASKS.json", help="JSON list of {q0, target, duration}")
    p.add_argument("--k", type=_positive_int, help="number of primitives [min(20, k_max)]")
    p.add_argument("--duration", type=_duration, default=1.0, help="movement duration (s) [1]")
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
        type=_floats,
        metavar="LQ,LX,S",
        help="prior kernel scales l_q (rad), l_x (m) and noise ratio [0.8,0.2,0.01; "
        "1.6,0.8,0.1 for primitives of recorded people]",
    )
    p.add_argument(
        "--prior-weight",
        type=_positive_float,
        metavar="W",
        help="prior weight (m for paper, m^2 for squared) [1e-2 paper, 1e-4 squared; 0.1 "
        "for primitives of recorded people with the prior reference]",
    )
    p.add_argument(
        "--exact-target",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="hard terminal constraint f(q_J) = target [on]",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--rerun", metavar="OUT.rrd", help="also log the result(s) to a Rerun file")
    p.add_argument(
        "--solver",
        choices=("gn", "ipopt"),
        default="gn",
        help="Gauss-Newton (fast) or Ipopt with the exact Hessian (the reference) [gn]",
    )
    p.add_argument(
        "--workers", type=_positive_int, default=1, help="Dask workers for --tasks [1: here]"
    )
    p.add_argument("--scheduler", help="answer --tasks on a running Dask scheduler")
    _add_model_options(p, override=True)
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


def _add_view_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that log files to Rerun (view)."""
    p = sub.add_parser("view", help="log a database, primitives or reach result to Rerun")
    p.add_argument("file", metavar="DB.h5|P.h5|RESULT.json")
    p.add_argument("--movements", metavar="SEL", help="movements to show, e.g. 0-9,15 [all]")
    p.add_argument("--save", metavar="OUT.rrd", help="write a Rerun recording file")
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.add_argument("--model", help="arm of reach results [the one they record]")
    p.add_argument("--tip-frame", help="hand frame of a URDF model")
    p.add_argument(
        "--layout",
        choices=("single", "compare", "overview"),
        help="views of the recording [compare with --against, overview above 4 movements, "
        "else single]",
    )
    p.add_argument(
        "--against",
        metavar="DB.h5|RESULT.json",
        help="overlay each movement with the one of the nearest task in this file",
    )
    p.add_argument("--axes", action="store_true", help="draw the URDF link frame axes")
    p.set_defaults(func=cmd_view)


def _add_bench_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that run the benchmarks (bench table1, bench human)."""
    p = sub.add_parser("bench", help="benchmarks of the paper's tables")
    bsub = p.add_subparsers(dest="bench_command", required=True, metavar="BENCH")
    q = bsub.add_parser("table1", help="reach error and time vs K (the paper's Table I)")
    q.add_argument("--database", default="out/paper.h5", help="database [out/paper.h5]")
    q.add_argument("--primitives", metavar="P.h5", help="primitives [extracted from it]")
    q.add_argument("--k", type=_positive_int, nargs="+", default=[6, 8, 10, 12, 14, 16, 18, 20])
    q.add_argument(
        "--tasks", type=_count(MAX_QUERIES), default=100, help="queries per setting [100]"
    )
    q.add_argument("--seed", type=_count(2**63 - 1, 0), default=0, help="random seed [0]")
    q.add_argument(
        "--prior",
        nargs="+",
        choices=("task", "none"),
        default=["task", "none"],
        help="weight priors to compare [task none]",
    )
    q.add_argument("--json", action="store_true", help="one JSON line per row")
    _add_allow_partial(q)
    _add_model_options(q, override=True)
    q.set_defaults(func=cmd_bench_table1)
    from primopt.human.bench import HUMAN_PRIOR_WEIGHT, METHODS

    q = bsub.add_parser(
        "human", help="leave-one-participant-out reaches on a recorded (human) database"
    )
    q.add_argument("database", metavar="DB.h5", help="recorded database (primopt import-mocap)")
    q.add_argument("--k", type=_positive_int, nargs="+", default=[20], help="primitives K [20]")
    q.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS), help="[all]")
    q.add_argument("--participants", type=_names, help="participants left out in turn [all]")
    q.add_argument("--models", metavar="DIR", help="arm models folder [the database's]")
    q.add_argument("--centered", action="store_true", help="centred PCA (mean as fixed term)")
    q.add_argument(
        "--prior-weight",
        type=_positive_float,
        default=HUMAN_PRIOR_WEIGHT,
        metavar="W",
        help=f"prior weight of the human method, m [{HUMAN_PRIOR_WEIGHT}]",
    )
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.add_argument("--json", action="store_true", help="only the JSON line per K")
    q.set_defaults(func=cmd_bench_human)


def _add_human_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that make a new person's arm model (human-model)."""
    p = sub.add_parser("human-model", help="a human arm URDF from a person's measurements")
    p.add_argument("out", metavar="OUT.urdf", help="URDF file to create")
    p.add_argument("--height", type=_positive_float, required=True, metavar="M", help="stature (m)")
    p.add_argument("--mass", type=_positive_float, required=True, metavar="KG", help="mass (kg)")
    p.add_argument("--sex", choices=("M", "F"), default="M", help="de Leva's table [M]")
    p.add_argument("--upper-arm", type=_positive_float, metavar="MM", help="[de Leva, by stature]")
    p.add_argument("--forearm", type=_positive_float, metavar="MM", help="[de Leva, by stature]")
    p.add_argument("--arm", choices=("right", "left"), default="right", help="side [right]")
    p.add_argument("--name", default="new", help="code in the model name human_<NAME>_<arm>")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_human_model)


def _add_end_to_end_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that run every stage (demo) and make the paper's figures (report)."""
    p = sub.add_parser("demo", help="every stage end to end on small bundled inputs")
    p.add_argument("--out", default="out/demo", help="output folder [out/demo]")
    p.add_argument("--workers", type=_positive_int, default=2, help="LocalCluster workers [2]")
    p.add_argument("--dataset", help="UE-ADL folder [../shared/datasets/ue-adl if present]")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    _add_allow_partial(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("report", help="the paper's Figs. 2-5, Table I and a primitives table")
    p.add_argument("--robot", metavar="DB.h5", help="synthesized (robot) database")
    p.add_argument("--human", metavar="DB.h5", help="recorded (human) database")
    p.add_argument("--out", default="docs/figures", help="output folder [docs/figures]")
    p.add_argument("--k-max", type=_positive_int, default=30, help="primitives per database [30]")
    p.add_argument(
        "--table1-tasks",
        type=_count(MAX_QUERIES, 0),
        default=100,
        help="queries per Table I setting, 0 skips [100]",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    _add_allow_partial(p)
    _add_model_options(p, override=True)
    p.set_defaults(func=cmd_report)


def _add_robot_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that run movements on a robot: export, and a MuJoCo replay."""
    p = sub.add_parser("export", help="joint trajectories for a robot controller (CSV, JSON, npz)")
    _add_timing_options(p)
    p.add_argument("out", metavar="OUT", help="trajectory file to write (.csv, .json, .npz)")
    p.add_argument("--format", choices=("csv", "json", "npz"), help="file format [OUT's suffix]")
    p.add_argument(
        "--allow-violations",
        action="store_true",
        help="write the file even if a limit is broken (exit code 1 all the same)",
    )
    p.add_argument("--json", action="store_true", help="one JSON line of limits per movement")
    p.add_argument("--quiet", action="store_true", help="no 'wrote' line")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("replay", help="track exported trajectories in MuJoCo (physics)")
    _add_timing_options(p)
    p.add_argument(
        "--controller",
        choices=("pd", "computed-torque"),
        default="computed-torque",
        help="joint PD with gravity compensation, or computed torque [computed-torque]",
    )
    p.add_argument(
        "--bandwidth", type=_positive_float, default=5.0, metavar="HZ", help="gains (Hz) [5]"
    )
    p.add_argument("--json", action="store_true", help="one JSON line per movement")
    p.add_argument("--rerun", metavar="OUT.rrd", help="log planned vs simulated to a Rerun file")
    p.add_argument("--plot", metavar="OUT.png", help="plot the first movement's replay")
    p.set_defaults(func=cmd_replay)


def _add_allow_partial(p: argparse.ArgumentParser) -> None:
    """Add ``--allow-partial`` (read a database whose plan is not finished)."""
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="also use a database whose plan is not finished (interrupted build or import)",
    )


#: Options whose value is a comma-separated list of numbers that may start with a minus sign.
_VECTOR_OPTIONS = ("--q0", "--target", "--damping", "--rest-posture", "--forward", "--up")
_NUMBER_LIST = re.compile(r"^-[0-9.]")


def _join_vector_values(argv: list[str]) -> list[str]:
    """Turn ``--q0 -0.2,...`` into ``--q0=-0.2,...`` so argparse does not take it for an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] in _VECTOR_OPTIONS and i + 1 < len(argv) and _NUMBER_LIST.match(argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``primopt`` command; return its exit code."""
    parser = build_parser()
    args = parser.parse_args(_join_vector_values(list(sys.argv[1:] if argv is None else argv)))
    try:
        return int(args.func(args))
    except PrimoptError as error:
        print(f"primopt: error: {error}", file=sys.stderr)
        return error.exit_code
    except BrokenPipeError:  # output piped into a reader that stopped (head, less)
        sys.stderr.close()
        return 1
    except OSError as error:  # a file the checks could not foresee (disk full, I/O error)
        where = f"{error.filename}: " if error.filename else ""
        print(f"primopt: error: {where}{error.strerror or error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("primopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
