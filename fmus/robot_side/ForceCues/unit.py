"""Adapter of eq. (10) and the cue cost of terms (telecosim.models.cost_terms, telecosim.models.shared_control) to an FMU."""
import numpy as np

from telecosim.fmus.fmi_python.pyunit import ParameterError, PyUnit
from telecosim.models.cost_terms import TERMS, CellKinematics, build_cost
from telecosim.models.shared_control import force_cues, null_space_basis


class ForceCues(PyUnit):
    def setup(self):
        if not self.f_max > 0:
            raise ParameterError("f_max", f"must be > 0, got {self.f_max}")
        if self.cue_sign not in (-1, 0, 1):
            raise ParameterError("cue_sign", f"must be 1 (eq. 10), 0 (no cues) or -1 (opposite sign), got {self.cue_sign}")
        if len(self.H_terms) != len(TERMS):
            raise ParameterError("H_terms", f"has {len(self.H_terms)} elements, telecosim.models.cost_terms.TERMS {len(TERMS)}")
        self._cost = build_cost(self._weights(), self._term_parameters())
        self._kinematics = CellKinematics()
        self.step(0.0, 0.0)

    def _weights(self) -> dict:
        weights = {name: getattr(self, f"w_{name}") for name in TERMS}
        for name, w in weights.items():
            if not w >= 0:
                raise ParameterError(f"w_{name}", f"must be >= 0 (0: the term is off), got {w}")
        return weights

    def _term_parameters(self) -> dict:
        """Every term's parameters, checked by the term's own constructor (its error names the parameter)."""
        values = {p: getattr(self, p) for cls in TERMS.values() for p in cls.parameters}
        for name, cls in TERMS.items():
            try:
                cls(**{p: values[p] for p in cls.parameters})
            except ValueError as error:
                raise ParameterError(_named_parameter(str(error), cls.parameters), f"{name} term: {error}") from None
        return values

    def step(self, t, h):
        cfg = self._kinematics.configuration(self.q_G, self.q_C)
        cost = self._cost.evaluate(cfg)
        self.H = cost.value
        self.H_terms[:] = cost.term_values
        self.grad_H[:] = cost.gradient
        if not cost.gradient.any() or self.cue_sign == 0:   # no active term (or cues off): no cue, no Jacobian
            self.f[:] = 0.0
            self.saturated = False
            return
        f = force_cues(self.grad_H, cfg.gripper_jacobian(), null_space_basis(self.s, max(self.d, 1e-3)))
        if self.cue_sign < 0:
            f = -f
        self.saturated = bool(np.any(np.abs(f) > self.f_max))
        self.f[:] = np.clip(f, -self.f_max, self.f_max)   # the device's force limit; signs are kept


def _named_parameter(message: str, parameters) -> str:
    """The parameter a term's ValueError names first (its message starts with it), else the first one."""
    return next((p for p in parameters if message.startswith(p)), parameters[0])
