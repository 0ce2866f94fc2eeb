"""`swarmstage sim` end to end: every output file of docs/architecture.md section 9."""

from __future__ import annotations

import json

import numpy as np

from swarmstage.cli import main
from tests.swarmstage.test_full_loop import rrd_rows


def test_sim_ideal_writes_trace_summary_plot_record(tmp_path, capsys):
    out = {k: tmp_path / f"run.{k}" for k in ("npz", "json", "png", "rrd")}
    code = main(
        [
            "sim",
            "--robots",
            "4",
            "--loop",
            "ideal",
            "--seed",
            "7",
            "--trace",
            str(out["npz"]),
            "--summary",
            str(out["json"]),
            "--plot",
            str(out["png"]),
            "--record",
            str(out["rrd"]),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "contacts 0, wheel-limit breaches 0" in printed and "completed" in printed
    trace = np.load(out["npz"])
    assert set(trace.files) == {"t", "pose", "goal", "cmd", "step", "alive", "id", "radius"}
    T = trace["t"].shape[0]
    assert trace["pose"].shape == (T, 4, 3) and trace["id"].tolist() == [1, 2, 3, 4]
    summary = json.loads(out["json"].read_text())
    assert summary["robots"] == 4 and summary["contacts"] == 0 and summary["completed"]
    assert [t["name"] for t in summary["transitions"]] == [
        "circle",
        "two lines",
        "ring",
        "triangle",
        "three stars",
    ]
    for t in summary["transitions"]:
        assert t["time"] <= 2 * t["bound"] + 2.0
        assert {"bound", "min_separation", "path_ratio_mean", "reassignments"} <= set(t)
    assert out["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = rrd_rows(out["rrd"])
    assert rows["/arena/robots"] == T and rows["/arena/patterns"] == 5


def test_sim_full_loop_cli_short(tmp_path, capsys):
    summary = tmp_path / "s.json"
    code = main(["sim", "--robots", "4", "--duration", "4", "--summary", str(summary)])
    assert code == 1  # stopped by --duration before the show ended: not completed
    s = json.loads(summary.read_text())
    assert s["loop"] == "full" and s["contacts"] == 0
    assert s["lockstep"]["missed"] == 0 and s["sim_time"] >= 4.0 - 1e-9


def test_sim_rejects_bad_arguments(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["sim", "--perturb", "5:1.5"])
    assert "0 < FRACTION <= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="--fail needs --loop ideal"):
        main(["sim", "--fail", "3:2"])
    with pytest.raises(SystemExit, match="no robot with id 11"):
        main(["sim", "--loop", "ideal", "--fail", "3:11", "--duration", "1"])
