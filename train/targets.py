"""What ``--env`` trains, and the table of training targets.

:func:`resolve_env` turns ``--env`` (and ``--base``) into the run's ``spec`` (recorded in
run.json): ``kind`` ``"rl"`` (a plain id, pure RL), ``"residual"`` (a residual id, or a plain
id with ``--base``) or ``"multiagent"`` (``usv_formation_v0``: parameter-shared residual over
the USV followers). :data:`TARGETS` maps each kind to its :class:`TrainingTarget`, the one
interface the runner and the exporter use (no other module branches on the kind):

* ``build_vec_env(spec, run, seed, n_envs, vec)``: the SB3 VecEnv of the training envs
  (``vec``: ``native``, the batched path of :mod:`train.native`, ``dummy`` or ``subproc``);
* ``native_refusal(spec, run, n_envs)``: why ``--vec native`` cannot train the config, or None
  (:func:`choose_vec` picks the mode);
* ``build_evaluator(spec, run)``: the periodic/final evaluator (``evaluator(model) -> dict``);
* ``make_env(spec, run, scenario, training)``: one env of the run (a gym env, or the
  follower-wise PettingZoo parallel env), as the run builds it (the shaping terms only with
  ``training``);
* ``make_training_env(spec, run, rank, seed)``: training sub-env ``rank`` as the vec env
  builds it (seed range, scenario mixture);
* ``policy_dims(spec, cfg)``: (observation size, action size) of the policy it trains;
* ``single_env``: the policy acts on one gym env (its model files get the leaderboard's
  ``<zip>.json`` sidecar; the multi-agent policy acts on each follower's observation);
* ``uses_eval_env_kwargs``: its evaluation envs merge ``eval_env_kwargs`` over ``env_kwargs``.
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym

import smc_gym
from smc_gym.errors import ConfigError

MULTIAGENT_IDS = ("usv_formation_v0",)
#: ``--vec``: the batched training env of the run (train.native), or SB3's Dummy/SubprocVecEnv
VEC_MODES = ("native", "dummy", "subproc")


def default_vec(spec: dict[str, Any]) -> str:
    """``--vec`` when none is given: ``native`` for the smc_gym ids and the multi-agent USV
    (each has a batched training path), ``dummy`` for any other registered id."""
    if spec.get("kind") == "multiagent" or str(spec.get("env_id", "")).startswith("smc_gym/"):
        return "native"
    return "dummy"


#: without ``--vec``, the native batch is chosen when every mixture member gets at least this many
#: envs: measured on the 2-core machine (docs/training.md#the-native-batched-path---vec-native), the
#: native vector envs step slower than the single envs below about 16 envs per member (cart-pole
#: residual PPO, 2 members, learn fps: 8 envs native 774 vs dummy 1500; 64 envs 4838 vs 2815).
NATIVE_MIN_ENVS_PER_MEMBER = 16


def choose_vec(spec: dict[str, Any], run: Any, n_envs: int, vec: str | None) -> str:
    """The vec mode a run trains on: ``vec`` as given (``native`` refused with the reason
    when it cannot train this config), or, when none is given, :func:`default_vec`: ``native``
    when it can train the config with :data:`NATIVE_MIN_ENVS_PER_MEMBER` envs per mixture member
    or more, else ``dummy``."""
    if vec is not None and vec not in VEC_MODES:
        raise ConfigError(f"--vec {vec!r}: must be one of {list(VEC_MODES)}")
    mode = vec or default_vec(spec)
    if mode != "native":
        return mode
    why = target_of(spec).native_refusal(spec, run, n_envs)
    if why and vec == "native":
        raise ConfigError(why)
    if vec is None and not why:
        from train.envs import train_mixture

        if n_envs < NATIVE_MIN_ENVS_PER_MEMBER * len(train_mixture(run)):
            return "dummy"
    return "dummy" if why else "native"


def plant_of(env_id: str) -> str:
    if env_id in MULTIAGENT_IDS:
        return "usv"
    if env_id in smc_gym.RESIDUAL_ENVS:
        env_id = smc_gym.RESIDUAL_ENVS[env_id][0]
    entry = smc_gym.ENVS.get(env_id)
    if entry is None:
        return ""
    mod = entry[0].split(":")[0].rsplit(".", 1)[-1]
    return {"usv_single": "usv"}.get(mod, mod)


def resolve_env(env_id: str, base: str | None) -> dict[str, Any]:
    """What to build for ``--env`` (and ``--base``): residual, pure RL, or multi-agent residual."""
    if env_id in MULTIAGENT_IDS:
        from train.multiagent import USV_SCALE

        return {"kind": "multiagent", "env_id": env_id, "base": base or "usv/asofntsmc",
                "scale": list(USV_SCALE), "agent_period": 1}
    if env_id in smc_gym.RESIDUAL_ENVS:
        base_id, default_base, scale, period = smc_gym.RESIDUAL_ENVS[env_id]
        return {"kind": "residual", "env_id": env_id, "base_id": base_id, "base": base or default_base,
                "scale": list(scale), "agent_period": int(period)}
    if env_id not in gym.registry:
        raise ConfigError(
            f"unknown env id {env_id!r}; residual ids: {sorted(smc_gym.RESIDUAL_ENVS)}, plain ids: "
            f"{sorted(smc_gym.ENVS)}, multi-agent: {list(MULTIAGENT_IDS)}"
        )
    if base is not None:
        # a plain id with --base: residual training on that id with its residual id's scale/period
        for rid, (base_id, _b, scale, period) in smc_gym.RESIDUAL_ENVS.items():
            if base_id == env_id:
                return {"kind": "residual", "env_id": rid, "base_id": base_id, "base": base,
                        "scale": list(scale), "agent_period": int(period)}
        raise ConfigError(f"--base needs a residual-capable env; {env_id!r} has no residual id")
    return {"kind": "rl", "env_id": env_id}



# ----------------------------------------------------------------------------- the targets
class TrainingTarget(Protocol):
    """One kind of training (see the module docstring)."""

    kind: str
    single_env: bool
    uses_eval_env_kwargs: bool

    def build_vec_env(self, spec: dict[str, Any], run: Any, seed: int, n_envs: int, vec: str): ...

    def native_refusal(self, spec: dict[str, Any], run: Any, n_envs: int) -> str | None: ...

    def build_evaluator(self, spec: dict[str, Any], run: Any): ...

    def make_env(self, spec: dict[str, Any], run: Any, scenario: str | None, training: bool): ...

    def make_training_env(self, spec: dict[str, Any], run: Any, rank: int, seed: int): ...

    def policy_dims(self, spec: dict[str, Any], cfg: dict[str, Any]) -> tuple[int, int]: ...


class SingleAgentTarget:
    """Single-agent RL (``rl``) or residual RL (``residual``) on one gym env per sub-env."""

    single_env = True
    uses_eval_env_kwargs = True

    def __init__(self, kind: str) -> None:
        self.kind = kind

    def build_vec_env(self, spec: dict[str, Any], run: Any, seed: int, n_envs: int, vec: str):
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        from train.envs import train_env_fn

        if vec == "native":
            from train.native import build_native_vec_env

            return build_native_vec_env(spec, run, seed, n_envs)
        sub = vec == "subproc" and n_envs > 1
        fns = [train_env_fn(spec, run, i, seed, in_subprocess=sub) for i in range(n_envs)]
        if sub:
            return SubprocVecEnv(fns, start_method="forkserver")
        if vec not in VEC_MODES:
            raise ConfigError(f"--vec must be one of {list(VEC_MODES)}, got {vec!r}")
        return DummyVecEnv(fns)

    def native_refusal(self, spec: dict[str, Any], run: Any, n_envs: int) -> str | None:
        from train.native import native_refusal

        return native_refusal(spec, run, n_envs)

    def build_evaluator(self, spec: dict[str, Any], run: Any):
        from train.evaluation import Evaluator

        return Evaluator(spec, run)

    def make_env(self, spec: dict[str, Any], run: Any, scenario: str | None, training: bool):
        from train.envs import make_single_env
        from train.shaping import action_repeat_of

        action_repeat_of(run, spec.get("kind", self.kind))  # > 1 on a residual run: refused (train.validate builds this)
        return make_single_env(spec, scenario, run, training=training)

    def make_training_env(self, spec: dict[str, Any], run: Any, rank: int, seed: int):
        from train.envs import train_env_fn

        return train_env_fn(spec, run, int(rank), seed, in_subprocess=False)()

    def policy_dims(self, spec: dict[str, Any], cfg: dict[str, Any]) -> tuple[int, int]:
        from train.envs import make_single_env

        env = make_single_env(spec, (cfg.get("train_scenarios") or [None])[0], cfg, training=False)
        obs_dim, act_dim = int(env.observation_space.shape[0]), int(env.action_space.shape[0])
        env.close()
        return obs_dim, act_dim


class MultiAgentTarget:
    """Parameter-shared residual over the USV followers (:mod:`train.multiagent`)."""

    kind = "multiagent"
    single_env = False  # its parameter-shared observation is not a single-env checkpoint's
    uses_eval_env_kwargs = False  # its evaluator builds the formations from env_kwargs

    def build_vec_env(self, spec: dict[str, Any], run: Any, seed: int, n_envs: int, vec: str):
        from train.multiagent import make_multiagent_vec_env

        return make_multiagent_vec_env(spec, run, seed, n_envs, vec)

    def native_refusal(self, spec: dict[str, Any], run: Any, n_envs: int) -> str | None:
        from train.multiagent import USV_RESIDUAL_ID
        from train.native import native_refusal

        if gym.spec(USV_RESIDUAL_ID).vector_entry_point is None:
            return f"--vec native needs the vector env of {USV_RESIDUAL_ID}; use --vec dummy"
        return native_refusal(spec, run, n_envs)

    def build_evaluator(self, spec: dict[str, Any], run: Any):
        from train.multiagent import MultiAgentEvaluator

        return MultiAgentEvaluator(spec, run)

    def make_env(self, spec: dict[str, Any], run: Any, scenario: str | None, training: bool):
        from train.multiagent import make_residual_parallel
        from train.shaping import action_repeat_of

        action_repeat_of(run, self.kind)  # > 1 refused: the formation's agent_period holds the action
        return make_residual_parallel(spec, run, scenario, training=training)

    def make_training_env(self, spec: dict[str, Any], run: Any, rank: int, seed: int):
        """The formation(s) of the training mixture (each formation is one vec-env copy)."""
        from train.envs import train_mixture
        from train.multiagent import ScenarioMixtureParallel, make_residual_parallel

        members = [make_residual_parallel(spec, r, sc, training=True, seed=seed + k)
                   for k, (sc, r) in enumerate(train_mixture(run))]
        return members[0] if len(members) == 1 else ScenarioMixtureParallel(members, seed=seed)

    def policy_dims(self, spec: dict[str, Any], cfg: dict[str, Any]) -> tuple[int, int]:
        from train.multiagent import make_residual_parallel

        par = make_residual_parallel(spec, cfg, (cfg.get("train_scenarios") or [None])[0], training=False)
        a0 = par.possible_agents[0]
        return int(par.observation_space(a0).shape[0]), int(par.action_space(a0).shape[0])


TARGETS: dict[str, TrainingTarget] = {
    "rl": SingleAgentTarget("rl"),
    "residual": SingleAgentTarget("residual"),
    "multiagent": MultiAgentTarget(),
}


def target_of(spec: dict[str, Any]) -> TrainingTarget:
    """The training target of a run's ``spec`` (its ``kind``); any other kind is built as a
    plain id (``rl``), as smc-train always did."""
    return TARGETS.get(spec.get("kind"), TARGETS["rl"])
