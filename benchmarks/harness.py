"""What every benchmark shares: scenario copies, other trees, alternating runs, medians, a printed table.

The benchmarks are plain scripts (``.venv/bin/python benchmarks/NAME.py``); Python puts this folder
first on their path, so ``import harness`` finds this module and ``import orchestrator`` the installed
project (the editable install of the working tree). Nothing here edits ``sys.path``: another tree's
code runs in a child interpreter started in that tree (``run_python``), which then imports it first.

The machines here are shared and noisy (a run varies by tens of per cent from minute to minute), so a
comparison is one invocation that alternates the variants run by run (``alternate``) and quotes
medians (``medians``); only figures of one invocation compare.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable, Iterable, Iterator, Mapping, Sequence

ROOT = Path(__file__).resolve().parents[1]      # the working tree (the benchmarks live in a checkout)
SCENARIOS = ROOT / "scenarios"
RERUN_ENV = "TELECOSIM_BENCHMARK_TREE"          # set in a child that `rerun_in` started


# ------------------------------------------------------------------------------------- scenarios

def with_duration(scenario: Path, seconds: float, folder: Path, substitutions=()) -> Path:
    """`folder/<name>`: the scenario's text with `duration: seconds`, then each (pattern, replacement)."""
    text = re.sub(r"^duration:.*$", f"duration: {seconds}", Path(scenario).read_text(encoding="utf-8"),
                  count=1, flags=re.M)
    for pattern, replacement in substitutions:
        text = re.sub(pattern, replacement, text)
    path = Path(folder) / Path(scenario).name
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------------------------- trees

def git(*args: str, cwd: Path = ROOT) -> str:
    """A git command's standard output; a failure as a message naming the command (exit 2)."""
    proc = subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, encoding="utf-8")
    if proc.returncode != 0:
        raise SystemExit(f"git {' '.join(args)}: {proc.stderr.strip() or 'failed'}")
    return proc.stdout


def source_at(rev: str, path: str, repo: Path = ROOT) -> str:
    """The text of `path` (relative to the repository) at git revision `rev`."""
    return git("show", f"{rev}:{path}", cwd=repo)


def build(tree: Path) -> None:
    """Build the FMUs of `tree` with that tree's own code (into its build/)."""
    run_python(tree, "from telecosim.orchestrator.front.build import build_project; build_project(log=None)",
               json_result=False)


@contextlib.contextmanager
def checkout(ref: str, repo: Path = ROOT, built: bool = True) -> Iterator[Path]:
    """Git revision `ref` checked out into a temporary worktree (its FMUs built), removed afterwards."""
    folder = Path(tempfile.mkdtemp(prefix="telecosim-tree-"))
    tree = folder / re.sub(r"\W", "_", ref)
    try:
        git("worktree", "add", "--detach", "--quiet", str(tree), ref, cwd=repo)
        if built:
            build(tree)
        yield tree
    finally:
        subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)], capture_output=True)
        subprocess.run(["git", "-C", str(repo), "worktree", "prune"], capture_output=True)
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def trees(refs: Mapping[str, str | None], repo: Path = ROOT, built: bool = True) -> Iterator[dict[str, Path]]:
    """{label: tree}: each ref checked out (`checkout`), None meaning the working tree itself."""
    with contextlib.ExitStack() as stack:
        yield {label: repo if ref is None else stack.enter_context(checkout(ref, repo, built))
               for label, ref in refs.items()}


def tree_env(tree: Path, **extra: str) -> dict[str, str]:
    """The environment of a child that runs `tree`'s code (its grandchildren too: the Vision worker)."""
    return dict(os.environ, PYTHONPATH=str(tree), **extra)


