"""SSP archives of scenarios: valid SSP 1.0, loadable by fmpy, and the system they
describe, run by our master from the SSP, reproduces the scenario run."""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
from telecosim.orchestrator.fmi.ssp import PARAMETER_SET, write_ssp
from telecosim.orchestrator.fmi.ssp_read import read_annotation, scenario_from_ssp, scenario_yaml_from_ssp

ROOT = Path(__file__).resolve().parents[2]
HAPTIC = ROOT / "scenarios" / "haptic_loop.yaml"
EXPERIMENT1 = ROOT / "scenarios" / "experiment1.yaml"


def haptic_variant(tmp_path, name="v", **changes) -> Path:
    """haptic_doc(...) as the file ``tmp_path/<name>.yaml``."""
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(haptic_doc(name, **changes), sort_keys=False), encoding="utf-8")
    return path


def haptic_doc(name="v", duration=5.0, channels=None, extra_connections=(), start_f=None,
               replace=None, steps=None) -> dict:
    """haptic_loop.yaml without its scripted cue (SSP cannot carry it) and its plots."""
    doc = yaml.safe_load(HAPTIC.read_text(encoding="utf-8"))
    doc["name"] = name
    doc["duration"] = duration
    for key in ("record", "plots", "summary", "inputs"):
        doc.pop(key)
    doc["channels"] = channels or {"downlink": {"delay": 0.0}}       # the ideal channel
    connections = list(doc["connections"])
    for old, new in (replace or {}).items():
        connections[connections.index(old)] = new
    doc["connections"] = connections + list(extra_connections)
    if start_f is not None:
        doc["units"]["pspm"]["start"] = {"f": start_f}
    for unit, step in (steps or {}).items():
        doc["units"][unit]["step"] = step
    return doc


def run_scenario(scenario, out: Path):
    log = []
    result = run_in_memory(scenario, lambda u, lvl, t: log.append(f"{u} {lvl} {t}"))
    assert result.summary["completed"], (result.summary["error"], log[-5:])
    return result.columns, result.data


def max_difference(a, b):
    """Largest |a - b| over the signals both runs recorded, at the times both recorded."""
    (ca, da), (cb, db) = a, b
    common = [c for c in ca if c in cb and c != "time"]
    rows_b = {round(t, 9): i for i, t in enumerate(db[:, 0])}
    pairs = [(i, rows_b[round(t, 9)]) for i, t in enumerate(da[:, 0]) if round(t, 9) in rows_b]
    assert len(pairs) == len(da), "the SSP run must cover the scenario's sample times"
    ia, ib = zip(*pairs)
    diff = np.abs(da[list(ia)][:, [ca.index(c) for c in common]] - db[list(ib)][:, [cb.index(c) for c in common]])
    worst = int(np.argmax(diff.max(axis=0)))
    return float(diff.max()), common[worst], len(common)


@pytest.fixture(scope="module")
def channel_fmu(exported):
    return exported["NetworkChannel"]


