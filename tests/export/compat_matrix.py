"""The compatibility matrix of docs/export.md (issue 29): which tool runs which exported FMU and system, and
which kinds of foreign FMU our master runs. Every cell is the outcome of a run made here; none is written by hand.

    python tests/export/compat_matrix.py           # run everything, print the tables
    python tests/export/compat_matrix.py --write   # ... and write them into docs/export.md between the markers

tests/export/test_compat_matrix.py runs the same and checks that the committed tables are what it gives.

The tools: fmpy's ``simulate_fmu`` and ``fmpy.ssp.simulate_ssp`` (in a child process, as a tool is), libcosim
(libcosimpy, in an interpreter without this project: only libcosim loads the FMUs), our master
(``telecosim.run`` of a scenario naming the FMU, or of the SSP read back) and the bare C host tests/export/host.c.
A cell says ``✓`` (ran to the end, every output finite), ``✗`` and why (the tool's or the FMU's own words), or
``—`` (the tool does not take that kind of file). A tool that is not installed gives ``not installed``.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import re
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from export_helpers import compile_host, extract, model_description, run_host, third_party_python  # noqa: E402

DOC = ROOT / "docs" / "export.md"
BEGIN, END = "<!-- compat-matrix:begin (tests/export/compat_matrix.py --write) -->", "<!-- compat-matrix:end -->"
FIXTURES = ROOT / "tests" / "fixtures" / "units"
STEPS = 10                                   # steps of each FMU alone, at its default step
SYSTEMS = {"haptic_loop": 1.0, "experiment1": 0.1}   # exported with --network-fmus; seconds run by each tool
SYSTEM_STEP = 0.001                          # the one step of the tools that step every FMU alike
PASS, NOT_APPLICABLE, NOT_INSTALLED = "✓", "—", "not installed"
TOOLS = ("fmpy simulate_fmu", "fmpy.ssp", "libcosim", "telecosim", "host.c")


def failed(reason: str) -> str:
    """A ✗ cell: the reason on one line, without the run's temporary paths or a table's bars."""
    reason = re.sub(r"/\S*/", "", " ".join(reason.split())).replace("|", "/")
    return f"✗ {reason[:160]}"


def exit_status(code: int) -> str:
    """How a process without a message ended: its signal's name, or its exit status."""
    if code < 0:
        import signal
        return f"crashed ({signal.Signals(-code).name})"
    return f"exit status {code}"


def last_error_line(text: str) -> str:
    """The last exception a tool's output names (the FMU's own, before the tool's FMI call error), else its
    last line that says error or failed."""
    lines = [ln.strip() for ln in text.splitlines() if not ln.startswith("SSP ")]
    raised = [ln for ln in lines if re.match(r"[\w.]*(Error|Exception): ", ln) and "FMICallException" not in ln]
    said = [ln for ln in lines if re.search(r"[Ee]rror|failed|Fatal", ln)]
    return (raised or said or lines or ["no output"])[-1]


# --------------------------------------------------------------------------- the tools

def fmpy_simulate(fmu: Path, steps: int = STEPS) -> str:
    """fmpy's validation and ``simulate_fmu`` (bare_checker.py: the same checker as the bare-environment test)."""
    proc = subprocess.run([sys.executable, str(HERE / "bare_checker.py"), str(steps), str(fmu)],
                          capture_output=True, text=True, encoding="utf-8", timeout=600)
    lines = [json.loads(ln.partition(" ")[2]) for ln in proc.stdout.splitlines() if ln.startswith("CHECK ")]
    if proc.returncode != 0 or len(lines) != 2:
        return failed(last_error_line(proc.stderr + proc.stdout))
    r = lines[1]
    if "error" in r:
        return failed(r["error"])
    if r["problems"]:
        return failed(f"validation: {r['problems'][0]}")
    return PASS if r["rows"] == steps + 1 and r["finite"] else failed(f"{r['rows']} rows, finite: {r['finite']}")


def host_c(host: Path, fmu: Path, work: Path) -> str:
    unzipdir = extract(fmu, work / f"host-{fmu.parent.name}-{fmu.stem}")
    fmi3 = model_description(unzipdir).fmiVersion.startswith("3")
    run = run_host(host, unzipdir, STEPS, extra=["--fmi3"] if fmi3 else [])
    if run.returncode != 0 or not run.rows:
        return failed(last_error_line(run.stderr))
    return PASS if all(math.isfinite(x) for x in run.last.values()) else failed(f"non-finite outputs {run.last}")


