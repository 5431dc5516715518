"""``telecosim new channel-model NAME``: a new loss model written into every place docs/extending.md's checklist
"A channel model" names, working at once: it builds, validates, runs in both loops and passes its generated test.

The model is deterministic and takes one parameter, ``p``, the fraction of packets lost: packet n = 1, 2, ... of a
link (its send counted it) is lost when floor(n p) steps up, so the losses are evenly spaced and exactly
floor(N p) of the first N packets are lost (p = 1/k loses every k-th packet; stationary loss p). It takes no random
draw (``draws=0``), and its one parameter is the one every place already carries (Bernoulli's ``p``: the C loop's
``Link`` struct and the NetworkChannel FMU have it), so that the skeleton needs no new field anywhere; a model with
parameters of its own adds them as the checklist says. It writes

- ``orchestrator/core/network.py``: its ``LOSS_KINDS`` entry (the next code), its branch in ``Link._lost`` and in
  ``LossModel.stationary_loss``;
- ``orchestrator/core/native_loop/group_loop.c``: its code ``LOSS_<NAME>``, its branch in ``link_lost`` and its
  code in ``group_implements``;
- ``fmus/network/NetworkChannel/model.c`` (its branch in ``lost``, the ``loss_model`` range check) and its
  ``unit.yaml`` (the ``loss_model`` parameter's ``max`` and description);
- ``orchestrator/campaign/cases.py``: its ``LOSS_DRAW_WEIGHTS`` weight and its ``LOSS_PARAMETER_DRAWS`` draw;
- ``tests/orchestrator/test_loss_<name>.py``.

Each insertion goes above a marker line ``telecosim new channel-model: <slot> above this line`` of its file, with
the marker's indentation. Nothing is written when the name is not a lowercase identifier, is taken (a loss model,
a C code ``LOSS_<NAME>``, the test file) or a marker or edited line is missing (ScaffoldError): every new text is
computed before the first file is written.
"""
from __future__ import annotations

import keyword
import re
from pathlib import Path

from telecosim.orchestrator.front.scaffold import ScaffoldError, checkout, write_files

#: a loss model's name is a scenario key, snake_case as the catalogue's (and LOSS_<NAME> in C)
NAME_RULE = re.compile(r"[a-z][a-z0-9_]*\Z")
MARKER = "telecosim new channel-model: {slot} above this line"
WEIGHT = 0.1          # its share of the campaign's random channels, against the first models' 1.0

NETWORK = Path("orchestrator/core/network.py")
GROUP_LOOP = Path("orchestrator/core/native_loop/group_loop.c")
CHANNEL_C = Path("fmus/network/NetworkChannel/model.c")
CHANNEL_YAML = Path("fmus/network/NetworkChannel/unit.yaml")
CASES = Path("orchestrator/campaign/cases.py")


def test_path(name: str, root: Path) -> Path:
    return root / "tests" / "orchestrator" / f"test_loss_{name}.py"


def catalogue(root: Path) -> dict[str, int]:
    """The loss models of the checkout's network.py (name -> NetworkChannel code), read from its text."""
    text = (root / NETWORK).read_text(encoding="utf-8")
    return {name: int(code) for name, code in re.findall(r'LossKind\("(\w+)", (\d+)', text)}


def check_name(name: str, root: Path) -> None:
    """Refuse a bad identifier or a name taken by a loss model, a C loss code or a test file."""
    if not NAME_RULE.match(name) or keyword.iskeyword(name):
        raise ScaffoldError(f"channel model name {name!r}: expected a lowercase identifier (letters, digits, '_', "
                            "starting with a letter: the scenario's loss.model and the C code LOSS_<NAME>)")
    if name in catalogue(root):
        raise ScaffoldError(f"channel model name {name!r}: taken by a loss model of {NETWORK}")
    if re.search(rf"\bLOSS_{name.upper()}\b", (root / GROUP_LOOP).read_text(encoding="utf-8")):
        raise ScaffoldError(f"channel model name {name!r}: its C code LOSS_{name.upper()} is taken in {GROUP_LOOP}")
    test = test_path(name, root)
    if test.exists():
        raise ScaffoldError(f"channel model name {name!r}: its test {test} exists")


