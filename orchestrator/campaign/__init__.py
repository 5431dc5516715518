"""The stability and passivity campaign (docs/stability.md): every property as numbers and figures.

``telecosim campaign [--full] [--out DIR] [--seed N]`` (or ``python -m telecosim.orchestrator.campaign``)
runs, through the orchestrator like any scenario:

1. PSPM passivity at the operator port, ∫τ_h·ẋ_M dt ≥ −E₀ at every recorded instant, over seeded
   random haptic-only cases and short robot-cell cases (network, cue, device, hand all random),
   with the discretization residuals (energy closure, harvest gap, observer error) and their
   scaling with the step;
2. the counter-example: the same loops with PSPM off generate energy;
3. Colgate–Schenkel's sampled-data condition b > K T / 2 (telecosim.orchestrator.post.stability_checks) on every shipped
   scenario, and a sampled wall in the time domain on both sides of it;
4. the Hannaford–Ryu passivity observer from the recorded τ_h, v_M and the energy flows per port;
5. LTI passivity (python-control, Padé delay) of the device and of the delayed-set-point loop,
   the delay from which it is lost, against time-domain runs;
6. robot-side stability over a delay × loss grid.

It writes DIR/report.md, one CSV per table, summary.csv, the figures, the YAML of every
randomized case (``cases/``) and results.json (the results as plain data; ``--rerender DIR``
redraws the report from it). Every randomized case is a function of its seed:
``--case haptic:17`` (or robot:3, grid:0.2:0.1) reruns one case and prints its YAML and numbers.
The tests in tests/stability call the same functions on the same seeds.

Layout: ``properties/`` one module per property and the list PROPERTIES (the order of the
console, the summary and the report); ``cases`` the random networks, cues and cases;
``case_runs`` composing and running scenarios; ``energy`` the energy books and the observer;
``robot_properties`` property 6's criteria; ``results`` the results and results.json; ``report`` the
CSVs, markdown and report.md; ``cli`` the command line (``main``).
"""
from telecosim.orchestrator.campaign.cases import (Case, grid_case, haptic_case, in_claim, parse_case_spec,
                                                   random_cue, random_network, robot_case)
from telecosim.orchestrator.campaign.cli import build_parser, main
from telecosim.orchestrator.campaign.common import (FULL, GRID_DELAYS, GRID_DELAYS_BEYOND, GRID_LOSSES, HAPTIC_BASE,
                                                    HAPTIC_SIGNALS, PARAM_SETS, PROJECT, QUICK, QUICK_GRID,
                                                    ROBOT_BASE, ROBOT_BOUNDS, ROBOT_CLAIM_RT_S, SCENARIOS, SETTLE_S,
                                                    SINC_MIN, STABILITY, TOL_J, U_STAR)
from telecosim.orchestrator.campaign.energy import energy_terms, growth_rate, observer, passivity_row
from telecosim.orchestrator.campaign.properties import PROPERTIES, Context, Property
from telecosim.orchestrator.campaign.properties.counterexample import (delayed_position_growth_lti,
                                                                       prop2_counterexample)
from telecosim.orchestrator.campaign.properties.lti import (lti_admittance, lti_instability, lti_ispassive,
                                                            lti_threshold, prop5_lti, re_admittance)
from telecosim.orchestrator.campaign.properties.passivity import prop1_passivity
from telecosim.orchestrator.campaign.properties.sampled_data import prop3_sampled_data
from telecosim.orchestrator.campaign.properties.step_scaling import step_scaling
from telecosim.orchestrator.campaign.report import figures, summary_rows, write_report
from telecosim.orchestrator.campaign.results import Results
from telecosim.orchestrator.campaign.robot_properties import robot_row
from telecosim.orchestrator.campaign.case_runs import Run, compose, extend, run_case, run_document

__all__ = [
    # constants and paths
    "PROJECT", "SCENARIOS", "STABILITY", "HAPTIC_BASE", "ROBOT_BASE", "TOL_J", "QUICK", "FULL", "GRID_DELAYS",
    "GRID_DELAYS_BEYOND", "GRID_LOSSES", "ROBOT_CLAIM_RT_S", "QUICK_GRID", "ROBOT_BOUNDS", "SETTLE_S", "SINC_MIN",
    "U_STAR", "PARAM_SETS", "HAPTIC_SIGNALS",
    # cases and running
    "Case", "random_network", "random_cue", "haptic_case", "robot_case", "grid_case", "parse_case_spec", "in_claim",
    "Run", "run_document", "run_case", "extend", "compose",
    # analyses
    "energy_terms", "observer", "passivity_row", "growth_rate", "robot_row",
    # the properties and their runners
    "PROPERTIES", "Property", "Context", "Results", "prop1_passivity", "step_scaling", "prop2_counterexample",
    "delayed_position_growth_lti", "prop3_sampled_data", "lti_admittance", "lti_ispassive", "lti_threshold",
    "lti_instability", "re_admittance", "prop5_lti",
    # report and command line
    "summary_rows", "figures", "write_report", "build_parser", "main",
]
