"""Build the robot controllers' native maths (models/native/robot_maths.cpp) into ``<build>/native/``.

The C++ is compiled with ``$CXX`` (default ``c++``) against the headers of the ``pin`` wheel (Pinocchio, boost)
and of ``cmeel-eigen`` (Eigen), both under the wheels' ``cmeel.prefix``, and linked to the wheel's
``libpinocchio_default.so`` by its soname only (no run path): the library loads into a process that imported
``pinocchio``, whose copy then serves it, wherever that environment is. No ``-march``/``-mfma``: the code
Pinocchio's headers inline rounds as the wheel's does. ``-DTC_SOURCE_DIGEST`` records the source it is built
from (models/native/__init__.py refuses a stale library).

Incremental: rebuilt when the fingerprint (the source, this file, the flags, the compiler's version, the
versions of ``pin`` and ``cmeel-eigen``) differs from the stamp beside the library. Deterministic: the same
inputs give the same bytes (a fixed source name in a scratch folder, stripped, no paths recorded).
:func:`current_library` is called by the Python units' build (fmus/builder/python.py bundles the library in
every Python FMU, beside models/native/__init__.py).
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from telecosim import paths
from telecosim.errors import BuildError
from telecosim.models import native

DEFINES = ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",       # the wheel's compiled algorithms, not inlined copies
           "BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",   # the wheel's (its CMake target):
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12")   # its joint variant's ABI
CXXFLAGS = ("-std=c++17", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-s", "-Wall")
LDLIBS = ("-lpinocchio_default",)
VERSIONS = ("pin", "cmeel-eigen")       # the distributions whose headers and library it is built against


def cxx() -> str:
    return os.environ.get("CXX", "c++")


@functools.cache
def compiler_id(compiler: str) -> str:
    try:
        return subprocess.run([compiler, "--version"], capture_output=True, text=True, check=True,
                              encoding="utf-8").stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError, IndexError):
        raise BuildError(f"cannot run the C++ compiler '{compiler}' (set $CXX): models/native/robot_maths.cpp "
                         f"needs one") from None


def cmeel_prefix() -> Path:
    """The wheels' prefix (include/, lib/), found from where ``pinocchio`` is installed (not imported)."""
    spec = importlib.util.find_spec("pinocchio")
    origin = Path(spec.origin).resolve() if spec and spec.origin else None
    for parent in origin.parents if origin else ():
        if parent.name == "cmeel.prefix":
            return parent
    raise BuildError(f"pinocchio (the 'pin' wheel) is not installed as a cmeel wheel (found at {origin}): "
                     f"its headers and libpinocchio_default.so are needed for {native.SOURCE.name}")


def _command(prefix: Path, source: str, out: str, digest: str) -> list[str]:
    include = prefix / "include"
    if not (include / "eigen3" / "Eigen" / "Cholesky").is_file():
        raise BuildError(f"no Eigen headers in {include / 'eigen3'}: install 'cmeel-eigen' (pyproject.toml)")
    return [cxx(), *CXXFLAGS, *(f"-D{d}" for d in DEFINES), f'-DTC_SOURCE_DIGEST="{digest}"',
            "-I", str(include), "-I", str(include / "eigen3"), "-o", out, source, "-L", str(prefix / "lib"), *LDLIBS]


def fingerprint() -> str:
    h = hashlib.sha256()
    versions = paths.installed_versions(VERSIONS)
    h.update(f"{compiler_id(cxx())}|{CXXFLAGS}|{DEFINES}|{LDLIBS}|{sorted(versions.items())}".encode())
    for path in (native.SOURCE, Path(__file__).resolve()):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def library_path() -> Path:
    return paths.build_dir() / "native" / native.LIBRARY


def current_library(force: bool = False) -> Path:
    """The library, built first if it is missing or its stamp is not the current fingerprint."""
    lib = library_path()
    stamp = lib.with_name(f"{lib.name}.sha256")
    digest = fingerprint()
    if not force and lib.is_file() and stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == digest:
        return lib
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="telecosim_native_") as tmp:
        shutil.copyfile(native.SOURCE, Path(tmp) / native.SOURCE.name)
        cmd = _command(cmeel_prefix(), native.SOURCE.name, native.LIBRARY, native.source_digest())
        try:
            run = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, check=False, encoding="utf-8")
        except OSError as e:
            raise BuildError(f"cannot run the C++ compiler '{cxx()}' (set $CXX): {e}") from None
        if run.returncode != 0:
            raise BuildError(f"compiling {native.SOURCE} failed:\n{' '.join(cmd)}\n{run.stderr}")
        tmp_lib = lib.with_name(f"{lib.name}.{os.getpid()}.tmp")
        shutil.copyfile(Path(tmp) / native.LIBRARY, tmp_lib)
        os.replace(tmp_lib, lib)
    stamp.write_text(digest + "\n", encoding="utf-8")
    return lib


if __name__ == "__main__":
    print(current_library(force=True))
