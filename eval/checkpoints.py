"""Safe loading of user Stable-Baselines3 checkpoints (``.zip``): loading never runs code.

SB3's own ``load`` unpickles ``data``'s ``:serialized:`` fields (cloudpickle) and the
``.pth`` files, so a crafted zip runs arbitrary code when loaded. Here:

* only two members are read, in memory, with a size limit: ``policy.pth`` and (optionally)
  ``data``; nothing is extracted to disk;
* ``policy.pth`` goes through ``torch.load(..., weights_only=True)`` (torch's restricted
  unpickler: tensors and plain containers only, no imports, no calls); anything it refuses,
  or any value that is not a tensor, is refused with :class:`UnsafeCheckpointError`;
* ``data`` is parsed as JSON and every ``:serialized:`` field is dropped unread;
* the network is rebuilt FRESH from the env's spaces: the SB3 policy class of the algorithm
  (``PPO``/``A2C``: ``ActorCriticPolicy``; ``SAC``; ``TD3``), its layer sizes read from the
  tensor shapes (or ``net_arch`` of the sidecar), then ``load_state_dict(strict=True)``.

What the weights cannot say comes from the command line (``NAME=PATH:ENV_ID``) or a
plain-JSON sidecar ``<zip>.json`` (keys below; unknown keys are refused):

=================== ===========================================================================
env_id              the id the model was trained on; a ``...Residual-v0`` id implies the
                    residual wrapper with that id's base, scale and agent period
residual            true/false: the model outputs a residual in [-1, 1] (``ResidualSMC``)
base                base controller of the residual (registry name, e.g. "cartpole/ftsmc_sta")
base_kwargs         gains of the base controller (plain JSON)
scale               residual scale per action entry (physical unit)
agent_period        control steps per agent decision (action held in between)
base_action_in_obs  the residual agent saw u_base / action_high appended to its observation
algo                "PPO", "A2C", "SAC" or "TD3" (default: inferred from the tensor names)
net_arch            SB3 ``net_arch`` (default: inferred from the tensor shapes)
activation_fn       "tanh", "relu", "elu", "leaky_relu" (default: the algorithm's default)
obs_mean, obs_var   VecNormalize statistics as plain lists (optional), with clip_obs, epsilon
obs_indices         entries of the agent observation the model sees (smc-train ``obs_indices``)
rescale_action      pure RL: the model acts in [-1, 1], mapped to the env's Box (smc-train's
                    default ``RescaleAction``); false: it acts in the physical Box itself
=================== ===========================================================================

A model saved by ``smc-train`` for a pure-RL id therefore needs ``"rescale_action": true``
in its sidecar (the SB3 zip itself does not say it in plain data).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

MAX_MEMBER_BYTES = 256 * 1024 * 1024  # refuse larger members (zip bombs)
SIDECAR_KEYS = {
    "env_id", "residual", "base", "base_kwargs", "scale", "agent_period", "base_action_in_obs", "algo",
    "net_arch", "activation_fn", "obs_mean", "obs_var", "clip_obs", "epsilon", "obs_indices", "rescale_action",
}
ALGOS = ("PPO", "A2C", "SAC", "TD3")


class UnsafeCheckpointError(ValueError):
    """The checkpoint holds something other than plain tensors (or is not a valid SB3 zip)."""


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _read_member(zf: zipfile.ZipFile, name: str, path: str) -> bytes | None:
    try:
        info = zf.getinfo(name)
    except KeyError:
        return None
    if info.file_size > MAX_MEMBER_BYTES:
        raise UnsafeCheckpointError(f"{path}: member {name!r} is {info.file_size} bytes (limit {MAX_MEMBER_BYTES})")
    with zf.open(info) as fh:
        data = fh.read(MAX_MEMBER_BYTES + 1)
    if len(data) > MAX_MEMBER_BYTES:
        raise UnsafeCheckpointError(f"{path}: member {name!r} exceeds {MAX_MEMBER_BYTES} bytes")
    return data


def _plain(obj: Any) -> Any:
    """Drop every ``:serialized:`` field (cloudpickle) from parsed JSON, recursively."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items() if k != ":serialized:" and not (
            isinstance(v, dict) and ":serialized:" in v)}
    if isinstance(obj, list):
        return [_plain(v) for v in obj]
    return obj


