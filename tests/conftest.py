"""Suite-wide options: the quick subset runs by default (CI); --full adds the long campaigns.
Also puts tests/helpers/ on the import path for the shared helpers (fmu_driver). Not tests/ itself:
pytest's importlib mode names test modules relative to sys.path, and tests/fmus would then shadow the
fmus package."""
import sys
from pathlib import Path

import pytest

HELPERS = Path(__file__).resolve().parent / "helpers"
if str(HELPERS) not in sys.path:
    sys.path.insert(0, str(HELPERS))


def pytest_addoption(parser):
    parser.addoption("--full", action="store_true", default=False,
                     help="also run tests marked slow (full randomized campaigns)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--full"):
        return
    skip = pytest.mark.skip(reason="long campaign: run with --full")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def project_fmus():
    """Every project unit and the native loop built (incremental: a no-op when current)."""
    from telecosim.orchestrator.front.build import build_project
    return {r.name: r.path for r in build_project(log=None)}
