"""Training-only env wrappers of ``smc-train``: the episode-seed range, the scenario mixture,
the observation selection, the action repeat of pure RL and the reward-shaping terms
(chatter, absolute error, action, termination). Evaluation never wraps with the shaping terms
(``training=False``); the action repeat is the agent's interface and wraps both.

Each term's formula is a function here (``*_term``) that broadcasts over a leading batch
axis; the wrappers apply them to one env, :class:`train.native.BatchShaping` to a batch (the
``--vec native`` path), so the rule is written once."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from smc_gym.errors import ConfigError

# the wrappers (re-exported by train.runner with ``import *``)
__all__ = ["AbsErrorPenalty", "ActionPenalty", "ActionRepeat", "ChatterPenalty", "ObsSelect", "ScenarioMixture",
           "SeedRange", "TerminationPenalty"]


def chatter_high(env: gym.Env) -> np.ndarray:
    """The per-channel normalisation of the chatter term: the plant's actuator limit (1 where
    it is not finite and positive)."""
    high = np.asarray(env.unwrapped.action_space.high, dtype=np.float64)
    return np.where(np.isfinite(high) & (high > 0), high, 1.0)


def chatter_term(u: np.ndarray, u_prev: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``sum_i |u_i - u_prev_i| / high_i`` over the last axis (controls in the plant's unit)."""
    return np.sum(np.abs(u - u_prev) / high, axis=-1)


def tracked_error(state: np.ndarray, reference: np.ndarray, pos: list[int]) -> np.ndarray:
    """The tracked states' errors ``state[pos] - reference[:len(pos)]`` (last axis: entries)."""
    state, reference = np.asarray(state), np.asarray(reference)
    ref = reference.reshape(-1) if state.ndim == 1 else reference.reshape(state.shape[0], -1)
    return state[..., pos] - ref[..., : len(pos)]


def abs_error_term(coef: float, e: np.ndarray, dt: np.ndarray | float, e_scale: float) -> np.ndarray:
    """``coef * dt * sum_i |e_i| / e_scale`` over the last axis (dt in s), in that order."""
    return coef * dt * np.sum(np.abs(e), axis=-1) / e_scale


def agent_period(env: gym.Env) -> int:
    """Control steps per agent step of ``env``: the ``agent_period`` attribute of the first
    wrapper along its chain that has one (:class:`smc_gym.wrappers.ResidualSMC`,
    :class:`ActionRepeat`; below the shaping wrappers, which do not forward attributes), else 1."""
    try:
        period = env.get_wrapper_attr("agent_period")
    except AttributeError:
        return 1
    return int(period or 1)


def agent_dt(env: gym.Env) -> float:
    """The seconds the action penalty weighs an agent step with: the plant's ``dt`` [s] times
    :func:`agent_period` (e.g. 10 x 1 ms on the QTR and hover residual ids)."""
    return float(getattr(env.unwrapped, "dt", 1.0)) * agent_period(env)


def check_repeat(value: object, who: str = "action_repeat") -> int:
    """``action_repeat`` (control steps per agent step) as an int >= 1, else a ConfigError."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
        raise ConfigError(f"{who} must be an integer >= 1 (control steps per agent step; 1: the agent acts every "
                          f"control step), got {value!r}")
    return int(value)


def action_repeat_of(run: object, kind: str = "rl") -> int:
    """The run key ``action_repeat`` of ``run`` (a :class:`train.run_config.RunConfig` or a
    mapping; absent or null: 1). Only pure RL (``kind`` ``"rl"``) takes a repeat > 1: a
    residual id holds its agent's action for its own ``agent_period``."""
    get = getattr(run, "get", None)
    value = get("action_repeat") if callable(get) else getattr(run, "action_repeat", None)
    repeat = 1 if value is None else check_repeat(value)
    if repeat > 1 and kind != "rl":
        raise ConfigError(f"action_repeat={repeat}: pure RL on a plain id only; a residual or multi-agent run holds "
                          "its agent's action for the residual id's agent_period (drop action_repeat)")
    return repeat


def action_term(a: np.ndarray) -> np.ndarray:
    """``mean_i a_i^2`` over the last axis of the agent action clipped to [-1, 1]."""
    a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    return np.mean(a * a, axis=-1)


class SeedRange(gym.Wrapper):
    """Reset every episode with a seed drawn from ``range(low, high)`` (the training seeds).

    A seed given to ``reset`` (SB3 seeds the first reset of a vec env) re-seeds the seed
    generator; the generator state is exposed for checkpoints (``get_seed_state``).
    """

    def __init__(self, env: gym.Env, low: int, high: int, seed: int | None = None) -> None:
        super().__init__(env)
        if not 0 <= low < high:
            raise ConfigError(f"train_seed_range must be [low, high) with 0 <= low < high, got [{low}, {high})")
        self.low, self.high = int(low), int(high)
        self._seed_rng = np.random.default_rng(seed)
        self.last_seed: int | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._seed_rng = np.random.default_rng(seed)
        s = int(self._seed_rng.integers(self.low, self.high))
        self.last_seed = s
        obs, info = self.env.reset(seed=s, options=options)
        info["episode_seed"] = s
        return obs, info

    def get_seed_state(self) -> dict:
        return self._seed_rng.bit_generator.state

    def set_seed_state(self, state: dict) -> None:
        self._seed_rng.bit_generator.state = state


