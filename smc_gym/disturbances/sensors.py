"""Measurement models: quantization and a first-order low-pass filter (exact ZOH discretization)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from smc_gym.backend import SCALAR


def quantize(x, q: float, xp=SCALAR):
    """Encoder quantization: q * round(x / q) (q in the unit of x)."""
    if xp is SCALAR:
        return q * round(x / q)
    import numpy as np

    return q * np.round(x / q)


@dataclass(frozen=True)
class FirstOrderLowPass:
    """y_k = a y_(k-1) + (1 - a) u_k with a = exp(-wc dt): the ZOH form of wc / (s + wc)."""

    wc: float  # corner frequency (rad/s)
    dt: float  # sample period (s)

    @property
    def a(self) -> float:
        return math.exp(-self.wc * self.dt)

    def update(self, y_prev, u):
        a = self.a
        return a * y_prev + (1.0 - a) * u
