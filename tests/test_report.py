"""The primitive report: figures are written and the table quotes the primitives' numbers."""

from __future__ import annotations

import json

import h5py
import matplotlib.image as mpimg
import numpy as np
import pytest
from clirun import primopt
from toydb import write_db

from primopt.paper.report import analyse, draw_figures, table
from primopt.primitives import extract, fit


@pytest.mark.slow
def test_robot_report(tmp_path):
    db = tmp_path / "robot.h5"
    write_db(db, m=30, rank=24)
    analysis = analyse(db, None, k_max=30)
    p = analysis.primitives["robot"]
    assert p.k_max == 24  # limited to the rank of the data
    reference = extract([db], k_max=24)
    assert p.rmse_rad[15] == pytest.approx(reference.rmse_rad[15], rel=1e-12)
    md = table(analysis)
    assert f"| robot | 30 | {100 * p.vaf[7]:.2f} |" in md
    assert f"{p.rmse_rad[15]:.4f}" in md
    # the PNGs read back: figure size (inches) x 110 dpi, and not blank
    sizes = {"fig2_rmse_vs_k.png": (440, 660), "fig3_reconstruction_k16.png": (385, 550)}
    sizes["fig4_primitives.png"] = (1320, 330)
    paths = draw_figures(analysis, tmp_path / "fig")
    assert sorted(p.name for p in paths) == sorted(sizes)
    for path in paths:
        image = mpimg.imread(path)
        assert image.shape[:2] == sizes[path.name]
        assert np.ptp(image[..., :3]) > 0.5  # lines on a white page


@pytest.mark.slow
def test_participants_and_leave_one_out(tmp_path):
    robot, human = tmp_path / "robot.h5", tmp_path / "human.h5"
    write_db(robot, m=30, rank=20)
    disp = write_db(human, m=60, rank=20, participants=3, seed=1)
    analysis = analyse(robot, human, k_max=20)
    assert analysis.participants == ["P0", "P1", "P2"]
    assert len(analysis.displacements["P1"]) == 20
    np.testing.assert_allclose(analysis.displacements["P1"], disp[1::3])
    # leave one out: P0's movements on primitives fitted to P1 and P2 only, by hand
    others = np.concatenate([disp[1::3], disp[2::3]])
    basis = fit(others, k_max=20)
    assert analysis.lopo_rmse_rad["P0"][16] == pytest.approx(basis.rmse(disp[0::3], 16))
    assert "| P2 | 20 |" in table(analysis)
    assert len(draw_figures(analysis, tmp_path / "fig")) == 3


@pytest.mark.e2e
def test_report_cli(tmp_path):
    db = tmp_path / "robot.h5"
    disp = write_db(db, m=20, rank=10)
    out = tmp_path / "fig"
    run = primopt("report", "--robot", str(db), "--out", str(out), "--json")
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert len(result["figures"]) == 3 and (out / "primitives_table.md").exists()
    # Fig. 2's RMSE values, as the JSON writes them, are the reconstruction RMSE of the very
    # trajectories written (the rank-10 data: exact at K = 10)
    assert len(result["rmse_rad"]["robot"]) == 10
    basis = fit(disp, k_max=10)
    for k, value in enumerate(result["rmse_rad"]["robot"], start=1):
        assert value == pytest.approx(basis.rmse(disp, k), rel=1e-9, abs=1e-12)
    assert result["rmse_rad"]["robot"][-1] < 1e-12
    assert mpimg.imread(out / "fig2_rmse_vs_k.png").shape[:2] == (440, 660)
    none = primopt("report")
    assert none.returncode == 2 and "at least one database" in none.stderr


def test_summarize_counts_the_movements_and_quotes_the_file(tmp_path):
    from primopt.database import read_database
    from primopt.paper.summary import summarize

    path = tmp_path / "db.h5"
    write_db(path, m=5, rank=2, failed=2)
    tau = np.linspace(0.0, 1.0, 25)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # minimum jerk: peak speed at mid-time
    with h5py.File(path, "r+") as f:  # straight hand paths of 0.2 m in 1 s
        f["movements/hand"][...] = np.outer([0.2, 0.0, 0.0], s)[None] + np.arange(5)[:, None, None]
    info = summarize(read_database(path))
    assert info["straightness_median"] == pytest.approx(0.0, abs=1e-9)  # no deviation
    assert info["peak_speed_time_median"] == pytest.approx(0.5, abs=1 / 24)
    assert (info["movements"], info["planned"], info["complete"]) == (5, 5, True)
    assert (info["converged"], info["failed"], info["samples"]) == (3, 2, 25)
    assert (info["model"], info["source"], info["sequence"]) == ("toy", "synthesized", "pairs")
    assert info["model_sha256"] == "ab" * 32 and info["duration_s"] == 1.0
    assert info["iterations_median"] == 1 and info["final_error_max_m"] == 0.0
    assert info["solve_seconds_median"] == pytest.approx(0.1)
    assert json.loads(json.dumps(info)) == info  # the db info JSON as it is


def test_table_quotes_each_databases_primitives(tmp_path):
    """Robot primitives fitted to the rank of the data; '-' where K is above it."""
    db = tmp_path / "robot.h5"
    write_db(db, m=20, rank=10)
    analysis = analyse(db, None, k_max=30)
    p = analysis.primitives["robot"]
    assert p.k_max == 10 and analysis.participants == []
    reference = extract([db], k_max=10)
    np.testing.assert_allclose(p.vaf, reference.vaf, rtol=1e-12)
    lines = table(analysis).splitlines()
    assert len(lines) == 3
    # K = 16 and 20 are above the rank, and there is no other participant to leave out
    vaf8, rmse8 = 100 * reference.vaf[7], reference.rmse_rad[7]
    assert lines[2] == f"| robot | 20 | {vaf8:.2f} | - | {rmse8:.4f} | - | - | - |"
