"""Logging primopt files into a Rerun recording: databases, primitives and reach results.

Every movement is logged under ``/movement/{index}`` (the plan index of a database
movement, the position of a reach result in its file): the arm (:mod:`primopt.viz.robot`),
the hand path, the minimum-jerk reference, the target, one scalar series per joint and the
hand speed, on the timelines ``time`` (a duration, s) and ``sample`` (a sequence, the sample
number j); a standing robot's balance too (:mod:`primopt.viz.balance`). The entity tree is
documented in ``docs/rerun.md``.

Uses h5py/numpy, the primopt readers, and rerun imported inside the functions.
May use: numpy, rerun, :mod:`primopt.arm`, :mod:`primopt.database`, :mod:`primopt.errors`,
:mod:`primopt.files`,
:mod:`primopt.human.model`, :mod:`primopt.metrics`, :mod:`primopt.primitives`,
:mod:`primopt.recorded`, :mod:`primopt.balance.check`, :mod:`primopt.viz.style`,
:mod:`primopt.viz.entities`, :mod:`primopt.viz.robot`, :mod:`primopt.viz.balance`.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from primopt.errors import DatabaseError, InputError, PrimoptError
from primopt.files import REACH_KEYS as _REACH_KEYS
from primopt.files import check_indices, is_in_memory, models_folder, reach_results
from primopt.files import read_reach_results as read_reach_results
from primopt.viz import style
from primopt.viz.entities import part as _part
from primopt.viz.entities import time_columns
from primopt.viz.robot import log_arm, log_hand, log_obstacles, log_urdf_frames

if TYPE_CHECKING:
    import rerun as rr

    from primopt.arm import ArmModel
    from primopt.database import Database
    from primopt.viz.balance import BalancePaths

#: A balanced movement's JSON keys (m, :meth:`primopt.balance.check.BalanceReport.to_dict`).
BALANCE_KEYS = ("balance_margin_m", "com_margin_m", "zmp_margin_m")


@dataclass
class MovementData:
    """One movement to log: a database record or a reach result, with what draws it.

    ``t`` (J,) s from 0; ``q`` (J, n) rad; ``hand`` and ``reference`` (J, 3) m in the arm's
    base frame; ``target`` (3,) m; ``arm`` draws the robot (None: not drawn, with a note).
    """

    index: int
    t: np.ndarray
    q: np.ndarray
    hand: np.ndarray
    reference: np.ndarray
    target: np.ndarray
    arm: ArmModel | None
    joint_names: list[str]
    info: dict[str, object]
    notes: list[str] = field(default_factory=list)
    #: A reach result's primitive coefficients alpha (K,), rad per unit (None: not a reach).
    coefficients: np.ndarray | None = None
    #: Its title in the views: ``movement 3``, or a reach result's ``result 0 (K = 8): ...``.
    title: str = ""
    #: The balance margin its robot was asked to keep, m (None: none recorded).
    balance_margin: float | None = None

    @property
    def name(self) -> str:
        """How the views call the movement (its title, else ``movement {index}``)."""
        return self.title or f"movement {self.index}"

    @property
    def q0(self) -> np.ndarray:
        """Start posture (n,), rad."""
        return self.q[0]

    @property
    def status(self) -> str:
        """Status of the movement (the solver's or the reach query's)."""
        return str(self.info.get("status"))


def _speed(hand: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Hand speed |d hand / dt| of a (J, 3) path, m/s."""
    if len(t) < 2:
        return np.zeros(len(t))
    return np.linalg.norm(np.gradient(hand, t, axis=0), axis=1)


def _warn(note: str) -> None:
    warnings.warn(note, RuntimeWarning, stacklevel=3)


def info_text(title: str, items: Mapping[str, object], notes: Sequence[str]) -> str:
    """A markdown document: a title, ``- **key**: value`` lines and the notes as quotes."""
    lines = [f"# {title}", ""]
    for key, value in items.items():
        if isinstance(value, np.ndarray):
            value = np.array2string(value, precision=4, separator=", ")
        elif isinstance(value, float):
            value = f"{value:.6g}"
        lines.append(f"- **{key}**: {value}")
    lines += ["", *(f"> {note}" for note in notes)] if notes else []
    return "\n".join(lines) + "\n"


