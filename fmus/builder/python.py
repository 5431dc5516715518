"""Build chain of the Python-backed units: ``fmus/<role>/<Name>/`` -> ``<Name>.fmu``.

The FMU is assembled here from pythonfmu's shipped runtime, not with
``pythonfmu.FmuBuilder`` (which imports and instantiates the unit in the build
process, writes a timestamped, random-GUID modelDescription.xml and a
non-deterministic zip)::

    modelDescription.xml                 telecosim.fmus.builder.modeldescription.model_description(spec, ...)
    documentation/index.html             generated table of the variables
    binaries/linux64/<Name>.so           FMI front end, compiled from fmus/fmi_python/export_shim.c
                                           (fmi2* forwarding) + python_runtime.c (Python start-up)
    binaries/linux64/pythonfmu-export.so pythonfmu's export library, unchanged
    resources/slavemodule.txt            name of the entry module (read by pythonfmu)
    resources/<entry>.py                 generated entry module (see BOOTSTRAP)
    resources/telecosim_bundle.json      SHA-256 of every bundled file
    resources/telecosim/                 the part of the telecosim package the unit runs on: errors.py,
                                           fmus/{spec.py, contracts.py, units.yaml, fmi_python/pyunit.py}, the unit's
                                           fmus/<role>/<Name>/ (unit.py, unit.yaml, any other files there)
                                           and each of ``project_packages`` (e.g. models/)
                                           with models/native/libtelecosim_robot_maths.so, the controllers'
                                           native maths (fmus/builder/native_maths.py; the host's pinocchio
                                           serves its libpinocchio_default.so)
    resources/pythonfmu/                 pythonfmu's Python package (matches the binary)
    resources/**/__pycache__/<m>.<tag>.pyc byte-code of every bundled .py (see BYTE-CODE below)

Import inside the FMU: the unit imports ``telecosim.fmus.fmi_python.pyunit``, ``telecosim.models...``
exactly as in the repository. The entry module imports them from the FMU's resources
directory *in isolation*: the host's modules of the bundled top-level names
(``telecosim``, ``pythonfmu``) are taken out of
``sys.modules`` for the duration of the import and put back afterwards, each
imported module is checked to come from the resources directory, and every
file is first checked against the manifest. So an orchestrator that imported
the repository's ``telecosim`` always runs the FMU's bundled (built)
code, two FMUs never share unit modules, and the host never picks up the
FMU's copies (pythonfmu's resources entry on ``sys.path`` is removed again).
Rule for unit code: import project modules at module level. Not bundled: the
third-party packages (numpy, PyYAML, ...), which come from the host's Python.

Byte-code: an FMU is extracted into a fresh folder at every load, so without it every bundled module
(about 27 per unit, 5 Python units in experiment 1) is compiled from source at every run. Each ``.py``
of the bundle (and the entry module) gets its ``__pycache__`` file, hash-based (PEP 552) with
``PYC_INVALIDATION`` = CHECKED_HASH: the interpreter takes it only while the source next to it hashes
to the value in its header (a few µs per module; the extracted files' mtimes, which zipfile sets to
the extraction time, do not matter), otherwise it compiles the source as before. An interpreter with
another cache tag (another Python version, or ``-O``) does not look at these files and compiles the
sources. The ``.pyc`` files are in the manifest like the sources. They are compiled by the build's
interpreter in a fresh child process (``-S``, hash seed 0, the files in sorted order): marshal's
output depends on what else the compiling process holds (a string referenced elsewhere is written
as a back-reference), so compiling in the build process would give different bytes after different
imports, and the build must give identical bytes for identical inputs.

Fixes over pythonfmu's own output: our modelDescription.xml (InitialUnknowns,
no ``continuous`` on Integer/Boolean, units, deterministic GUID, default
experiment); the front end maps logged errors to fmi2Error (pythonfmu gives
fmi2Discard, or fmi2Fatal followed by a crash of the host), always forwards
warnings and errors (pythonfmu drops them unless loggingOn), escapes '%' in
messages, decodes the resource URI fully and checks the GUID. Only linux64 is
built (the front end is compiled with the C compiler ``$CC``, default ``cc``,
against the same FMI 2.0 headers as the native units: :func:`telecosim.fmus.builder.native.fmi_include_dir`).
"""
from __future__ import annotations

