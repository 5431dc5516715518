"""docs/export.md's compatibility matrix is what a run gives (issue 29): tests/export/compat_matrix.py runs every
exported FMU and system in every tool reachable here and every foreign fixture in our master; the committed
tables must be its output, cell for cell. And a cell says ✗, with the reason, when a tool fails."""
from __future__ import annotations

import zipfile

import pytest

import compat_matrix as cm


@pytest.fixture(scope="module")
def matrix_run(tmp_path_factory):
    """The matrix, run once: (its folder, its tables)."""
    work = tmp_path_factory.mktemp("matrix")
    return work, cm.tables(work)


def test_the_committed_matrix_is_what_a_run_gives(matrix_run):
    _, body = matrix_run
    assert "✗" in body and body.count("✓") > 20, "the matrix ran tools that pass and one that fails (libcosim on FMI 3.0)"
    committed = cm.committed(cm.DOC.read_text(encoding="utf-8"))
    assert committed == body, "docs/export.md's matrix is stale: python tests/export/compat_matrix.py --write"


def test_fmpy_ssp_runs_experiment1_though_it_feeds_zeros_before_the_first_exchange(matrix_run):
    """fmpy.ssp feeds 0.0 to every input at its first step (no exchange of the initial outputs first): the
    Vision unit and the controllers then hold, as they do in initialization, and the system runs through; with
    one initial exchange (what libcosim and our master do) it runs too."""
    work, _ = matrix_run
    ssp = work / "experiment1" / "experiment1.ssp"
    assert cm.fmpy_ssp(ssp, cm.SYSTEMS["experiment1"]) == cm.PASS
    assert cm.fmpy_ssp(ssp, cm.SYSTEMS["experiment1"], exchange_initial_outputs=True) == cm.PASS


@pytest.fixture
def broken_fmu(exported, tmp_path):
    """PSPM.fmu without its binary: every tool must refuse it."""
    fmu = tmp_path / "broken" / "PSPM.fmu"
    fmu.parent.mkdir()
    with zipfile.ZipFile(exported["PSPM"]) as src, zipfile.ZipFile(fmu, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item.filename))
    return fmu


def test_a_tool_that_fails_gives_a_cross_and_its_reason(broken_fmu, exported, host_exe, tmp_path):
    assert cm.fmpy_simulate(exported["PSPM"]) == cm.PASS
    assert cm.telecosim_fmu(exported["PSPM"], tmp_path) == cm.PASS
    for cell in (cm.fmpy_simulate(broken_fmu), cm.telecosim_fmu(broken_fmu, tmp_path),
                 cm.host_c(host_exe, broken_fmu, tmp_path)):
        assert cell.startswith("✗ ") and len(cell) > 4, cell
        assert "\n" not in cell and "|" not in cell and str(tmp_path) not in cell, cell


def test_a_reason_is_one_line_without_temporary_paths_or_table_bars():
    assert cm.failed("no file\n  /tmp/x/y/PSPM.so | at load") == "✗ no file PSPM.so / at load"
    assert cm.exit_status(-11) == "crashed (SIGSEGV)" and cm.exit_status(3) == "exit status 3"
    log = "Traceback\nValueError: bad quaternion\nfmpy.fmi1.FMICallException: fmi2DoStep failed\nSSP {}"
    assert cm.last_error_line(log) == "ValueError: bad quaternion"   # the FMU's own words, not the tool's


def test_the_tables_go_between_the_markers_only():
    text = f"intro\n{cm.BEGIN}\nold table\n{cm.END}\nafter\n"
    assert cm.replace_between_markers(text, "| new |") == f"intro\n{cm.BEGIN}\n| new |\n{cm.END}\nafter\n"
    assert cm.committed(cm.replace_between_markers(text, "| new |")) == "| new |"
    for bad in ("no markers", f"{cm.END}\n{cm.BEGIN}", f"{cm.BEGIN}\n{cm.BEGIN}\n{cm.END}"):
        with pytest.raises(ValueError, match="export.md: expected one"):
            cm.replace_between_markers(bad, "x")


def test_libcosim_is_said_not_installed_where_it_is_not(tmp_path):
    assert cm.libcosim_fmu(None, tmp_path / "x.fmu", tmp_path) == cm.NOT_INSTALLED
