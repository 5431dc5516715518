"""Parameter sweeps over scenario fields, run on Dask.

A sweep file names a base scenario and the fields to vary (dotted paths into
the scenario)::

    scenario: ../scenarios/haptic_loop.yaml   # relative to this file
    mode: grid                 # grid (all combinations) | random (`samples` draws)
    samples: 20                # random mode only
    seed: 1                    # random mode: which draws
    axes:
      channels.downlink.delay: [0.0, 0.1, 0.2]
      channels.downlink.loss.p: [0.0, 0.2]
      units.pspm.parameters.enabled: [true, false]
      seed: [1, 2]
    metrics: [passivity.min_margin_J]       # summary entries to tabulate and plot; bounds: sweep_report.py
    duration: 5.0              # optional override of every run's duration
    variants:                  # optional: whole-scenario variants, an axis `variant` (sweep_variants.py)
      pspm: {}                 # an overlay merged onto the base (as `extends:` merges), or a file holding one
      off: {units: {pspm: {parameters: {enabled: false}}}}

Each run is an in-memory scenario (`extends:` the base, or its variant's level, plus the run's values), kept as
a scenario file in its run folder (``runNNNN``, ``runNNNN_<variant>``) so that it can be rerun alone. Runs execute on a Dask
cluster: a local one by default (one process per worker), or an existing
scheduler (``--scheduler tcp://host:8786``). A failed run is recorded with its
error and does not stop the others; a sweep started again in the same folder
skips the runs that completed. The results (``orchestrator/post/sweep_report.py``): ``summary.csv``,
one figure per metric showing every swept axis (bounds marked) and ``report.md``.
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from telecosim.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_FAILED, BadInput
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.post.sweep_report import (VARIANT, check_metric_names, label, metric, parse_metrics,
                                                      plot_summary, write_summary)
from telecosim.orchestrator.core.yamlsource import (Mapping, Replace, ScenarioError, finite_number, is_file,
                                                    load_scenario_tree, load_yaml, plain)
from telecosim.orchestrator.front.runner import load_scenario, run_to_folder
from telecosim.orchestrator.front.sweep_variants import (LAYER_FILE, MAX_NODES, count_nodes, parse_variants,
                                                         variant_layer)

SCHEDULER_TIMEOUT_S = 10


class SchedulerUnreachable(BadInput):
    """The --scheduler given does not answer."""

SWEEP_FIELDS = {"scenario", "mode", "samples", "seed", "axes", "metrics", "duration", "variants"}
DONE = "metadata.json"
MAX_RUNS = 1000          # a larger sweep needs --max-runs: a typo in a grid should not start a day of runs
MAX_AXIS_NODES = MAX_NODES  # values (with everything nested in them) over all axes: YAML aliases cannot blow up


# ---------------------------------------------------------------- the sweep file

def _fail(path, node, key, expected, got=None):
    return ScenarioError(path, node.line_of(key), key, expected, got)


def _positive_int(root, key, path, default):
    value = root.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise _fail(path, root, key, "a positive integer", value)
    return value


def parse_sweep(path: Path, max_runs: int = MAX_RUNS) -> dict:
    path = Path(path).resolve()
    root = load_yaml(path)
    if not isinstance(root, Mapping):
        raise ScenarioError(path, 1, "(top level)", "a mapping of sweep fields", type(root).__name__)
    unknown = [k for k in root if k not in SWEEP_FIELDS]
    if unknown:
        raise _fail(path, root, unknown[0], f"one of {sorted(SWEEP_FIELDS)}")
    base = root.get("scenario")
    if not isinstance(base, str) or not is_file(path.parent / base):
        raise _fail(path, root, "scenario", "an existing base scenario file", base)
    budget = [MAX_AXIS_NODES]
    variants = parse_variants(root, path, budget)
    axes = _parse_axes(root, path, budget, variants_only=bool(variants))
    if variants:
        axes = {VARIANT: list(variants), **axes}     # the variant is an axis: crossed with the others, outermost
    mode = root.get("mode", "grid")
    if mode not in ("grid", "random"):
        raise _fail(path, root, "mode", "'grid' or 'random'", mode)
    samples = _positive_int(root, "samples", path, 10)
    seed = root.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail(path, root, "seed", "a non-negative integer", seed)
    metrics = parse_metrics(root, path)
    if not isinstance(metrics, list) or not all(isinstance(m, str) and "." in m for m in metrics):
        raise _fail(path, root, "metrics", "a list of 'analysis.key' names", metrics)
    duration = root.get("duration")
    if duration is not None and (not finite_number(duration) or duration <= 0):
        raise _fail(path, root, "duration", "a positive, finite number of seconds", duration)
    runs = math.prod(len(v) for v in axes.values()) if mode == "grid" else samples
    if runs > max_runs:
        raise _fail(path, root, "axes" if mode == "grid" else "samples",
                    f"at most {max_runs} runs (this sweep has {runs}; give --max-runs {runs} to run it anyway)")
    return {"path": path, "base": (path.parent / base).resolve(), "axes": axes, "mode": mode, "samples": samples,
            "seed": seed, "metrics": metrics, "duration": duration, "runs": runs, "variants": variants,
            "scenario_line": root.line_of("scenario")}


def _parse_axes(root, path, budget: list, variants_only: bool = False) -> dict:
    """The `axes` field (which may be left out of a sweep over variants alone)."""
    if variants_only and "axes" not in root:
        return {}
    axes = root.get("axes")
    if not isinstance(axes, Mapping) or not axes:
        raise _fail(path, root, "axes", "a mapping of field path -> list of values", axes)
    for key, values in axes.items():
        if key == VARIANT:
            raise ScenarioError(path, axes.line_of(key), f"axes.{key}", "a field path of the scenario (whole-"
                                "scenario variants are listed under `variants:`, which makes the `variant` axis)")
        if not isinstance(key, str) or not isinstance(values, list) or not values:
            raise ScenarioError(path, axes.line_of(key), f"axes.{key}", "a non-empty list of values", values)
        try:
            count_nodes(values, budget)
        except (OverflowError, RecursionError):
            raise ScenarioError(path, axes.line_of(key), f"axes.{key}",
                                f"at most {MAX_AXIS_NODES} values over all axes, nested ones included "
                                "(YAML aliases count each time they are used)") from None
    return {k: plain(v) for k, v in axes.items()}


def run_points(sweep: dict) -> list[dict]:
    """The sweep's points: dicts of field path (or `variant`) -> value, in a fixed order."""
    names = list(sweep["axes"])
    if sweep["mode"] == "grid":
        return [dict(zip(names, combo)) for combo in itertools.product(*sweep["axes"].values())]
    rng = np.random.default_rng(sweep["seed"])
    return [{n: sweep["axes"][n][int(rng.integers(len(sweep["axes"][n])))] for n in names}
            for _ in range(sweep["samples"])]


