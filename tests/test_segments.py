"""Real public C3D trials cut into reaches: outbound by default, returns on request, gaps filled.

The files are in ``tests/data/c3d`` (README there: origin and licence). The bioptim_exo trials
are daily-living tasks of one right arm: drinking (``boire``: hand from the table to the
mouth, back to the table) and brushing the teeth (``dents``: to the mouth, brushing strokes,
back); pyomeca's ``markers_analogs`` holds several reaches and returns in a row.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from clirun import primopt

from primopt.database import read_database
from primopt.errors import InputError, TrialRejected
from primopt.human.importer import import_c3d
from primopt.human.markers import MarkerMap, map_marker_trial
from primopt.human.readers import MarkerTrial, read_c3d, write_c3d
from primopt.human.segments import (
    MIN_PEAK_FRACTION,
    MIN_REST_S,
    MIN_TRAVEL_M,
    REST_FRACTION,
    find_reaches,
    movements,
)
from primopt.human.signals import fill_gaps_spline, lowpass

DATA = Path(__file__).parent / "data" / "c3d"
#: The bioptim_exo marker set of the right arm (one arm only: no opposite shoulder).
EXO_POINTS = {
    "shoulder": ("CLAV_AC", "SCAP_AA"),
    "elbow": ("EPI_lat", "EPI_med"),
    "wrist": ("ULNA", "RADIUS"),
    "hand": ("MET2", "MET5"),
}
EXO_MAP = MarkerMap(side="right", points=EXO_POINTS, task="drink")
#: The F3 trials have a table: its markers as the reach target.
TABLE_MAP = MarkerMap(
    side="right", points=EXO_POINTS, task="drink", target=tuple(f"Table{i}" for i in range(1, 6))
)
#: pyomeca's trial: acromion cluster, epicondyles, styloids, metacarpal markers.
PYOMECA_MAP = MarkerMap(
    side="right",
    points={
        "shoulder": ("CLAV_AC", "SCAP_AA"),
        "elbow": ("EPICl", "EPICm"),
        "wrist": ("STYLr", "STYLu"),
        "hand": ("LASTC", "MEDH"),
    },
)
EXO_TRIALS = [
    "F0_boire_05",
    "F3_boire_01",
    "F3_dents_01",
    "F0_dents_05",
    "kinova_martin_boire_f3_1",
]


def _mean(trial: MarkerTrial, names: tuple[str, ...]) -> np.ndarray:
    return np.mean([trial.marker(n) for n in names], axis=0)


def _profiles(trial: MarkerTrial, points: dict) -> tuple[np.ndarray, np.ndarray]:
    """Hand speed (m/s) and hand-shoulder distance (m), 10 Hz low-pass, computed here."""
    hand = lowpass(_mean(trial, points["hand"]), trial.rate)
    shoulder = lowpass(_mean(trial, points["shoulder"]), trial.rate)
    speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) * trial.rate
    return np.concatenate([speed[:1], speed]), np.linalg.norm(hand - shoulder, axis=1)


def _reaches(name: str, marker_map: MarkerMap = EXO_MAP, **kwargs) -> list:
    return map_marker_trial(
        read_c3d(DATA / f"{name}.c3d"), marker_map, participant="p", name=name, **kwargs
    )


@pytest.mark.parametrize("name", EXO_TRIALS)
def test_each_trial_gives_its_outbound_reaches_only_by_default(name):
    """Every kept reach moves the hand away from the shoulder by 10 cm or more, ends at rest
    or where the hand stops moving away, and no kept reach is a return."""
    trial = read_c3d(DATA / f"{name}.c3d")
    speed, distance = _profiles(trial, EXO_POINTS)
    reaches = _reaches(name)
    assert reaches, name
    for r in reaches:
        assert r.labels["phase"] == "outbound"
        start, stop = r.onset_frame, r.onset_frame + round(r.duration_s * trial.rate)
        assert distance[stop] - distance[start] >= MIN_TRAVEL_M
        # the hand path stored is the hand relative to the shoulder: its length grows too
        assert np.linalg.norm(r.hand[-1]) - np.linalg.norm(r.hand[0]) >= MIN_TRAVEL_M
        # a reach, not a round trip: at most 2 s (the former cut of F3_dents was 6.6 s)
        assert r.duration_s < 2.0
        # it starts from rest: below the rest threshold of the trial's peak (x 1.5 for the
        # speed computed here by a one-sided difference instead of the module's central one);
        # or, after brushing (the hand is never at rest at the mouth), at the mouth: nearer
        # to the hand's closest approach to the shoulder than 30 % of the reach's travel
        at_rest = speed[start] < 1.5 * REST_FRACTION * speed.max()
        travel = distance[stop] - distance[start]
        assert at_rest or ("dents" in name and distance[start] < distance.min() + 0.3 * travel)


def test_the_same_task_gives_the_same_movement_in_every_file():
    """Drinking, two sessions: the outbound reach of both runs from the mouth to the table
    (the former cut gave the outbound reach in one file, the return in the other)."""
    ends = {}
    for name in ("F0_boire_05", "F3_boire_01", "kinova_martin_boire_f3_1"):
        (reach,) = _reaches(name)
        ends[name] = np.linalg.norm(reach.hand[0]), np.linalg.norm(reach.hand[-1])
    for start, stop in ends.values():
        assert start < 0.40 and stop > 0.55, ends  # near the mouth -> on the table


@pytest.mark.parametrize("name", EXO_TRIALS)
def test_returns_are_kept_when_asked_and_alternate_with_the_reaches(name):
    both = _reaches(name, phases=("outbound", "return"))
    outbound = _reaches(name)
    assert [r.labels["phase"] for r in both] == ["return", "outbound"]
    assert [r.labels["segment"] for r in both] == [0.0, 1.0]
    kept = [r for r in both if r.labels["phase"] == "outbound"]
    assert [(r.onset_frame, r.duration_s) for r in kept] == [
        (r.onset_frame, r.duration_s) for r in outbound
    ]
    ret, out = both
    assert ret.onset_frame + ret.duration_s * 100 < out.onset_frame  # no overlap, in order
    assert np.linalg.norm(ret.hand[-1]) < np.linalg.norm(ret.hand[0]) - MIN_TRAVEL_M


def test_the_multi_reach_trial_is_cut_into_several_labelled_movements():
    """pyomeca's trial: three reaches, each after a return, in two movements from rest."""
    # its MEDH marker has a gap of 20 frames: filled with --max-gap 0.2
    with pytest.raises(TrialRejected, match="MEDH: gap of 20 frames"):
        _reaches("markers_analogs", PYOMECA_MAP)
    both = _reaches("markers_analogs", PYOMECA_MAP, phases=("outbound", "return"), max_gap_s=0.2)
    assert [r.labels["phase"] for r in both] == ["return", "outbound"] * 3
    assert [r.labels["segment"] for r in both] == [float(k) for k in range(6)]
    starts = [r.onset_frame for r in both]
    assert starts == sorted(starts)
    outbound = _reaches("markers_analogs", PYOMECA_MAP, max_gap_s=0.2)
    assert [r.labels["segment"] for r in outbound] == [1.0, 3.0, 5.0]
    for r in outbound:
        assert np.linalg.norm(r.hand[-1]) - np.linalg.norm(r.hand[0]) >= MIN_TRAVEL_M


