"""The Python units' front end's fast path (fmus/fmi_python/export_shim.c, PyUnit._pyunit_fast_*):
the same values, statuses and messages as pythonfmu's path (TELECOSIM_PYTHON_FAST_PATH=0).

Two instances of one test unit, one per path, extracted from the same folder (so that the
tracebacks in the messages name the same files), get the same random sequence of FMI calls:
gets and sets of random lists of value references (repeats, gaps, other types, out of range,
a parameter and outputs that cannot be set), steps that log an error, a warning or an info
message, or are rejected, and a reset. After every call both must agree bit for bit.
"""
from __future__ import annotations

import ctypes
import sys
import threading

import numpy as np
import pytest
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, fmi2Real)
from fmu_driver import FmuDriver

from telecosim.fmus.operator_side.PassivityObserver.unit import PassivityObserver
from telecosim.fmus.fmi_python.pyunit import FRONT_END_REGISTRY
from telecosim.fmus.builder.python import build_python
from telecosim.fmus.spec import load_spec

from .conftest import VERSION, write_unit

FAST_PATH_ENV = "TELECOSIM_PYTHON_FAST_PATH"
LAST_SUCCESSFUL_TIME = 2      # fmi2StatusKind fmi2LastSuccessfulTime
DT = 0.001

MIXED_YAML = """\
    name: Mixed
    kind: python
    description: test unit of the front end's fast path (vectors, scalars, a parameter, logging)
    default_step: 0.001
    default_stop: 1.0
    variables:
      - {name: a, type: Real, causality: input, size: 3, start: 0.0, unit: "1", description: input vector}
      - {name: k, type: Real, causality: parameter, start: 2.0, unit: "1", description: gain}
      - {name: b, type: Real, causality: input, start: 0.0, unit: "1",
         description: "input scalar: < 0 logs an error, > 100 a warning, 13 rejects the step, 666 exits"}
      - {name: count, type: Integer, causality: output, description: steps done}
      - {name: c, type: Real, causality: input, size: 2, start: 0.0, unit: "1", description: input vector}
      - {name: m, type: Integer, causality: input, start: 0, description: Integer input}
      - {name: ms, type: Integer, causality: input, size: 2, start: 0, description: Integer input vector}
      - {name: flag, type: Boolean, causality: input, start: false, description: Boolean input}
      - {name: flags, type: Boolean, causality: input, size: 2, start: false, description: Boolean input vector}
      - {name: y, type: Real, causality: output, size: 4, unit: "1", description: "k (a + [c, 0], b)"}
      - {name: z, type: Real, causality: output, unit: "1", description: the sum of y}
      - {name: ns, type: Integer, causality: output, size: 2, description: "ms + m"}
      - {name: positive, type: Boolean, causality: output, description: "z > 0"}
      - {name: both, type: Boolean, causality: output, size: 2, description: flags and flag}
"""
MIXED_PY = """\
    import numpy as np

    from telecosim.fmus.fmi_python.pyunit import PyUnit

    class Mixed(PyUnit):
        def step(self, t, h):
            if self.b == 666.0:
                raise SystemExit("leaving at 100%")
            if self.b < 0:
                self.log_error(f"b = {self.b!r} < 0: 100% wrong")
            if self.b > 100:
                self.log_warning(f"b = {self.b!r} is large")
            if self.b == 13.0:
                return False
            self.count += 1
            if self.count % 5 == 0:
                self.log_info(f"step {self.count} at t = {t!r}")
            with np.errstate(all="ignore"):     # the random inputs reach 1e308 and inf
                self.y = self.k * np.array([self.a[0] + self.c[0], self.a[1] + self.c[1], self.a[2], self.b])
                self.z = float(self.y.sum())
            self.ns = (self.ms.astype(np.int64) + self.m) % 2**31
            self.positive = self.z > 0
            self.both = self.flags & self.flag
"""
SPECIAL = [-0.0, 0.0, 5e-324, 1e-310, np.nan, np.inf, -np.inf, 13.0, -1.0, 150.0, 1e308]


