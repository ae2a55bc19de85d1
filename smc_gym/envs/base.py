"""The base of every single-agent smc-gym environment: the glue between plant and task.

A plant env declares its state/observation/action tables, a settings schema and a handful
of pure hooks written over state components with a backend ``xp`` (see
:mod:`smc_gym.backend`); this class does the rest, identically for every plant:

* settings: one frozen dataclass per plant (``settings_type``, :mod:`smc_gym.envs.settings`),
  field default < scenario setting < explicit kwarg, validated before anything runs;
* ``reset(seed=...)``: one random stream (``self.np_random``); draws, in this order, the
  scenario's initial state, the reference values, the episode's random parameters
  (``_sample_params``), then per-step measurement noise in blocks (same numbers as one draw
  per step);
* ``step``: action validation (shape, numeric, finite -> else ``InvalidActionError``, a
  ``ValueError``), clipping to the action Box, RK4 with ``substeps`` sub-steps and the
  control held, sensors, reward, divergence check, truncation at the scenario's duration
  (the protocol is :func:`smc_gym.envs.step.protocol_step`, shared by every env; this
  class supplies its hooks ``_check``, ``_integrate``, ``_commit``, ... on ``SCALAR``);
* time settings (:mod:`smc_gym.config`): ``dt`` in (0, 1] s, ``duration`` in (0, 1e6] s with
  dt <= duration and at most 1e9 steps, ``substeps`` an integer in [1, 10 000] (Python or
  numpy integers; a non-integral float is refused), else ``ConfigError`` at construction;
  the scenario's reference must have one channel per tracked state (``position_index``);
* a step before the first ``reset`` or after the episode ended (terminated or truncated)
  raises ``gymnasium.error.ResetNeeded``;
* ``info``: ``t``, ``state``, ``reference``, ``control``, ``disturbance`` (+ plant extras),
  every value a fresh array. After step k: ``t = t_(k+1)``, ``state`` and ``reference`` at
  ``t_(k+1)``, ``control`` the u applied over ``[t_k, t_(k+1))``.

A state that turns non-finite or leaves ``state_bounds`` ends the episode
(``terminated=True``, ``info["diverged"] = True``) and the last finite observation is
returned; nothing non-finite leaves the env.
"""

from __future__ import annotations

import math
from operator import le
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from smc_gym.backend import SCALAR
from smc_gym.config import Param, Settings, time_settings
from smc_gym.dynamics.integrators import rk4
from smc_gym.envs.step import EpisodeStep, protocol_step, reason
from smc_gym.errors import ConfigError, InvalidActionError
from smc_gym.render import RealTimeMetadata, RenderedEnv
from smc_gym.scenarios import Scenario, resolve_scenario

NOISE_BLOCK = 1024  # steps of measurement noise drawn at once (same stream as per-step draws)
F64 = np.dtype(np.float64)  # the descriptor itself: np.array(..., dtype=F64) skips a type lookup


def validate_action(action: Any, low: np.ndarray, high: np.ndarray, env_id: str) -> np.ndarray:
    """Check shape, dtype and finiteness, then clip to [low, high]; raise a clear ValueError."""
    shape = low.shape
    try:
        raw = np.asarray(action)
    except Exception as exc:  # noqa: BLE001 - anything unconvertible is a bad action
        raise InvalidActionError(f"{env_id}: action must be a real array of shape {shape}, got {action!r}") from exc
    if raw.dtype.kind not in "iuf":
        raise InvalidActionError(
            f"{env_id}: action must be a real (int or float) array of shape {shape}, "
            f"got dtype {raw.dtype} ({action!r})"
        )
    if raw.shape != shape:
        raise InvalidActionError(
            f"{env_id}: action must have shape {shape} (physical units, Box {low.tolist()}..{high.tolist()}), "
            f"got shape {raw.shape}"
        )
    a = raw.astype(np.float64, copy=False)
    if not np.isfinite(a).all():
        raise InvalidActionError(f"{env_id}: action must be finite, got {a.tolist()}")
    return np.minimum(np.maximum(a, low), high)


