"""``telecosim campaign`` (or ``python -m telecosim.orchestrator.campaign``): run the campaign into a report
folder, rerun one case (--case), or redraw a finished folder from its results.json (--rerender)."""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
import traceback
from pathlib import Path

from telecosim.orchestrator.campaign import results as stored
from telecosim.orchestrator.campaign.cases import parse_case_spec
from telecosim.orchestrator.campaign.common import FULL, GRID_DELAYS, GRID_DELAYS_BEYOND, GRID_LOSSES, fmt, say
from telecosim.orchestrator.campaign.energy import passivity_row
from telecosim.orchestrator.campaign.properties import PROPERTIES, Context
from telecosim.orchestrator.campaign.report import write_report
from telecosim.orchestrator.campaign.results import Results, ResultsFileError
from telecosim.orchestrator.campaign.robot_properties import robot_row
from telecosim.orchestrator.campaign.case_runs import run_case
from telecosim.fmus.builder import DEFAULT_OUT
from telecosim.orchestrator.core.loading import build_project

PROG = "telecosim campaign"
DESCRIPTION = "The stability and passivity campaign (docs/stability.md): every property as numbers and figures."


def _error(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def _fmu_hashes() -> dict:
    import hashlib
    return {p.stem: hashlib.sha256(p.read_bytes()).hexdigest()[:16] for p in sorted(Path(DEFAULT_OUT).glob("*.fmu"))}


def _selectable() -> tuple[str, str]:
    """(the --properties default: every key that runs by itself, the notes on those that come with another)."""
    keys = []
    for prop in PROPERTIES:
        if prop.comes_with is None and prop.key not in keys:
            keys.append(prop.key)
    notes = "".join(f" ({p.key} comes with {p.comes_with})" for p in PROPERTIES if p.comes_with)
    return ",".join(keys), notes


def build_parser():
    keys, notes = _selectable()
    p = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION)
    p.add_argument("--full", action="store_true",
                   help=f"the full campaign ({FULL['haptic']} haptic + {FULL['robot']} robot random cases, the whole "
                        f"{len(GRID_DELAYS + GRID_DELAYS_BEYOND)}×{len(GRID_LOSSES)} grid, finer sweeps); "
                        "default: the quick subset")
    p.add_argument("--out", help="report folder (must not exist or be empty); default runs/stability-<time> "
                                 "in the current directory")
    p.add_argument("--seed", type=int, default=0, help="first case seed (cases use seed, seed+1, ...; default 0)")
    p.add_argument("--properties", default=keys, help=f"comma-separated subset of {keys}{notes}")
    p.add_argument("--case", help="run one case only: haptic:SEED, robot:SEED or grid:DELAY:LOSS")
    p.add_argument("--rerender", metavar="DIR", help=f"only rewrite report.md, CSVs and figures of a finished "
                                                     f"campaign folder from its {stored.FILE} (plain data; a "
                                                     f"results.pickle is never loaded)")
    return p


def _run_one(spec, out) -> int:
    try:
        case = parse_case_spec(spec)
    except ValueError as e:
        return _error(str(e))
    out = Path(out) if out else Path(tempfile.mkdtemp(prefix="telecosim-case-"))
    path = case.write(out)
    say(case.describe())
    run = run_case(case, out / "work")
    row, _ = passivity_row(case, run)
    if case.kind in ("robot", "grid"):
        row.update(robot_row(run))
    for k, v in row.items():
        say(f"  {k}: {v}")
    say(f"scenario: {path}")
    return 0 if row.get("passed") and row.get("robot_ok", True) else 1


def _rerender(folder: Path) -> int:
    """Redraw a finished campaign folder from its results.json; nothing else in it is read."""
    try:
        res, meta = stored.load(folder)
    except ResultsFileError as e:
        return _error(str(e))
    try:
        write_report(res, folder, meta["full"], meta["seed"], meta["wall_s"])
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
        return _error(f"{folder / stored.FILE}: cannot render the report from it: {e!r}")
    say(f"report: {folder / 'report.md'}")
    return 0


def _run_properties(ctx: Context) -> list[str]:
    """Run every selected property that has a run of its own; return the parts that failed."""
    failures = []
    for prop in PROPERTIES:
        if prop.part is None or not prop.selected(ctx.keys):
            continue
        t0 = time.perf_counter()
        say(f"== {prop.part}")
        try:
            prop.run(ctx)
        except Exception as e:  # noqa: BLE001 — a failing part is reported, the rest still runs
            traceback.print_exc()
            failures.append(f"{prop.part}: {e!r}")
        ctx.results.timing[prop.part] = round(time.perf_counter() - t0, 1)
    return failures


def _verdict(summary: list[dict], failures: list[str]) -> bool:
    """Print the summary; the campaign passes when every claim holds and every counter-example fails."""
    ok = not failures
    for r in summary:
        say(f"  {r['property']:<45} {r['passed']:>4}/{r['cases']:<4} worst {fmt(r['worst_margin'])} {r['unit']}")
        expected_fail = r["property"].startswith("2 counter-example") and "off" in r["property"]
        if (r["property"].startswith(("1", "4", "3 Colgate", "3 sampled", "6")) and "(info)" not in r["property"]
                and r["passed"] != r["cases"]):
            ok = False
        if expected_fail and r["passed"]:
            ok = False
    for f in failures:
        say(f"  FAILED PART {f}")
    return ok


def _campaign(args, out: Path) -> int:
    keys = frozenset(p.strip() for p in args.properties.split(",") if p.strip())
    res = Results()
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="telecosim-stability-") as tmp:
        ctx = Context(results=res, work=Path(tmp), full=args.full, seed=args.seed, keys=keys, cases_dir=out / "cases")
        build_project(log=None)
        res.extra["fmus"] = _fmu_hashes()
        failures = _run_properties(ctx)
        wall = time.perf_counter() - t_all
        now = _fmu_hashes()
        res.extra["fmus_changed"] = sorted(k for k in now if res.extra["fmus"].get(k) != now[k])
    stored.save(out, res, full=args.full, seed=args.seed, wall_s=wall)
    saved, _ = stored.load(out)     # the report is drawn from what is stored, as --rerender draws it
    summary = write_report(saved, out, args.full, args.seed, wall)
    say("")
    ok = _verdict(summary, failures)
    say(f"report: {out / 'report.md'} ({wall / 60:.1f} min)")
    return 0 if ok else 1


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.case:
        return _run_one(args.case, args.out)
    if args.rerender:
        return _rerender(Path(args.rerender))
    out = Path(args.out) if args.out else Path("runs") / f"stability-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        return _error(f"{out} exists and is not empty")
    out.mkdir(parents=True, exist_ok=True)
    return _campaign(args, out)
