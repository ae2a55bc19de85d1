"""Optional compiled kernels (numba, the ``fast`` extra): off the default dependency list.

smc-gym runs on its pure-Python/numpy code alone. Where one control step does too much
float arithmetic for the interpreter (the USV env: 2 followers x 10 RK4 sub-steps of 1 ms,
spec usv_formation.md section 3), a kernel compiled by numba from the *same* functions
(:func:`smc_gym.dynamics.usv.deriv`, :func:`smc_gym.dynamics.integrators.make_rk4_array`)
takes its place when numba is installed (``pip install "smc-gym[fast]"``). Both paths give
the same floats (tests check it bit for bit), so results never depend on the choice.

``SMC_GYM_JIT`` picks the path when an env is built:

* ``auto`` (default): compiled if numba is importable, else pure Python;
* ``off``: always pure Python;
* ``on``: compiled, and an error if numba is missing.

numba is imported only when a kernel is first built (``import smc_gym`` stays light), and
kernels are cached on disk (``cache=True``), so only the first run on a machine compiles. numba
checks a cached kernel against its own source file only, while a kernel inlines the functions it
calls from other files (the plant's equations): so the cache lives in a folder named by a hash
of every source the kernels compile (:func:`cache_dir`), and editing an equation recompiles.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
from pathlib import Path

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


PACKAGE = Path(__file__).resolve().parent
# every source a kernel compiles or inlines (smc_gym.dynamics.usv_kernel and what it calls)
KERNEL_SOURCES = ("jit.py", "dynamics/*.py")


def sources_hash(paths) -> str:
    """A short hash of the files' names and contents (order-independent)."""
    h = hashlib.sha256()
    for f in sorted(Path(p) for p in paths):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


@functools.cache
def cache_dir() -> str:
    """numba's cache folder for smc-gym's kernels: ``$NUMBA_CACHE_DIR`` (or the user cache,
    ``$XDG_CACHE_HOME`` or ``~/.cache``) / smc_gym / a hash of :data:`KERNEL_SOURCES`."""
    files = [f for pat in KERNEL_SOURCES for f in PACKAGE.glob(pat)]
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "numba")
    return os.path.join(base, "smc_gym", sources_hash(files))


def njit(fn):
    """``numba.njit(cache=True)(fn)``: compiled lazily at its first call, cached on disk in
    :func:`cache_dir` (numba picks the cache folder when the dispatcher is made)."""
    import numba
    from numba.core import config

    old = config.CACHE_DIR
    config.CACHE_DIR = cache_dir()
    try:
        return numba.njit(cache=True)(fn)
    finally:
        config.CACHE_DIR = old