def test_ssd_is_valid_and_describes_the_system(tmp_path, channel_fmu):
    from fmpy.ssp.ssd import read_ssd
    scenario = load_scenario(haptic_variant(tmp_path, start_f=[1.5, 0.0, -0.5, 0.0]))
    report = write_ssp(scenario, tmp_path / "h.ssp")
    ssd = read_ssd(str(report.path))          # validates against the SSP 1.0 schema
    assert [e.name for e in ssd.system.elements] == ["master", "pspm", "operator"]
    with zipfile.ZipFile(report.path) as zf:
        names = set(zf.namelist())
    assert {"SystemStructure.ssd", "resources/MasterDevice.fmu", "resources/PSPM.fmu",
            "resources/Operator.fmu"} <= names
    for e in ssd.system.elements:
        assert e.source in names and e.source.startswith("resources/")
    assert len(ssd.system.connections) == 20            # 5 vector connections of 4 scalars
    con = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert ("master", "x_M[2]", "pspm", "x_M[2]") in con
    master = ssd.system.elements[0]
    kinds = {c.name: c.kind for c in master.connectors}
    assert kinds["x_M[1]"] == "output" and kinds["tau_h[4]"] == "input"
    assert "work_human" not in kinds                    # only the connectors used
    params = {p.name: p.value for b in master.parameterBindings for ps in b.parameterValues
              for p in ps.parameters}
    assert params["K_lambda[2]"] == "5.0" and params["M[1]"] == "0.3"
    pspm = ssd.system.elements[1]
    values = {p.name: (p.type, p.value) for b in pspm.parameterBindings for ps in b.parameterValues
              for p in ps.parameters}
    assert values["enabled"] == ("Boolean", "true") and values["f[1]"] == ("Real", "1.5")   # a start value
    operator = ssd.system.elements[2]
    seg = {p.name: p.value for b in operator.parameterBindings for ps in b.parameterValues for p in ps.parameters}
    assert seg["seg_count"] == "10" and seg["seg_target[1]"] == "0.05"      # the script, as parameters
    assert {u.name for u in ssd.units} >= {"m", "N", "m/s"}
    ann = read_annotation(report.path)
    assert ann["scenario"]["baseStep"] == "0.001" and ann["scenario"]["duration"] == "5.0"
    assert ann["components"]["operator"]["step"] == "0.001"


def test_parameter_sets_as_ssv_files(tmp_path):
    from fmpy.ssp.ssd import read_ssd
    scenario = load_scenario(haptic_variant(tmp_path))
    report = write_ssp(scenario, tmp_path / "h.ssp", parameter_files=True)
    with zipfile.ZipFile(report.path) as zf:
        assert {"resources/master.ssv", "resources/pspm.ssv", "resources/operator.ssv"} <= set(zf.namelist())
    ssd = read_ssd(str(report.path))          # reads and validates the .ssv files too
    binding = ssd.system.elements[0].parameterBindings[0]
    assert binding.source == "resources/master.ssv"
    assert {p.name for p in binding.parameterValues[0].parameters} >= {"M[1]", "K_lambda[4]"}
    # and the values survive the round trip
    yaml_path = scenario_yaml_from_ssp(report.path, tmp_path / "w")
    doc = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    assert doc["units"]["master"]["parameters"]["K_lambda[2]"] == 5.0


def ecos_parameter_sets(ssd) -> dict:
    """The parameter sets as Ecos reads an SSP (src/ecos/ssp/ssp_loader.cpp): every component's sets grouped by
    the set's name, {name: {(component, parameter): value}}; Ecos then applies one of them, by name."""
    sets = {}
    for e in ssd.system.elements:
        for b in e.parameterBindings:
            for ps in b.parameterValues:
                sets.setdefault(ps.name, {}).update({(e.name, p.name): p.value for p in ps.parameters})
    return sets


@pytest.mark.parametrize("files", [False, True], ids=["inline", "ssv-files"])
def test_one_named_parameter_set_holds_every_binding(tmp_path, files):
    """A master that applies one named set across the system (Ecos) applies every component's bindings."""
    from fmpy.ssp.ssd import read_ssd
    report = write_ssp(load_scenario(haptic_variant(tmp_path)), tmp_path / "h.ssp", parameter_files=files)
    ssd = read_ssd(str(report.path))
    sets = ecos_parameter_sets(ssd)
    assert list(sets) == [PARAMETER_SET]
    bound = {e.name for e in ssd.system.elements if e.parameterBindings}
    assert bound == {"master", "pspm", "operator"}
    assert {component for component, _ in sets[PARAMETER_SET]} == bound
    assert sets[PARAMETER_SET][("master", "K_lambda[2]")] == "5.0"


def test_what_the_ssp_cannot_carry_is_reported(tmp_path):
    scenario = load_scenario(HAPTIC)
    report = write_ssp(scenario, tmp_path / "h.ssp")
    assert any("scripted input pspm.f" in t for t in report.not_carried)
    assert any("packet counter pspm.packet_count" in t for t in report.not_carried)
    ann = read_annotation(report.path)
    assert ann["scripted_inputs"][0]["to"] == "pspm.f" and ann["scripted_inputs"][0]["exported"] == "false"
    with zipfile.ZipFile(report.path) as zf:
        assert zf.read("resources/telecosim/haptic_loop.yaml") == HAPTIC.read_bytes()


