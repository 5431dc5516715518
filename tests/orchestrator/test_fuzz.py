"""Property-based fuzzing of the command line's promise on malformed input (README, "Exit codes").

Valid scenarios and sweep files are mutated (wrong types, out-of-range, huge, tiny and
non-finite numbers, missing and extra keys, long strings and lists, unicode, deep nesting,
list/mapping swaps) and, as raw text, broken (duplicate keys, tabs, bad indentation, YAML 1.1
pitfalls, anchors and aliases, tags, truncation). For every case, ``main([...])`` is called
in-process and:

- the exit code is 0, 1 or 2 (an argparse ``SystemExit(2)`` counts as 2); no uncaught exception;
- there is no "Traceback" in stderr;
- on exit 2 nothing was written: the --out folder does not exist (or is empty) and the case's
  temporary folder (also the current folder during the call) holds only the files the test wrote;
- on exit 2 the error message names the input file.

Targets: ``validate`` (haptic_loop and experiment1, most cases), ``run`` on a 20 ms haptic_loop
(few cases) and ``sweep`` on a sweep of that short scenario (cases that start the Dask cluster are
capped at a handful). Deterministic (``derandomize``); ``pytest --full`` runs ten times as many.
"""
from __future__ import annotations

import copy
import math
import os
import re
import shutil
import signal
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from telecosim.orchestrator.front.cli import main

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
HAPTIC_TEXT = (SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8")
HAPTIC = yaml.safe_load(HAPTIC_TEXT)
EXP1 = yaml.safe_load((SCENARIOS / "experiment1.yaml").read_text(encoding="utf-8"))

SHORT_DURATION = 0.02
SHORT = copy.deepcopy(HAPTIC)
SHORT["name"], SHORT["duration"] = "haptic_short", SHORT_DURATION
SHORT["plots"] = SHORT["plots"][:1]
SWEEP = {"scenario": "base.yaml", "mode": "grid", "duration": SHORT_DURATION, "seed": 0,
         "axes": {"channels.downlink.delay": [0.0], "units.pspm.parameters.enabled": [True]},
         "metrics": ["passivity.min_margin_J",          # the report's options (orchestrator/post/sweep_report.py) too
                     {"name": "passivity.final_reservoir_J", "bound": "<= 2.5", "worse": "higher",
                      "aggregate": {"over": ["channels.downlink.delay"], "how": "worst"}}]}

RUN_WATCHDOG_S = 30         # a run still going after this is interrupted (SIGINT: exit 1, data kept)
VALID_SWEEPS = {"ci": 2, "full": 6}   # sweeps that pass parse time start a Dask cluster (~3 s each)


# ---------------------------------------------------------------- values

def _nest(depth, leaf=0.0, kind="list"):
    value = leaf
    for _ in range(depth):
        value = [value] if kind == "list" else {"k": value}
    return value


TEXT = st.text(alphabet=st.characters(exclude_categories=("Cs",)), max_size=30)
SPECIAL = st.sampled_from([
    None, True, False, 0, -1, 1, 2, 7, 2**31, -2**31 - 1, 2**63, 10**400, -10**400,
    0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e300, -1e300, 1.7976931348623157e308, 1e-9, 0.001, 0.05,
    math.nan, math.inf, -math.inf,
    "", " ", "abc", "1e3", "0.001", "-1", "nan", ".inf", "true", "yes", "no", "on", "off", "null", "~",
    "fifo", "reorder", "all", "bernoulli", "gilbert_elliott", "none", "sine", "steps", "sum", "grid", "random",
    "MasterDevice", "PSPM", "Operator", "master.x_M", "pspm.f", "master.x_M -> pspm.x_M", "pspm.x_M -> master.x_M",
    "nowhere.fmu", "../x.yaml", "base.yaml", "/etc/passwd", "passivity.min_margin_J", "x.png", "a/b.png",
    "ünïcødé_名前", "\U0001F600", "a\nb", "\t", "x" * 5000, "é" * 3000,
    [], {}, [None], [1.0, 2.0], [1.0, 5.0, 1.0, 1.0], [[1.0]], {"a": 1}, {"model": "bernoulli", "p": 0.5},
    {"type": "sine"}, [0.0] * 10000, list(range(300)), ["master.x_M"] * 500,
    _nest(20), _nest(60), _nest(20, kind="dict"), _nest(60, kind="dict"),
]).map(copy.deepcopy)       # never hand out (and later mutate) the shared constants themselves
HOSTILE = st.sampled_from([   # what a field's check must refuse (or accept) without falling over
    10**400, -10**400, 2**63, 1e300, -1e300, 1e-300, -1e-300, 5e-324, -0.0, math.nan, math.inf, -math.inf,
    True, None, "", "1e3", "0.5", [], {}, [math.nan], "x" * 5000]).map(copy.deepcopy)
NUMBERS = st.one_of(st.floats(), st.integers(min_value=-2**70, max_value=2**70))
LEAVES = st.one_of(SPECIAL, SPECIAL, NUMBERS, TEXT, st.booleans(), st.none())
WEIRD = st.one_of(LEAVES, st.recursive(LEAVES, lambda c: st.one_of(
    st.lists(c, max_size=4), st.dictionaries(st.one_of(TEXT, st.integers(), st.booleans()), c, max_size=4)),
    max_leaves=8))
KEYS = st.one_of(TEXT, st.sampled_from(["type", "model", "p", "delay", "step", "fmu", "signals", "extends",
                                        "replace", "<<", "name", "duration", "axes", "0", 0, 1, -1, 1.5, True,
                                        None, "x" * 2000]),
                 st.integers())


def _near(value, draw):
    """A change of a value that keeps (or nearly keeps) its type: the edge of what it accepts."""
    if isinstance(value, bool):
        return draw(st.sampled_from([not value, 1, 0, "true", "yes", None]))
    if isinstance(value, (int, float)):
        changes = [lambda v: -v, lambda v: v * 1e300, lambda v: (int(v) or 1) * 10**400, lambda v: v * 1e-300,
                   lambda v: v + 1e-12, lambda v: v + 0.5, lambda v: -0.0, lambda v: 0, lambda v: float(v),
                   lambda v: int(v), lambda v: str(v), lambda v: v * 1000, lambda v: v / 7, lambda v: math.nan,
                   lambda v: math.inf]
        try:
            return draw(st.sampled_from(changes))(value)
        except (OverflowError, ValueError):        # already huge or non-finite
            return draw(HOSTILE)
    if isinstance(value, str):
        return draw(st.sampled_from([value + "x", value.upper(), value[:-1], " " + value, value + " ", value * 200,
                                     value + "ü", value.replace(".", ".."), value.replace(".", ""), value + "[1]",
                                     value + "[99]", value.replace("->", "<-"), value + ".x", [value], {value: value}]))
    if isinstance(value, list):
        if not value:
            return draw(WEIRD)
        return draw(st.sampled_from([value[:-1], value + value[-1:], value * 50, value[::-1], [value], [],
                                     {str(i): v for i, v in enumerate(value)}, value[0]]))
    if isinstance(value, dict):
        return draw(st.sampled_from([list(value.values()), [[k, v] for k, v in value.items()], [value], {},
                                     {"nested": value}, list(value)]))
    return draw(WEIRD)


# ---------------------------------------------------------------- mutations of a parsed document

def _paths(node, prefix=()):
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, prefix + (i,))
    return out


