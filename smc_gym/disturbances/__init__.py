"""Disturbance, noise and filter models: seeded, composable data evaluated inside RK4 stages.

Every model names where it enters (``entry``: "torque", "acceleration", "force",
"measurement", ...), has ``reset(rng)`` (draws its random parts, if any, from the env's one
stream) and is evaluated at ``(t, x, xp)`` over components, so it serves one env and a batch.
``make_disturbance({"type": ..., ...})`` builds one from a dict and rejects unknown keys.
"""

from smc_gym.disturbances.models import (
    DISTURBANCES,
    ConstantDisturbance,
    Disturbance,
    HalfSinePulses,
    Sinusoids,
    SumDisturbance,
    ZeroDisturbance,
    make_disturbance,
)
from smc_gym.disturbances.sensors import FirstOrderLowPass, quantize

__all__ = [
    "DISTURBANCES", "ConstantDisturbance", "Disturbance", "FirstOrderLowPass", "HalfSinePulses",
    "Sinusoids", "SumDisturbance", "ZeroDisturbance", "make_disturbance", "quantize",
]
