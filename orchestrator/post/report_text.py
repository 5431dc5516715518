"""The text a run prints at its end (``telecosim run``, split or not): short aligned tables, no reprs.

One line for the run, then a table of the links, the pushes (one row per record of
``shared_control.phases``, the fields a reader checks first), PSPM and passivity; every other number
of an analysis as ``name = value`` cells (4 significant digits), a nested mapping as indented lines, a
list of records as a table. No line is wider than ``WIDTH`` but for an unbreakable word (a path).
The full records stay in ``metadata.json``: this module only reads ``meta``.
"""
from __future__ import annotations

import math

WIDTH = 110
GAP = "  "
PHASES_NOTE = "all fields in metadata.json: summary.shared_control.phases"


def fmt(value) -> str:
    """A value as a table cell: 4 significant digits, yes/no, '-' for none, a list of numbers space-separated."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None:
        return "-"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return " ".join(fmt(v) for v in value)
    return str(value)


def percent(value) -> str:
    return "-" if value is None else f"{100.0 * value:.1f}%"


def table(headers: list[str], rows: list[list[str]], indent: str = "    ", names: int = 0) -> list[str]:
    """Aligned columns: the first `names` left-aligned (names), the others right-aligned (numbers)."""
    widths = [max(len(str(c)) for c in column) for column in zip(headers, *rows)]

    def line(cells):
        return (indent + GAP.join(str(c).ljust(w) if i < names else str(c).rjust(w)
                                  for i, (c, w) in enumerate(zip(cells, widths)))).rstrip()
    return [line(headers)] + [line(r) for r in rows]


def name_values(items: list[tuple[str, str]], indent: str = "    ") -> list[str]:
    """``name = value`` cells, row-major in as many aligned columns as fit in WIDTH."""
    for ncols in range(min(len(items), 4), 0, -1):
        grid = [items[i:i + ncols] for i in range(0, len(items), ncols)]
        names = [max(len(row[c][0]) for row in grid if c < len(row)) for c in range(ncols)]
        values = [max(len(row[c][1]) for row in grid if c < len(row)) for c in range(ncols)]
        if ncols == 1 or len(indent) + sum(names) + sum(values) + 3 * ncols + 4 * (ncols - 1) <= WIDTH:
            break
    return [indent + "    ".join(f"{n.ljust(names[c])} = {v.ljust(values[c])}" for c, (n, v) in enumerate(row)).rstrip()
            for row in grid]


def wrapped(text: str, indent: str) -> list[str]:
    import textwrap     # lazy: a few ms of every command's start, for the lines that need it (errors, side notes)
    return textwrap.wrap(text, WIDTH, initial_indent=indent, subsequent_indent=indent + "  ",
                         break_long_words=False, break_on_hyphens=False) or [indent]


def is_records(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def records_table(records: list[dict], indent: str) -> list[str]:
    """A list of records as a table; columns that do not fit in WIDTH go to a further table (first column kept)."""
    keys = list(dict.fromkeys(k for r in records for k in r))
    cells = {k: [fmt(r.get(k)) for r in records] for k in keys}
    widths = {k: max(len(k), *map(len, cells[k])) for k in keys}
    out, first, rest = [], keys[0], keys[1:]
    while True:
        used, chunk = len(indent) + widths[first], []
        while rest and (not chunk or used + len(GAP) + widths[rest[0]] <= WIDTH):
            used += len(GAP) + widths[rest[0]]
            chunk.append(rest.pop(0))
        cols = [first] + chunk
        out += table(cols, [list(row) for row in zip(*(cells[k] for k in cols))], indent, names=1)
        if not rest:
            return out


def generic(result: dict, indent: str = "    ") -> list[str]:
    """Any analysis' result: scalars as name = value cells, then each nested mapping and list of records."""
    out, scalars = [], []
    for key, value in result.items():
        if isinstance(value, dict):
            out += [f"{indent}{key}:"] + generic(value, indent + "  ")
        elif is_records(value):
            out += [f"{indent}{key}:"] + records_table(value, indent + "  ")
        else:
            scalars.append((key, fmt(value)))
    return (name_values(scalars, indent) if scalars else []) + out


def push_rows(phases: list[dict]) -> list[list[str]]:
    """Per push: axis and direction (all axes: each axis' sign), the times, H at the end, the largest cue felt and
    its axis, how often the cue opposes the command; the let-go (if any) and the fall of H after it."""
    rows = []
    for ph in phases:
        cue = ph.get("cue_max_N")
        largest = max(range(len(cue)), key=lambda i: cue[i]) if cue else None
        direction = ("".join("+" if d > 0 else "-" if d < 0 else "0" for d in ph["directions"])
                     if "directions" in ph else f"{ph['direction']:+d}")
        rows.append([str(ph["push"]), str(ph["axis"]) if ph["axis"] else "all", direction,
                     f"{ph['t_start_s']:.2f}", f"{ph['t_end_s']:.2f}", fmt(ph["H_end"]),
                     fmt(cue[largest]) if cue else "-", str(largest + 1) if cue else "-",
                     percent(ph.get("cue_opposes_command_fraction")),
                     f"{ph['letgo_t_s']:.2f}" if "letgo_t_s" in ph else "-", fmt(ph.get("letgo_H_ratio"))])
    return rows