@pytest.mark.parametrize("extends", [False, True])
def test_a_scenario_built_in_memory_exports(tmp_path, extends):
    """A scenario built from a mapping (no file of its own; possibly extending one) exports: the
    archive embeds its text and is the one its text, saved as a file, gives; the SSP reads back."""
    if extends:
        doc = {"extends": str(HAPTIC), "name": "mem", "duration": 2.0,
               "units": {"pspm": {"parameters": {"E_init": 0.5}}}}
    else:
        doc = haptic_doc("mem", duration=2.0, start_f=[1.5, 0.0, -0.5, 0.0])
    origin = tmp_path / "mem.yaml"
    scenario = load_scenario(doc, origin=origin)
    assert not origin.exists() and scenario.files == ([HAPTIC] if extends else [])
    report = write_ssp(scenario, tmp_path / "mem.ssp")
    with zipfile.ZipFile(report.path) as zf:
        names = set(zf.namelist())
        assert zf.read("resources/telecosim/mem.yaml") == scenario.text.encode()
        if extends:
            assert zf.read("resources/telecosim/haptic_loop.yaml") == HAPTIC.read_bytes()
    assert {n for n in names if n.startswith("resources/telecosim/")} == \
        {"resources/telecosim/mem.yaml"} | ({"resources/telecosim/haptic_loop.yaml"} if extends else set())
    assert read_annotation(report.path)["scenario"]["source"] == "resources/telecosim/mem.yaml"
    # the same scenario from a file: the same archive, byte for byte
    (tmp_path / "file").mkdir()
    file = tmp_path / "file" / "mem.yaml"
    file.write_text(scenario.text, encoding="utf-8")
    from_file = write_ssp(load_scenario(file), tmp_path / "file.ssp")
    assert from_file.path.read_bytes() == report.path.read_bytes()
    # and it reads back as the system
    back = scenario_from_ssp(report.path, workdir=tmp_path / "w")
    assert list(back.units) == ["master", "pspm", "operator"]
    assert back.duration == 2.0 and back.base_step == 0.001
    for name, unit in scenario.units.items():
        assert back.units[name].values == unit.values, name
    assert back.units["pspm"].values["E_init"] == (0.5 if extends else 0.0)


def test_counter_of_a_channel_without_network_fmus_is_a_warning(tmp_path):
    scenario = load_scenario(haptic_variant(tmp_path, extra_connections=[
        {"from": "operator.tau_h", "to": "pspm.f", "channel": "downlink", "counter": "pspm.packet_count"}]))
    report = write_ssp(scenario, tmp_path / "h.ssp")
    assert any("pspm.packet_count" in w and "--network-fmus" in w for w in report.warnings)
    assert any("channel 'downlink'" in t for t in report.not_carried)


def test_ssp_run_matches_the_scenario_run(tmp_path):
    """haptic_loop with the ideal channel and a constant cue: the same numbers, bit for bit."""
    scenario = load_scenario(haptic_variant(tmp_path, start_f=[1.5, 0.0, -0.5, 0.0]))
    ref = run_scenario(scenario, tmp_path / "ref")
    report = write_ssp(scenario, tmp_path / "h.ssp")
    from_ssp = scenario_from_ssp(report.path, workdir=tmp_path / "w")
    assert list(from_ssp.units) == ["master", "pspm", "operator"]
    assert from_ssp.duration == 5.0 and from_ssp.base_step == 0.001
    got = run_scenario(from_ssp, tmp_path / "ssp")
    worst, where, n = max_difference(ref, got)
    assert n == len(ref[0]) - 1, "every signal the scenario recorded is compared"
    assert worst == 0.0, where
    # the device moved (the comparison is not of constants)
    cols, data = ref
    assert np.ptp(data[:, cols.index("master.x_M[1]")]) > 0.01


LINK = {"from": "operator.tau_h", "to": "pspm.f", "channel": "downlink", "counter": "pspm.packet_count"}


