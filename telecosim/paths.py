"""Where the project's files are, in a checkout or an installed package, and where its builds go.

In a checkout (an editable install, ``make``), the package's parts are the repository's top-level folders and
builds go to ``<checkout>/build``. In a plain ``pip install``, they are folders of the installed package, which
is never written to: builds go to the user's cache, ``$XDG_CACHE_HOME/telecosim/<version>`` (default
``~/.cache/...``). ``TELECOSIM_BUILD_DIR`` overrides both.

The versions of installed distributions (``installed_versions``; the project's own: ``version``) are kept in
``<build>/cache/versions.json`` between processes, for what importlib.metadata costs each process
(``installed_versions``).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
from importlib import util
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def part_dir(name: str) -> Path:
    """The folder of the subpackage ``telecosim.<name>`` (``fmus``, ``models``, ``orchestrator``, ``scenarios``)."""
    spec = util.find_spec(f"telecosim.{name}")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError(f"telecosim.{name} is not installed with telecosim")
    return Path(list(spec.submodule_search_locations)[0]).resolve()


def checkout_root() -> Path | None:
    """The repository's root when the project runs from a checkout, else None."""
    root = part_dir("fmus").parent
    return root if (root / "pyproject.toml").is_file() and (root / "telecosim").is_dir() else None


def version() -> str:
    return installed_versions(("telecosim",))["telecosim"] or "0.0.0+source"


def build_dir() -> Path:
    """Where the FMUs and the native loop are built (module docstring)."""
    return _chosen_build_dir() or user_cache_dir() / version()


def cache_dir() -> Path:
    """Where what every version of the project may share is kept (``VERSIONS_CACHE``): the build folder of a
    checkout or of ``TELECOSIM_BUILD_DIR``, else the user's cache, above its folders per version."""
    return _chosen_build_dir() or user_cache_dir()


def user_cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "telecosim"


def _chosen_build_dir() -> Path | None:
    """``TELECOSIM_BUILD_DIR``, else a checkout's build/; None for an installed package."""
    override = os.environ.get("TELECOSIM_BUILD_DIR")
    if override:
        return Path(override).expanduser().resolve()
    root = checkout_root()
    return root / "build" if root is not None else None


def scenarios_dir() -> Path:
    """The shipped scenarios (``scenarios/`` of the checkout, ``telecosim/scenarios`` of an install)."""
    root = checkout_root()
    return root / "scenarios" if root is not None else part_dir("scenarios")


def scenario_file(name_or_path) -> Path:
    """A scenario given on the command line: the path as given when it exists, else a shipped scenario by its
    name relative to :func:`scenarios_dir` (``experiment1``, ``experiment1.yaml``, ``beyond/table_push``).
    A name that is neither is returned unchanged, for the loader to report as a missing file."""
    path = Path(name_or_path)
    if path.exists():
        return path
    for candidate in (path, path.with_name(path.name + ".yaml")):
        shipped = scenarios_dir() / candidate
        if not candidate.is_absolute() and shipped.is_file():
            return shipped
    return path


# ------------------------------------------------------------------------------------- installed versions

VERSIONS_CACHE = Path("cache") / "versions.json"     # in cache_dir()


def installed_versions(names) -> dict[str, str | None]:
    """{distribution name: its installed version, None if not installed}, as importlib.metadata.version says.

    importlib.metadata lists the folders of sys.path for the distributions' metadata folders and parses the
    METADATA file of the one asked for: ~40 ms to import and ~1 ms a name, every process. Its answers are
    kept in ``VERSIONS_CACHE`` under the names of those metadata folders (``distribution_folders``): installing,
    upgrading or removing a distribution adds, renames or removes its ``<name>-<version>.dist-info``."""
    names = tuple(names)
    key = distribution_folders()
    path = cache_dir() / VERSIONS_CACHE
    entries = _read_versions(path)
    known = next((e["versions"] for e in entries if e.get("key") == key), {})
    missing = [n for n in names if n not in known]
    if missing:
        known = {**known, **_metadata_versions(missing)}
        others = [e for e in entries if e.get("key") != key][:VERSIONS_KEPT - 1]
        _write_versions(path, [{"key": key, "versions": known}] + others)
    return {n: known[n] for n in names}


VERSIONS_KEPT = 8      # environments (interpreters, search paths) whose versions the cache keeps, latest first


def distribution_folders() -> str:
    """A digest of sys.prefix and of the distribution metadata folders (``*.dist-info``, ``*.egg-info``) of each
    sys.path folder that holds any: what importlib.metadata finds. A folder without any adds nothing (a script's
    own folder, the current one), so that the search paths of a command, a script and a test share the key; a
    zip archive on the path adds its size and time. Within a process the folders are listed again only when
    the modification time of one of them moved (importlib.metadata's own rule for its listings)."""
    times = _path_times()
    if _LISTED.get("times") != times:
        _LISTED.update(times=times, digest=_listing_digest())
    return _LISTED["digest"]


_LISTED: dict = {}      # the last listing's digest and the sys.path times it was taken at


def _path_times() -> list:
    times = [sys.prefix]
    for entry in map(os.path.abspath, sys.path):
        try:
            times.append((entry, os.stat(entry).st_mtime_ns))
        except OSError:
            times.append((entry, None))
    return times


def _listing_digest() -> str:
    listing = [sys.prefix]
    for entry in map(os.path.abspath, sys.path):
        try:
            found = sorted(n for n in os.listdir(entry) if n.lower().endswith((".dist-info", ".egg-info")))
        except NotADirectoryError:
            stat = os.stat(entry)
            found = [stat.st_size, stat.st_mtime_ns]
        except OSError:
            continue
        if found:
            listing.append([entry, found])
    return hashlib.sha256(json.dumps(listing).encode("utf-8")).hexdigest()


def _metadata_versions(names) -> dict[str, str | None]:
    from importlib import metadata     # lazy: ~40 ms, only when the cache does not answer
    found = {}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    return found


def _read_versions(path: Path) -> list:
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    return [e for e in entries if isinstance(e, dict) and isinstance(e.get("versions"), dict)] \
        if isinstance(entries, list) else []


def _write_versions(path: Path, entries: list) -> None:
    """Written whole under a name of this process's, then renamed: concurrent runs never read half a file. A
    folder that cannot be written leaves the cache unwritten, never a run failed."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(entries, sort_keys=True), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
