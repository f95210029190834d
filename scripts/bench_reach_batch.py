"""Batch reach throughput: the same tasks on Dask LocalClusters of 1 and 2 worker processes.

Tasks: the paper protocol's queries (``primopt.paper.table1.paper_queries``) on a database and its
primitives. Each cluster answers every task once after a warm-up chunk (the workers' reachers
built); the throughput ratio is measured in the same process, clusters alternated (median
and best of the rounds: on a shared machine other jobs only add time), with the client
process's CPU time (its share of the cores: it passes on the lines the workers write) and
the workers' (their own processes, all threads). On a machine other jobs load, the walls say
little; the CPU times give the speed-up two otherwise free cores would allow:
``cpu_bound_speedup`` = one worker's CPU / max(the busiest of two workers' CPU, (both
workers' CPU + the client's) / 2). Every answer line must equal the in-process one but for its
solve time. Prints a table and one JSON line. ``--save-tasks FILE`` also writes the tasks as a
``reach --tasks`` file, to time the command itself on them.

    OPENBLAS_NUM_THREADS=1 python scripts/bench_reach_batch.py \
        --database out/paper.h5 --primitives out/primitives.h5 --tasks 1000 --k 20
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from primopt.database import read_database
from primopt.files import params_arm
from primopt.paper.table1 import paper_queries
from primopt.primitives import load_primitives
from primopt.reach.queries import CHUNK, answer_lines
from primopt.reach.reacher import Reacher, ReachSettings
from primopt.synthesis.build import dask_client


def bench(
    database: str,
    primitives: str,
    *,
    tasks: int,
    k: int,
    seed: int,
    rounds: int,
    chunk: int,
    save_tasks: str | None = None,
) -> dict[str, object]:
    db = read_database(database)
    arm = params_arm(db.params, database)
    reacher = Reacher(arm, load_primitives(primitives), ReachSettings(k=k))
    queries = paper_queries(db, arm, tasks, np.random.default_rng(seed))
    items = [{"q0": q0.tolist(), "target": t.tolist()} for q0, t in queries]
    if save_tasks is not None:
        Path(save_tasks).write_text(json.dumps(items))
    start = time.perf_counter()
    here = list(answer_lines(reacher, items))
    in_process_s = time.perf_counter() - start
    walls: dict[int, list[float]] = {1: [], 2: []}
    client_cpu: dict[int, list[float]] = {1: [], 2: []}
    worker_cpu: dict[int, list[list[float]]] = {1: [], 2: []}
    for _ in range(rounds):
        for workers in (1, 2):
            with dask_client(workers) as client:
                list(answer_lines(reacher, items[:100], client=client, primitives=primitives))
                before = client.run(time.process_time)
                start, cpu = time.perf_counter(), time.process_time()
                out = list(
                    answer_lines(reacher, items, client=client, primitives=primitives, chunk=chunk)
                )
                walls[workers].append(time.perf_counter() - start)
                client_cpu[workers].append(time.process_time() - cpu)
                after = client.run(time.process_time)
                worker_cpu[workers].append(sorted(after[w] - before[w] for w in after))
                assert [_timeless(a) for a in out] == [_timeless(a) for a in here]
    one, two = (float(np.median(walls[w])) for w in (1, 2))
    best_one, best_two = (min(walls[w]) for w in (1, 2))
    bounds = [
        w1[0] / max(w2[-1], (sum(w2) + c2) / 2)
        for w1, w2, c2 in zip(worker_cpu[1], worker_cpu[2], client_cpu[2], strict=True)
    ]
    return {
        "tasks": tasks,
        "k": k,
        "chunk": chunk,
        "in_process_s": in_process_s,
        "one_worker_s": one,
        "two_workers_s": two,
        "speedup": one / two,
        "one_worker_best_s": best_one,
        "two_workers_best_s": best_two,
        "speedup_best": best_one / best_two,
        "client_cpu_s": {w: float(np.median(c)) for w, c in client_cpu.items()},
        "worker_cpu_s": {
            w: [float(np.median(c)) for c in zip(*cs, strict=True)] for w, cs in worker_cpu.items()
        },
        "cpu_bound_speedup": float(np.median(bounds)),
        "ok": [status for status, _ in here].count("ok"),
    }


def _timeless(line: tuple[str, str]) -> tuple[str, dict[str, object]]:
    """An answer's status and JSON without its solve time (the one field that differs)."""
    status, text = line
    return status, {key: value for key, value in json.loads(text).items() if key != "solve_ms"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--database", required=True)
    parser.add_argument("--primitives", required=True)
    parser.add_argument("--tasks", type=int, default=1000)
    parser.add_argument("--k", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument(
        "--chunk", type=int, default=CHUNK, help=f"most tasks per Dask task [{CHUNK}]"
    )
    parser.add_argument("--save-tasks", metavar="FILE", help="also write the tasks (JSON)")
    args = parser.parse_args()
    r = bench(
        args.database,
        args.primitives,
        tasks=args.tasks,
        k=args.k,
        seed=args.seed,
        rounds=args.rounds,
        chunk=args.chunk,
        save_tasks=args.save_tasks,
    )
    print(
        "| tasks | K | in process s | 1 worker s | 2 workers s | speed-up | best of rounds "
        "| client CPU s (1 / 2 workers) | workers' CPU s (1 / 2 workers) | CPU bound | ok |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    cpu, work = r["client_cpu_s"], r["worker_cpu_s"]
    print(
        f"| {r['tasks']} | {r['k']} | {r['in_process_s']:.2f} | {r['one_worker_s']:.2f} | "
        f"{r['two_workers_s']:.2f} | {r['speedup']:.2f}x | {r['one_worker_best_s']:.2f} / "
        f"{r['two_workers_best_s']:.2f} = {r['speedup_best']:.2f}x | {cpu[1]:.2f} / {cpu[2]:.2f} "
        f"| {work[1][0]:.2f} / {' + '.join(f'{c:.2f}' for c in work[2])} "
        f"| {r['cpu_bound_speedup']:.2f}x | {r['ok']} |"
    )
    print(json.dumps({"benchmark": "reach_batch", **r}))


if __name__ == "__main__":
    main()
