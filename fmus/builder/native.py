"""Build a native (C) unit into an FMI 2.0 or FMI 3.0 Co-Simulation .fmu.

A native unit is ``fmus/<role>/<Name>/unit.yaml`` (the interface, see
:mod:`telecosim.fmus.spec`) plus ``fmus/<role>/<Name>/model.c`` (the maths). The shared
FMI layer is ``fmus/fmi_c/fmu.{h,c}`` (FMI 2.0) or ``fmu3.c`` (FMI 3.0, over the same ``fmu.h``)
over the version-neutral core ``fmu_core.{h,c}``: one model, two FMI layers, two binaries.
From the declaration this module generates ``unit_variables.h`` (the ``Variables`` struct, the
GUID or instantiation token, the value-reference table and the start values), compiles the layer
and the model into ``binaries/<platform>/<Name>.so`` and zips it with the ``modelDescription.xml``
of :func:`telecosim.fmus.builder.modeldescription.model_description`, the sources (so that a user
can rebuild: FMI 2.0 lists them in ``<SourceFiles>``, FMI 3.0 in ``sources/buildDescription.xml``)
and a generated documentation page. What the version changes is a :class:`Layer`, :data:`FMI2`
or :data:`FMI3`.

Builds are deterministic: the same inputs give the same .fmu bytes (sources
compiled under relative names in a scratch directory, fixed zip timestamps and
permissions, sorted entries). The FMI headers are those fmpy ships (include
path only, :func:`fmi_include_dir`; the Python units' front end uses the same).
The incremental build of every unit is :func:`telecosim.fmus.builder.build_all`.
"""
from __future__ import annotations

import html
import math
import os
import platform
import shlex
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from telecosim.fmus.builder.modeldescription import build_description, guid, model_description
from telecosim.fmus.builder.archive import write_fmu_archive
from telecosim.errors import BuildError
from telecosim.fmus.builder import build_all, default_out
from telecosim.fmus.spec import FMUS_DIR, UNITS_FILE, UnitSpec, all_specs

COMMON_DIR = FMUS_DIR / "fmi_c"
HEADER_NAME = "unit_variables.h"
DEFAULT_VERSION = "0.1.0"
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared",
          "-fvisibility=hidden")
LDLIBS = ("-lm",)


#: the shared C a unit's contracts (unit.yaml ``implements:``) bring into its sources/
CONTRACT_SOURCES = {"passivity_layer": ("passivity_layer.h",)}


@dataclass(frozen=True)
class Layer:
    """What an FMI version changes in a native build: the C layer over fmu_core, the platform folder,
    the identity, the <CoSimulation> capabilities, where the sources are described."""
    version: str                  # "2.0", "3.0"
    layer: str                    # the FMI layer in fmus/fmi_c, compiled with fmu_core.c and model.c
    generation_tool: str          # the modelDescription's generationTool
    platforms: dict               # platform_dir() -> the archive's binaries/ folder name
    identity: str                 # the modelDescription attribute MODEL_GUID carries
    token_suffix: str             # appended to the version for MODEL_GUID (FMI 3.0: "+fmi3")
    cosim_attributes: dict        # the capabilities of the C layer
    build_description: bool       # sources described by sources/buildDescription.xml, not <SourceFiles>

    def common_sources(self, spec: UnitSpec) -> tuple[str, ...]:
        """The shared C files in a unit's sources/: the FMI layer and the core, and the code the passivity
        layers share for a unit that implements that contract."""
        contracts = tuple(f for contract in spec.implements for f in CONTRACT_SOURCES.get(contract, ()))
        return (self.layer, "fmu.h", "fmu_core.c", "fmu_core.h") + contracts

    @property
    def compiled_sources(self) -> tuple[str, ...]:
        """In sources/, compiled in this order (FMI 2.0: the modelDescription's <SourceFiles>)."""
        return (self.layer, "fmu_core.c", "model.c")

    def token(self, spec: UnitSpec, version: str) -> str:
        return guid(spec, version + self.token_suffix)


# fmi2GetFMUstate & co. (fmi3Get/SetFMUState) are implemented in fmus/fmi_c/fmu_core.c (memcpy snapshots).
FMI2 = Layer(version="2.0", layer="fmu.c", generation_tool="telecosim fmus/builder/native.py",
             platforms={"linux64": "linux64"}, identity="GUID", token_suffix="",
             cosim_attributes={"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"},
             build_description=False)