def nested_override(point: dict) -> dict:
    """{'channels.downlink.delay': 0.1} -> {'channels': {'downlink': {'delay': 0.1}}}."""
    out: dict = {}
    for dotted, value in point.items():
        node = out
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node.setdefault(key, {})
        node[leaf] = value
    return out


class _RunDumper(yaml.SafeDumper):
    pass


_RunDumper.add_representer(Replace, lambda dumper, data: dumper.represent_mapping("!replace", dict(data)))


def run_folder(point: dict, index: int) -> str:
    """run0007, or run0007_<variant> in a sweep over variants (also the run's scenario name)."""
    return f"run{index:04d}" + (f"_{point[VARIANT]}" if VARIANT in point else "")


def run_mapping(sweep: dict, point: dict, index: int) -> dict:
    """One run as an in-memory scenario: ``extends:`` the base (or, in a sweep over variants, its variant's level
    in the run folder, ``variant.yaml``) plus the run's values (an axis value that is a mapping replaces the
    base's mapping whole, as ``!replace`` does in a file)."""
    values = {k: Replace(v) if isinstance(v, dict) else v for k, v in point.items() if k != VARIANT}
    override = nested_override(values)
    override.update(extends=LAYER_FILE if VARIANT in point else str(sweep["base"]), name=run_folder(point, index))
    if sweep["duration"] is not None:
        override["duration"] = sweep["duration"]
    return override


def run_document(sweep: dict, point: dict, index: int) -> str:
    """The same run as YAML: the record a run folder keeps (and reruns alone)."""
    return yaml.dump(run_mapping(sweep, point, index), Dumper=_RunDumper, sort_keys=True)


