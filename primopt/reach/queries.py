"""Batches of reach queries: each task checked and answered on its own, here or on Dask workers.

A task is ``{"q0": [...], "target": [x, y, z], "duration": s}``, optionally with an asked end
orientation of the hand, ``"orientation": [w, x, y, z]`` or ``"approach": [x, y, z]``, and its
``"orientation_tolerance_deg"`` (:mod:`primopt.handpose`), and obstacles with a
clearance, ``"obstacles"`` (a scene file or its object), ``"clearance"``, ``"self_collision"``,
``"srdf"`` (:mod:`primopt.reach.clearance`); its answer is the result's
JSON (:meth:`primopt.reach.result.ReachResult.to_dict` plus ``duration`` and ``duration_s``
(the same seconds), ``duration_source``, ``model`` and ``index``; a task without a duration
gets the primitives' duration model's, :func:`primopt.durations.reach_duration`)
or ``{"index", "status": "error", "error"}`` for a bad task (wrong shape or value, a target
out of the arm's reach): one bad task never stops the batch. Answers come as finished JSON
lines with their status. On a Dask cluster the tasks go out in chunks; each worker builds its
:class:`~primopt.reach.reacher.Reacher` once per primitives file, arm and settings, and writes its
answers' lines itself, so that the client only passes them on, in task order.
May use: numpy, :mod:`primopt.reach.reacher`, :mod:`primopt.handpose`,
:mod:`primopt.reach.clearance`,
:mod:`primopt.tasks.placement`,
:mod:`primopt.movement`, :mod:`primopt.errors`, :mod:`primopt.jsonsafe`, :mod:`primopt.primitives`,
:mod:`primopt.durations`,
distributed (on a client given by the caller).
"""

from __future__ import annotations

import hashlib
import pickle
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from primopt.errors import InputError, PrimoptError
from primopt.jsonsafe import json_line
from primopt.movement import as_vector, check_duration

#: Most tasks per Dask task: a query takes a few ms, a Dask task costs a worker and the client
#: far more than that (docs/benchmarks.md, "Figures moved out of the reach modules' docstrings").
CHUNK = 250
#: Fewest tasks per Dask task (the last chunks of a batch).
SMALLEST_CHUNK = 10

#: An answer as the batch gives it: (its status, its JSON line without the newline).
Line = tuple[str, str]

#: Each worker's reachers, by (primitives digest, arm spec, settings).
_REACHERS: dict[tuple[object, ...], object] = {}


def parse_task(i: int, item: object) -> tuple[object, object, float | None]:
    """Task ``i`` as (q0, target, duration s or None when it has none).

    The duration is checked like ``--duration``.
    """
    if not isinstance(item, dict) or not {"q0", "target"} <= set(item):
        raise InputError(f"--tasks[{i}]", item, "an object with q0, target (and duration)")
    duration = item.get("duration")
    if duration is not None:
        duration = check_duration(f"--tasks[{i}].duration", duration)
    return item["q0"], item["target"], duration


def duration_fields(
    reacher: object, q0: object, target: object, given: float | None, person: str | None
) -> dict[str, object]:
    """The duration keys of a query: ``duration`` and ``duration_s`` (s), ``duration_source``.

    ``given`` the query's duration (s) if it has one, else the primitives' duration model's
    for the hand distance (start ``q0`` (n,) rad's hand to ``target`` (3,) m) and ``person``
    (a recorded person's own fit when the model knows them). Known before the solve: a
    standing robot's reach keeps its ZMP over that duration (:mod:`primopt.reach.reacher`).
    """
    from primopt.durations import DurationModel, reach_duration

    q0 = reacher.arm.check_posture("q0", q0)
    target = as_vector("target", target, 3)
    stored = getattr(reacher.primitives, "duration_model", None)
    model = None if stored is None else DurationModel.from_dict(stored)
    distance = float(np.linalg.norm(target - reacher.arm.hand(q0)))
    seconds, source = reach_duration(model, distance, given, person)
    return {"duration": seconds, "duration_s": seconds, "duration_source": source}


def task_orientation(i: int, item: dict) -> object:
    """The asked orientation of task ``i`` (:class:`HandOrientation`), or None.

    Its keys ``orientation`` (w, x, y, z) or ``approach`` (x, y, z) and
    ``orientation_tolerance_deg`` (default 0.5 deg).
    """
    from primopt.handpose import ORIENTATION_TOLERANCE_DEG, asked_orientation

    key = "approach" if "orientation" not in item and "approach" in item else "orientation"
    tolerance = item.get("orientation_tolerance_deg", ORIENTATION_TOLERANCE_DEG)
    if "orientation_tolerance_deg" in item and not {"orientation", "approach"} & set(item):
        raise InputError(
            f"--tasks[{i}].orientation_tolerance_deg", tolerance, "an orientation or approach too"
        )
    where = f"--tasks[{i}]"
    return asked_orientation(
        item.get("orientation"),
        item.get("approach"),
        tolerance,
        f"{where}.{key}",
        f"{where}.orientation_tolerance_deg",
    )


