"""Entry points of the registered ``smc_gym/...Residual-v0`` ids: ``make_residual_env`` (single,
``gym.make``) and ``make_residual_vec_env`` (batched, ``gym.make_vec(...,
vectorization_mode="vector_entry_point")``).

:mod:`smc_gym.registration` registers the residual ids with these functions' paths as strings,
so Gymnasium imports this module only when such an id is made, and smc_gym never imports
agents. Here the base policy is built from its registry name (:func:`agents.registry.make_policy`)
and handed, ready, to :class:`smc_gym.wrappers.ResidualSMC` /
:class:`smc_gym.wrappers.ResidualVectorSMC`.

Each registered id is made as its own subclass of the wrapper (``CartPoleResidual``,
``CartPoleResidualVector``, ...), whose docstring is that id's env card
(:func:`smc_gym.wrappers.residual.residual_card`: the base, the scale with its unit, the
period, the observation and action layout): ``help(env)`` shows it, and ``env.unwrapped`` is
the plain env as Gymnasium defines it (``help(env.unwrapped)``: the plant's card).
"""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator
from gymnasium.vector import AutoresetMode

from agents.registry import make_policy
from smc_gym.registration import RESIDUAL_ENVS
from smc_gym.wrappers.residual import ResidualSMC, residual_card
from smc_gym.wrappers.residual_vector import ResidualVectorSMC

# the single USV view has no per-entry names: one follower's body-frame input (its card)
_USV_ACTIONS = ("tau_u [N]", "tau_v [N]", "tau_r [N m]")


class RowPolicy:
    """A batched base policy plus ``act_rows(obs, rows)``, which :class:`ResidualVectorSMC` needs.

    ``act_rows`` returns the base action of the batch ``obs`` while only the envs in ``rows``
    (bool (N,)) advance their internal states (a reset env's first action while the others are
    mid-episode); the others keep theirs. It uses the controllers' explicit states
    (``ComponentPolicy.state``, per follower for the stacked USV policy). ``reset`` and ``act``
    are the policy's own; ``policy`` is the wrapped policy.
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self._holders = _state_holders(policy)

    def reset(self, indices: Any = None) -> None:
        self.policy.reset(indices)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.policy.act(obs)

    def act_rows(self, obs: np.ndarray, rows: np.ndarray) -> np.ndarray:
        rows = np.asarray(rows, dtype=bool)
        if rows.all():
            return self.policy.act(obs)
        before = [list(h.state) for h in self._holders]
        u = self.policy.act(obs)
        for h, old in zip(self._holders, before):
            h.state = [np.where(rows, new, prev) for new, prev in zip(h.state, old)]
        return u


def _state_holders(policy: Any) -> list:
    """The objects holding ``policy``'s internal states (``.state``, a list of (N,) arrays)."""
    subs = getattr(policy, "policies", None)
    if subs is not None:
        subs = list(subs.values()) if isinstance(subs, dict) else list(subs)
        return [h for p in subs for h in _state_holders(p)]
    if isinstance(getattr(policy, "state", None), (list, tuple)):
        return [policy]
    raise TypeError(
        f"a batched residual base needs its internal states explicit (a ComponentPolicy's .state list); "
        f"{type(policy).__name__} has none"
    )


def make_residual_env(
    env_id: str,
    base: str,
    scale: Any,
    agent_period: int = 1,
    base_action_in_obs: bool = True,
    base_kwargs: dict | None = None,
    **env_kwargs: Any,
) -> ResidualSMC:
    """``gym.make(env_id, **env_kwargs)`` wrapped in :class:`ResidualSMC` around the policy ``base``.

    ``base`` is a registered policy name (e.g. ``"cartpole/gftsmc"``) built for the plain env
    with ``base_kwargs`` (its gains); ``scale``, ``agent_period``, ``base_action_in_obs`` are
    the wrapper's; every other keyword is passed to the plain env (``scenario=``,
    ``disturbance_scale=``, ...). The registered ids supply ``env_id``, ``base``, ``scale`` and
    ``agent_period`` from ``smc_gym.registration.RESIDUAL_ENVS``; a registered plain id's env
    is that id's card class.
    """
    env = gym.make(env_id, **env_kwargs)
    policy = make_policy(base, env, **(base_kwargs or {}))
    cls = _CARDS.get(env_id, (ResidualSMC,))[0]
    return cls(env, policy, scale=scale, agent_period=agent_period, base_action_in_obs=base_action_in_obs)


