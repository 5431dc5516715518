"""``telecosim export``: the project's FMUs (and a scenario's system as SSP) for other tools.

    telecosim export [UNITS...] --out DIR [--scenario S] [--network-fmus] [--ssv-files]

writes into DIR (absent or empty):

- ``<Name>.fmu`` for each unit named (default: the scenario's project units, or every
  unit), built first if missing or stale (``telecosim.fmus.builder.build_all``). Each is the
  built FMU plus, in the copy: a section "Using this FMU in another tool" in
  ``documentation/index.html`` (version, author, license, default experiment,
  requirements) and, for Python-backed units, ``resources/python_env.txt``: the
  libpython and Python executable of the exporting environment, read by the FMU's
  front end when its host process has no Python (see fmus/fmi_python/python_runtime.c).
  Every FMU is checked with ``fmpy.validation.validate_fmu``.
- ``fmi3/<Name>.fmu``: the same units as FMI 3.0 Co-Simulation: the native ones built from their model.c
  (fmus/builder/native.py), the Python-backed ones (Vision included) as their FMI 2.0 FMU plus an FMI 3.0
  layer over its front end (fmus/fmi_python/export_shim3.c, ``python_fmi3_fmu``).
- ``<scenario>.ssp`` with ``--scenario``: the SSP 1.0 archive of the scenario's system
  (orchestrator/fmi/ssp.py), with ``--network-fmus`` the channel connections going
  through ``NetworkChannel`` FMUs.
- ``README.txt``: what was exported, what each FMU needs, and what the SSP does not carry.

Exit codes as the rest of the CLI: 0 done, 1 the export failed (build, validation),
2 bad input (unknown unit, scenario error, non-empty output folder).
"""
from __future__ import annotations

import argparse
import ast
import html
import shutil
import sys
import sysconfig
import tempfile
import zipfile
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from telecosim import paths
from telecosim.errors import EXIT_BAD_INPUT, EXIT_OK, BadInput, BuildError
from telecosim.errors import EXIT_RUN_FAILED as EXIT_FAILED
from telecosim.fmus.builder import DEFAULT_OUT, build_all
from telecosim.fmus.builder.archive import write_fmu_archive
from telecosim.fmus.spec import all_specs

ENV_FILE = "resources/python_env.txt"
DOCS_URL_HINT = "docs/units.md and docs/export.md of the telecosim repository"

#: import name -> distribution (pip name) of the third-party packages the Python units use
DISTRIBUTIONS = {"numpy": "numpy", "yaml": "PyYAML", "pinocchio": "pin", "cv2": "opencv-python-headless",
                 "dartpy": "dartpy", "scipy": "scipy", "control": "control"}
#: always needed by a Python-backed FMU: the unit layer (fmus/fmi_python/pyunit.py, fmus/spec.py)
BASE_REQUIREMENTS = ("numpy", "PyYAML")


def _err(msg: str) -> None:
    print(f"telecosim export: error: {msg}", file=sys.stderr)


# ------------------------------------------------------------------ Python environment

def libpython_path() -> Path | None:
    """The shared libpython of the running interpreter, if it has one."""
    libdir = sysconfig.get_config_var("LIBDIR")
    if not libdir:
        return None
    for key in ("INSTSONAME", "LDLIBRARY"):
        name = sysconfig.get_config_var(key)
        if name and ".so" in name and (Path(libdir) / name).is_file():
            return Path(libdir) / name
    return None


def python_env_text() -> str:
    """resources/python_env.txt of a Python-backed FMU exported from this interpreter."""
    lib = libpython_path()
    ver = f"{sys.version_info.major}.{sys.version_info.minor}.{sys.version_info.micro}"
    lines = [
        "# telecosim export: the Python environment this FMU runs in when its host process has no",
        "# Python (a C/C++ FMI master). Read by the FMU's binaries/linux64/<Name>.so at the first",
        "# fmi2Instantiate; the environment variables TELECOSIM_LIBPYTHON (library path),",
        "# TELECOSIM_PYTHON (interpreter whose environment to use) and TELECOSIM_PYTHONPATH",
        "# (':'-separated extra site directories) take precedence. A Python host (e.g. FMPy) runs",
        "# the FMU in its own interpreter and ignores this file.",
        f"# exported from Python {ver} at {sys.executable}",
    ]
    if lib is not None:
        lines.append(f"libpython={lib}")
    else:
        lines.append("# the exporting interpreter has no shared libpython (statically linked): set "
                     "TELECOSIM_LIBPYTHON on the target")
    lines.append(f"executable={sys.executable}")
    lines.append(f"home={sys.base_prefix}")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ unit requirements