def insert_above(text: str, file: Path, slot: str, lines: str) -> str:
    """``lines`` inserted above the one marker line of ``slot`` in ``text``, indented as the marker."""
    marker = MARKER.format(slot=slot)
    rows = text.splitlines(keepends=True)
    found = [i for i, row in enumerate(rows) if marker in row]
    if len(found) != 1:
        raise ScaffoldError(f"{file}: expected one marker line '{marker}', found {len(found)}")
    at = found[0]
    indent = rows[at][:len(rows[at]) - len(rows[at].lstrip())]
    rows[at:at] = [indent + line + "\n" for line in lines.splitlines()]
    return "".join(rows)


def substitute(text: str, file: Path, pattern: str, replacement, what: str) -> str:
    """The one match of ``pattern`` replaced (a function of the match or a string), or a ScaffoldError."""
    new, count = re.subn(pattern, replacement, text, flags=re.M)
    if count != 1:
        raise ScaffoldError(f"{file}: expected one {what} (/{pattern}/), found {count}")
    return new


def _network(text: str, name: str, code: int) -> str:
    text = insert_above(text, NETWORK, "LOSS_KINDS entries", NETWORK_KIND.format(name=name, code=code))
    text = insert_above(text, NETWORK, "Link._lost branches", NETWORK_LOST.format(name=name))
    return insert_above(text, NETWORK, "stationary_loss branches", NETWORK_STATIONARY.format(name=name))


def _group_loop(text: str, name: str, code: int) -> str:
    fill = {"name": name, "code": code, "NAME": name.upper()}
    text = insert_above(text, GROUP_LOOP, "loss codes", GROUP_CODE.format(**fill))
    text = insert_above(text, GROUP_LOOP, "link_lost branches", GROUP_LOST.format(**fill))
    return insert_above(text, GROUP_LOOP, "group_implements codes", GROUP_IMPLEMENTS.format(**fill))


def _channel_c(text: str, name: str, code: int) -> str:
    text = insert_above(text, CHANNEL_C, "lost branches", CHANNEL_LOST.format(name=name, code=code))
    text = substitute(text, CHANNEL_C, r"v->loss_model <= \d+", f"v->loss_model <= {code}", "loss_model range check")
    return substitute(text, CHANNEL_C, r'(parameter loss_model = %d must be [^"]*?) or (\d+ \(\w+\))"',
                      lambda m: f'{m[1]}, {m[2]} or {code} ({name})"', "loss_model range message")


def _channel_yaml(text: str, name: str, code: int) -> str:
    """The ``loss_model`` parameter's block: its ``max`` and its description."""
    block = r"(  - name: loss_model\n(?:    .*\n)*?)"
    text = substitute(text, CHANNEL_YAML, block + r"    max: \d+\n", lambda m: f"{m[1]}    max: {code}\n",
                      "loss_model max")
    return substitute(text, CHANNEL_YAML, block + r"    description: (.*)\n",
                      lambda m: f"{m[1]}    description: {m[2]}, {code} = {name} (p, evenly spaced)\n",
                      "loss_model description")


def _cases(text: str, name: str, code: int) -> str:
    text = insert_above(text, CASES, "LOSS_DRAW_WEIGHTS entries", CASES_WEIGHT.format(name=name, weight=WEIGHT))
    return insert_above(text, CASES, "LOSS_PARAMETER_DRAWS entries", CASES_DRAW.format(name=name))


EDITS = {NETWORK: _network, GROUP_LOOP: _group_loop, CHANNEL_C: _channel_c, CHANNEL_YAML: _channel_yaml,
         CASES: _cases}


