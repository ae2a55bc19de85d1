"""Parameter-shared residual training over every USV follower (``smc-train --env usv_formation_v0``).

:class:`ResidualParallelEnv` is the parallel analogue of :class:`smc_gym.wrappers.ResidualSMC`:
one base controller per follower (``agents.make_policy(base, par_env, agent=a)``), called
every control step on that follower's observation; the agent of follower ``a`` acts in
``Box(-1, 1, (3,))`` every ``agent_period`` control steps and the applied control is
``clip(u_base_a + scale * a_a)``. Its observation is the follower's observation plus
``u_base_a / tau_max``. A zero residual reproduces the base controllers exactly.

For SB3 the formations become a VecEnv with one entry per follower, so one policy is trained
on every follower's experience (parameter sharing), ``n_envs`` formations x F followers
entries: by default (``--vec native``) one batch of the USV residual vector env
(:class:`FollowerView` under :class:`train.native.TrainingVectorEnv`), with ``--vec dummy``
(or ``subproc``) SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(...,
base_class="stable_baselines3")`` of the parallel env; with one training scenario both give the
same transitions (tests/test_train_native.py). Training episodes are reset with seeds drawn from
``train_seed_range`` (as in :mod:`train.envs`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from smc_gym.errors import ConfigError
from train.envs import train_mixture
from train.evaluation import Evaluator, eval_plan, step_iae, step_variation
from train.run_config import RunConfig

try:  # pettingzoo is a core dependency; keep the import error readable
    from pettingzoo import ParallelEnv
except ImportError as exc:  # pragma: no cover
    raise ImportError("train.multiagent needs pettingzoo (pip install pettingzoo)") from exc

USV_SCALE = (200.0, 200.0, 50.0)  # N, N, N m per follower (as smc_gym/USVFormationResidual-v0)


class ResidualParallelEnv(ParallelEnv):
    """Residual wrapper over a PettingZoo parallel env; see the module docstring."""

    metadata = {"name": "usv_formation_residual_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        par_env: Any,
        base: str = "usv/asofntsmc",
        scale: Any = USV_SCALE,
        agent_period: int = 1,
        base_action_in_obs: bool = True,
        seed_range: tuple[int, int] | None = None,
        seed: int | None = None,
        chatter_coef: float = 0.0,
        action_coef: float = 0.0,
    ) -> None:
        import agents

        self.par = par_env
        self.possible_agents = list(par_env.possible_agents)
        self.agents: list[str] = []
        self.base_name = base
        self.base = {a: agents.make_policy(base, par_env, agent=a) for a in self.possible_agents}
        a0 = self.possible_agents[0]
        box = par_env.action_space(a0)
        self._low, self._high = np.asarray(box.low, np.float64), np.asarray(box.high, np.float64)
        self.scale = np.broadcast_to(np.asarray(scale, np.float64), self._high.shape).copy()
        if int(agent_period) != agent_period or agent_period < 1:
            raise ValueError(f"agent_period must be an integer >= 1, got {agent_period!r}")
        self.agent_period = int(agent_period)
        self.base_action_in_obs = bool(base_action_in_obs)
        n = par_env.observation_space(a0).shape[0] + (self._high.shape[0] if base_action_in_obs else 0)
        self._obs_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
        self._act_space = spaces.Box(-1.0, 1.0, shape=self._high.shape, dtype=np.float32)
        self.seed_range = seed_range
        self._seed_rng = np.random.default_rng(seed)
        self.chatter_coef = float(chatter_coef)
        self.action_coef = float(action_coef)  # reward - coef * dt_agent * mean(a^2) per follower
        self._u_base: dict[str, np.ndarray] = {}
        self._u_prev: dict[str, np.ndarray] = {}
        self.render_mode = None

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space

    @property
    def unwrapped(self):
        return self.par

    def state(self) -> np.ndarray:
        return self.par.state()

    def _agent_obs(self, obs: dict) -> dict:
        if not self.base_action_in_obs:
            return obs
        return {a: np.concatenate([o, self._u_base[a] / self._high]) for a, o in obs.items()}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if self.seed_range is not None:
            if seed is not None:
                self._seed_rng = np.random.default_rng(seed)
            seed = int(self._seed_rng.integers(*self.seed_range))
        obs, infos = self.par.reset(seed=seed, options=options)
        self.agents = list(self.par.agents)
        self._u_prev = {}
        for a in self.possible_agents:
            self.base[a].reset()
        self._u_base = {a: np.asarray(self.base[a].act(obs[a]), np.float64) for a in obs}
        for a in infos:
            infos[a]["episode_seed"] = seed
        return self._agent_obs(obs), infos

    def step(self, actions: dict):
        from smc_gym.wrappers.residual import (  # the one residual composition
            apply_residual,
            residual_delta,
        )

        delta = {a: residual_delta(actions[a], self.scale) for a in self.agents}
        total = dict.fromkeys(self.agents, 0.0)
        for _ in range(self.agent_period):
            u = {a: apply_residual(self._u_base[a], delta[a], self._low, self._high) for a in self.agents}
            obs, rew, term, trunc, infos = self.par.step(u)
            for a, r in rew.items():
                total[a] = total.get(a, 0.0) + float(r)
            for a in obs:
                self._u_base[a] = np.asarray(self.base[a].act(obs[a]), np.float64)
                infos[a]["base_action"] = self._u_base[a].copy()
            if not self.par.agents:
                break
        if self.action_coef > 0:
            dt_a = float(self.par.dt) * self.agent_period
            for a in total:
                act = np.clip(np.asarray(actions[a], np.float64), -1.0, 1.0)
                total[a] -= self.action_coef * dt_a * float(np.mean(act * act))
        if self.chatter_coef > 0:
            for a in total:
                c = np.asarray(infos[a]["control"], np.float64)
                if a in self._u_prev:
                    total[a] -= self.chatter_coef * float(np.sum(np.abs(c - self._u_prev[a]) / self._high))
                self._u_prev[a] = c
        self.agents = list(self.par.agents)
        return self._agent_obs(obs), total, term, trunc, infos

    def close(self) -> None:
        self.par.close()

    # episode-seed generator state, for checkpoints
    def get_seed_state(self) -> dict:
        return self._seed_rng.bit_generator.state

    def set_seed_state(self, state: dict) -> None:
        self._seed_rng.bit_generator.state = state


def make_residual_parallel(spec: dict[str, Any], run: RunConfig | Mapping[str, Any], scenario: str | None,
                           training: bool, seed: int | None = None) -> ResidualParallelEnv:
    from smc_gym.envs import usv_formation_v0

    run = RunConfig.of(run)
    kw = dict(run.env_kwargs or {})
    if scenario is not None:
        kw["scenario"] = scenario
    par = usv_formation_v0.parallel_env(**kw)
    return ResidualParallelEnv(
        par, base=spec["base"], scale=spec.get("scale") or USV_SCALE, agent_period=int(spec.get("agent_period", 1)),
        seed_range=tuple(run.train_seed_range or (0, 900)) if training else None, seed=seed,
        chatter_coef=float(run.chatter_coef or 0.0) if training else 0.0,
        action_coef=float(run.action_coef or 0.0) if training else 0.0,
        base_action_in_obs=bool(run.base_action_in_obs),
    )


class ScenarioMixtureParallel(ParallelEnv):
    """One of several :class:`ResidualParallelEnv` (same agents and spaces) per episode, drawn
    from the reset seed's generator: the parallel analogue of :class:`train.shaping.ScenarioMixture`,
    so that parameter-shared training covers every member of ``train_mixture(run)``."""

    metadata = ResidualParallelEnv.metadata

    def __init__(self, members: list[ResidualParallelEnv], seed: int | None = None) -> None:
        a0 = members[0].possible_agents
        if any(m.possible_agents != a0 for m in members):
            raise ValueError("every scenario of a USV training mixture needs the same followers")
        self.members = members
        self.possible_agents = list(a0)
        self._rng = np.random.default_rng(None if seed is None else [int(seed), 1])
        self.current = members[0]
        self.render_mode = None

    @property
    def agents(self) -> list[str]:
        return self.current.agents

    def observation_space(self, agent: str) -> spaces.Box:
        return self.members[0].observation_space(agent)

    def action_space(self, agent: str) -> spaces.Box:
        return self.members[0].action_space(agent)

    @property
    def unwrapped(self):
        return self.current.par

    def state(self) -> np.ndarray:
        return self.current.state()

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:  # a stream apart from the members' episode-seed generators
            self._rng = np.random.default_rng([int(seed), 1])
        self.current = self.members[int(self._rng.integers(len(self.members)))]
        return self.current.reset(seed=seed, options=options)

    def step(self, actions: dict):
        return self.current.step(actions)

    def close(self) -> None:
        for m in self.members:
            m.close()

    def get_seed_state(self) -> dict:
        return {"mixture": self._rng.bit_generator.state, "members": [m.get_seed_state() for m in self.members]}

    def set_seed_state(self, state: dict) -> None:
        self._rng.bit_generator.state = state["mixture"]
        for m, st in zip(self.members, state["members"]):
            m.set_seed_state(st)


USV_RESIDUAL_ID = "smc_gym/USVFormationResidual-v0"  # its native vector env: the batched formations


class FollowerView:
    """``n`` formations of the USV residual vector env (``DISABLED`` autoreset) as (n, F)
    follower entries: a member of :class:`train.native.TrainingVectorEnv` with ``group=F``.

    Follower a's entry is what :class:`ResidualParallelEnv` gives the shared policy: its
    observation, then (``base_action_in_obs``) its base action over ``tau_max``; its action
    is its residual in [-1, 1] (3,); its reward the task's per-follower reward
    (:meth:`smc_gym.envs.usv_task.FormationTask.rewards` of its formation error and control,
    0 when the formation diverged); the flags are the formation's. ``step`` takes (n, F, 3)
    and returns (n, F, ...) arrays and per-entry infos (``t``, ``control``, ... as (n, F, ...));
    ``reset(seed, options)`` is the vector env's, per formation."""

    def __init__(self, venv: Any) -> None:
        self.venv = venv
        inner = venv.env
        self.F, self.n_obs, self.agents = int(inner.n_followers), int(inner.n_obs), list(inner.agents)
        self.task, self.dt, self.num_envs = inner.task, float(inner.dt), int(venv.num_envs)
        self.metadata = venv.metadata
        extra = int(venv.single_observation_space.shape[0]) - self.F * self.n_obs  # 3 F base actions, or 0
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(self.n_obs + extra // self.F,),
                                                   dtype=np.float64)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.high = np.asarray(inner.single_action_space.high, np.float64)[:3]

    def _obs(self, o: np.ndarray) -> np.ndarray:
        n, F, d = o.shape[0], self.F, self.n_obs
        own = o[:, : F * d].reshape(n, F, d)
        if o.shape[1] == F * d:
            return own
        return np.concatenate([own, o[:, F * d:].reshape(n, F, -1)], axis=2)

    def _entries(self, info: dict[str, Any]) -> dict[str, Any]:
        ag = info.get("agents") or {}
        out: dict[str, Any] = {}
        for key in ag.get(self.agents[0], {}):
            if key.startswith("_") or not all(key in ag.get(a, {}) for a in self.agents):
                continue
            out[key] = np.stack([np.asarray(ag[a][key]) for a in self.agents], axis=1)
        return out

    def _rewards(self, ent: dict[str, Any], n: int) -> np.ndarray:
        z = np.transpose(ent["formation_error"], (2, 1, 0))  # (3, F, n)
        u = np.transpose(ent["control"], (2, 1, 0))
        r = np.asarray(self.task.rewards([z], [u], self.dt)[0]).T  # (n, F)
        return np.where(np.asarray(ent.get("diverged", np.zeros((n, self.F))), dtype=bool), 0.0, r)

    def step(self, actions: np.ndarray):
        n = self.num_envs
        o, _, te, tr, info = self.venv.step(np.asarray(actions).reshape(n, 3 * self.F))
        ent = self._entries(info)
        rep = np.ones((1, self.F), dtype=bool)
        return self._obs(o), self._rewards(ent, n), np.asarray(te)[:, None] & rep, np.asarray(tr)[:, None] & rep, ent

    def reset(self, *, seed: Any = None, options: dict | None = None):
        o, info = self.venv.reset(seed=seed, options=options)
        return self._obs(o), self._entries(info)

    def close(self) -> None:
        self.venv.close()


