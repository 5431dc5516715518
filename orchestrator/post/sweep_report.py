"""The results of a sweep: summary.csv, the figures and report.md (issue 19).

Nothing is averaged away by default: every axis with more than one value is visible in each figure. A sweep
along one numeric axis is drawn as lines (the metric against it, one line per combination of the other, categorical
axes: the variant, a switch, a loss model); any other as heat maps (x and y, then one panel per combination of the
other axes). A metric may declare a bound
and the direction in which it gets worse; runs that violate the bound are marked in the figures
(hatched cells with a red outline, a count in the titles) and named in summary.csv (`violates`).

Metrics in the sweep file, either form::

    metrics:
      - passivity.final_reservoir_J                 # plain name: the analysis' default bound, if any
      - name: passivity.min_margin_J
        bound: ">= -1e-9"                           # >=, >, <= or <, and a number
        worse: lower                                # lower | higher (default: from the bound; else lower)
        aggregate: {over: [seed], how: worst}       # optional: fold these axes; worst (default) | mean

A cell that holds several runs (an aggregated axis, or a value listed twice) shows the worst of
them (min when lower is worse, max when higher is worse) unless ``how: mean`` is asked; the figure
title then says over which axes and how. A cell is marked as violating if any of its runs does.
"""
from __future__ import annotations

import csv
import itertools
import json
import math
import operator
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from telecosim.orchestrator.core.yamlsource import ScenarioError
from telecosim.orchestrator.post.cue_terms_analysis import OBSTACLES

PASSIVITY_TOLERANCE_J = 1e-9     # the tolerance of analysis.passivity's `holds`
DEFAULT_BOUNDS = {               # what an analysis states about its own numbers (plain-name form)
    "passivity.min_margin_J": f">= {-PASSIVITY_TOLERANCE_J:g}",
}
METRIC_KEYS = ("name", "bound", "worse", "aggregate")
HOW = ("worst", "mean")
MAX_PANELS = 12                  # panels per figure; more combinations continue in sweep_<m>_2.png, ...
MAX_LINES = 8                    # lines in a line figure; more combinations are drawn as heat maps
LINE_MARKERS = "osD^v<>p"
VARIANT = "variant"              # the axis of a sweep's whole-scenario variants (orchestrator/front/sweep_variants.py)
WORST_LISTED = 3                 # worst runs per metric in report.md
_OPS = {">=": operator.ge, ">": operator.gt, "<=": operator.le, "<": operator.lt}
_BOUND_RE = re.compile(r"^\s*(>=|<=|>|<)\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*$")


# ---------------------------------------------------------------- metrics: name, bound, direction

@dataclass(frozen=True)
class Bound:
    op: str
    value: float

    def holds(self, x: float) -> bool:
        return _OPS[self.op](x, self.value)

    def __str__(self) -> str:
        return f"{self.op} {self.value:g}"


class Metric(str):
    """A metric's name (a str, so a list of them is still a list of names) with its report options."""

    bound: Bound | None
    worse: str                   # 'lower' | 'higher'
    aggregate: tuple             # axis names folded in the figures
    how: str                     # 'worst' | 'mean'
    bound_from: str              # 'sweep file' | 'analysis default' | ''

    def __new__(cls, name, bound=None, worse=None, aggregate=(), how="worst", bound_from=""):
        self = super().__new__(cls, name)
        self.bound, self.aggregate, self.how, self.bound_from = bound, tuple(aggregate), how, bound_from
        self.worse = worse or (("higher" if bound.op in ("<=", "<") else "lower") if bound else "lower")
        return self

    def __reduce__(self):        # pickles (Dask) and copies as what it is
        return (Metric, (str(self), self.bound, self.worse, self.aggregate, self.how, self.bound_from))

    def violates(self, x: float) -> bool:
        return self.bound is not None and math.isfinite(x) and not self.bound.holds(x)

    def worst(self, values):
        """The worst of finite values (nan if none)."""
        finite = [v for v in values if math.isfinite(v)]
        if not finite:
            return math.nan
        return min(finite) if self.worse == "lower" else max(finite)

    def reduce(self, values):
        finite = [v for v in values if math.isfinite(v)]
        if not finite:
            return math.nan
        return self.worst(finite) if self.how == "worst" else float(np.mean(finite))

    @property
    def how_text(self) -> str:
        return ("worst (min)" if self.worse == "lower" else "worst (max)") if self.how == "worst" else "mean"


def parse_bound(text) -> Bound:
    """'>= -1e-9' -> Bound('>=', -1e-9); ValueError if it is not of that form."""
    m = _BOUND_RE.match(text) if isinstance(text, str) else None
    if not m or not math.isfinite(float(m.group(2))):
        raise ValueError(text)
    return Bound(m.group(1), float(m.group(2)))


