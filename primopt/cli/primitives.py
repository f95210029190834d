"""Commands that extract primitives and inspect them: extract, primitives info, primitives eval.

May use: :mod:`primopt.cli.options`, :mod:`primopt.cli.output`, :mod:`primopt.store`,
:mod:`primopt.errors`; :mod:`primopt.primitives`, :mod:`primopt.database` and
:mod:`primopt.files` (the arm checks) inside the commands.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from primopt.cli.options import add_allow_partial, file_command, positive_int
from primopt.cli.output import print_json
from primopt.errors import InputError
from primopt.store import check_not_input, check_output, one_writer


def _check_arm(path: str) -> None:
    """Refuse a database whose arm is tampered or broken, before any work.

    Its embedded arm (synthesized) or models folder (recorded) not the hashes it records, or
    an embedded arm that does not load.
    """
    from primopt.database import read_database
    from primopt.files import check_models_folder, recorded_arm

    db = read_database(path, allow_partial=True)
    if db.attrs.get("source") == "recorded":
        check_models_folder(db, path)
    elif isinstance(db.params.get("arm"), dict):
        recorded_arm(db, path)


def cmd_extract(args: argparse.Namespace) -> int:
    """Extract primitives from databases."""
    from primopt.primitives import extract, save_primitives

    *sources, out = args.files
    if not sources:
        raise InputError("DB.h5", args.files, "at least one database, then OUT.h5")
    check_output("OUT.h5", out)
    check_not_input("OUT.h5", out, *sources)
    with one_writer(out):
        if Path(out).exists():
            raise InputError(
                "OUT.h5", out, "a new file name (primitives files are not overwritten)"
            )
        for source in sources:  # primitives of a tampered arm would be refused later by reach
            _check_arm(source)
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
        print_json({"path": out, **info})
    else:
        used = sum(int(s["movements"]) for s in p.sources)
        excluded = sum(int(s["excluded"]) for s in p.sources)
        print(f"{out}: {p.k_max} primitives from {used} movements ({excluded} failed excluded)")
        _print_vaf_table(info)
    return 0


def _primitives_info(p: object) -> dict[str, object]:
    """The JSON of a primitives file; ``groups``: source movements per group (or None)."""
    groups = None
    if p.task_group is not None:
        labels = p.task_group.tolist()
        groups = {g: labels.count(g) for g in sorted(set(labels))}
    return {
        "k_max": p.k_max,
        "samples": p.samples,
        "duration_s": p.duration_s,
        "centered": p.centered,
        "per_joint": p.per_joint,
        "rest_to_rest": p.rest_to_rest,
        "model_sha256": p.model_sha256,
        "vaf": {str(k + 1): float(v) for k, v in enumerate(p.vaf)},
        "rmse_rad": {str(k + 1): float(v) for k, v in enumerate(p.rmse_rad)},
        "sources": p.sources,
        "groups": groups,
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
        print_json(info)
    else:
        keys = ("k_max", "samples", "duration_s", "centered", "per_joint", "rest_to_rest")
        for key in (*keys, "model_sha256"):
            print(f"{key:<13} {info[key]}")
        for source in info["sources"]:
            print(f"source        {source['path']} ({source['movements']} movements)")
        if info["groups"] is not None:
            print(f"groups        {', '.join(f'{g} {n}' for g, n in info['groups'].items())}")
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
    if d.shape[1:] != p.phi.shape[1:]:
        n, samples = p.phi.shape[1:]
        raise InputError(
            "DB.h5",
            f"{args.database} (movements of {d.shape[1]} joints x {d.shape[2]} samples)",
            f"{n} joints x {samples} samples like the primitives of {args.primitives}",
        )
    ks = args.k or list(range(1, p.k_max + 1))
    result = {"movements": int(len(d)), "rmse_rad": {str(k): p.rmse(d, k) for k in ks}}
    if args.json:
        print_json(result)
    else:
        print(f"{result['movements']} movements")
        for k, value in result["rmse_rad"].items():
            print(f"K = {k:>3}  RMSE {value:.5f} rad")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the commands that extract primitives (extract) and inspect them (primitives)."""
    p = sub.add_parser("extract", help="primitives by PCA from databases")
    p.add_argument("files", nargs="+", metavar="DB.h5 [DB2.h5 ...] OUT.h5")
    p.add_argument("--k-max", type=positive_int, default=30, help="primitives kept [30]")
    p.add_argument("--centered", action="store_true", help="centred PCA (mean as fixed term)")
    p.add_argument("--per-joint", action="store_true", help="PCA of each joint separately")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    add_allow_partial(p)
    p.set_defaults(func=cmd_extract)

    p = sub.add_parser("primitives", help="inspect and evaluate primitives files")
    psub = p.add_subparsers(dest="primitives_command", required=True, metavar="COMMAND")
    file_command(psub, "info", "VAF and RMSE by K, sources", "P.h5", cmd_primitives_info)
    q = psub.add_parser("eval", help="reconstruction RMSE of a database on these primitives")
    q.add_argument("primitives", metavar="P.h5")
    q.add_argument("database", metavar="DB.h5")
    q.add_argument("--k", type=positive_int, nargs="+", help="numbers of primitives [all]")
    q.add_argument("--json", action="store_true", help="machine-readable output")
    add_allow_partial(q)
    q.set_defaults(func=cmd_primitives_eval)
