"""Batches of reach queries: each task checked and answered on its own, here or on Dask workers.

A task is ``{"q0": [...], "target": [x, y, z], "duration": s}``; its answer is the result's
JSON (:meth:`primopt.reach.ReachResult.to_dict` plus ``duration``, ``model`` and ``index``)
or ``{"index", "status": "error", "error"}`` for a bad task (wrong shape or value, a target
out of the arm's reach): one bad task never stops the batch. On a Dask cluster the tasks go
out in chunks; each worker builds its :class:`~primopt.reach.Reacher` once per primitives
file, arm and settings, and the answers come back in task order.
May use: numpy, :mod:`primopt.reach`, :mod:`primopt.geometry`, :mod:`primopt.movement`,
:mod:`primopt.errors`, distributed (on a client given by the caller).
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import hashlib
import pickle
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from primopt.errors import InputError, PrimoptError
from primopt.movement import check_duration

#: Most tasks per Dask task: a query takes a few ms, a Dask task costs ~15 ms of a worker's
#: CPU and ~5 ms of the client's (measured, 1,000 queries: chunks of 25 / 50 / 100 tasks took
#: 2.51 / 2.31 / 2.10 s of the worker's compute thread).
CHUNK = 250
#: Fewest tasks per Dask task (the last chunks of a batch).
SMALLEST_CHUNK = 10

#: Each worker's reachers, by (primitives digest, arm spec, settings).
_REACHERS: dict[tuple[object, ...], object] = {}


def parse_task(i: int, item: object) -> tuple[object, object, float]:
    """Task ``i`` as (q0, target, duration s); the duration is checked like ``--duration``."""
    if not isinstance(item, dict) or not {"q0", "target"} <= set(item):
        raise InputError(f"--tasks[{i}]", item, "an object with q0, target (and duration)")
    duration = check_duration(f"--tasks[{i}].duration", item.get("duration", 1.0))
    return item["q0"], item["target"], duration


def answer(reacher: object, i: int, item: object) -> dict[str, object]:
    """The JSON answer of task ``i`` (an error line for a bad task, never an exception)."""
    return _as_json(i, *_solve(reacher, i, item), reacher.arm.identity())


def _solve(reacher: object, i: int, item: object) -> tuple[object, float]:
    """(ReachResult, duration s) of task ``i``, or (the error's message, nan)."""
    from primopt.geometry import require_reachable

    try:
        q0, target, duration = parse_task(i, item)
        result = reacher.solve(q0, target)
        if result.status == "infeasible":  # out of the arm's own reach: a bad task
            require_reachable(reacher.arm, target, f"--tasks[{i}].target")
    except PrimoptError as error:
        return str(error), float("nan")
    return result, duration


def _as_json(i: int, result: object, duration: float, model: dict) -> dict[str, object]:
    if isinstance(result, str):
        return {"index": i, "status": "error", "error": result}
    return {"index": i, **result.to_dict(), "duration": duration, "model": model}


@contextlib.contextmanager
def _collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector paused (if it runs) for the block.

    An answer's JSON is ~200 new lists (the rows of its paths) and no reference cycles; the
    collections they set off took ~90 % of the time of making it (measured: 0.36 s per 1,000
    answers, 0.04 s paused), on the client, where batch answers of all workers are made.
    """
    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def answer_all(
    reacher: object,
    items: list[object],
    *,
    client: object | None = None,
    primitives: str | Path | None = None,
    chunk: int = CHUNK,
) -> Iterator[dict[str, object]]:
    """Answers of ``items`` in order: here, or on the Dask ``client``'s workers.

    On workers, each rebuilds ``reacher``'s problem (its arm spec and settings) from the
    ``primitives`` file's content, sent once to every worker. The tasks go in chunks of at
    most ``chunk`` tasks, sized by :func:`chunk_sizes` for the cluster's worker threads.
    """
    if client is None:
        for i, item in enumerate(items):
            yield answer(reacher, i, item)
        return
    if primitives is None:
        raise InputError("primitives", None, "the primitives file of the reacher")
    data = Path(primitives).read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    [shared] = client.scatter([data], broadcast=True, hash=False)
    spec, settings = reacher.arm.spec, reacher.settings
    slots = sum(client.nthreads().values())
    starts = np.cumsum([0, *chunk_sizes(len(items), slots, chunk)]).tolist()
    futures = [
        client.submit(
            _answer_chunk,
            digest,
            shared,
            spec,
            settings,
            start,
            pickle.dumps(items[start:stop]),
            pure=False,
        )
        for start, stop in zip(starts[:-1], starts[1:], strict=True)
    ]
    model = reacher.arm.identity()
    for start, future in zip(starts[:-1], futures, strict=True):
        # in order: a later chunk that is done waits for the earlier ones; the results come
        # back as stacked arrays (compact to send), their JSON is made here
        results = _unpack(*future.result())
        with _collector_paused():
            answers = [_as_json(start + j, *pair, model) for j, pair in enumerate(results)]
        yield from answers


def chunk_sizes(tasks: int, slots: int, largest: int = CHUNK) -> list[int]:
    """Chunk sizes for ``tasks`` tasks on ``slots`` worker threads: big first, small last.

    Each chunk takes 1 / (2 ``slots``) of the tasks left, within [:data:`SMALLEST_CHUNK`,
    ``largest``] (guided self-scheduling): few Dask tasks, and the workers finish together
    (the last chunks are small).
    """
    if not (isinstance(largest, int) and largest >= 1):
        raise InputError("chunk", largest, "a positive number of tasks")
    smallest = min(SMALLEST_CHUNK, largest)
    sizes, left = [], tasks
    while left > 0:
        size = min(left, largest, max(smallest, -(-left // (2 * max(slots, 1)))))
        sizes.append(size)
        left -= size
    return sizes


#: A chunk's answers on the wire: the (result, duration) pairs with their arrays left out, and
#: those arrays stacked, one per ReachResult field.
_Packed = tuple[list[tuple[object, float]], dict[str, np.ndarray]]


def _answer_chunk(
    digest: str, data: bytes, spec: object, settings: object, start: int, items: bytes
) -> _Packed:
    """A worker's (result, duration) of the pickled ``items`` (tasks ``start``, ...).

    The tasks travel pickled, as one bytes object: Dask would walk each of their lists and
    dicts for futures on the client (~0.1 ms per task).
    """
    key = (digest, spec, settings)
    if key not in _REACHERS:
        _REACHERS[key] = _build(data, spec, settings)
    reacher = _REACHERS[key]
    tasks = pickle.loads(items)
    return _pack([_solve(reacher, start + j, item) for j, item in enumerate(tasks)])


def _pack(pairs: list[tuple[object, float]]) -> _Packed:
    """A chunk's pairs with the array fields of its results stacked, field by field.

    Dask sends every array as a frame of its own: four per answer unstacked, four per chunk
    stacked (less work for the client, which receives the answers of all workers). Error
    strings pass as they are; a field whose shapes differ between results stays in them.
    """
    results = [r for r, _ in pairs if not isinstance(r, str)]
    stacked = {}
    for field in dataclasses.fields(results[0]) if results else ():
        values = [getattr(r, field.name) for r in results]
        shape = getattr(values[0], "shape", None)
        if shape is not None and all(getattr(v, "shape", None) == shape for v in values):
            stacked[field.name] = np.stack(values)
    light = {name: None for name in stacked}
    bare = [(r if isinstance(r, str) else dataclasses.replace(r, **light), d) for r, d in pairs]
    return bare, stacked


def _unpack(pairs: list[tuple[object, float]], stacked: dict[str, np.ndarray]) -> list:
    """Inverse of :func:`_pack`: each result gets its rows of the stacked arrays back."""
    out, j = [], 0
    for result, duration in pairs:
        if not isinstance(result, str):
            result = dataclasses.replace(result, **{k: a[j] for k, a in stacked.items()})
            j += 1
        out.append((result, duration))
    return out


def _build(data: bytes, spec: object, settings: object) -> object:
    """The reacher of a primitives file's bytes on this worker."""
    import tempfile

    from primopt.primitives import load_primitives
    from primopt.reach import Reacher

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "primitives.h5"
        path.write_bytes(data)
        primitives = load_primitives(path)
    return Reacher(spec.load(), primitives, settings)
