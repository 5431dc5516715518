"""Sweeps on a local Dask cluster: grid expansion, failures recorded, resume, summary."""
import csv
import json
from pathlib import Path

import pytest

from telecosim.orchestrator.front.sweep import main, nested_override, parse_sweep, run_points

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def write_sweep(tmp_path, axes, extra=""):
    path = tmp_path / "sweep.yaml"
    path.write_text(f"scenario: {SCENARIOS / 'haptic_loop.yaml'}\nduration: 0.3\n{extra}axes:\n{axes}"
                    "metrics: [passivity.min_margin_J]\n", encoding="utf-8")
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
    rows = list(csv.DictReader(open(out / "summary.csv", encoding="utf-8")))
    assert [r["completed"] for r in rows] == ["True", "False", "True"]
    assert "non-negative" in rows[1]["error"]
    assert float(rows[0]["passivity.min_margin_J"]) >= -1e-9
    assert (out / "sweep_passivity_min_margin_J.png").is_file()
    capsys.readouterr()
    main([str(path), "--out", str(out), "--workers", "1"])
    assert "3 runs, 2 already done, 1 to run" in capsys.readouterr().out


def test_bad_sweep_file_is_exit_2(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("scenario: nowhere.yaml\naxes: {seed: [1]}\n", encoding="utf-8")
    assert main([str(path)]) == 2


# ---------------------------------------------------------------- hostile and careless input (issue 13)

@pytest.mark.parametrize("extra, axes, words", [
    ("seed: abc\n", "  seed: [1]\n", "seed"),
    ("mode: random\nsamples: true\n", "  seed: [1]\n", "samples"),
    ("duration: .nan\n", "  seed: [1]\n", "duration"),
    ("", "  seed: [" + ", ".join(map(str, range(40))) + "]\n  channels.downlink.delay: [" +
     ", ".join(f"{d / 100:.2f}" for d in range(30)) + "]\n", "--max-runs 1200"),
])
def test_bad_sweep_fields_are_exit_2_before_anything_is_written(tmp_path, capsys, extra, axes, words):
    path = tmp_path / "s.yaml"
    path.write_text(f"scenario: {SCENARIOS / 'haptic_loop.yaml'}\n{extra}axes:\n{axes}", encoding="utf-8")
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not out.exists()


def test_nested_aliases_cannot_blow_up(tmp_path, capsys):
    levels = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    levels += [f"a{k}: &a{k} [*a{k - 1}, *a{k - 1}, *a{k - 1}, *a{k - 1}, *a{k - 1}, *a{k - 1}, *a{k - 1}, *a{k - 1}]"
               for k in range(1, 9)]
    path = tmp_path / "bomb.yaml"
    path.write_text(f"scenario: {SCENARIOS / 'haptic_loop.yaml'}\naxes:\n  seed: [1]\n  "
                    "units.pspm.parameters.K_M:\n    - {" + ", ".join(levels) + "}\n", encoding="utf-8")
    t0 = __import__("time").perf_counter()
    assert main([str(path), "--out", str(tmp_path / "out")]) == 2
    assert "values over all axes" in capsys.readouterr().err
    assert __import__("time").perf_counter() - t0 < 5


def test_bad_options_are_exit_2(tmp_path, capsys):
    path = write_sweep(tmp_path, "  seed: [1]\n")
    with pytest.raises(SystemExit) as stop:
        main([str(path), "--workers", "0"])
    assert stop.value.code == 2 and "at least 1" in capsys.readouterr().err
    a_file = tmp_path / "file"
    a_file.write_text("x", encoding="utf-8")
    assert main([str(path), "--out", str(a_file)]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main([str(path), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "cannot connect" in capsys.readouterr().err


def test_an_invalid_base_scenario_is_found_once_up_front(tmp_path, capsys):
    base = tmp_path / "base.yaml"
    base.write_text((SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8").replace("K_M: 50.0", "K_M: bad", 1), encoding="utf-8")
    path = tmp_path / "s.yaml"
    path.write_text(f"scenario: {base}\naxes:\n  seed: [1, 2, 3]\n", encoding="utf-8")
    assert main([str(path), "--out", str(tmp_path / "out")]) == 2
    assert "base.yaml" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_resume_reruns_what_changed_and_what_is_broken(tmp_path, project_fmus, capsys):
    path = write_sweep(tmp_path, "  channels.downlink.delay: [0.05, 0.15]\n")
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    first = list(csv.DictReader(open(out / "summary.csv", encoding="utf-8")))
    capsys.readouterr()
    # new values in the same folder: nothing may be taken from the old runs
    path.write_text(path.read_text(encoding="utf-8").replace("[0.05, 0.15]", "[0.3, 0.5]"), encoding="utf-8")
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    said = capsys.readouterr().out
    assert "2 runs, 0 already done, 2 to run" in said and "differs from what the sweep asks now" in said
    rows = list(csv.DictReader(open(out / "summary.csv", encoding="utf-8")))
    assert [r["channels.downlink.delay"] for r in rows] == ["0.3", "0.5"]
    assert len(first) == 2
    meta = json.loads((out / "run0001" / "metadata.json").read_text(encoding="utf-8"))
    assert "delay: 0.5" in meta["scenario_text"]
    # a truncated metadata.json and a leftover folder of an interrupted run: run again, no crash
    (out / "run0000" / "metadata.json").write_text('{"completed": tr', encoding="utf-8")
    (out / "run0001" / "frames").mkdir()
    (out / "run0001" / "metadata.json").unlink()
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    assert "2 runs, 0 already done, 2 to run" in capsys.readouterr().out
    assert not (out / "run0001" / "frames").exists()
    # the base scenario's own text changes: the runs are redone
    base = tmp_path / "base.yaml"
    base.write_text((SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8"), encoding="utf-8")
    path.write_text(path.read_text(encoding="utf-8").replace(str(SCENARIOS / "haptic_loop.yaml"), str(base)), encoding="utf-8")
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    capsys.readouterr()
    base.write_text(base.read_text(encoding="utf-8").replace("K_M: 50.0", "K_M: 40.0", 1), encoding="utf-8")
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    assert "0 already done" in capsys.readouterr().out


def test_run_folders_are_made_when_their_run_starts(tmp_path, project_fmus):
    path = write_sweep(tmp_path, "  channels.downlink.delay: [0.05, -1.0]\n")
    out = tmp_path / "out"
    main([str(path), "--out", str(out), "--workers", "1"])
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["run0000", "run0001"]
    assert (out / "run0001" / "scenario.yaml").is_file()