def _imports(path: Path) -> set[str]:
    try:
        tree = ast.parse(path.read_bytes(), filename=str(path))
    except (OSError, SyntaxError):
        return set()
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
        elif _is_lazy_import(node):            # cv2 = lazy_module("cv2"): models/lazy.py
            names.add(node.args[0].value)
    return names


def _is_lazy_import(node) -> bool:
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "lazy_module"
            and len(node.args) == 1 and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str))


def unit_requirements(spec) -> list[str]:
    """Third-party distributions a Python unit imports (also lazily), following the
    project's ``models`` modules it imports; sorted, base requirements first."""
    models = paths.part_dir("models")
    seen, todo, found = set(), [spec.source_dir / "unit.py"], set()
    while todo:
        path = todo.pop()
        if path in seen or not path.is_file():
            continue
        seen.add(path)
        for name in _imports(path):
            top = name.partition(".")[0]
            if name.startswith("telecosim.models."):
                parts = name.split(".")[2:]
                for k in range(1, len(parts) + 1):
                    todo.append(models.joinpath(*parts[:k]).with_suffix(".py"))
            elif top in DISTRIBUTIONS:
                found.add(DISTRIBUTIONS[top])
    rest = sorted(found - set(BASE_REQUIREMENTS), key=str.lower)
    return list(BASE_REQUIREMENTS) + rest


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


# ------------------------------------------------------------------ one FMU

@dataclass
class ExportedFmu:
    name: str
    kind: str
    path: Path
    requirements: list = field(default_factory=list)
    problems: list = field(default_factory=list)


def _usage_section(spec, md, requirements: list[str]) -> str:
    e = html.escape
    de = md.defaultExperiment
    rows = [("FMI", "2.0 Co-Simulation, binary for linux64 (x86_64)"),
            ("model identifier", md.coSimulation.modelIdentifier),
            ("version", md.version), ("author", md.author), ("license", md.license),
            ("generation tool", md.generationTool), ("GUID", md.guid),
            ("default experiment", f"start {de.startTime} s, stop {de.stopTime} s, step {de.stepSize} s"
             if de else "none")]
    parts = ["<h2>Using this FMU in another tool</h2>", "<table>"]
    parts += [f"<tr><th>{e(k)}</th><td>{e(str(v))}</td></tr>" for k, v in rows]
    parts.append("</table>")
    parts.append(f"<p>Any FMI 2.0 Co-Simulation master can load it (e.g. <code>fmpy.simulate_fmu</code>, "
                 f"OMSimulator, a C program that dlopens <code>binaries/linux64/{e(spec.name)}.so</code>). "
                 f"Inputs not connected keep their start values; parameters are set in initialization "
                 f"mode. Variables, units and the model: {e(DOCS_URL_HINT)}.</p>")
    if spec.kind == "python":
        reqs = ", ".join(f"{e(r)}" + (f" (exported with {e(v)})" if (v := _version(r)) else "")
                         for r in requirements)
        parts.append(
            "<h3>Requirements (Python-backed)</h3>"
            f"<p>The model runs in a Python {sys.version_info.major}.{sys.version_info.minor} interpreter "
            f"with these packages: {reqs}. pythonfmu and the project's own code are bundled in "
            "<code>resources/</code>. In a Python host (FMPy) the host's interpreter is used. In a host "
            "without Python (C/C++ masters) the FMU loads <code>libpython"
            f"{sys.version_info.major}.{sys.version_info.minor}.so.1.0</code> itself: from "
            "<code>$TELECOSIM_LIBPYTHON</code>, the path in <code>resources/python_env.txt</code> (the "
            "exporting machine's), the library search path, or the usual lib directories; and it uses "
            "the environment of <code>$TELECOSIM_PYTHON</code> or of the <code>executable</code> in "
            "<code>python_env.txt</code> (a virtual environment's python finds its site-packages); "
            "<code>$TELECOSIM_PYTHONPATH</code> adds site directories. If no libpython is found, "
            "<code>fmi2Instantiate</code> logs the reason and returns NULL. No locale is needed: the "
            "interpreter it starts runs in UTF-8 mode, and the unit reads its files as UTF-8 in any "
            "host, so an empty environment (<code>env -i</code>, the C locale) works.</p>")
    else:
        parts.append("<p>Native C: no run-time dependency beyond the C library and libm.</p>")
    return "\n".join(parts) + "\n"