def libcosim_fmu(python: Path | None, fmu: Path, work: Path) -> str:
    if python is None:
        return NOT_INSTALLED
    step = float(model_description(fmu).defaultExperiment.stepSize)
    return _libcosim(python, ["--fmu", str(fmu), repr(STEPS * step), repr(step)], work)


def libcosim_ssp(python: Path | None, ssp: Path, duration: float, work: Path) -> str:
    if python is None:
        return NOT_INSTALLED
    return _libcosim(python, [str(ssp), repr(duration), repr(SYSTEM_STEP)], work)


def _libcosim(python: Path, args: list, work: Path) -> str:
    work.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([str(python), str(HERE / "libcosim_driver.py"), *args], cwd=work, capture_output=True,
                          text=True, encoding="utf-8", timeout=900)
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        return failed(last_error_line(proc.stderr) if proc.stderr.strip() else exit_status(proc.returncode))
    return PASS if json.loads(lines[-1])["completed"] else failed("simulate_until did not complete")


def fmpy_ssp(ssp: Path, duration: float, exchange_initial_outputs: bool = False) -> str:
    """fmpy.ssp.simulate_ssp in a child process (_fmpy_ssp_child): Jacobi, one step for every FMU.
    ``exchange_initial_outputs``: its loop with one exchange of the outputs of initialization mode before its
    first step (what libcosim does), to tell that exchange from the rest of fmpy's master."""
    extra = ["--exchange-initial-outputs"] if exchange_initial_outputs else []
    proc = subprocess.run([sys.executable, str(Path(__file__)), "--fmpy-ssp", str(ssp), repr(duration), *extra],
                          capture_output=True, text=True, encoding="utf-8", timeout=900)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("SSP ")]
    if not lines:
        return failed(last_error_line(proc.stderr + proc.stdout))
    r = json.loads(lines[-1][4:])
    if r["ok"]:
        return PASS if r["finite"] else failed("non-finite outputs")
    why = last_error_line(proc.stdout + proc.stderr) if r["where"] else r["error"]
    return failed(f"{r['where']}: {why}" if r["where"] else why)


def _fmpy_ssp_child(ssp: str, duration: float, exchange_initial_outputs: bool) -> None:
    """In the child: run the SSP, say where it failed (the component and time of the failing step)."""
    import numpy as np
    from fmpy.ssp import simulation
    current, components, connections = {}, [], []
    instantiate, step, connect = simulation.instantiate_fmu, simulation.do_step, simulation.get_connections

    def instantiate_fmu(component, *args, **kwargs):
        instantiate(component, *args, **kwargs)
        components.append(component)

    def get_connections(system):
        connections.extend(connect(system))
        return connections

    def do_step(component, time, step_size):
        if exchange_initial_outputs and not current:   # before the first step: outputs -> connected inputs
            for c in components:
                for connector in (k for k in c.connectors if k.kind == "output"):
                    connector.value = simulation.get_value(c, connector.name)
            for start, end in connections:
                end.value = start.value
        current.update(component=component.name, time=time)
        step(component, time, step_size)

    simulation.instantiate_fmu, simulation.do_step, simulation.get_connections = \
        instantiate_fmu, do_step, get_connections
    try:
        rows = simulation.simulate_ssp(ssp, stop_time=duration, step_size=SYSTEM_STEP)
        finite = all(np.isfinite(rows[n]).all() for n in rows.dtype.names if rows[n].dtype.kind == "f")
        result = {"ok": True, "finite": bool(finite)}
    except Exception as e:  # noqa: BLE001 - the failure is the result
        where = f"{current['component']} at t = {current['time']:g} s" if current else ""
        result = {"ok": False, "where": where, "error": f"{type(e).__name__}: {e}"}
    print("SSP " + json.dumps(result), flush=True)


def telecosim_fmu(fmu: Path, work: Path, steps: int = STEPS, parameters: dict | None = None) -> str:
    """Our master running the FMU alone (a scenario naming it by path), its inputs at their start values."""
    step = float(model_description(fmu).defaultExperiment.stepSize)
    unit = {"fmu": str(fmu.resolve()), "step": step, **({"parameters": parameters} if parameters else {})}
    doc = {"name": f"alone_{fmu.stem}", "duration": steps * step, "units": {"unit": unit}}
    return _telecosim(doc, work / f"alone-{fmu.parent.name}-{fmu.stem}.yaml")


