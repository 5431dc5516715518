"""The campaign's command line (`telecosim campaign`): its results are kept as plain JSON and
--rerender redraws a folder from that alone — a results.pickle (which could run code when loaded)
is refused, never unpickled."""
import json
import math
import pickle
import shutil
from pathlib import Path

import numpy as np

from telecosim.orchestrator import campaign
from telecosim.orchestrator.campaign import results as stored
from telecosim.orchestrator.front.cli import main as telecosim


class _Payload:
    """Unpickling this creates `marker`: the proof that a pickle was loaded."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return Path.touch, (Path(self.marker),)


def test_rerender_refuses_a_pickle_only_folder(tmp_path, capsys):
    marker = tmp_path / "unpickled"
    folder = tmp_path / "crafted"
    folder.mkdir()
    (folder / "results.pickle").write_bytes(pickle.dumps({"results": _Payload(marker)}))
    assert telecosim(["campaign", "--rerender", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("telecosim campaign: error:"), err
    assert "results.json not found" in err and "results.pickle" in err and "not loaded" in err, err
    assert not marker.exists(), "the pickle was loaded"
    assert not (folder / "report.md").exists()


def test_rerender_refuses_a_file_that_is_not_campaign_results(tmp_path, capsys):
    (tmp_path / "results.json").write_text('{"format": "something else"}', encoding="utf-8")
    assert campaign.main(["--rerender", str(tmp_path)]) == 2
    assert "not a campaign's results" in capsys.readouterr().err


def test_results_round_trip_through_json(tmp_path):
    res = campaign.Results()
    res.add("t", {"x": 1.5, "nan": float("nan"), "inf": -math.inf, "none": None, "flag": np.bool_(True),
                  "n": np.int64(3), "f": np.float64(0.1), "s": "a|b", "list": [1, 2.5]})
    res.traces["steps"] = {0.002: {"t": np.linspace(0, 1, 5)}, 0.0005: {"t": np.array([np.nan, 1.0])}}
    res.traces["2d"] = {"x": np.arange(6.0).reshape(3, 2), "empty": np.zeros((0, 4))}
    res.extra["fmus"] = {"PSPM": "0123"}
    res.timing["part"] = 1.2
    stored.save(tmp_path, res, full=True, seed=7, wall_s=12.5)
    text = (tmp_path / "results.json").read_text(encoding="utf-8")
    json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(AssertionError(f"non-standard JSON {c}")))
    back, meta = stored.load(tmp_path)
    assert meta == {"full": True, "seed": 7, "wall_s": 12.5}
    row = back.rows["t"][0]
    assert math.isnan(row.pop("nan")) and row.pop("inf") == -math.inf
    assert row == {"x": 1.5, "none": None, "flag": True, "n": 3, "f": 0.1, "s": "a|b", "list": [1, 2.5]}
    assert type(row["flag"]) is bool and type(row["n"]) is int
    assert list(back.traces["steps"]) == [0.002, 0.0005]
    np.testing.assert_array_equal(back.traces["steps"][0.002]["t"], np.linspace(0, 1, 5))
    np.testing.assert_array_equal(back.traces["steps"][0.0005]["t"], [np.nan, 1.0])
    np.testing.assert_array_equal(back.traces["2d"]["x"], np.arange(6.0).reshape(3, 2))
    assert back.traces["2d"]["empty"].shape == (0, 4)
    assert back.extra == res.extra and back.timing == res.timing


def test_rerender_from_json_reproduces_the_report(tmp_path, project_fmus):
    """A campaign (properties 2 and 3: the counter-example's traces, the sampled wall's) writes
    results.json and no pickle; --rerender of a copy holding only results.json rewrites the same
    report.md, tables and figure list."""
    out = tmp_path / "campaign"
    assert campaign.main(["--properties", "2,3", "--out", str(out)]) == 0
    assert (out / "results.json").is_file() and not (out / "results.pickle").exists()
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(out / "results.json", copy / "results.json")
    assert campaign.main(["--rerender", str(copy)]) == 0
    assert (copy / "report.md").read_text(encoding="utf-8") == (out / "report.md").read_text(encoding="utf-8")
    tables = sorted(p.name for p in out.glob("*.csv"))
    assert tables == sorted(p.name for p in copy.glob("*.csv")) and "p2.csv" in tables and "p3_wall.csv" in tables
    for name in tables:
        assert (copy / name).read_text(encoding="utf-8") == (out / name).read_text(encoding="utf-8"), name
    assert sorted(p.name for p in out.glob("*.png")) == sorted(p.name for p in copy.glob("*.png"))


def test_the_command_is_telecosim_campaign(tmp_path, capsys):
    assert campaign.build_parser().prog == "telecosim campaign"
    (tmp_path / "something").write_text("", encoding="utf-8")
    assert campaign.main(["--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("telecosim campaign: error:")