def parse_metrics(root, path) -> list[Metric]:
    """The sweep file's `metrics` (plain names or mappings), checked; errors name file, line and field.

    parse_sweep calls this for its `metrics` (root: the file's top-level Mapping, its `axes` already
    checked)."""
    metrics = root.get("metrics", [])
    if not isinstance(metrics, list):
        raise ScenarioError(path, root.line_of("metrics"), "metrics",
                            "a list of 'analysis.key' names or {name, bound, worse, aggregate} mappings", metrics)
    axes = list(root.get("axes") or {}) + ([VARIANT] if root.get("variants") else [])
    out = []
    for i, item in enumerate(metrics):
        line = metrics.line_of(i) if hasattr(metrics, "line_of") else root.line_of("metrics")
        where = f"metrics[{i}]"
        if isinstance(item, str):
            if "." not in item:
                raise ScenarioError(path, line, where, "an 'analysis.key' name", item)
            default = DEFAULT_BOUNDS.get(item)
            out.append(_placed(Metric(item, parse_bound(default) if default else None,
                                      bound_from="analysis default" if default else ""), line, where))
            continue
        if not isinstance(item, dict):
            raise ScenarioError(path, line, where, "an 'analysis.key' name or a mapping with 'name'", item)
        at = (lambda key: item.line_of(key)) if hasattr(item, "line_of") else (lambda key: line)
        unknown = [k for k in item if k not in METRIC_KEYS]
        if unknown:
            raise ScenarioError(path, at(unknown[0]), f"{where}.{unknown[0]}", f"one of {list(METRIC_KEYS)}")
        name = item.get("name")
        if not isinstance(name, str) or "." not in name:
            raise ScenarioError(path, at("name"), f"{where}.name", "an 'analysis.key' name", name)
        bound, bound_from = None, ""
        if "bound" in item:
            try:
                bound, bound_from = parse_bound(item["bound"]), "sweep file"
            except ValueError:
                raise ScenarioError(path, at("bound"), f"{where}.bound",
                                    "a quoted bound like \">= -1e-9\": >=, >, <= or <, then a finite number",
                                    item["bound"]) from None
        elif name in DEFAULT_BOUNDS:
            bound, bound_from = parse_bound(DEFAULT_BOUNDS[name]), "analysis default"
        worse = item.get("worse")
        if worse is not None:
            if worse not in ("lower", "higher"):
                raise ScenarioError(path, at("worse"), f"{where}.worse", "'lower' or 'higher'", worse)
            if bound is not None and bound_from == "sweep file":
                implied = "higher" if bound.op in ("<=", "<") else "lower"
                if worse != implied:
                    raise ScenarioError(path, at("worse"), f"{where}.worse",
                                        f"'{implied}' for the bound '{bound}' (or leave it out)", worse)
        over, how = (), "worst"
        if "aggregate" in item:
            over, how = _parse_aggregate(item["aggregate"], axes, path, at("aggregate"), f"{where}.aggregate")
        out.append(_placed(Metric(name, bound, worse, over, how, bound_from), at("name"), f"{where}.name"))
    return out


def _placed(m: Metric, line, field: str) -> Metric:
    """Where the sweep file names the metric (kept in this process only: for check_metric_names's message)."""
    m.line, m.field = line, field
    return m


def _parse_aggregate(agg, axes, path, line, where):
    if not isinstance(agg, dict):
        raise ScenarioError(path, line, where, "a mapping {over: [axis, ...], how: worst|mean}", agg)
    at = (lambda key: agg.line_of(key)) if hasattr(agg, "line_of") else (lambda key: line)
    unknown = [k for k in agg if k not in ("over", "how")]
    if unknown:
        raise ScenarioError(path, at(unknown[0]), f"{where}.{unknown[0]}", "'over' or 'how'")
    over = agg.get("over")
    if isinstance(over, str):
        over = [over]
    if not isinstance(over, list) or not over or not all(isinstance(a, str) for a in over):
        raise ScenarioError(path, at("over"), f"{where}.over", "a non-empty list of swept axes", over)
    for a in over:
        if a not in axes:
            raise ScenarioError(path, at("over"), f"{where}.over", f"axes of this sweep, one of {axes}", a)
    how = agg.get("how", "worst")
    if how not in HOW:
        raise ScenarioError(path, at("how"), f"{where}.how", "'worst' or 'mean'", how)
    return tuple(dict.fromkeys(over)), how


# ---------------------------------------------------------------- which metrics exist

# The numbers each analysis of orchestrator/post/analysis.py reports (a metric is '<analysis>.<key>'): the keys every
# run has, then those an option of the analysis adds. Lists and nested mappings (phases, H_term_max) are not
# metrics. tests/orchestrator/test_sweep_metrics.py holds these against what the analyses return.
ANALYSIS_METRICS = {
    "passivity": ("bound_J", "min_margin_J", "min_margin_time_s", "final_work_J", "final_reservoir_J", "holds"),
    "pspm": ("attenuated_fraction", "attenuated_fraction_with_cue", "min_scale", "cue_delivered_fraction",
             "max_abs_y_minus_y_bar", "reservoir_min_J", "reservoir_final_J"),
    "shared_control": ("task_angle_max_deg", "task_angle_p95_deg", "image_error_max", "image_error_p95",
                       "cue_max_where_H_zero_N", "samples_H_zero", "task_angle_start_deg", "image_error_start",
                       "task_decay_rate", "task_fit_window_s", "image_decay_rate", "image_fit_window_s",
                       # a run without samples near the limits, or none between convergence and the first
                       # command, leaves these out
                       "cue_opposes_command_fraction", "cue_largest_on_commanded_axis_fraction",
                       "samples_near_limits", "task_residual_max_deg", "image_residual_max"),
    "cue_terms": ("sigma_min", "sigma_min_time_s"),
    "transparency": ("cue_delivered_fraction", "cue_samples", "cue_error_rms_N", "cue_rms_N", "cue_error_ratio"),
}
_TRANSPARENCY_OPTIONS = {"x_remote": ("position_drift_max_m", "position_drift_final_m"),
                         "wall_stiffness": ("wall_stiffness_felt_N_per_m", "wall_stiffness_rendered_N_per_m",
                                            "wall_stiffness_ratio", "wall_contact_samples", "wall_penetration_max_m")}
