"""Single-agent Gymnasium view of the USV formation (``gym.make("smc_gym/USVFormation-v0")``)."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from smc_gym.envs.base import action_list
from smc_gym.envs.step import protocol_step
from smc_gym.envs.usv_formation import USVFormationParallelEnv
from smc_gym.errors import InvalidActionError
from smc_gym.render import RealTimeMetadata


class USVFormationGymEnv(gym.Env):
    """## Description

    The USV leader-follower formation of :class:`~smc_gym.envs.usv_formation.
    USVFormationParallelEnv` (see its env card for the dynamics, disturbances,
    per-agent observation layout and rewards) as one Gymnasium env that controls all N
    followers at once (a centralised controller, or the stacked paper controllers:
    ``agents.make_policy("usv/asofntsmc", env)``).

    ## Action Space

    ``Box((3N,), float64)``: [tau_1, ..., tau_N], each the body-frame [tau_u (N), tau_v (N),
    tau_r (N m)] with |tau_u|, |tau_v| <= 2500 N, |tau_r| <= 1000 N m (clipped). Wrong
    shape/type or NaN/inf raise ``InvalidActionError`` (a ``ValueError``).

    ## Observation Space

    ``Box(-inf, inf, (N n_obs,), float64)``: the followers' observations concatenated in
    agent order (usv_1 first); n_obs = 13 + 12 D (37 for the paper's two followers).

    ## Rewards

    The sum of the followers' rewards.

    ## Episode End

    Terminated when the parallel env terminates (divergence, ``info["diverged"]``),
    truncated at the scenario's duration.

    ## Info

    ``t``, ``diverged``, and the per-agent arrays concatenated in agent order: ``state``
    (6N), ``reference`` (3N), ``formation_error`` (3N), ``control`` (3N), ``disturbance``
    (6N), ``acceleration`` (3N); ``agents``: the per-agent info dicts, whose arrays are views
    of those (one fresh buffer per step).

    ## Arguments

    Those of the parallel env: ``gym.make("smc_gym/USVFormation-v0", scenario="usv_paper_ex1",
    dt=0.01, substeps=10, duration=None, disturbance_scale=None, deltaD_mode=None,
    max_cycles=None, render_mode=None)`` (``max_cycles``: PettingZoo's step limit, truncating
    at whichever of it and the duration comes first).

    ## Version History

    * v0: initial release (docs/usv.md).
    """

    # render_fps = 1 / dt of the parallel env (one frame per step plays in real time)
    metadata: ClassVar[dict] = RealTimeMetadata({"render_modes": ["human", "rgb_array"]}, dt_attr="par.dt",
                                                default_dt=USVFormationParallelEnv.default_dt)
    env_id: ClassVar[str] = "smc_gym/USVFormation-v0"

    def __init__(self, scenario=None, *, render_mode: str | None = None, **kwargs: Any) -> None:
        self.par = USVFormationParallelEnv(scenario, render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        self.agents = list(self.par.possible_agents)
        self.n_followers = len(self.agents)
        # entries of info["state"] that info["reference"] tracks: each follower's eta (x, y, psi)
        self.position_index = tuple(6 * i + c for i in range(self.n_followers) for c in range(3))
        self.n_obs = self.par.nominal.obs_size
        high = np.tile(self.par._act_high, self.n_followers)
        self._act_low, self._act_high = -high, high
        self._lo_list, self._hi_list = (-high).tolist(), high.tolist()
        self._splits = tuple(slice(3 * i, 3 * i + 3) for i in range(self.n_followers))  # follower i's tau in the action
        self._first = self.agents[0]
        self.action_space = spaces.Box(-high, high, dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.n_obs * self.n_followers,), dtype=np.float64)

    @property
    def dt(self) -> float:
        return self.par.dt

    @property
    def nominal(self):
        return self.par.nominal

    @property
    def scenario(self):
        return self.par.scenario

    @property
    def duration(self) -> float:
        return self.par.duration

    @property
    def substeps(self) -> int:
        return self.par.substeps

    @property
    def max_steps(self) -> int:
        return self.par.max_steps

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        _, infos = self.par.reset(seed=seed, options=options)
        self._np_random = self.par.np_random  # one random stream: the parallel env's
        return self.par._last_obs.copy(), self._stack(infos)

    def step(self, action):
        par = self.par
        if not par.agents:
            raise gym.error.ResetNeeded(par.reset_needed_message().replace(par.env_id, self.env_id, 1))
        # the parallel env's step protocol (smc_gym.envs.step.protocol_step), this view's check
        obs, rew, terminated, truncated, infos = protocol_step(par, action, check=self._check)
        return obs, float(sum(rew)), terminated, truncated and not terminated, self._stack(infos)

    def _check(self, action) -> list[list[float]]:
        """The stacked action validated and clipped, split per follower (the parallel env's layout)."""
        try:
            u = action_list(action, self._act_low, self._act_high, self._lo_list, self._hi_list, self.env_id)
        except InvalidActionError as exc:
            raise InvalidActionError(
                f"{exc} (expected the {self.n_followers} followers' body-frame [tau_u, tau_v, tau_r] stacked in the "
                f"order {self.agents})"
            ) from None
        return [u[s] for s in self._splits]

    def _stack(self, infos: dict) -> dict:
        """The per-agent infos concatenated in agent order: each array of all agents is one
        view of the buffer the per-agent arrays view (``_flat``, laid out key by key over the
        agents: :meth:`~USVFormationParallelEnv._infos`)."""
        first = infos[self._first]
        out = {"t": first["t"], "diverged": first["diverged"]}
        flat = self.par._flat
        for key, span in self.par._key_spans:
            out[key] = flat[span]
        out["disturbance_scale"] = first["disturbance_scale"]
        if "termination" in first:
            out["termination"] = first["termination"]
        out["agents"] = infos
        return out

    def state(self) -> np.ndarray:
        return self.par.state()

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()
