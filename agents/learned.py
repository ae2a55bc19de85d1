"""Learned policies shipped with smc-gym, loaded by stable names ("<plant>/residual", "<plant>/rl").

Each shipped model is a folder ``agents/trained/<plant>_<kind>/`` with

* ``policy.json``: plain-JSON description (algorithm, network, spaces, observation entries
  kept, residual base/scale/agent period or the action rescaling, observation normalisation
  statistics, sha256 of the weights, the run it came from);
* ``policy.pth``: the SB3 policy's ``state_dict`` (tensors only), loaded with
  ``torch.load(weights_only=True)`` into a freshly built SB3 policy: nothing is unpickled
  but tensors, so a shipped file cannot run code;
* ``run.json``, ``config.yml``: the training run's metadata and resolved config;
* ``eval.json``: the evaluation metrics recorded at export (reproduced by the tests).

Policies act on the PLAIN env's observation (``smc_gym/CartPole-v0``, ...):

* ``residual``: runs its base SMC inside, exactly as :class:`smc_gym.wrappers.ResidualSMC`:
  the base is called every control step, the agent every ``agent_period`` steps (its action
  held in between), ``u = clip(u_base + scale * clip(a, -1, 1), low, high)``; the USV one is
  per follower (``agent="usv_1"`` on the PettingZoo env), and on the stacked single-agent view
  (``smc_gym/USVFormation-v0``, no ``agent``) it acts for each follower on its own slice of
  the observation, as the parameter-shared training did;
* ``rl``: maps the observation to the physical action (``low + (a + 1)(high - low)/2``); a
  policy trained with the run key ``action_repeat`` = k (``policy.json`` ``action_repeat``,
  absent: 1) calls its actor every k control steps and holds its output in between, as the
  training wrapper :class:`train.shaping.ActionRepeat` held it: ``act(obs)`` is still called at
  every control step.

Actions are deterministic (the mean of the Gaussian / the actor's output).

Seeds: an entry may ship several training seeds. Seed 0 is the folder above,
``agents/trained/<plant>_<kind>/``, and keeps the name ``"<plant>/<kind>"`` (fixed before
evaluation, never picked as the best on the test suite); seed k >= 1 is
``agents/trained/<plant>_<kind>_s<k>/`` (same files). ``"<plant>/<kind>#k"`` loads seed k
(``#0`` is the seed-0 folder, the very same weights as ``"<plant>/<kind>"``). The ``#k`` names
are listed (:func:`shipped_policies`, so ``agents.list_policies`` and the leaderboard) only when
the entry ships at least two seeds, and then for exactly the seeds whose folder holds a
``policy.json`` and a ``policy.pth``; a ``#k`` whose folder is missing raises an
:class:`~smc_gym.errors.UnknownPolicyError` naming that folder.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from agents.registry import seed_number, split_seed
from agents.sb3_net import ACTIVATIONS, rebuild_policy  # noqa: F401 - ACTIVATIONS: the one table, re-exported
from smc_gym.errors import ConfigError, UnknownPolicyError, check_keys
from smc_gym.wrappers.residual import HeldResidual, check_period

TRAINED_DIR = Path(__file__).resolve().parent / "trained"
KINDS = ("residual", "rl")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class SB3Actor:
    """A deterministic SB3 policy rebuilt from ``policy.json`` + ``policy.pth`` (tensors only)."""

    def __init__(self, folder: str | Path) -> None:
        import torch
        from gymnasium import spaces

        folder = Path(folder)
        self.folder = folder
        self.meta = meta = json.loads((folder / "policy.json").read_text())
        weights = folder / "policy.pth"
        if meta.get("sha256") and _sha256(weights) != meta["sha256"]:
            raise ConfigError(f"{weights}: sha256 differs from policy.json (corrupt or replaced file)")
        obs_space = spaces.Box(-np.inf, np.inf, shape=(int(meta["obs_dim"]),), dtype=np.float64)
        act_space = spaces.Box(-1.0, 1.0, shape=(int(meta["act_dim"]),), dtype=np.float32)
        algo = meta["algo"]
        if algo not in ("ppo", "sac", "td3"):
            raise ConfigError(f"{folder}: unknown algo {algo!r}")
        state = torch.load(weights, map_location="cpu", weights_only=True)
        # the one SB3 rebuild (agents.sb3_net, shared with user checkpoints): fresh policy,
        # activation names from the one table, strict load, evaluation mode
        self.policy = rebuild_policy(algo, obs_space, act_space, state, meta.get("policy_kwargs") or {}, where=str(folder))
        # PPO's deterministic action is the actor head's mean: evaluated in float64 (below), so
        # that a shipped policy's trajectories do not depend on the CPU's float32 kernels (with
        # SB3's float32 forward, an AVX-512 machine changed a recorded cart-pole chattering
        # index by 1.9e-4 relative: sliding-mode loops amplify one-ulp action differences)
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.torch_layers import FlattenExtractor

        self._f64 = (algo == "ppo" and isinstance(self.policy.action_dist, DiagGaussianDistribution)
                     and isinstance(self.policy.pi_features_extractor, FlattenExtractor))
        if self._f64:
            self.policy.double()
        norm = meta.get("obs_norm")
        self._norm = None
        if norm:
            self._norm = (np.asarray(norm["mean"]), np.sqrt(np.asarray(norm["var"]) + float(norm["epsilon"])), float(norm["clip_obs"]))
        self.obs_indices = None if meta.get("obs_indices") is None else np.asarray(meta["obs_indices"], dtype=np.int64)

    def __call__(self, agent_obs: np.ndarray) -> np.ndarray:
        """Agent action(s) in [-1, 1] for one (n,) or a batch (N, n) of agent observations."""
        o = np.asarray(agent_obs, dtype=np.float64)
        if self.obs_indices is not None:
            o = o[..., self.obs_indices]
        if self._norm is not None:
            mean, std, clip = self._norm
            o = np.clip((o - mean) / std, -clip, clip)
        if self._f64:
            import torch

            with torch.no_grad():
                x = torch.as_tensor(np.atleast_2d(o), dtype=torch.float64)
                # Box observations: SB3's preprocessing is only a float32 cast, skipped here
                mean = self.policy.action_net(self.policy.mlp_extractor.forward_actor(self.policy.pi_features_extractor(x)))
            a = mean.numpy().reshape(o.shape[:-1] + (-1,))
        else:
            a, _ = self.policy.predict(o, deterministic=True)
        # rounded to float32, the dtype of the agent's Box: the same action an SB3 agent submits
        # to the residual env (the wrapper-semantics test checks this bitwise)
        return np.clip(np.asarray(a, dtype=np.float32).astype(np.float64), -1.0, 1.0)


@lru_cache(maxsize=16)
def load_actor(folder: str) -> SB3Actor:
    return SB3Actor(folder)


def _action_box(env: Any, agent: Any):
    if agent is not None and callable(getattr(env, "action_space", None)):
        return env.action_space(agent)
    if getattr(env, "num_envs", None) is not None and hasattr(env, "single_action_space"):
        return env.single_action_space
    return env.action_space


class ResidualPolicy:
    """Base SMC + shipped residual agent; see the module docstring."""

    def __init__(self, env: Any, folder: str | Path, agent: Any = None) -> None:
        # agents.registry directly, not the `agents` facade (which imports this module); the
        # registry does not import this module (the facade registers shipped_policies with it)
        from agents.registry import make_policy

        self.actor = load_actor(str(folder))
        r = self.actor.meta["residual"]
        self.base_name = r["base"]
        self.base = make_policy(self.base_name, env) if agent is None else make_policy(self.base_name, env, agent=agent)
        box = _action_box(env, agent)
        self._low, self._high = np.asarray(box.low, np.float64), np.asarray(box.high, np.float64)
        scale = np.asarray(r["scale"], dtype=np.float64)
        # a per-follower (parameter-shared) residual on the stacked single-agent USV view:
        # the one actor acts for every follower on its own slice of the observation
        n_f = getattr(getattr(env, "unwrapped", env), "n_followers", None)
        act_dim = int(self.actor.meta["act_dim"])
        self._followers = int(n_f) if agent is None and n_f and int(n_f) > 1 and act_dim * int(n_f) == self._high.shape[-1] else None
        if self._followers:
            scale = np.tile(np.broadcast_to(scale, (act_dim,)), self._followers)
        self.scale = np.broadcast_to(scale, self._high.shape).copy()
        self.period = int(r["agent_period"])
        self.base_action_in_obs = bool(r.get("base_action_in_obs", True))
        self.num_envs = getattr(env, "num_envs", None)
        self.agent = agent
        # the one residual composition and agent-period hold (ResidualSMC's, policy side)
        self._hold = HeldResidual(self.scale, self._low, self._high, self.period, self.num_envs)
        self.reset()

    def reset(self, indices: Any = None) -> None:
        if indices is None or self.num_envs is None:
            self.base.reset()
        else:
            self.base.reset(indices)
        self._hold.reset(indices)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        u_base = np.asarray(self.base.act(obs), dtype=np.float64)
        if self._followers and self.num_envs is None:
            n = self._followers

            def followers(_mask: Any) -> np.ndarray:
                o_f, u_f = obs.reshape(n, -1), (u_base / self._high).reshape(n, -1)
                a_obs = np.concatenate([o_f, u_f], axis=-1) if self.base_action_in_obs else o_f
                # one actor call per follower: bitwise the per-agent policy (a batched float32
                # matmul rounds differently)
                return np.concatenate([self.actor(a_obs[i]) for i in range(n)])

            return self._hold.control(u_base, followers)
        agent_obs = np.concatenate([obs, u_base / self._high], axis=-1) if self.base_action_in_obs else obs
        return self._hold.control(u_base, lambda new: self.actor(agent_obs if new is None else agent_obs[new]))

    def __call__(self, obs):
        return self.act(obs)


class RLPolicy:
    """Shipped pure-RL agent: observation -> physical action; see the module docstring.

    ``action_repeat`` (control steps per actor call, from ``policy.json``; 1 when absent, as
    every folder exported before the key existed): counting the ``act`` calls ``k`` since
    ``reset()``, the actor runs when ``k % action_repeat == 0`` and its action is held in
    between (batched: one counter per env, ``reset(indices)`` restarts some). The QTR and
    hover recipes use 10 (an agent decision every 10 ms at dt = 1 ms; train/hyperparams/
    qtr_rl_repeat.smc.yml, docs/training.md#pure-rl-with-action-repeat)."""

    def __init__(self, env: Any, folder: str | Path, agent: Any = None) -> None:
        self.actor = load_actor(str(folder))
        box = _action_box(env, agent)
        self._low, self._high = np.asarray(box.low, np.float64), np.asarray(box.high, np.float64)
        self.num_envs = getattr(env, "num_envs", None)
        self.action_repeat = check_period(self.actor.meta.get("action_repeat", 1), f"{Path(folder).name} action_repeat")
        # the hold of the residual policies with a unit scale, no limits and a zero base: the
        # held output is the actor's action itself (0.0 + a == a)
        self._hold = HeldResidual(1.0, -np.inf, np.inf, self.action_repeat, self.num_envs) if self.action_repeat > 1 else None

    def reset(self, indices: Any = None) -> None:
        """Restart the action-repeat counter(s) (stateless with ``action_repeat`` 1)."""
        if self._hold is not None:
            self._hold.reset(indices)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if self._hold is None:
            a = self.actor(obs)
        else:
            zero = np.zeros(obs.shape[:-1] + (int(self.actor.meta["act_dim"]),))
            a = self._hold.control(zero, lambda new: self.actor(obs if new is None else obs[new]))
        return self._low + (a + 1.0) * 0.5 * (self._high - self._low)

    def __call__(self, obs):
        return self.act(obs)


def seed_folder(plant: str, kind: str, seed: int = 0) -> Path:
    """Folder of seed ``seed`` of a shipped entry: ``<plant>_<kind>/`` for 0, ``<plant>_<kind>_s<k>/`` else."""
    return TRAINED_DIR / (f"{plant}_{kind}" if seed == 0 else f"{plant}_{kind}_s{seed}")


def _shipped(folder: Path) -> bool:
    return (folder / "policy.json").exists() and (folder / "policy.pth").exists()


def shipped_seeds(plant: str, kind: str) -> list[int]:
    """The seeds of ``<plant>/<kind>`` whose folder holds a model, ascending (``[]``: not shipped)."""
    seeds = [0] if _shipped(seed_folder(plant, kind)) else []
    prefix = f"{plant}_{kind}_s"
    if TRAINED_DIR.is_dir():
        for d in TRAINED_DIR.iterdir():
            k = seed_number(d.name[len(prefix):]) if d.name.startswith(prefix) else None
            if k is not None and k > 0 and _shipped(d):
                seeds.append(k)
    return sorted(seeds)


def shipped_folders(plant: str) -> dict[str, Path]:
    """{kind: folder} of the models shipped for ``plant`` (seed 0, ``agents/trained/<plant>_<kind>/``)."""
    return {kind: seed_folder(plant, kind) for kind in KINDS if _shipped(seed_folder(plant, kind))}


def _factory(kind: str, folder: Path) -> Callable[..., Any]:
    cls = ResidualPolicy if kind == "residual" else RLPolicy

    def factory(env: Any, **kwargs: Any) -> Any:
        check_keys(kwargs, ("agent",), f"{folder.name} (shipped {kind} policy)")
        return cls(env, folder, agent=kwargs.get("agent"))

    factory.__doc__ = f"Shipped {kind} policy from {folder} (see agents.learned)."
    return factory


def shipped_policies(plant: str) -> dict[str, Callable[..., Any]]:
    """{"residual": factory, "rl": factory} for the models shipped for ``plant`` (may be empty),
    plus ``"<kind>#k"`` for each shipped seed k of an entry that ships at least two seeds."""
    out = {kind: _factory(kind, folder) for kind, folder in shipped_folders(plant).items()}
    for kind in KINDS:
        seeds = shipped_seeds(plant, kind)
        if len(seeds) >= 2:
            out.update({f"{kind}#{k}": _factory(kind, seed_folder(plant, kind, k)) for k in seeds})
    return out


def resolve_seed(plant: str, ctrl: str) -> Callable[..., Any] | None:
    """Factory of ``"<kind>#k"`` for ``plant`` (listed or not: ``#0`` of a one-seed entry);
    None when ``ctrl`` is not a shipped kind's seed name; an UnknownPolicyError naming the
    missing folder when seed k is not shipped (a malformed suffix raises in split_seed)."""
    kind, k = split_seed(ctrl)
    if kind not in KINDS or k is None:
        return None
    folder = seed_folder(plant, kind, k)
    if not _shipped(folder):
        raise UnknownPolicyError(
            f"policy '{plant}/{ctrl}': seed {k} of '{plant}/{kind}' is not shipped: {folder} has no policy.json "
            f"and policy.pth; shipped seeds: {shipped_seeds(plant, kind)} (seed 0 is {seed_folder(plant, kind).name}/, "
            f"seed k >= 1 is {plant}_{kind}_s<k>/)")
    return _factory(kind, folder)


shipped_policies.resolve = resolve_seed  # type: ignore[attr-defined] - read by agents.registry.make_policy
