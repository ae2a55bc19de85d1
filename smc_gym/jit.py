"""Optional compiled kernels (numba, the ``fast`` extra): off the default dependency list.

smc-gym runs on its pure-Python/numpy code alone. Where one control step does too much float
arithmetic for the interpreter, numba compiles the *same* Python functions, and the compiled
path takes their place when numba is installed (``pip install "smc-gym[fast]"``):

* the USV env's integration (2 followers x 10 RK4 sub-steps of 1 ms,
  docs/usv.md#integration): :mod:`smc_gym.dynamics.usv_kernel` compiles
  :func:`smc_gym.dynamics.usv.deriv` with :func:`smc_gym.dynamics.integrators.make_rk4_array`;
* the hover env's integration: :mod:`smc_gym.dynamics.hover_kernel` compiles
  :func:`smc_gym.dynamics.hover.plant_deriv` the same way;
* the native vector envs' integration of the QTR and cart-pole plants (one compiled loop over
  the batch instead of ~30 numpy calls per RK4 stage): :mod:`smc_gym.dynamics.qtr_kernel`,
  :mod:`smc_gym.dynamics.cartpole_kernel`, and the hover one's in ``hover_kernel``; the single
  QTR env runs the same batch kernel on one row, fused with its info's composite disturbance
  (``qtr_kernel.Stepper``);
* the scripted laws that declare a ``kernel_law`` (ASOFNTSMC/ASONTSMC, MSTW/STW, the QTR
  LFNTSM/FNTSM schemes), on one env and on a batch: :mod:`agents.compiled`.

Both paths give the same floats (tests check it bit for bit), so results never depend on the
choice. Backend-generic code compiles as it stands: :func:`compiled_copies` copies functions
with their calls resolved to compiled copies, and :func:`float_backend` is ``backend.SCALAR``
compiled, passed as ``xp``.

``SMC_GYM_JIT`` picks the path when an env or policy is built:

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
import importlib
import importlib.util
import os
from pathlib import Path
from types import FunctionType, ModuleType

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
# every source a kernel compiles or inlines (smc_gym.dynamics.usv_kernel, agents.compiled with the
# laws and helpers it compiles), relative to the folder holding the smc_gym and agents packages
KERNEL_SOURCES = ("smc_gym/jit.py", "smc_gym/backend.py", "smc_gym/dynamics/*.py", "agents/*.py", "agents/usv/*.py",
                  "agents/hover/*.py", "agents/qtr/*.py")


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
    files = [f for pat in KERNEL_SOURCES for f in PACKAGE.parent.glob(pat)]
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


def compiled_copies(funcs, env: dict | None = None) -> dict:
    """Compile plain-Python functions as they stand: ``{name: compiled function}``.

    Each function is copied (same code) with its own globals overlaid by ``env`` and by the
    compiled copies, so calls between the given functions, and to names that ``env`` maps
    (a module of compiled copies, :func:`float_backend`, ...), stay compiled; numba reads
    those globals when it first compiles. The originals are untouched and stay the one copy
    of their equations.
    """
    env = dict(env or {})
    out, spaces = {}, []
    for f in funcs:
        g = dict(f.__globals__)
        spaces.append(g)
        out[f.__name__] = njit(FunctionType(f.__code__, g, f.__name__, f.__defaults__, f.__closure__))
    for g in spaces:
        g.update(env)
        g.update(out)
    return out


def renamed(fn, name: str, env: dict | None = None):
    """A copy of ``fn`` (same code and closure; its globals overlaid by ``env``) under another
    name: numba caches a kernel by its function's name and source line, so two kernels made
    from the same code (one closure factory, or one function with other globals) need names
    of their own."""
    code = fn.__code__.replace(co_name=name, co_qualname=name)
    return FunctionType(code, {**fn.__globals__, **(env or {})}, name, fn.__defaults__, fn.__closure__)


def compiled_module(module, names, env: dict | None = None) -> ModuleType:
    """A module holding :func:`compiled_copies` of ``module``'s functions ``names``, for code
    that calls them as ``module.name(...)`` (numba resolves a module's attributes)."""
    mod = ModuleType(module.__name__ + "[compiled]")
    for name, fn in compiled_copies([getattr(module, n) for n in names], env).items():
        setattr(mod, name, fn)
    return mod


@functools.cache
def float_backend() -> ModuleType:
    """backend.SCALAR compiled: a module with its names (``xp.sin``, ``xp.clip``, ...,
    ``xp.scalar`` True), passed as ``xp`` by compiled callers. SCALAR's builtins (math's
    functions, abs, min, max) are numba's own already; its Python functions (``_sign_scalar``,
    ``_clip_scalar``) are compiled as they stand.

    A module, not a tuple: numba resolves a module's attributes when it compiles, so a kernel
    that passes it on stays cacheable (a tuple of compiled functions would be a run-time
    value holding Python objects, which numba neither caches nor types quickly).
    """
    from smc_gym import backend

    fns = {k: v for k, v in vars(backend.SCALAR).items() if k not in ("name", "scalar")}
    compiled = compiled_copies([f for f in fns.values() if isinstance(f, FunctionType)])
    mod = ModuleType("smc_gym.jit.float_backend")
    mod.scalar = True
    for k, f in fns.items():
        setattr(mod, k, compiled.get(f.__name__, f) if isinstance(f, FunctionType) else f)
    return mod


ROWS = None  # bound per plant in the compiled copies of _advance_batch (batch_rk4)


def _advance_batch(t, X, U, dt, n_sub, q):
    """``ROWS`` through a plain function, which numba's disk cache serves (see
    :func:`smc_gym.dynamics.integrators.make_rk4_array`)."""
    return ROWS(t, X, U, dt, n_sub, q)


def batch_rk4(f_batch, name: str):
    """``advance(t (N,), X (N, n_state), U (N, n_u), dt, n_sub, q) -> X'``: the RK4 of
    :func:`~smc_gym.dynamics.integrators.make_rk4_array` over the rows of a plant's batch
    derivative ``f_batch(t, X, U, q)`` (a module-level function of the plant's kernel module),
    compiled under names of its own (``name``: numba caches by function name, and every plant
    compiles the same closure code)."""
    from smc_gym.dynamics.integrators import make_rk4_array

    rows = njit(renamed(make_rk4_array(njit(f_batch)), f"{name}_rk4_batch_rows"))
    return njit(renamed(_advance_batch, f"{name}_advance_batch", {"ROWS": rows}))


class BatchStepper:
    """``step(t0, X, u) -> X'`` of a native vector env (``_make_batch_stepper``): X the
    (n_state, n) component-first states, t0 a float or (n,) times (s), u the plant input's
    ``n_u`` components (floats or (n,) arrays); runs ``advance_batch`` of the kernel module
    named ``module`` (:func:`batch_rk4`) with the packed constants ``qc``.

    An object holding the module's name, not a compiled function, so that an env holding it
    pickles; the compiled kernel is a module global, found again on loading."""

    __slots__ = ("module", "qc", "n", "n_u", "dt", "n_sub")

    def __init__(self, module: str, qc, n: int, n_u: int, dt: float, n_sub: int) -> None:
        self.module, self.qc, self.n, self.n_u, self.dt, self.n_sub = module, qc, n, n_u, dt, n_sub

    def step(self, t0, X, u):
        import numpy as np

        n = self.n
        T = np.broadcast_to(np.asarray(t0, dtype=np.float64), (n,)).copy()
        U = np.empty((n, self.n_u))
        for k in range(self.n_u):
            U[:, k] = u[k]
        advance = importlib.import_module(self.module).advance_batch
        return advance(T, np.ascontiguousarray(X.T), U, self.dt, self.n_sub, self.qc).T