import ast
import functools
import hashlib
import html
import json
import marshal
import os
import py_compile
import subprocess
import sys
import tempfile
from pathlib import Path

import pythonfmu

import telecosim
from telecosim import paths

from telecosim.fmus.builder.modeldescription import guid as model_guid
from telecosim.fmus.builder.modeldescription import model_description
from telecosim.fmus.builder.archive import write_fmu_archive
from telecosim.fmus.builder.native import fmi_include_dir
from telecosim.fmus.builder import native_maths
from telecosim.errors import BuildError
from telecosim.fmus.spec import FMUS_DIR, UnitSpec

PYTHONFMU_DIR = Path(pythonfmu.__file__).resolve().parent
PYTHONFMU_BINARY = PYTHONFMU_DIR / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
SHIM_DIR = FMUS_DIR / "fmi_python"
TELECOSIM_DIR = Path(telecosim.__file__).resolve().parent
TELECOSIM_MODELS = paths.part_dir("models")
#: The FMI front end: the fmi2* entry points forwarding to pythonfmu (export_shim.c) and the
#: Python start-up for hosts without Python (python_runtime.c); all compiled into one library.
SHIM_C_SOURCES = (SHIM_DIR / "export_shim.c", SHIM_DIR / "python_runtime.c")
SHIM_SOURCES = SHIM_C_SOURCES + (SHIM_DIR / "python_runtime.h",)
INNER_NAME = "pythonfmu-export.so"          # must match INNER_LIBRARY in export_shim.c
MANIFEST = "telecosim_bundle.json"
GENERATION_TOOL = f"telecosim fmus/builder/python.py (pythonfmu {pythonfmu.__version__})"

#: <CoSimulation> flags, as pythonfmu declares them, made true for our front end.
COSIM_ATTRIBUTES = {
    "needsExecutionTool": "true",               # runs in the host's Python interpreter
    "canInterpolateInputs": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUstate": "false",            # units keep state outside the FMI variables
    "canSerializeFMUstate": "false",
    "providesDirectionalDerivative": "false",
}

#: The package's files a Python unit needs at run time: bundle path -> file (spec.py reads the units.yaml
#: beside it).
RUNTIME_FILES = {"telecosim/errors.py": TELECOSIM_DIR / "errors.py",
                 "telecosim/fmus/spec.py": FMUS_DIR / "spec.py",
                 "telecosim/fmus/contracts.py": FMUS_DIR / "contracts.py",
                 "telecosim/fmus/units.yaml": FMUS_DIR / "units.yaml",
                 "telecosim/fmus/fmi_python/pyunit.py": SHIM_DIR / "pyunit.py"}
_BUILD_FILES = (Path(__file__).resolve(), Path(__file__).resolve().parent / "modeldescription.py", *SHIM_SOURCES)

#: How the shipped byte-code is validated by the importing interpreter (module doc: Byte-code).
PYC_INVALIDATION = py_compile.PycInvalidationMode.CHECKED_HASH
_PYC_FLAGS = {py_compile.PycInvalidationMode.CHECKED_HASH: 0b11,      # PEP 552: hash-based, check_source
              py_compile.PycInvalidationMode.UNCHECKED_HASH: 0b01}
ENTRY_KEY = "<entry module>"   # the entry module's name depends on the bundle's digest, its code does not

_SKIP_DIRS = {"__pycache__", ".git", ".pytest_cache", ".mypy_cache"}
_SKIP_SUFFIXES = (".pyc", ".pyo", ".swp", "~", ".tmp")


# ------------------------------------------------------------------- inputs
def _walk(directory: Path):
    """os.walk of a source tree to bundle, its caches and hidden folders left out."""
    for root, dirs, names in os.walk(directory):
        dirs[:] = sorted(d for d in dirs if d not in _SKIP_DIRS and not d.startswith("."))
        yield root, names


def _package_files(directory: Path) -> list[Path]:
    """Files of a source tree to bundle: everything but caches, hidden and editor files."""
    files = []
    for root, names in _walk(directory):
        for name in sorted(names):
            if name.startswith(".") or name.endswith(_SKIP_SUFFIXES):
                continue
            path = Path(root) / name
            if path.is_file():
                files.append(path)
    return files


def _pythonfmu_files() -> list[Path]:
    return sorted(PYTHONFMU_DIR.glob("*.py"))


