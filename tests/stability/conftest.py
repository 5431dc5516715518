"""Fixtures of the stability suite (docs/stability.md): one work folder, robot runs shared
between the passivity (property 1) and robot-side (property 6) tests."""
import pytest

from telecosim.orchestrator import campaign


@pytest.fixture(scope="session")
def stability_work(tmp_path_factory, project_fmus):
    return tmp_path_factory.mktemp("stability")


@pytest.fixture(scope="session")
def robot_runs(stability_work):
    """case spec -> (case, row): each robot case runs once per session."""
    cache = {}

    def get(case):
        if case.spec not in cache:
            run = campaign.run_case(case, stability_work)
            row, _ = campaign.passivity_row(case, run)
            row.update(campaign.robot_row(run))
            cache[case.spec] = (case, row)
        return cache[case.spec]
    return get
