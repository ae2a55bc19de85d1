"""Two arithmetic backends so that one copy of every equation serves floats and batches.

Hot code (plant right-hand sides, measurement models, controllers) is written over state
*components* with plain arithmetic plus the few functions of a backend ``xp``:

* ``SCALAR``: components are Python floats; functions from :mod:`math` (fast for one env:
  numpy calls on tiny arrays cost ~1 us each, far more than the arithmetic);
* ``ARRAY``: components are numpy arrays of shape ``(N,)``, one entry per env of a batch.

``sig(x, a, xp)`` is the signed power ``sign(x) |x|^a`` with ``sign(0) = 0``, used for every
fractional power of a signed quantity (never ``x ** (p/q)``, which is NaN for x < 0).

A third backend exists only inside compiled kernels: :func:`smc_gym.jit.float_backend`,
``SCALAR`` as numba sees it (its builtins as they are, its Python functions compiled), with
which numba compiles backend-generic code as it stands (``xp.scalar`` tells the float
backends from ``ARRAY``).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np


def _sign_scalar(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _clip_scalar(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


# name -> (its SCALAR function, its ARRAY function)
_FUNCTIONS = {
    "sin": (math.sin, np.sin),
    "cos": (math.cos, np.cos),
    "tan": (math.tan, np.tan),
    "sqrt": (math.sqrt, np.sqrt),
    "exp": (math.exp, np.exp),
    "log": (math.log, np.log),
    "log1p": (math.log1p, np.log1p),
    "tanh": (math.tanh, np.tanh),
    "atan2": (math.atan2, np.arctan2),
    "abs": (abs, np.abs),
    "sign": (_sign_scalar, np.sign),
    "clip": (_clip_scalar, np.clip),
    "minimum": (min, np.minimum),
    "maximum": (max, np.maximum),
}

SCALAR = SimpleNamespace(name="scalar", scalar=True, **{k: f for k, (f, _) in _FUNCTIONS.items()})
ARRAY = SimpleNamespace(name="array", scalar=False, **{k: f for k, (_, f) in _FUNCTIONS.items()})


def sig(x, a: float, xp=SCALAR):
    """Signed power ``sign(x) * |x|**a`` (sign(0) = 0); ``a = 0`` gives ``sign(x)``.

    On floats the sign is taken by branching instead of multiplying by +-1.0: the same
    value bit for bit (negation and multiplication by 1.0 are exact), a NaN stays NaN, and
    it costs a third of the generic form (it runs up to a dozen times per control step).
    """
    if xp.scalar:  # a flag, not ``xp is SCALAR``: numba compiles this with a compiled float backend
        if a == 0.0:
            return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else x * 0.0)
        if x > 0.0:
            return x**a
        if x < 0.0:
            return -((-x) ** a)
        return x * 0.0  # 0 (sign(0) = 0), or NaN
    if a == 0.0:
        return xp.sign(x)
    return xp.sign(x) * xp.abs(x) ** a
