"""Build every unit into <build>/fmus/<Name>.fmu (telecosim.paths.build_dir), incrementally.

A unit is rebuilt when its FMU is missing or when the fingerprint of what it
is built from changed: its declaration and sources, the shared layers, the
build code itself, the project version and (native units) the compiler.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from telecosim import paths
from telecosim.fmus.spec import FMUS_DIR, UnitSpec, all_specs

BUILDER_DIR = Path(__file__).resolve().parent
PROJECT_ROOT = FMUS_DIR.parent      # the checkout, or the installed telecosim package: it holds every input
DEFAULT_OUT = paths.build_dir() / "fmus"
# the project's own packages bundled into Python-backed FMUs
PROJECT_PACKAGES = [paths.part_dir("models")]
project_version = paths.version


def compiler_id() -> str:
    cc = os.environ.get("CC", "cc")
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True, check=True, encoding="utf-8").stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError, IndexError):
        return f"{cc} (unknown version)"


def _inputs(spec: UnitSpec) -> list[Path]:
    builders = [BUILDER_DIR / "__init__.py", FMUS_DIR / "spec.py", BUILDER_DIR / "modeldescription.py",
                FMUS_DIR / "units.yaml", BUILDER_DIR / "archive.py"]
    if spec.kind == "native":
        from telecosim.fmus.builder import native as native_build
        return builders + [BUILDER_DIR / "native.py"] + native_build.native_inputs(spec)
    from telecosim.fmus.builder import python as python_build
    return builders + [BUILDER_DIR / "python.py"] + python_build.python_inputs(spec, PROJECT_PACKAGES)


def _external_inputs(spec: UnitSpec) -> list[Path]:
    """Files outside the repository that end up in the FMU (pythonfmu's runtime)."""
    if spec.kind == "native":
        return []
    from telecosim.fmus.builder import python as python_build
    return python_build.python_external_inputs()


def fingerprint(spec: UnitSpec) -> str:
    # both kinds compile C (native units; the front end of Python units)
    h = hashlib.sha256()
    h.update(f"{spec.name}|{spec.kind}|{project_version()}|{compiler_id()}".encode())
    for path in sorted(set(_inputs(spec))):
        h.update(str(path.relative_to(PROJECT_ROOT)).encode())
        h.update(path.read_bytes())
    for path in sorted(set(_external_inputs(spec))):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@dataclass
class BuildResult:
    name: str
    path: Path
    rebuilt: bool


def build_unit(spec: UnitSpec, out_dir: Path = DEFAULT_OUT, force: bool = False) -> BuildResult:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{spec.name}.fmu"
    stamp = out_dir / ".stamps" / f"{spec.name}.sha256"
    digest = fingerprint(spec)
    if not force and fmu.is_file() and stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == digest:
        return BuildResult(spec.name, fmu, False)
    if spec.kind == "native":
        from telecosim.fmus.builder.native import build_native
        build_native(spec, fmu, project_version())
    else:
        from telecosim.fmus.builder.python import build_python
        build_python(spec, fmu, project_version(), PROJECT_PACKAGES)
    stamp.parent.mkdir(exist_ok=True)
    stamp.write_text(digest + "\n", encoding="utf-8")
    return BuildResult(spec.name, fmu, True)


def build_all(out_dir: Path = DEFAULT_OUT, names=None, force: bool = False, log=print) -> list[BuildResult]:
    specs = all_specs()
    if names:
        unknown = set(names) - {s.name for s in specs}
        if unknown:
            raise KeyError(f"unknown unit(s): {', '.join(sorted(unknown))}; known: {', '.join(s.name for s in specs)}")
        specs = [s for s in specs if s.name in names]
    results = []
    for spec in specs:
        result = build_unit(spec, out_dir, force)
        if log:
            log(f"{'built   ' if result.rebuilt else 'current '} {result.path}")
        results.append(result)
    return results


def clean(out_dir: Path = DEFAULT_OUT) -> None:
    shutil.rmtree(out_dir, ignore_errors=True)
