"""Residual RL: an agent learns a correction added to a sliding-mode controller's action.

The agent acts in ``Box(-1, 1, (m,))``; the applied control is
``clip(u_base + scale * clip(a, -1, 1))`` to the actuator limits (:func:`compose`, the one
place the formula is written), where ``u_base`` is the base controller's action on the env's
observation. The base controller runs every control step (its internal states, ESO,
integrators, adaptive gains, evolve exactly as in the baseline: it is called once per control
step, on the same observations), so a zero residual reproduces the baseline's trajectory
bitwise. With ``agent_period = k`` the agent acts every k control steps (its action held,
rewards summed), because the attitude envs run at 1 kHz.

The agent's observation is the env's observation plus, if ``base_action_in_obs``, the base
action normalised by the actuator limits. ``info`` is the base env's info of the last
control step (same keys and instants), plus ``base_action`` (the last u_base applied).

This module is the lowest layer: it never builds a base controller. The registered
``...Residual-v0`` ids are made by ``agents.residual_envs.make_residual_env`` (their entry
point, a string in :mod:`smc_gym.registration`), which builds the base policy from its
registry name and passes it to :class:`ResidualSMC`; batched, by
``agents.residual_envs.make_residual_vec_env`` into
:class:`smc_gym.wrappers.residual_vector.ResidualVectorSMC`, which shares the helpers below
(spaces, scale, period, action check, agent observation). The same formula and hold, seen from
the policy side (a residual run acting on the plain env), are :class:`HeldResidual`. Each
registered id's env card is :func:`residual_card`, filled in with that id's defaults.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from smc_gym.errors import InvalidActionError


def residual_delta(a: Any, scale: Any) -> np.ndarray:
    """The correction ``scale * clip(a, -1, 1)`` (float64) of agent action(s) ``a``, held over
    an agent period; ``a`` of shape (m,) or a batch (N, m), ``scale`` (m,) or a scalar."""
    return scale * np.clip(np.asarray(a).astype(np.float64), -1.0, 1.0)


def apply_residual(u_base: Any, delta: Any, low: Any, high: Any) -> np.ndarray:
    """The applied control ``clip(u_base + delta, low, high)`` (``minimum(maximum(.))``)."""
    return np.minimum(np.maximum(u_base + delta, low), high)


def compose(u_base: Any, a: Any, scale: Any, low: Any, high: Any) -> np.ndarray:
    """The residual composition ``clip(u_base + scale * clip(a, -1, 1), low, high)``: the
    control applied for base action ``u_base`` and agent action ``a`` (float64, same floats
    as :func:`apply_residual` of :func:`residual_delta`)."""
    return apply_residual(u_base, residual_delta(a, scale), low, high)


# ------------------------------------------------------------- shared by the single and batched wrappers
def residual_spaces(obs_box: Any, act_box: Any, base_action_in_obs: bool, who: str):
    """``(action_space, observation_space, low, high)`` of a residual env over a plain env with
    observation Box ``obs_box`` and finite action Box ``act_box`` (physical units): the agent
    acts in ``Box(-1, 1, (m,), float32)`` and observes the plain observation, then (with
    ``base_action_in_obs``) the m entries ``u_base / high``; ``low``, ``high`` the actuator
    limits (float64)."""
    if not isinstance(act_box, spaces.Box) or not np.all(np.isfinite(act_box.high)):
        raise TypeError(f"{who} needs a finite Box action space")
    m = act_box.shape[0]
    action_space = spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
    if base_action_in_obs:
        observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_box.shape[0] + m,), dtype=np.float64)
    else:
        observation_space = obs_box
    return action_space, observation_space, act_box.low.astype(np.float64), act_box.high.astype(np.float64)


def residual_scale(scale: Any, m: int, who: str) -> np.ndarray:
    """The scale (m,) per action entry, in the action's physical unit: a scalar applies to every
    entry, a vector whose length divides m (one vessel of the stacked USV view) is tiled."""
    scale = np.atleast_1d(np.asarray(scale, dtype=np.float64))
    if scale.size not in (1, m) and m % scale.size == 0:
        scale = np.tile(scale, m // scale.size)  # a per-vessel scale, tiled over the followers
    out = np.broadcast_to(scale, (m,)).copy()
    if not np.all(np.isfinite(out)) or np.any(out < 0):
        raise ValueError(f"{who}: scale must be finite and >= 0, got {scale!r}")
    return out


def check_period(agent_period: Any, who: str) -> int:
    """``agent_period`` (control steps per agent step) as an int >= 1, else a ValueError."""
    if int(agent_period) != agent_period or agent_period < 1:
        raise ValueError(f"{who}: agent_period must be an integer >= 1, got {agent_period!r}")
    return int(agent_period)


def check_residual_action(action: Any, shape: tuple, who: Any) -> np.ndarray:
    """``action`` as an array, if it is a finite real array of ``shape`` (one env's (m,) or a
    batch's (N, m)); else an :class:`~smc_gym.errors.InvalidActionError` naming ``who`` (a
    string, or a callable returning it: evaluated only then)."""
    a = np.asarray(action)
    if a.dtype.kind not in "iuf" or a.shape != shape or not np.all(np.isfinite(a)):
        raise InvalidActionError(
            f"{who() if callable(who) else who}: residual action must be a finite real array of shape {shape} "
            f"in [-1, 1], got {action!r}"
        )
    return a


def agent_observation(obs: np.ndarray, u_base: np.ndarray, high: np.ndarray, with_base: bool) -> np.ndarray:
    """What the agent observes: the plain observation(s), then ``u_base / high`` if ``with_base``
    (last axis; one env's (n,) or a batch's (N, n))."""
    if not with_base:
        return obs
    return np.concatenate([obs, u_base / high], axis=-1)


class HeldResidual:
    """The agent-period hold on the policy side: a residual run acting on the plain env.

    Exactly :class:`ResidualSMC`'s timing: counting the control steps ``k`` since reset, the
    agent acts when ``k % period == 0`` and its correction (:func:`residual_delta`) is held in
    between; the control is :func:`apply_residual`. Single (``num_envs=None``) or batched, one
    counter per env (``reset(indices)`` restarts some).
    """

    def __init__(self, scale: Any, low: Any, high: Any, period: int, num_envs: int | None = None) -> None:
        self.scale, self.low, self.high = scale, low, high
        self.period = int(period)
        self.num_envs = num_envs
        self.reset()

    def reset(self, indices: Any = None) -> None:
        if indices is None or self.num_envs is None:
            self.k: Any = 0 if self.num_envs is None else np.zeros(self.num_envs, dtype=np.int64)
            self.delta: np.ndarray | None = None
        else:
            self.k[indices] = 0

    def control(self, u_base: np.ndarray, agent: Any) -> np.ndarray:
        """The control of this control step. ``agent(mask)`` returns the agent action(s), called
        only on agent steps: single, ``mask`` is None; batched, the envs whose agent acts."""
        if self.num_envs is None:
            if self.k % self.period == 0 or self.delta is None:
                self.delta = residual_delta(agent(None), self.scale)
        else:
            new = self.k % self.period == 0
            if self.delta is None:
                self.delta = np.zeros_like(u_base)
                new[:] = True
            if new.any():
                self.delta[new] = residual_delta(agent(new), self.scale)
        self.k += 1
        return apply_residual(u_base, self.delta, self.low, self.high)


# ------------------------------------------------------------------------------------ env card
def _name_unit(entry: str) -> tuple[str, str]:
    """``"theta [rad]"`` -> ``("theta", "rad")``; no bracket: dimensionless ``"1"``."""
    name, _, unit = entry.partition(" [")
    return name, unit.rstrip("]") or "1"


def _num(v: float) -> str:
    return f"{v:g}"


def residual_card(
    residual_id: str,
    plain_id: str,
    base: str,
    scale: tuple[float, ...],
    agent_period: int,
    obs_names: tuple[str, ...],
    action_names: tuple[str, ...],
    plain_obs_text: str = "",
    dt: float | None = None,
    vector: bool = False,
) -> str:
    """The env card of a residual id with its registered defaults (``help(gym.make(residual_id))``;
    ``vector``: of its batched form, ``help(gym.make_vec(residual_id, ...))``).

    ``obs_names`` / ``action_names``: the plain env's entries as ``"name [unit]"``; with no
    ``obs_names`` (the stacked USV view), ``action_names`` are one follower's, ``scale`` is per
    follower and ``plain_obs_text`` describes the plain observation. ``dt``: the plain env's
    default control period (s), or None.
    """
    m = len(action_names)
    acts = [_name_unit(a) for a in action_names]
    scales = [_num(scale[k] if len(scale) > 1 else scale[0]) for k in range(m)]
    if obs_names:
        n = len(obs_names)
        obs_rows = [f"| {i} | {a} | {u} |" for i, (a, u) in enumerate(map(_name_unit, obs_names))]
        obs_rows += [f"| {n + k} | base action {a} / its actuator limit | 1 |" for k, (a, _) in enumerate(acts)]
        obs_box, act_box, idx = f"({n + m},)", f"({m},)", str
    else:  # one follower's actions, stacked over the followers f = 0, 1, ...
        obs_rows = ["| 0 .. n-1 | the plain observation (n entries, below) | see below |",
                    f"| n + {m} f + k | base action k of follower f / its actuator limit | 1 |"]
        obs_box, act_box = f"(n + {m} F,)", f"({m} F,)"
        idx = (lambda k: f"{m} f + {k}")  # noqa: E731
    act_rows = [f"| {idx(k)} | residual on {a} | {scales[k]} {u} |" for k, (a, u) in enumerate(acts)]
    table = "\n    ".join
    every = " for each of the F followers, stacked in agent order" if not obs_names else ""
    seconds = f" ({_num(agent_period * dt)} s at dt = {_num(dt)} s)" if dt else ""
    if vector:
        head = (f"Residual-RL vector env card: ``{residual_id}``, N envs batched (row i of every array is "
                f"env i).\n\n    ``gym.make_vec(\"{residual_id}\", num_envs=N, vectorization_mode=\"vector_entry_point\", "
                f"autoreset_mode=...)``;\n    the same numbers as N ``gym.make(\"{residual_id}\")`` envs seeded "
                f"``seed + i``.")
        plain_card = f'``help(gym.make("{plain_id}").unwrapped)``'
    else:
        head = f'Residual-RL env card: ``{residual_id}`` (``gym.make("{residual_id}", ...)``).'
        plain_card = "``help(env.unwrapped)``"
    return f"""{head}

    ## Description

    An agent learns a correction added to the sliding-mode controller ``{base}`` on
    ``{plain_id}`` (residual RL). Plant, dynamics, disturbances, scenario, rewards and info are
    the plain env's: its card is {plain_card}. This card says what the
    agent observes and commands, the base, the scale and the period (the registered defaults).

    ## Action Space

    ``Box(-1, 1, {act_box}, float32)``: the residual ``a``{every}. The control applied is
    ``clip(u_base + scale * clip(a, -1, 1), low, high)`` (``compose``) in the plain env's unit,
    ``low``, ``high`` its actuator limits. ``scale`` per entry (``scale=``: a scalar, one value
    per entry{', or per follower' if not obs_names else ''}):

    | idx | residual | scale |
    | --- | --- | --- |
    {table(act_rows)}

    A wrong shape or a non-finite entry raises ``InvalidActionError`` (a ``ValueError``).

    ## Observation Space

    ``Box(-inf, inf, {obs_box}, float64)``: the plain observation, then the base action
    normalised (``base_action_in_obs=True``; False: the plain observation only):

    | idx | observation | unit |
    | --- | --- | --- |
    {table(obs_rows)}
{plain_obs_text}
    ## Base

    ``{base}`` (``base=``: another registered policy name, ``base_kwargs=``: its gains), built
    for the plain env{' as one batched policy' if vector else ''} and called on every control step on
    the baseline's observations (a zero residual is the baseline, bitwise); reset with its env,
    for exactly the envs that reset.

    ## Period

    ``agent_period`` = {agent_period} control step(s) per agent step{seconds}: the residual is
    held, the rewards summed, ``info`` is the last control step's plus ``base_action`` (that
    step's base action). An episode that ends within the period ends the agent step there.

    ## Episode End

    The plain env's: termination, divergence, truncation at the scenario's duration.

    ## Arguments

    ``base``, ``base_kwargs``, ``scale``, ``agent_period``, ``base_action_in_obs``{', ``autoreset_mode``' if vector else ''},
    and every kwarg of the plain env (``scenario=``, ``duration=``, ``disturbance_scale=``, ...).

    ## Version History

    * v0: initial release (:class:`smc_gym.wrappers.ResidualSMC`{', :class:`smc_gym.wrappers.ResidualVectorSMC`' if vector else ''}).
    """


class ResidualSMC(gym.Wrapper):
    """Residual-RL env card: an agent corrects a sliding-mode controller (``...Residual-v0`` ids).

    ``gym.make`` of a registered residual id returns this wrapper's subclass for that id
    (``agents.residual_envs.CartPoleResidual``, ...), so ``help(env)`` is that id's own card
    (:func:`residual_card`: its base, scale, period, observation and action layout);
    ``help(env.unwrapped)`` is the plain env's card (plant, units, scenario, reward, info);
    this wrapper changes only what the agent sees and commands:

    * **Observation**: the plain env's observation, then (``base_action_in_obs``, default) the
      base action ``u_base / action_high`` (m entries, in [-1, 1] inside the actuator box).
    * **Action**: ``Box(-1, 1, (m,))``, the residual ``a``; the control applied is
      ``clip(u_base + scale * clip(a, -1, 1), low, high)`` (:func:`compose`), in the plain
      env's physical unit (N, N m, ...).
    * **Base**: ``base_policy``, any object with ``reset()`` and ``act(obs)`` built for ``env``,
      called on every control step (a zero residual is the baseline, bitwise). The registered
      ids build it from a policy name, ``base=`` (``base_kwargs=`` its gains).
    * **Scale**: ``scale`` per action entry, in the action's physical unit; a scalar applies to
      every entry, a vector whose length divides the action's (one vessel of the stacked USV
      view) is tiled.
    * **Period**: ``agent_period`` control steps per agent step (k >= 1): the residual is held,
      the rewards summed, ``info`` is the last control step's plus ``base_action``.

    Defaults of the registered ids (``smc_gym.registration.RESIDUAL_ENVS``; every kwarg of the
    plain env passes through ``gym.make``, and ``base=``, ``base_kwargs=``, ``scale=``,
    ``agent_period=``, ``base_action_in_obs=`` override these):

    ==================================  ========================  ======================  ======
    id (``smc_gym/...``)                base                      scale                   period
    ==================================  ========================  ======================  ======
    ``CartPoleResidual-v0``             ``cartpole/ftsmc_sta``    5 N                     1
    ``QTRAttitudeResidual-v0``          ``qtr/lfntsm_eso``        2 N m per axis          10
    ``QuanserHover3DOFResidual-v0``     ``hover/mstw``            0.2 N m per axis        10
    ``USVFormationResidual-v0``         ``usv/asofntsmc``         200 N, 200 N, 50 N m    1
    ==================================  ========================  ======================  ======

    (per follower for the USV; the QTR and hover envs run at 1 kHz, hence the period 10.)

    Args:
        env: an smc_gym single-agent env (physical action Box).
        base_policy: a policy with ``reset()`` and ``act(obs)`` built for ``env``.
        scale: residual scale per action entry (see above).
        agent_period: control steps per agent step (k >= 1).
        base_action_in_obs: append u_base / action_high to the agent's observation.
    """

    def __init__(
        self,
        env: gym.Env,
        base_policy: Any,
        scale: Any = 1.0,
        agent_period: int = 1,
        base_action_in_obs: bool = True,
    ) -> None:
        super().__init__(env)
        self.action_space, self.observation_space, self._low, self._high = residual_spaces(
            env.observation_space, env.action_space, base_action_in_obs, "ResidualSMC")
        self.scale = residual_scale(scale, self._high.shape[0], "ResidualSMC")
        self.agent_period = check_period(agent_period, "ResidualSMC")
        self.base_policy = base_policy
        self.base_action_in_obs = bool(base_action_in_obs)
        self._u_base: np.ndarray | None = None
        self._obs: np.ndarray | None = None

    def _agent_obs(self, obs: np.ndarray) -> np.ndarray:
        return agent_observation(obs, self._u_base, self._high, self.base_action_in_obs)

    def _who(self) -> str:
        return f"ResidualSMC({self.env.unwrapped.spec.id if self.env.unwrapped.spec else self.env})"

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.base_policy.reset()
        self._u_base = np.asarray(self.base_policy.act(obs), dtype=np.float64)
        self._obs = obs
        return self._agent_obs(obs), info

    def step(self, action):
        if self._u_base is None:
            raise gym.error.ResetNeeded("ResidualSMC: call reset() before step()")
        a = check_residual_action(action, self.action_space.shape, self._who)
        delta = residual_delta(a, self.scale)
        total = 0.0
        for _ in range(self.agent_period):
            u = apply_residual(self._u_base, delta, self._low, self._high)
            obs, r, terminated, truncated, info = self.env.step(u)
            total += float(r)
            info["base_action"] = self._u_base.copy()
            self._obs = obs
            self._u_base = np.asarray(self.base_policy.act(obs), dtype=np.float64)
            if terminated or truncated:
                break
        return self._agent_obs(obs), total, terminated, truncated, info

