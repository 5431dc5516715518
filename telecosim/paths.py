"""Where the project's files are, in a checkout or an installed package, and where its builds go.

In a checkout (an editable install, ``make``), the package's parts are the repository's top-level folders and
builds go to ``<checkout>/build``. In a plain ``pip install``, they are folders of the installed package, which
is never written to: builds go to the user's cache, ``$XDG_CACHE_HOME/telecosim/<version>`` (default
``~/.cache/...``). ``TELECOSIM_BUILD_DIR`` overrides both.
"""
from __future__ import annotations

import os
from importlib import metadata, util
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
    try:
        return metadata.version("telecosim")
    except metadata.PackageNotFoundError:
        return "0.0.0+source"


def build_dir() -> Path:
    """Where the FMUs and the native loop are built (module docstring)."""
    override = os.environ.get("TELECOSIM_BUILD_DIR")
    if override:
        return Path(override).expanduser().resolve()
    root = checkout_root()
    if root is not None:
        return root / "build"
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "telecosim" / version()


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