def telecosim_ssp(ssp: Path, duration: float, work: Path) -> str:
    """Our master running the system of the SSP, read back (orchestrator/fmi/ssp_read.py)."""
    import yaml
    from telecosim.orchestrator.fmi.ssp_read import scenario_yaml_from_ssp
    path = scenario_yaml_from_ssp(ssp, work / f"ssp-{ssp.stem}", duration=duration)
    return _telecosim(yaml.safe_load(path.read_text(encoding="utf-8")), path)


def _telecosim(doc: dict, origin: Path) -> str:
    from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
    try:
        run = run_in_memory(load_scenario(doc, build=False, origin=origin))
    except Exception as e:  # noqa: BLE001 - the failure is the result
        return failed(f"{type(e).__name__}: {e}")
    summary = run.summary
    if not summary["completed"]:
        return failed(str(summary["error"]))
    terminated = summary.get("terminated")
    if terminated:
        return f"{PASS} ends at its request, t = {terminated['time']:g} s"
    last = [x for x in run.data[-1] if isinstance(x, float)]
    return PASS if all(map(math.isfinite, last)) else failed("non-finite outputs")


# --------------------------------------------------------------------------- what is run

@dataclass
class Row:
    name: str
    kind: str
    cells: dict


def our_fmus(work: Path) -> list[tuple[str, Path]]:
    """(label, path) of every exported FMU: the FMI 2.0 ones, then every unit's FMI 3.0 copy."""
    from telecosim.orchestrator.fmi.export import export
    result = export([], work / "fmus", log=None)
    return ([(f"{f.name}", f.path) for f in result.fmus]
            + [(f"{path.stem}", path) for path, _ in sorted(result.fmi3)])


def our_systems(work: Path) -> list[tuple[str, Path]]:
    from telecosim.orchestrator.fmi.export import export
    return [(name, export([], work / name, ROOT / "scenarios" / f"{name}.yaml", network_fmus=True, log=None).ssp.path)
            for name in SYSTEMS]


def fmu_rows(work: Path, host: Path | None, cosim: Path | None) -> list[Row]:
    rows = []
    for label, fmu in our_fmus(work):
        version = model_description(fmu).fmiVersion
        rows.append(Row(label, f"FMU, FMI {version}", {
            "fmpy simulate_fmu": fmpy_simulate(fmu), "fmpy.ssp": NOT_APPLICABLE,
            "libcosim": libcosim_fmu(cosim, fmu, work / "libcosim"), "telecosim": telecosim_fmu(fmu, work),
            "host.c": host_c(host, fmu, work) if host else NOT_INSTALLED}))
    for name, ssp in our_systems(work):
        duration = SYSTEMS[name]
        rows.append(Row(f"{name}.ssp", f"SSP 1.0, {duration:g} s", {
            "fmpy simulate_fmu": NOT_APPLICABLE, "fmpy.ssp": fmpy_ssp(ssp, duration),
            "libcosim": libcosim_ssp(cosim, ssp, duration, work / "libcosim"),
            "telecosim": telecosim_ssp(ssp, duration, work), "host.c": NOT_APPLICABLE}))
    return rows


#: the foreign fixtures: (name, what it stands for, its sources, platform folder, parameters of the run)
FOREIGN = [
    ("Foreign", "FMI 2.0, every type (Real, Integer, Boolean, String, Enumeration)", ["Foreign/foreign.c"],
     "linux64", {}),
    ("Foreign3", "FMI 3.0, every type (Float32/64, Int8-UInt64, Boolean, String, Binary, Enumeration, arrays, "
     "an unused Clock)", ["Foreign3/foreign3.c", "Foreign3/stubs3.c"], "x86_64-linux", {}),
    ("Stair2", "FMI 2.0, asks to end the run (fmi2Discard + fmi2Terminated)", ["Stair2/stair2.c"], "linux64",
     {"stop_at": 1.0}),
    ("Stair3", "FMI 3.0, asks to end the run (terminateSimulation)", ["Foreign3/foreign3.c", "Foreign3/stubs3.c"],
     "x86_64-linux", {"stop_at": 1.0}),
]