@pytest.mark.parametrize("case", [
    # consumer (pspm) stepped before the producer (operator): arrived_by_end = true
    dict(delay=0.0), dict(delay=0.005), dict(delay=0.0123),
    # a 500 Hz producer: one packet every 2 base ticks
    dict(delay=0.005, steps={"operator": 0.002}),
    # reorder order without jitter (no overtaking possible): same as fifo
    dict(delay=0.003, order="reorder"),
    # consumer (operator) stepped after the producer (master): arrived_by_end = false
    dict(delay=0.0, uplink=True), dict(delay=0.004, uplink=True),
])
def test_network_fmus_reproduce_the_orchestrators_channels(tmp_path, channel_fmu, case):
    """Deterministic channels (no jitter, no loss) as NetworkChannel FMUs: bit for bit."""
    channel = {"delay": case["delay"], "order": case.get("order", "fifo")}
    if case.get("uplink"):
        path = haptic_variant(tmp_path, channels={"uplink": channel},
                              replace={"master.x_M -> operator.x_M": {"from": "master.x_M", "to": "operator.x_M",
                                                                      "channel": "uplink"}})
    else:
        path = haptic_variant(tmp_path, channels={"downlink": channel}, extra_connections=[LINK],
                              steps=case.get("steps"))
    scenario = load_scenario(path)
    ref = run_scenario(scenario, tmp_path / "ref")
    report = write_ssp(scenario, tmp_path / "h.ssp", network_fmus=True, channel_fmu=channel_fmu)
    assert len(report.network_components) == 1 and not report.warnings
    from_ssp = scenario_from_ssp(report.path, workdir=tmp_path / "w")
    net = report.network_components[0]
    # the channel is stepped right after its producer, at the base tick
    order = list(from_ssp.units)
    producer = "master" if case.get("uplink") else "operator"
    assert order[order.index(producer) + 1] == net and from_ssp.units[net].step_ticks == 1
    got = run_scenario(from_ssp, tmp_path / "ssp")
    worst, where, n = max_difference(ref, got)
    assert worst == 0.0, where
    cols, data = got
    if not case.get("uplink"):
        assert data[-1, cols.index("pspm.packets_received")] > 1000
    (ref_cols, ref_data) = ref
    link = [c for c in ref_cols if c.startswith("net.") and c.endswith(".count")][0]
    # the counter the FMU drives is the orchestrator's link count, one tick ahead for a consumer stepped
    # before the channel (it is read at the consumer's next step)
    assert abs(data[-1, cols.index(f"{net}.packet_count")] - ref_data[-1, ref_cols.index(link)]) <= 1


def test_lossy_network_fmu_keeps_the_channel_statistics(tmp_path, channel_fmu):
    loss = {"model": "gilbert_elliott", "p_good_to_bad": 0.05, "p_bad_to_good": 0.2,
            "loss_good": 0.0, "loss_bad": 1.0}
    path = haptic_variant(tmp_path, duration=10.0, extra_connections=[LINK],
                          channels={"downlink": {"delay": 0.15, "jitter": 0.02, "order": "fifo", "loss": loss}})
    scenario = load_scenario(path)
    ref_cols, ref = run_scenario(scenario, tmp_path / "ref")
    report = write_ssp(scenario, tmp_path / "h.ssp", network_fmus=True, channel_fmu=channel_fmu)
    cols, data = run_scenario(scenario_from_ssp(report.path, workdir=tmp_path / "w"), tmp_path / "ssp")
    net = report.network_components[0]
    sent = data[-1, cols.index(f"{net}.packets_sent")]
    lost = data[-1, cols.index(f"{net}.packets_lost")]
    assert sent == 10000
    assert lost / sent == pytest.approx(0.2, abs=0.06)     # bursts: ~1000 independent runs
    age = data[:, cols.index(f"{net}.age")]
    assert age.max() >= 0.13 and np.median(age[age > 0]) < 0.3
    # PSPM keeps the operator port passive over the FMU channel as over the orchestrator's
    def passivity_margin(c, d):
        w, k, s, e = (d[:, c.index(x)] for x in ("master.work_human", "master.kinetic_energy",
                                                  "master.spring_energy", "pspm.reservoir_energy"))
        return float(np.min(w + (k[0] + s[0] + e[0])))
    assert passivity_margin(cols, data) >= -1e-9
    assert passivity_margin(ref_cols, ref) >= -1e-9