def _get(node, path):
    for k in path:
        node = node[k]
    return node


def _set(doc, path, value):
    if not path:
        return value
    _get(doc, path[:-1])[path[-1]] = value
    return doc


def _mutate_once(doc, draw, protect=()):
    paths = [p for p in _paths(doc) if p not in protect]
    path = draw(st.sampled_from(paths))
    node = _get(doc, path)
    op = draw(st.sampled_from(["replace", "replace", "near", "near", "delete", "add_key", "swap", "wrap", "long"]))
    if op == "replace":
        return _set(doc, path, draw(st.one_of(HOSTILE, WEIRD)))
    if op == "near":
        return _set(doc, path, _near(node, draw))
    if op == "delete" and path:
        parent = _get(doc, path[:-1])
        del parent[path[-1]]
        return doc
    if op == "add_key":
        target = node if isinstance(node, dict) else (_get(doc, path[:-1]) if path else doc)
        if isinstance(target, dict):
            target[draw(KEYS)] = draw(WEIRD)
            return doc
        if isinstance(target, list):
            target.insert(draw(st.integers(0, len(target))), draw(WEIRD))
            return doc
        return _set(doc, path, draw(WEIRD))
    if op == "swap":
        if isinstance(node, dict):
            return _set(doc, path, list(node.items()) and [{k: v} for k, v in node.items()])
        if isinstance(node, list):
            return _set(doc, path, {f"item{i}": v for i, v in enumerate(node)})
        return _set(doc, path, {str(node): node})
    if op == "wrap":
        return _set(doc, path, _nest(draw(st.sampled_from([1, 2, 5, 30])), node,
                                     draw(st.sampled_from(["list", "dict"]))))
    if op == "long":
        if isinstance(node, list) and node:
            return _set(doc, path, node * draw(st.sampled_from([20, 400])))
        if isinstance(node, str):
            return _set(doc, path, node * draw(st.sampled_from([50, 2000])))
        return _set(doc, path, [node] * draw(st.sampled_from([50, 3000])))
    return _set(doc, path, draw(WEIRD))


