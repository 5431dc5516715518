"""Building the project: every unit's FMU (telecosim.fmus.builder) and the master's native loop, which the
master builds from its own C source (the units' build knows nothing of the master above it)."""
from __future__ import annotations

from pathlib import Path

from telecosim.fmus.builder import DEFAULT_OUT, BuildResult, build_all
from telecosim.orchestrator.core import native_loop


def build_project(out_dir: Path | None = None, names=None, force: bool = False, log=print) -> list[BuildResult]:
    """Build (incrementally) the named units, or every unit and the native loop; returns the units' results."""
    results = build_all(Path(out_dir) if out_dir else DEFAULT_OUT, names=names, force=force, log=log)
    if not names:
        library, rebuilt = native_loop.build(force=force)
        if log:
            log(f"{'built   ' if rebuilt else 'current '} {library}")
    return results