def export_fmu(spec, built: Path, out_dir: Path, validate: bool = True) -> ExportedFmu:
    """Copy the built FMU of ``spec`` to ``out_dir/<Name>.fmu``, completed for use elsewhere."""
    from fmpy import read_model_description
    with zipfile.ZipFile(built) as zf:
        entries = {i.filename: zf.read(i.filename) for i in zf.infolist() if not i.is_dir()}
    md = read_model_description(str(built), validate=False)
    requirements = unit_requirements(spec) if spec.kind == "python" else []
    doc = entries.get("documentation/index.html", b"").decode("utf-8")
    if not doc:
        doc = f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{html.escape(spec.name)}</title>" \
              f"</head><body><h1>{html.escape(spec.name)}</h1><p>{html.escape(spec.description)}</p></body></html>\n"
    section = _usage_section(spec, md, requirements)
    doc = doc.replace("</body>", section + "</body>", 1) if "</body>" in doc else doc + section
    entries["documentation/index.html"] = doc.encode("utf-8")
    if spec.kind == "python":
        entries[ENV_FILE] = python_env_text().encode()
    target = Path(out_dir) / f"{spec.name}.fmu"
    write_fmu_archive(target, entries)
    problems = []
    if validate:
        from fmpy.validation import validate_fmu
        problems = list(validate_fmu(str(target)))
    return ExportedFmu(spec.name, spec.kind, target, requirements, problems)


# ------------------------------------------------------------------ the whole export

@dataclass
class ExportResult:
    out_dir: Path
    fmus: list
    ssp: object = None            # telecosim.orchestrator.fmi.ssp.SspReport
    readme: Path | None = None
    fmi3: list = field(default_factory=list)   # (path, validation problems) of the FMI 3.0 copies in fmi3/