def _check_packages(project_packages) -> list[Path]:
    """The packages bundled beside the unit (None: the project's models, what every unit of it imports)."""
    if project_packages is None:
        project_packages = [TELECOSIM_MODELS]
    packages = [Path(p).resolve() for p in project_packages]
    names = set()
    for pkg in packages:
        if not (pkg / "__init__.py").is_file():
            raise BuildError(f"project package {pkg}: not a regular package (no __init__.py); "
                             f"namespace packages cannot be isolated inside the FMU")
        if not pkg.name.isidentifier():
            raise BuildError(f"project package {pkg}: '{pkg.name}' is not an importable name")
        if pkg.name in ("telecosim", "pythonfmu"):
            raise BuildError(f"project package {pkg}: '{pkg.name}' is bundled by the build itself")
        if pkg.name in names:
            raise BuildError(f"project packages: two packages named '{pkg.name}'")
        names.add(pkg.name)
    return sorted(packages, key=lambda p: p.name)


def python_inputs(spec: UnitSpec, project_packages=None) -> list[Path]:
    """The files of the project whose content affects ``build_python(spec, ...)``
    (sorted, absolute; all inside the repository). The build also depends on
    :func:`python_external_inputs` and on the C compiler ``$CC`` (and, as the native units,
    on the FMI 2.0 headers of :func:`telecosim.fmus.builder.native.fmi_include_dir`, frozen by the standard),
    and on the interpreter that compiles the byte-code. fmus/builder/__init__.py's fingerprint does not hold the
    interpreter: after a change of Python version an FMU built before still runs (it compiles its
    sources, as one without byte-code) until ``telecosim build --force`` rebuilds it."""
    files = set(_package_files(spec.source_dir))
    files.update(RUNTIME_FILES.values())
    files.update(_BUILD_FILES)
    for pkg in _check_packages(project_packages):
        files.update(_package_files(pkg))
    return sorted(Path(f).resolve() for f in files)


def python_listings(spec: UnitSpec, project_packages=None) -> list[Path]:
    """The folders whose listings choose the files of :func:`python_inputs` and :func:`python_external_inputs`
    (a file added to one of them is bundled): those of the trees walked and pythonfmu's package."""
    trees = [spec.source_dir, *_check_packages(project_packages)]
    return sorted({Path(root) for tree in trees for root, _ in _walk(tree)} | {PYTHONFMU_DIR})


def python_external_inputs() -> list[Path]:
    """The files outside the project that are copied into every Python FMU:
    pythonfmu's Python package and export library (site-packages), and the native maths library
    (<build>/native/, built here first if it is not current)."""
    return sorted(_pythonfmu_files() + [PYTHONFMU_BINARY, native_maths.current_library()])


# ----------------------------------------------------------------- the zip
def _check_unit_source(spec: UnitSpec) -> None:
    source = spec.source_dir / "unit.py"
    if spec.kind != "python":
        raise BuildError(f"{spec.source_dir / 'unit.yaml'}: kind is '{spec.kind}', not 'python'")
    if not source.is_file():
        raise BuildError(f"{source}: missing (a Python unit is unit.yaml + unit.py)")
    try:
        tree = ast.parse(source.read_bytes(), filename=str(source))
    except SyntaxError as e:
        raise BuildError(f"{source}: {e}") from None
    if not any(isinstance(n, ast.ClassDef) and n.name == spec.name for n in tree.body):
        raise BuildError(f"{source}: defines no class {spec.name}(PyUnit) (the class is named like the unit)")


@functools.lru_cache(maxsize=32)
def _compile_shim(source_digest: str, guid: str, model: str, cc: str) -> bytes:
    del source_digest  # part of the cache key only
    with tempfile.TemporaryDirectory(prefix="telecosim_shim_") as tmp:
        out = Path(tmp) / "shim.so"
        cmd = [cc, "-shared", "-fPIC", "-O2", "-s", "-std=gnu11", "-fvisibility=hidden",
               "-Wall", "-Wextra", "-Werror", f'-DTELECOSIM_GUID="{guid}"', f'-DTELECOSIM_MODEL="{model}"',
               "-I", str(fmi_include_dir()), "-o", str(out), *map(str, SHIM_C_SOURCES), "-ldl", "-lpthread"]
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, check=False, encoding="utf-8")
        except OSError as e:
            raise BuildError(f"cannot run the C compiler '{cc}' (set $CC): {e}") from None
        if run.returncode != 0:
            sources = " ".join(map(str, SHIM_C_SOURCES))
            raise BuildError(f"compiling {sources} failed:\n{' '.join(cmd)}\n{run.stderr}")
        return out.read_bytes()


