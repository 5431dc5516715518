"""The NetworkChannel FMU against the orchestrator's links (orchestrator/core/network.py).

Deterministic channels (no jitter, no loss) must deliver exactly what a Link delivers,
step for step; random ones agree in their statistics (the random streams differ:
xoshiro256** in the FMU, numpy's PCG64 in the orchestrator).
"""
from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from export_helpers import extract, model_description
from telecosim.orchestrator.core.network import ChannelConfig, Link, LossModel, link_rng

H = 0.001


class Channel:
    """One NetworkChannel instance driven through fmpy, in[1] = the sample index."""

    def __init__(self, unzipdir, **params):
        md = model_description(unzipdir)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        self.messages = []
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ch")
        self.fmu.instantiate(loggingOn=False)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            getattr(self.fmu, f"set{self.type[name]}")([self.vr[name]], [value])
        self.fmu.exitInitializationMode()
        self.k = 0
        self.ints = [self.vr[n] for n in ("packet_count", "packets_sent", "packets_lost", "packets_reordered",
                                          "packets_in_flight")]

    def step(self, value):
        self.fmu.setReal([self.vr["in[1]"]], [value])
        self.fmu.doStep(currentCommunicationPoint=self.k * H, communicationStepSize=H)
        self.k += 1
        out, age = self.fmu.getReal([self.vr["out[1]"], self.vr["age"]])
        count, sent, lost, stale, flight = self.fmu.getInteger(self.ints)
        return out, count, age, sent, lost, stale, flight

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(scope="module")
def channel_dir(exported, tmp_path_factory):
    return extract(exported["NetworkChannel"], tmp_path_factory.mktemp("nc"))


def _link(delay=0.0, jitter=0.0, order="fifo", loss=LossModel(), initial=0.0):
    return Link("l", ChannelConfig("c", delay, jitter, order, loss), H, link_rng(1, "l"), np.array([initial]))


@pytest.mark.parametrize("delay", [0.0, 0.001, 0.0057, 0.05])
@pytest.mark.parametrize("by_end", [False, True])
@pytest.mark.parametrize("every", [1, 3])
def test_deterministic_channel_delivers_as_the_orchestrator(channel_dir, delay, by_end, every):
    ch = Channel(channel_dir, delay=delay, send_every=every, arrived_by_end=by_end, size=1, **{"in[1]": -1.0})
    link = _link(delay, initial=-1.0)
    for n in range(600):
        value = float(n)
        if n % every == 0:
            link.send(n, np.array([value]))
        out, count, age, *_ = ch.step(value)
        # arrived_by_end: what a consumer stepped at tick n + 1 before the producer sees
        link.deliver(n + 1 if by_end else n)
        assert (out, count) == (link.held[0], link.count), n
        assert age == pytest.approx(link.age(n + 1 if by_end else n), abs=1e-12), n
    ch.close()


def test_fifo_jitter_never_overtakes_and_keeps_the_delay_bounds(channel_dir):
    ch = Channel(channel_dir, delay=0.02, jitter=0.015, seed=3, size=1)
    held, ages = [], []
    for n in range(5000):
        out, count, age, sent, lost, stale, flight = ch.step(float(n))
        if count:
            held.append(out)
            ages.append(age)
    ch.close()
    assert np.all(np.diff(held) >= 0)
    assert stale == 0 and lost == 0 and count + flight == sent == 5000
    new = np.flatnonzero(np.diff(held) > 0) + 1     # steps where a newer packet was taken
    fresh = np.array(ages)[new]
    # fifo: at least the jittered delay rounded up (>= 5 ms), at most what the queue adds
    assert fresh.min() >= 0.005 - 1e-12 and fresh.max() <= 0.036 + 1e-12


def test_reorder_discards_stale_packets_like_the_orchestrator(channel_dir):
    n_packets, delay, jitter = 20000, 0.02, 0.015
    ch = Channel(channel_dir, delay=delay, jitter=jitter, order=1, seed=11, size=1)
    link = _link(delay, jitter, "reorder")
    held = []
    for n in range(n_packets):
        link.send(n, np.array([float(n)]))
        link.deliver(n)
        out, count, age, sent, lost, stale, flight = ch.step(float(n))
        held.append(out)
    ch.close()
    assert np.all(np.diff(held) >= 0), "the receiver never goes back to an older packet"
    assert count + stale + flight == sent
    fmu_rate, link_rate = stale / sent, link.stats.stale / link.stats.sent
    assert 0.05 < fmu_rate < 0.95
    assert fmu_rate == pytest.approx(link_rate, abs=0.02)


