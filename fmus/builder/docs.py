"""docs/units.md generated from the unit declarations (``python -m telecosim.fmus.builder.docs`` rewrites it)."""
from __future__ import annotations

import sys

from telecosim.fmus.spec import FMUS_DIR, all_specs

DOC_PATH = FMUS_DIR.parent / "docs" / "units.md"


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def unit_section(spec) -> str:
    rate = 1.0 / spec.default_step
    lines = [f"## {spec.name}", "", f"{spec.kind} unit, designed for a {spec.default_step:g} s step "
             f"({rate:.4g} Hz). {spec.description}", "",
             "| variable | causality | type | size | start | unit | description |",
             "|---|---|---|---|---|---|---|"]
    for v in spec.variables:
        start = "" if v.start is None else (v.start[0] if len(set(v.start)) == 1 else list(v.start))
        unit = "" if v.unit is None else (v.unit[0] if len(set(v.unit)) == 1 else ", ".join(v.unit))
        lines.append(f"| `{v.name}` | {v.causality} | {v.type} | {v.size or 1} | {_cell(start)} | {_cell(unit)} "
                     f"| {_cell(v.description)} |")
    return "\n".join(lines) + "\n"


def units_markdown() -> str:
    head = ("# Units\n\nGenerated from `fmus/*/*/unit.yaml` by `python -m telecosim.fmus.builder.docs`; do not edit by hand.\n"
            "Vectors appear in the FMUs as FMI structured names `name[1]` … `name[n]` (1-based, like the\n"
            "paper's λ1 … λ4). Each FMU also carries this table in `documentation/index.html`.\n")
    return head + "".join("\n" + unit_section(s) for s in all_specs())


def main() -> int:
    DOC_PATH.write_text(units_markdown(), encoding="utf-8")
    print(f"wrote {DOC_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
