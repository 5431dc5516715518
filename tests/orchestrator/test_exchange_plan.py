"""The exchange described once: the delay rule, the plan every executor runs (orchestrator/core/exchange.py).

The NetworkChannel FMU is C for foreign masters and rounds its delays itself; its ``steps_of_delay``
is compiled here and must agree with ``network.delay_ticks`` (the master's only rule) everywhere on a
grid of delays and steps, the values at the 1e-9 edge included.
"""
from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.core.network import DELAY_EPS, delay_ticks

ROOT = Path(__file__).resolve().parents[2]
CHANNEL_C = ROOT / "fmus" / "network" / "NetworkChannel" / "model.c"


def _delay_grid() -> tuple[np.ndarray, np.ndarray]:
    steps = np.array([1e-4, 2.5e-4, 1e-3, 0.001, 2e-3, 1 / 3, 5e-3, 0.01, 0.0125])
    multiples = np.arange(0, 400) / 4                                   # exact and fractional multiples
    delays, hs = [], []
    for h in steps:
        exact = multiples * h
        edge = (np.floor(multiples) + DELAY_EPS) * h                    # at the tolerance itself
        around = np.concatenate([exact, np.nextafter(exact, np.inf), np.nextafter(exact, -np.inf), edge,
                                 edge * (1 + 1e-12), edge * (1 - 1e-12), [0.0, -h, 1e-12, 3 * h + 2e-9 * h]])
        delays.append(around)
        hs.append(np.full(len(around), h))
    return np.concatenate(delays), np.concatenate(hs)


@pytest.fixture(scope="module")
def fmu_rule(tmp_path_factory):
    """The FMU's steps_of_delay, cut out of model.c and compiled alone."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    text = CHANNEL_C.read_text(encoding="utf-8")
    match = re.search(r"static long long steps_of_delay\(.*?\n}\n", text, re.S)
    assert match, f"{CHANNEL_C}: no steps_of_delay function (the test binds it to network.delay_ticks)"
    folder = tmp_path_factory.mktemp("rule")
    source = folder / "rule.c"
    source.write_text("#include <math.h>\n" + match.group(0).replace("static ", "", 1), encoding="utf-8")
    library = folder / "librule.so"
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", str(source), "-o", str(library), "-lm"], check=True)
    fn = ctypes.CDLL(str(library)).steps_of_delay
    fn.argtypes, fn.restype = [ctypes.c_double, ctypes.c_double], ctypes.c_longlong
    return fn


def test_the_network_channel_fmu_rounds_delays_as_the_master(fmu_rule):
    delays, hs = _delay_grid()
    for d, h in zip(delays, hs):
        assert fmu_rule(float(d), float(h)) == delay_ticks(float(d), float(h)), (d, h)


def test_delay_ticks_of_an_array_is_that_of_each_float():
    delays, hs = _delay_grid()
    for h in np.unique(hs):
        chosen = delays[hs == h]
        assert delay_ticks(chosen, float(h)).tolist() == [delay_ticks(float(d), float(h)) for d in chosen]


def test_delay_ticks_rounds_up_and_forgives_float_noise():
    assert delay_ticks(0.003, 0.001) == 3            # 0.003 / 0.001 = 3.0000000000000004
    assert delay_ticks(0.0031, 0.001) == 4
    assert delay_ticks(-0.002, 0.001) == 0
    assert delay_ticks(0.0, 0.001) == 0
