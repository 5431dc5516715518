"""Run folders: streamed CSV of the recorded signals plus JSON metadata.

The CSV is written in chunks and flushed, so a run that fails or is
interrupted keeps everything recorded up to that point. Floats are written
with 17 significant digits (round-trip exact), so two runs of the same
scenario and seed produce identical bytes.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import platform
import sys
from importlib import metadata as _md
from pathlib import Path

import numpy as np

SIGNALS_FILE = "signals.csv"
METADATA_FILE = "metadata.json"
PACKAGES = ("telecosim", "fmpy", "pythonfmu", "numpy", "dartpy", "pin", "opencv-python-headless",
            "control", "matplotlib", "PyYAML")


def new_run_dir(runs_root: Path, name: str, out: Path | None = None) -> Path:
    """A fresh folder; an explicit --out must not exist or be empty. Never overwrites."""
    if out is not None:
        out = Path(out)
        if out.exists() and any(out.iterdir()):
            raise FileExistsError(f"{out}: output folder exists and is not empty (choose another --out)")
        out.mkdir(parents=True, exist_ok=True)
        return out
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    runs_root.mkdir(parents=True, exist_ok=True)
    for k in range(1, 1000):
        candidate = runs_root / (f"{name}-{stamp}" + (f"-{k}" if k > 1 else ""))
        try:
            candidate.mkdir()
            return candidate
        except FileExistsError:
            continue
    raise FileExistsError(f"{runs_root}: could not create a fresh run folder for {name}")


def package_versions() -> dict:
    versions = {}
    for pkg in PACKAGES:
        try:
            versions[pkg] = _md.version(pkg)
        except _md.PackageNotFoundError:
            versions[pkg] = None
    return versions


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=_jsonable) + "\n")
    os.replace(tmp, path)


def _jsonable(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


class Recorder:
    """Samples the simulation every `record_ticks` and streams rows to CSV.

    Rows are formatted and written in chunks of `chunk` rows: large chunks are cheapest per
    row, small ones bound the pause a write causes (a paced run uses REALTIME_CHUNK so that
    a write fits in the slack of one tick instead of stalling the loop for tens of ms).
    """

    CHUNK = 2000
    REALTIME_CHUNK = 8

    def __init__(self, run_dir: Path, scenario):
        self.run_dir = Path(run_dir)
        self.scenario = scenario
        self._file = None
        self._rows: list = []
        self.columns: list[str] = []
        self.rows_written = 0
        self.chunk = self.CHUNK

    def open(self, sim):
        self._plan = []
        columns = ["time"]
        for port in self.scenario.record:
            rt = sim.units[port.unit]
            if all(s.causality == "output" for s in port.scalars):
                positions = np.array([rt.out_index[s.name] for s in port.scalars])
                self._plan.append(("out", rt, positions))
            else:
                self._plan.append(("block", rt.loaded.block(port.scalars[0].type, port.vrs), None))
            columns += port.columns
        self._links = list(sim.links.items())
        for name, _ in self._links:
            columns += [f"net.{name}.count", f"net.{name}.age"]
        self.columns = columns
        self._file = open(self.run_dir / SIGNALS_FILE, "w", encoding="ascii", newline="\n")
        self._file.write(",".join(columns) + "\n")

    def sample(self, sim, tick: int):
        parts = [np.array([tick * self.scenario.base_step])]
        for kind, source, positions in self._plan:
            parts.append(source.outputs[positions] if kind == "out" else source.get())
        for _, link in self._links:
            parts.append(np.array([link.count, link.age(tick)]))
        self._rows.append(np.concatenate(parts))
        if len(self._rows) >= self.chunk:
            self.flush()

    def flush(self):
        if self._file is None or not self._rows:
            return
        np.savetxt(self._file, np.vstack(self._rows), fmt="%.17g", delimiter=",")
        self._file.flush()
        self.rows_written += len(self._rows)
        self._rows = []

    def close(self):
        if self._file is not None:
            self.flush()
            self._file.close()
            self._file = None


def load_signals(run_dir: Path) -> tuple[list[str], np.ndarray]:
    """Read a run's CSV back: (column names, data array with one row per sample)."""
    path = Path(run_dir) / SIGNALS_FILE
    with open(path) as f:
        columns = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return columns, data


def base_metadata(scenario, argv) -> dict:
    return {
        "scenario": str(scenario.path),
        "scenario_name": scenario.name,
        "scenario_text": scenario.path.read_text(encoding="utf-8"),
        "scenario_bases": {str(f): f.read_text(encoding="utf-8") for f in scenario.files
                           if f.resolve() != scenario.path.resolve()},
        "seed": scenario.seed,
        "base_step_s": scenario.base_step,
        "duration_s": scenario.duration,
        "record_every_s": scenario.record_every,
        "command": argv,
        "started": _dt.datetime.now().isoformat(timespec="seconds"),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "packages": package_versions(),
        "fmus": {u.name: {"fmu": str(u.fmu_path), "sha256": sha256(u.fmu_path),
                          "step_s": u.step} for u in scenario.units.values()},
        "completed": False,
    }
