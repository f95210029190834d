"""Per-participant human arm models: a 6-joint URDF from measured and de Leva (1996) segments.

The chain follows the angle definitions of the UE-ADL joint-angle files (``docs/mocap.md``):
at q = 0 the arm is straight and points forward (the static calibration pose, where every
angle of the files is about zero), and the joints are, in order,

====  =============================  ====================  ===============================
 #    joint                          axis (joint frame)    positive rotation
====  =============================  ====================  ===============================
 0    shoulder_horizontal_adduction  +z (up)               arm toward the midline (+y)
 1    shoulder_flexion               -y                    arm up
 2    shoulder_internal_rotation     +x (along the arm)    external rotation (hand lateral)
 3    elbow_flexion                  -y, at the elbow      forearm up
 4    forearm_pronation              +x (along the arm)    supination (palm up)
 5    wrist_flexion                  +z, at the wrist      hand toward the midline
====  =============================  ====================  ===============================

These axes and signs were selected by forward kinematics against the measured fingertip
(the smallest error among the 3 shoulder orders x 2^6 sign/axis choices tried, see
``docs/mocap.md``); they are a right arm's, and left arms are mirrored onto it. Every human
model is this chain, segments along x and no fixed joint-frame rotation: the one joint
convention of :mod:`primopt.human.convention`, which :func:`human_arm` checks.

The base frame is the measurement's arm frame (origin at the shoulder-marker centre, x
forward, y left, z up, :func:`primopt.human.signals.arm_frame`). The true shoulder joint centre and
the reference orientation of the angles are not measured: a fixed ``shoulder_calibration``
joint places the chain in the base frame with a rigid :class:`BasePlacement` fitted per
participant and side by least squares (:func:`fit_base_placement`).

Segment lengths: upper arm and forearm as measured (``subjects.csv``); hand (wrist joint
centre to the tip of the middle finger) and every mass, centre of mass and radius of
gyration from de Leva P. (1996) "Adjustments to Zatsiorsky-Seluyanov's segment inertia
parameters", J Biomech 29(9):1223-1230, Table 4 (:data:`DE_LEVA`).
May use: numpy, pinocchio, :mod:`primopt.arm`, :mod:`primopt.human.signals` (the Kabsch fit),
:mod:`primopt.errors`, :mod:`primopt.recorded`, :mod:`primopt.human.convention`.
"""

from __future__ import annotations

import csv
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
import pinocchio as pin

from primopt.arm import ArmModel
from primopt.errors import DatabaseError, InputError
from primopt.human.convention import convention_errors
from primopt.human.signals import cluster_motion
from primopt.recorded import JOINT_CONVENTION, JOINTS  # the six joints: (name, axis)

#: Arm sides and their subjects.csv column prefixes.
SIDES = ("right", "left")

#: de Leva 1996, Table 4, by sex: reference stature (mm), hand length WJC-DAC3 (mm), and per
#: segment (mass % of body mass, centre of mass % of length from the proximal joint, radii
#: of gyration % of length: sagittal, transverse, longitudinal).
DE_LEVA = {
    "M": {
        "stature_mm": 1741.0,
        "hand_mm": 187.9,
        "upper_arm": (2.71, 57.72, (28.5, 26.9, 15.8)),
        "forearm": (1.62, 45.74, (27.6, 26.5, 12.1)),
        "hand": (0.61, 36.24, (28.8, 23.5, 18.4)),
    },
    "F": {
        "stature_mm": 1735.0,
        "hand_mm": 170.1,
        "upper_arm": (2.55, 57.54, (27.8, 26.0, 14.8)),
        "forearm": (1.38, 45.59, (26.1, 25.7, 9.4)),
        "hand": (0.56, 34.27, (24.4, 20.8, 15.4)),
    },
}

#: de Leva 1996, Table 1: upper arm (shoulder to elbow joint centre) and forearm (elbow to
#: wrist joint centre) lengths of the reference stature, mm, by sex; used when a new
#: person's lengths are not measured (scaled by their stature).
DE_LEVA_LENGTHS_MM = {
    "M": {"upper_arm": 281.7, "forearm": 268.9},
    "F": {"upper_arm": 275.1, "forearm": 264.3},
}

