"""The benchmark scripts: each imports the installed project as a script would (no search-path edits), and
the harness they share compares trees, alternates and takes medians correctly (on a trivial command)."""
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(p.stem for p in BENCHMARKS.glob("*.py") if p.stem != "harness")
# an edit of the search path: sys.path.insert / .append / .extend, sys.path[...] = ..., sys.path = ...
PATH_EDIT = re.compile(r"sys\.path\s*(\.\s*(insert|append|extend)\b|\[[^\]]*\]\s*=|=(?!=)|\+=)")


def harness():
    """benchmarks/harness.py as a module (the scripts import it as `harness`, from their own folder)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("benchmark_harness", BENCHMARKS / "harness.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_benchmark_edits_the_search_path():
    assert len(SCRIPTS) >= 18, SCRIPTS
    offenders = [p.name for p in BENCHMARKS.glob("*.py") if PATH_EDIT.search(p.read_text(encoding="utf-8"))]
    assert not offenders, f"these edit sys.path (the project is installed; another tree runs in a child): {offenders}"


def test_every_benchmark_imports_as_a_script_does(tmp_path):
    """From an empty folder, each script's module imported with only its own folder put first (what
    `python benchmarks/NAME.py` does): the project comes from the install, sys.path is left as it was."""
    code = r"""
import importlib, json, sys
sys.path.insert(0, sys.argv[1])          # what the interpreter does for a script: its folder first
before, report = list(sys.path), {}
for name in sys.argv[2:]:
    module = importlib.import_module(name)
    report[name] = {"main": callable(getattr(module, "main", None)), "path_kept": sys.path == before}
print(json.dumps(report))
"""
    proc = subprocess.run([sys.executable, "-c", code, str(BENCHMARKS), *SCRIPTS], cwd=tmp_path,
                          capture_output=True, text=True, encoding="utf-8", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert sorted(report) == SCRIPTS
    assert [n for n, r in report.items() if not r["main"]] == []
    assert [n for n, r in report.items() if not r["path_kept"]] == []


def test_rotation_puts_each_variant_first_in_turn():
    h = harness()
    assert [h.rotation(["a", "b", "c"], r) for r in range(4)] == [
        ["a", "b", "c"], ["b", "c", "a"], ["c", "a", "b"], ["a", "b", "c"]]
    assert [h.rotation(["x", "y"], r) for r in range(3)] == [["x", "y"], ["y", "x"], ["x", "y"]]


def test_medians_of_values_of_keys_and_of_functions():
    h = harness()
    assert h.median([3.0, 1.0, 2.0]) == 2.0
    assert h.median([4.0, 1.0, 3.0, 2.0]) == 2.5
    runs = [{"wall": 5.0, "cpu": (1.0, 9.0)}, {"wall": 1.0, "cpu": (2.0, 8.0)}, {"wall": 3.0, "cpu": (3.0, 7.0)}]
    assert h.median(runs, "wall") == 3.0
    assert h.median(runs, lambda r: r["cpu"][1]) == 8.0
    assert h.median([(1.0, 10.0), (3.0, 30.0), (2.0, 20.0)], 1) == 20.0
    assert h.medians({"a": [1.0, 9.0, 5.0], "b": [2.0]}) == {"a": 5.0, "b": 2.0}
    with pytest.raises(ValueError):
        h.median([])


def _repository(folder: Path) -> tuple[Path, str]:
    """A git repository whose first commit holds a package `orchestrator` with VALUE = 1 and whose working
    tree has VALUE = 3; returns (repository, the first commit)."""
    repo = folder / "repo"
    (repo / "orchestrator").mkdir(parents=True)

    def git(*args):
        return subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", *args],
                              check=True, capture_output=True, text=True, encoding="utf-8").stdout.strip()

    git("init", "-q")
    (repo / "orchestrator" / "__init__.py").write_text("VALUE = 1\n", encoding="utf-8")
    git("add", "orchestrator")
    git("commit", "-q", "-m", "one")
    first = git("rev-parse", "HEAD")
    (repo / "orchestrator" / "__init__.py").write_text("VALUE = 3\n", encoding="utf-8")
    return repo, first


def test_tree_comparison_runs_each_tree_s_own_code_alternating(tmp_path):
    """A revision checked out into a worktree against the working tree, on a trivial command: each child
    imports its tree's package (not the installed project's of the same name), the runs alternate, the
    medians are the trees' values, and the worktree is gone afterwards."""
    h = harness()
    repo, first = _repository(tmp_path)
    code = "import json, orchestrator; print(json.dumps([orchestrator.VALUE, orchestrator.__file__]))"
    order = []
    with h.trees({"before": first, "after": None}, repo=repo, built=False) as trees:
        before = trees["before"]
        assert trees["after"] == repo and before != repo and (before / "orchestrator").is_dir()
        runs = h.alternate({label: (lambda r, tree=tree: h.run_python(tree, code)) for label, tree in trees.items()},
                           3, log=lambda label, r, result: order.append(label))
    assert order == ["before", "after", "after", "before", "before", "after"]
    assert [v for v, _ in runs["before"]] == [1, 1, 1] and [v for v, _ in runs["after"]] == [3, 3, 3]
    assert all(Path(f).resolve().is_relative_to(before.resolve()) for _, f in runs["before"])
    assert all(Path(f).resolve().is_relative_to(repo.resolve()) for _, f in runs["after"])
    assert h.medians(runs, 0) == {"before": 1, "after": 3}
    assert not before.exists()
    worktrees = subprocess.run(["git", "-C", str(repo), "worktree", "list"], capture_output=True, text=True,
                               encoding="utf-8").stdout
    assert len(worktrees.strip().splitlines()) == 1, worktrees


def test_a_failing_child_and_a_bad_revision_are_messages(tmp_path):
    h = harness()
    repo, _ = _repository(tmp_path)
    with pytest.raises(SystemExit, match="exit 3"):
        h.run_python(repo, "import sys; print('oops', file=sys.stderr); sys.exit(3)")
    with pytest.raises(SystemExit, match="no-such-revision"):
        with h.checkout("no-such-revision", repo=repo, built=False):
            pass


def test_with_duration_changes_the_duration_only(tmp_path):
    h = harness()
    source = tmp_path / "s.yaml"
    source.write_text("name: x\nduration: 125.0\nunits: {a: {duration: 3}}\n", encoding="utf-8")
    (tmp_path / "out").mkdir()
    copy = h.with_duration(source, 0.5, tmp_path / "out", [(r"name: x", "name: y")])
    assert copy == tmp_path / "out" / "s.yaml"
    assert copy.read_text(encoding="utf-8") == "name: y\nduration: 0.5\nunits: {a: {duration: 3}}\n"


def test_the_printed_table_aligns_its_columns():
    h = harness()
    text = h.table(["unit", "before", "after"], [["cell", "94.2", 65.4], ["the four", "198", 124]], "µs per step")
    assert text.splitlines() == ["µs per step",
                                 "  unit      before  after",
                                 "  --------  ------  -----",
                                 "  cell        94.2   65.4",
                                 "  the four     198    124"]
