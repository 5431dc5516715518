"""Running the campaign's scenarios in memory through the orchestrator (telecosim.orchestrator.core.loading), and
composing them from a base file and overrides."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from telecosim.orchestrator.post.analysis import column_block
from telecosim.orchestrator.campaign.common import dump_yaml
from telecosim.orchestrator.core.loading import load_scenario, run_in_memory
from telecosim.orchestrator.core.yamlsource import Replace, load_scenario_tree, plain, tree_from_data
from telecosim.orchestrator.core.yamlsource import merge as merge_trees

if TYPE_CHECKING:
    from telecosim.orchestrator.campaign.cases import Case


@dataclass
class Run:
    scenario: object
    columns: list
    data: np.ndarray
    summary: dict
    wall_s: float

    def get(self, label):
        return column_block(self.columns, self.data, label)

    def get1(self, label):
        return self.get(label)[:, 0]


def run_document(doc: dict, folder: Path, name: str) -> Run:
    """Run the in-memory scenario `doc` (relative paths from `folder`), building stale FMUs; keep it as
    folder/name.yaml, a record of what ran."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    path.write_text(dump_yaml(doc), encoding="utf-8")
    scenario = load_scenario(doc, origin=path)
    t0 = time.perf_counter()
    result = run_in_memory(scenario)
    wall = time.perf_counter() - t0
    return Run(scenario, result.columns, result.data, result.summary, wall)


def run_case(case: Case, folder: Path, tweak: dict | None = None, suffix: str = "") -> Run:
    """Run a case, optionally with extra overrides merged over it (e.g. PSPM off)."""
    doc = case.document(folder)
    if tweak:
        doc = merge(doc, tweak)
    return run_document(doc, folder, case.name + suffix)


def extend(base: Path, over: dict, folder: Path, name: str) -> Run:
    return run_document(compose(base, {"name": name, **over}), folder, name)


def compose(base: Path, over: dict) -> dict:
    """`base` (with its own extends resolved) merged with `over`; channels in `over` replace."""
    root, _ = load_scenario_tree(base)
    channels = {name: Replace(channel) for name, channel in over.get("channels", {}).items()}
    return merge(plain(root), {**over, "channels": channels} if channels else over)


def merge(a: dict, b: dict) -> dict:
    """`b` merged over `a` as `extends:` merges (yamlsource.merge: mapping by mapping, a Replace whole)."""
    origin = Path("campaign.yaml")
    return plain(merge_trees(tree_from_data(a, origin), tree_from_data(b, origin)))
