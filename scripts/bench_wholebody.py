"""Whole-body benchmark: a humanoid's torso+arm chain with balance against its arm alone.

For each chain of the robot's hand (``--model``, ``--tip-frame``; default TALOS's right
hand; ``--chain torso+arm``: TALOS's 9 joints from the pelvis, and ``--chain arm``: its 7
arm joints on the locked torso), all in one process:

1. the task targets: the hand positions of random balanced postures (the whole robot's CoM
   at least ``--target-margin`` inside the feet, pinocchio on the full model), ``--targets``
   of them spread by farthest-point sampling: the whole chain's own reach, low and far
   targets included, in front of the pelvis on the hand's side (:data:`FRONT`);
2. a database of every movement between them and from the rest posture (``build-db``'s
   ``pairs``, with ``--balance-margin``), every movement's status, its smallest CoM and ZMP
   margins over the samples (pinocchio on the full model), its primitives and their VAF(K);
3. the reachable workspace: reach queries (Gauss-Newton, with the same balance margin) from
   the chain's rest posture to every point of one grid in the pelvis's frame, ``--step`` m
   apart, over the box that holds both chains' balanced hand positions; a point counts when
   the answer is ``ok`` (its CoM margin checked by pinocchio on the full model, its ZMP
   over the databases' median duration inside the feet). Each point is answered twice in
   the same process: with the CoM rows alone (the ZMP checked afterwards) and with the ZMP
   rows too (the query's duration given: ``zmp_rows``); a target the pre-check with balance
   refuses (an InputError before any solve) counts as ``refused``, its time measured.

Prints tables and one JSON line.

    python scripts/bench_wholebody.py --samples 21 --targets 8 --step 0.1 --out out/wholebody
    python scripts/bench_wholebody.py --model g1_description/urdf/g1_29dof_rev_1_0.urdf \
        --tip-frame right_wrist_yaw_link --targets 4 --out out/wholebody_g1
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import time
from pathlib import Path

import numpy as np

from primopt.arm import ArmModel, ArmSpec
from primopt.balance.check import FullRobot, com_margin
from primopt.balance.standing import StandingBalance
from primopt.balance.support import support_polygon
from primopt.database import read_database
from primopt.errors import InputError
from primopt.primitives import extract, rank
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.scene.bodies import ArmBodies
from primopt.scene.distance import capsule_capsule
from primopt.synthesis.build import build_database, dask_client
from primopt.synthesis.ocp import OCPSettings, SynthesisConfig
from primopt.tasks.grids import Grid
from primopt.tasks.placement import unreachable
from primopt.tasks.sequence import make_plan

#: The default robot: TALOS's URDF under example-robot-data's robots folder, and its hand.
URDF = "talos_data/robots/talos_full_v2.urdf"
TIP = "gripper_right_base_link"
CHAINS = ("torso+arm", "arm")
#: The region of the targets and the grid in the pelvis frame: x >= 0.25 m (in front),
#: y <= 0.05 m (the right hand's side).
FRONT = (0.25, 0.05)


def humanoid(model: str, tip_frame: str, chain: str) -> ArmModel:
    """The ``chain`` to ``tip_frame`` of ``model`` (a URDF path, or one under the robots folder)."""
    path = Path(model)
    if not path.is_file():
        robots = importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"
        )
        path = Path(robots) / model
    return ArmSpec.resolve(str(path), tip_frame=tip_frame, chain=chain).load()


def to_pelvis(arm: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3, 3) and translation (3,) of the arm's base frame in the pelvis's."""
    robot = FullRobot(arm)
    placement = robot.base_placement(robot.configuration(arm.rest_posture))
    return np.array(placement.rotation), np.array(placement.translation)


def balanced_hands(
    arm: ArmModel, margin: float, draws: int, seed: int, clearance: float | None = None
) -> np.ndarray:
    """Hand positions (P, 3) m in the pelvis frame of random postures keeping ``margin``.

    Only those in :data:`FRONT` (in front of the pelvis, on the hand's side); with a
    ``clearance`` (m), only postures whose self-clearance is at least it (:func:`self_clear`).
    """
    robot, support = FullRobot(arm), support_polygon(arm)
    rng = np.random.default_rng(seed)
    postures = rng.uniform(arm.lower, arm.upper, (draws, arm.n))
    if clearance is not None:
        postures = postures[self_clear(arm, postures, clearance)]
    kept = [q for q in postures if com_margin(robot, support, q) >= margin]
    rotation, origin = to_pelvis(arm)
    hands = arm.hand(np.array(kept)) @ rotation.T + origin
    return hands[(hands[:, 0] >= FRONT[0]) & (hands[:, 1] <= FRONT[1])]