def foreign_fmu(name: str, sources: list, platform: str, work: Path) -> Path:
    """A hand-written fixture FMU: its C sources compiled, zipped with its modelDescription.xml."""
    from telecosim.fmus.builder.native import fmi_include_dir
    work.mkdir(parents=True, exist_ok=True)
    binary = work / f"{name}.so"
    paths = [FIXTURES / s for s in sources]
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", "-Wno-unused-parameter",
                    "-I", str(fmi_include_dir()), "-I", str(paths[0].parent), *map(str, paths),
                    "-o", str(binary), "-lm"], check=True)
    fmu = work / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(FIXTURES / name / "modelDescription.xml", "modelDescription.xml")
        zf.write(binary, f"binaries/{platform}/{name}.so")
    return fmu


def probe_fmu(work: Path) -> Path:
    """Probe: a unit.yaml + model.c built by the project's native builder (a test-only unit)."""
    from telecosim.fmus.builder.native import build_native
    from telecosim.fmus.spec import load_spec
    work.mkdir(parents=True, exist_ok=True)
    return build_native(load_spec(FIXTURES / "Probe" / "unit.yaml"), work / "Probe.fmu", "0.0.0-test")


def foreign_rows(work: Path) -> list[Row]:
    rows = []
    for name, what, sources, platform, parameters in FOREIGN:
        fmu = foreign_fmu(name, sources, platform, work / "foreign")
        steps = 15 if parameters else STEPS   # past stop_at
        rows.append(Row(name, what, {"telecosim": telecosim_fmu(fmu, work, steps, parameters)}))
    rows.append(Row("Probe", "FMI 2.0, the project's native C layer from a unit.yaml (test-only unit)",
                    {"telecosim": telecosim_fmu(probe_fmu(work / "foreign"), work)}))
    return rows


# --------------------------------------------------------------------------- the tables

def table(rows: list[Row], first: str, tools) -> list[str]:
    lines = [f"| {first} | | " + " | ".join(tools) + " |", "|---|---|" + "---|" * len(tools)]
    return lines + [f"| {r.name} | {r.kind} | " + " | ".join(r.cells[t] for t in tools) + " |" for r in rows]


def tables(work: Path) -> str:
    """The matrix's markdown: everything run into ``work``."""
    work.mkdir(parents=True, exist_ok=True)
    host = compile_host(work / "host") if shutil.which("cc") else None
    cosim = third_party_python(work / "isolated") if importlib.util.find_spec("libcosimpy") else None
    ours = fmu_rows(work, host, cosim)
    foreign = foreign_rows(work)
    return "\n".join([
        f"Our FMUs ({STEPS} steps of each at its default step, inputs at their start values) and systems (the "
        f"scenario exported with `--network-fmus`, run for the time given, {SYSTEM_STEP:g} s steps where the tool "
        "steps every FMU alike):", "",
        *table(ours, "exported", TOOLS), "",
        "Foreign FMUs (the fixtures of tests/fixtures/units/, standing for other tools' FMUs) in our master:", "",
        *table(foreign, "fixture", ("telecosim",))])


def replace_between_markers(text: str, body: str, where: str = str(DOC)) -> str:
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(f"{where}: expected one '{BEGIN}' line followed by one '{END}' line")
    head, rest = text.split(BEGIN)
    return f"{head}{BEGIN}\n{body}\n{END}{rest.split(END, 1)[1]}"


def committed(text: str) -> str:
    """The tables between the markers of ``text``."""
    return text.split(BEGIN, 1)[1].split(END, 1)[0].strip("\n")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--write", action="store_true", help=f"write the tables into {DOC.relative_to(ROOT)}")
    p.add_argument("--work", type=Path, help="folder for the runs (default: a temporary one)")
    p.add_argument("--fmpy-ssp", nargs=2, metavar=("SSP", "DURATION"), help=argparse.SUPPRESS)
    p.add_argument("--exchange-initial-outputs", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.fmpy_ssp:
        _fmpy_ssp_child(args.fmpy_ssp[0], float(args.fmpy_ssp[1]), args.exchange_initial_outputs)
        return 0
    import tempfile
    with tempfile.TemporaryDirectory(prefix="telecosim-compat-") as tmp:
        body = tables(args.work or Path(tmp))
    print(body)
    if args.write:
        DOC.write_text(replace_between_markers(DOC.read_text(encoding="utf-8"), body), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
