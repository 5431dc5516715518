"""``python -m telecosim.orchestrator.campaign``: the same as ``telecosim campaign``."""
import sys

from telecosim.orchestrator.campaign.cli import main

sys.exit(main())
