"""Small stateful policies written once for one env and for a batch of envs.

A scripted controller subclasses :class:`ComponentPolicy` and writes two pure pieces over
components (floats for one env, ``(N,)`` arrays for a batch, see :mod:`smc_gym.backend`):

* ``initial_state() -> list[float]``: its internal states (integrators, observers, gains);
* ``law(o, s, xp) -> (u, s_next)``: the control from the observation components ``o`` and
  the states ``s``, and the states of the next step.

It may use only what the environment observes, the nominal model (``env.nominal``) and the
control period (``env.dt``); never the true parameters or disturbances.

A law written as a module-level pure function can also run compiled when numba is installed,
with the same floats: the class that owns the law declares it (``kernel_law``, ``kernel_env``,
``kernel_args``) and :meth:`ComponentPolicy.compiled` hands it to a generic compile hook,
:func:`agents.compiled.make_act` on one env, :meth:`ComponentPolicy.batch_kernel` (by default
:func:`agents.compiled.make_batch_act`, every row of the batch) on a batch. This base imports
no controller and no kernel module.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol, runtime_checkable

import numpy as np

from smc_gym import jit
from smc_gym.backend import ARRAY, SCALAR
from smc_gym.errors import check_keys

_PENDING = object()  # ComponentPolicy._kernel before compiled() has looked


@runtime_checkable
class Policy(Protocol):
    def reset(self, indices: Any = None) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


def env_facts(env: Any) -> tuple[Any, float, int | None, Any]:
    """(nominal model, dt, num_envs or None, unwrapped env) of a single or vector env."""
    num_envs = getattr(env, "num_envs", None)
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    nominal = getattr(base, "nominal", None)
    dt = getattr(base, "dt", None)
    if dt is None:
        raise TypeError(f"policy needs an smc_gym env (with .dt and .nominal), got {type(env).__name__}")
    return nominal, float(dt), num_envs, base


class ComponentPolicy:
    """Base of scripted controllers; see the module docstring."""

    name: str = ""
    gains_cls: type | None = None  # the frozen gains dataclass (paper values as defaults)
    nominal_cls: type | None = None  # the nominal-model class this controller is written for
    # a pure ``law(o, st, gains, model, *rest, xp) -> (u, st')`` that ``law`` calls, declared by
    # the class that owns it: on one env with numba installed it runs compiled as it stands
    # (agents.compiled)
    kernel_law = None
    _kernel = _PENDING  # compiled() replaces it per instance

    @classmethod
    def build(cls, env: Any, **kwargs: Any):
        """Registry factory: gains from keyword arguments; an unknown one is a TypeError naming it."""
        allowed = [f.name for f in dataclasses.fields(cls.gains_cls)] if cls.gains_cls else []
        check_keys(kwargs, allowed, f"make_policy({cls.name!r})")
        return cls(env, cls.gains_cls(**kwargs) if cls.gains_cls else None)

    def __init__(self, env: Any, gains: Any = None) -> None:
        self.nominal, self.dt, self.num_envs, self._env = env_facts(env)
        if self.nominal_cls is not None and not isinstance(self.nominal, self.nominal_cls):
            raise TypeError(
                f"{self.name} is written for a {self.nominal_cls.__name__} plant; this env's nominal model is {self.nominal!r}"
            )
        self.gains = gains
        self.xp = SCALAR if self.num_envs is None else ARRAY
        self.action_space = env.single_action_space if self.num_envs is not None else env.action_space
        self.state: list = []
        self.reset()

    def compiled(self):
        """The compiled law ``(obs, state) -> (u, state')`` this policy runs, or None (no
        ``kernel_law``, numba off: :func:`smc_gym.jit.enabled`, or a batch whose
        :meth:`batch_kernel` is None). Built at the first call (after a subclass's ``__init__``
        has set what ``kernel_args`` reads)."""
        if self._kernel is _PENDING:
            self._kernel = None
            if self.kernel_law is not None and jit.enabled():
                if self.num_envs is None:
                    from agents import compiled  # imports numba: only when enabled

                    self._kernel = compiled.make_act(self)
                else:
                    self._kernel = self.batch_kernel()
        return self._kernel

    def batch_kernel(self):
        """The compiled law of a batch, ``(obs (N, n_obs), state) -> (u (N, m), state')``, or
        None (no ``kernel_law``): :func:`agents.compiled.make_batch_act`, the law on every row,
        which gives row i the single env's floats. A class whose batched numpy floats that
        would change (numpy's ``x ** 0.5`` is sqrt, a Python float's is pow: 1 ulp apart in
        ~0.1 % of the values) returns None here, and its batch keeps the numpy path."""
        if self.kernel_law is None:
            return None
        from agents import compiled  # imports numba: only when enabled

        return compiled.make_batch_act(self)

    def __getstate__(self) -> dict:
        # the compiled law is not picklable: dropped, compiled() rebuilds it at the next act
        state = self.__dict__.copy()
        state.pop("_kernel", None)
        return state

    # -------------------------------------------------------------- written by subclasses
    def initial_state(self) -> list[float]:
        return []

    def law(self, o, s, xp):  # pragma: no cover - abstract
        raise NotImplementedError

    def kernel_env(self) -> dict:  # pragma: no cover - with kernel_law
        """The compiled names ``kernel_law``'s globals refer to."""
        raise NotImplementedError

    def kernel_args(self) -> tuple:  # pragma: no cover - with kernel_law
        """``(gains, model, rest)``: ``kernel_law``'s arguments after ``(o, st)`` and before
        ``xp``, the gains and the nominal model as namedtuples (:func:`agents.compiled.as_tuple`)."""
        raise NotImplementedError

    # ------------------------------------------------------------------------- interface
    def reset(self, indices: Any = None) -> None:
        """Reset the internal states of all envs, or of the selected indices/mask of a batch."""
        init = self.initial_state()
        if self.num_envs is None:
            self.state = [float(v) for v in init]
        elif indices is None or not self.state:
            self.state = [np.full(self.num_envs, float(v)) for v in init]
        else:
            # a law may keep an observation row as a state component (a view of the caller's
            # obs array): write the reset values into copies, never through such a view
            state = [np.array(comp, dtype=np.float64) for comp in self.state]
            for comp, v in zip(state, init):
                comp[indices] = v
            self.state = state

    def act(self, obs: np.ndarray) -> np.ndarray:
        kernel = self._kernel if self._kernel is not _PENDING else self.compiled()
        if kernel is not None:
            # the compiled law, same floats; it advances its own state array in place (a snapshot
            # of self.state needs a copy), and copies any other (a reset's list, an assigned one)
            u, self.state = kernel(obs, self.state)
            return u
        if self.num_envs is None:
            u, self.state = self.law(np.asarray(obs, dtype=np.float64).tolist(), self.state, SCALAR)
            return np.array(u, dtype=np.float64)
        o = np.asarray(obs, dtype=np.float64)
        u, self.state = self.law(list(o.T), self.state, ARRAY)
        return np.stack(u, axis=1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.act(obs)