def mutated(base, protect=()):
    @st.composite
    def strategy(draw):
        doc = copy.deepcopy(base)
        for _ in range(draw(st.integers(1, 3))):
            doc = _mutate_once(doc, draw, protect)
        return doc
    return strategy()


def _dump(doc) -> str:
    try:
        return yaml.safe_dump(doc, allow_unicode=True, sort_keys=False, width=120)
    except (yaml.YAMLError, RecursionError):     # a value PyYAML cannot write: write its repr as text
        return yaml.safe_dump(repr(doc))


# ---------------------------------------------------------------- raw text mutations

PITFALLS = ["1e3", "1E-3", "1.0e+3", "0x10", "0o17", "017", "1_000", ".5", "+.inf", "-.inf", ".nan", ".NaN",
            "1:30", "yes", "no", "on", "off", "Y", "n", "~", "null", "2001-12-14", "2001-12-14t21:59:43.10-05:00",
            "!!binary aGVsbG8=", "!!set {a, b}", "!!omap [a: 1, b: 2]", "!!pairs [a: 1]", "!!float '1e3'",
            "!!int '12'", "!!str 5", "!replace {a: 1}", "!!python/object/apply:os.system ['true']", "!unknown 1",
            "*undefined", "&a 1", "[1, 2", "{a: 1", "'unterminated", '"bad \\q escape"', "|\n  block", "@x", "`x",
            "%YAML 1.1", "---", "...", "? [a, b]\n  : 1", "[" * 300 + "]" * 300, "{a: " * 300 + "1" + "}" * 300,
            "- " * 200 + "1", "\x00", "\x07", "\ufeff", "\u2028", "\t1"]