_SHARED_CONTROL_OPTIONS = {"push_stage": ("pushes", "push_H_start_max"), "f_max": ("cue_clip_time_s", "cue_clip_fraction"),
                           "limit": ("joint_clamp_time_s",)}


def analysis_metrics(name: str, spec) -> list[str]:
    """The metric names ('<analysis>.<key>') the analysis ``name`` reports with the options ``spec``."""
    keys = list(ANALYSIS_METRICS.get(name, ()))
    if name == "cue_terms":
        keys += [f"distance_min_{o}_{unit}" for o in OBSTACLES for unit in ("m", "time_s")]
    if name == "transparency" and isinstance(spec, dict):
        keys += [k for option, added in _TRANSPARENCY_OPTIONS.items() if option in spec for k in added]
    if name == "shared_control" and isinstance(spec, dict):
        keys += [k for option, added in _SHARED_CONTROL_OPTIONS.items() if option in spec for k in added]
        letgo = spec.get("letgo") if isinstance(spec.get("letgo"), list) else []
        keys += [f"letgo{k}_H_{what}" for k in range(1, len(letgo) + 1) for what in ("before", "after", "ratio")]
    return [f"{name}.{k}" for k in keys]


def check_metric_names(sweep: dict, summary: dict, whose: str = "the base scenario's") -> None:
    """Every metric of the sweep is one the base scenario's analyses (its ``summary:``; or a variant's, ``whose``)
    report: a misspelled one would be a column of blanks, and its bound would hold in every run. ScenarioError
    naming the sweep file, the metric's line and field, and the known metrics."""
    known = [m for name, spec in (summary or {}).items() for m in analysis_metrics(name, spec)]
    for i, m in enumerate(sweep["metrics"]):
        if str(m) not in known:
            expected = (f"a metric {whose} analyses report, one of {', '.join(known)}" if known else
                        f"a metric of {whose} analyses, but its summary: names none")
            raise ScenarioError(sweep["path"], getattr(m, "line", None), getattr(m, "field", f"metrics[{i}]"),
                                expected, str(m))


def metric_specs(sweep: dict) -> list[Metric]:
    """The sweep's metrics as Metric (plain names, e.g. from an older parse_sweep, get the defaults)."""
    out = []
    for m in sweep["metrics"]:
        if isinstance(m, Metric):
            out.append(m)
        else:
            default = DEFAULT_BOUNDS.get(m)
            out.append(Metric(m, parse_bound(default) if default else None,
                              bound_from="analysis default" if default else ""))
    return out


def unique_names(specs) -> list[Metric]:
    """The first entry of each metric name (a metric listed twice, say once folded, is one column)."""
    seen = {}
    for m in specs:
        seen.setdefault(str(m), m)
    return list(seen.values())


# ---------------------------------------------------------------- values and labels

def label(value) -> str:
    """A short text for an axis value: 0.15, true, 'bernoulli p=0.3' for {model: bernoulli, p: 0.3}."""
    if isinstance(value, str):
        return value
    if isinstance(value, dict):
        head = [str(value[k]) for k in ("model", "type", "kind") if isinstance(value.get(k), str)][:1]
        first = {"model": 1, "type": 1, "kind": 1} if head else {}
        rest = [f"{k}={label(v)}" for k, v in sorted(value.items(), key=lambda kv: str(kv[0])) if k not in first]
        return " ".join(head + rest) or "{}"
    if isinstance(value, list):
        return "[" + ", ".join(label(v) for v in value) + "]"
    return json.dumps(value)


def full_value(value) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True)


def _key(value) -> str:
    """Identity of an axis value (equal values, however written, are one cell)."""
    return json.dumps(value, sort_keys=True)


def short_axis(name: str) -> str:
    """units.pspm.parameters.enabled -> pspm.enabled; channels.downlink.delay -> downlink.delay."""
    parts = name.split(".")
    if parts[0] in ("units", "channels") and len(parts) > 1:
        parts = parts[1:]
    return ".".join(p for p in parts if p != "parameters") or name


def metric(row: dict, name: str):
    analysis_name, key = name.split(".", 1)
    value = (row.get("summary") or {}).get(analysis_name, {}).get(key)
    return float(value) if isinstance(value, (int, float, bool)) else math.nan


def axis_values(sweep: dict, axis: str) -> list:
    """The distinct values of an axis, in file order."""
    seen = {}
    for v in sweep["axes"][axis]:
        seen.setdefault(_key(v), v)
    return list(seen.values())