def self_clear(arm: ArmModel, postures: np.ndarray, clearance: float) -> np.ndarray:
    """Whether each posture (P, n) rad keeps ``clearance`` m from the robot's own body.

    The reach's self-collision check at that clearance: its pairs
    (:meth:`primopt.scene.ArmBodies.self_pairs` from the rest posture) and their capsules'
    distances (the closed forms coal's check agrees with).
    """
    bodies = ArmBodies.of(arm)
    pairs = np.array(bodies.self_pairs(arm.rest_posture, clearance), dtype=int).reshape(-1, 2)
    if not len(pairs):
        return np.ones(len(postures), dtype=bool)
    ends = bodies.path_ends(postures)  # (P, C, 2, 3)
    i, j, p = pairs[:, 0], pairs[:, 1], len(postures)
    distance = capsule_capsule(
        ends[:, i, 0].reshape(-1, 3),
        ends[:, i, 1].reshape(-1, 3),
        np.tile(bodies.radius[i], p),
        ends[:, j, 0].reshape(-1, 3),
        ends[:, j, 1].reshape(-1, 3),
        np.tile(bodies.radius[j], p),
    ).distance.reshape(p, -1)
    return distance.min(axis=1) >= clearance


def spread(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` of ``points`` (P, 3) by farthest-point sampling (from the first)."""
    chosen = [0]
    distance = np.linalg.norm(points - points[0], axis=1)
    while len(chosen) < count:
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return points[chosen]


def bench_chain(
    chain: str, out: Path, grid: np.ndarray, args: argparse.Namespace
) -> dict[str, object]:
    """Build, extract and query one chain; ``grid`` (G, 3) m in the pelvis frame."""
    arm = humanoid(args.model, args.tip_frame, chain)
    rotation, origin = to_pelvis(arm)
    hands = balanced_hands(arm, args.target_margin, args.draws, args.seed)
    targets = (spread(hands, args.targets) - origin) @ rotation  # in the arm's base frame
    settings = OCPSettings(samples=args.samples, compile=not args.uncompiled)
    spec = arm.spec
    config = SynthesisConfig(model=spec, settings=settings, balance_margin=args.balance_margin)
    plan = make_plan(Grid("balanced", targets), "pairs", arm.rest_posture)
    path = out / f"{Path(args.model).stem}_{chain.replace('+', '_')}.h5"
    start = time.perf_counter()
    if not args.reuse:
        path.unlink(missing_ok=True)
    with dask_client(args.workers) as client:  # --reuse: resumes the finished file (no solve)
        build_database(path, plan, config, client=client, resume=args.reuse, progress=False)
    build_s = time.perf_counter() - start
    db = read_database(path)
    done = np.flatnonzero(db.converged)
    standing = StandingBalance(arm, args.balance_margin)  # pinocchio on the full URDF
    checks = [standing.report(db.t[i], db.q[i].T) for i in range(db.movements)]
    k = min(12, rank(np.stack([db.q[i] - db.q0[i][:, None] for i in done])))
    primitives = extract([path], k_max=k)
    balance = ReachSettings(k=k, balance_margin=args.balance_margin)
    reacher = Reacher(arm, primitives, balance)
    local = (grid - origin) @ rotation  # the grid in the arm's base frame
    duration = float(np.median(db.duration))
    com_only, with_zmp, precheck = [], [], []
    log = (out / f"grid_{chain.replace('+', '_')}.jsonl").open("w")  # each point as it ends
    for i, point in enumerate(local[:: args.every]):
        com_only.append(_answer(reacher, arm.rest_posture, point, None, duration))
        with_zmp.append(_answer(reacher, arm.rest_posture, point, duration, duration))
        print(
            json.dumps({"point": i, "com_rows": com_only[-1], "zmp_rows": with_zmp[-1]}), file=log
        )
        log.flush()
        if with_zmp[-1][0] == "ok":  # the pre-check alone, as the solve makes it
            start = time.perf_counter()
            x0 = reacher.warm_start(arm.rest_posture, point)
            reacher.require_balanced(arm.rest_posture, point, x0)
            precheck.append(1e3 * (time.perf_counter() - start))
    # the refused targets solved with the pre-check off on this reacher: none should be ok
    refused = [p for p, a in zip(local[:: args.every], with_zmp, strict=True) if a[0] == "refused"]
    reacher.require_balanced = lambda *_: None
    unchecked = [_answer(reacher, arm.rest_posture, p, duration, duration) for p in refused]
    return {
        **_movements(chain, arm, targets, rotation, origin, db, build_s, k, primitives, checks),
        "robot": Path(args.model).stem,
        "refused_unchecked": _grid_row(unchecked)["statuses"],
        "refused_unchecked_ms_median": float(np.median([a[1] for a in unchecked]))
        if unchecked
        else None,
        "grid_points": len(com_only),
        "duration_s": duration,
        **_grid_row(com_only),
        "zmp_rows": _grid_row(with_zmp),
        "reach_ms_ratio_zmp_rows": _ratio(with_zmp, com_only),
        "precheck_ms_median_ok": float(np.median(precheck)) if precheck else None,
    }


def _answer(reacher: Reacher, q0: np.ndarray, point: np.ndarray, duration, checked: float):
    """(status, ms, CoM margin m, ZMP margin m) of one reach; ``refused`` if pre-checked.

    ``duration`` (s) given to the solve (its ZMP rows, the answer's ZMP checked by it) or
    None (the CoM rows alone, the ZMP checked afterwards over ``checked`` s); ms the time of
    the answer with its ZMP check, either way.
    """
    start = time.perf_counter()
    try:
        result = reacher.solve(q0, point, duration=duration)
    except InputError:
        return ("refused", 1e3 * (time.perf_counter() - start), None, None)
    if duration is None:
        reacher.check_balance(result, checked)
    elapsed = 1e3 * (time.perf_counter() - start)
    return (result.status, elapsed, *(result.balance[k] for k in BALANCE_KEYS))


#: The balance keys of an answer kept by the benchmark.
BALANCE_KEYS = ("com_margin_m", "zmp_margin_m")


def _grid_row(answers: list[tuple]) -> dict[str, object]:
    """The grid's counts, the ``ok`` answers' smallest margins and median time (ms)."""
    ok = [a for a in answers if a[0] == "ok"]
    failed_zmp = [a for a in answers if a[0] == "failed" and a[3] < 0]
    refused = [a[1] for a in answers if a[0] == "refused"]
    return {
        "grid_ok": len(ok),
        "grid_ok_index": [i for i, a in enumerate(answers) if a[0] == "ok"],
        "zmp_margin_min_ok": min((a[3] for a in ok), default=None),
        "com_margin_min_ok": min((a[2] for a in ok), default=None),
        "reach_ms_median_ok": float(np.median([a[1] for a in ok])) if ok else None,
        "failed_zmp": len(failed_zmp),
        "refused_ms_median": float(np.median(refused)) if refused else None,
        "statuses": {
            s: sum(a[0] == s for a in answers) for s in ("ok", "infeasible", "failed", "refused")
        },
    }


def _ratio(answers: list[tuple], baseline: list[tuple]) -> float | None:
    """Total solve time of the points ``ok`` in both, ``answers`` over ``baseline``."""
    both = [(a[1], b[1]) for a, b in zip(answers, baseline, strict=True) if a[0] == b[0] == "ok"]
    return sum(a for a, _ in both) / sum(b for _, b in both) if both else None


def _movements(chain, arm, targets, rotation, origin, db, build_s, k, primitives, checks) -> dict:
    """The database's part of a chain's row; ``checks`` its movements' balance reports."""
    return {
        "chain": chain,
        "joints": arm.n,
        "base_frame": arm.base_frame,
        "targets": targets.tolist(),
        "targets_pelvis": (targets @ rotation.T + origin).tolist(),
        "movements": db.movements,
        "converged": int(np.count_nonzero(db.converged)),
        "failures": {int(i): str(db.status[i]) for i in np.flatnonzero(~db.converged)},
        "build_s": build_s,
        "db_com_margin_min_m": min(c.com_margin_m for c in checks),
        "db_zmp_margin_min_m": min(c.zmp_margin_m for c in checks),
        "db_final_error_max_m": float(db.final_error_m.max()),
        "k": k,
        "vaf": [float(v) for v in primitives.vaf[:k]],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=URDF, help="URDF (path, or under example-robot-data)")
    parser.add_argument("--tip-frame", default=TIP, help="the hand frame of --model")
    parser.add_argument("--samples", type=int, default=21)
    parser.add_argument("--targets", type=int, default=8)
    parser.add_argument("--draws", type=int, default=3000)
    parser.add_argument("--target-margin", type=float, default=0.04)
    parser.add_argument("--balance-margin", type=float, default=0.02)
    parser.add_argument("--step", type=float, default=0.1)
    parser.add_argument("--every", type=int, default=1, help="query every Nth grid point")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/wholebody")
    parser.add_argument(
        "--chains", default=",".join(CHAINS), help="the chains to bench, of " + ", ".join(CHAINS)
    )
    parser.add_argument(
        "--uncompiled", action="store_true", help="solve the NLPs uncompiled (no gcc wait)"
    )
    parser.add_argument(
        "--reuse", action="store_true", help="keep the databases already in --out (same settings)"
    )
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # one grid in the pelvis frame over both chains' balanced hand positions
    boxes = []
    for chain in CHAINS:
        arm = humanoid(args.model, args.tip_frame, chain)
        boxes.append(balanced_hands(arm, args.balance_margin, args.draws, args.seed))
    every = np.vstack(boxes)
    lo, hi = np.floor(every.min(0) / args.step), np.ceil(every.max(0) / args.step)
    axes = [np.arange(a, b + 1) * args.step for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    chains = args.chains.split(",")
    if not set(chains) <= set(CHAINS):
        parser.error(f"--chains {args.chains}: a comma-separated list of {', '.join(CHAINS)}")
    rows = [bench_chain(chain, out, grid, args) for chain in chains]
    print(
        "| chain | n | movements converged | CoM / ZMP margin min (m) | K | VAF(K) % | grid ok "
        "| reach ms (median) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        vaf = ", ".join(f"{100 * v:.2f}" for v in r["vaf"])
        print(
            f"| {r['chain']} | {r['joints']} | {r['converged']}/{r['movements']} | "
            f"{r['db_com_margin_min_m']:.4f} / {r['db_zmp_margin_min_m']:.4f} | {r['k']} | "
            f"{vaf} | {r['grid_ok']}/{r['grid_points']} | {r['reach_ms_median_ok'] or 0:.1f} |"
        )
        z = r["zmp_rows"]
        print(
            f"  {r['chain']}: CoM rows {r['statuses']} ({r['failed_zmp']} failed on the ZMP); "
            f"with the ZMP rows {z['statuses']} ({z['failed_zmp']} failed on the ZMP), "
            f"{z['reach_ms_median_ok'] or 0:.1f} ms median, time ratio "
            f"{r['reach_ms_ratio_zmp_rows'] or 0:.2f} on the points ok both ways, pre-check "
            f"{r['precheck_ms_median_ok'] or 0:.1f} ms median (of the solve's); the refused "
            f"solved without the pre-check: {r['refused_unchecked']}, "
            f"{r['refused_unchecked_ms_median'] or 0:.1f} ms median"
        )
    summary = {
        "benchmark": "wholebody",
        "model": args.model,
        "tip_frame": args.tip_frame,
        "samples": args.samples,
        "balance_margin_m": args.balance_margin,
        "step_m": args.step,
        "rows": rows,
    }
    if len(rows) == 2:  # both chains: the whole chain against the arm alone
        whole, alone = rows
        arm_only = humanoid(args.model, args.tip_frame, "arm")
        rotation, origin = to_pelvis(arm_only)
        beyond = unreachable(arm_only, (np.array(whole["targets_pelvis"]) - origin) @ rotation)
        ratio = whole["grid_ok"] / max(alone["grid_ok"], 1)
        print(f"workspace ratio (torso+arm / arm): {ratio:.2f}")
        print(f"whole-body targets the arm alone cannot reach (IK): {len(beyond)}/{args.targets}")
        summary["workspace_ratio"] = ratio
        summary["reach_ms_ratio"] = whole["reach_ms_median_ok"] / alone["reach_ms_median_ok"]
        summary["targets_beyond_arm"] = len(beyond)
        # grid points the whole chain answers ok and the arm alone does not
        gained = set(whole["grid_ok_index"]) - set(alone["grid_ok_index"])
        print(f"grid points ok with torso+arm, not with the arm alone: {len(gained)}")
        summary["grid_ok_beyond_arm"] = len(gained)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
