"""Who a C3D file records, and their arm's segments measured on a static C3D trial.

The person of a file (:func:`file_person`), in order: ``--subject`` (forced); the C3D's own
subject, the prefix of the map's marker labels (``Daphnee:STER`` -> ``Daphnee``) or, for
unprefixed labels, the one ``SUBJECTS:NAMES`` entry that owns no other prefixed label;
then the longest participant code of the subjects table that starts the file name.
A static trial (:func:`static_segments`) gives the person's upper arm, forearm and hand
(wrist to hand point) as the median distances between the map's points over its frames.
``docs/mocap.md``.
May use: numpy, :mod:`primopt.human.readers`, :mod:`primopt.human.trials`,
:mod:`primopt.errors`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable

import numpy as np

from primopt.errors import InputError, TrialRejected
from primopt.human.readers import C3DRecording
from primopt.human.trials import marker_mean


def c3d_subject(recording: C3DRecording, markers: Iterable[str]) -> str | None:
    """The subject the file names for the markers ``markers``, or None.

    The label prefix of those markers if they share one; for unprefixed labels the single
    ``SUBJECTS:NAMES`` entry whose prefix no label of the file carries.
    """
    prefixes = recording.prefixes or {}
    used = {prefixes.get(m, "") for m in markers}
    if len(used) > 1:
        return None  # markers of several subjects
    if used != {""}:
        return used.pop() if used else None
    owners = {p for p in prefixes.values() if p}
    free = [s for s in recording.subjects if s not in owners]
    return free[0] if len(free) == 1 else None


def file_person(
    stem: str,
    recording: C3DRecording,
    markers: Iterable[str],
    table: Collection[str],
    forced: str | None = None,
) -> tuple[str, str]:
    """The participant code of one file and how it was found.

    Parameters
    ----------
    stem
        The file name without ``.c3d``.
    recording
        The file's subjects and label prefixes.
    markers
        The marker map's names (their prefix names the subject).
    table
        The participant codes of the subjects table.
    forced
        ``--subject`` (must be in ``table``), or None.

    Returns
    -------
    tuple
        (code, source): ``"--subject"``, ``"C3D subject <name>"`` or ``"file name"``.

    Raises
    ------
    InputError
        A forced code the table lacks.
    TrialRejected
        No code found, naming the file's subject if it has one.
    """
    if forced is not None:
        if forced not in table:
            raise InputError("--subject", forced, f"a participant of the table {sorted(table)}")
        return forced, "--subject"
    subject = c3d_subject(recording, markers)
    if subject is not None:
        for code in table:
            if code.casefold() == subject.casefold():
                return code, f"C3D subject {subject}"
    codes = [c for c in table if stem.startswith(c)]
    if codes:
        return max(codes, key=len), "file name"
    named = f"the file's subject {subject!r} is not in the table and " if subject else ""
    raise TrialRejected(
        f"{named}no participant of the subjects table starts its name (--subject NAME forces one)"
    )


def static_segments(
    recording: C3DRecording, points: dict[str, tuple[str, ...]], where: str
) -> dict[str, float]:
    """Upper arm, forearm and hand lengths (m) on a static trial, from the map's points.

    ``points``: the map's ``shoulder``, ``elbow``, ``wrist``, ``hand`` -> marker names.
    Each length is the median over the frames of the distance between two points
    (shoulder-elbow, elbow-wrist, wrist-hand).

    Raises
    ------
    TrialRejected
        A marker the static trial lacks or cannot fill, naming it and the file.
    """
    try:
        p = {k: marker_mean(recording.trial, v) for k, v in points.items()}
    except TrialRejected as error:
        raise TrialRejected(f"static trial {where}: {error}") from error
    pairs = {"upper_arm": ("shoulder", "elbow"), "forearm": ("elbow", "wrist")}
    pairs["hand"] = ("wrist", "hand")
    return {k: float(np.median(np.linalg.norm(p[b] - p[a], axis=1))) for k, (a, b) in pairs.items()}