def _shim(spec: UnitSpec, version: str) -> bytes:
    h = hashlib.sha256()
    for path in SHIM_SOURCES:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    digest = h.hexdigest()
    return _compile_shim(digest, model_guid(spec, version), spec.name, os.environ.get("CC", "cc"))


# The child that compiles: reads {name: source} (marshal) on stdin, writes (cache tag, {name: pyc}) or,
# for a source that does not compile, exits 1 with "name:line: message" on stderr.
_COMPILER = """\
import importlib.util, marshal, sys
sources, flags = marshal.loads(sys.stdin.buffer.read())
header = importlib.util.MAGIC_NUMBER + flags.to_bytes(4, "little")
out = {}
for name in sorted(sources):
    try:
        code = compile(sources[name], name, "exec", dont_inherit=True, optimize=0)
    except (SyntaxError, ValueError) as e:
        sys.stderr.write(f"{name}:{getattr(e, 'lineno', '?')}: {e}\\n")
        sys.exit(1)
    out[name] = header + importlib.util.source_hash(sources[name]) + marshal.dumps(code)
    del code
sys.stdout.buffer.write(marshal.dumps((sys.implementation.cache_tag, out)))
"""


def byte_code(sources: dict[str, bytes], mode=None) -> tuple[str | None, dict[str, bytes]]:
    """``(cache tag, {name: .pyc bytes})`` of ``sources`` ({name: source}), compiled by this interpreter in
    a fresh child (module doc: Byte-code); ``mode``: a hash-based ``py_compile.PycInvalidationMode``
    (default ``PYC_INVALIDATION``). A cache tag of None: this interpreter caches no byte-code."""
    if sys.implementation.cache_tag is None:
        return None, {}
    flags = _PYC_FLAGS[mode or PYC_INVALIDATION]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["PYTHONHASHSEED"] = "0"      # frozenset constants are written in hash order
    run = subprocess.run([sys.executable, "-S", "-s", "-B", "-c", _COMPILER],
                         input=marshal.dumps((sources, flags)), capture_output=True, env=env, check=False)
    if run.returncode != 0:
        raise BuildError(f"compiling the bundled Python sources failed: {run.stderr.decode(errors='replace')}")
    return marshal.loads(run.stdout)


def pyc_name(source: str, tag: str) -> str:
    """Where the interpreter looks for the byte-code of ``source`` (a '/'-separated path): __pycache__."""
    folder, _, file = source.rpartition("/")
    return f"{folder}/" * bool(folder) + f"__pycache__/{file.removesuffix('.py')}.{tag}.pyc"


_GENERATED_INIT = b'"""Bundled by fmus/builder/python.py: the part of the telecosim package a Python unit runs on."""\n'

