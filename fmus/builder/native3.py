"""Build a native (C) unit into an FMI 3.0 Co-Simulation .fmu, from the same unit.yaml and model.c.

The FMI 3.0 twin of :mod:`telecosim.fmus.builder.native`: the same generated ``unit_variables.h``
(:func:`telecosim.fmus.builder.native.generate_header`, with the FMI 3.0 instantiation token in place of the
2.0 GUID), the same ``fmu.h``, ``fmu_core.{h,c}`` and ``model.c``, and ``fmus/fmi_c/fmu3.c`` in place of
``fmu.c``: one model, two FMI layers, two binaries. The archive holds
``binaries/x86_64-linux/<Name>.so`` (the FMI 3.0 platform tuple), the modelDescription of
:func:`telecosim.fmus.builder.modeldescription3.model_description3`, ``sources/`` with a
``buildDescription.xml``, and the documentation page.

Deterministic like the 2.0 build (same compiler flags, relative source names, the archive
writer of :mod:`telecosim.fmus.builder.archive`). ``build_all3`` builds into ``build/fmus3/`` incrementally
(a fingerprint per unit in ``.stamps/``, as :mod:`telecosim.fmus.builder` does for 2.0).
"""
from __future__ import annotations

import hashlib
import os
import shlex
import subprocess
import tempfile
from pathlib import Path

from telecosim.fmus.builder.archive import write_fmu_archive
from telecosim.errors import BuildError
from telecosim.fmus.builder.modeldescription import guid
from telecosim.fmus.builder.modeldescription3 import build_description, instantiation_token, model_description3
from telecosim.fmus.builder.native import (CFLAGS, COMMON_DIR, HEADER_NAME, LDLIBS, documentation_html,
                                           fmi_include_dir, generate_header, native_inputs, native_specs,
                                           platform_dir)
from telecosim import paths
from telecosim.fmus.spec import FMUS_DIR, UnitSpec

COMMON_SOURCES3 = ("fmu3.c", "fmu.h", "fmu_core.c", "fmu_core.h")
COMPILED_SOURCES3 = ("fmu3.c", "fmu_core.c", "model.c")
GENERATION_TOOL3 = "telecosim fmus/builder/native3.py"
PLATFORM_TUPLE = {"linux64": "x86_64-linux"}
DEFAULT_OUT3 = paths.build_dir() / "fmus3"


def platform_tuple() -> str:
    """The FMI 3.0 binaries/ folder name of this platform (2.0's linux64 is 3.0's x86_64-linux)."""
    return PLATFORM_TUPLE[platform_dir()]


def generate_header3(spec: UnitSpec, version: str) -> str:
    """unit_variables.h for the FMI 3.0 binary: the 2.0 header with MODEL_GUID set to the FMI 3.0
    instantiation token (guid() over "<version>+fmi3"; nothing else differs)."""
    return generate_header(spec, f"{version}+fmi3")   # MODEL_GUID == instantiation_token(spec, version)


def native_inputs3(spec: UnitSpec) -> list[Path]:
    """Every repository file whose content affects the unit's FMI 3.0 .fmu (sorted, unique)."""
    files = set(native_inputs(spec)) - {(COMMON_DIR / "fmu.c").resolve()}
    files |= {(COMMON_DIR / f).resolve() for f in COMMON_SOURCES3}
    files |= {Path(__file__).resolve(), (Path(__file__).resolve().parent / "modeldescription3.py").resolve(),
              (Path(__file__).resolve().parent / "archive.py").resolve()}
    return sorted(files)


def documentation_html3(spec: UnitSpec, version: str) -> str:
    """The 2.0 documentation page, said of the FMI 3.0 FMU (version, token, layer, headers)."""
    text = documentation_html(spec, version)
    for old, new in ((f"GUID <code>{guid(spec, version)}</code>",
                      f"instantiationToken <code>{instantiation_token(spec, version)}</code>"),
                     ("FMI 2.0 Co-Simulation", "FMI 3.0 Co-Simulation"),
                     ("FMI 2.0 headers", "FMI 3.0 headers"),
                     (" fmu.c fmu_core.c model.c", " fmu3.c fmu_core.c model.c")):
        text = text.replace(old, new)
    return text


