"""Compiled scripted laws (numba): a controller's own pure law function, compiled as it stands.

Imported only when :func:`smc_gym.jit.enabled` and a policy drives one env (not a batch):
:meth:`agents.base.ComponentPolicy.compiled` calls :func:`make_act`, the one generic compile
hook, which receives the law function the policy's class declares. Kernels exist only where
they pay, declared on the class that owns the law (ASOFNTSMC/ASONTSMC, HoverSTWPolicy for
MSTW/STW), with three pieces:

* ``kernel_law``: a module-level pure function ``law(o, st, gains, model, *rest, xp) ->
  (u, st')`` over components, which its Python ``law`` method also calls (the one copy of
  the equations);
* ``kernel_env()``: what that function's globals must see compiled (e.g. a module of
  compiled copies of the plant's helpers, made with :func:`smc_gym.jit.compiled_module`);
  the owning class builds it from its plant's compiled pieces (``agents.<plant>.kernel``,
  imported by that class on first use; a kernel module imports only downward, never a
  controller module, and a base that owns no law, :class:`~agents.base.ComponentPolicy` or
  :class:`~agents.usv.common.USVPolicy`, never imports a kernel module);
* ``kernel_args()``: ``(gains, model, rest)``, the gains and the nominal model as
  namedtuples (:func:`as_tuple`; numba reads no dataclass) and the other arguments.

:func:`smc_gym.jit.float_backend` is passed as ``xp``. Same floats as the Python law (tests
in ``tests/test_jit.py``). This module imports nothing of agents (``tests/test_import_layers.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smc_gym import jit

LAW = XP = GAINS = MODEL = None  # bound per law in the compiled copies of _act (compiled_act)


def _act(o, st, gains, model, rest):
    """(u, next states) as float arrays: ``LAW(o, st, GAINS(*gains), MODEL(*model), *rest, XP)``.

    The namedtuples are rebuilt here from plain tuples: numba types a plain tuple argument in
    C but a namedtuple in Python, which costs microseconds per call.
    """
    u, s = LAW(o, st, GAINS(*gains), MODEL(*model), *rest, XP)
    U = np.empty(len(u))
    for c in range(len(u)):
        U[c] = u[c]
    S = np.empty(len(s))
    for k in range(len(s)):
        S[k] = s[k]
    return U, S


_ACTS: dict = {}


def compiled_act(law, env: dict, gains_cls, model_cls):
    """``act(o, st, gains, model, rest) -> (u, st')`` for one law function and its two
    namedtuple classes, compiled with ``env`` (once per process).

    numba caches a kernel on disk by its function's name and argument types, so each law
    gets its own copy of :func:`_act` named after the law and the classes (two laws with
    alike arguments must not share a cache entry).
    """
    key = (law, gains_cls, model_cls)
    act = _ACTS.get(key)
    if act is None:
        law_c = jit.compiled_copies([law], env)[law.__name__]
        name = f"act_{law.__module__.replace('.', '_')}_{law.__name__}_{gains_cls.__name__}_{model_cls.__name__}"
        bound = {"LAW": law_c, "XP": jit.float_backend(), "GAINS": gains_cls, "MODEL": model_cls}
        act = _ACTS[key] = jit.njit(jit.renamed(_act, name, bound))
    return act


def as_tuple(cls, obj, **extra):
    """The fields of namedtuple class ``cls`` read from ``obj`` (or ``extra``), tuples of
    numbers as float tuples (one compiled signature whatever numbers a user passed).

    numba types a namedtuple by its class and pickles the class by name into its on-disk
    cache index: ``cls`` must be made at import of a module (before any cache is read).
    """
    values = {}
    for name in cls._fields:
        v = extra[name] if name in extra else getattr(obj, name)
        values[name] = tuple(float(x) for x in v) if isinstance(v, tuple) else v
    return cls(**values)


def dataclass_fields(cls, *more: str) -> list[str]:
    """A dataclass's field names (and ``more``), for the namedtuple that carries it."""
    return [f.name for f in dataclasses.fields(cls)] + list(more)


def make_act(policy):
    """``act(obs, state) -> (u, state')`` running ``policy.kernel_law`` compiled."""
    gains, model, rest = policy.kernel_args()
    law = compiled_act(type(policy).kernel_law, policy.kernel_env(), type(gains), type(model))
    gains, model, rest = tuple(gains), tuple(model), tuple(rest)

    def act(obs, state):
        o = np.ascontiguousarray(obs, dtype=np.float64)
        st = state if type(state) is np.ndarray else np.array(state, dtype=np.float64)
        return law(o, st, gains, model, rest)

    return act