@pytest.fixture(scope="module")
def mixed_fmu(tmp_path_factory):
    root = tmp_path_factory.mktemp("fast_path")
    spec = load_spec(write_unit(root, "Mixed", MIXED_YAML, MIXED_PY))
    return build_python(spec, root / "Mixed.fmu", VERSION)


_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


class Driver(FmuDriver):
    """FmuDriver with a logger of its own: fmpy's logger proxy (addLoggerProxy) sends the messages
    of every instance to the last one registered. The front end escapes every '%' of a message
    for the printf-style logger: unescaped here."""

    def _make_callbacks(self):
        def logger(env, name, status, category, message):
            self.messages.append((status, (category or b"").decode(), (message or b"").decode().replace("%%", "%")))
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
        return callbacks


@pytest.fixture
def pair(mixed_fmu, monkeypatch, tmp_path):
    """(fast, slow): the same unit with and without the fast path, logging on."""
    made = []
    for value in ("1", "0"):
        monkeypatch.setenv(FAST_PATH_ENV, value)
        made.append(Driver(mixed_fmu, unzipdir=tmp_path / "Mixed", instance_name="inst", logging_on=True))
    monkeypatch.delenv(FAST_PATH_ENV)
    yield from with_pair(made)


def with_pair(made):
    fast, slow = made
    assert any(m == "fast path on (TELECOSIM_PYTHON_FAST_PATH=0 turns it off)" for _, _, m in fast.messages)
    assert any(m == "fast path off (TELECOSIM_PYTHON_FAST_PATH)" for _, _, m in slow.messages)
    try:
        for r in made:
            r.initialize()
            r.messages.clear()
        yield fast, slow
    finally:
        for r in made:
            r.close()


def raw_call(r, name, *args):
    """(status, messages logged during the call): the FMI function itself, not fmpy's wrapper."""
    before = len(r.messages)
    status = getattr(r.fmu.dll, name)(r.fmu.component, *args)
    return status, r.messages[before:]


CTYPE = {"Real": fmi2Real, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}   # fmi2Boolean is an int


def get(r, type_, vrs):
    out = (CTYPE[type_] * len(vrs))()
    status, messages = raw_call(r, f"fmi2Get{type_}", (ctypes.c_uint * len(vrs))(*vrs), len(vrs), out)
    return status, messages, bytes(out)


def set_(r, type_, vrs, values):
    values = (CTYPE[type_] * len(vrs))(*values)
    return raw_call(r, f"fmi2Set{type_}", (ctypes.c_uint * len(vrs))(*vrs), len(vrs), values)


def set_real(r, vrs, values):
    return set_(r, "Real", vrs, values)


def do_step(r, t):
    return raw_call(r, "fmi2DoStep", fmi2Real(t), fmi2Real(DT), 1)


def last_successful_time(r):
    value = fmi2Real()
    status, _ = raw_call(r, "fmi2GetRealStatus", LAST_SUCCESSFUL_TIME, ctypes.byref(value))
    return status, np.float64(value.value).tobytes()


def random_values(rng, type_, n):
    if type_ == "Integer":
        return rng.choice([0, 1, -1, 2**31 - 1, -2**31, int(rng.integers(-1000, 1000))], n).tolist()
    if type_ == "Boolean":
        return rng.choice([0, 1, 2, -1], n).tolist()                  # any non-zero int is true
    values = rng.normal(0.0, 10.0, n)
    special = rng.random(n) < 0.3
    values[special] = rng.choice(SPECIAL, int(special.sum()))
    return values.tolist()


def agree(fast, slow, what):
    assert fast == slow, what


def state(r, vrs_of):
    """Every variable of every type, as the instance gets them."""
    return [get(r, type_, vrs) for type_, vrs in vrs_of.items()]


