"""Native vector envs: one batch of N envs of a plant, the same hooks and equations as one env.

``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)`` builds a
:class:`SMCVectorEnv` around the plant's env class. The plant's hot hooks (``_deriv_fn``,
``_actuate``, ``_update_aux``, ``_observe``, ``_reward``, ``_termination``) run with the
``ARRAY`` backend on component arrays of shape (N,), so there is one copy of each plant's
equations. Everything random happens per env, from env i's own generator, in the same order
as in the single env (resets run the plant's scalar hooks), so vector env i with seed
``seed + i`` equals a single env reset with ``seed + i``, step by step. The divergence
check, termination/truncation and the masks of diverged and autoresetting envs are the step
protocol's (:func:`smc_gym.envs.step.protocol_step`, the single env's too), whose hooks this
class implements on (N,) masks.

Autoreset: ``autoreset_mode=`` (a :class:`gymnasium.vector.AutoresetMode` or its value
``"NextStep"``, ``"SameStep"``, ``"Disabled"``), given to the entry point:
``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point",
autoreset_mode=AutoresetMode.SAME_STEP)`` (Gymnasium refuses ``vector_kwargs`` for a vector
entry point); ``metadata["autoreset_mode"]`` is the instance's mode. The modes' exact
semantics, the frozen envs of ``DISABLED`` and ``reset(options={"reset_mask": mask})`` are
:class:`smc_gym.envs.step.BatchStep`'s. The default, ``NEXT_STEP``: when env i ends at step
t, the call at step t + 1 ignores its action, resets it and returns its first observation
with reward 0 and terminated = truncated = False. A batched policy should then
``reset(indices)`` for those envs before acting on that observation (see
:func:`smc_gym.rollout.run_batched`). ``SAME_STEP`` is what SB3 needs
(``train.vec_env.SB3VecEnv``): env i equals a single env reset (without a seed) on the step
it ended, transition for transition.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from smc_gym.backend import ARRAY, SCALAR
from smc_gym.dynamics.integrators import rk4
from smc_gym.envs.base import NOISE_BLOCK, SMCEnv
from smc_gym.envs.step import BatchStep
from smc_gym.errors import InvalidActionError
from smc_gym.scenarios import set_index, stack


class SMCVectorEnv(BatchStep, VectorEnv):
    """N envs of one smc_gym plant stepped together; see the module docstring."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    #: hand the hooks one float time while every env is at the same step (see _batch_time);
    #: False always passes per-env time arrays (same values; for benchmarks and debugging)
    share_time: bool = True
    _stalled: np.ndarray | None = None  # (N,) the envs whose episode ended by divergence, or None

    def __init__(self, env_cls: type[SMCEnv], num_envs: int, autoreset_mode: Any = AutoresetMode.NEXT_STEP,
                 **kwargs: Any) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        kwargs.pop("render_mode", None)
        self.num_envs = int(num_envs)
        self.proto: SMCEnv = env_cls(**kwargs)  # configuration and hooks; never stepped
        p = self.proto
        self.env_id = p.env_id + f" (vector, N={self.num_envs})"
        self._set_autoreset_mode(autoreset_mode)
        self.dt, self.max_steps, self.substeps = p.dt, p.max_steps, p.substeps
        self.scenario, self.cfg = p.scenario, p.cfg
        self.single_observation_space = p.observation_space
        self.single_action_space = p.action_space
        self.observation_space = batch_space(p.observation_space, self.num_envs)
        self.action_space = batch_space(p.action_space, self.num_envs)
        self._low, self._high = p._act_low, p._act_high
        self._bounds = None if p._bounds is None else np.asarray(p._bounds, dtype=np.float64)[:, None]
        self._rngs: list[np.random.Generator] = []
        self._started = False

    @property
    def nominal(self) -> Any:
        return self.proto.nominal

    # ------------------------------------------------------------------------- resets
    def _reset_one(self, i: int, rng: np.random.Generator) -> None:
        """Reset env i with the single env's order of draws and its scalar hooks."""
        p, sc = self.proto, self.scenario
        x0 = [float(v) for v in sc.initial_state.sample(rng)]
        ref = sc.reference.sample(rng)
        ep = p._sample_params(rng)
        if p.noise_dim:
            self._noise_buf[i] = rng.normal(size=(NOISE_BLOCK, p.noise_dim))
            self._noise_idx[i] = 0
        noise = self._take_noise_one(i)
        aux = p._init_aux(x0, ep, noise, SCALAR)
        if not self._started:
            self._x = np.zeros((len(x0), self.num_envs))
            self._aux = np.zeros((len(aux), self.num_envs))
            self._u = np.zeros((p._m, self.num_envs))
            self._refs = [ref] * self.num_envs
            self._eps = [ep] * self.num_envs
        self._x[:, i] = x0
        self._aux[:, i] = aux
        self._u[:, i] = 0.0
        self._k[i] = 0
        self._refs[i] = ref
        self._eps[i] = ep
        self._last_obs_valid[i] = False
        if self._stalled is not None:
            self._stalled[i] = False

    def _restack(self, idx) -> None:
        if self._ref_b is None:
            self._ref_b = stack(self._refs)
            self._ep_b = stack(self._eps) if self._eps[0] is not None else None
        else:
            for i in idx:
                set_index(self._ref_b, i, self._refs[i])
                if self._ep_b is not None:
                    set_index(self._ep_b, i, self._eps[i])
        self._f = self.proto._deriv_fn(self._ep_b, ARRAY)
        self._stepper = self.proto._make_batch_stepper(self._ep_b, self.num_envs)  # compiled, or None

    def _take_noise_one(self, i: int):
        if not self.proto.noise_dim:
            return None
        if self._noise_idx[i] >= NOISE_BLOCK:
            self._noise_buf[i] = self._rngs[i].normal(size=(NOISE_BLOCK, self.proto.noise_dim))
            self._noise_idx[i] = 0
        n = self._noise_buf[i, self._noise_idx[i]].tolist()
        self._noise_idx[i] += 1
        return n

    def _take_noise(self, mask: np.ndarray):
        """This step's noise for the envs in ``mask`` (others get zeros and draw nothing)."""
        d = self.proto.noise_dim
        if not d:
            return None
        j = self._noise_idx[0]
        if j < NOISE_BLOCK and mask.all() and (self._noise_idx == j).all():
            # all envs in step with each other (no autoreset since the last refill): a slice
            self._noise_idx += 1
            return list(self._noise_buf[:, j].T)
        idx = np.flatnonzero(mask)
        empty = idx[self._noise_idx[idx] >= NOISE_BLOCK]
        for i in empty:
            self._noise_buf[i] = self._rngs[i].normal(size=(NOISE_BLOCK, d))
            self._noise_idx[i] = 0
        out = np.zeros((d, self.num_envs))
        out[:, idx] = self._noise_buf[idx, self._noise_idx[idx]].T
        self._noise_idx[idx] += 1
        return list(out)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Reset every env (``seed``: None continues each env's own stream once seeded, an
        int ``s`` seeds env i with ``s + i``, a list one seed per env), or only the envs of
        ``options["reset_mask"]`` (see :class:`~smc_gym.envs.step.BatchStep`)."""
        masked = self._masked_reset(seed, options)
        if masked is not None:
            return masked
        super().reset(seed=int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else None)
        N = self.num_envs
        self._seed_streams(seed)  # None continues each env's own stream (as a single env and SyncVectorEnv do)
        self._k = np.zeros(N, dtype=np.int64)
        self._t = np.zeros(N)
        self._done = np.zeros(N, dtype=bool)
        self._last_obs_valid = np.zeros(N, dtype=bool)
        d = self.proto.noise_dim
        self._noise_buf = np.zeros((N, NOISE_BLOCK, max(d, 1)))
        self._noise_idx = np.zeros(N, dtype=np.int64)
        self._started = False
        self._stalled = None
        for i in range(N):
            self._reset_one(i, self._rngs[i])
            self._started = True
        self._ref_b = None
        self._restack(range(N))
        self._ref = self._ref_b(self._t, ARRAY)
        obs = self._obs()
        self._last_obs = obs.copy()
        return obs, self._infos(np.zeros((self.proto._m, N)))

    def _reset_masked(self, mask: np.ndarray):
        """New episodes for the envs in ``mask`` (their streams as they are); the others keep
        everything. Returns the observations (the others' rows as last returned) and the infos."""
        idx = np.flatnonzero(mask)
        for i in idx:
            self._reset_one(int(i), self._rngs[i])
        self._t[idx] = 0.0
        self._restack(idx)
        self._done[idx] = False
        t = self._batch_time()
        self._ref = self._ref_b(t, ARRAY)
        obs = np.where(mask[:, None], self._obs(t), self._last_obs)
        self._last_obs = obs.copy()
        return obs, self._infos(self._u.copy(), t)  # (control 0 in the reset rows)

    # ------------------------------------------------ the step protocol's plant parts
    # (the protocol itself is smc_gym.envs.step.protocol_step, run by BatchStep.step)
    def _check(self, actions) -> np.ndarray:
        p, N = self.proto, self.num_envs
        a = np.asarray(actions)
        if a.dtype.kind not in "iuf" or a.shape != (N, p._m):
            raise InvalidActionError(
                f"{self.env_id}: actions must be a real array of shape {(N, p._m)}, got {getattr(a, 'shape', None)} {a.dtype}"
            )
        a = a.astype(np.float64, copy=False)
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1)).tolist()
            raise InvalidActionError(f"{self.env_id}: actions must be finite; envs {bad} are not")
        return np.minimum(np.maximum(a, self._low), self._high)

    def _integrate(self, a, resetting):
        p, N = self.proto, self.num_envs
        if resetting.any():
            idx = np.flatnonzero(resetting)
            for i in idx:
                self._reset_one(int(i), self._rngs[i])
            self._t[idx] = 0.0
            self._restack(idx)
        t0 = self._batch_time()
        u, aux = p._actuate(list(a.T), t0, list(self._aux), self._ep_b, ARRAY)
        # the plant input object goes to the plant as the hook returned it (it may carry
        # per-step event flags as attributes); the components are recorded
        if self._stepper is None:
            x_new = _rows(rk4(self._f, t0, list(self._x), u, self.dt, self.substeps), N)
        else:
            x_new = self._stepper(t0, self._x, u)
        return x_new, (u, _rows(u, N), aux)

    def _commit(self, live, bad, x_new, extra):
        p, N = self.proto, self.num_envs
        u, u_arr, aux = extra
        ok = live & ~bad
        every = bool(ok.all())  # the common case: commit whole arrays, no masked copies
        if not every and (live & bad).any():
            # diverged: the state and clock stay the last finite ones until the env is reset
            self._stalled = live & bad if self._stalled is None else self._stalled | (live & bad)
        # commit the live, finite envs
        if every:
            self._x = x_new
        else:
            self._x[:, ok] = x_new[:, ok]
        aux_arr = _rows(aux, N) if aux else self._aux
        noise = self._take_noise(ok)
        new_aux = p._update_aux(list(aux_arr), list(self._x), u, self._ep_b, noise, ARRAY)
        new_aux = _rows(new_aux, N) if new_aux else self._aux
        u_prev = self._u
        if every:
            self._aux, self._u = new_aux, u_arr
            self._k += 1
            self._t = self._k * self.dt
        else:
            self._aux[:, ok] = new_aux[:, ok]
            self._u = u_prev.copy()
            self._u[:, ok] = u_arr[:, ok]
            self._k[ok] += 1
            self._t[ok] = self._k[ok] * self.dt
        self._t1 = t1 = self._batch_time()
        self._ref = self._ref_b(t1, ARRAY)
        # the outputs at t1
        obs = self._obs(t1)
        reward = _rows([p._reward(t1, list(self._x), list(self._u), list(u_prev), self._ref, self._ep_b, ARRAY)], N)[0]
        term_task = np.broadcast_to(np.asarray(p._termination(list(self._x), self._ref, ARRAY), dtype=bool), (N,))
        return obs, reward, term_task, ~(np.isfinite(obs).all(axis=1) & np.isfinite(reward))

    def _step_infos(self, live, diverged, beyond, terminated, truncated, extra) -> dict:
        ctrl = extra[1].copy()
        ctrl[:, ~live] = 0.0  # nothing applied to resetting / frozen envs
        infos = self._infos(ctrl, self._t1)
        infos["diverged"] = diverged
        if self._stalled is not None and self._stalled.any():
            # the time of the diverged step, as the single env's info says (its state stays
            # the last finite one); a frozen env (DISABLED) keeps saying it
            infos["t"] = np.where(self._stalled, (self._k + 1) * self.dt, infos["t"])
        return infos

    # ------------------------------------------------------------------------ helpers
    def _batch_time(self):
        """The envs' time (s) as the hooks see it: one float when every env is at the same step.

        That is the common case (envs reset together and run episodes of the same length: an
        evaluation grid, the leaderboard, a benchmark). Terms that depend on t alone (the
        plants' time-varying disturbances, event switches, RK4 stage times) are then computed
        once for the batch instead of once per env, with the same values; the hooks broadcast
        them. After unequal episode ends, t is the (N,) array of each env's own time.
        """
        if self.share_time and same_step(self._k):
            return float(self._t[0])
        return self._t.copy()

    def _obs(self, t=None) -> np.ndarray:
        t = self._t if t is None else t
        comps = self.proto._observe(t, list(self._x), list(self._aux), list(self._u), self._ref, self._ep_b, ARRAY)
        return _rows(comps, self.num_envs).T.copy()

    def _infos(self, control: np.ndarray, t=None) -> dict:
        N = self.num_envs
        t = self._t if t is None else t
        dist = self.proto._disturbance(t, list(self._x), list(control), self._ep_b, ARRAY)
        return {
            "t": self._t.copy(),
            "state": self._x.T.copy(),
            "reference": _rows(self._ref[0], N).T.copy(),
            "control": control.T.copy(),
            "disturbance": _rows(dist, N).T.copy() if dist else np.zeros((N, 0)),
            "diverged": np.zeros(N, dtype=bool),
        }


def same_step(k: np.ndarray) -> bool:
    """True when every env's step counter in ``k`` (N,) is the same (synchronous episodes)."""
    return bool(k[0] == k[-1] and (k == k[0]).all())


def _rows(comps, N: int) -> np.ndarray:
    """Stack components (floats or (N,) arrays) into a new (len(comps), N) float64 array."""
    out = np.empty((len(comps), N))
    for i, c in enumerate(comps):
        out[i] = c
    return out


def _factory(module: str, cls: str):
    def make(num_envs: int = 1, **kwargs: Any) -> SMCVectorEnv:
        import importlib

        env_cls = getattr(importlib.import_module(module), cls)
        return SMCVectorEnv(env_cls, num_envs, **kwargs)

    make.__doc__ = f"Vector entry point: SMCVectorEnv({module}.{cls}, num_envs, **kwargs)."
    return make


make_cartpole_vec = _factory("smc_gym.envs.cartpole", "CartPoleEnv")
make_qtr_vec = _factory("smc_gym.envs.qtr", "QTRAttitudeEnv")
make_hover_vec = _factory("smc_gym.envs.hover", "QuanserHoverEnv")