def channel_model_files(name: str, root: Path) -> dict[Path, str]:
    """Every file the model touches (path -> its new text), nothing written; the test last."""
    code = max(catalogue(root).values()) + 1
    files = {root / file: edit((root / file).read_text(encoding="utf-8"), name, code) for file, edit in EDITS.items()}
    files[test_path(name, root)] = TEST_PY.format(name=name)
    return files


def new_channel_model(name: str, root: Path | None = None) -> list[Path]:
    """Write loss model ``name`` into the checkout ``root`` (default: the one this telecosim runs from); returns
    the files written (the test last)."""
    root = Path(root) if root is not None else checkout()
    missing = [str(f) for f in EDITS if not (root / f).is_file()]
    if missing:
        raise ScaffoldError(f"telecosim new channel-model edits {', '.join(missing)}: not in {root}")
    check_name(name, root)
    return write_files(channel_model_files(name, root))


NETWORK_KIND = """\
LossKind("{name}", {code}, (LossParameter("p", "p", required=True),)),   # a fraction p, evenly spaced: no draw"""

NETWORK_LOST = """\
if loss.model == "{name}":          # packet n = 1, 2, ... (send counted it) is lost when floor(n p) steps up
    return math.floor(self._seq * loss.p) > math.floor((self._seq - 1) * loss.p)"""

NETWORK_STATIONARY = """\
if self.model == "{name}":          # floor(N p) of the first N packets
    return self.p"""

GROUP_CODE = """\
enum {{ LOSS_{NAME} = {code} }};   /* network.py's LOSS_KINDS["{name}"] */"""

GROUP_LOST = """\
if (l->loss_model == LOSS_{NAME})   /* packet n = seq (counted) is lost when floor(n p) steps up: Link._lost */
    return floor((double)l->seq * l->p) > floor((double)(l->seq - 1) * l->p);"""

GROUP_IMPLEMENTS = """\
if (what == 0 && code == LOSS_{NAME}) return 1;"""

CHANNEL_LOST = """\
if (v->loss_model == {code})   /* {name}: packet n = seq (counted) is lost when floor(n p) steps up */
    return floor((double)st->seq * v->p) > floor((double)(st->seq - 1) * v->p);"""

CASES_WEIGHT = """\
LOSS_DRAW_WEIGHTS["{name}"] = {weight}   # a later model: it races the first ones on a stream of its own"""

CASES_DRAW = """\
"{name}": lambda rng: {{"p": rnd(rng.uniform(0.0, 0.5))}},"""

