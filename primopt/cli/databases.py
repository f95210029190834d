"""Commands that solve movements and build and inspect databases: synthesize, build-db, db.

May use: :mod:`primopt.cli.options`, :mod:`primopt.cli.output`, :mod:`primopt.store`,
:mod:`primopt.errors`; inside the commands :mod:`primopt.movement`, :mod:`primopt.synthesis`
(the OCP, the build), :mod:`primopt.tasks` (grids, sequence, placement), :mod:`primopt.database`,
:mod:`primopt.paper.summary`, :mod:`primopt.files` (the arm checks), :mod:`primopt.handpose`,
:mod:`primopt.balance` (the support polygon's margin range).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from primopt.cli.options import (
    add_balance_option,
    add_model_options,
    add_orientation_options,
    add_scene_options,
    add_scheduler_tls,
    asked_orientation_of,
    check_reachable,
    duration_s,
    file_command,
    int_in,
    number_list,
    positive_int,
    scene_clearance,
    synthesis_config,
)
from primopt.cli.output import clearance_words, print_json
from primopt.errors import InputError
from primopt.store import check_not_input

#: Largest sample count J of a synthesized movement (``--samples``).
MAX_SAMPLES = 10_000


def cmd_synthesize(args: argparse.Namespace) -> int:
    """Solve one energy-optimal movement."""
    from primopt.handpose import orientation_error
    from primopt.movement import Task, as_vector
    from primopt.synthesis.ocp import synthesizer

    asked = asked_orientation_of(args)  # before any loading
    config = synthesis_config(args, args.samples)
    arm = config.arm()
    _check_balance(config, arm)
    config = scene_clearance(args, config, arm)
    q0 = arm.check_posture("--q0", args.q0)
    check_reachable(arm, as_vector("--target", args.target, 3), "--target")
    task = Task(q0, args.target, args.duration)
    # with an asked orientation, the NLP with its kind's terminal rows, the pose pre-checked
    # by IK first; with obstacles, the clearance rows, the start and target pre-checked
    kind = None if asked is None else asked.kind
    movement, _ = synthesizer(config, kind).solve(task, orientation=asked)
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
        **(movement.balance or {}),
        **(movement.clearance or {}),
    }
    turned = ""
    if asked is not None:  # by pinocchio's forward kinematics of the end posture
        angle = orientation_error(arm, movement.q[-1], asked)
        result |= asked.to_dict() | {"final_orientation_error_rad": angle}
        turned = f", orientation error {math.degrees(angle):.3g} deg"
    if args.json:
        print_json(result)
    else:
        print(
            f"{movement.status}: cost {movement.cost:.4g}, {movement.iterations} iterations, "
            f"{movement.solve_s:.2f} s, final hand error {movement.final_error_m * 1e3:.4f} mm"
            f"{turned}" + _balance_line(movement.balance) + clearance_words(movement.clearance)
        )
    return 0 if movement.converged else 1


def _check_balance(config: object, arm: object) -> None:
    """Refuse a ``--balance-margin`` outside the range of the arm's feet (before any solve)."""
    if config.balance_margin is not None:
        from primopt.balance.support import support_polygon

        support_polygon(arm).check_margin(config.balance_margin)


def _check_clear(config: object, arm: object, points: object) -> None:
    """Refuse targets (and the rest posture) nearer than the clearance to the scene."""
    from primopt.synthesis.clearance import OptimumClearance

    clearance = OptimumClearance(arm, config.clearance.asked())
    for point in points:
        clearance.check_start(arm.rest_posture, point, "--targets")


def _balance_line(balance: dict[str, float] | None) -> str:
    """The balance of a movement for the text output ("" without one)."""
    if balance is None:
        return ""
    com, asked, zmp = (
        balance[k] * 1e3 for k in ("com_margin_m", "balance_margin_m", "zmp_margin_m")
    )
    return f", CoM margin {com:.1f} mm (asked {asked:.1f}), ZMP margin {zmp:.1f} mm"


def cmd_build_db(args: argparse.Namespace) -> int:
    """Build a database of optimal movements on Dask."""
    from primopt.synthesis.build import (
        SchedulerTls,
        build_database,
        dashboard_address,
        dask_client,
        scheduler_security,
    )
    from primopt.tasks.grids import read_targets
    from primopt.tasks.placement import task_grid
    from primopt.tasks.sequence import make_plan

    dashboard_address(args.dashboard)  # a bad address fails before any work
    tls = SchedulerTls(args.tls_ca, args.tls_cert, args.tls_key)
    scheduler_security(args.scheduler, tls)  # so do a bad scheduler address and certificates
    out = Path(args.out)
    if out.exists() and not args.resume:
        raise InputError("OUT", str(out), "a new file name (or --resume to continue this one)")
    check_not_input("OUT", out, args.targets, args.model)
    resume = args.resume
    # a batch amortises the one-off ~8 s compile of the NLP functions (cached on disk)
    config = synthesis_config(args, args.samples, compile=args.compile)
    arm = config.arm()  # a bad model fails here, before a cluster is started
    _check_balance(config, arm)
    config = scene_clearance(args, config, arm)
    if args.targets is not None:
        targets = read_targets(args.targets)
        check_reachable(arm, targets.points, "--targets")
    else:
        targets = task_grid(arm, args.grid, forward=args.forward, up=args.up)
    if config.clearance is not None:  # every target and the rest clear of the scene, first
        _check_clear(config, arm, targets.points)
    plan = make_plan(targets, args.sequence, arm.rest_posture, duration=args.duration)
    out.parent.mkdir(parents=True, exist_ok=True)
    stall_s = args.scheduler_timeout
    with dask_client(args.workers, args.scheduler, args.dashboard, tls, stall_s) as client:
        report = build_database(
            out,
            plan,
            config,
            client=client,
            resume=resume,
            progress=not args.quiet,
            stall_s=stall_s,
        )
    summary = {
        "path": str(report.path),
        "planned": report.planned,
        "already_done": report.already_done,
        "solved": report.solved,
        "failed": report.failed,
        "failed_in_file": len(report.failures),
        "failures": [{"index": i, "status": s} for i, s in report.failures.items()],
        "errors": report.errors,
        "complete": report.complete,
        "wall_s": report.wall_s,
    }
    if args.json:
        print_json(summary)
    elif not args.quiet:
        print(
            f"{out}: {report.already_done + report.solved}/{report.planned} movements "
            f"({len(report.failures)} failed, {len(report.errors)} errors) in "
            f"{report.wall_s:.1f} s"
        )
    if not report.ok:  # one line whatever the flags: a failure is never quiet
        print(
            f"primopt: {out}: {len(report.failures)} failed movements, {len(report.errors)} "
            f"errors, {report.planned - report.already_done - report.solved} missing",
            file=sys.stderr,
        )
    return 0 if report.ok else 1