#: Anatomical ranges of motion, degrees, in this module's joint convention (q = 0: the straight
#: arm pointing forward at shoulder height; the positive directions of the joint table
#: above), by joint: (lower, upper). From the AAOS normal values (as tabulated by Norkin &
#: White, "Measurement of Joint Motion", Table A.1): shoulder flexion 180 / extension 60
#: (q1 = flexion - 90: [-150, 90]), horizontal flexion 130 / extension 45 from the abducted
#: arm (q0 = horizontal flexion - 90: [-135, 40]), internal 70 / external rotation 90 (+q2
#: is external rotation on the chain: [-70, 90]), elbow flexion 150 / extension 0 (no
#: hyperextension), pronation 80 / supination 80 (+q4 is supination), wrist flexion 80 /
#: extension 70. Both sides alike: left arms are mirrored onto the right-arm
#: convention with side-symmetric signs (``docs/mocap.md``).
ANATOMICAL_RANGES_DEG = {
    "shoulder_horizontal_adduction": (-135.0, 40.0),
    "shoulder_flexion": (-150.0, 90.0),
    "shoulder_internal_rotation": (-70.0, 90.0),
    "elbow_flexion": (0.0, 150.0),
    "forearm_pronation": (-80.0, 80.0),
    "wrist_flexion": (-70.0, 80.0),
}

#: Name of the tip frame (the fingertip).
TIP_FRAME = "fingertip"
#: Base frame of the arm models: the lab-aligned arm frame (positions are in it).
BASE_FRAME = "arm_frame"


@dataclass(frozen=True)
class Subject:
    """One participant's row of ``subjects.csv``.

    Parameters
    ----------
    participant
        Participant code, e.g. ``"ADL001"``.
    sex
        ``"M"`` or ``"F"``.
    height_m, mass_kg
        Stature (m) and body mass (kg).
    upper_arm_m, forearm_m
        Measured segment lengths by side (``{"right": ..., "left": ...}``), m.
    hand_m
        Wrist joint centre to the hand point the model ends at, by side, m (a marker
        set's hand point, e.g. a metacarpal marker); a side it lacks: de Leva's fingertip.
    """

    participant: str
    sex: str
    height_m: float
    mass_kg: float
    upper_arm_m: dict[str, float]
    forearm_m: dict[str, float]
    hand_m: dict[str, float] | None = None

    def __post_init__(self) -> None:
        if self.sex not in DE_LEVA:
            raise InputError("sex", self.sex, f"one of {', '.join(DE_LEVA)}")
        if not (0.5 < self.height_m < 2.5 and 10.0 < self.mass_kg < 300.0):
            raise InputError(
                "height_m/mass_kg", (self.height_m, self.mass_kg), "a human stature and mass"
            )
        for name in ("upper_arm_m", "forearm_m"):
            lengths = getattr(self, name)
            if set(lengths) != set(SIDES) or not all(0.1 < v < 0.6 for v in lengths.values()):
                raise InputError(name, lengths, "lengths in (0.1, 0.6) m for right and left")
        hand = self.hand_m or {}
        if not (set(hand) <= set(SIDES) and all(0.0 < v < 0.3 for v in hand.values())):
            raise InputError("hand_m", hand, "hand lengths in (0, 0.3) m by side")


def read_subjects(dataset_dir: str | Path) -> dict[str, Subject]:
    """Read ``subjects.csv`` of a UE-ADL folder: participant code -> :class:`Subject`.

    Raises
    ------
    DatabaseError
        If the folder or its ``subjects.csv`` is missing or a row is malformed.
    """
    path = Path(dataset_dir) / "subjects.csv"
    if not path.is_file():
        raise DatabaseError(f"{dataset_dir}: not a UE-ADL dataset folder (no subjects.csv)")
    return read_subjects_csv(path)