def log_movement(
    rec: rr.RecordingStream,
    m: MovementData,
    *,
    rgb: style.Rgb = style.PALETTE[0],
    root: str = "/movement",
    label: str = "movement",
    urdf: bool = True,
    axes: bool = False,
    faded: bool = False,
    compared: bool = False,
) -> BalancePaths | None:
    """Log movement ``m`` under ``{root}/{m.index}`` in colour ``rgb``.

    ``label`` starts the series names (``movement 3 hand speed (m/s)``); ``urdf`` also
    animates the URDF frame tree, ``axes`` draws its link axes; ``faded`` draws the arm
    see-through (not the one to follow); ``compared``: the joint curves are light tints of
    the joint hues, drawn thinner (a movement compared with another). A movement whose
    robot stands (:func:`stands`) also gets its balance (:mod:`primopt.viz.balance`), a
    compared one not. Returns the balance logged (None: none).
    """
    import rerun as rr

    base = f"{root}/{m.index}"
    times = time_columns(m.t)
    samples = len(m.t)
    notes = list(m.notes)
    arm = m.arm
    balance_info: dict[str, object] = {}
    paths = None
    if arm is not None and arm.n != m.q.shape[1]:
        notes.append(f"the arm model {arm.name} has {arm.n} joints, the movement {m.q.shape[1]}")
        arm = None
    if arm is not None:
        log_arm(rec, f"{base}/arm", arm, m.q, times, rgb, faded=faded, notes=notes)
        if urdf:
            prefix = f"{root.strip('/').replace('/', '_')}{m.index}/"
            note = log_urdf_frames(rec, base, prefix, arm, m.q, times, axes=axes)
            if note:
                notes.append(note)
        if not compared:  # the compared movement's balance is its own file's to show
            standing_notes, balance_info, paths = _log_standing(rec, base, m, arm, times, label)
            notes += standing_notes
    elif notes:
        notes[-1] += "; the arm is not drawn"
    else:
        notes.append("no arm model: the arm is not drawn")
    log_hand(rec, f"{base}/hand/position", m.hand, times, rgb)
    rec.log(
        f"{base}/hand/path",
        rr.LineStrips3D([m.hand], colors=[rgb], radii=style.PATH_RADIUS_M),
        static=True,
    )
    rec.log(
        f"{base}/hand/reference",
        rr.LineStrips3D([m.reference], colors=[style.REFERENCE], radii=style.REFERENCE_RADIUS_M),
        static=True,
    )
    rec.log(
        f"{base}/target",
        rr.Points3D([m.target], colors=[rgb], radii=style.TARGET_RADIUS_M),
        static=True,
    )
    width = style.LINE_WIDTH / 2 if compared else style.LINE_WIDTH
    hues = [style.joint_colour(h) for h in range(len(m.joint_names))]
    hues = [style.tint(hue) for hue in hues] if compared else hues
    for h, name in enumerate(m.joint_names):
        entity = f"{base}/joints/{_part(name)}"
        line = rr.SeriesLines(names=f"{label} {m.index} {name} (rad)", colors=[hues[h]])
        rec.log(entity, line, static=True)
        rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=m.q[:, h]))
    # the same angles as one entity of n series: a plot's legend lists them in chain order
    suffix = f" ({label} {m.index})" if compared else ""
    rec.log(
        f"{base}/joint_angles",
        rr.SeriesLines(
            names=[f"{h + 1} {name}{suffix}" for h, name in enumerate(m.joint_names)],
            colors=hues,
            widths=[width] * len(hues),
        ),
        static=True,
    )
    rec.send_columns(
        f"{base}/joint_angles",
        indexes=times,
        columns=rr.Scalars.columns(scalars=m.q.reshape(-1)).partition(
            np.full(samples, m.q.shape[1])
        ),
    )
    for entity, values, what, line in (
        (f"{base}/hand/speed", _speed(m.hand, m.t), "hand speed", rgb),
        (f"{base}/hand/reference_speed", _speed(m.reference, m.t), "min-jerk speed", None),
    ):
        colour = line if line is not None else style.REFERENCE
        rec.log(
            entity,
            rr.SeriesLines(names=f"{label} {m.index} {what} (m/s)", colors=[colour], widths=width),
            static=True,
        )
        rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values))
    error_mm = 1e3 * np.linalg.norm(m.hand - m.reference, axis=1)
    rec.log(
        f"{base}/hand/path_error_mm",
        rr.SeriesLines(names=f"{label} {m.index} path error (mm)", colors=[rgb], widths=width),
        static=True,
    )
    rec.send_columns(
        f"{base}/hand/path_error_mm", indexes=times, columns=rr.Scalars.columns(scalars=error_mm)
    )
    if m.coefficients is not None:
        log_coefficients(rec, f"{base}/coefficients", m.coefficients, rgb)
    for note in notes:
        _warn(f"{label} {m.index}: {note}")
    text = info_text(m.title or f"{label} {m.index}", m.info | balance_info, notes)
    rec.log(f"{base}/info", rr.TextDocument(text, media_type="text/markdown"), static=True)
    return paths