@pytest.mark.parametrize("loss, expected", [
    ({"loss_model": 1, "p": 0.2}, 0.2),
    ({"loss_model": 2, "p_good_to_bad": 0.05, "p_bad_to_good": 0.2, "loss_good": 0.0, "loss_bad": 1.0}, 0.2),
    ({"loss_model": 2, "p_good_to_bad": 0.1, "p_bad_to_good": 0.3, "loss_good": 0.02, "loss_bad": 0.6}, None),
])
def test_loss_rates_are_the_models(channel_dir, loss, expected):
    n_packets = 40000
    ch = Channel(channel_dir, seed=5, size=1, **loss)
    for n in range(n_packets):
        *_, sent, lost, stale, flight = ch.step(float(n))
    ch.close()
    model = LossModel(model={1: "bernoulli", 2: "gilbert_elliott"}[loss["loss_model"]],
                      **{k: v for k, v in loss.items() if k != "loss_model"})
    stationary = model.stationary_loss()
    if expected is not None:
        assert stationary == pytest.approx(expected)
    assert lost / sent == pytest.approx(stationary, abs=0.02)
    # the orchestrator's link with the same model: same statistics (not the same packets)
    link = _link(loss=model)
    for n in range(n_packets):
        link.send(n, np.array([0.0]))
    assert link.stats.lost / link.stats.sent == pytest.approx(lost / sent, abs=0.03)


def test_bursts_of_gilbert_elliott(channel_dir):
    """Mean burst length 1 / p_bad_to_good when the bad state loses everything."""
    ch = Channel(channel_dir, seed=9, size=1, loss_model=2, p_good_to_bad=0.02, p_bad_to_good=0.25)
    counts = []
    for n in range(40000):
        counts.append(ch.step(float(n))[4])
    ch.close()
    lost_steps = np.diff(np.concatenate([[0], counts])) > 0
    edges = np.diff(lost_steps.astype(int))
    bursts = np.count_nonzero(edges == 1)
    assert np.count_nonzero(lost_steps) / bursts == pytest.approx(4.0, rel=0.15)


def test_seed_reproduces_and_changes_the_stream(channel_dir):
    def trace(seed):
        ch = Channel(channel_dir, delay=0.01, jitter=0.01, order=1, loss_model=1, p=0.3, seed=seed, size=1)
        out = [ch.step(float(n))[:2] for n in range(2000)]
        ch.close()
        return out
    assert trace(4) == trace(4)
    assert trace(4) != trace(5)


def test_vector_and_size(channel_dir):
    md = model_description(channel_dir)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(channel_dir), modelIdentifier="NetworkChannel",
                    instanceName="v")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setInteger([vr["size"]], [5])
    fmu.setReal([vr[f"in[{i}]"] for i in range(1, 9)], [float(i) for i in range(1, 9)])
    fmu.exitInitializationMode()
    assert fmu.getReal([vr[f"out[{i}]"] for i in range(1, 9)]) == [1.0, 2.0, 3.0, 4.0, 5.0, 0.0, 0.0, 0.0]
    fmu.setReal([vr[f"in[{i}]"] for i in range(1, 9)], [-float(i) for i in range(1, 9)])
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert fmu.getReal([vr[f"out[{i}]"] for i in range(1, 9)]) == [-1.0, -2.0, -3.0, -4.0, -5.0, 0.0, 0.0, 0.0]
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("params, words", [
    ({"delay": 0.01, "jitter": 0.02}, "jitter"),
    ({"delay": -1.0}, "delay"),
    ({"order": 2}, "order"),
    ({"loss_model": 3}, "loss_model"),
    ({"loss_model": 1, "p": 1.5}, "parameter p"),
    ({"size": 9}, "size"),
    ({"send_every": 0}, "send_every"),
])
def test_bad_parameters_are_errors_naming_them(channel_dir, params, words):
    md = model_description(channel_dir)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    messages = []
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks

    def logger(env, name, status, category, message):
        messages.append(message.decode())
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(channel_dir), modelIdentifier="NetworkChannel",
                    instanceName="bad")
    fmu.instantiate(callbacks=cb)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in params.items():
        getattr(fmu, f"set{types[name]}")([vr[name]], [value])
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    fmu.freeInstance()
    assert any(words in m for m in messages), messages