def test_fast_and_pythonfmu_paths_agree_on_random_calls(pair):
    fast, slow = pair
    vrs_of = {type_: sorted(vr for name, vr in fast.vr.items() if fast.type[name] == type_)
              for type_ in ("Real", "Integer", "Boolean")}
    out_of_range = [max(fast.vr.values()) + 1, 4096]
    rng = np.random.default_rng(16)
    t, seen = 0.0, set()
    for n in range(600):
        if n == 300:                                                   # a new Python instance
            for r in pair:
                r.reset()
                r.initialize()
                r.messages.clear()
        type_ = rng.choice(["Real", "Integer", "Boolean"], p=[0.6, 0.2, 0.2])
        pool = vrs_of[type_]
        if rng.random() < 0.2:                                         # other types, out of range
            pool = pool + [vr for other in vrs_of.values() for vr in other] + out_of_range
        vrs = [int(v) for v in rng.choice(pool, size=int(rng.integers(1, 9)))]
        op = rng.choice(["get", "set", "step"], p=[0.4, 0.4, 0.2])
        if n % 50 == 49:                                               # a step the unit rejects
            op, b = "step", [fast.vr["b"]]
            agree(set_real(fast, b, [13.0]), set_real(slow, b, [13.0]), (n, "b = 13"))
        if op == "get":
            got = get(fast, type_, vrs)
            agree(got, get(slow, type_, vrs), (n, op, type_, vrs))
        elif op == "set":
            values = random_values(rng, type_, len(vrs))
            got = set_(fast, type_, vrs, values)
            agree(got, set_(slow, type_, vrs, values), (n, op, type_, vrs, values))
            agree(state(fast, vrs_of), state(slow, vrs_of), (n, "state after the set", type_, vrs))
        else:
            got = do_step(fast, t)
            agree(got, do_step(slow, t), (n, op, t))
            agree(state(fast, vrs_of), state(slow, vrs_of), (n, "outputs after the step"))
            agree(last_successful_time(fast), last_successful_time(slow), (n, "fmi2LastSuccessfulTime"))
            t += DT
        seen.add((op, str(type_) if op != "step" else "", got[0], tuple(sorted({status for status, _, _ in got[1]}))))
    # the sequence covered what it is meant to: errors of get and set of each type, and steps that log
    # an error (fmi2Error), a warning (fmi2OK), nothing or info, or are rejected (fmi2Discard)
    for case in [("step", "", 3, (3,)), ("step", "", 0, (1,)), ("step", "", 0, ()), ("step", "", 0, (0,)),
                 ("step", "", 2, ())] + [(op, type_, status, logged) for op in ("get", "set")
                                         for type_ in vrs_of for status, logged in ((3, (3,)), (0, ()))]:
        assert case in seen, case


def test_an_exception_escaping_the_step_is_pythonfmus_fmi2fatal_message(pair):
    fast, slow = pair
    for r in pair:
        assert set_real(r, [r.vr["b"]], [666.0]) == (0, [])
    got = do_step(fast, 0.0)
    assert got == do_step(slow, 0.0)
    status, messages = got
    assert status == 4
    assert messages == [(4, "logStatusFatal",
                         "Fatal py exception encountered: [doStep] PyObject_CallMethod\nSystemExit('leaving at 100%')")]
    for r in pair:   # no further calls into a failed instance, on either path
        assert raw_call(r, "fmi2GetReal", (ctypes.c_uint * 1)(0), 1, (fmi2Real * 1)())[0] == 4


def test_a_bad_switch_value_is_a_warning_naming_it(mixed_fmu, monkeypatch):
    monkeypatch.setenv(FAST_PATH_ENV, "yes")
    r = Driver(mixed_fmu)
    r.close()
    assert (1, "logStatusWarning", f"{FAST_PATH_ENV}=yes: expected 0 (off) or 1 (on); the fast path stays on") \
        in r.messages


PROBE_YAML = """\
    name: Probe
    kind: python
    description: test unit that says when pythonfmu's path reads it
    default_step: 0.001
    default_stop: 1.0
    variables:
      - {name: u, type: Real, causality: input, start: 0.0, unit: "1", description: input}
      - {name: y, type: Real, causality: output, unit: "1", description: 2 u}
      - {name: big, type: Boolean, causality: output, description: y > 3}
"""
PROBE_PY = """\
    from telecosim.fmus.fmi_python.pyunit import PyUnit

    class Probe(PyUnit):
        def _pyunit_get_planned(self, plan):        # PyUnit.get_real's, on pythonfmu's path only
            self.log_info("planned get: pythonfmu's path")
            return super()._pyunit_get_planned(plan)

        def get_boolean(self, vrs):                  # a unit's own method: runs on both paths
            self.log_info("the unit's get_boolean")
            return super().get_boolean(vrs)

        def step(self, t, h):
            self.y = 2.0 * self.u
            self.big = self.y > 3
"""