def stands(m: MovementData, arm: ArmModel) -> bool:
    """Whether movement ``m``'s balance is drawn: it records a margin, or it stands.

    It stands when its arm is a whole body's chain (``--chain torso+arm``,
    :func:`primopt.viz.balance.whole_body`).
    """
    from primopt.viz.balance import whole_body

    return m.balance_margin is not None or whole_body(arm)


def _log_standing(
    rec: rr.RecordingStream,
    base: str,
    m: MovementData,
    arm: ArmModel,
    times: list[Any],
    label: str,
) -> tuple[list[str], dict[str, object], BalancePaths | None]:
    """Log the balance of ``m`` (:func:`primopt.viz.balance.log_balance`) if it stands.

    Returns notes, info lines and the paths logged (None: not drawn). The info lines: the
    smallest CoM and ZMP margins drawn (m), beside the ones it records; the notes say why
    the balance is not drawn, or that a recorded margin is not the one drawn (more than
    :data:`primopt.balance.check.MARGIN_TOL_M` apart).
    """
    from primopt.balance.check import MARGIN_TOL_M
    from primopt.errors import ModelError
    from primopt.viz.balance import log_balance, standing

    if not stands(m, arm):
        return [], {}, None
    try:
        stand = standing(arm)
    except ModelError as error:  # no feet: a note only where a balance was asked
        notes = [] if m.balance_margin is None else [f"balance not drawn ({error})"]
        return notes, {}, None
    paths = log_balance(rec, base, stand, m.t, m.q, times, m.balance_margin, f"{label} {m.index}")
    notes, info = [], {}
    drawn = {"com_margin_m": paths.com_margin, "zmp_margin_m": paths.zmp_margin}
    for key, values in drawn.items():
        if values is None:
            notes.append(f"{key}: not drawn below 3 samples")
            continue
        lowest = float(np.min(values))
        info[f"drawn {key}"] = lowest
        recorded = m.info.get(key)
        if isinstance(recorded, int | float) and abs(recorded - lowest) > MARGIN_TOL_M:
            notes.append(f"the drawn {key} {lowest:.6g} is not the recorded {recorded:.6g}")
    return notes, info, paths


def log_coefficients(
    rec: rr.RecordingStream, entity: str, alpha: np.ndarray, rgb: style.Rgb
) -> None:
    """The K coefficients ``alpha`` (K,) of a reach result as a static bar chart over k = 1..K.

    Bar k is centred on k (Rerun draws a bar from its abscissa on: ``k - 0.5``).
    """
    import rerun as rr

    alpha = np.asarray(alpha, dtype=float).reshape(-1)
    k = np.arange(1, len(alpha) + 1, dtype=float)
    rec.log(entity, rr.BarChart(alpha, abscissa=k - 0.5, color=rgb), static=True)


# ------------------------------------------------------------------------------- databases
def _arm_finder(db: Database, db_path: Path) -> Any:
    """Return ``arm(k) -> (ArmModel | None, notes)`` for record ``k`` of ``db``.

    A tampered arm is refused before anything is logged (:class:`DatabaseError` naming the
    file and the field): a models folder whose URDFs are not the hashes the database records
    (:func:`primopt.files.check_models_folder`), an embedded arm whose text is not its hash
    or the file's ``model_sha256`` (:func:`primopt.files.recorded_arm`). A missing models
    folder is a note: the movements are drawn without an arm.
    """
    from primopt.files import check_models_folder, recorded_arm

    cache: dict[str, tuple[ArmModel | None, list[str]]] = {}
    if db.attrs.get("source") == "recorded":
        check_models_folder(db, db_path)
    else:
        try:
            cache[str(db_path)] = (recorded_arm(db, str(db_path)), [])
        except (PrimoptError, OSError, RuntimeError, ValueError) as error:
            if isinstance(error, DatabaseError) or isinstance(db.params.get("arm"), dict):
                raise  # tampered or broken: an embedded arm is refused, not drawn without
            # a file from before the arm travelled with the data, naming a model not found
            cache[str(db_path)] = (None, [f"arm model {db_path} could not be loaded ({error})"])

    def load(key: str, make: Any) -> tuple[ArmModel | None, list[str]]:
        if key not in cache:
            try:
                cache[key] = (make(), [])
            except (PrimoptError, OSError, RuntimeError, ValueError) as error:
                cache[key] = (None, [f"arm model {key} could not be loaded ({error})"])
        return cache[key]

    if db.attrs.get("source") == "recorded":
        from primopt.human.model import human_arm

        folder = models_folder(db, db_path)
        names = db.labels.get("model_name")

        def recorded(k: int) -> tuple[ArmModel | None, list[str]]:
            if names is None:
                return None, ["no model_name label: the per-movement arm model is unknown"]
            name = str(names[k])
            urdf = folder / f"{name}.urdf"
            arm, notes = load(str(urdf), lambda: human_arm(urdf, name))
            return arm, notes

        return recorded

    def synthesized(k: int) -> tuple[ArmModel | None, list[str]]:
        return cache[str(db_path)]

    return synthesized


