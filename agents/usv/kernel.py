"""Compiled USV follower laws (numba): a law's own Python function, compiled as it stands.

Imported only when :func:`smc_gym.jit.enabled` and a policy drives one env (not a batch).
Nothing here restates a law: :func:`smc_gym.jit.compiled_copies` compiles the law of the
policy class (``kernel_law``, e.g. :func:`agents.usv.asofntsmc.follower_law`), the
observation parsing of :mod:`agents.usv.common`, :func:`smc_gym.backend.sig` and the nominal
model of :mod:`smc_gym.dynamics.usv`, with :func:`smc_gym.jit.float_backend` as ``xp``; this
module converts the arguments (gains and vessel model to namedtuples, arrays in and out).
Same floats as the pure-Python law (``tests/test_jit.py``).
"""

from __future__ import annotations

import dataclasses
import functools
from collections import namedtuple

import numpy as np

from agents.usv import common
from agents.usv.asofntsmc import ASOFNTSMCGains
from smc_gym import backend, jit
from smc_gym.dynamics import usv as dyn

# the nominal-model helpers a law may call as dyn.<name>
DYN_HELPERS = ("rot", "rot_t", "m_mul", "minv_mul", "s_mul", "c_mul", "dbar_mul", "n_body", "jn_mul", "m_eta_mul",
               "m_eta_inv_mul", "m_eta_inv_dot_mul", "n_eta", "n_eta_dot")


LAW = XP = None  # bound per law in the compiled copies of _act (compiled_act)


def _act(o, st, g, p, dt, tmax, n_slots, j_idx):
    """(tau (3,), next states) as arrays: ``LAW`` on floats, compiled with the float backend ``XP``."""
    u, s = LAW(o, st, g, p, dt, tmax, n_slots, j_idx, XP)
    U = np.empty(3)
    for c in range(3):
        U[c] = u[c]
    S = np.empty(len(s))
    for k in range(len(s)):
        S[k] = s[k]
    return U, S


@functools.cache
def compiled_act(law):
    """``act(o, st, g, p, dt, tmax, n_slots, j_idx) -> (tau, st')`` for one law function.

    numba caches a kernel on disk by its function's name and argument types, so each law
    gets its own copy of :func:`_act` under the law's name (two laws with alike arguments
    must not share a cache entry).
    """
    dyn_c = jit.compiled_module(dyn, DYN_HELPERS)
    parts = jit.compiled_copies([common.parse, common.generalized_errors, backend.sig])
    law_c = jit.compiled_copies([law], {"dyn": dyn_c, **parts})[law.__name__]
    name = f"act_{law.__module__.rsplit('.', 1)[-1]}_{law.__name__}"
    code = _act.__code__.replace(co_name=name, co_qualname=name)
    act = type(_act)(code, {**_act.__globals__, "LAW": law_c, "XP": jit.float_backend()}, name)
    return jit.njit(act)


# Gains and vessel model as namedtuples (numba reads dataclasses only this way). numba types a
# namedtuple by its class and pickles the class by name into its on-disk cache index, so the
# classes live here, made at import, before any cache is read.
GainsTuple = namedtuple("GainsTuple", [f.name for f in dataclasses.fields(ASOFNTSMCGains)])
VesselTuple = namedtuple("VesselTuple", [f.name for f in dataclasses.fields(dyn.USVParams)] + ["det"])


def _as_tuple(cls, obj, **extra):
    """``obj``'s dataclass fields (and ``extra``) as a ``cls`` namedtuple, tuples of numbers as
    float tuples (one compiled signature whatever numbers a user passed)."""
    fields = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)} | extra
    if set(fields) != set(cls._fields):
        raise TypeError(f"{type(obj).__name__} has fields {sorted(fields)}; the compiled law reads {cls._fields}")
    return cls(**{k: tuple(float(x) for x in v) if isinstance(v, tuple) else v for k, v in fields.items()})


def make_act(policy):
    """``act(obs, state) -> (tau, state')`` for a single-env USV policy with a ``kernel_law``."""
    law = compiled_act(type(policy).kernel_law)
    g = _as_tuple(GainsTuple, policy.gains)
    p = _as_tuple(VesselTuple, policy.p, det=policy.p.det)
    dt, tmax = float(policy.dt), tuple(float(v) for v in policy.tau_max)
    n_slots, j_idx = int(policy.n_slots), int(policy.j_idx)

    def act(obs, state):
        o = np.ascontiguousarray(obs, dtype=np.float64)
        st = state if type(state) is np.ndarray else np.array(state, dtype=np.float64)
        return law(o, st, g, p, dt, tmax, n_slots, j_idx)

    return act