def _readme(result: ExportResult, scenario, network_fmus: bool) -> str:
    example = result.fmus[0].path.name if result.fmus else "MasterDevice.fmu"
    lines = ["telecosim export", "================", ""]
    lines.append("FMUs (FMI 2.0 Co-Simulation, linux64):")
    for f in result.fmus:
        what = "native C, no run-time dependency" if f.kind == "native" else \
            f"Python-backed: needs Python {sys.version_info.major}.{sys.version_info.minor} with " + \
            ", ".join(f.requirements)
        lines.append(f"  {f.path.name:<26} {what}")
    lines += ["",
              "Each FMU documents itself in documentation/index.html (variables, units, default",
              "experiment, requirements). Load them in any FMI 2.0 master, e.g.",
              f"  python -c \"import fmpy; print(fmpy.simulate_fmu('{example}'))\"",
              "Python-backed FMUs in a host without Python (a C/C++ master) load libpython themselves",
              "(resources/python_env.txt names the exporting machine's; override with TELECOSIM_LIBPYTHON,",
              "TELECOSIM_PYTHON, TELECOSIM_PYTHONPATH). On Debian/Ubuntu: apt-get install libpython3.11,",
              "then pip install the packages above into the environment TELECOSIM_PYTHON points to.",
              "No FMU depends on the locale: they run with an empty environment (env -i, the C",
              "locale); the Python-backed ones start their interpreter in UTF-8 mode.", ""]
    if result.fmi3:
        lines += ["FMI 3.0 copies (fmi3/, x86_64-linux): " + ", ".join(p.stem for p, _ in result.fmi3) + ";",
                  "  the Python-backed ones run through the same Python front end as their FMI 2.0 FMU.", ""]
    if result.ssp is not None:
        from telecosim.orchestrator.fmi.ssp import PARAMETER_SET  # loaded already: the SSP was written
        r = result.ssp
        lines += [f"System: {r.path.name} (SSP 1.0: SystemStructure.ssd + resources/*.fmu)", "",
                  f"  scenario {scenario.name} ({scenario.path.name}), duration {scenario.duration} s",
                  f"  components, in the stepping order of telecosim's master: {', '.join(r.components)}",
                  f"  {r.connections} connections (one per FMI scalar), parameter bindings per component,",
                  f"  every one's parameter set named '{PARAMETER_SET}' (a master that applies one named set",
                  f"  across the system, e.g. Ecos, applies them all with parameterSet = '{PARAMETER_SET}')", ""]
        lines += ["What the SSP does not carry (SSP 1.0 has no element for it):",
                  "  - the per-unit communication steps and the base tick: kept in the SSD annotation",
                  "    'org.telecosim.scenario' only; a generic master steps every FMU with its one step",
                  f"    (here the units run at {', '.join(sorted({repr(u.step) for u in scenario.units.values()}))} s);",
                  "  - the exchange order: telecosim steps the units one after the other in the listed",
                  "    order (Gauss-Seidel: each is fed the newest outputs, stepped, read); other masters",
                  "    usually exchange in their own order or all at once (Jacobi), which shifts some",
                  "    connections by one step;",
                  "  - the scenario's record, plots and summary sections;"]
        if network_fmus:
            lines.append("  - network channels are carried as NetworkChannel components (--network-fmus):"
                         + (f" {', '.join(r.network_components)};" if r.network_components else " none here;"))
            lines += ["    their random streams are seeded from the scenario seed but are not numpy's, so",
                      "    losses and jitter are statistically, not bit for bit, those of telecosim's run;"]
        else:
            lines += ["  - network channels (delay, jitter, reordering, loss): channel connections are exported",
                      "    as direct connections; export with --network-fmus to insert NetworkChannel FMUs;"]
        if scenario.inputs:
            lines.append("  - scripted inputs (signals telecosim generates): not exported (SSP has no signal")
            lines.append("    sources); feed them from your master or set a start value;")
        if r.not_carried:
            lines.append("  In this export:")
        for text in r.not_carried:
            lines.append(f"    - {text}")
        if r.warnings:
            lines += ["", "Warnings:"] + [f"  - {w}" for w in r.warnings]
        lines += ["", "Read it back into telecosim: telecosim.orchestrator.fmi.ssp_read.scenario_from_ssp(path) (or",
                  "scenario_yaml_from_ssp) gives a scenario of the same system for our master."]
    return "\n".join(lines) + "\n"


def export_fmi3(names: list[str], out_dir: Path, validate: bool = True, log=print) -> list:
    """The native units also as FMI 3.0 Co-Simulation (the same unit.yaml and model.c; fmus/builder/native.py)."""
    if not names:
        return []
    from fmpy.validation import validate_fmu
    out_dir.mkdir(parents=True, exist_ok=True)
    copies = []
    for path in (r.path for r in build_all(out_dir, names=names, log=None, fmi_version="3.0")):
        problems = validate_fmu(str(path)) if validate else []
        copies.append((path, problems))
        if log:
            log(f"exported {path} (FMI 3.0, {'valid' if not problems else f'{len(problems)} problem(s)'})")
    shutil.rmtree(out_dir / ".stamps", ignore_errors=True)   # the build's stamps are not part of an export
    return copies


#: <CoSimulation> of a Python unit's FMI 3.0 copy: the 2.0 build's capabilities, in FMI 3.0's names
PYTHON_FMI3_COSIM = {"canHandleVariableCommunicationStepSize": "true", "needsExecutionTool": "true",
                     "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "false",
                     "canSerializeFMUState": "false", "providesDirectionalDerivatives": "false",
                     "hasEventMode": "false"}