PUSH_HEADERS = ["push", "axis", "direction", "start s", "end s", "H end", "cue max N", "on axis", "opposes",
                "let-go s", "let-go H ratio"]


# The tables of the analyses read first: (header, key, cell); a key not listed is printed after as name = value.
COLUMNS = {
    "pspm": [("attenuated", "attenuated_fraction", percent), ("with cue", "attenuated_fraction_with_cue", percent),
             ("min scale", "min_scale", fmt), ("cue delivered", "cue_delivered_fraction", percent),
             ("max |y - y_bar|", "max_abs_y_minus_y_bar", fmt), ("reservoir min J", "reservoir_min_J", fmt),
             ("reservoir final J", "reservoir_final_J", fmt)],
    "passivity": [("bound J", "bound_J", fmt), ("min margin J", "min_margin_J", fmt),
                  ("at s", "min_margin_time_s", lambda v: f"{v:.2f}"), ("final work J", "final_work_J", fmt),
                  ("final E_L J", "final_reservoir_J", fmt), ("holds", "holds", fmt)],
}


def tabulated(name: str, result: dict) -> list[str]:
    """One analysis of COLUMNS: a one-row table of the columns it has, then anything else it returned."""
    cols = [c for c in COLUMNS[name] if c[1] in result]
    rest = {k: v for k, v in result.items() if k not in {c[1] for c in cols}}
    return ([f"  {name}"] + table([c[0] for c in cols], [[cell(result[key]) for _, key, cell in cols]])
            + generic(rest))


def analysis(name: str, result: dict) -> list[str]:
    """One analysis after the tables: its error, or its numbers (those of a table are printed with it)."""
    if "error" in result:
        return wrapped(f"{name}: not computed: {result['error']}", "  ")
    if name in COLUMNS:
        return []
    rest = {k: v for k, v in result.items() if k != "phases"} if name == "shared_control" else result
    return [f"  {name}"] + generic(rest)


def tables(results: dict) -> list[str]:
    """The tables read first: the pushes, then PSPM and passivity (an analysis that failed has none)."""
    out = []
    phases = (results.get("shared_control") or {}).get("phases")
    if phases:
        out += [f"  pushes ({PHASES_NOTE})"] + table(PUSH_HEADERS, push_rows(phases))
    for name in COLUMNS:
        if name in results and "error" not in results[name]:
            out += tabulated(name, results[name])
    return out


def link_lines(channels: dict, network: dict) -> list[str]:
    """The links as the master counted them; a split run's UDP transport of each in a second table."""
    rows = [[name, str(st["sent"]), str(st["delivered"]), str(st["lost"]), str(st["reordered"]),
             f"{st['max_age_s'] * 1e3:.1f}"] for name, st in channels.items()]
    out = ["  links"] + table(["link", "sent", "delivered", "lost", "reordered", "max age ms"], rows, names=1)
    udp = [[name, str(n["lost"]), str(n["reordered"]), str(n["late"]), f"{(n['latency_ms'] or {}).get('p99', 0):.3f}"]
           for name, n in network.items() if n]
    if udp:
        out += ["  transport (UDP)"] + table(["link", "lost", "reordered", "late", "latency p99 ms"], udp, names=1)
    return out


def realtime_text(rt: dict, missed: str) -> str:
    return (f"{rt['deadline_misses']} of {rt['periods']} periods ({rt['period_ms']:.3g} ms) {missed}; "
            f"lateness p99 {rt['p99_lateness_ms']:.3f} ms, max {rt['max_lateness_ms']:.3f} ms")


def run_lines(name: str, meta: dict) -> list[str]:
    """The run line, then what went wrong or differed: the error, real time, the sides, a Python-only loop."""
    split = meta.get("split") or {}
    state = "completed" if meta["completed"] else "INCOMPLETE"
    out = [f"{name}{' (split)' if split else ''}: {state} — {meta['simulated_time_s']:.3f} s simulated in "
           f"{meta['wall_time_s']:.2f} s wall (real-time factor {meta['real_time_factor']:.2f})"]
    if meta.get("error"):
        out += wrapped(f"error: {meta['error']}", "  ")
    if "realtime" in meta:
        out += wrapped(f"real time: {realtime_text(meta['realtime'], 'missed their deadline')}", "  ")
    for side, res in split.get("sides", {}).items():
        rt = res.get("realtime")
        out += wrapped(f"side {side}: {', '.join(res.get('units') or []) or '(scripted inputs only)'}"
                       + (f"; real time: {realtime_text(rt, 'late')}" if rt else ""), "  ")
    loop = meta.get("native_loop") or {}
    if loop.get("used") is False and loop.get("reason"):
        out += wrapped(f"native loop not used: {loop['reason']}", "  ")
    return out


def summary_lines(name: str, run_dir, meta: dict) -> list[str]:
    """Everything ``telecosim run`` prints at the end of a run, as lines."""
    results = meta.get("summary", {})
    out = run_lines(name, meta) + link_lines(meta["channels"], (meta.get("split") or {}).get("network", {}))
    out += tables(results)
    for analysis_name, result in results.items():
        out += analysis(analysis_name, result)
    return out + [f"  results: {run_dir}"]
