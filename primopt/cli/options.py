"""The command line's values and shared options: argparse types, the arm options, ``--json``.

Every type checks its value before any work and raises :class:`argparse.ArgumentTypeError`
naming the bad value and the valid range (a usage error, exit code 2).
May use: the standard library, :mod:`primopt.arm`, :mod:`primopt.synthesis.ocp`,
:mod:`primopt.synthesis.clearance`, :mod:`primopt.reach.clearance` (the scene options),
:mod:`primopt.tasks.placement`, :mod:`primopt.movement`, :mod:`primopt.handpose`,
:mod:`primopt.errors` (imported inside the functions).
"""

from __future__ import annotations

import argparse
import math
import re


def _parse(text: str, convert: type, what: str) -> int | float:
    """``convert(text)``, or the argparse error that ``text`` is not ``what``."""
    try:
        return convert(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from error


def number_list(text: str) -> list[float]:
    """Parse ``'a,b,c'`` into finite floats (argparse type)."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers"
        ) from error
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} has a non-finite number")
    return values


def positive_int(text: str) -> int:
    """Argparse type: an integer >= 1."""
    value = _parse(text, int, "an integer")
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not a positive integer")
    return value


def int_in(high: int, low: int = 1) -> object:
    """Argparse type: an integer in [low, high] (a bound on memory, checked before any work)."""

    def parse(text: str) -> int:
        value = _parse(text, int, "an integer")
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} is outside [{low}, {high}]")
        return value

    parse.__name__ = f"count in [{low}, {high}]"
    return parse


def positive_float(text: str) -> float:
    """Argparse type: a finite number > 0."""
    value = _parse(text, float, "a number")
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is not a positive finite number")
    return value


def weight_value(text: str) -> float:
    """Argparse type: a weight in [0, 1e6]."""
    value = _parse(text, float, "a number")
    if not (math.isfinite(value) and 0 <= value <= 1e6):
        raise argparse.ArgumentTypeError(f"{text} is outside [0, 1e6]")
    return value


def duration_s(text: str) -> float:
    """Argparse type: a movement duration (s) in :data:`primopt.movement.DURATION_RANGE_S`."""
    from primopt.movement import DURATION_RANGE_S

    value = _parse(text, float, "a number of seconds")
    lo, hi = DURATION_RANGE_S
    if not (math.isfinite(value) and lo <= value <= hi):
        raise argparse.ArgumentTypeError(f"{text} s is outside [{lo:g}, {hi:g}] s")
    return value


def name_list(text: str) -> list[str]:
    """Parse ``'a,b'`` into names (argparse type)."""
    names = [x.strip() for x in text.split(",") if x.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r} names nothing")
    return names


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


#: Most queries per setting of Table I (``bench table1 --tasks``, ``report --table1-tasks``).
MAX_QUERIES = 100_000


#: The arm options besides ``--model`` (they select inside the URDF ``--model`` names).
ARM_OPTIONS = ("tip_frame", "joints", "base_frame", "chain", "locked", "damping")


#: What ``--max-iter`` (synthesize, build-db) is.
_MAX_ITER_HELP = "Ipopt iterations per movement before it is reported failed [1000]"


def add_model_options(p: argparse.ArgumentParser, *, override: bool = False) -> None:
    """The arm selection options; ``override``: the file's own arm unless given."""
    default = "the file's" if override else "hrp2"
    p.add_argument("--model", help=f"bundled model name or URDF path [{default}]")
    p.add_argument("--tip-frame", help="hand frame of a URDF model")
    p.add_argument(
        "--joints", type=name_list, help="actuated joints J1,...,Jn [the chain base -> tip]"
    )
    p.add_argument(
        "--base-frame", help="frame of targets and hand positions [parent link of the chain]"
    )
    p.add_argument(
        "--chain",
        choices=("arm", "torso+arm"),
        help="arm: the arm alone; torso+arm: torso and arm from the root link (pelvis) [arm]",
    )
    p.add_argument(
        "--locked", type=_locked, help="values of locked joints NAME=VALUE,... [0, in limits]"
    )
    p.add_argument(
        "--damping", type=number_list, help="joint damping D1,...,Dn (N*m*s/rad) [the URDF's]"
    )
    if not override:
        p.add_argument(
            "--rest-posture", type=number_list, help="rest posture Q1,...,Qn (rad) [the model's]"
        )
        p.add_argument("--gravity", action="store_true", help="include gravity in the dynamics")
        p.add_argument(
            "--soft-limits",
            type=weight_value,
            default=0.0,
            metavar="W",
            help="weight of the soft joint limits that keep movements off them [0: off]",
        )
        p.add_argument(  # synthesis: the OCP's options beside the model's
            "--max-iter", type=positive_int, default=1000, metavar="N", help=_MAX_ITER_HELP
        )


#: The default ``--balance-margin`` of a ``--chain torso+arm`` arm, m (the value of
#: :data:`primopt.balance.support.DEFAULT_MARGIN_M`, stated here so that ``--help`` loads no
#: NumPy; tests check that they agree).
DEFAULT_BALANCE_MARGIN_M = 0.02


def add_balance_option(p: argparse.ArgumentParser, *, synthesis: bool = True) -> None:
    """Add ``--balance-margin M`` (the CoM and ZMP kept M m inside the feet's support polygon).

    ``synthesis``: its default is :data:`DEFAULT_BALANCE_MARGIN_M` for a ``--chain
    torso+arm`` arm (:func:`balance_margin`); else (reach) it is off unless given.
    """
    default = f"{DEFAULT_BALANCE_MARGIN_M} with --chain torso+arm, else off" if synthesis else "off"
    p.add_argument(
        "--balance-margin",
        type=_finite_float,
        metavar="M",
        help="keep the whole robot's centre of mass and zero-moment point M m inside its "
        f"feet's support polygon at every sample [{default}]",
    )


def _finite_float(text: str) -> float:
    """Argparse type: a finite number (its range is checked where it is known)."""
    value = _parse(text, float, "a number")
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def balance_margin(args: argparse.Namespace) -> float | None:
    """The asked ``--balance-margin`` (m), its default for a whole-body chain, or None."""
    margin = getattr(args, "balance_margin", None)
    if margin is None and getattr(args, "chain", None) == "torso+arm":
        return DEFAULT_BALANCE_MARGIN_M
    return margin


def arm_spec(args: argparse.Namespace) -> object:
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
        chain=getattr(args, "chain", None) or "arm",
    )