def database_movements(
    db_path: str | os.PathLike[str], movements: list[int] | None = None
) -> list[MovementData]:
    """The movements of a database (plan indices ``movements``, default all stored) to log.

    The reference is ``metrics.min_jerk(hand[0], target, (t - t0) / (T - t0))``; the arm model
    is found as documented in ``docs/rerun.md`` (a note says why when it is not).

    Raises DatabaseError if the file is not a readable primopt database or holds no movement,
    InputError if ``movements`` is empty or names a movement that is not stored.
    """
    from primopt.database import read_database
    from primopt.metrics import min_jerk

    path = Path(db_path)
    db = read_database(path)
    if db.movements == 0:
        raise DatabaseError(f"{path}: holds no movement yet: nothing to show")
    stored = db.index.tolist()
    chosen = stored if movements is None else check_indices("movements", movements, stored)
    record = {int(i): k for k, i in enumerate(stored)}
    arm_of = _arm_finder(db, path)
    recorded_arm = db.params.get("arm") if isinstance(db.params.get("arm"), dict) else {}
    fallback = recorded_arm.get("joints_resolved") or db.params.get("joints")
    margin = _margin(db.params.get("balance_margin_m"))
    out = []
    for i in chosen:
        k = record[i]
        arm, notes = arm_of(k)
        t = np.asarray(db.t[k], dtype=float)
        hand = db.hand[k].T
        span = t[-1] - t[0]
        tau = np.clip((t - t[0]) / span, 0.0, 1.0) if span > 0 else np.zeros_like(t)
        reference = min_jerk(hand[0], db.target[k], tau)
        n = db.q.shape[1]
        if arm is not None and arm.n == n:
            names = arm.joint_names
        elif isinstance(fallback, list) and len(fallback) == n:
            names = [str(x) for x in fallback]
        else:
            names = [f"joint_{h}" for h in range(n)]
        info: dict[str, object] = {
            "file": str(path),
            "source": db.attrs.get("source"),
            "model": arm.name if arm is not None else db.attrs.get("model_name"),
            "plan index": i,
            "status": str(db.status[k]),
            "converged": bool(db.converged[k]),
            "duration (s)": float(db.duration[k]),
            "q0 (rad)": db.q0[k],
            "target (m)": db.target[k],
            "final error (m)": float(db.final_error_m[k]),
            "cost": float(db.cost[k]),
            **({} if margin is None else {"balance_margin_m": margin}),
        }
        info |= {f"label {key}": values[k] for key, values in db.labels.items()}
        out.append(
            MovementData(
                index=i,
                t=t,
                q=db.q[k].T,
                hand=hand,
                reference=reference,
                target=db.target[k],
                arm=arm,
                joint_names=names,
                info=info,
                notes=notes,
                balance_margin=margin,
            )
        )
    return out


def _margin(value: object) -> float | None:
    """A recorded balance margin (m) as a float, None if absent or not a finite number."""
    if isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value):
        return float(value)
    return None