@st.composite
def raw_texts(draw):
    lines = HAPTIC_TEXT.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        line = lines[i]
        op = draw(st.sampled_from(["duplicate", "tab", "indent", "dedent", "pitfall", "pitfall", "alias", "merge",
                                   "truncate", "insert", "crlf", "drop", "bytes", "deep"]))
        if op == "duplicate":
            lines.insert(i, line)
        elif op == "tab":
            lines[i] = "\t" + line.lstrip(" ") if draw(st.booleans()) else line.replace(" ", "\t", 1)
        elif op == "indent":
            lines[i] = " " * draw(st.integers(1, 5)) + line
        elif op == "dedent":
            lines[i] = line[draw(st.integers(1, 4)):] if line.startswith(" ") else line
        elif op == "pitfall":
            value = draw(st.sampled_from(PITFALLS))
            m = re.match(r"^(\s*(?:- )?[\w.]+:\s*)(.*)$", line.rstrip("\n"))
            if m and draw(st.booleans()):
                lines[i] = m.group(1) + value + "\n"
            else:
                numbers = list(re.finditer(r"-?\d+\.?\d*", line))
                if numbers:
                    n = draw(st.sampled_from(numbers))
                    lines[i] = line[:n.start()] + value + line[n.end():]
                else:
                    lines[i] = line.rstrip("\n") + " " + value + "\n"
        elif op == "alias":
            m = re.match(r"^(\s*[\w.]+:)(\s*)(.*)$", line.rstrip("\n"))
            j = draw(st.integers(0, len(lines) - 1))
            mj = re.match(r"^(\s*[\w.]+:)(\s*)(.*)$", lines[j].rstrip("\n"))
            if m and mj:
                lines[i] = f"{m.group(1)} &anc{i} {m.group(3)}\n" if m.group(3) else f"{m.group(1)} &anc{i}\n"
                lines[j] = f"{mj.group(1)} *anc{i}\n"
        elif op == "merge":
            indent = re.match(r"^\s*", line).group(0)
            lines.insert(i + 1, indent + draw(st.sampled_from(["<<: *nothere", "<<: 5", "<<: [1, 2]",
                                                                "<<: {duration: -1}", "<<: {units: 3}"])) + "\n")
        elif op == "truncate":
            lines[i] = line[:draw(st.integers(0, len(line)))]
            del lines[i + 1:]
        elif op == "insert":
            lines.insert(i, draw(TEXT) + "\n")
        elif op == "crlf":
            lines[i] = line.replace("\n", "\r\n") if draw(st.booleans()) else line.replace("\n", "\r")
        elif op == "drop":
            del lines[i]
        elif op == "bytes":
            lines[i] = line.rstrip("\n") + draw(st.sampled_from(["\udcff", "\x85", "\x9b"])) + "\n"
        elif op == "deep":
            depth = draw(st.sampled_from([50, 200, 400, 1000, 3000]))
            m = re.match(r"^(\s*(?:- )?[\w.]+:\s*)", line)
            if m:
                lines[i] = m.group(1) + "[" * depth + "0" + "]" * depth + "\n"
        if not lines:
            lines = ["\n"]
    return "".join(lines)


# ---------------------------------------------------------------- one case and its checks

class _Watchdog:
    """Interrupts (SIGINT, handled by the CLI: exit 1) a call that is still running after `seconds`."""

    def __init__(self, seconds):
        self.seconds = seconds

    def __enter__(self):
        self.previous = signal.signal(signal.SIGALRM, lambda *_: signal.raise_signal(signal.SIGINT))
        signal.setitimer(signal.ITIMER_REAL, self.seconds)

    def __exit__(self, *exc):
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, self.previous)


def _files(folder: Path) -> set:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")}


def check_case(capfd, command, files: dict, target: str, out: str | None = None, raw: bool = False):
    """Write `files` (name -> text, or bytes for raw) into a fresh folder; run `command` on `target`
    there (with --out `out` inside it); check the exit code, stderr and what was written."""
    folder = Path(tempfile.mkdtemp(prefix="fuzz-")).resolve()
    try:
        for name, text in files.items():
            data = text if isinstance(text, bytes) else text.encode("utf-8", "surrogateescape" if raw else "strict")
            (folder / name).write_bytes(data)
        written = _files(folder)
        input_file = folder / target
        argv = [command, str(input_file)]
        if out is not None:
            argv += ["--out", str(folder / out)]
        argv += {"run": ["--quiet", "--no-plots"], "sweep": ["--workers", "1"]}.get(command, [])
        capfd.readouterr()
        cwd = os.getcwd()
        os.chdir(folder)
        try:
            with _Watchdog(RUN_WATCHDOG_S):
                try:
                    code = main(argv)
                except SystemExit as e:          # argparse: bad command line is exit 2
                    code = e.code
        finally:
            os.chdir(cwd)
        captured = capfd.readouterr()
        err = captured.err
        case = f"\n--- command: telecosim {' '.join(argv)}\n--- {target}:\n{files[target]!s:.3000}\n--- stderr:\n{err[-3000:]}"
        assert code in (0, 1, 2), f"exit code {code!r}{case}"
        assert "Traceback" not in err, f"traceback in stderr{case}"
        if code == 2:
            new = sorted(_files(folder) - written - {out} if out else _files(folder) - written)
            assert not new, f"exit 2 but files were written: {new[:10]}{case}"
            if out is not None:
                assert not (folder / out).exists() or not any((folder / out).iterdir()), \
                    f"exit 2 but --out {out} is not empty: {sorted(_files(folder / out))[:10]}{case}"
            assert str(input_file) in err or input_file.name in err.replace(str(folder) + os.sep, ""), \
                f"exit 2 without naming the input file {input_file}{case}"
        return code
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _budget(request, ci: int) -> int:
    return ci * 10 if request.config.getoption("--full") else ci


