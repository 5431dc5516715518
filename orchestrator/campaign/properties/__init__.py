"""The properties of the campaign (docs/stability.md), in the order of the console, the summary
table and report.md. A property is one module here with a module-level ``PROPERTY`` (a
``base.Property``: key, title, run(ctx), rows(results), figures(results, out),
report(results, files)); adding one is adding its module and its line below."""
from telecosim.orchestrator.campaign.properties import (counterexample, layers, lti, observer, passivity, robot,
                                                        sampled_data, step_scaling)
from telecosim.orchestrator.campaign.properties.base import Context, Property

PROPERTIES: list[Property] = [
    passivity.PROPERTY,        # 1   PSPM passivity: random haptic and robot cases, the robot runs of the grid
    step_scaling.PROPERTY,     # 1   its residuals against the step
    counterexample.PROPERTY,   # 2   PSPM off generates energy
    sampled_data.PROPERTY,     # 3   Colgate–Schenkel b > K T / 2
    observer.PROPERTY,         # 4   passivity observer and energy flows (on property 1's cases)
    lti.PROPERTY,              # 5   LTI passivity, delay threshold
    robot.PROPERTY,            # 6   robot-side stability (on property 1's robot runs and the grid)
    layers.PROPERTY,           # 7   every passivity layer on property 1's haptic cases, each check removed
]

__all__ = ["PROPERTIES", "Context", "Property"]