TEST_PY = '''\
"""The {name} loss model (generated by telecosim new channel-model; grow it with the model): packet n = 1, 2, ...
of a link is lost when floor(n p) steps up, so floor(N p) of the first N packets are lost, evenly spaced (p = 1/k:
every k-th). Its rate and spacing, that it takes no random draw, the scenario parser, the C loop against the Python
loop, the NetworkChannel FMU against the orchestrator, the campaign's draw of its parameters."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from fmu_driver import FmuDriver
from telecosim.fmus.builder import build_unit
from telecosim.fmus.spec import project_spec
from telecosim.orchestrator.campaign.cases import LOSS_PARAMETER_DRAWS
from telecosim.orchestrator.core.loading import load_scenario, run_in_memory
from telecosim.orchestrator.core.network import LOSS_KINDS, ChannelConfig, Link, LossModel, link_rng
from telecosim.orchestrator.core.scenario import ScenarioError

NAME = "{name}"
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
H = 0.001


def link(p, delay=0.01, jitter=0.0, initial=0.0):
    config = ChannelConfig("c", delay, jitter, "fifo", LossModel(NAME, p=p))
    return Link("l", config, H, link_rng(1, "l"), np.array([initial]))


def lost_packets(p, packets):
    """Which of a link's first ``packets`` sends are lost (True: lost)."""
    ch, lost = link(p), []
    for n in range(packets):
        before = ch.stats.lost
        ch.send(n, np.array([float(n)]))
        lost.append(ch.stats.lost > before)
    return np.array(lost)


@pytest.mark.parametrize("p", [0.0, 0.1, 0.25, 1 / 3, 0.5, 0.9, 1.0])
def test_a_fraction_p_is_lost_evenly_spaced(p):
    packets = 3000
    lost = lost_packets(p, packets)
    assert LossModel(NAME, p=p).stationary_loss() == p
    assert lost.sum() == math.floor(packets * p)              # within one packet of the stationary rate
    if p > 0:
        at = np.flatnonzero(lost)
        assert at[0] == math.ceil(1 / p) - 1                  # p = 1/k: the k-th packet is the first lost
        assert set(np.diff(at)) <= {{math.floor(1 / p), math.ceil(1 / p)}}     # evenly spaced


def test_it_takes_no_random_draw():
    """LOSS_KINDS' draws = 0: with jitter, a link takes the jitter's draw per packet and no other."""
    assert LOSS_KINDS[NAME].draws == 0
    ch, fresh = link(0.3, jitter=0.004), link_rng(1, "l")
    for n in range(100):
        ch.send(n, np.zeros(1))
    fresh.random(100)
    assert ch.rng.bit_generator.state == fresh.bit_generator.state


def haptic(tmp_path, p, native_loop=True):
    """The shipped haptic loop, 0.5 s, its downlink losing with this model."""
    doc = yaml.safe_load((SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8"))
    doc.update(duration=0.5, plots=[], summary={{}}, native_loop=native_loop)
    doc["channels"]["downlink"]["loss"] = {{"model": NAME, "p": p}}
    return load_scenario(doc, origin=tmp_path / f"{{NAME}}.yaml")


def test_the_scenario_names_it_and_refuses_a_p_outside_0_1(tmp_path):
    assert haptic(tmp_path, 0.25).channels["downlink"].loss == LossModel(NAME, p=0.25)
    with pytest.raises(ScenarioError, match=r"loss\\.p"):
        haptic(tmp_path, 1.5)


def test_the_c_loop_loses_the_packets_the_python_loop_loses(tmp_path):
    python, native = (run_in_memory(haptic(tmp_path, 0.25, native_loop)) for native_loop in (False, True))
    assert native.summary["native_loop"]["used"] is True, native.summary["native_loop"]
    [stats] = python.summary["channels"].values()
    assert stats["sent"] > 100 and stats["lost"] == math.floor(stats["sent"] * 0.25)
    assert native.summary["channels"] == python.summary["channels"]
    assert np.array_equal(native.data, python.data)


@pytest.fixture(scope="module")
def channel_fmu(tmp_path_factory):
    return build_unit(project_spec("NetworkChannel"), tmp_path_factory.mktemp("NetworkChannel")).path


def test_the_network_channel_fmu_loses_the_packets_the_orchestrator_loses(channel_fmu):
    fmu = FmuDriver(channel_fmu, instance_name="{name}_test")
    ch = link(0.3, delay=0.003, initial=-1.0)
    try:
        fmu.initialize(delay=0.003, size=1, loss_model=LOSS_KINDS[NAME].code, p=0.3, values={{"in[1]": -1.0}})
        for n in range(2000):
            ch.send(n, np.array([float(n)]))
            fmu.set({{"in[1]": float(n)}})
            fmu.step(n * H, H)
            ch.deliver(n + 1)       # arrived_by_end (its default): what a consumer stepped at n + 1 sees
            assert (fmu["out[1]"], fmu["packet_count"], fmu["packets_lost"]) == (ch.held[0], ch.count, ch.stats.lost), n
    finally:
        fmu.close()
    assert ch.stats.lost == math.floor(2000 * 0.3)


def test_the_campaign_draws_parameters_the_scenario_accepts():
    kind, rng = LOSS_KINDS[NAME], np.random.default_rng(0)
    for _ in range(200):
        drawn = LOSS_PARAMETER_DRAWS[NAME](rng)
        assert set(drawn) == {{p.name for p in kind.parameters}}
        assert all(p.low <= drawn[p.name] <= p.high for p in kind.parameters), drawn
'''