def _python_fmi3_binary(spec, fmi2_guid: str, token: str) -> bytes:
    """binaries/x86_64-linux/<Name>.so: export_shim3.c, the FMI 3.0 layer over the unit's 2.0 front end."""
    import subprocess
    from telecosim.fmus.builder.modeldescription import time_value_reference  # lazy: start-up cost, only here
    from telecosim.fmus.builder.native import fmi_include_dir  # lazy: start-up cost, only for this compilation
    layer = paths.part_dir("fmus") / "fmi_python" / "export_shim3.c"
    with tempfile.TemporaryDirectory(prefix="telecosim-fmi3-") as tmp:
        out = Path(tmp) / f"{spec.name}.so"
        cmd = ["cc", "-shared", "-fPIC", "-O2", "-s", "-std=gnu11", "-fvisibility=hidden", "-Wall", "-Wextra",
               "-Werror", f'-DTELECOSIM_TOKEN="{token}"', f'-DTELECOSIM_GUID="{fmi2_guid}"',
               f'-DTELECOSIM_MODEL="{spec.name}"', f"-DTELECOSIM_TIME_VR={time_value_reference(spec)}",
               "-I", str(fmi_include_dir()), str(layer), "-o", str(out), "-ldl"]
        run = subprocess.run(cmd, capture_output=True, text=True, encoding="utf-8")
        if run.returncode != 0:
            raise BuildError(f"{spec.name}: compiling {layer.name} failed:\n{' '.join(cmd)}\n"
                               f"{run.stderr}")
        return out.read_bytes()


def python_fmi3_fmu(spec, built: Path, target: Path) -> Path:
    """The Python unit ``spec`` as FMI 3.0 Co-Simulation, from its built FMI 2.0 FMU: the same archive (the
    2.0 front end and pythonfmu stay in binaries/linux64/, the bundle in resources/) plus the FMI 3.0
    modelDescription (the same UnitSpec, modeldescription.Fmi3Writer) and export_shim3.c's library in
    binaries/x86_64-linux/, which runs the unit through that 2.0 front end."""
    from fmpy import read_model_description
    from telecosim.fmus.builder.modeldescription import instantiation_token, model_description  # lazy: start-up cost
    md2 = read_model_description(str(built), validate=False)
    with zipfile.ZipFile(built) as zf:
        entries = {i.filename: zf.read(i.filename) for i in zf.infolist() if not i.is_dir()}
    entries["modelDescription.xml"] = model_description(
        spec, md2.version, "telecosim orchestrator/fmi/export.py (fmus/fmi_python/export_shim3.c)",
        PYTHON_FMI3_COSIM, fmi_version="3.0")
    entries[f"binaries/x86_64-linux/{spec.name}.so"] = _python_fmi3_binary(
        spec, md2.guid, instantiation_token(spec, md2.version))
    entries[ENV_FILE] = python_env_text().encode()
    return write_fmu_archive(target, entries)


def export_python_fmi3(specs: list, built: dict, out_dir: Path, validate: bool = True, log=print) -> list:
    """The Python units also as FMI 3.0 Co-Simulation (python_fmi3_fmu)."""
    from fmpy.validation import validate_fmu
    copies = []
    for spec in specs:
        path = python_fmi3_fmu(spec, built[spec.name], Path(out_dir) / f"{spec.name}.fmu")
        problems = validate_fmu(str(path)) if validate else []
        copies.append((path, problems))
        if log:
            log(f"exported {path} (FMI 3.0, {'valid' if not problems else f'{len(problems)} problem(s)'})")
    return copies