# generationTool: the name the FMI 3.0 FMUs were first built under (fmus/builder/native3.py, now this module),
# kept so that the archives stay byte-identical
FMI3 = Layer(version="3.0", layer="fmu3.c", generation_tool="telecosim fmus/builder/native3.py",
             platforms={"linux64": "x86_64-linux"}, identity="instantiationToken", token_suffix="+fmi3",
             cosim_attributes={"canHandleVariableCommunicationStepSize": "true", "canGetAndSetFMUState": "true",
                               "canSerializeFMUState": "true", "hasEventMode": "false",
                               "providesIntermediateUpdate": "false", "canReturnEarlyAfterIntermediateUpdate": "false"},
             build_description=True)
LAYERS = {layer.version: layer for layer in (FMI2, FMI3)}


def layer_of(fmi_version: str) -> Layer:
    try:
        return LAYERS[fmi_version]
    except KeyError:
        raise BuildError(f"FMI version {fmi_version!r}: native units are built as {' and '.join(LAYERS)}") from None


_C_TYPE = {"Real": "double", "Integer": "int", "Boolean": "int"}
_VAR_TYPE = {"Real": "VAR_REAL", "Integer": "VAR_INTEGER", "Boolean": "VAR_BOOLEAN"}
_CAUSALITY = {"parameter": "CAUS_PARAMETER", "input": "CAUS_INPUT", "output": "CAUS_OUTPUT",
              "local": "CAUS_LOCAL"}
_C_KEYWORDS = set("""auto break case char const continue default do double else enum extern float
for goto if inline int long register restrict return short signed sizeof static struct switch
typedef union unsigned void volatile while _Bool _Complex _Imaginary""".split())


def fmi_include_dir() -> Path:
    """The one set of FMI 2.0 headers every C front end of the project is compiled against:
    fmpy's copy of the standard headers (include path only, never copied). Used by the
    native units' fmu.c (here), the Python units' front end (fmus/builder/python.py) and the
    export tests' C host (tests/export), so all see the same fmi2 types and prototypes."""
    import fmpy
    return Path(fmpy.__file__).resolve().parent / "c-code"


def platform_dir() -> str:
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise BuildError(f"native units are built for linux64 only, not "
                         f"{platform.system()} {platform.machine()}")
    return "linux64"


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_comment(text: str) -> str:
    return " ".join(text.replace("*/", "* /").split())


def _c_value(value, type_: str, where: str) -> str:
    if type_ == "Real":
        value = float(value)
        if not math.isfinite(value):
            raise BuildError(f"{where}: start value {value!r} is not finite")
        return repr(value)
    if type_ == "Boolean":
        return "1" if value else "0"
    return str(int(value))


def generate_header(spec: UnitSpec, version: str = DEFAULT_VERSION) -> str:
    """The C header ``unit_variables.h`` of a unit (included through fmu.h only).

    ``version`` enters the GUID (see :func:`telecosim.fmus.builder.modeldescription.guid`); it must be the
    version given to the modelDescription.xml.
    """
    scalars = spec.scalars
    lines = [
        f"/* Generated by fmus/builder/native.py from fmus/{spec.source_dir.parent.name}/{spec.name}/unit.yaml. "
        "Do not edit. */",
        "/* Included by fmu.h after the VariableInfo type; fmu.c defines",
        "   UNIT_VARIABLES_IMPLEMENTATION to get the table and the defaults. */",
        "#ifndef UNIT_VARIABLES_H",
        "#define UNIT_VARIABLES_H",
        "",
        "#include <stddef.h>",
        "#include <string.h>",
        "",
        f"#define MODEL_IDENTIFIER {_c_string(spec.name)}",
        f"#define MODEL_GUID {_c_string(guid(spec, version))}",
        f"#define N_VARIABLES {len(scalars)}",
        "",
        "typedef struct {",
    ]
    first_vr = {}
    for s in scalars:
        first_vr.setdefault(s.base, s.vr)
    for var in spec.variables:
        if var.name in _C_KEYWORDS:
            raise BuildError(f"{spec.name}: variable name '{var.name}' is a C keyword")
        decl = f"{_C_TYPE[var.type]} {var.name}" + (f"[{var.size}]" if var.size else "") + ";"
        vr0 = first_vr[var.name]
        vrs = f"vr {vr0}" + (f"..{vr0 + var.length - 1}" if var.size else "")
        units = ""
        if var.unit is not None:
            units = ", " + (var.unit[0] if len(set(var.unit)) == 1 else "[" + " ".join(var.unit) + "]")
        lines.append(f"    {decl:<28}/* {var.causality}{units}, {vrs}: "
                     f"{_c_comment(var.description)} */")
    lines += ["} Variables;", ""]
    for var in spec.variables:
        if var.size:
            lines.append(f"#define SIZE_{var.name} {var.size}")
    lines += [
        "",
        "extern const VariableInfo variable_table[N_VARIABLES];",
        "void variables_set_defaults(Variables *v);",
        "",
        "#ifdef UNIT_VARIABLES_IMPLEMENTATION",
        "const VariableInfo variable_table[N_VARIABLES] = {",
    ]
    for s in scalars:
        offset = f"offsetof(Variables, {s.base})"
        if s.index is not None:
            offset += f" + {s.index} * sizeof({_C_TYPE[s.type]})"
        lines.append(f"    {{{_VAR_TYPE[s.type]}, {_CAUSALITY[s.causality]}, {offset}, "
                     f"{_c_string(s.name)}}}, /* vr {s.vr} */")
    lines += [
        "};",
        "",
        "void variables_set_defaults(Variables *v)",
        "{",
        "    memset(v, 0, sizeof *v);",
    ]
    for s in scalars:
        if s.start is None:
            continue
        target = f"v->{s.base}" + (f"[{s.index}]" if s.index is not None else "")
        lines.append(f"    {target} = {_c_value(s.start, s.type, f'{spec.name}.{s.name}')};")
    lines += ["}", "#endif /* UNIT_VARIABLES_IMPLEMENTATION */", "", "#endif /* UNIT_VARIABLES_H */", ""]
    return "\n".join(lines)


