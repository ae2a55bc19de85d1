"""SB3 checkpoints and ``smc-train`` run folders as policies on the PLAIN env.

:func:`load_run` is the public call: a run folder (or a zip) -> a policy with ``reset()`` /
``act(obs)``, like :func:`agents.make_policy`. The checkpoint is read by
:mod:`agents.checkpoint` (no code runs, bounded memory), its network rebuilt by
:mod:`agents.sb3_net`; ``eval.checkpoints`` re-exports all of it for the leaderboard
(``smc-eval leaderboard --policy NAME=PATH[:ENV_ID]``, PATH a zip or a run folder).
``load_run(run, env, step=N)`` loads checkpoint N (``checkpoints/step_<N>/``) of a run with its
own normalisation statistics, as the learning curves (:mod:`eval.curves`) score it.
"""

from __future__ import annotations

import dataclasses
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.checkpoint import (
    MAX_FILE_BYTES,
    CheckpointSpec,
    UnsafeCheckpointError,
    _read_file,
    file_sha256,
    load_json,
    read_checkpoint,
    read_sidecar,
    resolve_spec,
    sidecar_path,
)
from agents.sb3_net import infer_algo, infer_net_arch, rebuild_policy
from smc_gym.wrappers.residual import HeldResidual

RUN_MODEL_FILES = ("best_model.zip", "model.zip")  # in a run folder, in this order of preference
CKPT_DIR = "checkpoints"  # train.checkpoint's folder of step_<N>/ checkpoints
VECNORMALIZE_KEYS = ("vn_obs_mean", "vn_obs_var", "vn_clip_obs", "vn_epsilon")  # in a checkpoint's arrays.npz


def agent_spaces(spec: CheckpointSpec, env):
    """The observation and action spaces the agent was trained with."""
    from gymnasium import spaces

    box = env.action_space
    m = box.shape[0]
    n = env.observation_space.shape[0]
    if spec.residual:
        n = n + m if spec.base_action_in_obs else n
    if spec.obs_indices is not None:
        if any(not -n <= i < n for i in spec.obs_indices):
            raise ValueError(f"obs_indices {list(spec.obs_indices)} out of range for an observation of size {n}")
        n = len(spec.obs_indices)
    obs_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
    if spec.residual or spec.rescale_action:
        return obs_space, spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
    return (env.observation_space if spec.obs_indices is None else obs_space), box


def build_network(weights: dict, spec: CheckpointSpec, env, where: str | None = None):
    """A fresh SB3 policy for the env's spaces with the checkpoint's weights (strict)."""
    sd = weights["state_dict"]
    algo = (spec.algo or infer_algo(sd)).upper()
    net_arch = spec.net_arch if spec.net_arch is not None else infer_net_arch(sd, algo)
    obs_space, act_space = agent_spaces(spec, env)
    pk = {"net_arch": net_arch, "activation_fn": spec.activation_fn}
    return rebuild_policy(algo, obs_space, act_space, sd, pk, where=where or f"checkpoint for {spec.trained_env_id}")