def run_python(tree: Path, code: str, *args, env: Mapping[str, str] | None = None, cwd: Path | None = None,
               json_result: bool = True):
    """`python -c code args` in a fresh interpreter running `tree`'s code; the last stdout line as JSON.

    Started in `tree` (``-c`` puts the current folder first on the path), so `tree`'s packages are the
    ones imported, not the installed working tree's. A failure is a message with the end of its stderr."""
    proc = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                          encoding="utf-8", cwd=cwd or tree, env=dict(env) if env is not None else tree_env(tree))
    if proc.returncode != 0:
        raise SystemExit(f"run in {tree} failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    if not json_result:
        return proc.stdout
    lines = proc.stdout.strip().splitlines()
    if not lines:
        raise SystemExit(f"run in {tree} printed nothing:\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1])


def runs_code_of(tree: Path) -> bool:
    """Whether this interpreter imports the project from `tree` (its orchestrator folder is there)."""
    import importlib.util
    spec = importlib.util.find_spec("telecosim.orchestrator")
    return bool(spec and spec.origin) and Path(spec.origin).resolve().is_relative_to(Path(tree).resolve())


def rerun_in(tree: Path, script: str | Path, argv: Sequence[str]) -> int:
    """`script argv` again in a child interpreter that imports `tree`'s code (its exit code): how a
    script that runs in-process measures another checkout without touching its own search path."""
    if os.environ.get(RERUN_ENV) == str(tree):          # the child did not find the tree's code either
        raise SystemExit(f"{tree}: no project there to run (expected its telecosim/ and orchestrator/ folders)")
    return subprocess.run([sys.executable, str(script), *argv], cwd=tree,
                          env=tree_env(tree, **{RERUN_ENV: str(tree)})).returncode


# ------------------------------------------------------------------------------------- runs

def rotation(labels: Sequence[str], round_: int) -> list[str]:
    """The order of round `round_`: the labels rotated by the round, so each is first in turn."""
    k = round_ % len(labels) if labels else 0
    return list(labels[k:]) + list(labels[:k])


def alternate(variants: Mapping[str, Callable[[int], object]], repeats: int,
              log: Callable[[str, int, object], None] | None = None) -> dict[str, list]:
    """Run every variant once per round, `repeats` rounds, the order rotating (`rotation`).

    `variants` maps a label to a function of the round number; returns {label: [result per round]}
    in the variants' order. `log(label, round, result)` is called after each run."""
    results = {label: [] for label in variants}
    for r in range(repeats):
        for label in rotation(list(variants), r):
            result = variants[label](r)
            results[label].append(result)
            if log:
                log(label, r, result)
    return results


def median(values: Iterable, key: str | int | Callable | None = None) -> float:
    """The median of `values`, or of each value's `key` (a dict key or index, or a function)."""
    if key is not None:
        pick = key if callable(key) else (lambda v: v[key])
        values = (pick(v) for v in values)
    values = list(values)
    if not values:
        raise ValueError("median of no values")
    return statistics.median(values)


def medians(results: Mapping[str, Iterable], key: str | int | Callable | None = None) -> dict[str, float]:
    """{label: median} of `alternate`'s results."""
    return {label: median(values, key) for label, values in results.items()}


def load_average() -> str:
    """The 1-minute load average, for the heading of a table (what the figures were measured under)."""
    try:
        return f"{os.getloadavg()[0]:.1f}"
    except OSError:
        return "n/a"


# ------------------------------------------------------------------------------------- output

def table(headers: Sequence[str], rows: Iterable[Sequence], title: str | None = None) -> str:
    """The table every benchmark prints: a title line, the headers, a rule, one line per row; the first
    column left-aligned, the others right-aligned; a cell is shown as given (a float to 4 digits)."""
    cells = [[str(h) for h in headers]] + [[f"{c:.4g}" if isinstance(c, float) else str(c) for c in row]
                                           for row in rows]
    widths = [max(len(row[i]) for row in cells if i < len(row)) for i in range(len(headers))]

    def line(row):
        return "  " + "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths)))

    out = ([title] if title else []) + [line(cells[0]), "  " + "  ".join("-" * w for w in widths)]
    return "\n".join(out + [line(row) for row in cells[1:]])


def print_table(headers: Sequence[str], rows: Iterable[Sequence], title: str | None = None) -> None:
    print(table(headers, rows, title), flush=True)
