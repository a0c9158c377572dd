"""The spec reader's actuator limits (docs/method.md#actuator-limits): `_ActuatorReader`
reads the actuator section (u_max, rate_max) into an ActuatorSpec and the design keys that
depend on it, design.saturation (clip or the anti-windup auxiliary system) and
design.aux_gain.
"""

from __future__ import annotations

from typing import Any

from fogen.frontend.reader_base import _ReaderBase
from fogen.frontend.schema import SATURATION_KINDS, ActuatorSpec, _ACTUATOR_KEYS, _ACTUATOR_OPTIONAL


class _ActuatorReader(_ReaderBase):
    """actuator, and design.saturation / design.aux_gain, which need its limit."""

    def actuator(self, value: Any) -> ActuatorSpec | None:
        """actuator: {u_max, rate_max}; None when absent (an actuator that delivers any u)."""
        if value is None:
            return None
        sec = self.mapping(value, "actuator", _ACTUATOR_KEYS, _ACTUATOR_OPTIONAL)
        u_max = self.positive(sec["u_max"], "actuator.u_max", "the actuator limit u_max")
        rate = (self.positive(sec["rate_max"], "actuator.rate_max", "the rate limit rate_max")
                if "rate_max" in sec else None)
        return ActuatorSpec(u_max=u_max, rate_max=rate)

    def saturation(self, design: dict[str, Any], preset: str, actuator: ActuatorSpec | None) -> dict[str, Any]:
        """design.saturation and design.aux_gain (docs/method.md#actuator-limits): with actuator.u_max
        the default is auxiliary under preset: sampled, else clip; without it neither key is allowed."""
        if "saturation" in design:
            kind = self.choice(design["saturation"], "design.saturation", SATURATION_KINDS)
            if actuator is None:
                self.fail("design.saturation", f"saturation: {kind} needs the actuator's limit: give actuator.u_max")
        elif actuator is not None:
            kind = "auxiliary" if preset == "sampled" else "clip"
        else:
            kind = None
        gain = None
        if "aux_gain" in design:
            gain = self.positive(design["aux_gain"], "design.aux_gain", "the auxiliary system's gain aux_gain")
            if kind != "auxiliary":
                self.fail("design.aux_gain", "aux_gain is the gain of the anti-windup auxiliary system: it needs "
                                             "design.saturation: auxiliary (and actuator.u_max)")
        return dict(saturation=kind, aux_gain=gain)
