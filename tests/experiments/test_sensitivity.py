"""Experiment 1's claims over its tuned values (scenarios/sweeps/sensitivity.yaml: q_th 20/30/40°, E(0) 0 to 2 J,
the hand's stiffness 150/300 N/m; 30 runs of experiment 1 with projected-corner vision, about 10 min of CPU,
slow): the map of which claims hold where is the one docs/experiments.md shows (docs/figures/sensitivity.csv,
written by docs/figures/make_sensitivity.py from the same sweep), and the facts the docs read off it hold."""
import csv
from pathlib import Path

import pytest

import telecosim
from telecosim.orchestrator.post.claims import CLAIM_NAMES, sensitivity_map

ROOT = Path(__file__).resolve().parents[2]
SWEEP = ROOT / "scenarios" / "sweeps" / "sensitivity.yaml"
DOCUMENTED = ROOT / "docs" / "figures" / "sensitivity.csv"
POINT = ("q_th_deg", "E_init_J", "K_h_N_per_m")


def documented_map():
    with open(DOCUMENTED, encoding="utf-8") as f:
        return {tuple(float(row[k]) for k in POINT): {name: int(row[name]) for name in CLAIM_NAMES}
                for row in csv.DictReader(f)}


@pytest.fixture(scope="module")
def swept(project_fmus, tmp_path_factory):
    rows = telecosim.sweep(SWEEP, tmp_path_factory.mktemp("sensitivity"), workers=2).table
    assert all(row["completed"] for row in rows), [(row["folder"], row["error"]) for row in rows if not row["completed"]]
    return {tuple(p[k] for k in POINT): {name: p[name] for name in CLAIM_NAMES} for p in sensitivity_map(rows)}


@pytest.mark.slow
def test_the_documented_map_is_the_sweeps(swept):
    assert swept == documented_map(), "rerun: python docs/figures/make_sensitivity.py OUT (and update the docs)"


@pytest.mark.slow
def test_passivity_holds_everywhere_and_an_empty_budget_starves_the_pushes(swept):
    """The bound includes E(0), so it holds for every budget; with E(0) = 0 no push ends on the cue."""
    assert all(claims["passive"] for claims in swept.values())
    assert not any(claims["pushes end on the cue"] for (_, budget, _), claims in swept.items() if budget == 0.0)


@pytest.mark.slow
def test_a_large_budget_never_attenuates(swept):
    """With E(0) = 2 J the reservoir never runs dry: "PSPM attenuates" fails, whatever else holds."""
    assert not any(claims["PSPM attenuates"] for (_, budget, _), claims in swept.items() if budget == 2.0)
