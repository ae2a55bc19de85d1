"""Compiled scripted laws (numba): a controller's own pure law function, compiled as it stands.

Imported only when :func:`smc_gym.jit.enabled`: :meth:`agents.base.ComponentPolicy.compiled`
calls :func:`make_act` for a policy that drives one env and :func:`make_batch_act` for one that
drives a batch (through :meth:`~agents.base.ComponentPolicy.batch_kernel`), the two generic
compile hooks, which receive the law function the policy's class declares. Kernels exist only
where they pay, declared on the class that owns the law (ASOFNTSMC/ASONTSMC, HoverSTWPolicy for
MSTW/STW, the QTR schemes LFNTSMESO/FNTSMESO), with three pieces:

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
in ``tests/test_jit.py``; on a batch, row i gets the single-env law's floats, and the numpy
batch path's except where numpy computes a power differently, ``tests/test_batched_kernels.py``).
This module imports nothing of agents (``tests/test_import_layers.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smc_gym import jit

LAW = XP = GAINS = MODEL = None  # bound per law in the compiled copies of _act and _act_batch (_compiled)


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


def _act_batch(O, S, gains, model, rest):
    """(U (N, m), S' (n_state, N)): ``LAW`` (as in :func:`_act`) on each row of the
    observations O (N, n_obs) and the component-first states S (n_state, N)."""
    n, ns = O.shape[0], S.shape[0]
    g, m = GAINS(*gains), MODEL(*model)
    ST = np.ascontiguousarray(S.T)  # env i's states contiguous: the same row type as one env's
    u, s = LAW(O[0], ST[0], g, m, *rest, XP)  # row 0 first: its length sizes U
    U = np.empty((n, len(u)))
    S2 = np.empty((ns, n))
    for i in range(n):
        if i > 0:
            u, s = LAW(O[i], ST[i], g, m, *rest, XP)
        for c in range(len(u)):
            U[i, c] = u[c]
        for k in range(ns):
            S2[k, i] = s[k]
    return U, S2


_KERNELS: dict = {}
_LAWS: dict = {}


def _compiled(driver, prefix: str, law, env: dict, gains_cls, model_cls):
    """``driver`` (:func:`_act` or :func:`_act_batch`) compiled for one law function and its two
    namedtuple classes, with ``env`` (once per process; the law's compiled copy is shared by
    both drivers).

    numba caches a kernel on disk by its function's name and argument types, so each law
    gets its own copy of the driver named after the law and the classes (two laws with
    alike arguments must not share a cache entry).
    """
    key = (law, gains_cls, model_cls)
    kernel = _KERNELS.get((driver, *key))
    if kernel is None:
        law_c = _LAWS.get(key)
        if law_c is None:
            law_c = _LAWS[key] = jit.compiled_copies([law], env)[law.__name__]
        name = f"{prefix}_{law.__module__.replace('.', '_')}_{law.__name__}_{gains_cls.__name__}_{model_cls.__name__}"
        bound = {"LAW": law_c, "XP": jit.float_backend(), "GAINS": gains_cls, "MODEL": model_cls}
        kernel = _KERNELS[(driver, *key)] = jit.njit(jit.renamed(driver, name, bound))
    return kernel


def compiled_act(law, env: dict, gains_cls, model_cls):
    """``act(o, st, gains, model, rest) -> (u, st')`` for one law function and its two
    namedtuple classes, compiled with ``env`` (once per process, see :func:`_compiled`)."""
    return _compiled(_act, "act", law, env, gains_cls, model_cls)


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
    """``act(obs, state) -> (u, state')`` running ``policy.kernel_law`` compiled (one env)."""
    gains, model, rest = policy.kernel_args()
    law = compiled_act(type(policy).kernel_law, policy.kernel_env(), type(gains), type(model))
    gains, model, rest = tuple(gains), tuple(model), tuple(rest)

    def act(obs, state):
        o = np.ascontiguousarray(obs, dtype=np.float64)
        st = state if type(state) is np.ndarray else np.array(state, dtype=np.float64)
        return law(o, st, gains, model, rest)

    return act


def make_batch_act(policy):
    """``act(obs (N, n_obs), state) -> (u (N, m), state')`` running a batched policy's
    ``kernel_law`` compiled on every row; ``state`` is the policy's list of components of
    shape (N,), and so is ``state'`` (so ``reset(indices)`` and the read-outs work unchanged)."""
    if policy.num_envs is None:
        raise TypeError(f"make_batch_act needs a policy over a batch of envs (num_envs set), got {policy.name!r} on one env")
    gains, model, rest = policy.kernel_args()
    law = _compiled(_act_batch, "batch", type(policy).kernel_law, policy.kernel_env(), type(gains), type(model))
    gains, model, rest = tuple(gains), tuple(model), tuple(rest)

    def act(obs, state):
        U, S2 = law(np.ascontiguousarray(obs, dtype=np.float64), np.array(state, dtype=np.float64), gains, model, rest)
        return U, list(S2)

    return act