def make_residual_vec_env(num_envs: int = 1, autoreset_mode: Any = AutoresetMode.NEXT_STEP, **kwargs: Any) -> ResidualVectorSMC:
    """The batched :func:`make_residual_env` (the residual ids' vector entry point), with the
    same keywords ``kwargs``: ``num_envs`` residual envs over the plain id's native vector env
    (made in ``AutoresetMode.DISABLED``: ``gym.make_vec(env_id, num_envs,
    vectorization_mode="vector_entry_point", **env_kwargs)``) around ``base`` built once for
    the batch; ``autoreset_mode`` is the residual env's own (NEXT_STEP, SAME_STEP, DISABLED)."""
    a = inspect.signature(make_residual_env).bind(**kwargs)
    a.apply_defaults()
    a = a.arguments
    venv = gym.make_vec(a["env_id"], num_envs=num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.DISABLED, **a["env_kwargs"])
    policy = RowPolicy(make_policy(a["base"], venv, **(a["base_kwargs"] or {})))
    cls = _CARDS.get(a["env_id"], (None, ResidualVectorSMC))[1]
    return cls(venv, policy, scale=a["scale"], agent_period=a["agent_period"],
               base_action_in_obs=a["base_action_in_obs"], autoreset_mode=autoreset_mode)


# ------------------------------------------------------------------------ one card per residual id
def _card(residual_id: str, vector: bool) -> str:
    plain_id, base, scale, period = RESIDUAL_ENVS[residual_id]
    plain = load_env_creator(gym.spec(plain_id).entry_point)
    obs_names = tuple(getattr(plain, "obs_names", ()))
    text = "" if obs_names else _section(plain.__doc__ or "", "## Observation Space")
    return residual_card(residual_id, plain_id, base, scale, period, obs_names,
                         tuple(getattr(plain, "action_names", ())) or _USV_ACTIONS,
                         plain_obs_text=text, dt=getattr(plain, "default_dt", None), vector=vector)


def _section(doc: str, head: str) -> str:
    """The ``head`` section of an env card (up to the next ``## ``), as the plain observation."""
    start = doc.find(head)
    if start < 0:
        return ""
    body = doc[start + len(head):]
    end = body.find("## ")
    body = body[: end if end >= 0 else len(body)].strip("\n").rstrip()
    return f"\n    The plain observation (``{head[3:]}`` of the plain card):\n\n{body}\n"


def _classes(residual_id: str) -> tuple[type, type]:
    name = residual_id.split("/", 1)[1].split("-v", 1)[0]
    single = type(name, (ResidualSMC,), {"__doc__": _card(residual_id, False), "__module__": __name__})
    batched = type(name + "Vector", (ResidualVectorSMC,), {"__doc__": _card(residual_id, True), "__module__": __name__})
    return single, batched


CartPoleResidual, CartPoleResidualVector = _classes("smc_gym/CartPoleResidual-v0")
QTRAttitudeResidual, QTRAttitudeResidualVector = _classes("smc_gym/QTRAttitudeResidual-v0")
QuanserHover3DOFResidual, QuanserHover3DOFResidualVector = _classes("smc_gym/QuanserHover3DOFResidual-v0")
USVFormationResidual, USVFormationResidualVector = _classes("smc_gym/USVFormationResidual-v0")

#: plain id -> (single, batched) card class of its registered residual id
_CARDS: dict[str, tuple[type, type]] = {
    RESIDUAL_ENVS[rid][0]: cls for rid, cls in {
        "smc_gym/CartPoleResidual-v0": (CartPoleResidual, CartPoleResidualVector),
        "smc_gym/QTRAttitudeResidual-v0": (QTRAttitudeResidual, QTRAttitudeResidualVector),
        "smc_gym/QuanserHover3DOFResidual-v0": (QuanserHover3DOFResidual, QuanserHover3DOFResidualVector),
        "smc_gym/USVFormationResidual-v0": (USVFormationResidual, USVFormationResidualVector),
    }.items()
}