def _settings(n, shrink=True):
    phases = [Phase.explicit, Phase.reuse, Phase.generate, Phase.target] + ([Phase.shrink] if shrink else [])
    return settings(max_examples=n, derandomize=True, deadline=None, database=None, phases=phases,
                    suppress_health_check=list(HealthCheck), print_blob=False)


@pytest.fixture(scope="module")
def fmus(project_fmus):
    return project_fmus


def _with(base, path, value):
    doc = copy.deepcopy(base)
    return _set(doc, path, value)


# explicit cases (always run first): one per failure class the fuzzing found
KNOWN_DOCS = [
    _with(HAPTIC, ("duration",), 10**400),                                     # int too large for a float
    _with(HAPTIC, ("units", "master", "parameters", "M"), 10**400),
    _with(HAPTIC, ("record", "every"), 1.7976931348623157e308),                # tick ratio overflows a float
    _with(HAPTIC, ("channels", "downlink", "order"), {"fifo": 1}),             # unhashable where a name is expected
    _with(HAPTIC, ("channels", "downlink", "loss", "model"), ["bernoulli"]),
    _with(HAPTIC, ("units", "pspm", "fmu"), "x" * 5000 + ".fmu"),              # file name too long for the OS
]
KNOWN_TEXTS = [
    HAPTIC_TEXT.replace("description: Operator", "description: \x07Operator"),       # a control character
    HAPTIC_TEXT.replace("duration: 20.0", "duration: " + "[" * 400 + "20.0" + "]" * 400),
]


# ---------------------------------------------------------------- the tests

def test_validate_mutated_scenarios(request, capfd, fmus):
    """Mutations of haptic_loop.yaml and experiment1.yaml through `telecosim validate`."""
    @_settings(_budget(request, 150))
    @example(doc=KNOWN_DOCS[0])
    @example(doc=KNOWN_DOCS[1])
    @example(doc=KNOWN_DOCS[2])
    @example(doc=KNOWN_DOCS[3])
    @example(doc=KNOWN_DOCS[4])
    @example(doc=KNOWN_DOCS[5])
    @given(doc=st.one_of(mutated(HAPTIC), mutated(HAPTIC), mutated(EXP1)))   # experiment1 costs ~3x
    def case(doc):
        check_case(capfd, "validate", {"scenario.yaml": _dump(doc)}, "scenario.yaml")
    case()


def test_validate_raw_text(request, capfd, fmus):
    """Text-level breakage of haptic_loop.yaml (duplicate keys, tabs, YAML 1.1 pitfalls, aliases, ...)."""
    @_settings(_budget(request, 100))
    @example(text=KNOWN_TEXTS[0])
    @example(text=KNOWN_TEXTS[1])
    @given(text=raw_texts())
    def case(text):
        check_case(capfd, "validate", {"scenario.yaml": text}, "scenario.yaml", raw=True)
    case()


def _short_run(doc):
    """Keep a mutated run short: its duration at most SHORT_DURATION, its base tick not finer than 10 us
    (a huge duration or a tiny tick is valid input, but a slow case; the watchdog catches the rest)."""
    if isinstance(doc, dict):
        d = doc.get("duration")
        if isinstance(d, (int, float)) and not isinstance(d, bool) and math.isfinite(d) and d > SHORT_DURATION:
            doc["duration"] = SHORT_DURATION
        b = doc.get("base_step")
        if isinstance(b, (int, float)) and not isinstance(b, bool) and 0 < b < 1e-5:
            doc["base_step"] = 1e-5
    return doc


def test_run_mutated_short_scenario(request, capfd, fmus):
    """A few mutations of a 20 ms haptic_loop through `telecosim run --out DIR` (~0.3 s each)."""
    @_settings(_budget(request, 20), shrink=False)
    @given(doc=mutated(SHORT, protect={("duration",)}).map(_short_run))
    def case(doc):
        check_case(capfd, "run", {"scenario.yaml": _dump(doc)}, "scenario.yaml", out="out")
    case()