def log_database(
    db_path: str | os.PathLike[str],
    rec: rr.RecordingStream,
    *,
    movements: list[int] | None = None,
    urdf: bool = True,
    axes: bool = False,
) -> list[int]:
    """Log the movements of a database under ``/movement/{plan index}``, one colour each.

    Parameters
    ----------
    db_path
        A primopt database (:func:`primopt.database.read_database`).
    rec
        The recording to log into.
    movements
        Plan indices of the movements to log (default: every stored movement).
    urdf
        Also animate the URDF frame tree (Rerun's URDF support) when it loads.
    axes
        Draw the axes of the URDF link frames.

    Returns
    -------
    list[int]
        The plan indices logged.

    Raises
    ------
    DatabaseError
        If the file is not a readable primopt database or holds no movement.
    InputError
        If ``movements`` is empty or names a movement that is not stored.
    """
    items = database_movements(db_path, movements)
    for position, m in enumerate(items):
        rgb = style.colour(position)
        log_movement(rec, m, rgb=rgb, urdf=urdf, axes=axes, faded=position > 0)
    return [m.index for m in items]


# ------------------------------------------------------------------------------- primitives
def _primitive_joint_names(sources: list[dict[str, object]], n: int) -> list[str]:
    """Joint names of primitives whose sources all used one known model, else ``joint_h``."""
    from primopt.arm import BUNDLED, ArmModel
    from primopt.recorded import JOINTS

    models = {str(s.get("model_name")) for s in sources}
    names: list[str] = []
    if len(models) == 1:
        (model,) = models
        if model in BUNDLED:
            try:
                names = ArmModel.bundled(model).joint_names
            except PrimoptError:
                names = []
        elif model.startswith("human"):
            names = [name for name, _ in JOINTS]
    return names if len(names) == n else [f"joint_{h}" for h in range(n)]