def cmd_db_info(args: argparse.Namespace) -> int:
    """Summarize a database."""
    from primopt.database import read_database
    from primopt.paper.summary import summarize

    db = read_database(args.file)
    info = {**summarize(db), "arm_check": _arm_check(db, args.file)}
    if args.json:
        print_json(info)
    else:
        width = max(len(k) for k in info)
        for key, value in info.items():
            shown = f"{value:.6g}" if isinstance(value, float) else value
            print(f"{key:<{width}}  {shown}")
    return 0


def _arm_check(db: object, path: str) -> str:
    """``ok`` when the database's arm (embedded, or its models folder) is the one it records.

    Else why not (also a warning line): ``db info`` describes a tampered arm, it does not
    refuse the database.
    """
    import warnings

    from primopt.errors import PrimoptError
    from primopt.files import check_models_folder, models_folder, recorded_arm

    try:
        if db.attrs.get("source") == "recorded":
            if not models_folder(db, path).is_dir():
                return "models folder not found"
            return f"ok ({len(check_models_folder(db, path))} models)"
        if not isinstance(db.params.get("arm"), dict):
            return "no embedded arm"
        recorded_arm(db, path)
    except PrimoptError as error:
        warnings.warn(str(error), RuntimeWarning, stacklevel=2)
        return str(error)
    return "ok"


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
        print_json(rows)
    else:
        for r in rows:
            q0 = " ".join(f"{v:+.3f}" for v in r["q0"])
            target = " ".join(f"{v:+.3f}" for v in r["target"])
            print(f"{r['index']:5d}  q0 [{q0}]  target [{target}]  {r['status']}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that solve movements (synthesize, build-db) and inspect databases (db)."""
    _add_solve_commands(sub)
    _add_inspect_commands(sub)


def _add_solve_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that solve one movement (synthesize) or a database of them (build-db)."""
    p = sub.add_parser("synthesize", help="solve one energy-optimal reaching movement")
    p.add_argument("--q0", type=number_list, required=True, help="start posture Q1,...,Qn (rad)")
    p.add_argument("--target", type=number_list, required=True, help="hand target X,Y,Z (m)")
    p.add_argument("--duration", type=duration_s, default=1.0, help="movement duration (s) [1]")
    p.add_argument("--samples", type=int_in(MAX_SAMPLES, 2), default=100, help="samples J [100]")
    add_orientation_options(p, "the IK pre-check")
    add_scene_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_model_options(p)
    add_balance_option(p)
    p.set_defaults(func=cmd_synthesize)

    p = sub.add_parser("build-db", help="build a database of optimal movements (Dask)")
    p.add_argument("out", metavar="OUT.h5", help="database file to create")
    p.add_argument("--grid", choices=("paper", "small"), default="paper", help="task grid")
    p.add_argument(
        "--sequence", choices=("pairs", "chain"), default="pairs", help="task sequencing"
    )
    p.add_argument("--duration", type=duration_s, default=1.0, help="movement duration (s) [1]")
    p.add_argument("--samples", type=int_in(MAX_SAMPLES, 2), default=100, help="samples J [100]")
    p.add_argument("--workers", type=positive_int, default=2, help="LocalCluster workers [2]")
    p.add_argument(
        "--scheduler", help="address of a running Dask scheduler (tcp:// or tls://HOST:PORT)"
    )
    add_scheduler_tls(p)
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
    p.add_argument("--forward", type=number_list, help="forward axis X,Y,Z of the grid [base x]")
    p.add_argument("--up", type=number_list, help="up axis X,Y,Z of the grid [against gravity]")
    add_scene_options(p)
    add_model_options(p)
    add_balance_option(p)
    p.set_defaults(func=cmd_build_db)


def _add_inspect_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that inspect databases (db info, db tasks)."""
    p = sub.add_parser("db", help="inspect a database")
    dbsub = p.add_subparsers(dest="db_command", required=True, metavar="DB_COMMAND")
    file_command(dbsub, "info", "summary of a database", "FILE.h5", cmd_db_info)
    file_command(dbsub, "tasks", "the tasks of a database", "FILE.h5", cmd_db_tasks)