def make_native_multiagent_vec_env(spec: dict[str, Any], run: RunConfig | Mapping[str, Any], seed: int, n_envs: int):
    """``--vec native``: ``n_envs`` formations x F followers as N F SB3 entries of one batch
    (:class:`train.native.TrainingVectorEnv` over :class:`FollowerView` members; the mixture,
    seed range and the chatter/action terms as :func:`make_residual_parallel`'s)."""
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    from train import native

    run = RunConfig.of(run)
    why = native.native_refusal(spec, run, n_envs)
    if why:
        raise ConfigError(why)
    members = []
    for scenario, r, rows in native.mixture_slots(run, n_envs):
        kw = dict(r.env_kwargs or {})
        if scenario is not None:
            kw["scenario"] = scenario
        venv = FollowerView(gym.make_vec(
            USV_RESIDUAL_ID, num_envs=len(rows), vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.DISABLED, base=spec["base"], scale=list(spec.get("scale") or USV_SCALE),
            agent_period=int(spec.get("agent_period", 1)), base_action_in_obs=bool(r.base_action_in_obs), **kw))
        # the parallel env's terms only (no absolute-error / termination terms there)
        shaping = native.BatchShaping(r.replace(abs_error_coef=0.0, termination_penalty=0.0), len(rows) * venv.F,
                                      venv.high, venv.dt * int(spec.get("agent_period", 1)), action_first=True)
        members.append((venv, rows, shaping))
    lo, hi = run.train_seed_range or (0, 900)
    tv = native.TrainingVectorEnv(members, None, (int(lo), int(hi)), native.slot_seeds(seed, n_envs), "native",
                                  group=members[0][0].F)
    return native.NativeSB3VecEnv(tv)