@pytest.mark.parametrize("name", ["F3_boire_01", "F3_dents_01"])
def test_a_target_marker_gives_the_same_reaches_as_the_shoulder(name):
    """Toward the table (the map's target) is away from the shoulder in these tasks."""
    by_shoulder = _reaches(name, phases=("outbound", "return"))
    by_target = _reaches(name, TABLE_MAP, phases=("outbound", "return"))
    assert [r.labels["phase"] for r in by_target] == [r.labels["phase"] for r in by_shoulder]
    for a, b in zip(by_shoulder, by_target, strict=True):
        lo, hi = (
            max(a.onset_frame, b.onset_frame),
            min(a.onset_frame + a.duration_s * 100, b.onset_frame + b.duration_s * 100),
        )
        union = max(a.duration_s, b.duration_s) * 100
        assert (hi - lo) / union > 0.8  # the same stretch of the trial


def test_a_trial_with_no_reach_is_rejected_with_what_it_holds():
    with pytest.raises(TrialRejected, match="no outbound reach: .*no reach"):
        _reaches("martin_statique")
    trial = read_c3d(DATA / "F0_boire_05.c3d")  # its first 3 s: the hand to the mouth only
    first = MarkerTrial(trial.rate, trial.markers, trial.positions[:300])
    with pytest.raises(TrialRejected, match=r"return 0\.\d\d m .*--phases outbound,return"):
        map_marker_trial(first, EXO_MAP, participant="p", name="cut")
    (ret,) = map_marker_trial(first, EXO_MAP, participant="p", name="cut", phases=("return",))
    assert ret.labels["phase"] == "return"
    with pytest.raises(InputError, match="phases"):
        map_marker_trial(first, EXO_MAP, participant="p", name="cut", phases=("back",))


def test_noise_and_stillness_are_no_movement():
    rng = np.random.default_rng(7)
    still = np.abs(rng.normal(0.0, 0.01, 500))  # a hand at rest, 1 cm/s noise
    assert find_reaches(still, np.full(500, 0.3), 100.0).reaches == ()
    assert "no movement" in find_reaches(still, np.full(500, 0.3), 100.0).summary()


