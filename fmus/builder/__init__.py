"""Build every unit into <build>/fmus/<Name>.fmu (telecosim.paths.build_dir), incrementally;
the native units also as FMI 3.0 into <build>/fmus3/ (``fmi_version="3.0"``).

A unit is rebuilt when its FMU is missing or when the fingerprint of what it
is built from changed: its declaration and sources, the shared layers, the
build code itself, the FMI version, the units' version and (native units) the compiler.
The fingerprint reads every input and asks the compiler its version; while the
inputs' sizes and modification times are those of the last check, it is not
taken again (``unchanged_since_stamped``). The record of that check names its inputs and the folders whose
listings chose them, so that a run asks ``build_project_unit`` before it loads its units and, while nothing
moved, parses no declaration and imports no builder (``stamped_current``).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from telecosim import paths
from telecosim.errors import BuildError
from telecosim.fmus.spec import FMUS_DIR, ROLES, UnitSpec, all_specs, project_spec

BUILDER_DIR = Path(__file__).resolve().parent
PROJECT_ROOT = FMUS_DIR.parent      # the checkout, or the installed telecosim package: it holds every input
DEFAULT_OUT = paths.build_dir() / "fmus"
DEFAULT_OUTS = {"2.0": DEFAULT_OUT, "3.0": paths.build_dir() / "fmus3"}
# the project's own packages bundled into Python-backed FMUs
PROJECT_PACKAGES = [paths.part_dir("models")]
project_version = paths.version


def compiler_id() -> str:
    cc = os.environ.get("CC", "cc")
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True, check=True, encoding="utf-8").stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError, IndexError):
        return f"{cc} (unknown version)"


def default_out(fmi_version: str = "2.0") -> Path:
    """Where the incremental build puts the FMUs of ``fmi_version``: <build>/fmus, <build>/fmus3."""
    return DEFAULT_OUTS[fmi_version]


def _inputs(spec: UnitSpec, fmi_version: str = "2.0") -> list[Path]:
    builders = [BUILDER_DIR / "__init__.py", FMUS_DIR / "spec.py", BUILDER_DIR / "modeldescription.py",
                FMUS_DIR / "units.yaml", BUILDER_DIR / "archive.py"]
    if spec.kind == "native":
        # lazy: `python -m telecosim.fmus.builder.native` runs it as __main__ (imported here first: loaded twice)
        from telecosim.fmus.builder import native as native_build
        return builders + native_build.native_inputs(spec, native_build.layer_of(fmi_version))
    from telecosim.fmus.builder import python as python_build   # lazy: it imports pythonfmu (native builds need not)
    return builders + [BUILDER_DIR / "python.py"] + python_build.python_inputs(spec, PROJECT_PACKAGES)


def _external_inputs(spec: UnitSpec) -> list[Path]:
    """Files outside the repository that end up in the FMU (pythonfmu's runtime)."""
    if spec.kind == "native":
        return []
    from telecosim.fmus.builder import python as python_build   # lazy: it imports pythonfmu
    return python_build.python_external_inputs()


def fingerprint(spec: UnitSpec, version: str | None = None, fmi_version: str = "2.0") -> str:
    # both kinds compile C (native units; the front end of Python units)
    h = hashlib.sha256()
    h.update(f"{spec.name}|{spec.kind}|fmi{fmi_version}|{version or project_version()}|{compiler_id()}".encode())
    for path in sorted(set(_inputs(spec, fmi_version))):
        h.update(str(path.relative_to(PROJECT_ROOT)).encode())
        h.update(path.read_bytes())
    for path in sorted(set(_external_inputs(spec))):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _listings(spec: UnitSpec) -> list[Path]:
    """The folders whose entries choose the inputs (a file added there may be one): the roles' folders, where a
    unit is found by its name, and the unit's own (its headers; a Python unit's trees, pythonfmu's package)."""
    roles = [FMUS_DIR / role for role in ROLES]
    if spec.kind == "native":
        return roles + [spec.source_dir]
    from telecosim.fmus.builder import python as python_build   # lazy: it imports pythonfmu
    return roles + python_build.python_listings(spec, PROJECT_PACKAGES)


def input_times(spec: UnitSpec, context: str, fmi_version: str = "2.0") -> dict:
    """What the fingerprint of ``spec`` is taken from, as the file system tells it without reading a file: the
    fingerprint's other terms (``context``, the unit's kind), where the inputs were looked for, the path, size
    and modification time of each input and of the compiler's executable, and the modification time of each
    folder of :func:`_listings`."""
    files = sorted(set(_inputs(spec, fmi_version)) | set(_external_inputs(spec)))
    return {"context": context, "kind": spec.kind, "where": locations(), "compiler": compiler_times(),
            "files": [[str(f), *size_and_time(f)] for f in files],
            "listings": [[str(d), size_and_time(d)[1]] for d in sorted(set(_listings(spec)))]}


def locations() -> list[str]:
    """Where the inputs are looked for: the project, the build folder, the interpreter's environment. A record
    taken elsewhere (a checkout copied with its build folder, another environment) names other files."""
    return [str(PROJECT_ROOT), str(paths.build_dir()), sys.prefix]


def compiler_times() -> list:
    """The C compiler's executable ($CC found on PATH, links followed): its path, size and time."""
    cc = shutil.which(os.environ.get("CC", "cc"))
    path = os.path.realpath(cc) if cc else None
    return [path, *size_and_time(Path(path))] if path else [None, None, None]


def build_context(name: str, kind: str, fmi_version: str, version: str) -> str:
    """The fingerprint's terms other than the files (the compiler's version: its executable's times)."""
    return f"{name}|{kind}|fmi{fmi_version}|{version}|CC={os.environ.get('CC', 'cc')}"


def size_and_time(path: Path) -> list:
    try:
        stat = path.stat()
    except OSError:
        return [None, None]
    return [stat.st_size, stat.st_mtime_ns]


def unchanged_since_stamped(times_file: Path, fmu: Path, digest: str, times: dict) -> bool:
    """Whether the stamp's fingerprint ``digest`` was confirmed for the inputs as they are now (``times``:
    :func:`input_times`) and for the FMU as it is: make's rule, which a file edited, added, removed or
    rebuilt breaks (its size or time moves); then the fingerprint is taken again (a same one confirms anew)."""
    try:
        kept = json.loads(times_file.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return kept == {"digest": digest, "fmu": size_and_time(fmu), **times}


def stamped_current(name: str, out_dir: Path = DEFAULT_OUT, fmi_version: str = "2.0") -> bool:
    """Whether the FMU ``out_dir/<name>.fmu`` is current by its stamp alone: its record of times
    (:func:`input_times`) is that of the files it names as they are now, no declaration parsed and no builder
    imported. The inputs' paths are the record's: the unit's declaration and builder that chose them are
    among them, and a file added beside them moves a folder of the record's listings. A Python unit's native
    maths library is brought up to date first, as its build check does (``native_maths.current_library``)."""
    out_dir = Path(out_dir)
    fmu, stamp = out_dir / f"{name}.fmu", out_dir / ".stamps" / f"{name}.sha256"
    times_file = stamp.with_suffix(".times.json")
    try:
        digest = stamp.read_text(encoding="utf-8").strip()
        kept = json.loads(times_file.read_text(encoding="utf-8"))
        kind, files, folders = kept["kind"], [Path(f[0]) for f in kept["files"]], [Path(d[0]) for d in kept["listings"]]
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return False
    if kind == "python":
        from telecosim.fmus.builder import native_maths   # lazy: the robot's C++ maths, Python units only
        native_maths.current_library()
    times = {"context": build_context(name, kind, fmi_version, project_version()), "kind": kind,
             "where": locations(), "compiler": compiler_times(), "files": [[str(f), *size_and_time(f)] for f in files],
             "listings": [[str(d), size_and_time(d)[1]] for d in folders]}
    return unchanged_since_stamped(times_file, fmu, digest, times)


def build_project_unit(name: str, out_dir: Path = DEFAULT_OUT) -> BuildResult:
    """:func:`build_unit` of the project unit ``name`` (FMI 2.0), its declaration parsed only when the stamp
    does not show the FMU current (:func:`stamped_current`)."""
    if stamped_current(name, out_dir):
        return BuildResult(name, Path(out_dir) / f"{name}.fmu", False)
    return build_unit(project_spec(name), out_dir)


def confirm(times_file: Path, fmu: Path, digest: str, times: dict) -> None:
    """Keep the sizes and times under which ``digest`` is the fingerprint: ``times`` taken before the
    fingerprint (a file edited while it was read shows a newer time next time), the FMU's now. Renamed into
    place whole; a build folder that cannot be written keeps no times (every check then reads the inputs)."""
    tmp = times_file.with_name(f"{times_file.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps({"digest": digest, "fmu": size_and_time(fmu), **times}) + "\n", encoding="utf-8")
        os.replace(tmp, times_file)
    except OSError:
        tmp.unlink(missing_ok=True)


@dataclass
class BuildResult:
    name: str
    path: Path
    rebuilt: bool


def build_unit(spec: UnitSpec, out_dir: Path = DEFAULT_OUT, force: bool = False, version: str | None = None,
               fmi_version: str = "2.0") -> BuildResult:
    """``spec`` as ``out_dir/<Name>.fmu`` (FMI ``fmi_version``; version: the project's), unless it is current."""
    version = version or project_version()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{spec.name}.fmu"
    stamp = out_dir / ".stamps" / f"{spec.name}.sha256"
    times_file = stamp.with_suffix(".times.json")
    context = build_context(spec.name, spec.kind, fmi_version, version)
    stamped = stamp.read_text(encoding="utf-8").strip() if not force and fmu.is_file() and stamp.is_file() else None
    times = input_times(spec, context, fmi_version)
    if stamped and unchanged_since_stamped(times_file, fmu, stamped, times):
        return BuildResult(spec.name, fmu, False)
    digest = fingerprint(spec, version, fmi_version)
    if stamped == digest:
        confirm(times_file, fmu, digest, times)
        return BuildResult(spec.name, fmu, False)
    if spec.kind == "native":
        from telecosim.fmus.builder.native import build_native   # lazy: see _inputs
        build_native(spec, fmu, version, fmi_version)
    elif fmi_version != "2.0":
        raise BuildError(f"{spec.name}: a Python unit, built as FMI 2.0 only (pythonfmu); FMI {fmi_version} "
                       "covers the native units")
    else:
        from telecosim.fmus.builder.python import build_python   # lazy: it imports pythonfmu
        build_python(spec, fmu, version, PROJECT_PACKAGES)
    stamp.parent.mkdir(exist_ok=True)
    stamp.write_text(digest + "\n", encoding="utf-8")
    confirm(times_file, fmu, digest, times)
    return BuildResult(spec.name, fmu, True)


def build_all(out_dir: Path | None = None, names=None, force: bool = False, log=print, version: str | None = None,
              fmi_version: str = "2.0") -> list[BuildResult]:
    """Every unit (or ``names``) into ``out_dir`` (default :func:`default_out`); FMI 3.0: every native unit."""
    specs = all_specs() if fmi_version == "2.0" else all_specs("native")
    if names:
        unknown = set(names) - {s.name for s in specs}
        if unknown:
            raise KeyError(f"unknown unit(s) for FMI {fmi_version}: {', '.join(sorted(unknown))}; known: "
                           f"{', '.join(s.name for s in specs)}")
        specs = [s for s in specs if s.name in names]
    results = []
    for spec in specs:
        result = build_unit(spec, out_dir or default_out(fmi_version), force, version, fmi_version)
        if log:
            log(f"{'built   ' if result.rebuilt else 'current '} {result.path}")
        results.append(result)
    return results


def clean(out_dir: Path = DEFAULT_OUT) -> None:
    shutil.rmtree(out_dir, ignore_errors=True)
