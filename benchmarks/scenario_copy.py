"""A benchmark's copy of a scenario with another duration (and optional text substitutions).

The benchmarks are plain scripts; each imports this module from its own folder.
"""
from __future__ import annotations

import re
from pathlib import Path


def with_duration(scenario: Path, seconds: float, folder: Path, substitutions=()) -> Path:
    """`folder/<name>`: the scenario's text with `duration: seconds`, then each (pattern, replacement)."""
    text = re.sub(r"^duration:.*$", f"duration: {seconds}", Path(scenario).read_text(encoding="utf-8"), count=1, flags=re.M)
    for pattern, replacement in substitutions:
        text = re.sub(pattern, replacement, text)
    path = Path(folder) / Path(scenario).name
    path.write_text(text, encoding="utf-8")
    return path