def run_layers(sweep: dict, point: dict) -> dict:
    """The files a run's scenario.yaml extends inside its folder: {'variant.yaml': its text} in a sweep over
    variants, else none. The variant's level ``extends:`` the base, so the loader merges base, variant, run."""
    if VARIANT not in point:
        return {}
    layer = variant_layer(sweep["variants"][point[VARIANT]], sweep["base"])
    return {LAYER_FILE: yaml.dump(layer, Dumper=_RunDumper, sort_keys=False)}


def fingerprint(scenario_path: Path) -> str:
    """What a run runs: its scenario merged over its bases, as they read now."""
    return tree_fingerprint(load_scenario_tree(scenario_path)[0])


def tree_fingerprint(root) -> str:
    """The fingerprint of a merged scenario tree (a run's: ``Scenario.raw``, not parsed again)."""
    return hashlib.sha256(json.dumps(plain(root), sort_keys=True, default=repr).encode()).hexdigest()


# ---------------------------------------------------------------- one run (on a worker)

def execute_run(text: str, out_dir: str, mapping: dict | None = None, layers: dict | None = None) -> dict:
    """Run one point of the sweep into `out_dir` (made here, when the run starts): the scenario is the
    in-memory ``mapping``; ``text``, its YAML, is kept there as the record of what ran; ``layers`` (file name ->
    text: ``run_layers``) are written there first, for the scenario extends them.

    Never raises: errors come back in the result."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    try:
        if out.exists():
            shutil.rmtree(out)                    # an interrupted or stale run starts again from nothing
        out.mkdir(parents=True)
        for name, layer_text in (layers or {}).items():
            (out / name).write_text(layer_text, encoding="utf-8")
        path = out / "scenario.yaml"
        path.write_text(text, encoding="utf-8")
        scenario = load_scenario(mapping, origin=path) if mapping is not None else load_scenario(path)
        meta = run_to_folder(scenario, out, ["sweep", str(path)], plots=False,
                             metadata={"sweep_fingerprint": tree_fingerprint(scenario.raw)})
        return {"completed": bool(meta["completed"]), "error": meta["error"],
                "summary": meta.get("summary", {}), "wall_s": time.perf_counter() - t0}
    except Exception as e:  # noqa: BLE001 — a failed run is a result, not the sweep's end
        if out.is_dir():
            (out / "error.txt").write_text(f"{type(e).__name__}: {e}\n", encoding="utf-8")
        return {"completed": False, "error": f"{type(e).__name__}: {e}", "summary": {},
                "wall_s": time.perf_counter() - t0}


def previous_result(folder: Path, text: str, log=print, layers: dict | None = None):
    """The result a folder holds, if it completed running exactly what the sweep asks now."""
    try:
        data = json.loads((folder / DONE).read_text(encoding="utf-8"))
        ran = (folder / "scenario.yaml").read_text(encoding="utf-8")
        ran_layers = {name: (folder / name).read_text(encoding="utf-8") for name in layers or {}}
    except (OSError, ValueError):
        return None                               # missing, truncated or unreadable: run it (again)
    if not isinstance(data, dict) or not data.get("completed"):
        return None
    if (ran != text or ran_layers != (layers or {})
            or data.get("sweep_fingerprint") != fingerprint(folder / "scenario.yaml")):
        log(f"{folder.name}: what it ran differs from what the sweep asks now (values, duration, base "
            f"scenario, variant or axis order changed): running it again")
        return None
    return {"completed": True, "error": None, "summary": data.get("summary", {}), "wall_s": 0.0, "resumed": True}


# ---------------------------------------------------------------- the sweep

def run_sweep(sweep: dict, out: Path, workers: int = 2, scheduler: str | None = None, log=print) -> list[dict]:
    """Run every point not done yet; write summary.csv and the plots, also when interrupted (then re-raise)."""
    out.mkdir(parents=True, exist_ok=True)
    rows, pending = [], []
    for k, point in enumerate(run_points(sweep)):
        folder = out / run_folder(point, k)
        text, layers = run_document(sweep, point, k), run_layers(sweep, point)
        row = {"run": k, "folder": folder.name, **point}
        rows.append(row)
        done = previous_result(folder, text, log, layers) if folder.is_dir() else None
        if done is not None:
            row.update(done)
        else:
            pending.append((row, text, str(folder), run_mapping(sweep, point, k), layers))
    log(f"{len(rows)} runs, {len(rows) - len(pending)} already done, {len(pending)} to run")
    try:
        if pending:
            _run_on_dask(pending, workers, scheduler, log)
    except KeyboardInterrupt:
        for row, *_ in pending:
            row.setdefault("completed", False)
            row.setdefault("error", "interrupted before it finished")
        raise
    finally:
        write_summary(sweep, rows, out)
    return rows


def _run_on_dask(pending, workers, scheduler, log):
    from dask.distributed import Client, LocalCluster, as_completed
    cluster = None if scheduler else LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                  dashboard_address=None)
    try:
        client = Client(scheduler or cluster, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError) as e:
        if cluster is not None:
            cluster.close()
        raise SchedulerUnreachable(f"--scheduler {scheduler}: cannot connect ({e})") from None
    try:
        futures = {client.submit(execute_run, text, folder, mapping, layers, pure=False): row
                   for row, text, folder, mapping, layers in pending}
        for n, future in enumerate(as_completed(futures), start=1):
            row = futures[future]
            row.update(future.result())
            state = "ok" if row["completed"] else f"FAILED: {row['error']}"
            log(f"[{n}/{len(pending)}] {row['folder']} {state} ({row['wall_s']:.1f} s)")
    finally:
        with interrupts.shielded():
            client.close()
            if cluster is not None:
                cluster.close()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="telecosim sweep", description="run a parameter sweep on Dask")
    p.add_argument("sweep")
    p.add_argument("--out", help="sweep folder (default runs/sweeps/<file stem>); rerun to resume")
    p.add_argument("--workers", type=_at_least_one, default=2, help="local worker processes (default 2)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--max-runs", type=_at_least_one, default=MAX_RUNS,
                   help=f"refuse a sweep of more runs than this (default {MAX_RUNS})")
    return p


def _at_least_one(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {value}")
    return value


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    out = Path(args.out) if args.out else Path("runs") / "sweeps" / Path(args.sweep).stem
    try:
        sweep = parse_sweep(Path(args.sweep), args.max_runs)
        if out.exists() and not out.is_dir():
            raise BadInput(f"--out {out}: exists and is not a folder")
        validate_base(sweep)
        if args.scheduler:
            check_scheduler(args.scheduler)      # before anything is written
        rows = run_sweep(sweep, out, workers=args.workers, scheduler=args.scheduler)
    except BadInput as e:
        print(f"telecosim sweep: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as e:
        print(f"telecosim sweep: {interrupts.reason(e)}: stopped; the finished runs are in "
              f"{out / 'summary.csv'}", file=sys.stderr)
        return EXIT_RUN_FAILED
    failed = [r for r in rows if not r.get("completed")]
    print(f"sweep: {len(rows) - len(failed)} of {len(rows)} runs completed; summary: {out / 'summary.csv'}")
    return EXIT_OK if not failed else EXIT_RUN_FAILED


def validate_base(sweep: dict) -> None:
    """The base scenario and each variant, checked once before any run (building their FMUs if stale), and the
    metrics against what their analyses report (every variant's, in a sweep over variants)."""
    try:
        base = load_scenario(sweep["base"])
    except ScenarioError as e:
        raise ScenarioError(sweep["path"], sweep["scenario_line"], "scenario", "a valid base scenario",
                            _Said(str(e))) from None
    variants = sweep.get("variants") or {}
    if not variants:
        check_metric_names(sweep, base.summary)
    for variant in variants.values():
        origin = Path(variant.source) if variant.source != "inline" else sweep["path"]
        try:
            scenario = load_scenario(variant_layer(variant, sweep["base"]), origin=origin)
        except ScenarioError as e:
            raise ScenarioError(sweep["path"], variant.line, f"variants.{variant.name}",
                                "an overlay that makes a valid scenario of the base", _Said(str(e))) from None
        check_metric_names(sweep, scenario.summary, whose=f"variant {variant.name!r}'s")


class _Said(str):
    def __repr__(self):
        return str(self)


def check_scheduler(address: str) -> None:
    """Connect to a Dask scheduler once and leave: unreachable is bad input, said before any file is written."""
    from dask.distributed import Client
    try:
        Client(address, timeout=SCHEDULER_TIMEOUT_S).close()
    except (OSError, TimeoutError) as e:
        raise SchedulerUnreachable(f"--scheduler {address}: cannot connect ({e})") from None