def test_fmpys_ssp_master_runs_the_system(tmp_path, channel_fmu):
    """Another master (fmpy.ssp.simulate_ssp: fixed step, Jacobi exchange, no parameter
    bindings applied) loads the archive and runs it."""
    from fmpy.ssp.simulation import simulate_ssp
    path = haptic_variant(tmp_path, extra_connections=[LINK])
    scenario = load_scenario(path)
    report = write_ssp(scenario, tmp_path / "h.ssp", network_fmus=True, channel_fmu=channel_fmu)
    result = simulate_ssp(str(report.path), stop_time=0.2, step_size=0.001)
    assert len(result) >= 199
    assert "pspm.y_bar[1]" in result.dtype.names


def test_step_override_and_defaults(tmp_path):
    scenario = load_scenario(haptic_variant(tmp_path))
    report = write_ssp(scenario, tmp_path / "h.ssp")
    doc = yaml.safe_load(scenario_yaml_from_ssp(report.path, tmp_path / "a", duration=1.0, step=0.002).read_text(encoding="utf-8"))
    assert doc["duration"] == 1.0 and {u["step"] for u in doc["units"].values()} == {0.002}
    assert "base_step" not in doc


def test_experiment1_system_with_network_fmus_matches(tmp_path, channel_fmu):
    """The whole robot + haptic system (Python units at 500 Hz, vision at 30 Hz, two ideal
    channels as NetworkChannel FMUs, base tick 1/3000 s) for 1 s: bit for bit."""
    path = tmp_path / "e1.yaml"
    path.write_text(f"extends: {EXPERIMENT1}\nname: e1short\nduration: 1.0\nrecord: !replace {{every: 0.002}}\n"
                    "plots: []\nsummary: !replace {}\n", encoding="utf-8")
    scenario = load_scenario(path)
    ref = run_scenario(scenario, tmp_path / "ref")
    report = write_ssp(scenario, tmp_path / "e1.ssp", network_fmus=True, channel_fmu=channel_fmu)
    assert report.network_components == ["net_uplink_gripper_lambda", "net_downlink_pspm_f"]
    from_ssp = scenario_from_ssp(report.path, workdir=tmp_path / "w")
    assert from_ssp.units["vision"].step_ticks == 100 and from_ssp.base_step == pytest.approx(1 / 3000)
    got = run_scenario(from_ssp, tmp_path / "ssp")
    worst, where, n = max_difference(ref, got)
    assert n > 150
    assert worst == 0.0, where


def test_an_ssp_of_fmi3_components_reads_back_and_runs(tmp_path, exported):
    """The haptic loop's three units as their FMI 3.0 copies: the SSP's bindings read back under FMI 3.0 type
    names (Float64, Int32, ...), and the run from the SSP equals the scenario's, bit for bit."""
    from telecosim.orchestrator.fmi.fmu_loader import plain_fmi_version
    scenario = load_scenario(haptic_variant(tmp_path, start_f=[1.5, 0.0, -0.5, 0.0]))
    ref = run_scenario(scenario, tmp_path / "ref")
    fmi3 = {path.stem: path for path, _ in exported["result"].fmi3}
    sources = {name: fmi3[unit.fmu_path.stem] for name, unit in scenario.units.items()}
    report = write_ssp(scenario, tmp_path / "h3.ssp", sources)
    with zipfile.ZipFile(report.path) as zf:
        versions = {plain_fmi_version(Path(n), zipfile.ZipFile(zf.open(n)).read("modelDescription.xml"))
                    for n in zf.namelist() if n.endswith(".fmu")}
    assert versions == {"3.0"}
    from_ssp = scenario_from_ssp(report.path, workdir=tmp_path / "w")
    got = run_scenario(from_ssp, tmp_path / "ssp")
    worst, where, n = max_difference(ref, got)
    assert n == len(ref[0]) - 1 and worst == 0.0, where