#: A participant code as it may name files: ``ADL001``.
_CODE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def read_subjects_csv(path: str | Path) -> dict[str, Subject]:
    """Read a subjects table in the layout of UE-ADL's ``subjects.csv``: code -> :class:`Subject`.

    Columns used: ``participant``, ``sex``, ``height_m``, ``mass_kg``,
    ``{left,right}_upper_arm_mm``, ``{left,right}_forearm_mm`` and, optional,
    ``{left,right}_hand_mm`` (wrist joint centre to the hand point; empty or absent: de Leva).

    Raises
    ------
    DatabaseError
        If the file is missing or a row is malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise DatabaseError(f"{path}: no such subjects CSV")
    try:
        return _read_subjects(path)
    except (UnicodeDecodeError, csv.Error) as error:
        raise DatabaseError(f"{path}: not a UTF-8 CSV table ({error})") from error


def _read_subjects(path: Path) -> dict[str, Subject]:
    """The rows of :func:`read_subjects_csv`'s ``path``."""
    subjects = {}
    with path.open(newline="", encoding="utf-8-sig") as f:
        for line, row in enumerate(csv.DictReader(f), start=2):
            code = row.get("participant")
            if not (isinstance(code, str) and _CODE.fullmatch(code) and ".." not in code):
                # the code names files and folders (models, trials): never a path of its own
                raise InputError(
                    f"{path}: line {line}, participant",
                    code,
                    "a participant code of letters, digits, '_', '-' or '.' (at most 64, no "
                    "'/', '..', NUL or control characters)",
                )
            try:
                subject = Subject(
                    participant=row["participant"],
                    sex=row["sex"],
                    height_m=float(row["height_m"]),
                    mass_kg=float(row["mass_kg"]),
                    upper_arm_m={s: float(row[f"{s}_upper_arm_mm"]) / 1000.0 for s in SIDES},
                    forearm_m={s: float(row[f"{s}_forearm_mm"]) / 1000.0 for s in SIDES},
                    hand_m={
                        s: float(row[f"{s}_hand_mm"]) / 1000.0
                        for s in SIDES
                        if (row.get(f"{s}_hand_mm") or "").strip()
                    }
                    or None,
                )
            except (KeyError, TypeError, ValueError) as error:
                raise DatabaseError(f"{path}: malformed row {row} ({error})") from error
            subjects[subject.participant] = subject
    return subjects


@dataclass(frozen=True)
class Segment:
    """Length and inertia of one rigid arm segment (lying along its link's x axis).

    Parameters
    ----------
    length_m
        Proximal to distal joint (or fingertip), m.
    mass_kg
        Mass, kg.
    com_m
        Centre of mass, from the proximal joint along the segment, m.
    inertia
        Principal moments about the centre of mass, (I_xx longitudinal, I_yy, I_zz), kg m^2.
    """

    length_m: float
    mass_kg: float
    com_m: float
    inertia: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not (self.length_m > 0.0 and self.mass_kg > 0.0 and 0.0 < self.com_m < self.length_m):
            raise InputError("segment", self, "positive length and mass, com inside")


def _segment(subject: Subject, name: str, length_m: float) -> Segment:
    """Segment ``name`` of ``subject`` from de Leva's proportions at ``length_m``."""
    mass_pct, com_pct, (r_sag, r_trans, r_long) = DE_LEVA[subject.sex][name]
    mass = subject.mass_kg * mass_pct / 100.0
    radii = (r_long, r_sag, r_trans)  # about x (along), y (flexion axis), z
    inertia = tuple(mass * (r / 100.0 * length_m) ** 2 for r in radii)
    return Segment(length_m, mass, com_pct / 100.0 * length_m, inertia)  # type: ignore[arg-type]


def arm_segments(subject: Subject, side: str) -> tuple[Segment, Segment, Segment]:
    """Upper arm, forearm and hand (to the fingertip) of one arm of ``subject``.

    Upper arm and forearm lengths are the measured ones; the hand length is de Leva's
    wrist-joint-centre-to-middle-fingertip length scaled by stature (187.9 mm of 1741 mm,
    male; 170.1 mm of 1735 mm, female), or the subject's ``hand_m`` of that side (the
    marker set's hand point) where given. Masses, centres of mass and radii of gyration are
    de Leva's proportions (:data:`DE_LEVA`) of body mass and segment length.
    """
    if side not in SIDES:
        raise InputError("side", side, f"one of {', '.join(SIDES)}")
    table = DE_LEVA[subject.sex]
    hand_m = (subject.hand_m or {}).get(
        side, subject.height_m * table["hand_mm"] / table["stature_mm"]
    )
    return (
        _segment(subject, "upper_arm", subject.upper_arm_m[side]),
        _segment(subject, "forearm", subject.forearm_m[side]),
        _segment(subject, "hand", hand_m),
    )


