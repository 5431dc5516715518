"""``build_project``, under the name the benchmark harness imports in every tree it compares (older trees have
it here); implemented in orchestrator/core/loading.py."""
from telecosim.orchestrator.core.loading import build_project  # noqa: F401
