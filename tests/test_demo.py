"""The end-to-end demo (the README's first command) runs and leaves every promised output."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import DEMO_PARTICIPANTS, UE_ADL


@pytest.mark.e2e
def test_demo_end_to_end(demo_run):
    """The demo; its human stage on two participants when the recordings are at hand."""
    out, run = demo_run  # primopt demo --out OUT [--dataset TWO_PARTICIPANTS] --quiet
    recorded = (UE_ADL / "subjects.csv").is_file()
    assert run["returncode"] == 0, run["stderr"]
    assert "robot database" in run["stdout"] and "reach query" in run["stdout"]
    summary = json.loads((out / "summary.json").read_text())
    human = summary["human_database"]
    if recorded:  # every trial of the two people read, each movement labelled with its person
        from primopt.database import read_database

        people = read_database(out / "human.h5").labels["participant"]
        assert sorted(set(people)) == list(DEMO_PARTICIPANTS) and human["converged"] > 0
    db = summary["robot_database"]
    assert db["movements"] == db["converged"] == 16
    assert db["final_error_max_m"] <= 1e-4
    assert all(r["status"] == "ok" and r["final_error_m"] <= 1e-4 for r in summary["reach"])
    import rerun as rr

    for path in summary["rerun_files"].values():
        assert Path(path).stat().st_size > 1000
        (blueprint,) = rr.chunk.RrdReader(path).blueprints()  # every file opens on its layout
        assert blueprint.application_id == "primopt"
    assert [Path(f).name for f in summary["figures"]] == [
        "fig2_rmse_vs_k.png",
        "fig3_reconstruction_k16.png",
        "fig4_primitives.png",
        "fig5_generalisation.png",
    ]
    for figure in summary["figures"]:
        assert open(figure, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert (out / "summary.txt").read_text().startswith("robot database")


def test_find_dataset_and_the_summary_a_person_reads(tmp_path, monkeypatch):
    from primopt.paper.demo import find_dataset, summary_text

    assert find_dataset("some/where") == Path("some/where")  # given: taken as it is
    monkeypatch.chdir(tmp_path)
    data = tmp_path / "shared" / "datasets" / "ue-adl"
    data.mkdir(parents=True)
    found = find_dataset()
    assert found is None or found != data  # a folder without subjects.csv is not it
    (data / "subjects.csv").write_text("subject\n")
    assert find_dataset() == data.resolve()
    summary = {
        "robot_database": {
            "path": "out/robot.h5",
            "converged": 15,
            "movements": 16,
            "wall_s": 42.4,
            "final_error_max_m": 2.5e-4,
            "straightness_median": 0.0123,
            "peak_speed_time_median": 0.48,
        },
        "primitives": {"path": "out/p.h5", "k_max": 3, "vaf": [0.9, 0.95, 0.987654]},
        "reach": [{"status": "ok", "k": 3, "final_error_m": 1e-5, "solve_ms": 2.25}],
        "human_database": None,
        "rerun_files": {"robot": "out/robot.rrd"},
        "figures": ["out/fig2.png"],
    }
    lines = summary_text(summary).splitlines()
    assert lines[0].startswith("robot database  out/robot.h5: 15/16 energy-optimal movements")
    assert (
        "in 42 s, final hand error <= 0.25 mm, straightness 0.012, peak speed at 0.48 T"
        in (lines[0])
    )
    assert lines[1] == "primitives      out/p.h5: K_max = 3, VAF(K=4) = 98.77 %"  # K_max < 4
    assert lines[2] == "reach query     ok: K = 3, final error 0.010 mm, 2.2 ms"
    assert lines[3].startswith("human database  skipped")
    assert lines[4:] == ["rerun files     out/robot.rrd", "figures         out/fig2.png"]