BOOTSTRAP = '''\
"""Entry module of the {unit} FMU, generated by telecosim's fmus/builder/python.py.

pythonfmu's export library puts the resources directory at sys.path[0],
imports this module (named in slavemodule.txt), picks the class whose MRO
holds a class *named* Fmi2Slave and calls it with instance_name, resources,
logger, visible. That class, {unit} below, is a dispatcher: it returns an
instance of the unit loaded from the instance's resources directory.

Loading, once per resources directory and bundle: every file is checked
against its SHA-256 in {manifest}; then {module} is imported with the host's
modules of the packages {packages} moved out of sys.modules (and put back
afterwards) and a finder first on sys.meta_path that takes those packages
from the resources directory only; every module imported from them is
checked to come from there. pythonfmu's sys.path entry is removed again. So
the FMU always runs its bundled code and the host never sees it. Unit code
must import at module level (a lazy import would see the host's modules).
"""
import hashlib
import importlib
import importlib.machinery
import json
import os
import sys
import threading

_UNIT = {unit!r}
_MODULE = {module!r}
_PACKAGES = {packages!r}
_MANIFEST = {manifest!r}
# pythonfmu executes this file a second time in the module's globals (to look
# for the class): keep the state in the globals.
_STATE = globals().setdefault("_STATE", {{"lock": threading.RLock(), "units": {{}}}})


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _import_unit(root, manifest):
    for rel, digest in sorted(manifest["files"].items()):
        path = os.path.join(root, *rel.split("/"))
        try:
            actual = _sha256(path)
        except OSError as e:
            raise ImportError(f"{{_UNIT}} FMU: bundled file resources/{{rel}} is unreadable: {{e}}") from None
        if actual != digest:
            raise ImportError(f"{{_UNIT}} FMU: bundled file resources/{{rel}} differs from the FMU's "
                              f"manifest (modified after extraction?)")

    def ours(name):
        return name.partition(".")[0] in _PACKAGES

    class BundleFinder:
        """First on sys.meta_path during the import: the bundled packages come from
        the resources directory only (whatever other finders, e.g. editable installs, say)."""

        @staticmethod
        def find_spec(name, path=None, target=None):
            if not ours(name):
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, [root] if path is None else path)
            if spec is None:
                raise ModuleNotFoundError(f"No module named {{name!r}} in the {{_UNIT}} FMU's resources "
                                          f"(bundle it: project_packages)", name=name)
            return spec

    finder = BundleFinder()
    saved = {{n: m for n, m in sys.modules.items() if ours(n)}}
    for n in saved:
        del sys.modules[n]
    sys.meta_path.insert(0, finder)
    importlib.invalidate_caches()
    loaded = {{}}
    try:
        module = importlib.import_module(_MODULE)
        loaded = {{n: m for n, m in sys.modules.items() if ours(n)}}
    finally:
        sys.meta_path.remove(finder)
        for n in [n for n in sys.modules if ours(n)]:
            del sys.modules[n]
        sys.modules.update(saved)
    prefix = os.path.join(root, "")
    for name, mod in sorted(loaded.items()):
        paths = [getattr(mod, "__file__", None)] + list(getattr(mod, "__path__", None) or [])
        for p in paths:
            if p and not os.path.realpath(p).startswith(prefix):
                raise ImportError(f"{{_UNIT}} FMU: module {{name}} was imported from {{p}}, "
                                  f"not from the FMU's resources {{root}}")
    cls = getattr(module, _UNIT, None)
    base = getattr(loaded.get("telecosim.fmus.fmi_python.pyunit"), "PyUnit", None)
    if not (isinstance(cls, type) and base is not None and issubclass(cls, base)):
        raise ImportError(f"{{_UNIT}} FMU: {{_MODULE}} defines no class {{_UNIT}}(telecosim.fmus.fmi_python.pyunit.PyUnit)")
    return cls


def _load(resources):
    root = os.path.realpath(resources)
    with open(os.path.join(root, _MANIFEST), "rb") as f:
        raw = f.read()
    key = (root, hashlib.sha256(raw).hexdigest())
    with _STATE["lock"]:
        cls = _STATE["units"].get(key)
        if cls is None:
            cls = _STATE["units"][key] = _import_unit(root, json.loads(raw))
    return cls


def _forget_sys_path(resources):
    for p in {{resources, os.path.realpath(resources)}}:
        while p in sys.path:
            sys.path.remove(p)


class Fmi2Slave:
    """Marker for pythonfmu's class search (it matches the class name Fmi2Slave)."""


class {unit}(Fmi2Slave):
    """Dispatcher: ``{unit}(**kwargs)`` is the unit loaded from kwargs['resources']."""

    def __new__(cls, **kwargs):
        resources = kwargs.get("resources") or os.path.dirname(os.path.abspath(__file__))
        _forget_sys_path(resources)
        return _load(resources)(**kwargs)
'''


def _documentation(spec: UnitSpec, version: str) -> bytes:
    e = html.escape
    rows = []
    for s in spec.scalars:
        start = "" if s.start is None else (str(s.start).lower() if s.type == "Boolean" else repr(s.start))
        cells = [s.name, str(s.vr), s.type, s.causality, s.variability, s.initial or "", start,
                 s.unit or "", s.description]
        rows.append("<tr>" + "".join(f"<td>{e(c)}</td>" for c in cells) + "</tr>")
    head = ["name", "valueReference", "type", "causality", "variability", "initial", "start",
            "unit", "description"]
    text = f"""<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{e(spec.name)}</title>
<style>body{{font-family:sans-serif}} table{{border-collapse:collapse}} td,th{{border:1px solid #999;padding:2px 6px;text-align:left}}</style>
</head>
<body>
<h1>{e(spec.name)}</h1>
<p>{e(spec.description)}</p>
<p>Version {e(version)}; FMI 2.0 Co-Simulation, Python-backed (pythonfmu {e(pythonfmu.__version__)}, runs in
the host's Python interpreter, which must provide numpy and PyYAML). Default experiment: step
{spec.default_step!r} s, stop {spec.default_stop!r} s. Generated from <code>fmus/{e(spec.source_dir.parent.name)}/{e(spec.name)}/unit.yaml</code>
by {e(GENERATION_TOOL)}.</p>
<table>
<tr>{"".join(f"<th>{e(h)}</th>" for h in head)}</tr>
{chr(10).join(rows)}
</table>
</body>
</html>
"""
    return text.encode()


