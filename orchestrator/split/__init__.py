"""Split execution: the operator side and the robot side in two processes joined by UDP (docs/split.md).

- ``plan_split(scenario, sides=None)``: which unit runs where, which links cross, refusal of a cut that
  would need a zero-delay exchange (``SplitError``);
- ``run_split_in_memory(scenario)`` / ``run_split_to_folder(scenario, run_dir, argv)``: the split
  counterparts of ``runner.run_in_memory`` / ``runner.run_to_folder``;
- ``python -m telecosim.orchestrator.split run|validate SCENARIO``: the command line.

The names are imported on first use, so that ``python -m telecosim.orchestrator.split.side`` (a child process)
does not import itself twice, and its Ctrl-C guard is set before anything heavy is imported.
"""
__all__ = ["SplitError", "SplitPlan", "lookahead_ticks", "plan_split", "run_split", "run_split_in_memory",
           "run_split_to_folder"]


def __getattr__(name):
    if name in ("run_split", "run_split_in_memory", "run_split_to_folder"):
        from telecosim.orchestrator.split import run  # lazy (PEP 562): see the docstring; a child side is __main__
        return getattr(run, name)
    if name in ("SplitError", "SplitPlan", "lookahead_ticks", "plan_split"):
        from telecosim.orchestrator.split import plan  # lazy (PEP 562): see the docstring; a child side is __main__
        return getattr(plan, name)
    raise AttributeError(name)