def native_inputs(spec: UnitSpec, layer: Layer = FMI2) -> list[Path]:
    """Every file of the repository whose content affects the unit's .fmu (sorted, unique).

    Not included, because they are outside the repository: the compiler (and $CC) and the
    FMI headers of fmpy (frozen by the standard).
    """
    here = Path(__file__).resolve().parent
    files = [COMMON_DIR / f for f in layer.common_sources(spec)]
    files += [spec.source_dir / "unit.yaml", spec.source_dir / "model.c"]
    files += sorted(spec.source_dir.glob("*.h"))
    files += [here / "native.py", FMUS_DIR / "spec.py", here / "modeldescription.py", here / "archive.py", UNITS_FILE]
    return sorted({Path(f).resolve() for f in files})


def documentation_html(spec: UnitSpec, version: str, layer: Layer = FMI2) -> str:
    """documentation/index.html: what the unit does and its variables."""
    e = html.escape
    rows = []
    for var in spec.variables:
        name = var.name + (f"[1..{var.size}]" if var.size else "")
        if var.unit is None:
            unit = ""
        elif len(set(var.unit)) == 1:
            unit = var.unit[0]
        else:
            unit = ", ".join(var.unit)
        if var.start is None:
            start = ""
        elif len(set(var.start)) == 1:
            start = repr(var.start[0]) if var.type == "Real" else str(var.start[0])
        else:
            start = ", ".join(repr(s) for s in var.start)
        rows.append(f"<tr><td><code>{e(name)}</code></td><td>{e(var.causality)}</td>"
                    f"<td>{e(var.type)}</td><td>{e(unit)}</td><td>{e(start)}</td>"
                    f"<td>{e(var.description)}</td></tr>")
    build = (f"cc {' '.join(CFLAGS)} -I. -I&lt;FMI {layer.version} headers&gt; {' '.join(layer.compiled_sources)} "
             f"-o {e(spec.name)}.so -lm")
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{e(spec.name)}</title>",
        "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.2em .5em;"
        "vertical-align:top;text-align:left}</style>",
        "</head><body>",
        f"<h1>{e(spec.name)}</h1>",
        f"<p>Version {e(version)}, {layer.identity} <code>{e(layer.token(spec, version))}</code>. "
        f"FMI {layer.version} Co-Simulation, native (C). Designed for a communication step of "
        f"{spec.default_step!r} s.</p>",
        f"<p>{e(spec.description)}</p>",
        "<h2>Variables</h2>",
        "<p>Vectors are FMI structured names <code>name[1]</code> .. <code>name[n]</code>.</p>",
        "<table><tr><th>Name</th><th>Causality</th><th>Type</th><th>Unit</th><th>Start</th>"
        "<th>Description</th></tr>",
        *rows,
        "</table>",
        "<h2>Rebuilding</h2>",
        f"<p>The C sources are in <code>sources/</code>. On Linux: <code>{build}</code></p>",
        "</body></html>",
        "",
    ])