class CheckpointPolicy:
    """A loaded checkpoint acting on the PLAIN env at the control rate (``reset``/``act``).

    The agent sees ``obs[obs_indices]`` normalised with the VecNormalize statistics
    (``clip((o - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``). Residual:
    ``u = clip(u_base + scale * clip(a, -1, 1))`` with the base controller called every
    control step and the agent every ``agent_period`` steps on ``[obs, u_base / action_high]``
    - exactly what :class:`smc_gym.wrappers.residual.ResidualSMC` does (the same
    :class:`smc_gym.wrappers.residual.HeldResidual` composition and hold). Pure RL with
    ``rescale_action``: ``u = low + (clip(a, -1, 1) + 1) (high - low) / 2``.
    """

    def __init__(self, net, spec: CheckpointSpec, env) -> None:
        self.net, self.spec = net, spec
        self.low = env.action_space.low.astype(np.float64)
        self.high = env.action_space.high.astype(np.float64)
        m = self.high.shape[0]
        self.base = None
        if spec.residual:
            # agents.registry directly, not the `agents` facade (which imports this module)
            from agents.registry import make_policy

            try:
                self.base = make_policy(spec.base, env, **dict(spec.base_kwargs))
            except (TypeError, KeyError) as exc:  # unknown policy name or gains
                raise ValueError(f"base {spec.base!r} with base_kwargs {spec.base_kwargs}: {exc}") from exc
            scale = np.atleast_1d(np.asarray(spec.scale if spec.scale is not None else 1.0, dtype=np.float64))
            if m % scale.size:
                raise ValueError(f"scale has {scale.size} entries; the env's action has {m}")
            # as ResidualSMC: one entry for all, one per entry, or a per-vessel scale tiled
            self.scale = np.broadcast_to(np.tile(scale, m // scale.size) if scale.size not in (1, m) else scale, (m,))
            # the one residual composition and agent-period hold (ResidualSMC's, policy side)
            self._hold = HeldResidual(self.scale, self.low, self.high, spec.agent_period)
        self.mean = None if spec.obs_mean is None else np.asarray(spec.obs_mean, dtype=np.float64)
        self.var = None if spec.obs_var is None else np.asarray(spec.obs_var, dtype=np.float64)
        n = agent_spaces(spec, env)[0].shape[0]
        for k, v in (("obs_mean", self.mean), ("obs_var", self.var)):
            if v is not None and v.shape != (n,):
                raise ValueError(f"{k} has {v.size} entries; the agent observation has {n}")
        self._idx = None if spec.obs_indices is None else list(spec.obs_indices)
        self.reset()

    def reset(self, indices: Any = None) -> None:
        self._k = 0
        self._held: np.ndarray | None = None
        if self.base is not None:
            self.base.reset()
            self._hold.reset()

    def _agent(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        if self._idx is not None:
            o = o[self._idx]
        if self.mean is not None and self.var is not None:
            o = np.clip((o - self.mean) / np.sqrt(self.var + self.spec.epsilon), -self.spec.clip_obs, self.spec.clip_obs)
        a, _ = self.net.predict(o, deterministic=True)
        return np.asarray(a, dtype=np.float64).reshape(-1)

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self.base is None:
            if self._k % self.spec.agent_period == 0:
                a = self._agent(obs)
                if self.spec.rescale_action:
                    a = self.low + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (self.high - self.low)
                self._held = a
            self._k += 1
            return self._held.copy()
        u_base = np.asarray(self.base.act(obs), dtype=np.float64)

        def agent(_mask: Any) -> np.ndarray:  # called on agent steps only
            ao = np.concatenate([obs, u_base / self.high]) if self.spec.base_action_in_obs else np.asarray(obs)
            return self._agent(ao)

        return self._hold.control(u_base, agent)

    def __call__(self, obs):
        return self.act(obs)


def build_policy(weights: dict, spec: CheckpointSpec, env, where: str | None = None) -> CheckpointPolicy:
    return CheckpointPolicy(build_network(weights, spec, env, where), spec, env)


def run_checkpoint(path: str | os.PathLike) -> str:
    """The zip a PATH names: the zip itself, or in a run folder ``best_model.zip`` if present,
    else ``model.zip``."""
    p = os.fspath(path)
    if os.path.isdir(p):
        for name in RUN_MODEL_FILES:
            if os.path.isfile(os.path.join(p, name)):
                return os.path.join(p, name)
        raise FileNotFoundError(f"{p}: a run folder needs {' or '.join(RUN_MODEL_FILES)} (found: {sorted(os.listdir(p))[:12]})")
    if not os.path.isfile(p):
        raise FileNotFoundError(f"no such file or run folder {p!r}")
    return p


@dataclass(frozen=True)
class UserEntry:
    """``--policy NAME=PATH[:ENV_ID]`` resolved: name, file, hashes, spec."""

    name: str
    path: str
    sha256: str
    sidecar_sha256: str
    spec: CheckpointSpec

    def source(self) -> dict:
        return {"kind": "checkpoint", "path": self.path, "sha256": self.sha256,
                "sidecar_sha256": self.sidecar_sha256, "spec": self.spec.to_dict()}


def parse_policy_arg(arg: str) -> tuple[str, str, str | None]:
    """``NAME=PATH[:ENV_ID]`` -> (name, path, env id or None); PATH a zip or a run folder."""
    name, sep, rest = arg.partition("=")
    if not sep or not name or not rest:
        raise ValueError(f"--policy must be NAME=PATH[:ENV_ID], got {arg!r}")
    path, env_id = rest, None
    head, sep2, tail = rest.rpartition(":")
    if sep2 and "/" in tail and tail.split("/")[0] and not os.path.exists(rest):
        path, env_id = head, tail
    return name, path, env_id


def _env_for(spec: CheckpointSpec):
    import gymnasium as gym

    import smc_gym  # noqa: F401 - registers the ids

    return gym.make(spec.env_id, disable_env_checker=True)


def resolve_user_entry(arg: str, check: bool = True) -> UserEntry:
    """Parse and check one ``--policy`` argument, once, before any episode: the run folder or
    zip, the sidecar beside the zip (keys and types), the env id (from the argument or the
    sidecar's ``env_id``) and, with ``check``, that the weights load into the network rebuilt
    for the plain env with the base controller (a mismatch names the tensor and both shapes)."""
    name, path, env_id = parse_policy_arg(arg)
    where = f"--policy {name}"
    try:
        zip_path = run_checkpoint(path)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"{where}: {exc}") from exc
    sidecar, side_sha = read_sidecar(zip_path)
    spec = resolve_spec(env_id, sidecar, where, sidecar_path(zip_path))
    sha = file_sha256(zip_path)
    if check:
        env = _env_for(spec)
        try:
            build_policy(read_checkpoint(zip_path, expected_sha256=sha), spec, env, where=f"{where} ({zip_path})")
        except UnsafeCheckpointError:
            raise
        except ValueError as exc:
            raise ValueError(f"{where} ({zip_path}, sidecar {sidecar_path(zip_path)}): {exc}") from exc
        finally:
            env.close()
    return UserEntry(name, os.path.abspath(zip_path), sha, side_sha, spec)


# ------------------------------------------------------------------------------ checkpoints of a run
def run_steps(run: str | os.PathLike) -> list[int]:
    """The agent steps of a run folder's complete checkpoints, ascending: the folders
    ``checkpoints/step_<N>/`` holding ``state.json`` (train.checkpoint writes it last)."""
    out = []
    for d in (Path(run) / CKPT_DIR).glob("step_*"):
        name = d.name[len("step_"):]
        if name.isdigit() and d.is_dir() and (d / "state.json").is_file():
            out.append(int(name))
    return sorted(out)


def checkpoint_norm(ckpt: str | os.PathLike) -> dict[str, Any] | None:
    """The VecNormalize statistics (``obs_mean``, ``obs_var``, ``clip_obs``, ``epsilon``) saved in a
    checkpoint folder's ``arrays.npz``, None if it holds none; read with ``allow_pickle=False``,
    every array of it, so that a pickle anywhere in the file refuses the checkpoint."""
    path = os.path.join(os.fspath(ckpt), "arrays.npz")
    raw = _read_file(path, MAX_FILE_BYTES, "checkpoint arrays")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - np.load refuses pickles and object arrays
        raise UnsafeCheckpointError(f"{path}: not a plain .npz of numeric arrays ({type(exc).__name__}); refused, "
                                    f"nothing was executed") from exc
    bad = sorted(k for k, v in a.items() if v.dtype.kind not in "biuf")
    if bad:
        raise UnsafeCheckpointError(f"{path}: arrays {bad} are not numeric; refused")
    if not all(k in a for k in VECNORMALIZE_KEYS):
        return None
    return {"obs_mean": tuple(float(x) for x in a["vn_obs_mean"].ravel()),
            "obs_var": tuple(float(x) for x in a["vn_obs_var"].ravel()),
            "clip_obs": float(a["vn_clip_obs"]), "epsilon": float(a["vn_epsilon"])}


def run_spec(run: str | os.PathLike, env_id: str | None = None) -> CheckpointSpec:
    """How a finished run folder's policy acts: the spec of its ``model.zip.json`` sidecar (else
    ``best_model.zip.json``; they differ only in their normalisation statistics)."""
    d = Path(run)
    zips = [d / n for n in reversed(RUN_MODEL_FILES) if (d / n).is_file()]  # model.zip's sidecar first
    if not zips:
        raise FileNotFoundError(f"{d}: no model.zip (the run has not finished: resume it with smc-train --resume)")
    sidecar, _ = read_sidecar(zips[0])
    return resolve_spec(env_id, sidecar, f"run {d}", sidecar_path(zips[0]))


def checkpoint_spec(run: str | os.PathLike, step: int, env_id: str | None = None) -> tuple[str, CheckpointSpec]:
    """(``model.zip`` of checkpoint ``step``, its spec) of a run folder: the spec of the run's
    sidecar (``model.zip.json``, else ``best_model.zip.json``) with the checkpoint's own
    VecNormalize statistics when the run normalised its observations (its sidecar has
    ``obs_mean``). A missing step: :class:`FileNotFoundError` listing the available ones."""
    d = Path(run)
    where = f"{d} step {step!r}"
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 0:
        raise TypeError(f"{where}: step must be an integer >= 0 (agent steps of a checkpoint), got {step!r}")
    if not d.is_dir():
        raise FileNotFoundError(f"{where}: step= needs an smc-train run folder (checkpoints/step_<N>/); got {str(d)!r}")
    ck = d / CKPT_DIR / f"step_{int(step):012d}"
    if int(step) not in run_steps(d):
        raise FileNotFoundError(f"{where}: no complete checkpoint {ck}; available steps: {run_steps(d)} "
                                f"(smc-train --keep-checkpoints 0 keeps every one)")
    state = load_json(_read_file(str(ck / "state.json"), MAX_FILE_BYTES, "checkpoint state"),
                      str(ck / "state.json"), MAX_FILE_BYTES)
    got = state.get("num_timesteps") if isinstance(state, dict) else None
    if got != int(step):
        raise UnsafeCheckpointError(f"{ck / 'state.json'}: num_timesteps {got!r} differs from the folder's step {step}")
    spec = run_spec(d, env_id)
    norm = checkpoint_norm(ck)
    if spec.obs_mean is not None:
        if norm is None:
            raise UnsafeCheckpointError(f"{ck / 'arrays.npz'}: the run normalised its observations but the checkpoint "
                                        f"holds no VecNormalize statistics ({', '.join(VECNORMALIZE_KEYS)})")
        spec = dataclasses.replace(spec, **norm)
    return str(ck / "model.zip"), spec


def load_run(run: str | os.PathLike, env: Any, env_id: str | None = None, step: int | None = None) -> CheckpointPolicy:
    """A trained run as a policy on the PLAIN env: ``policy.reset()``, ``policy.act(obs)``.

    ``run``: an ``smc-train`` run folder (its ``best_model.zip`` if present, else
    ``model.zip``) or a zip named directly; the plain-JSON sidecar beside the zip
    (``<zip>.json``, keys in :mod:`agents.checkpoint`) says the env (``env_id``, a residual
    id included), the observation entries, the normalisation and the residual base, all run
    inside the policy. ``env``: the plain env (``smc_gym/CartPole-v0`` for a
    ``CartPoleResidual-v0`` run); ``env_id``: the trained id when the sidecar lacks it;
    ``step``: the checkpoint of that many agent steps (``checkpoints/step_<N>/``, a run folder
    only) with its own normalisation statistics (:func:`checkpoint_spec`; :func:`run_steps`
    lists them). Nothing in the zip is unpickled::

        env = gym.make("smc_gym/CartPole-v0")
        pol = agents.load_run("runs/cartpole_residual", env)
        obs, _ = env.reset(seed=1000); pol.reset(); obs, *_ = env.step(pol.act(obs))
        first = agents.load_run("runs/cartpole_residual", env, step=0)  # needs --keep-checkpoints 0
    """
    where = f"load_run({os.fspath(run)!r})" if step is None else f"load_run({os.fspath(run)!r}, step={step!r})"
    if step is None:
        zip_path = run_checkpoint(run)
        sidecar, _ = read_sidecar(zip_path)
        spec = resolve_spec(env_id, sidecar, where, sidecar_path(zip_path))
    else:
        zip_path, spec = checkpoint_spec(run, step, env_id)
    got = getattr(getattr(env, "spec", None), "id", None)
    if got is not None and got != spec.env_id:
        raise ValueError(f"{where}: the run was trained on {spec.trained_env_id} and acts on the plain env "
                         f"{spec.env_id} (its residual base runs inside the policy); got an env {got!r}")
    return build_policy(read_checkpoint(zip_path), spec, env, where=f"{where} ({zip_path})")