def test_sweep_mutated(request, capfd, fmus):
    """Mutations of a sweep file over the short haptic_loop through `telecosim sweep --out DIR`;
    those that pass parse time (a Dask cluster, ~3 s) are capped at a handful."""
    from telecosim.orchestrator.front.sweep import check_metric_names, parse_sweep
    valid_left = [VALID_SWEEPS["full" if request.config.getoption("--full") else "ci"]]
    base_text = _dump(SHORT)

    @_settings(_budget(request, 40), shrink=False)
    @given(doc=mutated(SWEEP))
    def case(doc):
        text = _dump(doc)
        with tempfile.TemporaryDirectory() as probe:     # would it start the cluster?
            (Path(probe) / "base.yaml").write_text(base_text, encoding="utf-8")
            (Path(probe) / "sweep.yaml").write_text(text, encoding="utf-8")
            try:
                sweep = parse_sweep(Path(probe) / "sweep.yaml")
                check_metric_names(sweep, SHORT["summary"])
                starts = True
                if sweep["runs"] > 2 or (sweep["duration"] or 0) > SHORT_DURATION:
                    return                              # valid but long: not for the fuzz budget
            except Exception:  # noqa: BLE001 — the call below reports it
                starts = False
        if starts:
            if valid_left[0] <= 0:
                return
            valid_left[0] -= 1
        check_case(capfd, "sweep", {"base.yaml": base_text, "sweep.yaml": text}, "sweep.yaml", out="out")
    case()


# ---------------------------------------------------------------- command-line options

OPTION_VALUES = st.one_of(st.sampled_from([
    "nan", "NaN", "inf", "-inf", "+inf", "0", "-0", "0.0", "-1", "-0.5", "1e-300", "5e-324", "1e300", "1e309",
    "86401", "0x10", "1_000", " 5", "5 ", "", " ", "abc", "ünï", "\u2028", "x" * 5000, "1" * 400, "99", "100",
    "-20", "-21", "19", "20", "1", "0.5", "3", "50", "--", "-", "--split", "None", "true", "[1]", "{}"]),
    TEXT, NUMBERS.map(str))
ADDRESSES = st.one_of(OPTION_VALUES, st.sampled_from([
    "foo", ":", ":0", ":99999", "127.0.0.1", "127.0.0.1:", "127.0.0.1:0", "127.0.0.1:65536", "127.0.0.1:99999",
    "127.0.0.1:-1", "127.0.0.1:x", "127.0.0.1:1:2", "[::1]:47000", "::1", "nosuchhost.invalid:47000",
    "999.0.0.1:47000", "x" * 300 + ":47000", "\x00:47000", "127.0.0.1:47000"]))
SIDES_VALUES = st.sampled_from(["operator", "=", "operator=", "=master", "operator=master,pspm,operator",
                                "robot=", "a=master", "a=nobody", "operator=master,master", "x" * 300 + "=master"])
FORCE_LIMITS = st.one_of(OPTION_VALUES, st.sampled_from(["2", "1,2,3,0.5", "1,2", "1,2,3,4,5", "1,,2,3", ",",
                                                          "0,1,1,1", "nan,1,1,1", "1,1,1,inf", "1e400"]))
SPLIT_OPTION_VALUES = {"--peer-timeout": OPTION_VALUES, "--device": ADDRESSES, "--device-timeout": OPTION_VALUES,
                       "--device-force-limit": FORCE_LIMITS,
                       "--rt-priority": OPTION_VALUES, "--nice": OPTION_VALUES, "--sides": SIDES_VALUES,
                       "--no-pin": None, "--realtime": None}
DEVICE_OPTION_VALUES = {"--port": OPTION_VALUES, "--duration": OPTION_VALUES,
                        "--stats": st.sampled_from(["s.json", "no/such/s.json", "", ".", "/", "x" * 300, "a\x00b"])}
OPTION_WATCHDOG_S = 1.0     # a valid simulated device waits for a bridge until interrupted (SIGINT: exit 1)


def options_argv(pool: dict):
    """1 to 4 options of ``pool`` (a flag's values: None) with drawn values, in a drawn order, some twice."""
    @st.composite
    def strategy(draw):
        argv = []
        for name in draw(st.lists(st.sampled_from(sorted(pool)), min_size=1, max_size=4)):
            argv.append(name)
            if pool[name] is not None:
                argv.append(draw(pool[name]))
        return argv
    return strategy()