def _bundled_name(package: Path) -> str:
    return "telecosim/models" if package == TELECOSIM_MODELS else package.name


def _entries(spec: UnitSpec, version: str, packages: list[Path]) -> dict[str, bytes]:
    """arcname -> content, for the whole FMU."""
    resources: dict[str, bytes] = {}

    def add_tree(directory: Path, prefix: str):
        for f in _package_files(directory):
            resources[f"{prefix}/{f.relative_to(directory).as_posix()}"] = f.read_bytes()

    role = spec.source_dir.parent.name
    unit_prefix = f"telecosim/fmus/{role}/{spec.name}"
    add_tree(spec.source_dir, unit_prefix)
    for package in ("telecosim", "telecosim/fmus", "telecosim/fmus/fmi_python", f"telecosim/fmus/{role}", unit_prefix):
        resources.setdefault(f"{package}/__init__.py", _GENERATED_INIT)   # regular packages: isolated
    for rel, path in RUNTIME_FILES.items():
        resources[rel] = path.read_bytes()
    for f in _pythonfmu_files():
        resources[f"pythonfmu/{f.name}"] = f.read_bytes()
    for pkg in packages:            # the project's models inside telecosim, another package under its own name
        add_tree(pkg, _bundled_name(pkg))
    if TELECOSIM_MODELS in packages:   # the compiled models/native, beside its binding (models/native/__init__.py)
        library = native_maths.current_library()
        resources[f"telecosim/models/native/{library.name}"] = library.read_bytes()
    tops = ("telecosim", "pythonfmu") + tuple(_bundled_name(p) for p in packages if p != TELECOSIM_MODELS)
    module = f"telecosim.fmus.{role}.{spec.name}.unit"
    bootstrap = BOOTSTRAP.format(unit=spec.name, module=module, packages=tops, manifest=MANIFEST).encode()
    sources = {rel: data for rel, data in resources.items() if rel.endswith(".py")}
    tag, compiled = byte_code({**sources, ENTRY_KEY: bootstrap})
    resources.update({pyc_name(rel, tag): compiled[rel] for rel in sources})

    files = {rel: hashlib.sha256(data).hexdigest() for rel, data in sorted(resources.items())}
    bundle_digest = hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()
    entry = f"telecosim_{spec.name}_{bundle_digest[:16]}"
    manifest = {"unit": spec.name, "version": version, "module": module, "packages": list(tops),
                "entry": entry, "files": files}
    resources[MANIFEST] = (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode()
    resources["slavemodule.txt"] = entry.encode()
    resources[f"{entry}.py"] = bootstrap
    if tag is not None:
        resources[pyc_name(f"{entry}.py", tag)] = compiled[ENTRY_KEY]

    entries = {f"resources/{rel}": data for rel, data in resources.items()}
    entries["modelDescription.xml"] = model_description(spec, version, GENERATION_TOOL, COSIM_ATTRIBUTES)
    entries["documentation/index.html"] = _documentation(spec, version)
    entries[f"binaries/linux64/{spec.name}.so"] = _shim(spec, version)
    entries[f"binaries/linux64/{INNER_NAME}"] = PYTHONFMU_BINARY.read_bytes()
    return entries


def build_python(spec: UnitSpec, fmu_path, version: str, project_packages=None) -> Path:
    """Build the FMU of a Python unit at ``fmu_path`` (atomically; identical inputs give
    identical bytes) and return its path. ``project_packages``: directories of
    the project's own packages the unit imports (e.g. the repository's ``models``)."""
    _check_unit_source(spec)
    packages = _check_packages(project_packages)
    fmu_path = Path(fmu_path)
    write_fmu_archive(fmu_path, _entries(spec, version, packages))
    return fmu_path
