"""Commands that run movements on a robot: export (controller files), replay (MuJoCo).

May use: :mod:`primopt.cli.options`, :mod:`primopt.cli.output`, :mod:`primopt.store`,
:mod:`primopt.errors`; inside the commands :mod:`primopt.robot` (export, replay) and
:mod:`primopt.extras` (the check of the robot extra).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings

from primopt.cli.options import add_model_options, number_list, override_arm, positive_float
from primopt.cli.output import print_json
from primopt.errors import InputError, LimitError
from primopt.store import check_not_input, check_output, one_writer


def _add_timing_options(p: argparse.ArgumentParser) -> None:
    """The source and timing options of ``export`` and ``replay``."""
    p.add_argument("file", metavar="RESULT.json|DB.h5", help="reach results or a database")
    add_model_options(p, override=True)
    p.add_argument(
        "--movements",
        metavar="SEL",
        help="plan indices of a database or positions of reach results, e.g. 0-9,15 [the "
        "converged movements, the ok answers]",
    )
    p.add_argument("--rate", type=positive_float, required=True, metavar="HZ", help="control rate")
    when = p.add_mutually_exclusive_group()
    when.add_argument(
        "--duration", type=positive_float, metavar="S", help="duration of each movement (s)"
    )
    when.add_argument(
        "--time-scale", type=positive_float, metavar="F", help="duration x F (2: twice as slow)"
    )
    when.add_argument(
        "--fit-limits",
        action="store_true",
        help="the shortest duration within the velocity, acceleration and effort limits",
    )
    p.add_argument(
        "--max-acc",
        type=number_list,
        metavar="A|A1,...,An",
        help="acceleration limit of every joint or of each (rad/s^2) [none]",
    )


def _timing(args: argparse.Namespace) -> object:
    from primopt.robot.export import Timing

    return Timing(
        rate=args.rate,
        duration=args.duration,
        time_scale=args.time_scale,
        fit_limits=args.fit_limits,
        max_acc=None if args.max_acc is None else tuple(args.max_acc),
    )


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


def _advice(reports: list[dict], fit_limits: bool) -> str:
    """What can and cannot fix the broken limits of ``reports``, in one clause."""
    broken = {kind for r in reports for kind in r.get("broken", [])}
    failed = [r["fit_failure"] for r in reports if r.get("fit_failure")]
    parts = []
    if "position" in broken:
        parts.append(
            "a position limit is broken by the path itself: no timing changes the path "
            "(another target or start posture can)"
        )
    if broken - {"position"}:
        if fit_limits and any("gravity alone" in f for f in failed):
            parts.append("gravity alone needs more torque than the limit: no timing helps")
        elif fit_limits:
            parts.append(f"{', '.join(sorted(broken - {'position'}))}: no duration up to 60 s fits")
        else:
            parts.append("slow down (--fit-limits, --duration, --time-scale)")
    return "; ".join(parts)


def _warn_placeholders(reports: list[dict]) -> None:
    """One line naming the joints whose URDF velocity limit looks like a placeholder."""
    names = sorted({name for r in reports for name in r.get("placeholder_limits", [])})
    if names:
        print(
            f"primopt: warning: velocity limits of {', '.join(names)} are >= 50 rad/s, "
            "placeholders rather than the robot's: put its own in the URDF",
            file=sys.stderr,
        )


def _print_export_report(reports: list[dict], as_json: bool, path: str | None) -> None:
    for r in reports:
        if as_json:
            print_json({"path": path, **r})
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
    from primopt.robot.export import export, format_of, write_trajectories

    fmt = format_of(args.out, args.format)
    check_output("OUT", args.out)
    check_not_input("OUT", args.out, args.file, args.model)
    timing = _timing(args)
    with one_writer(args.out):
        arm, trajectories = export(
            args.file, timing, movements=args.movements, model=override_arm(args)
        )
        reports = [tr.report for tr in trajectories]
        bad = [tr for tr in trajectories if not tr.within_limits]
        _warn_placeholders(reports)
        if bad and not args.allow_violations:
            _print_export_report(reports, args.json, None)
            first = bad[0].report["violations"][0]
            raise LimitError(
                f"{len(bad)} of {len(trajectories)} movements break a joint limit (movement "
                f"{bad[0].movement}: {first}); nothing written: "
                f"{_advice([tr.report for tr in bad], args.fit_limits)}; or pass "
                "--allow-violations",
                reports,
            )
        write_trajectories(trajectories, args.out, fmt, arm, timing)
    _print_export_report(reports, args.json, args.out)
    if not args.json and not args.quiet:
        print(f"wrote {args.out} ({len(trajectories)} movements, {fmt})")
    return 1 if bad else 0


def _standing_line(info: dict) -> str:
    """The floating-base part of a replay's line: the ZMP, the feet and the pelvis."""
    return (
        f"; ZMP measured - planned max {1e3 * info['zmp_max_error_m']:.3g} mm, margin "
        f"{1e3 * info['measured_zmp_margin_m']:.3g} mm; foot slip "
        f"{1e3 * info['max_foot_slip_m']:.3g} mm, tilt {info['max_foot_tilt_rad']:.2g} rad; "
        f"pelvis tilt {info['max_base_tilt_rad']:.2g} rad"
    )