def override_arm(args: argparse.Namespace) -> object | None:
    """The arm of the model options when ``--model`` is given (files are checked against it)."""
    return None if args.model is None else arm_spec(args).load()


def synthesis_config(args: argparse.Namespace, samples: int = 100, compile: bool = False) -> object:
    """The synthesis configuration of the model options; ``compile`` for batch builds."""
    from primopt.synthesis.ocp import OCPSettings, SynthesisConfig

    settings = OCPSettings(
        samples=samples,
        compile=compile,
        soft_limits=args.soft_limits,
        max_iter=getattr(args, "max_iter", OCPSettings.max_iter),
    )
    return SynthesisConfig(
        model=arm_spec(args), settings=settings, balance_margin=balance_margin(args)
    )


def check_reachable(arm: object, points: object, what: str) -> None:
    """Refuse targets that no posture inside the joint limits reaches (by IK)."""
    from primopt.tasks.placement import require_reachable

    require_reachable(arm, points, what)


def add_orientation_options(p: argparse.ArgumentParser, checked: str) -> None:
    """Add ``--orientation``, ``--approach`` and ``--orientation-tolerance`` (a hand pose).

    ``checked`` says what the tolerance bounds besides an ok answer (for the help text).
    """
    p.add_argument(
        "--orientation",
        type=number_list,
        metavar="QW,QX,QY,QZ",
        help="end orientation of the tip frame in the base frame (unit quaternion): a "
        "terminal constraint, pre-checked by IK",
    )
    p.add_argument(
        "--approach",
        type=number_list,
        metavar="X,Y,Z",
        help="end direction of the tip frame's z axis in the base frame (the rotation about "
        "it free), e.g. 0,0,-1 for a top grasp",
    )
    p.add_argument(
        "--orientation-tolerance",
        type=positive_float,
        metavar="DEG",
        help=f"largest end orientation (or approach) error of an ok answer and of {checked}, "
        "deg [0.5]",
    )


