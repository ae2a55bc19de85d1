"""Measurement (sensor) models shared by the plants: encoder quantization (:func:`quantize`).

The plants' disturbances are part of their equations (fused into the right-hand sides in
:mod:`smc_gym.dynamics`, evaluated at every RK4 stage); their sensor filters are written in the
envs' sensor hooks.
"""

from smc_gym.disturbances.sensors import quantize

__all__ = ["quantize"]
