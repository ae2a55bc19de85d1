"""Measurement models: encoder quantization."""

from __future__ import annotations

from smc_gym.backend import SCALAR


def quantize(x, q: float, xp=SCALAR):
    """Encoder quantization: q * round(x / q) (q in the unit of x)."""
    if xp is SCALAR:
        return q * round(x / q)
    import numpy as np

    return q * np.round(x / q)