def make_multiagent_vec_env(spec: dict[str, Any], run: RunConfig | Mapping[str, Any], seed: int, n_envs: int,
                            vec: str):
    """SB3 VecEnv with one entry per follower of ``n_envs`` formations (parameter sharing):
    ``vec="native"`` the batched formations (:func:`make_native_multiagent_vec_env`), else
    SuperSuit's conversion of the parallel env (``dummy``: in-process, ``subproc``: 2 processes)."""
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecMonitor

    spec.setdefault("scale", list(USV_SCALE))
    spec.setdefault("agent_period", 1)
    if vec == "native":
        return make_native_multiagent_vec_env(spec, run, seed, n_envs)
    members = [make_residual_parallel(spec, r, scen, training=True, seed=int(seed) + k)
               for k, (scen, r) in enumerate(train_mixture(run))]
    par = members[0] if len(members) == 1 else ScenarioMixtureParallel(members, seed=int(seed))
    venv = ss.pettingzoo_env_to_vec_env_v1(par)
    num_cpus = 0 if vec == "dummy" else min(2, n_envs)
    venv = ss.concat_vec_envs_v1(venv, int(n_envs), num_cpus=num_cpus, base_class="stable_baselines3")
    return VecMonitor(_Seedable(venv))


def _seedable_cls():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class Seedable(VecEnvWrapper):
        """SuperSuit's SB3 wrapper has no ``seed()`` (SB3 calls it): keep the seed for the next reset."""

        def __init__(self, venv) -> None:
            super().__init__(venv)
            self._seed: int | None = None

        def seed(self, seed: int | None = None):
            self._seed = seed
            return [seed] * self.num_envs

        def reset(self):
            seed, self._seed = self._seed, None
            if seed is None:
                return self.venv.reset()
            # SuperSuit's SB3VecEnvWrapper.reset(seed) calls its missing seed(): go one level down
            obs, self.venv.reset_infos = self.venv.venv.reset(seed=seed)
            return obs

        def step_wait(self):
            return self.venv.step_wait()

    return Seedable


