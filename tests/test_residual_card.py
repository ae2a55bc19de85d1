"""Each residual id has its own env card: ``help(gym.make(id))`` (single) and
``help(gym.make_vec(id, ...))`` (batched) name the base policy, the scale with its unit, the
agent period, the observation and action layout; ``env.unwrapped`` stays the plain env (its
card is the plant's)."""

from __future__ import annotations

import pickle
import pydoc

import gymnasium as gym
import numpy as np
import pytest

import smc_gym
from smc_gym.wrappers import ResidualSMC, ResidualVectorSMC

# written out here, independently of the card generator: scale entries with their units
SCALES = {
    "smc_gym/CartPoleResidual-v0": ["| 0 | residual on u | 5 N |"],
    "smc_gym/QTRAttitudeResidual-v0": [f"| {k} | residual on {a} | 2 N m |" for k, a in enumerate("LMN")],
    "smc_gym/QuanserHover3DOFResidual-v0": [
        f"| {k} | residual on tau_{a} | 0.2 N m |" for k, a in enumerate(("phi", "theta", "psi"))],
    "smc_gym/USVFormationResidual-v0": [
        "| 3 f + 0 | residual on tau_u | 200 N |", "| 3 f + 1 | residual on tau_v | 200 N |",
        "| 3 f + 2 | residual on tau_r | 50 N m |"],
}
PERIOD_SECONDS = {  # agent period in s at the plain env's default dt
    "smc_gym/CartPoleResidual-v0": "(0.01 s at dt = 0.01 s)",
    "smc_gym/QTRAttitudeResidual-v0": "(0.01 s at dt = 0.001 s)",
    "smc_gym/QuanserHover3DOFResidual-v0": "(0.01 s at dt = 0.001 s)",
    "smc_gym/USVFormationResidual-v0": "",
}


def _check_card(doc: str, rid: str, env_obs_shape: tuple, plain) -> None:
    _plain_id, base, _scale, period = smc_gym.RESIDUAL_ENVS[rid]
    assert f"``{rid}``" in doc and f"``{base}``" in doc
    for row in SCALES[rid]:
        assert row in doc, row
    assert f"``agent_period`` = {period} control step(s) per agent step {PERIOD_SECONDS[rid]}".rstrip() in doc
    for section in ("## Action Space", "## Observation Space", "## Base", "## Period", "## Arguments"):
        assert section in doc
    names = getattr(type(plain), "obs_names", ())
    if names:  # every plain entry, in order, with its unit, then the base action entries
        assert f"``Box(-inf, inf, ({env_obs_shape[0]},), float64)``" in doc
        for i, entry in enumerate(names):
            name, _, unit = entry.partition(" [")
            assert f"| {i} | {name} | {unit.rstrip(']')} |" in doc, entry
        m = plain.action_space.shape[0]
        assert f"``Box(-1, 1, ({m},), float32)``" in doc
        for k, entry in enumerate(type(plain).action_names):
            assert f"| {len(names) + k} | base action {entry.partition(' [')[0]} / its actuator limit | 1 |" in doc
    else:  # the stacked USV view: the plain card's observation text, per-follower layout
        assert "n_obs = 13 + 12 D" in doc and "``Box(-1, 1, (3 F,), float32)``" in doc
        assert "| n + 3 f + k | base action k of follower f / its actuator limit | 1 |" in doc


@pytest.mark.parametrize("rid", list(smc_gym.RESIDUAL_ENVS))
def test_help_of_a_residual_env_is_its_card(rid):
    env = gym.make(rid, duration=0.1)
    assert isinstance(env, ResidualSMC)  # what gym.make returns: help(env) is the card
    doc = type(env).__doc__
    _check_card(doc, rid, env.observation_space.shape, env.unwrapped)
    assert "Residual-RL env card" in pydoc.render_doc(env)
    # env.unwrapped is the plain env, as Gymnasium defines it: its card is the plant's
    assert env.unwrapped.spec.id == rid and type(env.unwrapped).__doc__ != doc
    assert "## Dynamics" in type(env.unwrapped).__doc__ or "## Description" in type(env.unwrapped).__doc__
    assert "Residual-RL" not in type(env.unwrapped).__doc__


@pytest.mark.parametrize("rid", list(smc_gym.RESIDUAL_ENVS))
def test_the_batched_residual_env_has_the_card_too(rid):
    venv = gym.make_vec(rid, num_envs=2, vectorization_mode="vector_entry_point", duration=0.1)
    assert isinstance(venv, ResidualVectorSMC) and venv.unwrapped is venv
    doc = type(venv).__doc__
    assert "vector env card" in doc and "``autoreset_mode``" in doc and "vector_entry_point" in doc
    _check_card(doc, rid, venv.single_observation_space.shape, venv.env.proto)


def test_card_classes_pickle_and_keep_the_numbers():
    env = gym.make("smc_gym/QTRAttitudeResidual-v0", duration=0.05)
    env.reset(seed=1)
    twin = pickle.loads(pickle.dumps(env))
    a = np.full(3, 0.3, dtype=np.float32)
    o1, r1, *_ = env.step(a)
    o2, r2, *_ = twin.step(a)
    assert type(twin) is type(env) and o1.tobytes() == o2.tobytes() and r1 == r2


def test_the_card_lists_overridden_ids_by_their_defaults_only():
    """A made env with other settings keeps its id's card (the defaults) and its own values."""
    env = gym.make("smc_gym/CartPoleResidual-v0", scale=1.5, agent_period=2)
    assert env.scale.tolist() == [1.5] and env.agent_period == 2
    assert "| 0 | residual on u | 5 N |" in type(env).__doc__
    # the entry point called directly on the plain id makes the same card class
    from agents.residual_envs import CartPoleResidual, make_residual_env

    assert type(make_residual_env("smc_gym/CartPole-v0", "cartpole/gftsmc", 1.0)) is CartPoleResidual
