"""Optional compiled kernels (numba, the ``fast`` extra): off the default dependency list.

smc-gym runs on its pure-Python/numpy code alone. Where one control step does too much
float arithmetic for the interpreter (the USV env: 2 followers x 10 RK4 sub-steps of 1 ms,
spec usv_formation.md section 3), a kernel compiled by numba from the *same* functions
(:func:`smc_gym.dynamics.usv.deriv`, :func:`smc_gym.dynamics.integrators.rk4_array`)
takes its place when numba is installed (``pip install "smc-gym[fast]"``). Both paths give
the same floats (tests check it bit for bit), so results never depend on the choice.

``SMC_GYM_JIT`` picks the path when an env is built:

* ``auto`` (default): compiled if numba is importable, else pure Python;
* ``off``: always pure Python;
* ``on``: compiled, and an error if numba is missing.

numba is imported only when a kernel is first built (``import smc_gym`` stays light), and
kernels are cached on disk (``cache=True``), so only the first run on a machine compiles.
"""

from __future__ import annotations

import importlib.util
import os

from smc_gym.errors import ConfigError

ENV_VAR = "SMC_GYM_JIT"
MODES = ("auto", "on", "off")


def mode() -> str:
    """The requested mode from ``SMC_GYM_JIT`` (``auto`` when unset)."""
    m = os.environ.get(ENV_VAR, "auto").strip().lower() or "auto"
    if m not in MODES:
        raise ConfigError(f"{ENV_VAR}={m!r} is not one of {MODES}")
    return m


def available() -> bool:
    """Whether numba can be imported (checked without importing it)."""
    return importlib.util.find_spec("numba") is not None


def enabled() -> bool:
    """Whether envs built now use compiled kernels (see the module docstring)."""
    m = mode()
    if m == "off":
        return False
    if m == "on" and not available():
        raise ConfigError(f'{ENV_VAR}=on but numba is not installed: pip install "smc-gym[fast]"')
    return available()


def njit(fn):
    """``numba.njit(cache=True)(fn)``: compiled lazily at its first call, cached on disk."""
    import numba

    return numba.njit(cache=True)(fn)
