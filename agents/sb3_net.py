"""The one rebuild of an SB3 policy network from plain tensors, and the one activation table.

Used by the shipped policies (:mod:`agents.learned`) and by user checkpoints
(:mod:`agents.checkpoint`, re-exported by ``eval.checkpoints``): a FRESH SB3 policy is built
for given spaces (``ActorCriticPolicy`` for PPO/A2C, ``SACPolicy``, ``TD3Policy``), then the
weights are loaded with ``load_state_dict(strict=True)``; nothing is unpickled here.

:data:`ACTIVATIONS` maps the activation names of a config or sidecar (``policy_kwargs.
activation_fn``) to ``torch.nn`` classes; ``smc-train`` accepts the same names (a test checks
that every name it accepts is accepted here).
"""

from __future__ import annotations

from typing import Any

ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU"}
ALGOS = ("PPO", "A2C", "SAC", "TD3")


class UnsafeCheckpointError(ValueError):
    """The checkpoint holds something other than plain tensors, is too large, is not a valid
    SB3 zip, or its weights do not fit the network rebuilt for its env."""


def activation_class(name: str | None, algo: str | None = None):
    """``torch.nn`` class of an activation name (case-insensitive); None: SB3's default for
    ``algo`` (Tanh for PPO/A2C, ReLU for SAC/TD3)."""
    import torch.nn as nn

    if name is None:
        return nn.Tanh if (algo or "PPO").upper() in ("PPO", "A2C") else nn.ReLU
    if not isinstance(name, str) or name.lower() not in ACTIVATIONS:
        raise ValueError(f"activation_fn must be one of {sorted(ACTIVATIONS)}, got {name!r}")
    return getattr(nn, ACTIVATIONS[name.lower()])


def _policy_class(algo: str):
    a = algo.upper()
    if a in ("PPO", "A2C"):
        from stable_baselines3.common.policies import ActorCriticPolicy

        return ActorCriticPolicy
    if a == "SAC":
        from stable_baselines3.sac.policies import SACPolicy

        return SACPolicy
    if a == "TD3":
        from stable_baselines3.td3.policies import TD3Policy

        return TD3Policy
    raise ValueError(f"algo must be one of {ALGOS} (any case), got {algo!r}")


def fit_report(expected: dict, given: dict, limit: int = 8) -> list[str]:
    """Why ``given`` tensors do not fit ``expected`` ones: one line per differing tensor."""
    lines = []
    for k in sorted(set(expected) & set(given)):
        a, b = tuple(given[k].shape), tuple(expected[k].shape)
        if a != b:
            lines.append(f"tensor {k!r}: shape {a} in the checkpoint, {b} in the rebuilt network")
    missing = sorted(set(expected) - set(given))
    extra = sorted(set(given) - set(expected))
    if missing:
        lines.append(f"missing from the checkpoint: {missing[:limit]}{' ...' if len(missing) > limit else ''}")
    if extra:
        lines.append(f"not in the rebuilt network: {extra[:limit]}{' ...' if len(extra) > limit else ''}")
    return lines


def rebuild_policy(algo: str, obs_space, act_space, state_dict: dict, policy_kwargs: dict | None = None,
                   where: str = "checkpoint"):
    """A fresh SB3 policy of ``algo`` for the spaces, with ``state_dict`` loaded strictly.

    ``policy_kwargs``: SB3 policy keyword arguments (``net_arch``, ``log_std_init``, ...);
    ``activation_fn`` may be a name of :data:`ACTIVATIONS`. Weights that do not fit raise
    :class:`UnsafeCheckpointError` naming each differing tensor with both shapes. The policy
    is returned in evaluation mode, float32 (SB3's dtype).
    """
    pk = dict(policy_kwargs or {})
    if isinstance(pk.get("activation_fn"), str) or "activation_fn" in pk and pk["activation_fn"] is None:
        pk["activation_fn"] = activation_class(pk["activation_fn"], algo)
    cls = _policy_class(algo)
    pol = cls(obs_space, act_space, lambda _: 0.0, **pk)
    lines = fit_report(pol.state_dict(), state_dict)
    if lines:
        arch = pk.get("net_arch")
        raise UnsafeCheckpointError(
            f"{where}: weights do not fit a fresh {algo.upper()} policy (obs {tuple(obs_space.shape)}, action "
            f"{tuple(act_space.shape)}, net_arch {arch}):\n  " + "\n  ".join(lines)
            + "\n(the first layer's input is the agent observation: check obs_indices / base_action_in_obs / the "
              "env id; hidden sizes: net_arch; the output: the env's action size)"
        )
    try:
        pol.load_state_dict(state_dict, strict=True)
    except RuntimeError as exc:  # dtype or other load failures the shape check did not see
        raise UnsafeCheckpointError(f"{where}: weights do not load into a fresh {algo.upper()} policy: "
                                    + " ".join(str(exc).split())[:2000]) from exc
    pol.set_training_mode(False)
    return pol


def _layers(sd: dict, prefix: str) -> list[tuple[int, int]]:
    """(index, out features) of the Linear layers ``prefix.<i>.weight``, in order."""
    out = []
    for k, v in sd.items():
        if k.startswith(prefix) and k.endswith(".weight"):
            mid = k[len(prefix):-len(".weight")]
            if mid.isdigit() and len(v.shape) == 2:
                out.append((int(mid), int(v.shape[0])))
    return sorted(out)


def infer_algo(sd: dict) -> str:
    """The SB3 algorithm family from the tensor names (PPO stands for PPO/A2C)."""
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
    """SB3 ``net_arch`` from the tensor shapes."""
    algo = algo.upper()
    if algo in ("PPO", "A2C"):
        return {"pi": [n for _, n in _layers(sd, "mlp_extractor.policy_net.")],
                "vf": [n for _, n in _layers(sd, "mlp_extractor.value_net.")]}
    qf = [n for _, n in _layers(sd, "critic.qf0.")][:-1]
    if algo == "SAC":
        return {"pi": [n for _, n in _layers(sd, "actor.latent_pi.")], "qf": qf}
    return {"pi": [n for _, n in _layers(sd, "actor.mu.")][:-1], "qf": qf}