def log_joint_key(rec: rr.RecordingStream, entity: str, names: Sequence[str]) -> None:
    """The joint colours as a key beside the plots: one labelled dot per joint, chain order.

    A static ``Points2D`` on ``entity`` (two columns, the joint hues of
    :func:`style.joint_colour`, labels ``1 R_SHOULDER_P`` ...): a legend kept off the data.
    """
    import rerun as rr

    n = len(names)
    rows = int(np.ceil(n / 2))
    h = np.arange(n)
    key = np.column_stack([20.0 + 160.0 * (h // rows), 20.0 + 30.0 * (h % rows)])
    rec.log(
        entity,
        rr.Points2D(
            key,
            radii=7.0,
            colors=[style.joint_colour(j) for j in range(n)],
            labels=[f"{j + 1} {name}" for j, name in enumerate(names)],
            show_labels=True,
        ),
        static=True,
    )


def log_primitives(
    p_path: str | os.PathLike[str],
    rec: rr.RecordingStream,
    *,
    primitives: list[int] | None = None,
) -> list[int]:
    """Log primitives as curves: ``/primitives/{k}/{joint}`` over the movement time.

    Primitive k (0-based, ``phi[k]``) is logged as one scalar series per joint on the
    timelines ``time`` (tau * duration_s, s) and ``sample`` (j); the mean displacement of a
    centred set under ``/primitives/mean/{joint}``; VAF(K) and RMSE(K) under
    ``/primitives/vaf`` and ``/primitives/rmse_rad`` on the timeline ``K`` (sequence 1..k_max),
    and as static bar charts over K (``/primitives/by_k/vaf``, ``/primitives/by_k/rmse_rad``:
    a time-series view only plots against the timeline of the time panel, ``time`` here).
    Joint h has the colour ``style.PALETTE[h]`` in every primitive's plot.

    Returns the primitive indices logged. Raises DatabaseError for a file that is not a
    primitives file, InputError for an empty or out-of-range ``primitives`` selection.
    """
    import rerun as rr

    from primopt.primitives import load_primitives

    path = Path(p_path)
    p = load_primitives(path)
    k_max, n, samples = p.phi.shape
    chosen = (
        list(range(k_max))
        if primitives is None
        else check_indices("primitives", primitives, range(k_max))
    )
    names = _primitive_joint_names(p.sources, n)
    t = np.linspace(0.0, p.duration_s, samples)
    times = time_columns(t)
    curves = [(f"/primitives/{k}", f"phi{k}", p.phi[k]) for k in chosen]
    if p.centered:
        curves.append(("/primitives/mean", "mean", p.mean))
    for root, label, values in curves:
        for h, name in enumerate(names):
            entity = f"{root}/{_part(name)}"
            line = rr.SeriesLines(names=f"{label} {name}", colors=[style.joint_colour(h)])
            rec.log(entity, line, static=True)
            rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values[h]))
    log_joint_key(rec, "/primitives/joint_key", names)
    ks = [rr.TimeColumn("K", sequence=np.arange(1, k_max + 1))]
    for entity, values in (("/primitives/vaf", p.vaf), ("/primitives/rmse_rad", p.rmse_rad)):
        rec.log(entity, rr.SeriesLines(names=entity.rsplit("/", 1)[1]), static=True)
        rec.send_columns(entity, indexes=ks, columns=rr.Scalars.columns(scalars=values))
    k_axis = np.arange(1, k_max + 1, dtype=float)
    vaf_pct = 100 * np.asarray(p.vaf, dtype=float)
    # zoomed to where VAF changes: from K = 2 on (K = 1, far below, is clipped and labelled)
    low = min(float(np.floor(np.nanmin(vaf_pct[1:] if k_max > 2 else vaf_pct))) - 1.0, 99.0)
    log_line_chart(
        rec,
        "/primitives/by_k/vaf_chart",
        k_axis,
        vaf_pct,
        (low, 100.0),
        "VAF (%)",
        style.PALETTE[2],
    )
    rmse = np.asarray(p.rmse_rad, dtype=float)
    log_line_chart(
        rec,
        "/primitives/by_k/rmse_chart",
        k_axis,
        rmse,
        (0.0, float(np.nanmax(rmse)) * 1.05 or 1.0),
        "RMSE (rad)",
        style.PALETTE[1],
    )
    for entity, values, rgb in (
        ("/primitives/by_k/vaf", p.vaf, style.PALETTE[2]),
        ("/primitives/by_k/rmse_rad", p.rmse_rad, style.PALETTE[1]),
    ):
        bars = rr.BarChart(np.asarray(values, dtype=float), abscissa=k_axis, color=rgb)
        rec.log(entity, bars, static=True)
    info = {
        "file": str(path),
        "k_max": k_max,
        "samples": samples,
        "duration (s)": p.duration_s,
        "centered": p.centered,
        "per_joint": p.per_joint,
        "model_sha256": p.model_sha256,
        "sources": ", ".join(f"{s.get('path')} ({s.get('movements')})" for s in p.sources),
    }
    text = info_text("primitives", info, [])
    rec.log("/primitives/info", rr.TextDocument(text, media_type="text/markdown"), static=True)
    return chosen


def _ticks(low: float, high: float, count: int = 5) -> np.ndarray:
    """About ``count`` round tick values from ``low`` to ``high``."""
    raw = (high - low) / max(count, 1)
    step = 10 ** np.floor(np.log10(raw)) if raw > 0 else 1.0
    for factor in (1, 2, 2.5, 5, 10):
        if raw <= factor * step:
            step *= factor
            break
    return np.arange(np.ceil(low / step) * step, high + 1e-9 * step, step)


def log_line_chart(
    rec: rr.RecordingStream,
    entity: str,
    x: np.ndarray,
    y: np.ndarray,
    y_range: tuple[float, float],
    y_label: str,
    rgb: style.Rgb,
) -> None:
    """A static line chart of ``y`` against integer ``x`` (K) in a 2D view, under ``entity``.

    Rerun's time-series views plot against the time panel's timeline only, so a function of
    K beside curves over time is drawn as 2D lines: ``{entity}/line`` (the curve and a marker
    per x), ``{entity}/axes`` (the frame and grid), ``{entity}/ticks`` (tick labels: every
    integer x, round y values), in view units (:data:`style.CHART_WIDTH` by
    :data:`style.CHART_HEIGHT`, y up on the screen). Values below ``y_range`` are drawn at
    its bottom, their values given in the y axis title.
    """
    import rerun as rr

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    low, high = y_range
    x0, x1 = float(x.min()), float(max(x.max(), x.min() + 1))

    def at(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        u = style.CHART_MARGIN + (xs - x0) / (x1 - x0) * style.CHART_WIDTH
        v = style.CHART_MARGIN + (high - np.clip(ys, low, high)) / (high - low) * style.CHART_HEIGHT
        return np.column_stack([u, v])

    inside = y >= low
    path_x, path_y = [], []  # the curve cut where it leaves the plot below
    for j in range(len(x)):
        if j > 0 and inside[j] != inside[j - 1]:
            f = (low - y[j - 1]) / (y[j] - y[j - 1])
            path_x.append(x[j - 1] + f * (x[j] - x[j - 1]))
            path_y.append(low)
        if inside[j]:
            path_x.append(x[j])
            path_y.append(y[j])
    curve = at(np.array(path_x), np.array(path_y))
    rec.log(f"{entity}/line", rr.LineStrips2D([curve], colors=[rgb], radii=2.0), static=True)
    markers = rr.Points2D(at(x[inside], y[inside]), colors=[rgb], radii=4.0)
    rec.log(f"{entity}/line/markers", markers, static=True)
    below_range = [f"{v:.4g} at K = {k:g}" for k, v in zip(x, y, strict=True) if v < low]
    if below_range:
        y_label += f" (below the plot: {', '.join(below_range)})"
    y_ticks = _ticks(low, high)
    left, right = style.CHART_MARGIN, style.CHART_MARGIN + style.CHART_WIDTH
    grid = [at(np.array([x0, x1]), np.array([v, v])) for v in y_ticks]
    frame = at(np.array([x0, x0, x1]), np.array([high, low, low]))
    rec.log(
        f"{entity}/axes",
        rr.LineStrips2D([frame, *grid], colors=[(150, 150, 150)] + [(70, 70, 70)] * len(grid)),
        static=True,
    )
    step = max(1, int(np.ceil(len(x) / 15)))
    x_ticks = x[::step]
    below = at(x_ticks, np.full(len(x_ticks), low)) + [0.0, 16.0]
    beside = at(np.full(len(y_ticks), x0), y_ticks) - [34.0, 10.0]
    labels = [f"{v:g}" for v in x_ticks] + [f"{v:.4g}" for v in y_ticks]
    titles = np.array(
        [[right + 30.0, style.CHART_MARGIN + style.CHART_HEIGHT + 16.0], [left + 200.0, 20.0]]
    )
    rec.log(
        f"{entity}/ticks",
        rr.Points2D(
            np.vstack([below, beside, titles]),
            radii=0.1,
            colors=[(200, 200, 200)],
            labels=[*labels, "K", y_label],
            show_labels=True,
        ),
        static=True,
    )


# ------------------------------------------------------------------------------- reach results
def _reach_arrays(result: Mapping[str, Any], where: str) -> tuple[np.ndarray, ...]:
    """Return q (J, n), hand (J, 3) and reference (J, 3) of a reach result, checked."""
    arrays = []
    for key in _REACH_KEYS:
        try:
            arr = np.array(result[key], dtype=float)
        except (KeyError, TypeError, ValueError) as error:
            raise InputError(f"{where}.{key}", result.get(key), "an array of numbers") from error
        arrays.append(arr)
    q, hand, reference = arrays
    if q.ndim != 2 or len(q) < 2:
        raise InputError(f"{where}.q", q.shape, "shape (J, n) with J >= 2")
    for key, arr in (("hand", hand), ("reference", reference)):
        if arr.shape != (len(q), 3):
            raise InputError(f"{where}.{key}", arr.shape, f"shape ({len(q)}, 3) like q")
    return q, hand, reference


def _recorded(result: Mapping[str, Any], key: str, fallback: np.ndarray) -> np.ndarray:
    """The query's ``q0`` or ``target`` a result records, else ``fallback`` (older results)."""
    try:
        value = np.array(result[key], dtype=float)
    except (KeyError, TypeError, ValueError):
        return fallback
    return value if value.shape == fallback.shape and np.all(np.isfinite(value)) else fallback


def reach_movements(
    result: Mapping[str, Any] | Sequence[Mapping[str, Any]] | str | os.PathLike[str],
    arm: ArmModel | None,
    *,
    index: int = 0,
    results: list[int] | None = None,
    source: str | None = None,
) -> list[MovementData]:
    """Reach results (a ``ReachResult.to_dict()`` dict, a list of them or a JSON file) to log.

    A dict becomes movement ``index``; the results of a list or a file keep their position
    (``results`` selects some). The time is ``linspace(0, duration, J)`` s with the result's
    ``duration`` (1 s if absent); the target is the last point of the minimum-jerk
    ``reference``. ``arm`` draws the arm (None: not drawn). ``source`` names the results in
    their info document (default: the file, or ``(in memory)``).
    """
    if isinstance(result, Mapping) or hasattr(result, "to_dict"):
        pairs = [(int(index), reach_results(result)[0])]
    else:
        items = reach_results(result)
        chosen = (
            list(range(len(items)))
            if results is None
            else check_indices("results", results, range(len(items)))
        )
        pairs = [(i, items[i]) for i in chosen]
    if source is None:
        source = "(in memory)" if is_in_memory(result) else str(result)
    out = []
    for i, item in pairs:
        q, hand, reference = _reach_arrays(item, f"result[{i}]")
        duration = item.get("duration")
        duration = float(duration) if isinstance(duration, int | float) and duration > 0 else 1.0
        info = {
            "file": source,
            "result": i,
            "status": item.get("status"),
            "solver status": item.get("solver_status"),
            "K": item.get("k"),
            "duration (s)": duration,
            "q0 (rad)": _recorded(item, "q0", q[0]),
            "target (m)": _recorded(item, "target", reference[-1]),
            "final error (m)": item.get("final_error_m"),
            "max path error (m)": item.get("max_path_error_m"),
            "joint limit margin (rad)": item.get("joint_limit_margin_rad"),
            "solver": item.get("solver"),
            **{k: item[k] for k in BALANCE_KEYS if k in item},
            **_likeness_info(item.get("likeness")),
        }
        names = arm.joint_names if arm is not None else [f"joint_{h}" for h in range(q.shape[1])]
        if len(names) != q.shape[1]:
            names = [f"joint_{h}" for h in range(q.shape[1])]
        target = _recorded(item, "target", reference[-1])
        alpha = _coefficients(item.get("alpha"))
        out.append(
            MovementData(
                index=i,
                t=np.linspace(0.0, duration, len(q)),
                q=q,
                hand=hand,
                reference=reference,
                target=target,
                arm=arm,
                joint_names=list(names),
                info=info,
                coefficients=alpha,
                title=reach_title(i, item.get("k"), target),
                balance_margin=_margin(item.get("balance_margin_m")),
            )
        )
    return out


def reach_title(i: int, k: object, target: np.ndarray) -> str:
    """A reach result's title: ``result 0 (K = 8): to 0.300, -0.100, -0.200 m`` (its task)."""
    where = ", ".join(f"{v:.3f}" for v in np.asarray(target, dtype=float))
    k_part = f" (K = {k})" if isinstance(k, int) and not isinstance(k, bool) else ""
    return f"result {i}{k_part}: to {where} m"


def _coefficients(alpha: object) -> np.ndarray | None:
    """A result's ``alpha`` as a finite (K,) array, or None (absent or not numbers)."""
    try:
        values = np.asarray(alpha, dtype=float)
    except (TypeError, ValueError):
        return None
    if values.ndim != 1 or len(values) == 0 or not np.all(np.isfinite(values)):
        return None
    return values


def _likeness_info(likeness: object) -> dict[str, str]:
    """A reach answer's likeness report as info lines: each measure, its range, the verdict."""
    if not isinstance(likeness, Mapping):
        return {}
    out = {"likeness ranges": str(likeness.get("ranges"))}
    for name, entry in likeness.items():
        if isinstance(entry, Mapping):
            verdict = {True: "inside", False: "OUTSIDE", None: "unchecked"}[entry.get("inside")]
            out[f"likeness {name}"] = (
                f"{entry.get('value')} (recorded 10-90 %: {entry.get('p10')} to "
                f"{entry.get('p90')}) {verdict}"
            )
    return out


def log_reach_obstacles(rec: rr.RecordingStream, answers: Sequence[Mapping[str, Any]]) -> None:
    """Log the obstacles of the first answer that has a scene (``obstacles``), if one has.

    A batch's tasks may each have their own scene: the first one is shown.
    """
    scenes = (a.get("obstacles") for a in answers if isinstance(a, Mapping))
    scene = next((s for s in scenes if isinstance(s, Mapping)), None)
    if scene is not None:
        log_obstacles(rec, scene)


def log_reach(
    result: Mapping[str, Any] | str | os.PathLike[str],
    rec: rr.RecordingStream,
    arm: ArmModel | None,
    *,
    index: int = 0,
    results: list[int] | None = None,
    urdf: bool = True,
    axes: bool = False,
) -> list[int]:
    """Log reach results (``ReachResult.to_dict()`` or a JSON file of them) as movements.

    A dict is logged under ``/movement/{index}``; the results of a file under
    ``/movement/{position in the file}`` (``results`` selects some), one colour each; see
    :func:`reach_movements`. ``arm`` draws the arm (None: not drawn). Returns the indices
    logged.
    """
    items = reach_movements(result, arm, index=index, results=results)
    log_reach_obstacles(rec, reach_results(result))
    for position, m in enumerate(items):
        rgb = style.colour(position)
        log_movement(rec, m, rgb=rgb, urdf=urdf, axes=axes, faded=position > 0)
    return [m.index for m in items]
