"""Movement durations like people's: a duration model fitted to recorded reaches.

People take longer to reach farther, and some people are slower than others. The model is
linear in the hand distance D (m, start to end of the hand path), fitted by least squares
on the recorded reaches (their true durations, before time normalisation):

- **pooled**, for a person who was not recorded: ``T = a + b D``;
- **per person**, for a recorded person: ``T = a_p + b_w D``, one intercept per person and
  the within-person slope ``b_w`` shared by all (people differ mostly in their own pace).

Outside the distances of the fitted reaches the model does not extrapolate: it keeps the
duration at the nearest fitted distance.

A Fitts-like form ``T = a + b log2(2 D / W)`` was compared on the same reaches and fits
less well (docs/mocap.md, "Durations"); with no target width recorded, W would only shift a.
The model travels with the primitives extracted from recorded databases
(:attr:`primopt.primitives.Primitives.duration_model`, attribute ``duration_model``,
docs/hdf5_layout.md) and gives ``reach`` its duration when ``--duration`` is not given.
May use: numpy, :mod:`primopt.errors`, :mod:`primopt.movement`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from primopt.errors import InputError
from primopt.movement import DURATION_RANGE_S

#: The form of the fitted model (the only one: linear in the hand distance).
FORM = "linear"


@dataclass(frozen=True)
class DurationModel:
    """A fitted duration model ``T(D)`` of recorded reaches (see the module docstring).

    Parameters
    ----------
    intercept_s, slope_s_per_m
        The pooled fit ``T = a + b D``: a (s), b (s/m).
    within_slope_s_per_m
        The per-person fit's shared slope b_w, s/m.
    person_intercepts_s
        The per-person fit's intercepts a_p by person, s.
    distance_range_m
        The smallest and largest hand distance of the fitted reaches, m.
    r2, rms_s
        Fit quality on the fitted reaches: R^2 and RMS residual (s) of the pooled fit
        (``"pooled"``) and of the per-person fit (``"person"``).
    movements
        Number of reaches fitted.
    """

    intercept_s: float
    slope_s_per_m: float
    within_slope_s_per_m: float
    person_intercepts_s: dict[str, float] = field(default_factory=dict)
    distance_range_m: tuple[float, float] = (0.0, 0.0)
    r2: dict[str, float] = field(default_factory=dict)
    rms_s: dict[str, float] = field(default_factory=dict)
    movements: int = 0

    def predict(self, distance_m: float, person: str | None = None) -> tuple[float, str]:
        """The duration (s) of a reach over ``distance_m`` (m) and where it came from.

        ``person``'s own fit when the model knows them (source ``fit:<person>``), else the
        pooled fit (``fit:pooled``). No extrapolation: a distance outside the fitted ones
        (:attr:`distance_range_m`) gets the duration of the nearest end of that range. The
        result is kept inside :data:`primopt.movement.DURATION_RANGE_S`.
        """
        d = float(distance_m)
        if not (np.isfinite(d) and d >= 0.0):
            raise InputError("distance_m", distance_m, "a finite hand distance >= 0 m")
        d = float(np.clip(d, *self.distance_range_m))
        if person is not None and person in self.person_intercepts_s:
            value = self.person_intercepts_s[person] + self.within_slope_s_per_m * d
            source = f"fit:{person}"
        else:
            value, source = self.intercept_s + self.slope_s_per_m * d, "fit:pooled"
        lo, hi = DURATION_RANGE_S
        return float(np.clip(value, lo, hi)), source

    def to_dict(self) -> dict[str, object]:
        """Plain data (JSON) for a file attribute; :meth:`from_dict` gives it back."""
        return {
            "form": FORM,
            "intercept_s": self.intercept_s,
            "slope_s_per_m": self.slope_s_per_m,
            "within_slope_s_per_m": self.within_slope_s_per_m,
            "person_intercepts_s": dict(self.person_intercepts_s),
            "distance_range_m": list(self.distance_range_m),
            "r2": dict(self.r2),
            "rms_s": dict(self.rms_s),
            "movements": self.movements,
        }

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> DurationModel:
        """The model recorded by :meth:`to_dict` (ValueError if it is not one)."""
        try:
            if d.get("form") != FORM:
                raise ValueError(f"form {d.get('form')!r}, expected {FORM!r}")
            model = cls(
                intercept_s=float(d["intercept_s"]),
                slope_s_per_m=float(d["slope_s_per_m"]),
                within_slope_s_per_m=float(d["within_slope_s_per_m"]),
                person_intercepts_s={
                    str(k): float(v) for k, v in dict(d["person_intercepts_s"]).items()
                },
                distance_range_m=tuple(float(v) for v in d["distance_range_m"]),  # type: ignore[arg-type]
                r2={str(k): float(v) for k, v in dict(d.get("r2", {})).items()},
                rms_s={str(k): float(v) for k, v in dict(d.get("rms_s", {})).items()},
                movements=int(d.get("movements", 0)),
            )
        except (KeyError, TypeError, AttributeError) as error:
            raise ValueError(f"not a duration model ({error})") from error
        numbers = [model.intercept_s, model.slope_s_per_m, model.within_slope_s_per_m]
        if not np.all(np.isfinite(numbers + list(model.person_intercepts_s.values()))):
            raise ValueError("a duration model with non-finite coefficients")
        return model


def _quality(t: np.ndarray, predicted: np.ndarray) -> tuple[float, float]:
    """(R^2, RMS residual s) of ``predicted`` against ``t``."""
    residual = t - predicted
    total = float(np.sum((t - t.mean()) ** 2))
    r2 = 1.0 - float(np.sum(residual**2)) / total if total > 0 else float("nan")
    return r2, float(np.sqrt(np.mean(residual**2)))


def fit_durations(
    distance_m: np.ndarray, duration_s: np.ndarray, person: np.ndarray
) -> DurationModel:
    """Fit the pooled and per-person duration models (module docstring) to recorded reaches.

    Parameters
    ----------
    distance_m
        Hand distance of each reach, start to end, shape (M,), m.
    duration_s
        Its true duration, shape (M,), s.
    person
        Its person (participant code), shape (M,), str.

    Raises
    ------
    InputError
        Fewer than 3 reaches, shapes that differ, non-finite values, or distances that do not
        vary (no slope to fit).
    """
    d = np.asarray(distance_m, dtype=float).reshape(-1)
    t = np.asarray(duration_s, dtype=float).reshape(-1)
    who = np.asarray(person).astype(str).reshape(-1)
    if not (d.shape == t.shape == who.shape and d.size >= 3):
        raise InputError(
            "distance_m/duration_s/person", (d.shape, t.shape, who.shape), "(M,) each, M >= 3"
        )
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(t)) and np.ptp(d) > 0):
        raise InputError("distance_m/duration_s", (d, t), "finite values, distances that vary")
    pooled = np.linalg.lstsq(np.c_[np.ones_like(d), d], t, rcond=None)[0]
    people = sorted(set(who.tolist()))
    indicator = (who[:, None] == np.array(people)[None]).astype(float)
    within = np.linalg.lstsq(np.c_[d, indicator], t, rcond=None)[0]
    intercepts = dict(zip(people, map(float, within[1:]), strict=True))
    r2_pooled, rms_pooled = _quality(t, pooled[0] + pooled[1] * d)
    r2_person, rms_person = _quality(t, np.c_[d, indicator] @ within)
    return DurationModel(
        intercept_s=float(pooled[0]),
        slope_s_per_m=float(pooled[1]),
        within_slope_s_per_m=float(within[0]),
        person_intercepts_s=intercepts,
        distance_range_m=(float(d.min()), float(d.max())),
        r2={"pooled": r2_pooled, "person": r2_person},
        rms_s={"pooled": rms_pooled, "person": rms_person},
        movements=int(d.size),
    )


def reach_duration(
    model: DurationModel | None, distance_m: float, given: float | None, person: str | None
) -> tuple[float, str]:
    """The duration (s) of a reach answer and its source: what ``reach`` reports.

    ``given`` (s, ``--duration`` or a task's ``duration``): source ``given``; else the model's
    prediction for ``distance_m`` (m) and ``person`` (:meth:`DurationModel.predict`); without a
    model (robot primitives): 1 s, source ``default``.
    """
    if given is not None:
        return float(given), "given"
    if model is None:
        return 1.0, "default"
    return model.predict(distance_m, person)
