"""Adapter of the Hannaford-Ryu passivity observer (telecosim.models.passivity_observer) to an FMU.

Each communication step [t_n, t_n + h] is one sample n: it takes the inputs at t_n (the co-simulation
master's values), so the outputs read at t_{n+1} are those of sample n. With a variable step the sum uses
each step's h (dT = h for the designed fixed step, the paper's case).
"""
from __future__ import annotations

import math

from telecosim.fmus.fmi_python.pyunit import ParameterError, PyUnit
from telecosim.models.passivity_observer import passivity_observer, port_power

__all__ = ["PassivityObserver", "passivity_observer"]   # passivity_observer: re-exported (defined in models)


class PassivityObserver(PyUnit):
    def setup(self):
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0.0):
            raise ParameterError("tolerance", f"must be a finite energy >= 0 J, got {self.tolerance!r}")
        # Before the first sample: E_obs(-1) = 0 (no energy stored initially).
        self.power = port_power(self.force, self.velocity)
        self.energy_observed = 0.0
        self.min_energy = 0.0
        self.passive = True

    def step(self, t, h):
        self.power, self.energy_observed, self.min_energy, self.passive = passivity_observer(
            self.force, self.velocity, h, self.energy_observed, self.min_energy, self.tolerance)