def asked_orientation_of(args: argparse.Namespace) -> object:
    """The :class:`primopt.handpose.HandOrientation` of ``--orientation`` or ``--approach``.

    None without either; ``--orientation-tolerance`` alone is refused (it goes with one).
    """
    from primopt.errors import InputError
    from primopt.handpose import ORIENTATION_TOLERANCE_DEG, asked_orientation

    tolerance = args.orientation_tolerance
    if args.orientation is None and args.approach is None and tolerance is not None:
        raise InputError("--orientation-tolerance", tolerance, "--orientation too")
    return asked_orientation(
        args.orientation,
        args.approach,
        ORIENTATION_TOLERANCE_DEG if tolerance is None else tolerance,
        "--approach" if args.orientation is None else "--orientation",
    )


def add_scene_options(p: argparse.ArgumentParser) -> None:
    """Add ``--obstacles``, ``--clearance``, ``--self-collision`` and ``--srdf`` (a scene)."""
    p.add_argument(
        "--obstacles",
        metavar="SCENE.json",
        help="obstacles in the base frame (m): {spheres, boxes, capsules, planes}; the whole "
        "arm keeps --clearance from them over the movement",
    )
    p.add_argument(
        "--clearance",
        type=float,
        metavar="M",
        help="least distance (m) of the arm from the obstacles and its own body [0.02]",
    )
    p.add_argument(
        "--self-collision",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="keep the arm off the robot's own body (the URDF's collision geometry) [on when "
        "locked links exist that are not downstream of the tip (a torso, other limbs, a "
        "mobile base), else off (a bare arm; a gripper's locked fingers do not count)]",
    )
    p.add_argument(
        "--srdf",
        metavar="FILE",
        help="SRDF whose disable_collisions pairs the self-collision check leaves out",
    )


def scene_clearance(args: argparse.Namespace, config: object, arm: object) -> object:
    """``config`` with the asked clearance of the scene options (unchanged without one).

    ``--self-collision``'s default is the reach's when ``--obstacles`` is given; without a
    scene the self pairs count only when asked (the optimum without obstacles stays the one
    without rows). Each target is then checked against the scene by the caller's solve.
    """
    import dataclasses

    from primopt.reach.clearance import asked_clearance
    from primopt.synthesis.clearance import SceneClearance

    own = args.self_collision
    if args.obstacles is None and own is None:
        own = False
    asked = asked_clearance(arm, args.obstacles, args.clearance, own, args.srdf)
    if asked is None:
        return config
    return dataclasses.replace(config, clearance=SceneClearance.of(asked))


def add_allow_partial(p: argparse.ArgumentParser) -> None:
    """Add ``--allow-partial`` (read a database whose plan is not finished)."""
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="also use a database whose plan is not finished (interrupted build or import)",
    )


def add_scheduler_tls(p: argparse.ArgumentParser) -> None:
    """Add ``--tls-ca``, ``--tls-cert``, ``--tls-key`` and ``--scheduler-timeout``.

    The PEM files of a tls:// scheduler, and how long a scheduler may go without a worker
    or an answer.
    """
    for name, what in (("ca", "CA that signed the scheduler's"), ("cert", "this client's")):
        p.add_argument(f"--tls-{name}", metavar="PEM", help=f"{what} certificate (tls://)")
    p.add_argument("--tls-key", metavar="PEM", help="this client's private key (tls://)")
    p.add_argument(
        "--scheduler-timeout",
        type=positive_float,
        default=60.0,
        metavar="S",
        help="with --scheduler: how long to wait for a worker to join, and for an answer "
        "while no result comes, before stopping with one line [60]",
    )


def file_command(
    sub: argparse._SubParsersAction, name: str, help: str, metavar: str, func: object
) -> None:
    """Add subcommand ``name`` taking one file and ``--json``."""
    q = sub.add_parser(name, help=help)
    q.add_argument("file", metavar=metavar)
    q.add_argument("--json", action="store_true", help="machine-readable output")
    q.set_defaults(func=func)


#: Options whose value is a comma-separated list of numbers that may start with a minus sign.
_VECTOR_OPTIONS = ("--q0", "--target", "--damping", "--rest-posture", "--forward", "--up")


_NUMBER_LIST = re.compile(r"^-[0-9.]")


def join_vector_values(argv: list[str]) -> list[str]:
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
