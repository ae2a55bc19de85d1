"""Versioned, lazy registration of every env id (nothing is imported until an id is made).

``max_episode_steps=None``: each env truncates at its scenario's duration, which differs
between scenarios. The residual ids' entry points are the strings :data:`RESIDUAL_ENTRY_POINT`
(``agents.residual_envs:make_residual_env``) and :data:`RESIDUAL_VECTOR_ENTRY_POINT`
(``agents.residual_envs:make_residual_vec_env``, for ``gym.make_vec(...,
vectorization_mode="vector_entry_point")``), which Gymnasium imports only when such an id is
made: they build the base policy from its registry name and wrap the plain env in
:class:`smc_gym.wrappers.ResidualSMC` (the batch in :class:`smc_gym.wrappers.ResidualVectorSMC`).
The registered kwargs (``env_id``, ``base``, ``scale``, ``agent_period``) reach both: ``gym.make``
and ``gym.make_vec`` pass a spec's kwargs, updated by the caller's, to its entry point.
smc_gym itself never imports agents; the default base policy below is a name (data), resolved
by agents.
"""

from __future__ import annotations

import gymnasium as gym

# id -> (entry point, vector entry point or None)
ENVS: dict[str, tuple[str, str | None]] = {
    "smc_gym/CartPole-v0": ("smc_gym.envs.cartpole:CartPoleEnv", "smc_gym.envs.vector:make_cartpole_vec"),
    "smc_gym/QTRAttitude-v0": ("smc_gym.envs.qtr:QTRAttitudeEnv", "smc_gym.envs.vector:make_qtr_vec"),
    "smc_gym/QuanserHover3DOF-v0": ("smc_gym.envs.hover:QuanserHoverEnv", "smc_gym.envs.vector:make_hover_vec"),
    "smc_gym/USVFormation-v0": ("smc_gym.envs.usv_single:USVFormationGymEnv", "smc_gym.envs.usv_vector:USVFormationVectorEnv"),
}

# the residual ids' entry points: in agents, which builds the base controller
RESIDUAL_ENTRY_POINT = "agents.residual_envs:make_residual_env"
RESIDUAL_VECTOR_ENTRY_POINT = "agents.residual_envs:make_residual_vec_env"

# residual id -> (base env id, default base policy, scale per action entry, agent_period)
RESIDUAL_ENVS: dict[str, tuple[str, str, tuple[float, ...], int]] = {
    "smc_gym/CartPoleResidual-v0": ("smc_gym/CartPole-v0", "cartpole/ftsmc_sta", (5.0,), 1),
    "smc_gym/QTRAttitudeResidual-v0": ("smc_gym/QTRAttitude-v0", "qtr/lfntsm_eso", (2.0, 2.0, 2.0), 10),
    "smc_gym/QuanserHover3DOFResidual-v0": ("smc_gym/QuanserHover3DOF-v0", "hover/mstw", (0.2, 0.2, 0.2), 10),
    "smc_gym/USVFormationResidual-v0": ("smc_gym/USVFormation-v0", "usv/asofntsmc", (200.0, 200.0, 50.0), 1),
}


def register_all() -> None:
    for env_id, (entry, vec_entry) in ENVS.items():
        if env_id in gym.registry:
            continue
        kw = {"id": env_id, "entry_point": entry, "max_episode_steps": None}
        if vec_entry is not None:
            kw["vector_entry_point"] = vec_entry
        gym.register(**kw)
    for env_id, (base_id, base, scale, period) in RESIDUAL_ENVS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=RESIDUAL_ENTRY_POINT,
            vector_entry_point=RESIDUAL_VECTOR_ENTRY_POINT,
            max_episode_steps=None,
            # gym.make returns the residual env itself, so help(env) is its card (the plain env
            # inside is already checked and order-enforced by its own gym.make)
            order_enforce=False,
            disable_env_checker=True,
            kwargs={"env_id": base_id, "base": base, "scale": scale, "agent_period": period},
        )