def test_the_fast_path_serves_step_mode_and_adopts_the_instance_a_reset_makes(tmp_path, monkeypatch):
    spec = load_spec(write_unit(tmp_path, "Probe", PROBE_YAML, PROBE_PY))
    fmu = build_python(spec, tmp_path / "Probe.fmu", VERSION)
    own_method = [(0, "logAll", "the unit's get_boolean")]
    for value, planned in (("1", []), ("0", [(0, "logAll", "planned get: pythonfmu's path")])):
        monkeypatch.setenv(FAST_PATH_ENV, value)
        r = Driver(fmu, instance_name="inst", logging_on=True)
        try:
            for life in range(2):                   # the second: after fmi2Reset, a new Python instance
                if life:
                    r.reset()
                r.initialize()
                assert set_real(r, [r.vr["u"]], [1.25 + life]) == (0, [])
                assert do_step(r, 0.0) == (0, [])
                r.messages.clear()
                assert get(r, "Real", [r.vr["y"]]) == (0, planned, np.float64(2.5 + 2 * life).tobytes()), (value, life)
                assert get(r, "Boolean", [r.vr["big"]]) == (0, own_method, bytes(ctypes.c_int(life))), (value, life)
        finally:
            r.close()
    assert getattr(sys, FRONT_END_REGISTRY) == {}     # every slot the front end made was taken out again


def test_a_unit_fills_only_a_slot_waiting_in_its_thread(monkeypatch):
    registry, me = {}, threading.get_ident()
    monkeypatch.setattr(sys, FRONT_END_REGISTRY, registry, raising=False)
    PassivityObserver()
    assert registry == {}                       # made in Python: nothing waits for it
    registry[me + 1] = None
    PassivityObserver()
    assert registry == {me + 1: None}           # another thread's slot stays empty
    registry[me] = None
    unit = PassivityObserver()
    assert registry[me] is unit


def test_a_host_without_python_gets_the_same_values_on_both_paths(tmp_path):
    """The C host of tests/export (no Python in its process: the FMU loads libpython itself)."""
    import shutil
    import subprocess
    from pathlib import Path

    from telecosim.fmus.builder.native import fmi_include_dir
    from telecosim.orchestrator.fmi.export import export
    export_tests = Path(__file__).resolve().parents[2] / "export"
    sys.path.insert(0, str(export_tests))
    try:
        from export_helpers import BARE_ENV, HOST_SOURCE, extract, run_host
    finally:
        sys.path.remove(str(export_tests))
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    host = tmp_path / "host"
    subprocess.run(["cc", "-std=c99", "-O1", "-I", str(fmi_include_dir()), str(HOST_SOURCE), "-o", str(host), "-ldl"],
                   check=True)
    fmu = {f.name: f.path for f in export(["PassivityObserver"], tmp_path / "fmus", log=None).fmus}["PassivityObserver"]
    unzipdir = extract(fmu, tmp_path / "po")
    sets = {"force[1]": 1.0, "velocity[1]": 0.5, "force[3]": -0.7, "velocity[3]": 0.3}
    runs = {value: run_host(host, unzipdir, 300, 0.001, sets, ["power", "energy_observed", "passive", "min_energy"],
                            every=7, env=dict(BARE_ENV, **{FAST_PATH_ENV: value}), extra=["--no-python", "--logging"])
            for value in ("1", "0")}
    for value, run in runs.items():
        assert run.returncode == 0, run.stderr
        assert "no Python in the host process: loaded" in run.stderr
        assert ("fast path on" in run.stderr) == (value == "1"), run.stderr
    assert len(runs["1"].rows) > 40 and runs["1"].stdout == runs["0"].stdout   # printed with 17 digits
