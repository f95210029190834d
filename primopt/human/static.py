"""The static calibration trial of a participant: cluster motion, joint centres, shoulder frame.

UE-ADL records one static pose per participant (``ADL0NN_static.csv``: arms straight and
forward) with anatomical markers that the movement trials lack: the epicondyles
(``LEP``/``MEP``) and styloids (``SPR``/``SPU``). Their midpoints, the elbow and wrist joint
centres, are fixed in the upper-arm and forearm marker clusters (``UAR1-4``, ``LAR1-4``) and
are carried into every movement frame by the clusters' rigid motion
(:func:`primopt.human.signals.cluster_motion`, least squares). The same motion of the
shoulder cluster (``SHO1-4``, on the acromion) gives the shoulder frame of a movement: axes
fixed to the acromion cluster that coincide with the static pose's arm frame (x forward,
y left, z up). Method and numbers: ``docs/mocap.md``.
May use: numpy, :mod:`primopt.human.readers`, :mod:`primopt.human.signals`,
:mod:`primopt.errors`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from primopt.errors import InputError, TrialRejected
from primopt.human.readers import MarkerTrial
from primopt.human.signals import arm_frame, cluster_motion, fill_gaps

#: Marker clusters of one arm (names without the side letter), 4 markers each.
CLUSTERS = {
    "shoulder": ("SHO1", "SHO2", "SHO3", "SHO4"),
    "upper_arm": ("UAR1", "UAR2", "UAR3", "UAR4"),
    "forearm": ("LAR1", "LAR2", "LAR3", "LAR4"),
}
#: Anatomical markers of the static trial whose midpoints are the elbow and wrist centres.
LANDMARKS = {"elbow": ("LEP", "MEP"), "wrist": ("SPR", "SPU")}


@dataclass(frozen=True, eq=False)
class StaticPose:
    """One arm's static trial: cluster markers, joint centres and the arm frame (lab, m).

    Parameters
    ----------
    side
        ``"right"`` or ``"left"``.
    clusters
        :data:`CLUSTERS` name -> its 4 markers' mean static positions, shape (4, 3), m.
    elbow, wrist
        Joint centres (midpoints of :data:`LANDMARKS`), shape (3,), m.
    axes
        The static pose's arm frame (:func:`primopt.human.signals.arm_frame`); rows x
        (forward), y (left), z (up) in lab coordinates, shape (3, 3).
    """

    side: str
    clusters: dict[str, np.ndarray]
    elbow: np.ndarray
    wrist: np.ndarray
    axes: np.ndarray


def _static_mean(trial: MarkerTrial, name: str, where: str) -> np.ndarray:
    """Mean position of marker ``name`` over the frames where it is seen, (3,) m."""
    if name not in trial.markers or np.isnan(trial.marker(name)).any(axis=1).all():
        raise TrialRejected(f"static trial {where} lacks marker {name}")
    return np.nanmean(trial.marker(name), axis=0)


def read_static_pose(trial: MarkerTrial, side: str, where: str = "") -> StaticPose:
    """The :class:`StaticPose` of arm ``side`` from a static trial's markers.

    Raises
    ------
    TrialRejected
        If a cluster or landmark marker is missing in every frame (the reason names it).
    """
    if side not in ("right", "left"):
        raise InputError("side", side, "right or left")
    letter = side[0].upper()

    def mean(name: str) -> np.ndarray:
        return _static_mean(trial, name, where)

    clusters = {k: np.array([mean(letter + n) for n in v]) for k, v in CLUSTERS.items()}
    centres = {k: (mean(letter + a) + mean(letter + b)) / 2.0 for k, (a, b) in LANDMARKS.items()}
    right = np.array([[mean(f"RSHO{i}") for i in range(1, 5)]]).mean(axis=1)
    left = np.array([[mean(f"LSHO{i}") for i in range(1, 5)]]).mean(axis=1)
    return StaticPose(side, clusters, centres["elbow"], centres["wrist"], arm_frame(right, left))


def marker_paths(trial: MarkerTrial, names: list[str] | tuple[str, ...]) -> np.ndarray:
    """The paths of the markers ``names``, each with its gaps filled, shape (F, M, 3), m.

    Raises TrialRejected naming a marker the trial lacks or whose gaps cannot be filled.
    """
    paths = []
    for name in names:
        if name not in trial.markers:
            raise TrialRejected(f"no marker {name}")
        try:
            paths.append(fill_gaps(trial.marker(name)))
        except TrialRejected as error:
            raise TrialRejected(f"{name}: {error}") from error
    return np.stack(paths, axis=1)


def shoulder_frame_points(
    trial: MarkerTrial, pose: StaticPose, tip: np.ndarray
) -> dict[str, np.ndarray]:
    """Fingertip, elbow and wrist centre of every frame in the shoulder frame, unfiltered.

    The shoulder frame moves with the acromion cluster: its origin is the cluster's centre,
    its axes those of the static pose's arm frame carried by the cluster's rotation
    (:func:`primopt.human.signals.cluster_motion`). The joint centres are carried from the
    static pose by the upper-arm and forearm clusters.

    Parameters
    ----------
    trial
        The movement trial's markers.
    pose
        The same participant's static pose of the same arm.
    tip
        The fingertip over the trial, gaps filled, shape (F, 3), m, lab frame.

    Returns
    -------
    dict
        ``hand``, ``elbow``, ``wrist`` -> shape (F, 3), m (not mirrored).
    """
    letter = pose.side[0].upper()
    moved = {}
    for name, names in CLUSTERS.items():
        reference = pose.clusters[name]
        moved[name] = (
            reference,
            *cluster_motion(reference, marker_paths(trial, [letter + n for n in names])),
        )
    lab = {"hand": tip}
    for name, cluster in (("elbow", "upper_arm"), ("wrist", "forearm")):
        reference, rotation, centre = moved[cluster]
        local = getattr(pose, name) - reference.mean(axis=0)
        lab[name] = centre + rotation @ local
    _, rotation, centre = moved["shoulder"]
    to_frame = pose.axes @ np.swapaxes(rotation, 1, 2)  # (F, 3, 3): lab -> shoulder frame
    return {k: np.einsum("fij,fj->fi", to_frame, p - centre) for k, p in lab.items()}