def read_checkpoint(path: str | os.PathLike, expected_sha256: str | None = None) -> dict:
    """Read the weights (and the plain part of ``data``) of an SB3 zip without running code.

    Returns ``{"state_dict": {name: tensor}, "data": plain dict, "sha256": str}``; raises
    :class:`UnsafeCheckpointError` for anything that is not plain tensors.
    """
    import torch

    path = os.fspath(path)
    with open(path, "rb") as fh:
        raw = fh.read()
    sha = hashlib.sha256(raw).hexdigest()
    if expected_sha256 is not None and sha != expected_sha256:
        raise UnsafeCheckpointError(f"{path}: file changed since the run started (sha256 {sha[:12]} != {expected_sha256[:12]})")
    try:
        zf = zipfile.ZipFile(io.BytesIO(raw))
    except zipfile.BadZipFile as exc:
        raise UnsafeCheckpointError(f"{path}: not an SB3 checkpoint (not a zip file): {exc}") from exc
    with zf:
        pth = _read_member(zf, "policy.pth", path)
        if pth is None:
            raise UnsafeCheckpointError(f"{path}: no 'policy.pth' in the zip (members: {zf.namelist()[:10]})")
        data_raw = _read_member(zf, "data", path)
    try:
        sd = torch.load(io.BytesIO(pth), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch's restricted unpickler refuses code
        raise UnsafeCheckpointError(
            f"{path}: policy.pth refused by torch.load(weights_only=True): it holds more than "
            f"tensors ({type(exc).__name__}: {str(exc).splitlines()[0][:200]})"
        ) from exc
    if not isinstance(sd, dict) or not sd:
        raise UnsafeCheckpointError(f"{path}: policy.pth must be a non-empty dict of tensors, got {type(sd).__name__}")
    for k, v in sd.items():
        if not isinstance(k, str) or not isinstance(v, torch.Tensor):
            raise UnsafeCheckpointError(f"{path}: policy.pth entry {k!r} is a {type(v).__name__}, not a tensor")
    data: dict = {}
    if data_raw is not None:
        try:
            parsed = json.loads(data_raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            parsed = {}  # not JSON: ignored (never unpickled)
        if isinstance(parsed, dict):
            data = _plain(parsed)
    return {"state_dict": dict(sd), "data": data, "sha256": sha}


# ---------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class CheckpointSpec:
    """How a checkpoint acts in its env (from the command line and the sidecar)."""

    env_id: str  # the base (non-residual) env the entry is evaluated on
    trained_env_id: str  # the id given (may be a residual id)
    residual: bool = False
    base: str | None = None
    base_kwargs: dict = field(default_factory=dict)
    scale: tuple[float, ...] | None = None
    agent_period: int = 1
    base_action_in_obs: bool = True
    algo: str | None = None
    net_arch: Any = None
    activation_fn: str | None = None
    obs_mean: tuple[float, ...] | None = None
    obs_var: tuple[float, ...] | None = None
    clip_obs: float = 10.0
    epsilon: float = 1e-8
    obs_indices: tuple[int, ...] | None = None
    rescale_action: bool = False

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> CheckpointSpec:
        return cls(**d)


def read_sidecar(zip_path: str | os.PathLike) -> tuple[dict, str]:
    """The plain-JSON sidecar ``<zip>.json`` (or ``<zip minus .zip>.json``) and its sha256 ('' if none)."""
    p = os.fspath(zip_path)
    for cand in (p + ".json", os.path.splitext(p)[0] + ".json"):
        if os.path.isfile(cand):
            with open(cand, "rb") as fh:
                raw = fh.read()
            try:
                d = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ValueError(f"{cand}: sidecar must be plain JSON: {exc}") from exc
            if not isinstance(d, dict):
                raise ValueError(f"{cand}: sidecar must be a JSON object, got {type(d).__name__}")
            unknown = sorted(set(d) - SIDECAR_KEYS)
            if unknown:
                raise ValueError(f"{cand}: unknown sidecar keys {unknown}; allowed: {sorted(SIDECAR_KEYS)}")
            return d, hashlib.sha256(raw).hexdigest()
    return {}, ""


def resolve_spec(env_id: str | None, sidecar: dict, where: str) -> CheckpointSpec:
    """Combine the command-line env id, the sidecar and the registered residual ids."""
    from smc_gym.registration import ENVS, RESIDUAL_ENVS

    given = env_id or sidecar.get("env_id")
    if not given:
        raise ValueError(
            f"{where}: cannot tell which env the checkpoint is for; give NAME=PATH:ENV_ID "
            f"(e.g. :smc_gym/CartPoleResidual-v0) or an 'env_id' in the sidecar <zip>.json"
        )
    kw: dict[str, Any] = {}
    if given in RESIDUAL_ENVS:
        base_id, base, scale, period = RESIDUAL_ENVS[given]
        kw.update(env_id=base_id, residual=True, base=base, scale=tuple(scale), agent_period=period)
    elif given in ENVS:
        kw.update(env_id=given, residual=False)
    else:
        raise ValueError(f"{where}: unknown env id {given!r}; valid: {sorted(ENVS) + sorted(RESIDUAL_ENVS)}")
    for k in ("residual", "base", "base_kwargs", "agent_period", "base_action_in_obs", "algo", "net_arch",
              "activation_fn", "clip_obs", "epsilon", "rescale_action"):
        if k in sidecar:
            kw[k] = sidecar[k]
    for k in ("scale", "obs_mean", "obs_var"):
        if k in sidecar and sidecar[k] is not None:
            v = sidecar[k]
            kw[k] = tuple(float(x) for x in (v if isinstance(v, list) else [v]))
    if sidecar.get("obs_indices") is not None:
        kw["obs_indices"] = tuple(int(i) for i in sidecar["obs_indices"])
    if kw.get("residual") and not kw.get("base"):
        raise ValueError(f"{where}: a residual checkpoint needs a 'base' controller name in the sidecar")
    if kw.get("algo") is not None and str(kw["algo"]).upper() not in ALGOS:
        raise ValueError(f"{where}: algo must be one of {ALGOS}, got {kw['algo']!r}")
    p = kw.get("agent_period", 1)
    if isinstance(p, bool) or not isinstance(p, int) or p < 1:
        raise ValueError(f"{where}: agent_period must be an integer >= 1, got {p!r}")
    return CheckpointSpec(trained_env_id=given, **kw)


# -------------------------------------------------------------------- building the policy
def _layers(sd: dict, prefix: str) -> list[tuple[int, int]]:
    """(index, out features) of the Linear layers ``prefix.<i>.weight``, in order."""
    out = []
    for k, v in sd.items():
        if k.startswith(prefix) and k.endswith(".weight"):
            mid = k[len(prefix):-len(".weight")]
            if mid.isdigit():
                out.append((int(mid), int(v.shape[0])))
    return sorted(out)


def infer_algo(sd: dict) -> str:
    if "action_net.weight" in sd and "value_net.weight" in sd:
        return "PPO"
    if "actor.mu.weight" in sd and any(k.startswith("actor.latent_pi.") for k in sd):
        return "SAC"
    if any(k.startswith("actor.mu.") for k in sd) and any(k.startswith("critic.qf0.") for k in sd):
        return "TD3"
    raise UnsafeCheckpointError(
        f"cannot tell the algorithm from the weights (keys {sorted(sd)[:8]}...); give 'algo' in the sidecar"
    )


def infer_net_arch(sd: dict, algo: str) -> Any:
    if algo in ("PPO", "A2C"):
        return {"pi": [n for _, n in _layers(sd, "mlp_extractor.policy_net.")],
                "vf": [n for _, n in _layers(sd, "mlp_extractor.value_net.")]}
    qf = [n for _, n in _layers(sd, "critic.qf0.")][:-1]
    if algo == "SAC":
        return {"pi": [n for _, n in _layers(sd, "actor.latent_pi.")], "qf": qf}
    return {"pi": [n for _, n in _layers(sd, "actor.mu.")][:-1], "qf": qf}


def _activation(name: str | None, algo: str):
    import torch.nn as nn

    table = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}
    if name is None:
        return nn.Tanh if algo in ("PPO", "A2C") else nn.ReLU
    if name.lower() not in table:
        raise ValueError(f"activation_fn must be one of {sorted(table)}, got {name!r}")
    return table[name.lower()]


def agent_spaces(spec: CheckpointSpec, env):
    """The observation and action spaces the agent was trained with."""
    from gymnasium import spaces

    box = env.action_space
    m = box.shape[0]
    n = env.observation_space.shape[0]
    if spec.residual:
        n = n + m if spec.base_action_in_obs else n
    if spec.obs_indices is not None:
        if any(not 0 <= i < n for i in spec.obs_indices):
            raise ValueError(f"obs_indices {list(spec.obs_indices)} out of range for an observation of size {n}")
        n = len(spec.obs_indices)
    obs_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
    if spec.residual or spec.rescale_action:
        return obs_space, spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
    return (env.observation_space if spec.obs_indices is None else obs_space), box


def build_network(weights: dict, spec: CheckpointSpec, env):
    """A fresh SB3 policy for the env's spaces with the checkpoint's weights (strict)."""
    sd = weights["state_dict"]
    algo = (spec.algo or infer_algo(sd)).upper()
    net_arch = spec.net_arch if spec.net_arch is not None else infer_net_arch(sd, algo)
    obs_space, act_space = agent_spaces(spec, env)
    act_fn = _activation(spec.activation_fn, algo)

    def lr(_):
        return 0.0

    if algo in ("PPO", "A2C"):
        from stable_baselines3.common.policies import ActorCriticPolicy

        pol = ActorCriticPolicy(obs_space, act_space, lr, net_arch=net_arch, activation_fn=act_fn)
    elif algo == "SAC":
        from stable_baselines3.sac.policies import SACPolicy

        pol = SACPolicy(obs_space, act_space, lr, net_arch=net_arch, activation_fn=act_fn)
    else:
        from stable_baselines3.td3.policies import TD3Policy

        pol = TD3Policy(obs_space, act_space, lr, net_arch=net_arch, activation_fn=act_fn)
    try:
        pol.load_state_dict(sd, strict=True)
    except RuntimeError as exc:
        raise UnsafeCheckpointError(
            f"weights do not fit a fresh {algo} policy for {spec.trained_env_id} (obs {obs_space.shape}, "
            f"action {act_space.shape}, net_arch {net_arch}): {str(exc).splitlines()[0][:300]}"
        ) from exc
    pol.set_training_mode(False)
    return pol


class CheckpointPolicy:
    """A loaded checkpoint acting on the BASE env at the control rate (``reset``/``act``).

    Residual: ``u = clip(u_base + scale * clip(a, -1, 1))`` with the base controller called
    every control step and the agent every ``agent_period`` steps on
    ``[obs, u_base / action_high]`` - exactly what :class:`smc_gym.wrappers.residual.ResidualSMC`
    does, so the leaderboard runs every entry through one env at one rate.
    """

    def __init__(self, net, spec: CheckpointSpec, env) -> None:
        self.net, self.spec = net, spec
        self.low = env.action_space.low.astype(np.float64)
        self.high = env.action_space.high.astype(np.float64)
        self.base = None
        if spec.residual:
            import agents

            self.base = agents.make_policy(spec.base, env, **dict(spec.base_kwargs))
            m = self.high.shape[0]
            self.scale = np.broadcast_to(np.asarray(spec.scale if spec.scale is not None else 1.0, dtype=np.float64), (m,))
        self.mean = None if spec.obs_mean is None else np.asarray(spec.obs_mean, dtype=np.float64)
        self.var = None if spec.obs_var is None else np.asarray(spec.obs_var, dtype=np.float64)
        self.reset()

    def reset(self, indices: Any = None) -> None:
        self._k = 0
        self._held: np.ndarray | None = None
        if self.base is not None:
            self.base.reset()

    def _agent(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        if self.spec.obs_indices is not None:
            o = o[list(self.spec.obs_indices)]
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
        if self._k % self.spec.agent_period == 0:
            ao = np.concatenate([obs, u_base / self.high]) if self.spec.base_action_in_obs else np.asarray(obs)
            self._held = self.scale * np.clip(self._agent(ao), -1.0, 1.0)
        self._k += 1
        return np.minimum(np.maximum(u_base + self._held, self.low), self.high)


def build_policy(weights: dict, spec: CheckpointSpec, env) -> CheckpointPolicy:
    return CheckpointPolicy(build_network(weights, spec, env), spec, env)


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
    """``NAME=PATH[:ENV_ID]`` -> (name, path, env id or None)."""
    name, sep, rest = arg.partition("=")
    if not sep or not name or not rest:
        raise ValueError(f"--policy must be NAME=PATH[:ENV_ID], got {arg!r}")
    path, env_id = rest, None
    head, sep2, tail = rest.rpartition(":")
    if sep2 and "/" in tail and tail.split("/")[0] and not os.path.exists(rest):
        path, env_id = head, tail
    return name, path, env_id


def resolve_user_entry(arg: str) -> UserEntry:
    """Parse and check one ``--policy`` argument (reads only the sidecar; weights load later)."""
    name, path, env_id = parse_policy_arg(arg)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"--policy {name}: no such file {path!r}")
    sidecar, side_sha = read_sidecar(path)
    spec = resolve_spec(env_id, sidecar, f"--policy {name}")
    return UserEntry(name, os.path.abspath(path), file_sha256(path), side_sha, spec)