@dataclass(frozen=True, eq=False)
class BasePlacement:
    """Rigid placement of the shoulder joint in the base (arm) frame: p_base = R p + offset.

    Parameters
    ----------
    rotation
        Rotation matrix, shape (3, 3).
    offset
        Shoulder joint centre in the base frame, shape (3,), m.
    """

    rotation: np.ndarray
    offset: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation", _rotation_matrix("rotation", self.rotation))
        object.__setattr__(self, "offset", _vector("offset", self.offset))

    @classmethod
    def identity(cls) -> BasePlacement:
        """No rotation, shoulder joint at the base origin."""
        return cls(np.eye(3), np.zeros(3))

    def rpy(self) -> tuple[float, float, float]:
        """URDF roll, pitch, yaw (rad) of :attr:`rotation` (R = Rz(yaw) Ry(pitch) Rx(roll))."""
        return rpy(self.rotation)


def rpy(rotation: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (rad) of a rotation matrix (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    r = rotation
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if np.hypot(r[0, 0], r[1, 0]) < 1e-9:  # pitch = +-pi/2: roll and yaw share one axis
        return 0.0, pitch, float(np.arctan2(-r[0, 1], r[1, 1]))
    return float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0]))


def _rotation_matrix(name: str, value: object) -> np.ndarray:
    """``value`` as a proper 3x3 rotation matrix, or InputError naming ``name``."""
    rotation = np.array(value, dtype=float)
    if (
        rotation.shape != (3, 3)
        or not np.allclose(rotation @ rotation.T, np.eye(3))
        or np.linalg.det(rotation) < 0.0
    ):
        raise InputError(name, value, "a proper 3x3 rotation matrix")
    return rotation


def _vector(name: str, value: object) -> np.ndarray:
    """``value`` as a finite vector of shape (3,), or InputError naming ``name``."""
    vector = np.array(value, dtype=float).reshape(-1)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise InputError(name, value, "a finite vector of shape (3,)")
    return vector


#: Plausible range of a fitted segment length (shoulder-elbow, elbow-wrist, wrist-tip), m.
SEGMENT_RANGE_M = (0.05, 0.8)


@dataclass(frozen=True, eq=False)
class ArmGeometry:
    """The kinematic parameters of one arm model: a placement and three segment lengths.

    Every human model has the one joint convention of :mod:`primopt.human.convention`: the
    segments lie along their links' x axes and no joint frame carries a fixed rotation, so
    the same angles are the same posture on every model, scaled by its lengths. A joint's
    fixed origin is applied before its rotation (as in URDF): shoulder_calibration =
    ``placement``; the three shoulder joints at the shoulder joint centre; the elbow joint
    at ``upper_arm_m`` along x; pronation at the elbow; the wrist joint at ``forearm_m``
    along x; the fingertip at ``hand_m`` along x.

    Parameters
    ----------
    placement
        The shoulder joint centre and reference orientation in the base frame.
    upper_arm_m, forearm_m, hand_m
        Shoulder joint centre to elbow joint, elbow to wrist joint, wrist joint to
        fingertip, m (each within :data:`SEGMENT_RANGE_M`).
    """

    placement: BasePlacement
    upper_arm_m: float
    forearm_m: float
    hand_m: float

    def __post_init__(self) -> None:
        for name in ("upper_arm_m", "forearm_m", "hand_m"):
            length = getattr(self, name)
            if not (
                isinstance(length, int | float | np.floating)
                and SEGMENT_RANGE_M[0] < length < SEGMENT_RANGE_M[1]
            ):
                raise InputError(name, length, f"a segment length in {SEGMENT_RANGE_M} m")
            object.__setattr__(self, name, float(length))

    @classmethod
    def nominal(
        cls, subject: Subject, side: str, placement: BasePlacement | None = None
    ) -> ArmGeometry:
        """The measured chain of :func:`arm_segments` (tape lengths, de Leva's hand)."""
        upper, fore, hand = arm_segments(subject, side)
        return cls(
            placement or BasePlacement.identity(), upper.length_m, fore.length_m, hand.length_m
        )

    def lengths(self) -> tuple[float, float, float]:
        """Upper arm, forearm and hand (to the fingertip) lengths, m."""
        return self.upper_arm_m, self.forearm_m, self.hand_m


