"""Residual wrapper: zero residual = base bitwise, scale/clipping as documented, check_env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents
import smc_gym
from smc_gym.rollout import rollout

try:
    from tests.test_env_contract import _available
except ImportError:  # pragma: no cover
    from test_env_contract import _available

RESIDUAL_IDS = [r for r, (base_id, *_) in smc_gym.RESIDUAL_ENVS.items() if _available(base_id)]


def _base_run(base_id, base, steps, **kw):
    env = gym.make(base_id, **kw)
    pol = agents.make_policy(base, env)
    return rollout(env, pol, seed=3, max_steps=steps)


@pytest.mark.parametrize("rid", RESIDUAL_IDS)
def test_zero_residual_reproduces_base_bitwise(rid):
    base_id, base, scale, period = smc_gym.RESIDUAL_ENVS[rid]
    n_agent = 30
    env = gym.make(rid)
    obs, info0 = env.reset(seed=3)
    states, controls = [info0["state"]], []
    for _ in range(n_agent):
        obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        states.append(info["state"])
        controls.append(info["control"])
        if term or trunc:
            break
    # the wrapper reports the info of the last control step of each agent step
    ref = _base_run(base_id, base, n_agent * period)
    np.testing.assert_array_equal(np.array(states), ref.states[::period][: len(states)])
    np.testing.assert_array_equal(np.array(controls), ref.controls[period - 1 :: period][: len(controls)])


@pytest.mark.parametrize("rid", RESIDUAL_IDS)
def test_check_env_residual_ids(rid):
    env = gym.make(rid, duration=0.1)
    check_env(env.unwrapped if not hasattr(env, "base_policy") else env, skip_render_check=True)


def test_scale_and_clipping_applied_as_documented():
    env = gym.make("smc_gym/CartPoleResidual-v0")
    env.reset(seed=0)
    w = env.unwrapped  # the innermost env
    res = env
    while not hasattr(res, "base_policy"):
        res = res.env
    u_base = res._u_base.copy()
    _, _, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    np.testing.assert_allclose(info["control"], np.clip(u_base + 5.0 * 0.5, -50, 50))
    # beyond the Box: residual clipped to [-1, 1], then the sum to the actuator limit
    u_base = res._u_base.copy()
    _, _, _, _, info = env.step(np.array([7.0], dtype=np.float32))
    np.testing.assert_allclose(info["control"], np.clip(u_base + 5.0, -50, 50))
    assert w is env.unwrapped


def test_base_controller_state_is_not_reset_or_skipped():
    """The base's integrators evolve every control step: after n steps they equal the baseline's."""
    env = gym.make("smc_gym/CartPoleResidual-v0", scenario="cartpole_paper_case2")
    env.reset(seed=0)
    for _ in range(25):
        env.step(np.zeros(1, dtype=np.float32))
    res = env
    while not hasattr(res, "base_policy"):
        res = res.env
    plain = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case2")
    pol = agents.make_policy("cartpole/ftsmc_sta", plain)
    obs, _ = plain.reset(seed=0)
    for _ in range(25):
        obs, *_ = plain.step(pol.act(obs))
    pol.act(obs)  # the wrapper has already computed the next base action
    assert res.base_policy.state == pol.state


def test_residual_ids_pass_kwargs_and_base():
    env = gym.make("smc_gym/CartPoleResidual-v0", base="cartpole/gftsmc", scenario="cartpole_paper_case2", disturbance_scale=0.5)
    res = env
    while not hasattr(res, "base_policy"):
        res = res.env
    assert type(res.base_policy).__name__ == "GFTSMC"
    assert env.unwrapped.scenario.name == "cartpole_paper_case2"
    assert env.unwrapped.cfg["disturbance_scale"] == 0.5


def test_agent_period_sums_rewards():
    env = gym.make("smc_gym/CartPoleResidual-v0", agent_period=5)
    env.reset(seed=0)
    _, r, *_ , info = env.step(np.zeros(1, dtype=np.float32))
    assert info["t"] == pytest.approx(0.05)
    ref = _base_run("smc_gym/CartPole-v0", "cartpole/ftsmc_sta", 5)
    assert r == pytest.approx(ref.rewards.sum(), rel=1e-12)


def test_bad_residual_action():
    env = gym.make("smc_gym/CartPoleResidual-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError):
        env.step(np.zeros(3, dtype=np.float32))


# ----------------------------------------------------------------------------- one composition
def test_compose_is_the_documented_float_sequence():
    """compose = minimum(maximum(u_base + scale * clip(float64(a), -1, 1), low), high), bitwise."""
    from smc_gym.wrappers.residual import apply_residual, compose, residual_delta

    rng = np.random.default_rng(0)
    low, high = np.array([-50.0, -2.0, -0.3]), np.array([50.0, 2.0, 0.3])
    scale = np.array([5.0, 2.0, 0.2])
    for _ in range(50):
        u_base = rng.normal(0, 30, size=3)
        a = rng.normal(0, 1.5, size=3).astype(np.float32)
        ref = np.minimum(np.maximum(u_base + scale * np.clip(a.astype(np.float64), -1.0, 1.0), low), high)
        assert compose(u_base, a, scale, low, high).tobytes() == ref.tobytes()
        assert apply_residual(u_base, residual_delta(a, scale), low, high).tobytes() == ref.tobytes()
    batch = rng.normal(0, 1.5, size=(4, 3))
    assert residual_delta(batch, scale).tobytes() == (scale * np.clip(batch, -1.0, 1.0)).tobytes()


def test_held_residual_holds_over_the_period():
    """HeldResidual (the policy-side hold) calls the agent on control steps 0, k, 2k, ... only."""
    from smc_gym.wrappers.residual import HeldResidual, compose

    low, high, scale = np.array([-1.0]), np.array([1.0]), np.array([0.5])
    hold = HeldResidual(scale, low, high, period=3)
    calls, out = [], []
    for i in range(7):
        u = hold.control(np.array([0.1 * i]), lambda mask, i=i: calls.append(i) or np.array([i / 10.0]))
        out.append(u)
    assert calls == [0, 3, 6]
    held = [0, 0, 0, 3, 3, 3, 6]
    for i, u in enumerate(out):
        assert u.tobytes() == compose(np.array([0.1 * i]), np.array([held[i] / 10.0]), scale, low, high).tobytes()
    hold.reset()
    hold.control(np.zeros(1), lambda mask: calls.append("r") or np.zeros(1))
    assert calls[-1] == "r"
    # batched: one counter per env, reset(indices) restarts some
    hb = HeldResidual(scale, low, high, period=2, num_envs=3)
    masks = []
    for _ in range(3):
        hb.control(np.zeros((3, 1)), lambda mask: masks.append(mask.copy()) or np.ones((int(mask.sum()), 1)))
        if len(masks) == 1:
            hb.reset(np.array([1]))
    assert [m.tolist() for m in masks] == [[True] * 3, [False, True, False], [True, False, True]]


# ----------------------------------------------------------------------------- entry point, layers
def test_residual_ids_entry_point_is_in_agents():
    import subprocess
    import sys

    code = ("import smc_gym, sys, gymnasium as gym\n"
            "gym.make('smc_gym/CartPole-v0')\n"
            "assert 'agents' not in sys.modules, 'import smc_gym imported agents'\n"
            "import smc_gym.wrappers\n"
            "assert 'agents' not in sys.modules, 'smc_gym.wrappers imported agents'\n"
            "env = gym.make('smc_gym/CartPoleResidual-v0')\n"
            "assert 'agents.residual_envs' in sys.modules\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
    for rid in smc_gym.RESIDUAL_ENVS:
        assert gym.spec(rid).entry_point == "agents.residual_envs:make_residual_env"


def _residual_layer(env):
    while not hasattr(env, "base_policy"):
        env = env.env
    return env


def test_residual_ids_accept_every_wrapper_kwarg():
    from smc_gym.wrappers import ResidualSMC

    env = gym.make("smc_gym/CartPoleResidual-v0", base="cartpole/tsmc", base_kwargs={"gamma": 2.0},
                   scale=1.5, agent_period=2, base_action_in_obs=False, duration=0.5)
    res = _residual_layer(env)
    assert isinstance(res, ResidualSMC)
    assert type(res.base_policy).__name__ == "TSMC" and res.base_policy.gains.gamma == 2.0
    assert res.scale.tolist() == [1.5] and res.agent_period == 2 and not res.base_action_in_obs
    assert env.observation_space.shape == env.unwrapped.observation_space.shape
    obs, _ = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert info["t"] == pytest.approx(2 * env.unwrapped.dt)
    # the wrapper takes a ready base policy; the agents entry point builds it from the name
    from agents.residual_envs import make_residual_env

    direct = make_residual_env("smc_gym/CartPole-v0", "cartpole/ftsmc_sta", (5.0,))
    assert isinstance(direct, ResidualSMC) and type(direct.base_policy).__name__ == "FTSMCSTA"


def test_residual_env_card_lists_the_registered_defaults():
    from smc_gym.wrappers import ResidualSMC

    doc = ResidualSMC.__doc__
    for word in ("Observation", "Action", "Base", "Scale", "Period", "compose"):
        assert word in doc
    for rid, (_base_id, base, _scale, period) in smc_gym.RESIDUAL_ENVS.items():
        row = next(line for line in doc.splitlines() if f"``{rid.split('/', 1)[1]}``" in line)
        assert f"``{base}``" in row and row.split()[-1] == str(period), row
