"""Whole-scenario variants of a sweep (issue 27): the ``variants:`` field of a sweep file.

::

    scenario: ../haptic_loop.yaml
    variants:                      # name -> an overlay mapping, or the path of a file holding one
      pspm: {}                     # the base as it is
      off: {units: {pspm: {parameters: {enabled: false}}}}
      tdpa: ../stability/layers/tdpa.yaml        # relative to the sweep file
    axes: {channels.downlink.delay: [0.0, 0.25, 0.5]}

A variant is an axis named ``variant`` whose values are the names, crossed with the other axes. Its overlay is
merged onto the base exactly as a file that ``extends:`` the base is (the loader's own merge,
orchestrator/core/yamlsource.py: mappings key by key, ``!replace`` replaces whole, anything else replaced), and the
run's values are merged onto that. Each run folder keeps the variant as ``variant.yaml`` (``extends:`` the base)
and the run as ``scenario.yaml`` (``extends: variant.yaml``), so that the loader composes the three levels both in
the sweep and when the run is repeated alone. Nothing here runs code: files are read with the scenario loader's
safe YAML reader, and only the files the sweep names.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from telecosim.orchestrator.core.yamlsource import Mapping, Replace, ScenarioError, is_file, load_yaml

LAYER_FILE = "variant.yaml"          # the variant's level in a run folder (scenario.yaml extends it)
NAME = re.compile(r"[A-Za-z0-9_-]{1,40}")
MAX_NODES = 10_000                   # values (with everything nested in them) over all axes and variants
EXPECTED = "a non-empty mapping of variant name -> overlay mapping or variant file (relative to the sweep file)"


@dataclass(frozen=True)
class Variant:
    name: str
    overlay: dict                    # plain dicts and lists; Replace where the source says !replace
    source: str                      # 'inline', or the variant file's path
    line: int                        # where the sweep file names it


def count_nodes(node, budget: list) -> None:
    """Count the nodes of a value (aliases counted every time they are used), up to the budget: OverflowError."""
    budget[0] -= 1
    if budget[0] < 0:
        raise OverflowError
    for child in (node.values() if isinstance(node, dict) else node if isinstance(node, list) else ()):
        count_nodes(child, budget)


def parse_variants(root: Mapping, path: Path, budget: list) -> dict[str, Variant]:
    """The sweep file's ``variants`` (name -> Variant, in file order; {} without the field), checked; errors name
    the sweep file (or the variant file), the line, the field and what was expected."""
    if "variants" not in root:
        return {}
    variants = root["variants"]
    if not isinstance(variants, Mapping) or not variants:
        raise ScenarioError(path, root.line_of("variants"), "variants", EXPECTED, variants)
    out, lowered = {}, {}
    for name, value in variants.items():
        line = variants.line_of(name)
        where = f"variants.{name}"
        if not isinstance(name, str) or not NAME.fullmatch(name):
            quote = " (YAML reads on, off, yes, no unquoted as true or false: quote the name)" * isinstance(name, bool)
            raise ScenarioError(path, line, where, "a variant name of at most 40 letters, digits, '_' or '-' "
                                f"(it is part of the run folders' names){quote}", name)
        if name.lower() in lowered:     # run folders on a case-insensitive disk, and readers, would mix them up
            raise ScenarioError(path, line, where, f"a name distinct from the other variants' (also ignoring "
                                f"case: '{lowered[name.lower()]}' is there already)", name)
        lowered[name.lower()] = name
        overlay, source, origin = _overlay(value, path, line, where)
        if "extends" in overlay:
            raise ScenarioError(origin, overlay.line_of("extends"), f"{where}.extends",
                                "no extends: a variant is merged onto the sweep's base scenario", overlay["extends"])
        try:
            count_nodes(overlay, budget)
        except (OverflowError, RecursionError):
            raise ScenarioError(path, line, where, f"a smaller overlay (at most {MAX_NODES} values over all axes and "
                                "variants, nested ones included; YAML aliases count each time they are used)") from None
        out[name] = Variant(name, _fmu_paths_absolute(_portable(overlay), origin), source, line)
    return out


def _overlay(value, path: Path, line: int, where: str):
    """(overlay Mapping, source, the file its relative paths are relative to)."""
    if isinstance(value, str):
        file = (path.parent / value).resolve()
        if not is_file(file):
            raise ScenarioError(path, line, where, "an existing variant file (a path relative to the sweep file)",
                                str(file))
        overlay = load_yaml(file)
        if not isinstance(overlay, Mapping):
            raise ScenarioError(file, 1, "(top level)", f"a mapping of scenario fields (the overlay of {where} in "
                                f"{path}, merged onto the base)", type(overlay).__name__)
        return overlay, str(file), file
    if isinstance(value, Mapping):
        return value, "inline", path
    raise ScenarioError(path, line, where, "an overlay mapping of scenario fields ({} for the base as it is) or "
                        "the path of a variant file", value)


def _portable(node):
    """Loader nodes -> plain dicts and lists, a mapping tagged !replace as Replace (it stays one when written)."""
    if isinstance(node, dict):
        items = {k: _portable(v) for k, v in node.items()}
        return Replace(items) if getattr(node, "replace", False) else items
    if isinstance(node, list):
        return [_portable(v) for v in node]
    return node


def _fmu_paths_absolute(overlay: dict, origin: Path) -> dict:
    """A unit's ``fmu: x.fmu`` is relative to the file it is written in (docs/scenarios.md); the variant's level
    is written into each run folder, so such a path is written there as the absolute path it stands for."""
    units = overlay.get("units")
    for unit in (units.values() if isinstance(units, dict) else ()):
        fmu = unit.get("fmu") if isinstance(unit, dict) else None
        if isinstance(fmu, str) and fmu.endswith(".fmu") and not Path(fmu).is_absolute():
            unit["fmu"] = str((origin.parent / fmu).resolve())
    return overlay


def variant_layer(variant: Variant, base: Path) -> dict:
    """The variant's level of a run: its overlay over the base, as a scenario that ``extends:`` the base."""
    return {"extends": str(base), **variant.overlay}