def _bell(frames: int) -> np.ndarray:
    """A minimum-jerk speed profile over ``frames`` frames, peak 1 m/s."""
    tau = np.linspace(0.0, 1.0, frames)
    return 16.0 * tau**2 * (1.0 - tau) ** 2


def test_movements_run_from_rest_to_rest_at_the_documented_thresholds():
    """A bell between rests: cut where the speed crosses 5 % of the peak, in closed form."""
    rest = np.zeros(50)
    speed = np.concatenate([rest, _bell(101), rest])  # 0.5 s, a 1 s reach, 0.5 s at 100 Hz
    ((first, last),) = movements(speed, 100.0)
    # 16 tau^2 (1 - tau)^2 = 0.05 at tau = (1 - sqrt(1 - sqrt(0.05))) / 2 (and 1 - that)
    cross = (1.0 - np.sqrt(1.0 - np.sqrt(REST_FRACTION))) / 2.0
    assert first == 50 + int(np.floor(cross * 100))  # the last frame at rest before
    assert last == 50 + int(np.ceil((1.0 - cross) * 100))  # the first frame at rest after
    assert speed[first] < REST_FRACTION <= speed[first + 1]
    assert speed[last] < REST_FRACTION <= speed[last - 1]
    # a slow stretch (just below the threshold) shorter than MIN_REST_S is inside one
    # movement, a longer one is a rest between two
    up, down = _bell(101)[:51], _bell(101)[50:]
    for pause, count in ((int(MIN_REST_S * 100) - 2, 1), (int(MIN_REST_S * 100) + 2, 2)):
        slow = np.full(pause, 0.8 * REST_FRACTION)
        twice = np.concatenate([rest, up, slow, down, rest])
        assert len(movements(twice, 100.0)) == count, pause
    # a bump below MIN_PEAK_FRACTION of the trial's peak is noise, not a movement
    small = np.concatenate([rest, _bell(101), rest, 0.9 * MIN_PEAK_FRACTION * _bell(51), rest])
    assert len(movements(small, 100.0)) == 1


def _punched(name: str, marker: str, frames: int) -> tuple[MarkerTrial, MarkerTrial, int]:
    """The trial and a copy with ``frames`` frames of ``marker`` removed, centred on the
    peak hand speed of the trial's outbound reach (the hardest place to fill a gap)."""
    trial = read_c3d(DATA / f"{name}.c3d")
    (reach,) = _reaches(name)
    speed, _ = _profiles(trial, EXO_POINTS)
    stop = reach.onset_frame + round(reach.duration_s * trial.rate)
    peak = reach.onset_frame + int(np.argmax(speed[reach.onset_frame : stop + 1]))
    first = peak - frames // 2
    positions = trial.positions.copy()
    positions[first : first + frames, trial.markers.index(marker)] = np.nan
    return trial, MarkerTrial(trial.rate, trial.markers, positions), first


def test_a_14_frame_gap_is_filled_by_the_spline_within_3_mm():
    """F0_boire_05 with 14 frames of MET2 (0.14 s, the hand at 0.9 m/s) taken out: the spline
    gives the marker back within 3 mm and the reach within 1 mm; the filled frames are
    recorded; a --max-gap below the gap rejects the trial naming it."""
    trial, holed, first = _punched("F0_boire_05", "MET2", 14)
    original = trial.marker("MET2")
    filled, mask = fill_gaps_spline(holed.marker("MET2"), 15)
    assert mask.sum() == 14 and mask[first : first + 14].all()
    error = np.linalg.norm(filled - original, axis=1)
    assert error.max() < 3e-3, error.max()
    linear = np.column_stack(
        [
            np.interp(np.arange(len(original)), np.flatnonzero(~mask), original[~mask, d])
            for d in range(3)
        ]
    )
    assert np.linalg.norm(linear - original, axis=1).max() > 2 * error.max()  # a spline is better
    (reach,) = map_marker_trial(holed, EXO_MAP, participant="p", name="holed")
    (clean,) = _reaches("F0_boire_05")
    assert (reach.onset_frame, reach.duration_s) == (clean.onset_frame, clean.duration_s)
    assert np.abs(reach.hand - clean.hand).max() < 1e-3
    assert reach.labels["filled_frames"] == 14 and reach.labels["trial_filled_frames"] == 14
    assert clean.labels["filled_frames"] == 0
    with pytest.raises(TrialRejected, match="MET2: gap of 14 frames"):
        map_marker_trial(holed, EXO_MAP, participant="p", name="holed", max_gap_s=0.1)


