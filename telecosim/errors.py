"""Every error a telecosim command reports to its user, and its exit code.

One base class: ``TelecosimError``, with ``exit_code``. Bad input (a scenario, a unit
declaration, an FMU archive, an SSP) is ``BadInput``, exit 2, raised before anything is
written; a run or a build that fails on the way is ``RunFailed``, exit 1. The front ends
catch ``TelecosimError`` and exit with its code; anything else is a bug.

It lives in the lowest layer of the host code (fmus/, below orchestrator/) so that the
unit declarations and builds raise the same classes as the orchestrator; it is also
bundled into the Python-backed FMUs with fmus/spec.py.
"""
from __future__ import annotations

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class TelecosimError(Exception):
    exit_code = EXIT_RUN_FAILED


class BadInput(TelecosimError):
    """Input that telecosim cannot use; the message says where and what was expected."""

    exit_code = EXIT_BAD_INPUT


class RunFailed(TelecosimError):
    """A run or a build that failed on the way."""

    exit_code = EXIT_RUN_FAILED


class ScenarioError(BadInput):
    """A scenario (or sweep) file or field is invalid: names the file, line and field."""

    SHOWN = 200     # characters of the offending value quoted (a 10^6-element list is not echoed whole)

    def __init__(self, file, line, field, expected, got=None):
        self.file, self.line, self.field, self.expected = file, line, field, expected
        where = f"{file}:{line}" if line else f"{file}"
        got_text = "" if got is None else f", got {_shown(got, self.SHOWN)}"
        super().__init__(f"{where}: {field}: expected {expected}{got_text}")


def _shown(value, limit: int) -> str:
    from fractions import Fraction
    text = repr(float(value)) if isinstance(value, Fraction) else repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


class SpecError(BadInput, ValueError):
    """A unit declaration is malformed; the message names file and field."""


class UnsafeArchive(BadInput, ValueError):
    """An FMU or SSP archive entry would escape its extraction folder (or is a link)."""


class SspError(BadInput, ValueError):
    """An SSP cannot be written or read as a telecosim system."""


class BuildError(RunFailed, RuntimeError):
    """A unit cannot be built (compiler output, missing file, packaging); the message says which."""


class UnitFailure(RunFailed, RuntimeError):
    """A unit failed during a run: names the unit, the time and what failed."""

    def __init__(self, unit: str, time: float, what: str):
        self.unit, self.time, self.what = unit, time, what
        super().__init__(f"unit '{unit}' failed at t = {time:.6f} s: {what}")