def _compile(spec: UnitSpec, version: str, workdir: Path, layer: Layer) -> tuple[dict[str, bytes], bytes]:
    model_c = spec.source_dir / "model.c"
    if not model_c.is_file():
        raise BuildError(f"{spec.name}: missing {model_c}")
    src = workdir / "sources"
    src.mkdir()
    sources = {name: (COMMON_DIR / name).read_bytes() for name in layer.common_sources(spec)}
    for h in sorted(spec.source_dir.glob("*.h")):
        sources[h.name] = h.read_bytes()
    sources["model.c"] = model_c.read_bytes()
    sources[HEADER_NAME] = generate_header(spec, version + layer.token_suffix).encode()
    for name, data in sources.items():
        (src / name).write_bytes(data)
    cc = shlex.split(os.environ.get("CC") or "cc")
    cmd = [*cc, *CFLAGS, "-I.", "-I", str(fmi_include_dir()), *layer.compiled_sources, "-o", f"../{spec.name}.so",
           *LDLIBS]
    proc = subprocess.run(cmd, cwd=src, capture_output=True, text=True, encoding="utf-8")
    if proc.returncode != 0:
        raise BuildError(f"{spec.name}: FMI {layer.version} compilation failed ({shlex.join(cmd)}):\n"
                         f"{proc.stdout}{proc.stderr}")
    if layer.build_description:
        sources["buildDescription.xml"] = build_description(spec, layer.compiled_sources)
    return sources, (workdir / f"{spec.name}.so").read_bytes()


def build_native(spec: UnitSpec, fmu_path: Path, version: str = DEFAULT_VERSION, fmi_version: str = "2.0") -> Path:
    """Compile and package ``spec`` as an FMI ``fmi_version`` ("2.0" or "3.0") FMU into ``fmu_path``;
    returns the .fmu path.

    ``fmu_path`` is the .fmu file, or (an existing directory, or any path not ending in
    .fmu) the directory to hold ``<Name>.fmu``. The file is replaced atomically.
    """
    layer = layer_of(fmi_version)
    if spec.kind != "native":
        raise BuildError(f"{spec.name}: kind is '{spec.kind}', not 'native'")
    fmu_path = Path(fmu_path)
    if fmu_path.is_dir() or fmu_path.suffix != ".fmu":
        fmu_path = fmu_path / f"{spec.name}.fmu"
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    plat = layer.platforms[platform_dir()]
    source_files = () if layer.build_description else layer.compiled_sources
    with tempfile.TemporaryDirectory(prefix=f"native-{spec.name}-") as tmp:
        sources, binary = _compile(spec, version, Path(tmp), layer)
        entries = {
            "modelDescription.xml": model_description(spec, version, layer.generation_tool, layer.cosim_attributes,
                                                      source_files, fmi_version=layer.version),
            f"binaries/{plat}/{spec.name}.so": binary,
            "documentation/index.html": documentation_html(spec, version, layer).encode(),
        }
        entries.update({f"sources/{name}": data for name, data in sources.items()})
        write_fmu_archive(fmu_path, entries)
    return fmu_path


def native_specs() -> list[UnitSpec]:
    """All native unit declarations (fmus/<role>/*/unit.yaml of kind native), sorted by name."""
    return all_specs("native")


def main(argv: list[str] | None = None) -> int:
    """Build native units, incrementally (telecosim.fmus.builder.build_all), as FMI 2.0 or 3.0."""
    import argparse
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, nargs="?", default=None,
                        help="output directory for <Name>.fmu (default: build/fmus, FMI 3.0 build/fmus3)")
    parser.add_argument("names", nargs="*", help="units to build (default: all native units)")
    parser.add_argument("--fmi", choices=sorted(LAYERS), default="2.0", help="the FMI version (default 2.0)")
    parser.add_argument("--version", default=None, help="the units' version (default: the project's)")
    parser.add_argument("--force", action="store_true", help="rebuild even if current")
    args = parser.parse_args(argv)
    names = args.names or [spec.name for spec in native_specs()]
    for result in build_all(args.out or default_out(args.fmi), names, args.force, log=None, version=args.version,
                            fmi_version=args.fmi):
        print(result.path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