def export(units, out_dir, scenario_path=None, network_fmus: bool = False, parameter_files: bool = False,
           validate: bool = True, log=print) -> ExportResult:
    """Build and export ``units`` (names; default see module docstring) into ``out_dir``."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise FileExistsError(f"{out_dir}: --out names a file, not a folder (choose another --out)")
    if out_dir.exists() and any(out_dir.iterdir()):
        raise FileExistsError(f"{out_dir}: output folder exists and is not empty (choose another --out)")
    specs = {s.name: s for s in all_specs()}
    scenario = None
    if scenario_path is not None:
        from telecosim.orchestrator.core.loading import load_scenario  # lazy: the master core (~300 ms) only with a scenario
        scenario = load_scenario(scenario_path, log=log)
    names = list(units or [])
    if not names:
        names = [u.project_unit for u in scenario.units.values() if u.project_unit] if scenario else list(specs)
    if network_fmus and scenario is not None and any(c.channel for c in scenario.connections):
        names.append("NetworkChannel")
    names = list(dict.fromkeys(names))
    unknown = [n for n in names if n not in specs]
    if unknown:
        raise KeyError(f"unknown unit(s): {', '.join(unknown)}; known: {', '.join(sorted(specs))}")
    built = {r.name: r.path for r in build_all(DEFAULT_OUT, names=names, log=None)} if names else {}
    out_dir.mkdir(parents=True, exist_ok=True)
    result = ExportResult(out_dir, [])
    for name in names:
        exported = export_fmu(specs[name], built[name], out_dir, validate)
        result.fmus.append(exported)
        status = "valid" if not exported.problems else f"{len(exported.problems)} validation problem(s)"
        if log:
            log(f"exported {exported.path} ({status})")
    result.fmi3 = export_fmi3([n for n in names if specs[n].kind == "native"], out_dir / "fmi3", validate, log)
    result.fmi3 += export_python_fmi3([specs[n] for n in names if specs[n].kind == "python"], built,
                                      out_dir / "fmi3", validate, log)
    if scenario is not None:
        from telecosim.orchestrator.fmi.ssp import write_ssp  # lazy: the SSP writer (numpy, xml: ~90 ms) only with a scenario
        exported_paths = {f.name: f.path for f in result.fmus}
        sources = {}
        with tempfile.TemporaryDirectory(prefix="telecosim-export-") as tmp:
            for u in scenario.units.values():
                if u.project_unit:
                    if u.project_unit not in exported_paths:     # units not asked for: completed all the same
                        extra = export_fmu(specs[u.project_unit], u.fmu_path, Path(tmp), validate=False)
                        exported_paths[u.project_unit] = extra.path
                    sources[u.name] = exported_paths[u.project_unit]
            channel = None
            if network_fmus:
                channel = exported_paths.get("NetworkChannel") or \
                    build_all(DEFAULT_OUT, names=["NetworkChannel"], log=None)[0].path
            result.ssp = write_ssp(scenario, out_dir / f"{scenario.name}.ssp", sources, network_fmus=network_fmus,
                                   channel_fmu=channel, parameter_files=parameter_files)
        if log:
            log(f"exported {result.ssp.path} ({len(result.ssp.components)} components, "
                f"{result.ssp.connections} connections)")
            for w in result.ssp.warnings:
                log(f"warning: {w}")
    result.readme = out_dir / "README.txt"
    result.readme.write_text(_readme(result, scenario, network_fmus), encoding="utf-8")
    return result


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="telecosim export",
                                description="export FMUs (and a scenario's system as SSP 1.0) for other FMI tools")
    p.add_argument("units", nargs="*", help="units to export (default: the scenario's units, or all)")
    p.add_argument("--out", required=True, help="output folder (must not exist or be empty)")
    p.add_argument("--scenario", help="also write <name>.ssp with this scenario's system")
    p.add_argument("--network-fmus", action="store_true",
                   help="in the SSP, carry the network channels as NetworkChannel FMUs")
    p.add_argument("--ssv-files", action="store_true",
                   help="parameter bindings as resources/<component>.ssv files instead of inline")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        result = export(args.units, args.out, args.scenario, args.network_fmus, args.ssv_files)
    except BadInput as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    except (KeyError, FileExistsError) as e:
        _err(e.args[0] if e.args else str(e))
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        raise                   # stdout's reader went away (| head): telecosim's main() ends the command
    except Exception as e:  # noqa: BLE001 — build or packaging failure: say what, exit 1
        _err(f"{type(e).__name__}: {e}")
        return EXIT_FAILED
    bad = [(f.path.name, f.problems) for f in result.fmus if f.problems]
    bad += [(f"{path.name} (FMI 3.0)", problems) for path, problems in result.fmi3 if problems]
    for name, problems in bad:
        _err(f"{name}: " + "; ".join(map(str, problems)))
    print(f"wrote {result.readme}")
    return EXIT_FAILED if bad else EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