def task_clearance(reacher: object, i: int, item: dict) -> object:
    """The asked clearance of task ``i`` (:class:`AskedClearance`), or None.

    Its keys ``obstacles`` (a scene file or its object), ``clearance`` (m),
    ``self_collision`` (true or false; default: on for an arm of a bigger robot) and
    ``srdf`` (:func:`primopt.reach.clearance.asked_clearance`).
    """
    from primopt.reach.clearance import asked_clearance

    return asked_clearance(
        reacher.arm,
        item.get("obstacles"),
        item.get("clearance"),
        item.get("self_collision"),
        item.get("srdf"),
        f"--tasks[{i}].",
    )


def answer(
    reacher: object, i: int, item: object, model: dict, person: str | None = None
) -> dict[str, object]:
    """The JSON answer of task ``i`` on the arm ``model`` (its identity).

    A bad task gets an error answer, never an exception; so does a hand pose (with an asked
    orientation) that the pre-check refuses. ``person``: the recorded person whose arm
    answers (``--subject``), for the duration model.
    """
    from primopt.tasks.placement import require_reachable

    try:
        q0, target, duration = parse_task(i, item)
        asked = task_orientation(i, item)
        clear = task_clearance(reacher, i, item)
        timing = duration_fields(reacher, q0, target, duration, person)
        result = reacher.solve(
            q0, target, orientation=asked, clearance=clear, duration=timing["duration_s"]
        )
        if result.status == "infeasible":  # out of the arm's own reach: a bad task
            require_reachable(reacher.arm, target, f"--tasks[{i}].target")
    except PrimoptError as error:
        return {"index": i, "status": "error", "error": str(error)}
    return {"index": i, **result.to_dict(), **timing, "model": model}


def answer_line(
    reacher: object, i: int, item: object, model: dict, person: str | None = None
) -> Line:
    """(status, JSON line) of task ``i``: :func:`answer` as one compact line."""
    reply = answer(reacher, i, item, model, person)
    return str(reply["status"]), json_line(reply)


def answer_lines(
    reacher: object,
    items: list[object],
    *,
    client: object | None = None,
    primitives: str | Path | None = None,
    chunk: int = CHUNK,
    person: str | None = None,
) -> Iterator[Line]:
    """(status, JSON line) of each of ``items``, in order: here, or on the ``client``'s workers.

    On workers, each rebuilds ``reacher``'s problem (its arm spec and settings) from the
    ``primitives`` file's content, sent once to every worker, and makes the lines; the tasks go
    in chunks of at most ``chunk`` tasks, sized by :func:`chunk_sizes` for the cluster's worker
    threads. Either way the lines are the same but for each answer's ``solve_ms``.
    ``person``: the recorded person whose arm answers, for the duration model (:func:`answer`).
    """
    model = reacher.arm.identity()
    if client is None:
        for i, item in enumerate(items):
            yield answer_line(reacher, i, item, model, person)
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
            pickle.dumps((model, start, items[start:stop], person)),
            pure=False,
        )
        for start, stop in zip(starts[:-1], starts[1:], strict=True)
    ]
    for future in futures:  # in order: a later chunk that is done waits for the earlier ones
        lines = future.result()
        future.release()
        yield from lines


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


def _answer_chunk(
    digest: str, data: bytes, spec: object, settings: object, work: bytes
) -> list[Line]:
    """A worker's lines of the pickled ``(model, start, items, person)``: tasks ``start``, ....

    The tasks travel pickled, as one bytes object: Dask would walk each of their lists and
    dicts for futures on the client (~0.1 ms per task).
    """
    key = (digest, spec, settings)
    if key not in _REACHERS:
        _REACHERS[key] = _build(data, spec, settings)
    reacher = _REACHERS[key]
    model, start, items, person = pickle.loads(work)
    return [answer_line(reacher, start + j, item, model, person) for j, item in enumerate(items)]


def _build(data: bytes, spec: object, settings: object) -> object:
    """The reacher of a primitives file's bytes on this worker."""
    import tempfile

    from primopt.primitives import load_primitives
    from primopt.reach.reacher import Reacher

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "primitives.h5"
        path.write_bytes(data)
        primitives = load_primitives(path)
    return Reacher(spec.load(), primitives, settings)
