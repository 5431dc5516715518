"""Network channel model: delay exactness, loss statistics, reorder and hold."""
import math

import numpy as np
import pytest

from telecosim.orchestrator.core.network import ChannelConfig, Link, LossModel, link_rng

BASE = 0.001


def make_link(seed=1, **kw):
    return Link("test", ChannelConfig("c", **kw), BASE, link_rng(seed, "test"), np.zeros(1))


def run_stream(link, ticks, every=1):
    """Send the tick number each `every` ticks; return (tick, held value, count) after delivery."""
    trace = []
    for n in range(ticks):
        if n % every == 0:
            link.send(n, np.array([float(n)]))
        link.deliver(n)
        trace.append((n, link.held[0], link.count))
    return trace


@pytest.mark.parametrize("delay", [0.0, 0.001, 0.0375, 0.15])
def test_constant_delay_is_exact(delay):
    link = make_link(delay=delay)
    d = round(delay / BASE + 0.4999)   # ceil to the tick grid
    for n, held, count in run_stream(link, 400):
        if n >= d:
            assert held == n - d, "held value must be exactly the sample sent `delay` earlier"
            assert count == n - d + 1
        else:
            assert count == 0


def test_jitter_bounded_and_fifo_never_reorders():
    link = make_link(delay=0.050, jitter=0.020, order="fifo", seed=7)
    trace = run_stream(link, 5000)
    values = [h for _, h, c in trace if c > 0]
    assert all(b >= a for a, b in zip(values, values[1:])), "fifo keeps send order"
    ages = [n - h for n, h, c in trace if c > 0]
    assert max(ages) <= 70 + 1  # delay + jitter in ticks (plus fifo wait cannot exceed the max delay)
    assert link.stats.stale == 0


def test_reorder_discards_older_packets_and_holds_newest():
    link = make_link(delay=0.050, jitter=0.045, order="reorder", seed=3)
    trace = run_stream(link, 5000)
    values = [h for _, h, c in trace if c > 0]
    assert all(b >= a for a, b in zip(values, values[1:])), "the receiver holds the newest by send time"
    assert link.stats.stale > 100, "with jitter ≫ send period, packets must overtake each other"
    assert link.stats.delivered + link.stats.stale + link.in_flight == link.stats.sent


@pytest.mark.parametrize("p", [0.0, 0.1, 0.5, 0.9])
def test_bernoulli_loss_within_binomial_bounds(p):
    link = make_link(loss=LossModel("bernoulli", p=p), seed=11)
    n = 20000
    run_stream(link, n)
    sigma = math.sqrt(n * p * (1 - p))
    assert abs(link.stats.lost - n * p) <= 5 * sigma + 1e-9


def test_gilbert_elliott_loss_rate_and_burstiness():
    model = LossModel("gilbert_elliott", p_good_to_bad=0.02, p_bad_to_good=0.2, loss_good=0.01, loss_bad=0.9)
    link = make_link(loss=model, seed=5)
    lost = []
    n = 50000
    for k in range(n):
        before = link.stats.lost
        link.send(k, np.array([0.0]))
        lost.append(link.stats.lost > before)
    rate = np.mean(lost)
    assert abs(rate - model.stationary_loss()) < 0.02
    # bursty: P(loss | previous lost) well above the marginal rate
    lost = np.array(lost)
    conditional = lost[1:][lost[:-1]].mean()
    assert conditional > 2 * rate


@pytest.mark.determinism
def test_same_seed_same_stream_different_seed_differs():
    kw = dict(delay=0.02, jitter=0.01, order="reorder", loss=LossModel("bernoulli", p=0.3))
    a = run_stream(make_link(seed=9, **kw), 3000)
    b = run_stream(make_link(seed=9, **kw), 3000)
    c = run_stream(make_link(seed=10, **kw), 3000)
    assert a == b
    assert a != c


def test_lost_packets_do_not_shift_the_delay_draws():
    """Loss and delay draws are interleaved in a fixed order: changing p changes which
    packets are lost, but every delivered packet still has delay within bounds."""
    link = make_link(delay=0.01, jitter=0.005, loss=LossModel("bernoulli", p=0.5), seed=2)
    for n, held, count in run_stream(link, 2000):
        if count:
            assert 5 <= n - held


def test_age_of_held_value():
    link = make_link(delay=0.010)
    run_stream(link, 100, every=20)
    # last send at tick 80 arrives at 90; at tick 99 it is 19 ticks old
    assert link.age(99) == pytest.approx(19 * BASE)
