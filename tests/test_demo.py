"""The end-to-end demo (the README's first command) runs and leaves every promised output."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from clirun import primopt

pytestmark = pytest.mark.e2e


def test_demo_end_to_end(tmp_path):
    out = tmp_path / "demo"
    run = primopt("demo", "--out", str(out), "--quiet")
    assert run.returncode == 0, run.stderr
    assert "robot database" in run.stdout and "reach query" in run.stdout
    summary = json.loads((out / "summary.json").read_text())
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