def _compile3(spec: UnitSpec, version: str, workdir: Path) -> tuple[dict[str, bytes], bytes]:
    model_c = spec.source_dir / "model.c"
    if not model_c.is_file():
        raise BuildError(f"{spec.name}: missing {model_c}")
    src = workdir / "sources"
    src.mkdir()
    sources = {name: (COMMON_DIR / name).read_bytes() for name in COMMON_SOURCES3}
    for h in sorted(spec.source_dir.glob("*.h")):
        sources[h.name] = h.read_bytes()
    sources["model.c"] = model_c.read_bytes()
    sources[HEADER_NAME] = generate_header3(spec, version).encode()
    for name, data in sources.items():
        (src / name).write_bytes(data)
    cc = shlex.split(os.environ.get("CC") or "cc")
    cmd = [*cc, *CFLAGS, "-I.", "-I", str(fmi_include_dir()), *COMPILED_SOURCES3, "-o",
           f"../{spec.name}.so", *LDLIBS]
    proc = subprocess.run(cmd, cwd=src, capture_output=True, text=True, encoding="utf-8")
    if proc.returncode != 0:
        raise BuildError(f"{spec.name}: FMI 3.0 compilation failed ({shlex.join(cmd)}):\n"
                         f"{proc.stdout}{proc.stderr}")
    sources["buildDescription.xml"] = build_description(spec, COMPILED_SOURCES3)
    return sources, (workdir / f"{spec.name}.so").read_bytes()


def build_native3(spec: UnitSpec, fmu_path: Path, version: str) -> Path:
    """Compile and package ``spec`` as FMI 3.0 into ``fmu_path`` (a .fmu, or a folder for
    ``<Name>.fmu``); replaced atomically. Returns the .fmu path."""
    if spec.kind != "native":
        raise BuildError(f"{spec.name}: kind is '{spec.kind}', not 'native'")
    fmu_path = Path(fmu_path)
    if fmu_path.is_dir() or fmu_path.suffix != ".fmu":
        fmu_path = fmu_path / f"{spec.name}.fmu"
    plat = platform_tuple()
    with tempfile.TemporaryDirectory(prefix=f"native3-{spec.name}-") as tmp:
        sources, binary = _compile3(spec, version, Path(tmp))
        entries = {
            "modelDescription.xml": model_description3(spec, version, GENERATION_TOOL3),
            f"binaries/{plat}/{spec.name}.so": binary,
            "documentation/index.html": documentation_html3(spec, version).encode(),
        }
        entries.update({f"sources/{name}": data for name, data in sources.items()})
        write_fmu_archive(fmu_path, entries)
    return fmu_path


def fingerprint3(spec: UnitSpec, version: str) -> str:
    from telecosim.fmus.builder import compiler_id
    h = hashlib.sha256(f"{spec.name}|fmi3|{version}|{compiler_id()}".encode())
    for path in native_inputs3(spec):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def build_all3(out_dir: Path = DEFAULT_OUT3, names=None, force: bool = False,
               version: str | None = None) -> list[Path]:
    """Every native unit (or ``names``) as FMI 3.0 into ``out_dir``; only what changed is rebuilt."""
    from telecosim.fmus.builder import project_version
    version = version or project_version()
    out_dir = Path(out_dir)
    paths = []
    for spec in native_specs():
        if names and spec.name not in names:
            continue
        fmu = out_dir / f"{spec.name}.fmu"
        stamp = out_dir / ".stamps" / f"{spec.name}.sha256"
        digest = fingerprint3(spec, version)
        if force or not fmu.is_file() or not stamp.is_file() or stamp.read_text(encoding="utf-8").strip() != digest:
            build_native3(spec, fmu, version)
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest + "\n", encoding="utf-8")
        paths.append(fmu)
    return paths


def main(argv: list[str] | None = None) -> int:
    import argparse
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, nargs="?", default=DEFAULT_OUT3,
                        help="output directory for <Name>.fmu (default build/fmus3)")
    parser.add_argument("names", nargs="*", help="units to build (default: all native units)")
    parser.add_argument("--version", default=None)
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args(argv)
    for path in build_all3(args.out, args.names, args.force, args.version):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
