"""``python -m telecosim.orchestrator.split run|validate SCENARIO ...``: a documented alias of the one front end.

    python -m telecosim.orchestrator.split run SCENARIO [OPTIONS]       is   telecosim run --split SCENARIO [OPTIONS]
    python -m telecosim.orchestrator.split validate SCENARIO [--sides]  is   telecosim validate --split SCENARIO [--sides]

Same parser, same printer, same exit codes (0 success, 1 the run failed: the message names the side and why, 2 bad
input, including a cut that would need a zero-delay exchange); ``telecosim run --help`` lists the options.
"""
from __future__ import annotations

import sys

from telecosim.orchestrator.front import cli

USAGE = "usage: python -m telecosim.orchestrator.split {run,validate} SCENARIO ... (telecosim run --split, validate --split)"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] not in ("run", "validate"):
        print(USAGE, file=sys.stderr)
        return 2
    return cli.main([argv[0], "--split", *argv[1:]])


if __name__ == "__main__":
    sys.exit(main())