SUBJECTS = (
    # not measured: plausible adult values (the rigid calibration only places the chain)
    "participant,sex,height_m,mass_kg,left_upper_arm_mm,left_forearm_mm,"
    "right_upper_arm_mm,right_forearm_mm\n"
    "F0,M,1.75,70,300,260,300,260\n"
    "F3,M,1.75,70,300,260,300,260\n"
    "kinova_martin,M,1.80,75,310,270,310,270\n"
    "martin,M,1.80,75,310,270,310,270\n"
)


def _exo_folder(folder: Path, holed: MarkerTrial | None = None) -> Path:
    folder.mkdir()
    for name in (*EXO_TRIALS, "martin_statique"):
        (folder / f"{name}.c3d").write_bytes((DATA / f"{name}.c3d").read_bytes())
    if holed is not None:
        write_c3d(holed, folder / "F0_boire_05.c3d", up="+Z")
    (folder / "subjects.csv").write_text(SUBJECTS)
    (folder / "map.json").write_text(
        json.dumps(
            {
                "side": "right",
                "task": "drink",
                **{k: list(v) for k, v in EXO_POINTS.items()},
                "trunk": {"front": ["MAN", "XYP"], "back": ["C7", "T10"]},
            }
        )
    )
    return folder


def test_the_database_labels_each_reach_and_the_summary_names_the_trial_without_one(tmp_path):
    folder = _exo_folder(tmp_path / "exo")
    report = import_c3d(folder, tmp_path / "exo.h5", folder / "map.json")
    assert sorted(report.imported) == sorted(EXO_TRIALS)
    assert list(report.rejected) == ["martin_statique"]
    assert "no outbound reach" in report.rejected["martin_statique"]
    db = read_database(tmp_path / "exo.h5")
    assert set(db.labels["phase"]) == {"outbound"} and set(db.labels["segment"]) == {1.0}
    assert db.params["phases"] == ["outbound"] and db.params["max_gap_s"] == 0.15
    both = import_c3d(
        folder, tmp_path / "both.h5", folder / "map.json", phases=["outbound", "return"]
    )
    db = read_database(tmp_path / "both.h5")
    assert db.movements == 2 * len(EXO_TRIALS) == len(both.imported)
    for name in EXO_TRIALS:
        rows = db.labels["trial"] == name
        assert list(db.labels["phase"][rows]) == ["return", "outbound"]
        assert list(db.labels["segment"][rows]) == [0.0, 1.0]
    # the targets of the database are the hands at the reaches' ends
    np.testing.assert_allclose(db.target, db.hand[:, :, -1])


@pytest.mark.e2e
def test_phases_and_max_gap_through_the_cli(tmp_path):
    _, holed, _ = _punched("F0_boire_05", "MET2", 14)
    folder = _exo_folder(tmp_path / "exo", holed)
    run = primopt(
        "import-mocap", folder, tmp_path / "a.h5", "--markers", folder / "map.json",
        "--phases", "outbound,return", "--quiet", "--json",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["imported"] == len(EXO_TRIALS) and summary["movements"] == 2 * len(EXO_TRIALS)
    db = read_database(tmp_path / "a.h5")
    rows = db.labels["trial"] == "F0_boire_05"
    assert db.labels["trial_filled_frames"][rows].tolist() == [14.0, 14.0]
    assert db.labels["filled_frames"][rows].tolist() == [0.0, 14.0]  # the gap is in the reach
    short = primopt(
        "import-mocap", folder, tmp_path / "b.h5", "--markers", folder / "map.json",
        "--max-gap", "0.1", "--quiet", "--json",
    )  # fmt: skip
    assert short.returncode == 0, short.stderr
    assert "gap of 14 frames" in json.loads(short.stdout)["rejected_trials"]["F0_boire_05"]
    for flag in (["--phases", "return"], ["--max-gap", "0.3"]):
        ue_adl = primopt("import-mocap", folder, tmp_path / "c.h5", *flag)  # no --markers
        assert ue_adl.returncode == 2 and flag[0] in ue_adl.stderr and "--markers" in ue_adl.stderr
        assert len(ue_adl.stderr.strip().splitlines()) == 1
    bad = primopt("import-mocap", folder, tmp_path / "d.h5", "--markers", folder / "map.json",
                  "--phases", "back")  # fmt: skip
    assert bad.returncode == 2 and "back" in bad.stderr and not (tmp_path / "d.h5").exists()
    assert len(bad.stderr.strip().splitlines()) == 1


def test_the_gap_fill_benchmark_runs_and_the_spline_beats_linear():
    """``scripts/bench_gap_fill.py`` at a tiny size (the numbers of docs/benchmarks.md)."""
    from scriptfiles import load_script

    module = load_script("bench_gap_fill")
    (row,) = module.bench(frames=(14,), names=("F0_boire_05",), step=40)
    assert row["gaps"] == len(range(14, 621 - 28, 40))
    assert 0.0 < row["spline_median_mm"] <= row["spline_max_mm"] < row["linear_max_mm"]