class ScenarioMixture(gym.Env):
    """Several envs (same spaces, different scenarios); each episode runs one, drawn from its seed."""

    def __init__(self, envs: list[gym.Env]) -> None:
        self.envs = envs
        self.observation_space = envs[0].observation_space
        self.action_space = envs[0].action_space
        for e in envs[1:]:
            if e.observation_space != self.observation_space or e.action_space != self.action_space:
                raise ConfigError("ScenarioMixture: all scenarios must have the same spaces")
        self.metadata = envs[0].metadata
        self._cur = envs[0]
        self.index = 0

    @property
    def unwrapped(self):  # the current scenario's base env (dt, nominal, plant)
        return self._cur.unwrapped

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.index = int(np.random.default_rng([int(seed), 7]).integers(len(self.envs)))
        else:
            self.index = int(self.np_random.integers(len(self.envs)))
        self._cur = self.envs[self.index]
        obs, info = self._cur.reset(seed=seed, options=options)
        info["scenario_index"] = self.index
        return obs, info

    def step(self, action):
        return self._cur.step(action)

    def close(self) -> None:
        for e in self.envs:
            e.close()


class ActionRepeat(gym.Wrapper):
    """Hold the agent's action for ``repeat`` control steps (the run key ``action_repeat``):
    one agent step is up to ``repeat`` steps of the inner env with the same action, its
    reward the sum (float) of theirs, its observation, ``terminated``, ``truncated`` and
    ``info`` those of the last control step stepped; the block ends at the first control
    step that terminates or truncates. ``info["control_steps"]``: the control steps of this
    agent step. ``agent_period`` (= ``repeat``) is what :func:`agent_dt` and the evaluation
    read, as for :class:`smc_gym.wrappers.ResidualSMC`, whose hold this is for pure RL (on the
    1 kHz plants, repeat 10 makes a 5 s episode 500 agent decisions instead of 5000).
    The shipped policy holds its actor's output the same way (:class:`agents.learned.RLPolicy`).
    """

    def __init__(self, env: gym.Env, repeat: int) -> None:
        super().__init__(env)
        self.repeat = self.agent_period = check_repeat(repeat)

    def step(self, action):
        total, n = 0.0, 0
        while n < self.repeat:
            obs, r, term, trunc, info = self.env.step(action)
            total += float(r)
            n += 1
            if term or trunc:
                break
        info["control_steps"] = n
        return obs, total, term, trunc, info


class ChatterPenalty(gym.Wrapper):
    """Training reward minus ``coef * sum_i |u_k - u_(k-1)|_i / u_high_i`` (the applied control
    of ``info["control"]``; with an agent period > 1 the controls compared are the last ones of
    successive agent steps)."""

    def __init__(self, env: gym.Env, coef: float) -> None:
        super().__init__(env)
        self.coef = float(coef)
        self._high = chatter_high(env)
        self._u_prev: np.ndarray | None = None

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self._u_prev = None
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        u = np.asarray(info.get("control", 0.0), dtype=np.float64)
        if self._u_prev is not None:
            r = float(r) - self.coef * float(chatter_term(u, self._u_prev, self._high))
        self._u_prev = u
        return obs, r, term, trunc, info


def selected_box(box: gym.spaces.Box, indices: list[int]) -> tuple[np.ndarray, gym.spaces.Box]:
    """``obs_indices`` as an index array, and the observation space of the selected entries."""
    idx = np.asarray(indices, dtype=np.int64)
    n = box.shape[0]
    if idx.size == 0 or idx.min() < -n or idx.max() >= n:
        raise ConfigError(f"obs_indices {indices!r} out of range for an observation of size {n}")
    return idx, gym.spaces.Box(box.low[idx], box.high[idx], dtype=box.dtype)


class ObsSelect(gym.ObservationWrapper):
    """Keep only the observation entries ``indices`` (e.g. drop the cart position, which runs
    away unboundedly and does not enter the pole's dynamics)."""

    def __init__(self, env: gym.Env, indices: list[int]) -> None:
        super().__init__(env)
        self.indices, self.observation_space = selected_box(env.observation_space, indices)

    def observation(self, obs):
        return np.asarray(obs)[self.indices]


class AbsErrorPenalty(gym.Wrapper):
    """Training reward minus ``coef * (t_(k+1) - t_k) * sum_i |e_i| / e_scale`` on the tracked
    states (``position_index``): aligns the training reward with the IAE metric."""

    def __init__(self, env: gym.Env, coef: float, e_scale: float) -> None:
        super().__init__(env)
        self.coef, self.e_scale = float(coef), float(e_scale)
        self._pos = list(getattr(env.unwrapped, "position_index", ()) or ())
        self._t = 0.0

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self._t = float(info.get("t", 0.0))
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        if self._pos:
            e = tracked_error(info["state"], info["reference"], self._pos)
            r = float(r) - float(abs_error_term(self.coef, e, float(info["t"]) - self._t, self.e_scale))
        self._t = float(info["t"])
        return obs, r, term, trunc, info


class ActionPenalty(gym.Wrapper):
    """Training reward minus ``coef * dt_agent * mean(a^2)`` of the agent's own action in
    [-1, 1]: for a residual, a pull towards zero (the base alone) wherever the correction
    does not pay, e.g. in the steady state the SMC already handles."""

    def __init__(self, env: gym.Env, coef: float) -> None:
        super().__init__(env)
        self.coef = float(coef)
        self._dt = agent_dt(env)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return obs, float(r) - self.coef * self._dt * float(action_term(action)), term, trunc, info


class TerminationPenalty(gym.Wrapper):
    """Training reward minus ``penalty`` when an episode terminates (fallen, diverged): with
    negative per-step rewards, ending the episode early would otherwise pay."""

    def __init__(self, env: gym.Env, penalty: float) -> None:
        super().__init__(env)
        self.penalty = float(penalty)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        if term:
            r = float(r) - self.penalty
        return obs, r, term, trunc, info