def fit_base_placement(model_points: np.ndarray, measured: np.ndarray) -> BasePlacement:
    """Least-squares rigid placement (Kabsch) taking ``model_points`` onto ``measured``.

    Parameters
    ----------
    model_points
        Fingertip positions of the unplaced chain (identity placement), shape (N, 3), m.
    measured
        The measured fingertip positions at the same samples, shape (N, 3), m.
    """
    a, b = np.asarray(model_points, dtype=float), np.asarray(measured, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape or a.shape[0] < 3:
        raise InputError("model_points/measured", (a.shape, b.shape), "equal shapes (N>=3, 3)")
    rotation, centre = (m[0] for m in cluster_motion(a, b[None]))
    return BasePlacement(rotation, centre - rotation @ a.mean(axis=0))


def anatomical_limits(side: str) -> np.ndarray:
    """The anatomical joint limits of one arm (:data:`ANATOMICAL_RANGES_DEG`), shape (6, 2), rad.

    Rows in chain order (:data:`JOINTS`), columns (lower, upper). The same for both sides:
    the convention is side-symmetric.
    """
    if side not in SIDES:
        raise InputError("side", side, f"one of {', '.join(SIDES)}")
    return np.radians([ANATOMICAL_RANGES_DEG[name] for name, _ in JOINTS])


def widened_limits(limits: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``limits`` (6, 2) rad widened to hold every recorded posture ``q`` (..., 6) rad.

    A person's own recordings are what their arm can do: a joint they moved beyond the
    literature range gets that range extended to the extreme they reached (and no further).
    """
    limits = np.array(limits, dtype=float)
    q = np.asarray(q, dtype=float).reshape(-1, len(JOINTS))
    if limits.shape != (len(JOINTS), 2) or not np.all(np.isfinite(q)):
        raise InputError("limits/q", (limits.shape, q.shape), "(6, 2) limits, finite (N, 6) q")
    if len(q):
        limits[:, 0] = np.minimum(limits[:, 0], q.min(axis=0))
        limits[:, 1] = np.maximum(limits[:, 1], q.max(axis=0))
    return limits


#: Slack of an independent limit check, rad: a solver meets its bounds to this.
LIMIT_SLACK_RAD = 1e-6


def urdf_limits(urdf: str | Path) -> np.ndarray:
    """The joint limits (n, 2) rad (lower, upper) of a URDF, read by pinocchio's own parser.

    Independent of :class:`primopt.arm.ArmModel`: what a check of an answer against the
    model's file uses.
    """
    model = pin.buildModelFromUrdf(str(urdf))
    return np.stack([model.lowerPositionLimit, model.upperPositionLimit], axis=1)


def outside_limits(q: np.ndarray, limits: np.ndarray, slack: float = LIMIT_SLACK_RAD) -> bool:
    """Whether a posture of ``q`` (J, n) rad leaves ``limits`` (n, 2) rad by over ``slack``."""
    q, limits = np.atleast_2d(np.asarray(q, dtype=float)), np.asarray(limits, dtype=float)
    return bool(((q < limits[:, 0] - slack) | (q > limits[:, 1] + slack)).any())


def subject_model(subject: Subject, side: str) -> str:
    """The URDF a new user gets for ``subject``'s arm (``primopt human-model``).

    From the subjects-table row only: stature, mass, sex and that side's upper-arm and
    forearm lengths (:func:`new_person`, the hand de Leva's), the identity placement and the
    anatomical limits; nothing of the person's recordings.
    """
    if side not in SIDES:
        raise InputError("side", side, f"one of {', '.join(SIDES)}")
    person = new_person(
        subject.height_m,
        subject.mass_kg,
        subject.sex,
        upper_arm_m=subject.upper_arm_m[side],
        forearm_m=subject.forearm_m[side],
        code=subject.participant,
    )
    return human_urdf(person, side, BasePlacement.identity())


def model_name(participant: str, side: str) -> str:
    """Name of a participant's arm model, e.g. ``human_ADL001_right``."""
    return f"human_{participant}_{side}"


def _attribute(text: str) -> str:
    """``text`` escaped for a double-quoted XML attribute (a code may hold ``"<&``)."""
    return escape(text, {'"': "&quot;"})


def _numbers(values: object) -> str:
    """URDF text of a vector (``repr`` of each float, space-separated)."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _inertial(segment: Segment) -> str:
    """URDF ``<inertial>`` of ``segment`` lying along its link's x axis (principal axes)."""
    ixx, iyy, izz = (repr(float(v)) for v in segment.inertia)
    return (
        f'<inertial><origin xyz="{segment.com_m!r} 0 0" rpy="0 0 0"/>'
        f'<mass value="{segment.mass_kg!r}"/>'
        f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def human_urdf(
    subject: Subject,
    side: str,
    geometry: BasePlacement | ArmGeometry,
    limits: np.ndarray | None = None,
) -> str:
    """URDF text of one arm of ``subject`` with ``geometry`` (a placement: the nominal chain).

    Links: ``arm_frame`` (base) -> fixed ``shoulder_calibration`` -> ``shoulder`` -> the six
    revolute joints of :data:`JOINTS` -> fixed ``fingertip`` (tip frame). Segment inertia:
    de Leva's proportions of the geometry's segment lengths (:func:`arm_segments`), the
    long axis along the segment. Joint limits: ``limits`` (6, 2) rad (lower, upper), by
    default the anatomical ranges (:func:`anatomical_limits`); reach queries keep every
    sample inside them, as for a robot.
    """
    if isinstance(geometry, BasePlacement):
        geometry = ArmGeometry.nominal(subject, side, geometry)
    if side not in SIDES:
        raise InputError("side", side, f"one of {', '.join(SIDES)}")
    limits = anatomical_limits(side) if limits is None else np.asarray(limits, dtype=float)
    if (
        limits.shape != (len(JOINTS), 2)
        or not np.all(np.isfinite(limits))
        or not np.all(limits[:, 0] < limits[:, 1])
    ):
        raise InputError("limits", limits, "(6, 2) finite joint limits (lower < upper), rad")
    names = ("upper_arm", "forearm", "hand")
    inertials = {
        name: _inertial(_segment(subject, name, length))
        for name, length in zip(names, geometry.lengths(), strict=True)
    }
    links = ["shoulder", "shoulder_h", "shoulder_f", "upper_arm", "elbow", "forearm", "hand"]
    zero = (0.0, 0.0, 0.0)
    origins = [
        zero,
        zero,
        zero,
        (geometry.upper_arm_m, 0.0, 0.0),
        zero,
        (geometry.forearm_m, 0.0, 0.0),
    ]
    placement = geometry.placement
    lines = [
        '<?xml version="1.0"?>',
        f'<robot name="{_attribute(model_name(subject.participant, side))}">',
        f"  <!-- primopt joint convention {JOINT_CONVENTION} (docs/mocap.md) -->",
        '  <link name="arm_frame"/>',
        *(f'  <link name="{link}">{inertials.get(link, "")}</link>' for link in links),
        f'  <link name="{TIP_FRAME}"/>',
        '  <joint name="shoulder_calibration" type="fixed">',
        '    <parent link="arm_frame"/><child link="shoulder"/>'
        f'<origin xyz="{_numbers(placement.offset)}" rpy="{_numbers(placement.rpy())}"/>',
        "  </joint>",
    ]
    for (name, axis), parent, child, xyz, (lower, upper) in zip(
        JOINTS, links[:-1], links[1:], origins, limits, strict=True
    ):
        lines += [
            f'  <joint name="{name}" type="revolute">',
            f'    <parent link="{parent}"/><child link="{child}"/>',
            f'    <origin xyz="{_numbers(xyz)}" rpy="0 0 0"/>'
            f'<axis xyz="{" ".join(map(str, axis))}"/>',
            f'    <limit lower="{float(lower)!r}" upper="{float(upper)!r}" effort="100"'
            ' velocity="0"/>',  # no velocity limit: people have none of a URDF's kind
            "  </joint>",
        ]
    lines += [
        f'  <joint name="{TIP_FRAME}_fixed" type="fixed">',
        f'    <parent link="hand"/><child link="{TIP_FRAME}"/>',
        f'    <origin xyz="{geometry.hand_m!r} 0 0" rpy="0 0 0"/>',
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(lines)


def write_human_urdf(
    subject: Subject,
    side: str,
    geometry: BasePlacement | ArmGeometry,
    folder: str | Path,
    limits: np.ndarray | None = None,
) -> tuple[Path, str]:
    """Write :func:`human_urdf` to ``folder/<model name>.urdf``; return (path, sha256 hex)."""
    text = human_urdf(subject, side, geometry, limits).encode()
    path = Path(folder) / f"{model_name(subject.participant, side)}.urdf"
    path.write_bytes(text)
    return path, hashlib.sha256(text).hexdigest()


def new_person(
    height_m: float,
    mass_kg: float,
    sex: str = "M",
    *,
    upper_arm_m: float | None = None,
    forearm_m: float | None = None,
    code: str = "new",
) -> Subject:
    """A person who was not recorded, from their stature, mass and (optionally) lengths.

    Lengths not given are de Leva's (:data:`DE_LEVA_LENGTHS_MM`) scaled by stature; the same
    on both sides. With :func:`human_urdf` and the identity placement, the model follows the
    importer's conventions (joints, axes, ``arm_frame`` base at the shoulder joint centre,
    ``fingertip`` tip, a left arm mirrored onto the right-arm convention).
    """
    if sex not in DE_LEVA:
        raise InputError("sex", sex, f"one of {', '.join(DE_LEVA)}")
    if not (isinstance(height_m, int | float) and 0.5 < height_m < 2.5):
        raise InputError("height", height_m, "a stature in (0.5, 2.5) m")
    table = DE_LEVA[sex]
    scale = height_m * 1000.0 / table["stature_mm"]
    upper = (
        DE_LEVA_LENGTHS_MM[sex]["upper_arm"] * scale / 1000 if upper_arm_m is None else upper_arm_m
    )
    fore = DE_LEVA_LENGTHS_MM[sex]["forearm"] * scale / 1000 if forearm_m is None else forearm_m
    return Subject(
        participant=code,
        sex=sex,
        height_m=float(height_m),
        mass_kg=float(mass_kg),
        upper_arm_m={side: float(upper) for side in SIDES},
        forearm_m={side: float(fore) for side in SIDES},
    )


def is_human_urdf(path: Path) -> bool:
    """Whether the URDF at ``path`` is a human arm model of this module (frames checked)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return False
    return f'<link name="{BASE_FRAME}"/>' in text and f'<link name="{TIP_FRAME}"/>' in text


def elbow_flexion_angle(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """The geometric elbow flexion of postures ``q`` (J, 6) or (6,) rad on a human arm, rad.

    The signed angle from the upper arm (shoulder joint centre -> elbow joint) to the forearm
    (elbow joint -> wrist joint) about the elbow joint's flexion axis, by pinocchio's forward
    kinematics of the model: 0 with the arm straight, positive flexed, negative
    hyperextended. In the one joint convention (every human model,
    :mod:`primopt.human.convention`) it is the elbow angle q3 itself: an independent check.
    """
    names = [name for name, _ in JOINTS]
    ids = [arm.model.getJointId(names[i]) for i in (0, 3, 5)]
    axis = np.array(dict(JOINTS)["elbow_flexion"])
    postures = np.atleast_2d(np.asarray(q, dtype=float))
    angles = []
    for posture in postures:
        pin.forwardKinematics(arm.model, arm.data, posture)
        shoulder, elbow, wrist = (arm.data.oMi[i] for i in ids)
        upper = elbow.translation - shoulder.translation
        fore = wrist.translation - elbow.translation
        flexion_axis = elbow.rotation @ axis
        angles.append(np.arctan2(np.cross(upper, fore) @ flexion_axis, upper @ fore))
    angles = np.array(angles)
    return angles if np.ndim(q) > 1 else angles[0]


def human_arm(urdf: str | Path, name: str | None = None) -> ArmModel:
    """The arm model of a participant's URDF (:func:`human_urdf`), positions in the arm frame.

    Raises
    ------
    DatabaseError
        If the chain is not in the one joint convention (:mod:`primopt.human.convention`):
        a model written before it, with fitted elbow and wrist frame rotations.
    """
    arm = ArmModel(urdf, TIP_FRAME, base_frame=BASE_FRAME, name=name)
    arm.velocity_limit = np.full(arm.n, np.inf)  # older models carried a placeholder 10 rad/s
    errors = convention_errors(arm.model, TIP_FRAME)
    if errors:
        raise DatabaseError(
            f"{urdf}: not in the joint convention {JOINT_CONVENTION!r} of human models "
            f"({errors[0]}): make it again (primopt import-mocap, primopt human-model)"
        )
    return arm
