"""Time-domain passivity observer (PO) of a 4-DOF port.

B. Hannaford and J.-H. Ryu, "Time-domain passivity control of haptic
interfaces", IEEE Trans. Robotics and Automation 18(1), 2002. A one-port with
zero initial stored energy is passive iff the energy flowing into it stays
non-negative; sampled with period dT, the PO computes

    E_obs(n) = dT * sum_{k=0}^{n} f(k) . v(k)

with f, v the power-conjugate force and velocity at the port. Each
communication step [t_n, t_n + h] is one sample n: it takes the inputs at t_n
(the co-simulation master's values), so the outputs read at t_{n+1} are those
of sample n. With a variable step the sum uses each step's h (dT = h for the
designed fixed step, the paper's case).
"""
from __future__ import annotations

import math

import numpy as np

from fmus.pyunit import ParameterError, PyUnit


def passivity_observer(force: np.ndarray, velocity: np.ndarray, dT: float,
                       E_prev: float, E_min_prev: float, tolerance: float):
    """One sample n of the PO: ``E_obs(n) = E_obs(n-1) + dT * f(n).v(n)``.

    Returns ``(power, E_obs, E_min, passive)``: the power f(n).v(n), the
    observed energy, its running minimum ``min(E_min_prev, E_obs(n))`` and
    ``E_obs(n) >= -tolerance``.
    """
    power = float(np.dot(force, velocity))      # f(n) . v(n)
    E_obs = E_prev + dT * power                 # dT * sum_{k<=n} f(k) . v(k)
    E_min = min(E_min_prev, E_obs)
    return power, E_obs, E_min, E_obs >= -tolerance


class PassivityObserver(PyUnit):
    def setup(self):
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0.0):
            raise ParameterError("tolerance", f"must be a finite energy >= 0 J, got {self.tolerance!r}")
        # Before the first sample: E_obs(-1) = 0 (no energy stored initially).
        self.power = float(np.dot(self.force, self.velocity))
        self.energy_observed = 0.0
        self.min_energy = 0.0
        self.passive = True

    def step(self, t, h):
        self.power, self.energy_observed, self.min_energy, self.passive = passivity_observer(
            self.force, self.velocity, h, self.energy_observed, self.min_energy, self.tolerance)
