"""Compiled scripted laws (numba): a controller's own pure law function, compiled as it stands.

Imported only when :func:`smc_gym.jit.enabled`: :meth:`agents.base.ComponentPolicy.compiled`
calls :func:`make_act` for a policy that drives one env and :func:`make_batch_act` for one that
drives a batch (through :meth:`~agents.base.ComponentPolicy.batch_kernel`), the two generic
compile hooks, which receive the law function the policy's class declares. Kernels exist only
where they pay, declared on the class that owns the law (ASOFNTSMC/ASONTSMC, HoverSTWPolicy for
MSTW/STW, the QTR schemes LFNTSMESO/FNTSMESO), with these pieces:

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
  namedtuples (:func:`as_tuple`; numba reads no dataclass) and the other arguments;
* optionally ``kernel_pack(gains, model, rest)``: the same numbers in one float array and the
  plant's driver that reads them back (:func:`make_act`; the QTR and hover plants' kernel
  modules), since numba reads one array argument faster than tuples of floats.

On one env the compiled law writes the control into a new array and the next states into
the policy's own state array, in place (:func:`make_act`, :func:`store`): per step the Python
around the compiled call is one ``np.empty`` and the call.

:func:`smc_gym.jit.float_backend` is passed as ``xp``. Same floats as the Python law (tests
in ``tests/test_jit.py``; on a batch, row i gets the single-env law's floats, and the numpy
batch path's except where numpy computes a power differently, ``tests/test_batched_kernels.py``).
This module imports nothing of agents (``tests/test_import_layers.py``).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from smc_gym import jit

LAW = XP = GAINS = MODEL = None  # bound per law in the compiled copies of _act and _act_batch (_compiled)


def _act(o, st, U, gains, model, rest):
    """``LAW(o, st, GAINS(*gains), MODEL(*model), *rest, XP)`` written into float arrays
    (:func:`store`); returns ``len(u)``.

    The namedtuples are rebuilt here from plain tuples: numba types a plain tuple argument in
    C but a namedtuple in Python, which costs microseconds per call.
    """
    u, s = LAW(o, st, GAINS(*gains), MODEL(*model), *rest, XP)
    return store(u, s, U, st)


def store(u, s, U, st):
    """The tail of a single-env driver (:func:`_act`, a plant's packed driver): the control
    ``u`` into ``U`` and the next states ``s`` into ``st`` (in place); returns ``len(u)``.

    Nothing is written when ``U`` has another length than the control (the caller sizes it
    at its first call from the returned length). Writing into the caller's arrays spares
    boxing two new arrays per call (~1 us). Compiled inline into its caller
    (:func:`_compiled` binds it as ``store``).
    """
    if len(u) != U.shape[0]:
        return len(u)
    if len(s) != st.shape[0]:
        raise ValueError("agents.compiled: the law returned a next state of another length than its state")
    for c in range(len(u)):
        U[c] = u[c]
    for k in range(len(s)):
        st[k] = s[k]
    return len(u)


@functools.cache
def _inline_store():
    """:func:`store` for numba, inlined into each caller at compile time (no kernel of its own)."""
    import numba

    return numba.njit(inline="always")(store)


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


def _compiled(driver, prefix: str, law, env: dict, gains_cls, model_cls, bind: dict | None = None):
    """``driver`` (:func:`_act`, :func:`_act_batch`, or a plant's packed driver) compiled for one
    law function and its two namedtuple classes, with ``env`` (once per process; the law's
    compiled copy is shared by all drivers); ``bind``: more globals of the driver, fixed by
    the law and its classes (e.g. the lengths of a packing).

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
        bound = {"LAW": law_c, "XP": jit.float_backend(), "GAINS": gains_cls, "MODEL": model_cls,
                 "store": _inline_store(), **(bind or {})}
        kernel = _KERNELS[(driver, *key)] = jit.njit(jit.renamed(driver, name, bound))
    return kernel


def compiled_act(law, env: dict, gains_cls, model_cls):
    """``act(o, st, U, gains, model, rest) -> len(u)`` (:func:`_act`: the control written into
    ``U``, the next states into ``st``) for one law function and its two namedtuple classes,
    compiled with ``env`` (once per process, see :func:`_compiled`)."""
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
    """``act(obs, state) -> (u, state')`` running ``policy.kernel_law`` compiled (one env).

    ``u`` is a new float array per call. ``state'`` is a float array this function made: the
    next call given it back updates it in place (the policy's own ``state``: no copy per
    step; copy it to keep a snapshot), while any other ``state`` (a list after ``reset``, a
    caller's array) is copied first and never written.

    The gains, model and other arguments go in as plain tuples (:func:`_act`), or, if the
    policy's ``kernel_pack(gains, model, rest)`` gives ``(driver, P, bind)``, as one float
    array ``P`` that its plant's ``driver(o, st, U, P)`` (:func:`_act` with the arguments
    read from ``P``, compiled by :func:`_compiled` with ``bind``) turns back into them: numba
    reads an array argument in ~0.05 us, a tuple of n floats in ~0.02 n us.
    """
    gains, model, rest = policy.kernel_args()
    law_fn, env = type(policy).kernel_law, policy.kernel_env()
    law = compiled_act(law_fn, env, type(gains), type(model))
    pack = getattr(policy, "kernel_pack", None)
    pack = pack(gains, model, rest) if pack is not None else None
    if pack is None:
        args = (tuple(gains), tuple(model), tuple(rest))
    else:
        driver, P, bind = pack
        law = _compiled(driver, "packed", law_fn, env, type(gains), type(model), bind)
        args = (np.ascontiguousarray(P, dtype=np.float64),)
    empty, asc, f64 = np.empty, np.ascontiguousarray, np.float64
    mine = [None, 0]  # the state array made here last, the control's length (0: not known yet)

    def act(obs, state):
        o = asc(obs, dtype=f64)
        if state is not mine[0]:
            state = mine[0] = np.array(state, dtype=f64)
        u = empty(mine[1])
        n = law(o, state, u, *args)
        if n != mine[1]:  # the first call: nothing written, the control's length learnt
            mine[1] = n
            u = empty(n)
            law(o, state, u, *args)
        return u, state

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
