"""``telecosim new layer NAME``: a passivity layer (docs/design.md §3.9) that builds, meets the contract and passes
its generated test at once (docs/extending.md, "A passivity layer").

The skeleton is the simplest layer that is passive by construction: a set-position layer that **holds or
jumps**. A new packet sets the target y = f / K_M; the device's set-point ȳ jumps to y when the energy E_L pays
for the change of spring energy at the device's position x, ½‖y − x‖²_K − ½‖ȳ − x‖²_K, and holds otherwise
(E_L ≥ E_min always). ``enabled = false`` always jumps (the energy check removed: the counterfactual). It
writes

- ``fmus/operator_side/<Name>/unit.yaml`` (``implements: [passivity_layer]``: the contract's variables),
- ``fmus/operator_side/<Name>/model.c``,
- ``scenarios/stability/layers/<name>.yaml``: the variant overlay that puts it in the layers' base scenarios,
- ``tests/fmus/native/test_<name>.py``: the bound holds in both bases, and fails with the check removed.

Nothing is written when the name is refused (ScaffoldError), as for ``new unit``.
"""
from __future__ import annotations

from pathlib import Path

from telecosim.orchestrator.front.scaffold import ScaffoldError, check_name, checkout, snake, test_path, write_files

ROLE = "operator_side"


def layer_files(name: str, root: Path) -> dict[Path, str]:
    """The skeleton's files (path -> text), nothing written; the test last."""
    folder = root / "fmus" / ROLE / name
    return {folder / "unit.yaml": UNIT_YAML.format(name=name),
            folder / "model.c": MODEL_C.format(name=name),
            variant_path(name, root): VARIANT_YAML.format(name=name),
            test_path(name, "native", root): TEST_PY.format(name=name, variant=snake(name))}


def variant_path(name: str, root: Path) -> Path:
    return root / "scenarios" / "stability" / "layers" / f"{snake(name)}.yaml"


def new_layer(name: str, root: Path | None = None) -> list[Path]:
    """Write the skeleton of the passivity layer ``name``; returns the files (the test last)."""
    root = Path(root) if root is not None else checkout()
    check_name(name, "native", ROLE, root)
    if variant_path(name, root).exists():
        raise ScaffoldError(f"layer name {name!r}: its variant {variant_path(name, root)} exists")
    return write_files(layer_files(name, root))


UNIT_YAML = """\
name: {name}
kind: native
implements: [passivity_layer]
description: >-
  A passivity layer that holds or jumps (a skeleton from telecosim new layer; say what the layer is): the
  set-point y_bar jumps to the newest target y = f / K_M when the energy E_L pays for the change of spring
  energy at the device's position, and holds otherwise.
default_step: 0.001
default_stop: 10.0
variables:
  # the passivity-layer contract (fmus/contracts.py, docs/design.md §3.9)
  - {{name: K_M, type: Real, causality: parameter, size: 4, start: 50.0, unit: N/m, min: 1.0e-12, description: "the device's spring stiffness (> 0)"}}
  - {{name: B_M, type: Real, causality: parameter, size: 4, start: 2.0, unit: N.s/m, min: 0.0, description: "the device damping the layer may count on (this one counts none)"}}
  - {{name: x0, type: Real, causality: parameter, size: 4, start: 0.0, unit: m, description: "the device's initial position (the initial y_bar)"}}
  - {{name: f, type: Real, causality: input, size: 4, start: 0.0, unit: N, description: "the newest cue packet (read when packet_count changes)"}}
  - {{name: packet_count, type: Integer, causality: input, start: 0, description: "the cue link's counter: a change means f is new"}}
  - {{name: x_M, type: Real, causality: input, size: 4, start: 0.0, unit: m, description: "device position after its step"}}
  - {{name: v_M, type: Real, causality: input, size: 4, start: 0.0, unit: m/s, description: "device velocity after its step (not read)"}}
  - {{name: y_bar, type: Real, causality: output, depends_on: [], size: 4, unit: m, description: "set-position of the device spring"}}
  - {{name: force, type: Real, causality: output, depends_on: [], size: 4, unit: N, description: "additive force on the device (0 - a set-position layer)"}}
  - {{name: stored_energy, type: Real, causality: output, depends_on: [], unit: J, description: "E_L, the energy the layer holds (>= E_min while enabled)"}}
  - {{name: cue_rendered, type: Real, causality: output, depends_on: [], size: 4, unit: N, description: "the cue the device renders, K_M y_bar"}}
  # the layer's own
  - {{name: E_init, type: Real, causality: parameter, start: 0.05, unit: J, min: 0.0, description: "E_L(0), the budget (>= E_min)"}}
  - {{name: E_min, type: Real, causality: parameter, start: 0.0, unit: J, min: 0.0, description: "the floor E_L keeps (>= 0)"}}
  - {{name: enabled, type: Boolean, causality: parameter, start: true, description: "false: always jump (the energy check removed; E_L may go negative)"}}
"""

