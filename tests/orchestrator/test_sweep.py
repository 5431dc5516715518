"""Sweeps on a local Dask cluster: grid expansion, failures recorded, resume, summary."""
import csv
from pathlib import Path

import pytest

from orchestrator.sweep import main, nested_override, parse_sweep, run_points

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def write_sweep(tmp_path, axes, extra=""):
    path = tmp_path / "sweep.yaml"
    path.write_text(f"scenario: {SCENARIOS / 'haptic_loop.yaml'}\nduration: 0.3\n{extra}axes:\n{axes}"
                    "metrics: [passivity.min_margin_J]\n")
    return path


def test_grid_and_random_points(tmp_path):
    path = write_sweep(tmp_path, "  channels.downlink.delay: [0.0, 0.1]\n  seed: [1, 2, 3]\n")
    sweep = parse_sweep(path)
    assert len(run_points(sweep)) == 6
    sweep["mode"], sweep["samples"] = "random", 5
    assert run_points(sweep) == run_points(sweep) and len(run_points(sweep)) == 5
    assert nested_override({"a.b.c": 1, "a.d": 2}) == {"a": {"b": {"c": 1}, "d": 2}}


def test_sweep_records_failures_and_resumes(tmp_path, project_fmus, capsys):
    path = write_sweep(tmp_path, "  channels.downlink.delay: [0.05, -1.0, 0.1]\n")
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out), "--workers", "2"]) == 1   # one run is invalid
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["completed"] for r in rows] == ["True", "False", "True"]
    assert "non-negative" in rows[1]["error"]
    assert float(rows[0]["passivity.min_margin_J"]) >= -1e-9
    assert (out / "sweep_passivity_min_margin_J.png").is_file()
    capsys.readouterr()
    main([str(path), "--out", str(out), "--workers", "1"])
    assert "3 runs, 2 already done, 1 to run" in capsys.readouterr().out


def test_bad_sweep_file_is_exit_2(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("scenario: nowhere.yaml\naxes: {seed: [1]}\n")
    assert main([str(path)]) == 2