def check_options(capfd, entry, argv, options, files=None, watchdog=RUN_WATCHDOG_S):
    """``entry(argv)`` with a fresh folder as the current one: exit 0, 1 or 2 and never a traceback; on exit 2
    nothing written there and the message names one of ``options``."""
    folder = Path(tempfile.mkdtemp(prefix="fuzz-options-")).resolve()
    try:
        for name, text in (files or {}).items():
            (folder / name).write_text(text, encoding="utf-8")
        written = _files(folder)
        capfd.readouterr()
        cwd = os.getcwd()
        os.chdir(folder)
        try:
            with _Watchdog(watchdog):
                try:
                    code = entry(argv)
                except SystemExit as e:          # argparse: a bad option is exit 2
                    code = e.code
        finally:
            os.chdir(cwd)
        err = capfd.readouterr().err
        case = f"\n--- argv: {argv!r:.3000}\n--- stderr:\n{err[-3000:]}"
        assert code in (0, 1, 2), f"exit code {code!r}{case}"
        assert "Traceback" not in err, f"traceback in stderr{case}"
        if code == 2:
            assert _files(folder) == written, f"exit 2 but files were written: {sorted(_files(folder) - written)}{case}"
            assert any(o.lstrip("-") in err for o in options), f"exit 2 without naming an option{case}"
        return code
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _starts_a_split_run(extra) -> bool:
    """Would `telecosim run --split` with these options pass its checks (and start two processes)?"""
    from telecosim.errors import BadInput
    from telecosim.orchestrator.front.cli import build_parser
    from telecosim.orchestrator.split.options import run_options
    try:
        run_options(build_parser().parse_args(["run", "scenario.yaml", "--split", *extra]))
        return True
    except (SystemExit, BadInput):
        return False


def test_split_options(request, capfd, fmus):
    """Random values of the split run's options through both front ends, `telecosim run --split` and
    `python -m telecosim.orchestrator.split run`, on the 20 ms haptic_loop: timeouts, priorities, the device address
    and timeout, the sides. Of the combinations that pass the checks one runs (five with --full), none
    with a device (nobody answers it: 10 s to give up)."""
    from telecosim.orchestrator.split.__main__ import main as split_main
    valid_left = [5 if request.config.getoption("--full") else 1]
    files = {"scenario.yaml": _dump(SHORT)}
    fronts = {"telecosim": (main, ["run", "scenario.yaml", "--split", "--quiet"]),
              "split": (split_main, ["run", "scenario.yaml"])}

    @_settings(_budget(request, 30), shrink=False)
    @example(front="split", extra=["--peer-timeout", "nan"])
    @example(front="split", extra=["--device", "127.0.0.1:99999"])
    @example(front="telecosim", extra=["--rt-priority", "50"])
    @example(front="telecosim", extra=["--peer-timeout", "5", "--no-pin"])      # valid: the one run
    @given(front=st.sampled_from(sorted(fronts)), extra=options_argv(SPLIT_OPTION_VALUES))
    def case(front, extra):
        if _starts_a_split_run(extra):
            if valid_left[0] <= 0 or "--device" in extra:
                return
            valid_left[0] -= 1
        entry, head = fronts[front]
        check_options(capfd, entry, [*head, "--no-plots", "--out", "out", *extra],
                      [o for o in extra if o.startswith("--")], files)
    case()


def test_simulated_device_options(request, capfd):
    """Random values of `python -m telecosim.orchestrator.split.device simulate`'s options; a valid set listens for a
    bridge until the watchdog interrupts it (exit 1)."""
    from telecosim.orchestrator.split.device import main as device_main

    @_settings(_budget(request, 12), shrink=False)
    @example(extra=["--port", "99999"])
    @example(extra=["--duration", "nan"])
    @given(extra=options_argv(DEVICE_OPTION_VALUES))
    def case(extra):
        check_options(capfd, device_main, ["simulate", *extra], [o for o in extra if o.startswith("--")],
                      watchdog=OPTION_WATCHDOG_S)
    case()