MODEL_C = """\
/* {name}: a passivity layer that holds or jumps (docs/design.md §3.9; the skeleton of telecosim new layer).
 *
 * Over a device step with y_bar held the device's KE + S changes by W_h - D <= W_h. The layer step moves y_bar
 * at the device's position x and pays the change of spring energy from E_L, so KE + S + E_L changes by at most
 * W_h: the contract's guarantee, whatever the network does, as long as E_L >= E_min >= 0. */
#include "fmu.h"
#include "passivity_layer.h"   /* what every layer shares: spring energy, budget checks */

#define N SIZE_x_M

typedef struct {{
    int last_count;     /* packet_count seen at the previous step */
    double y[N];        /* the newest target f / K_M */
}} ModelState;

const size_t model_state_size = sizeof(ModelState);

static void contract_outputs(Variables *v)
{{
    int i;
    for (i = 0; i < N; i++) {{
        v->force[i] = 0.0;
        v->cue_rendered[i] = v->K_M[i] * v->y_bar[i];
    }}
}}

fmi2Status model_initialize(ModelInstance *inst)
{{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    int i, ok = 1;
    for (i = 0; i < N; i++)
        ok &= fmu_check(inst, v->K_M[i] > 0, "parameter K_M[%d] = %g must be > 0", i + 1, v->K_M[i]);
    ok &= layer_check_budget(inst, v->E_min, v->E_init, INFINITY);
    if (!ok)
        return fmi2Error;
    for (i = 0; i < N; i++)
        v->y_bar[i] = st->y[i] = v->x0[i];
    st->last_count = v->packet_count;
    v->stored_energy = v->E_init;
    contract_outputs(v);
    return fmi2OK;
}}

void model_update_outputs(ModelInstance *inst) {{ (void)inst; }}   /* y_bar changes only at steps */

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{{
    Variables *v = &inst->v;
    ModelState *st = (ModelState *)inst->model;
    double cost;
    int i;
    (void)t;
    (void)h;
    if (v->packet_count != st->last_count) {{
        st->last_count = v->packet_count;
        for (i = 0; i < N; i++)
            st->y[i] = v->f[i] / v->K_M[i];
    }}
    cost = layer_spring_energy(v->K_M, st->y, v->x_M) - layer_spring_energy(v->K_M, v->y_bar, v->x_M);
    if (!v->enabled || v->stored_energy - cost >= v->E_min) {{
        for (i = 0; i < N; i++)
            v->y_bar[i] = st->y[i];
        v->stored_energy -= cost;
    }}
    contract_outputs(v);
    return fmi2OK;
}}
"""

VARIANT_YAML = """\
# Variant: the layer {name} (telecosim new layer) in place of PSPM, on either base of this folder
# (haptic_loop.yaml, position_loop.yaml): the contract's wiring is the same for every layer.
units:
  layer: !replace
    fmu: {name}
    step: 0.001
    parameters: {{K_M: 50.0, B_M: 2.0, E_init: 0.05, E_min: 0.0}}
"""

TEST_PY = """\
\"\"\"{name}, a passivity layer (generated by telecosim new layer; grow it with the layer): it meets the contract,
the passivity bound holds in both bases of scenarios/stability/layers/, and fails with its energy check removed.\"\"\"
from __future__ import annotations

import pytest

from telecosim.fmus.spec import project_spec
from telecosim.orchestrator.core.loading import load_variant, run_in_memory
from telecosim.orchestrator.post.analysis import passivity
from telecosim.paths import scenarios_dir

LAYERS = scenarios_dir() / "stability" / "layers"
ENERGIES = ["master.work_human", "master.kinetic_energy", "master.spring_energy", "layer.stored_energy"]


def bound(base, **parameters):
    \"\"\"The passivity analysis of 10 s of ``base`` (a file of LAYERS) with this layer and ``parameters``.\"\"\"
    scenario = load_variant(LAYERS / base, LAYERS / "{variant}.yaml",
                            {{"duration": 10.0, "units": {{"layer": {{"parameters": parameters}}}}}})
    assert scenario.units["layer"].project_unit == "{name}"
    result = run_in_memory(scenario)
    assert result.summary["completed"], result.summary["error"]
    return passivity(result.columns, result.data, ENERGIES)


def test_it_meets_the_contract():
    assert "passivity_layer" in project_spec("{name}").implements


@pytest.mark.parametrize("base", ["haptic_loop.yaml", "position_loop.yaml"])
def test_the_passivity_bound_holds(project_fmus, base):
    result = bound(base)
    assert result["holds"], result


def test_without_its_energy_check_the_bound_fails(project_fmus):
    \"\"\"The counterfactual: the delayed position loop is active, and a layer that always jumps lets it be.\"\"\"
    result = bound("position_loop.yaml", enabled=False)
    assert not result["holds"], result
"""
