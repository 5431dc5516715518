"""telecosim.models.passivity_observer: the Hannaford-Ryu observer sees a passive port as passive and an active one as
active, sums dT f.v, and its vectorized form equals its recursion."""

import numpy as np
import pytest

from telecosim.models.passivity_observer import observed_energy, passivity_observer, port_power

DT = 1e-3


def run(force_of, n=2000, seed=0, tolerance=1e-9):
    """The recursion over n samples of random port velocities, f = force_of(v); (E_obs, E_min, passive)."""
    rng = np.random.default_rng(seed)
    E = E_min = 0.0
    out = []
    for _ in range(n):
        v = rng.normal(size=4)
        power, E, E_min, passive = passivity_observer(force_of(v), v, DT, E, E_min, tolerance)
        out.append((E, E_min, passive))
    return np.array(out)


def test_a_damper_is_passive_and_a_negative_damper_is_not():
    B = np.diag([2.0, 0.5, 1.0, 3.0])
    passive = run(lambda v: B @ v)                 # f.v = v^T B v > 0: energy only flows in
    assert np.all(np.diff(passive[:, 0]) > 0) and passive[0, 0] > 0
    assert np.all(passive[:, 1] == 0.0) and passive[:, 2].all()
    active = run(lambda v: -B @ v)                 # the same port with the sign flipped generates energy
    assert np.all(np.diff(active[:, 0]) < 0) and active[0, 0] < 0
    np.testing.assert_array_equal(active[:, 1], active[:, 0])     # E_min follows E_obs down
    assert not active[:, 2].any()
    np.testing.assert_allclose(active[:, 0], -passive[:, 0], rtol=1e-12)


def test_energy_is_dT_times_the_summed_power():
    f, v = np.ones(4), np.full(4, 2.0)
    assert port_power(f, v) == 8.0
    assert passivity_observer(f, v, 0.5, 1.0, 0.0, 1e-9) == (8.0, 5.0, 0.0, True)
    E = 0.0
    for _ in range(1000):
        _, E, _, _ = passivity_observer(f, v, DT, E, 0.0, 1e-9)
    assert E == pytest.approx(1000 * DT * 8.0, rel=1e-12)
    # the tolerance: a tiny negative energy still counts as passive, a larger one does not
    assert passivity_observer(f, -v, 1e-12, 0.0, 0.0, 1e-9)[3]
    assert not passivity_observer(f, -v, 1e-6, 0.0, 0.0, 1e-9)[3]


def test_vectorized_form_equals_the_recursion():
    rng = np.random.default_rng(1)
    f, v = rng.normal(size=(500, 4)), rng.normal(size=(500, 4))
    E = observed_energy(f, v, DT)
    assert E.shape == (500,) and E[0] == 0.0
    rec, e = [0.0], 0.0
    for k in range(499):
        _, e, _, _ = passivity_observer(f[k], v[k], DT, e, 0.0, 0.0)
        rec.append(e)               # read one step later: E[n] sums the samples k < n
    np.testing.assert_allclose(E, rec, rtol=0, atol=1e-12)
