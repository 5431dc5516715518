"""What a property of the campaign is: a key, a title, how it runs its cases, and what it puts in the
summary table, the figures and report.md."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from telecosim.orchestrator.campaign.common import FULL, QUICK
from telecosim.orchestrator.campaign.results import Results


@dataclass
class Context:
    """What a property's run needs: the shared results it adds to, a work folder, and the options."""

    results: Results
    work: Path                                 # scratch folder for the scenarios that ran
    full: bool = False                         # the full campaign (more cases, finer sweeps)
    seed: int = 0                              # first case seed
    keys: frozenset = field(default_factory=frozenset)   # the --properties selected
    cases_dir: Path | None = None              # where the randomized cases' YAML goes (None: nowhere)

    @property
    def counts(self) -> dict:
        return FULL if self.full else QUICK

    def seeds(self, kind: str) -> list[int]:
        return list(range(self.seed, self.seed + self.counts[kind]))


class Property:
    """One property of docs/stability.md. Subclasses set the attributes and override what they have.

    key        what --properties selects ("1", "2", ...; several modules may share one)
    title      one line: what is claimed
    part       the label of its run in the console and the report's timing table; None when it has
               no run of its own (its numbers come from another property's cases)
    comes_with the key whose run produces its numbers, when it is not selectable by itself
    """

    key: str = ""
    title: str = ""
    part: str | None = None
    comes_with: str | None = None

    FIELDS = ("key", "title", "part", "comes_with", "run", "rows", "figures", "report")

    def __init__(self, **fields):
        """A property from its fields and functions (``run=``, ``rows=``, ... take the arguments of the
        methods below, without ``self``); a subclass may override the methods instead."""
        unknown = sorted(set(fields) - set(self.FIELDS))
        if unknown:
            raise TypeError(f"unknown property fields {unknown}")
        for name, value in fields.items():
            setattr(self, name, value)

    def selected(self, keys) -> bool:
        """Does the --properties selection `keys` make this property run?"""
        return self.key in keys

    def run(self, ctx: Context) -> None:
        """Run its cases, adding rows (ctx.results.add) and traces (ctx.results.traces)."""

    def rows(self, res: Results) -> list[dict]:
        """Its rows of the summary table: property, cases, passed, worst_margin, unit."""
        return []

    def figures(self, res: Results, out: Path) -> dict:
        """Draw its figures into `out`; return {figure key: file name} for the report."""
        return {}

    def report(self, res: Results, files: dict) -> list[str]:
        """Its lines of report.md (`files`: every property's figures)."""
        return []