def _Seedable(venv):  # noqa: N802 - a class built lazily (SB3 imported on use)
    return _seedable_cls()(venv)


class MultiAgentEvaluator(Evaluator):
    """Deterministic shared policy on every follower over the fixed (scenario, seed) plan.

    ``return``: sum over followers of the env reward; ``iae``: sum over followers and axes of
    dt |eta_i - (eta_L + E_iL)|; ``ci``: sum over followers of sum|tau_k - tau_(k-1)| / T.
    """

    def __init__(self, spec: dict[str, Any], run: RunConfig | Mapping[str, Any]) -> None:
        run = RunConfig.of(run)
        self.plan = eval_plan(run)
        self.envs = {sc: make_residual_parallel(spec, run, sc, training=False) for sc, _ in self.plan}

    def episode(self, env: ResidualParallelEnv, predict, seed: int) -> dict[str, Any]:  # type: ignore[override]
        obs, infos = env.reset(seed=seed)
        ret = iae = tv = 0.0
        t_end, u_prev = 0.0, {}
        n = 0
        diverged = False
        while env.agents:
            names = list(obs)
            acts = predict(np.stack([obs[a] for a in names]))
            obs, rew, term, trunc, infos = env.step({a: acts[i] for i, a in enumerate(names)})
            n += 1
            t = float(next(iter(infos.values()))["t"])
            for a, inf in infos.items():
                ret += float(rew.get(a, 0.0))
                e = np.asarray(inf["state"])[:3] - np.asarray(inf["reference"])
                iae += step_iae(e, t - t_end)
                u = np.asarray(inf["control"], np.float64)
                if a in u_prev:
                    tv += step_variation(u_prev[a], u)
                u_prev[a] = u
                diverged |= bool(inf.get("diverged", False))
            t_end = t
        return {"return": ret, "iae": iae, "ci": tv / max(t_end, 1e-12), "steps": n, "diverged": diverged}