def varied_axes(sweep: dict) -> list[str]:
    """The axes with more than one value, the variant last: a panel or a line of its own, not a figure's x or y."""
    varied = [a for a in sweep["axes"] if len(axis_values(sweep, a)) > 1]
    return sorted(varied, key=lambda a: a == VARIANT)


def is_numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def violations(row: dict, specs) -> list[str]:
    return [f"{m} {m.bound}" for m in specs if row.get("completed") and m.violates(metric(row, m))]


# ---------------------------------------------------------------- summary.csv

def write_summary(sweep: dict, rows: list[dict], out: Path) -> None:
    """summary.csv, the figures and report.md (also after an interrupt: what is there so far)."""
    out = Path(out)
    specs = unique_names(metric_specs(sweep))
    axes = list(sweep["axes"])
    structured = [a for a in axes if any(isinstance(v, (dict, list)) for v in sweep["axes"][a])]
    with open(out / "summary.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["run", *axes, "completed", "error", *specs, "violates", *[f"{a} (value)" for a in structured]])
        for r in rows:
            w.writerow([r["run"], *[label(r[a]) for a in axes], r.get("completed"), r.get("error") or "",
                        *[metric(r, m) for m in specs], "; ".join(violations(r, specs)),
                        *[full_value(r[a]) for a in structured]])
    figures = plot_summary(sweep, rows, out)
    write_report(sweep, rows, out, figures)


# ---------------------------------------------------------------- figures: the plan, then drawing

@dataclass
class Cell:
    value: float = math.nan      # what the cell shows (the worst, or the mean, of its runs)
    runs: list = field(default_factory=list)
    violating: list = field(default_factory=list)
    failed: list = field(default_factory=list)


def add_run(cell: Cell, row: dict, m: Metric) -> None:
    cell.runs.append(row)
    if not row.get("completed"):
        cell.failed.append(row)
    elif m.violates(metric(row, m)):
        cell.violating.append(row)


def reduce_cells(cells, m: Metric) -> bool:
    """Each cell's value from its completed runs (m.reduce); whether any cell folds more than one run."""
    folded = False
    for cell in cells:
        cell.value = m.reduce([metric(r, m) for r in cell.runs if r.get("completed")])
        folded |= len(cell.runs) > 1
    return folded


@dataclass
class Panel:
    fixed: dict                  # axis -> value of this panel (the extra axes)
    cells: dict                  # (x index, y index) -> Cell


@dataclass
class HeatmapPlan:
    metric: Metric
    file: str
    x: str | None                # axis on x (None: one column)
    y: str | None
    xs: list                     # values
    ys: list
    panel_axes: list
    panels: list                 # Panel
    aggregated: list             # axes folded into the cells (by request, or fixed)
    folded: bool                 # some cell holds more than one run
    title: str = ""


def plot_plan(sweep: dict, rows: list[dict], m: Metric, stem: str | None = None) -> list[HeatmapPlan]:
    """Grid sweeps: what each figure of metric `m` shows. Every varied axis not folded by the metric's
    `aggregate` is x, y or a panel axis; panels cover every combination of the panel axes."""
    m = m if isinstance(m, Metric) else metric_specs({"metrics": [m]})[0]
    shown = [a for a in varied_axes(sweep) if a not in m.aggregate]
    x, y = (shown + [None, None])[:2]
    panel_axes = shown[2:]
    xs = axis_values(sweep, x) if x else [None]
    ys = axis_values(sweep, y) if y else [None]
    combos = list(itertools.product(*[axis_values(sweep, a) for a in panel_axes]))
    xi = {_key(v): i for i, v in enumerate(xs)}
    yi = {_key(v): i for i, v in enumerate(ys)}
    pi = {tuple(_key(v) for v in c): k for k, c in enumerate(combos)}
    panels = [Panel(dict(zip(panel_axes, c)), {(i, j): Cell() for i in range(len(xs)) for j in range(len(ys))})
              for c in combos]
    for r in rows:
        p = pi[tuple(_key(r[a]) for a in panel_axes)]
        add_run(panels[p].cells[(xi[_key(r[x])] if x else 0, yi[_key(r[y])] if y else 0)], r, m)
    folded = reduce_cells([c for p in panels for c in p.cells.values()], m)
    stem = stem or figure_stem(m)
    pages = [panels[k:k + MAX_PANELS] for k in range(0, len(panels), MAX_PANELS)] or [[]]
    plans = []
    for n, page in enumerate(pages):
        plan = HeatmapPlan(m, f"{stem}.png" if n == 0 else f"{stem}_{n + 1}.png", x, y, xs, ys, panel_axes, page,
                           list(m.aggregate), folded)
        plan.title = _title(plan, rows, n, len(pages))
        plans.append(plan)
    return plans


def _title(plan, rows, page: int = 0, pages: int = 1, each: str = "cell", marked: str = "hatched, red outline",
           failed_as: str = "grey") -> str:
    m = plan.metric
    lines = [str(m) + (f"  (figure {page + 1} of {pages})" if pages > 1 else "")]
    if plan.folded:
        over = ", ".join(short_axis(a) for a in plan.aggregated) or "repeated values"
        lines.append(f"each {each}: {m.how_text} over {over}")
    if m.bound is not None:
        done = [r for r in rows if r.get("completed")]
        bad = [r for r in done if m.violates(metric(r, m))]
        lines.append(f"bound {m.bound}: {len(bad)} of {len(done)} runs violate"
                     + (f" ({marked})" if bad else ""))
    else:
        lines.append("no bound declared")
    failed = sum(1 for r in rows if not r.get("completed"))
    if failed:
        lines.append(f"{failed} run{'s' * (failed != 1)} failed ({failed_as})")
    return "\n".join(lines)


def _wrap(text: str, width: int = 18) -> str:
    """Break a long label at spaces so that tick labels stay readable."""
    out, line = [], ""
    for word in text.split(" "):
        if line and len(line) + 1 + len(word) > width:
            out.append(line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    return "\n".join(out + [line])


def draw_heatmap(plan: HeatmapPlan, sweep: dict):
    """The matplotlib figure of a plan: one heat-map axes per panel, then one colour bar."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    n = max(len(plan.panels), 1)
    ncols = min(n, 3 if n != 4 else 2)
    nrows = math.ceil(n / ncols)
    nx, ny = len(plan.xs), len(plan.ys)
    fig, axs = plt.subplots(nrows, ncols, squeeze=False, constrained_layout=True,
                            figsize=(1.6 + ncols * (1.3 + 1.25 * min(nx, 12)), 1.5 + nrows * (1.2 + 0.75 * min(ny, 12))))
    values = [c.value for p in plan.panels for c in p.cells.values() if math.isfinite(c.value)]
    vmin, vmax = (min(values), max(values)) if values else (0.0, 1.0)
    if vmin == vmax:
        vmin, vmax = vmin - 0.5 * (abs(vmin) or 1.0), vmax + 0.5 * (abs(vmax) or 1.0)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.85")
    fixed = [a for a in sweep["axes"] if a not in varied_axes(sweep)]
    im = None
    for k in range(nrows * ncols):
        ax = axs[k // ncols][k % ncols]
        if k >= len(plan.panels):
            ax.set_axis_off()
            continue
        panel = plan.panels[k]
        grid = np.full((ny, nx), np.nan)
        for (i, j), cell in panel.cells.items():
            grid[j, i] = cell.value
        im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
        bad_runs = 0
        for (i, j), cell in panel.cells.items():
            if cell.violating:
                bad_runs += len(cell.violating)
                ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, hatch="///", edgecolor="red",
                                       linewidth=0))
                ax.add_patch(Rectangle((i - 0.46, j - 0.46), 0.92, 0.92, fill=False, edgecolor="red", linewidth=2.5))
            if not cell.runs:
                text = "no run"
            elif math.isfinite(cell.value):
                text = f"{cell.value:.3g}"
                if cell.violating:
                    text += f"\nviolates ({len(cell.violating)}/{len(cell.runs)})" if len(cell.runs) > 1 \
                        else "\nviolates"
            else:
                text = (f"{len(cell.failed)} failed" if len(cell.failed) > 1 else "failed") if cell.failed else "n/a"
            if cell.failed and math.isfinite(cell.value):
                text += f"\n{len(cell.failed)} failed"
            dark = math.isfinite(cell.value) and (cell.value - vmin) / (vmax - vmin) < 0.6
            ax.text(i, j, text, ha="center", va="center", fontsize=8, color="white" if dark else "black",
                    fontweight="bold" if cell.violating else "normal",
                    bbox=dict(boxstyle="round,pad=0.15", fc="black" if dark else "white", ec="none", alpha=0.35))
        ax.set_xticks(range(nx), [_wrap(label(v)) if plan.x else "" for v in plan.xs], fontsize=7)
        ax.set_yticks(range(ny), [_wrap(label(v)) if plan.y else "" for v in plan.ys], fontsize=7)
        if plan.x:
            ax.set_xlabel(short_axis(plan.x), fontsize=8)
        if plan.y:
            ax.set_ylabel(short_axis(plan.y), fontsize=8)
        head = ", ".join(f"{short_axis(a)} = {label(v)}" for a, v in panel.fixed.items())
        if plan.metric.bound is not None:
            done = sum(1 for c in panel.cells.values() for r in c.runs if r.get("completed"))
            head += ("\n" if head else "") + f"{bad_runs} of {done} violate"
        ax.set_title(head, fontsize=9, color="red" if bad_runs else "black")
    if im is not None:
        bar = fig.colorbar(im, ax=axs.ravel().tolist(), shrink=0.9)
        bar.set_label(str(plan.metric), fontsize=8)
        if plan.metric.bound is not None and vmin <= plan.metric.bound.value <= vmax:
            bar.ax.axhline(plan.metric.bound.value, color="red", linewidth=2)
    title = plan.title
    if fixed:
        title += "\nfixed: " + ", ".join(f"{short_axis(a)} = {label(sweep['axes'][a][0])}" for a in fixed)
    fig.suptitle(title, fontsize=9)
    return fig


@dataclass
class Line:
    fixed: dict                  # the other axes' values on this line (variant, pspm on/off, ...)
    cells: list                  # Cell per x value, in the order of LinePlan.xs


@dataclass
class LinePlan:
    metric: Metric
    file: str
    x: str                       # the one numeric axis
    xs: list                     # its values, ascending
    line_axes: list              # the categorical axes: one line per combination of their values
    lines: list                  # Line
    aggregated: list
    folded: bool
    title: str = ""

    @property
    def labels(self) -> list[str]:
        return [", ".join(f"{short_axis(a)} = {label(v)}" for a, v in ln.fixed.items()) or str(self.metric)
                for ln in self.lines]


def line_plan(sweep: dict, rows: list[dict], m: Metric, stem: str | None = None) -> LinePlan | None:
    """Grid sweeps along one numeric axis: metric `m` against it, one line per combination of the other
    (categorical) varied axes -- the variant, a switch, a loss model. None when the sweep is not of that shape
    (no numeric axis or two, or more than MAX_LINES lines): it is drawn as heat maps."""
    m = m if isinstance(m, Metric) else metric_specs({"metrics": [m]})[0]
    shown = [a for a in varied_axes(sweep) if a not in m.aggregate]
    numeric = [a for a in shown if is_numeric(axis_values(sweep, a))]
    if len(numeric) != 1:
        return None
    x = numeric[0]
    line_axes = [a for a in shown if a != x]
    combos = list(itertools.product(*[axis_values(sweep, a) for a in line_axes]))
    if len(combos) > MAX_LINES:
        return None
    xs = sorted(axis_values(sweep, x))
    xi = {_key(v): i for i, v in enumerate(xs)}
    li = {tuple(_key(v) for v in c): k for k, c in enumerate(combos)}
    lines = [Line(dict(zip(line_axes, c)), [Cell() for _ in xs]) for c in combos]
    for r in rows:
        add_run(lines[li[tuple(_key(r[a]) for a in line_axes)]].cells[xi[_key(r[x])]], r, m)
    folded = reduce_cells([c for ln in lines for c in ln.cells], m)
    plan = LinePlan(m, f"{stem or figure_stem(m)}.png", x, xs, line_axes, lines, list(m.aggregate), folded)
    plan.title = _title(plan, rows, each="point", marked="red x", failed_as="not drawn")
    return plan


def draw_lines(plan: LinePlan, sweep: dict):
    """The matplotlib figure of a line plan: one line per combination of the categorical axes (gid 'metric'),
    the bound as a dashed red line (gid 'bound'), the violating points as red crosses (gid 'violates')."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(constrained_layout=True, figsize=(7.5, 4.8))
    bad_x, bad_y = [], []
    for k, (line, text) in enumerate(zip(plan.lines, plan.labels)):
        points = [(x, c.value) for x, c in zip(plan.xs, line.cells) if math.isfinite(c.value)]
        xs, ys = zip(*points) if points else ((), ())
        ax.plot(xs, ys, "-", marker=LINE_MARKERS[k % len(LINE_MARKERS)], color=f"C{k % 10}", lw=1.6, label=text,
                ms=max(9 - 1.5 * k, 3), mfc="none", mew=1.5, gid="metric")   # lines that coincide stay visible
        bad = [(x, c.value) for x, c in zip(plan.xs, line.cells) if c.violating and math.isfinite(c.value)]
        bad_x += [x for x, _ in bad]
        bad_y += [y for _, y in bad]
    m = plan.metric
    if bad_x:
        ax.plot(bad_x, bad_y, "x", color="red", ms=11, mew=2.5, label=f"violates ({len(bad_x)})", gid="violates")
    if m.bound is not None:
        ax.axhline(m.bound.value, color="red", ls="--", lw=1.2, label=f"bound {m.bound}", gid="bound")
    if len(plan.xs) <= 12:
        ax.set_xticks(plan.xs, [label(v) for v in plan.xs], fontsize=8)
    ax.set_xlabel(short_axis(plan.x), fontsize=9)
    ax.set_ylabel(str(m), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    title = plan.title
    fixed = [a for a in sweep["axes"] if a not in varied_axes(sweep)]
    if fixed:
        title += "\nfixed: " + ", ".join(f"{short_axis(a)} = {label(sweep['axes'][a][0])}" for a in fixed)
    fig.suptitle(title, fontsize=9)
    return fig


def scatter_plan(sweep: dict, rows: list[dict], m: Metric, stem: str | None = None) -> dict:
    """Random sweeps: metric `m` against each sampled axis (one panel each)."""
    m = m if isinstance(m, Metric) else metric_specs({"metrics": [m]})[0]
    axes = varied_axes(sweep) or list(sweep["axes"])[:1]
    return {"metric": m, "file": f"{stem or figure_stem(m)}.png", "axes": axes,
            "points": [(r, metric(r, m), m.violates(metric(r, m))) for r in rows if r.get("completed")],
            "failed": [r for r in rows if not r.get("completed")]}


def draw_scatter(plan: dict, sweep: dict):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    m, axes = plan["metric"], plan["axes"]
    ncols = min(len(axes), 3)
    nrows = math.ceil(len(axes) / ncols)
    fig, axs = plt.subplots(nrows, ncols, squeeze=False, constrained_layout=True,
                            figsize=(1.0 + 3.6 * ncols, 1.4 + 3.0 * nrows), sharey=True)
    for k in range(nrows * ncols):
        ax = axs[k // ncols][k % ncols]
        if k >= len(axes):
            ax.set_axis_off()
            continue
        a = axes[k]
        vals = axis_values(sweep, a)
        numeric = is_numeric(vals)
        index = {_key(v): i for i, v in enumerate(vals)}

        def xpos(r, n):
            if numeric:
                return float(r[a])
            return index[_key(r[a])] + 0.25 * (((n * 0.618) % 1.0) - 0.5)   # spread repeated categories

        pts = [(xpos(r, n), y, bad) for n, (r, y, bad) in enumerate(plan["points"]) if math.isfinite(y)]
        ok = [(x, y) for x, y, bad in pts if not bad]
        bad = [(x, y) for x, y, b in pts if b]
        if ok:
            ax.plot(*zip(*ok), "o", color="C0", ms=5, label="within bound" if m.bound else None)
        if bad:
            ax.plot(*zip(*bad), "x", color="red", ms=8, mew=2, label="violates")
        if m.bound is not None:
            ax.axhline(m.bound.value, color="red", ls="--", lw=1.2, label=f"bound {m.bound}")
            ax.legend(fontsize=7)
        if not numeric:
            ax.set_xticks(range(len(vals)), [_wrap(label(v)) for v in vals], fontsize=7)
        ax.set_xlabel(short_axis(a), fontsize=8)
        if k % ncols == 0:
            ax.set_ylabel(str(m), fontsize=8)
    done = len(plan["points"])
    lines = [f"{m}: {done} sampled runs"]
    if m.bound is not None:
        nbad = sum(1 for _, _, b in plan["points"] if b)
        lines.append(f"bound {m.bound}: {nbad} of {done} runs violate (red x)")
    if plan["failed"]:
        lines.append(f"{len(plan['failed'])} failed (not shown)")
    fig.suptitle("\n".join(lines), fontsize=9)
    return fig


def figure_stem(m: Metric) -> str:
    """sweep_passivity_min_margin_J; a metric folded over axes: ..._over_seed."""
    text = f"sweep_{m}" + "".join(f"_over_{a}" for a in m.aggregate)
    return re.sub(r"[^A-Za-z0-9_-]", "_", text)


def figure_stems(specs) -> list[str]:
    """One file stem per metric entry, distinct also when a metric is listed twice."""
    out, seen = [], {}
    for m in specs:
        stem = figure_stem(m)
        seen[stem] = seen.get(stem, 0) + 1
        out.append(stem if seen[stem] == 1 else f"{stem}_v{seen[stem]}")
    return out


def plot_summary(sweep: dict, rows: list[dict], out: Path) -> list[str]:
    """The figures of every metric into `out`; returns their file names."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    files = []
    for m, stem in zip(metric_specs(sweep), figure_stems(metric_specs(sweep))):
        if sweep.get("mode") == "random":
            plan = scatter_plan(sweep, rows, m, stem)
            figs = [(plan["file"], draw_scatter(plan, sweep))]
        elif (lines := line_plan(sweep, rows, m, stem)) is not None:
            figs = [(lines.file, draw_lines(lines, sweep))]
        else:
            figs = [(p.file, draw_heatmap(p, sweep)) for p in plot_plan(sweep, rows, m, stem)]
        for name, fig in figs:
            fig.savefig(Path(out) / name, dpi=110)
            plt.close(fig)
            files.append(name)
    return files


# ---------------------------------------------------------------- report.md

def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def rerun_command(out: Path, row: dict) -> str:
    return f"telecosim run {Path(out).resolve() / _folder(row) / 'scenario.yaml'}"


def _folder(row: dict) -> str:
    return row.get("folder") or f"run{row['run']:04d}"


def worst_runs(rows, m: Metric, n: int = WORST_LISTED) -> list[dict]:
    done = [r for r in rows if r.get("completed") and math.isfinite(metric(r, m))]
    return sorted(done, key=lambda r: metric(r, m), reverse=(m.worse == "higher"))[:n]


def report_text(sweep: dict, rows: list[dict], out: Path, figures: list[str]) -> str:
    specs = unique_names(metric_specs(sweep))
    axes = list(sweep["axes"])
    done = [r for r in rows if r.get("completed")]
    failed = [r for r in rows if not r.get("completed")]
    values = lambda r: ", ".join(f"{short_axis(a)}={label(r[a])}" for a in axes)  # noqa: E731
    path = Path(sweep.get("path", "sweep.yaml"))
    L = [f"# Sweep {path.stem}", ""]
    L += [f"- sweep file: `{path}`", f"- base scenario: `{sweep.get('base', '')}`",
          f"- mode: {sweep.get('mode', 'grid')}"
          + (f" ({sweep.get('samples')} samples, seed {sweep.get('seed')})" if sweep.get("mode") == "random" else
             " (every combination)"),
          f"- duration of each run: {sweep['duration']} s" if sweep.get("duration") else
          "- duration of each run: the base scenario's",
          f"- runs: {len(rows)}: {len(done)} completed, {len(failed)} failed", ""]
    L += ["## What was swept", "", "| axis | values | count |", "|---|---|---|"]
    for a in axes:
        vals = axis_values(sweep, a)
        L.append(f"| `{a}` | {_cell(', '.join(label(v) for v in vals))} | {len(vals)} |")
    if VARIANT in sweep["axes"]:
        L += variants_section(sweep, rows, specs)
    L += ["", "## Bounds", ""]
    bounded = [m for m in specs if m.bound is not None]
    if not bounded:
        L.append("No metric declares a bound.")
    for m in bounded:
        bad = [r for r in done if m.violates(metric(r, m))]
        L.append(f"- `{m}` {m.bound} ({m.bound_from}; lower is {'worse' if m.worse == 'lower' else 'better'}): "
                 + (f"**{len(bad)} of {len(done)} runs violate**: " + ", ".join(_folder(r) for r in bad)
                    if bad else f"holds in all {len(done)} completed runs"))
    L += ["", "## Failed runs", ""]
    if not failed:
        L.append("None.")
    else:
        L += ["| run | values | error | rerun |", "|---|---|---|---|"]
        for r in failed:
            L.append(f"| {_folder(r)} | {_cell(values(r))} | {_cell(r.get('error') or '')} | "
                     f"`{rerun_command(out, r)}` |")
    L += ["", "## Worst runs per metric", ""]
    for m in specs:
        L += [f"### `{m}` (worst = {'lowest' if m.worse == 'lower' else 'highest'}"
              + (f"; bound {m.bound}" if m.bound else "") + ")", ""]
        worst = worst_runs(rows, m)
        if not worst:
            L += ["No completed run has this metric.", ""]
            continue
        L += ["| run | value | values | violates | rerun alone |", "|---|---|---|---|---|"]
        for r in worst:
            L.append(f"| {_folder(r)} | {metric(r, m):.6g} | {_cell(values(r))} | "
                     f"{'**yes**' if m.violates(metric(r, m)) else 'no'} | `{rerun_command(out, r)}` |")
        L.append("")
    L += ["## Figures", ""]
    if sweep.get("mode") == "random":
        L.append("Each metric against each sampled axis; the dashed red line is the bound, red crosses violate it.")
    else:
        L.append("A sweep along one numeric axis: the metric against it, one line per combination of the other "
                 "axes (the variant, a switch, ...); the dashed red line is the bound, red crosses violate it. "
                 "Otherwise heat maps with every axis that has more than one value: x, y, then one panel per "
                 "combination of the others (same colour scale in every panel). Hatched cells with a red outline "
                 "violate the metric's bound. A cell or a point shows one run unless the title says over what it "
                 "folds and how.")
    L.append("")
    for name in figures:
        L += [f"![{name}]({name})", ""]
    L += ["Every run's values are in `summary.csv` (short labels; structured values in full in "
          "`<axis> (value)`; bound violations in `violates`).", ""]
    return "\n".join(L)


def variants_section(sweep: dict, rows: list[dict], specs) -> list[str]:
    """report.md's variants: what each one is, then side by side per metric its worst run (where: the values of
    the other varied axes) and, per bound, the runs that violate it."""
    names = axis_values(sweep, VARIANT)
    defined = sweep.get("variants") or {}
    L = ["", "## Variants", "", "| variant | what it is |", "|---|---|"]
    for name in names:
        v = defined.get(name)
        what = "" if v is None else "the base as it is" if v.overlay == {} else \
            f"`{v.source}`" if v.source != "inline" else f"`{full_value(v.overlay)}`"
        L.append(f"| {_cell(name)} | {_cell(what)} |")
    where_axes = [a for a in varied_axes(sweep) if a != VARIANT]
    by_variant = {n: [r for r in rows if r.get(VARIANT) == n] for n in names}
    L += ["", "### Side by side", "",
          "Each variant's worst run per metric, at the values of the other axes, and the runs violating each bound.",
          "", "| metric | " + " | ".join(_cell(n) for n in names) + " |", "|---" * (len(names) + 1) + "|"]
    for m in specs:
        worst = [_worst_cell(by_variant[n], m, where_axes) for n in names]
        L.append(f"| `{m}`: worst ({'lowest' if m.worse == 'lower' else 'highest'}) | " + " | ".join(worst) + " |")
        if m.bound is not None:
            bad = [_violating_cell(by_variant[n], m) for n in names]
            L.append(f"| `{m}` {m.bound}: violated by | " + " | ".join(bad) + " |")
    return L


def _worst_cell(rows, m: Metric, where_axes) -> str:
    worst = worst_runs(rows, m, n=len(rows))
    if not worst:
        return "no completed run"
    first, value = worst[0], metric(worst[0], m)
    ties = sum(1 for r in worst if metric(r, m) == value)
    where = ", ".join(f"{short_axis(a)}={label(first[a])}" for a in where_axes)
    text = f"{value:.6g}" + (f" at {where}" if where else "") + f" ({_folder(first)}"
    return _cell(text + (f"; {ties} of {len(worst)} runs tie)" if ties > 1 else ")"))


def _violating_cell(rows, m: Metric) -> str:
    done = [r for r in rows if r.get("completed")]
    bad = [r for r in done if m.violates(metric(r, m))]
    if not bad:
        return f"none of {len(done)}"
    return _cell(f"**{len(bad)} of {len(done)}**: " + ", ".join(_folder(r) for r in bad))


def write_report(sweep: dict, rows: list[dict], out: Path, figures: list[str]) -> None:
    (Path(out) / "report.md").write_text(report_text(sweep, rows, out, figures), encoding="utf-8")