def action_list(action: Any, low: np.ndarray, high: np.ndarray, lo_list: list, hi_list: list, env_id: str) -> list:
    """:func:`validate_action` as a list of floats, with a fast path for the common case (a
    float64 array of the right shape): one ``tolist``, a finiteness pass and a clip in Python
    (same floats as the numpy clip; ``lo_list``/``hi_list`` are ``low``/``high`` as lists)."""
    if type(action) is np.ndarray and (action.dtype is F64 or action.dtype == F64) and action.shape == low.shape:
        u = action.tolist()
        if all(map(le, lo_list, u)) and all(map(le, u, hi_list)):  # inside the Box (so finite): the clip is u
            return u
        if not all(map(math.isfinite, u)):
            raise InvalidActionError(f"{env_id}: action must be finite, got {u}")
        return [lo if v < lo else (hi if v > hi else v) for v, lo, hi in zip(u, lo_list, hi_list)]
    return validate_action(action, low, high, env_id).tolist()


class SMCEnv(RenderedEnv, EpisodeStep, gym.Env):
    """Base class; see the module docstring. Subclasses set the class variables and hooks."""

    # render_fps = 1 / dt (one frame per step plays in real time; smc_gym.render.RealTimeMetadata)
    metadata: ClassVar[dict] = RealTimeMetadata({"render_modes": ["human", "rgb_array"]})

    env_id: ClassVar[str] = "smc_gym/Base-v0"
    plant: ClassVar[str] = ""
    state_names: ClassVar[tuple[str, ...]] = ()  # "name [unit]"
    obs_names: ClassVar[tuple[str, ...]] = ()
    action_names: ClassVar[tuple[str, ...]] = ()
    position_index: ClassVar[tuple[int, ...]] = ()  # state entries the reference tracks
    default_dt: ClassVar[float] = 0.01  # control period (s)
    default_substeps: ClassVar[int] = 1  # RK4 sub-steps per control period
    noise_dim: ClassVar[int] = 0  # standard-normal draws per step for the sensors
    state_bounds: ClassVar[tuple[float, ...] | None] = None  # |x_i| above this -> diverged
    info_arrays: ClassVar[tuple[tuple[str, int], ...]] = ()  # plant arrays of info: (name, size), see _info_values
    info_after: ClassVar[tuple[tuple[str, int], ...]] = ()  # the same, placed after the _extra_info keys
    # the typed settings (smc_gym/envs/settings.py) and the {name: Param} table read from them
    settings_type: ClassVar[type[Settings]] = Settings
    schema: ClassVar[dict[str, Param]] = {}

    def __init__(
        self,
        scenario: str | Scenario | None = None,
        *,
        dt: float | None = None,
        duration: float | None = None,
        substeps: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        self.scenario: Scenario = resolve_scenario(scenario, self.plant)
        where = f"{self.env_id} (scenario {self.scenario.name!r})"
        # the frozen settings instance (field default < scenario setting < explicit kwarg)
        self.cfg = self.settings_type.resolve(self.scenario.settings, kwargs, where)
        self.dt, self.duration, self.substeps, self.max_steps = time_settings(
            dt, duration, substeps, (self.default_dt, self.scenario.duration, self.default_substeps), where)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"{self.env_id}: render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode

        n0 = len(self.scenario.initial_state.values)
        if self.state_names and n0 != len(self.state_names):
            raise ConfigError(
                f"{self.env_id}: scenario {self.scenario.name!r} initial_state has {n0} entries, "
                f"expected {len(self.state_names)} ({', '.join(self.state_names)})"
            )
        n_ref, n_pos = getattr(self.scenario.reference, "n", None), len(self.position_index)
        if self.position_index and n_ref != n_pos:
            raise ConfigError(
                f"{self.env_id}: scenario {self.scenario.name!r} reference has {n_ref} channels, expected "
                f"{n_pos} (the reference of {', '.join(self.state_names[i] for i in self.position_index)})"
            )
        self._configure()  # plant: parameters, limits (from self.cfg)
        high = np.asarray(self.action_high(), dtype=np.float64)
        self._act_low, self._act_high = -high, high
        self._lo_list, self._hi_list = (-high).tolist(), high.tolist()
        self.action_space = spaces.Box(-high, high, dtype=np.float64)
        n_obs = len(self.obs_names)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)
        self._n_state = len(self.state_names)
        self._bounds = self.state_bounds
        # |x_i| above this ends the episode as diverged (1e300 where no bound is documented)
        self._bound_list = tuple(self.state_bounds) if self.state_bounds else (1e300,) * len(self.state_names)
        self._m = high.shape[0]
        cls = type(self)
        self._actuates = cls._actuate is not SMCEnv._actuate  # else the clipped action is the control
        self._fused = False  # see reset
        # hooks the plant leaves at their defaults are skipped on the hot path (same outputs)
        self._terminates = cls._termination is not SMCEnv._termination
        self._extra = cls._extra_info is not SMCEnv._extra_info
        self._plant_arrays = cls.info_arrays + cls.info_after
        self._over: bool | None = None  # None: never reset; True: the episode has ended
        self._k = 0
        self._t = 0.0
        self._x: list[float] = []
        self._history: list | None = [] if render_mode else None
        self._renderer: Any = None  # smc_gym.render.Renderer, made at the first render()

    # ------------------------------------------------------------------ hooks (plant writes)
    def _configure(self) -> None:
        """Read ``self.cfg``; build true and nominal parameters."""

    def action_high(self) -> tuple[float, ...]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _sample_params(self, rng: np.random.Generator) -> Any:
        """The episode's random (or fixed) true parameters: a dataclass of floats/tuples."""
        return None

    def _deriv_fn(self, ep, xp):  # pragma: no cover - abstract
        """Return ``f(t, x, u) -> derivative components`` of the true plant for episode ``ep``.

        A picklable callable (the bound ``f`` of a small class holding the episode's parameters,
        not a closure, so the env pickles and deep-copies mid-episode): it runs 4 x substeps
        times per control step, so it should call the plant's pure rhs and little else.
        """
        raise NotImplementedError

    def _make_stepper(self, ep):
        """Optional compiled RK4 of the plant, ``step(t0, x, u) -> x(t0 + dt)`` (a list), the
        same floats as ``rk4(self._f, ...)``; None (the default) integrates in Python. A stepper
        with a ``step_actuated(t0, x, a, aux) -> (x', u, aux)`` method also runs the plant's
        ``_actuate`` (the same floats) in that call, which the step then uses instead of both."""
        return None

    def _make_batch_stepper(self, ep_b, n: int):
        """The same for the native vector env: ``step(t0, X, u) -> X'`` on (n_state, n)
        component-first states (t0 a float or (n,) times), the stacked episodes ``ep_b``;
        None (the default) integrates with ``rk4`` on the ARRAY backend."""
        return None

    def _init_aux(self, x, ep, noise, xp) -> list:
        """Sensor/filter states after the measurement at t_0 (noise: this step's draws)."""
        return []

    def _update_aux(self, aux, x, u, ep, noise, xp) -> list:
        """Sensor/filter states after the measurement at t_(k+1), given the applied u_k."""
        return aux

    def _observe(self, t, x, aux, u, ref, ep, xp) -> list:  # pragma: no cover - abstract
        raise NotImplementedError

    def _reward(self, t, x, u, u_prev, ref, ep, xp):  # pragma: no cover - abstract
        raise NotImplementedError

    def _disturbance(self, t, x, u, ep, xp) -> list:
        return []

    def _termination(self, x, ref, xp):
        """Task termination (e.g. the pole has fallen): a truthy value ends the episode."""
        return False

    def _info_values(self, d: list) -> list:
        """The values of the plant's ``info_arrays`` then ``info_after``, concatenated (they share
        info's buffer); ``d``: the step's ``info["disturbance"]`` values."""
        return []

    def _extra_info(self) -> dict:
        return {}

    # ---------------------------------------------------------------------- public helpers
    @property
    def nominal(self) -> Any:
        """The nominal model a controller may use (never the true parameters)."""
        return getattr(self, "_nominal", None)

    @property
    def t(self) -> float:
        return self._t

    # ----------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise ConfigError(f"{self.env_id}: reset options are not supported, got {sorted(options)}")
        rng = self.np_random
        sc = self.scenario
        x0 = sc.initial_state.sample(rng)
        if len(x0) != self._n_state:
            raise ConfigError(f"{self.env_id}: scenario {sc.name!r} initial state has {len(x0)} entries, expected {self._n_state}")
        self._ref_obj = sc.reference.sample(rng)
        self._ep = self._sample_params(rng)
        self._f = self._deriv_fn(self._ep, SCALAR)
        self._stepper = self._make_stepper(self._ep)
        # a stepper with step_actuated(t0, x, a, aux) -> (x', u, aux) also runs the actuators
        self._fused = hasattr(self._stepper, "step_actuated")
        self._noise_block = None
        self._noise_i = 0
        self._k = 0
        self._t = 0.0
        self._over = False
        self._x = [float(v) for v in x0]
        self._u = [0.0] * self._m
        self._aux = self._init_aux(self._x, self._ep, self._noise(), SCALAR)
        self._ref = self._ref_obj(0.0, SCALAR)
        obs = self._make_obs()
        self._last_obs = obs
        if self._history is not None:
            self._history = [(0.0, list(self._x), [r for r in self._ref[0]], list(self._u))]
        return obs, self._info()

    #: ``step(action)``: the one step protocol itself (smc_gym.envs.step), on this class's hooks
    step = protocol_step

    # ------------------------------------------------------- the step protocol's plant parts
    def _check(self, action) -> list:
        if self._over is not False:
            raise gym.error.ResetNeeded(self._reset_needed())
        return action_list(action, self._act_low, self._act_high, self._lo_list, self._hi_list, self.env_id)

    def _integrate(self, u, resetting):
        t0 = self._t
        aux = self._aux
        if self._fused:  # the plant's compiled actuators + RK4 in one call (same floats)
            x_new, u, aux = self._stepper.step_actuated(t0, self._x, u, aux)
            return x_new, (u, aux)
        if self._actuates:
            u, aux = self._actuate(u, t0, aux, self._ep, SCALAR)
        if self._stepper is None:
            x_new = rk4(self._f, t0, self._x, u, self.dt, self.substeps)
        else:  # compiled, same floats (smc_gym.jit)
            x_new = self._stepper(t0, self._x, u)
        return x_new, (u, aux)

    def _commit(self, live, bad, x_new, extra):
        self._k += 1
        if bad:  # the state and clock stay the last finite ones
            return None, 0.0, False, False
        u, aux = extra
        u_prev = self._u
        self._x = x_new
        self._t = t1 = self._k * self.dt
        self._u = u
        ep = self._ep
        noise = None
        if self.noise_dim:
            block, i = self._noise_block, self._noise_i
            if block is not None and i < NOISE_BLOCK:  # _noise's common case, one frame less
                noise = block[i]
                self._noise_i = i + 1
            else:
                noise = self._noise()
        self._aux = aux = self._update_aux(aux, x_new, u, ep, noise, SCALAR)
        self._ref = ref = self._ref_obj(t1, SCALAR)
        # the outputs at t1
        comps = self._observe(t1, x_new, aux, u, ref, ep, SCALAR)
        reward = float(self._reward(t1, x_new, u, u_prev, ref, ep, SCALAR))
        terminated = self._termination(x_new, ref, SCALAR) if self._terminates else False
        # a finite sum has finite terms (inf/NaN propagate); an overflowing one is checked term by term
        if not math.isfinite(sum(comps, reward)) and not (all(map(math.isfinite, comps)) and math.isfinite(reward)):
            return None, 0.0, False, True
        self._last_obs = obs = np.array(comps, dtype=F64)
        return obs, reward, terminated, False

    def _step_infos(self, live, diverged, beyond, terminated, truncated, extra) -> dict:
        if terminated or truncated:
            self._end_episode()
        if diverged:  # the last finite state, the control applied over the step, t_(k+1)
            info = self._info(control=extra[0], t=self._k * self.dt)
            info["diverged"] = True
            info["termination"] = reason(beyond)
            return info
        info = self._info()
        if terminated:
            info["termination"] = "task"
        if self._history is not None:
            self._record()
        return info

    def _end_episode(self) -> None:
        self._over = True

    def _record(self) -> None:
        self._history.append((self._t, list(self._x), list(self._ref[0]), list(self._u)))
        if self.render_mode == "human":
            self.render()

    # ------------------------------------------------------------------------- internals
    def _reset_needed(self) -> str:
        if self._over is None:
            return f"{self.env_id}: call reset() before step()"
        return (
            f"{self.env_id}: the episode has ended (terminated or truncated at t = {self._k * self.dt:.6g} s, "
            f"step {self._k} of {self.max_steps}); call reset() before step()"
        )

    def _actuate(self, u: list, t, aux: list, ep, xp) -> tuple[list, list]:
        """Actuator model between the clipped action and the plant, decided once per step at t_k.

        Returns ``(u_plant, aux)``: the physical control the plant receives over the step
        (reported as ``info["control"]``) and the updated sensor/actuator states (e.g. the
        applied voltages). Default: the clipped action itself.
        """
        return u, aux

    def _noise(self):
        if self.noise_dim == 0:
            return None
        if self._noise_block is None or self._noise_i >= NOISE_BLOCK:
            self._noise_block = self.np_random.normal(size=(NOISE_BLOCK, self.noise_dim)).tolist()
            self._noise_i = 0
        n = self._noise_block[self._noise_i]
        self._noise_i += 1
        return n

    def _make_obs(self) -> np.ndarray:
        comps = self._observe(self._t, self._x, self._aux, self._u, self._ref, self._ep, SCALAR)
        return np.array(comps, dtype=F64)

    def _info(self, control=None, t=None) -> dict:
        u = self._u if control is None else control
        x, r = self._x, self._ref[0]
        d = self._disturbance(self._t, x, u, self._ep, SCALAR)
        # one float64 buffer, handed out as views (one array call instead of one per array)
        if self._plant_arrays:
            flat = np.array([*x, *r, *u, *d, *self._info_values(d)], dtype=F64)
        else:
            flat = np.array([*x, *r, *u, *d], dtype=F64)
        i = len(x)
        j = i + len(r)
        k = j + len(u)
        m = k + len(d)
        info = {
            "t": self._t if t is None else t,
            "state": flat[:i],
            "reference": flat[i:j],
            "control": flat[j:k],
            "disturbance": flat[k:m],
            "diverged": False,
        }
        if self._plant_arrays:
            for name, size in self.info_arrays:
                info[name] = flat[m:m + size]
                m += size
            if self._extra:
                info.update(self._extra_info())
            for name, size in self.info_after:
                info[name] = flat[m:m + size]
                m += size
        elif self._extra:
            info.update(self._extra_info())
        return info

    # -------------------------------------------------------------------------- rendering
    # render() and close(): smc_gym.render.RenderedEnv (a Renderer drawing _draw)
    def _draw(self, canvas) -> None:
        """Default drawing: each tracked position against its reference over time."""
        from smc_gym.render import draw_tracking

        draw_tracking(canvas, env_id=self.env_id, scenario=self.scenario.name, t=self._t, hist=self._history,
                      idx=self.position_index, names=[self.state_names[i] for i in self.position_index])