def cmd_replay(args: argparse.Namespace) -> int:
    """Track exported trajectories in MuJoCo."""
    from primopt.extras import require

    require("mujoco", "robot", "replay needs MuJoCo")  # at once, before any work
    from primopt.robot.export import export
    from primopt.robot.replay import (
        mujoco_model,
        plot_replay,
        replay,
        save_rerun,
        summary,
    )
    from primopt.robot.standing import (
        FLOATING_CONTROLLER,
        floating_model,
        plot_standing,
        replay_standing,
        standing_support,
    )

    for option, path, suffix in (("--rerun", args.rerun, ".rrd"), ("--plot", args.plot, ".png")):
        if path is not None:
            if not path.endswith(suffix):
                raise InputError(option, path, f"a file name ending in {suffix}")
            check_output(option, path)
            check_not_input(option, path, args.file, args.model)
    timing = _timing(args)
    arm, trajectories = export(
        args.file, timing, movements=args.movements, model=override_arm(args)
    )
    _warn_placeholders([tr.report for tr in trajectories])
    support = None if args.base == "fixed" else standing_support(arm)
    if args.base == "floating" and support is None:
        raise InputError(
            "--base",
            "floating",
            "fixed or auto for this arm (no chain from the root link of "
            "a robot standing on legs: use --chain torso+arm)",
        )
    floating = support is not None
    if floating and args.controller is not None:
        raise InputError(
            "--controller",
            args.controller,
            f"none on a floating base (its controller is {FLOATING_CONTROLLER}; --base fixed "
            "for the fixed-base controllers)",
        )
    controller = FLOATING_CONTROLLER if floating else args.controller or "computed-torque"
    with warnings.catch_warnings(record=True) as caught:  # one line each, no source line
        warnings.simplefilter("always", RuntimeWarning)
        model = floating_model(arm, support) if floating else mujoco_model(arm)
    for warning in caught:
        print(f"primopt: warning: {warning.message}", file=sys.stderr)
    results, standing = [], []
    for tr in trajectories:
        if floating:
            stood = replay_standing(
                arm,
                tr,
                bandwidth=args.bandwidth,
                timestep=args.timestep,
                standing=model,
                support=support,
            )
            standing.append(stood)
            result = stood.replay
        else:
            result = replay(
                arm,
                tr,
                controller=controller,
                bandwidth=args.bandwidth,
                model=model,
                timestep=args.timestep,
            )
        results.append(result)
        info = {"floating_base": False, **summary(result, tr)}
        if args.json:
            print_json(info)
        else:
            print(
                f"movement {tr.movement} ({info['duration_s']:.4g} s, {controller}): "
                f"joint error RMS {info['joint_rms_error_rad']:.3g} rad, max "
                f"{info['joint_max_error_rad']:.3g} rad; hand error RMS "
                f"{1e3 * info['hand_rms_error_m']:.3g} mm, final "
                f"{1e3 * info['final_hand_error_m']:.3g} mm; saturated "
                f"{info['saturation_s']:.3g} s"
                + (_standing_line(info) if floating else "")
                + ("" if tr.within_limits else "; the plan breaks a limit (see export)")
                + ("" if info["ok"] else f"; FAILED: {info['failure']}")
            )
    if args.rerun is not None:
        save_rerun(results, args.rerun, arm)
    if args.plot is not None:
        if floating:
            plot_standing(standing[0], args.plot)
        else:
            plot_replay(results[0], args.plot)
    broken = [tr.movement for tr in trajectories if not tr.within_limits]
    failed = [r for r in results if not r.metrics["ok"]]
    problems = []
    if broken:  # replayed as planned, but the robot's limits do not allow it: a failure
        advice = _advice(
            [tr.report for tr in trajectories if not tr.within_limits], args.fit_limits
        )
        if not args.fit_limits and advice.endswith("--time-scale)"):
            advice += "; --fit-limits gives the shortest timing that fits"
        problems.append(
            f"movements {broken} break the robot's limits at this timing "
            f"(see primopt export: {advice})"
        )
    if failed:  # the controller could not follow: saturated or diverged
        problems.append(
            f"the {controller} replay failed on movements {[r.movement for r in failed]} "
            f"(movement {failed[0].movement}: {failed[0].metrics['failure']})"
        )
    if problems:
        print(f"primopt: error: {'; '.join(problems)}", file=sys.stderr)
    return 1 if problems else 0


def add_commands(sub: argparse._SubParsersAction) -> None:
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
        help="joint PD with gravity compensation, or computed torque, on a fixed base "
        "[computed-torque; on a floating base: PD + the plan's inverse dynamics, no choice]",
    )
    p.add_argument(
        "--base",
        choices=("auto", "fixed", "floating"),
        default="auto",
        help="the robot's root fixed to the world, or free with the feet on the ground "
        "[auto: floating for a chain from the root of a robot standing on legs]",
    )
    p.add_argument(
        "--bandwidth", type=positive_float, default=5.0, metavar="HZ", help="gains (Hz) [5]"
    )
    p.add_argument(
        "--timestep",
        type=positive_float,
        metavar="S",
        help="largest physics step (s) [from the arm's stiffest mode, at most 0.001]",
    )
    p.add_argument("--json", action="store_true", help="one JSON line per movement")
    p.add_argument("--rerun", metavar="OUT.rrd", help="log planned vs simulated to a Rerun file")
    p.add_argument("--plot", metavar="OUT.png", help="plot the first movement's replay")
    p.set_defaults(func=cmd_replay)
