"""Contract tests over every registered single-agent id and every scenario of its plant."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import smc_gym
from smc_gym.errors import ConfigError, InvalidActionError, UnknownScenarioError
from smc_gym.scenarios import FixedState, get_scenario, list_scenarios

PLANT = {
    "smc_gym/CartPole-v0": "cartpole",
    "smc_gym/QTRAttitude-v0": "qtr",
    "smc_gym/QuanserHover3DOF-v0": "hover",
    "smc_gym/USVFormation-v0": "usv",
}
def _available(env_id):
    try:
        list_scenarios(PLANT[env_id])
        gym.spec(env_id).make  # noqa: B018
        return True
    except ModuleNotFoundError:
        return False


IDS = [i for i in smc_gym.ENVS if _available(i)]
SCENARIO_CASES = [(i, s) for i in IDS for s in list_scenarios(PLANT[i])]


def test_every_registered_env_is_importable():
    """Every registered id has its plant's scenarios and env module (none silently skipped)."""
    assert set(smc_gym.ENVS) == set(PLANT)
    missing = [i for i in smc_gym.ENVS if not _available(i)]
    assert not missing, f"registered but not importable: {missing}"
    for i in smc_gym.ENVS:
        gym.make(i, duration=0.05).close()


@pytest.mark.parametrize("env_id,scenario", SCENARIO_CASES)
def test_check_env_every_scenario(env_id, scenario):
    env = gym.make(env_id, scenario=scenario, duration=0.2)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id, duration=0.2)
    sb3_check(env.unwrapped, warn=False)


@pytest.mark.parametrize("env_id", IDS)
def test_registered_without_step_limit(env_id):
    assert gym.spec(env_id).max_episode_steps is None


@pytest.mark.parametrize("env_id,scenario", SCENARIO_CASES)
def test_same_seed_same_trajectory(env_id, scenario):
    def run(seed):
        env = gym.make(env_id, scenario=scenario, duration=0.05)
        rng = np.random.default_rng(123)
        obs, info = env.reset(seed=seed)
        out = [obs, info["state"]]
        for _ in range(20):
            a = rng.uniform(env.action_space.low, env.action_space.high) * 0.1
            obs, r, term, trunc, info = env.step(a)
            out += [obs, info["state"], np.array([r])]
            if term or trunc:
                break
        return out

    a, b = run(7), run(7)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    if get_scenario(scenario, PLANT[env_id]).random:
        c = run(8)
        assert any(not np.array_equal(x, y) for x, y in zip(a, c))


@pytest.mark.parametrize("env_id", IDS)
def test_info_contract(env_id):
    env = gym.make(env_id, duration=0.05)
    obs, info = env.reset(seed=0)
    for k in ("t", "state", "reference", "control", "disturbance"):
        assert k in info
    assert info["t"] == 0.0
    assert np.all(info["control"] == 0.0)
    dt = env.unwrapped.dt
    a = np.asarray(env.action_space.high * 0.1, dtype=np.float64)
    obs, r, term, trunc, info = env.step(a)
    assert info["t"] == pytest.approx(dt)
    # values are fresh arrays owned by the caller
    s = info["state"].copy()
    info["state"][...] = 1e9
    obs2, *_ , info2 = env.step(a)
    assert not np.any(info2["state"] == 1e9)
    assert np.all(np.isfinite(s))


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize(
    "bad",
    [np.zeros(17), np.array([np.nan] * 1), "abc", None, np.array([np.inf] * 1)],
    ids=["shape", "nan", "str", "none", "inf"],
)
def test_bad_action_raises_value_error(env_id, bad):
    env = gym.make(env_id, duration=0.05)
    env.reset(seed=0)
    m = env.action_space.shape[0]
    if isinstance(bad, np.ndarray) and bad.shape == (1,):
        bad = np.full(m, bad[0])
    with pytest.raises(ValueError) as exc:
        env.step(bad)
    assert "smc_gym" in str(exc.value) or env_id.split("/")[1].split("-")[0] in str(exc.value)


@pytest.mark.parametrize("env_id", IDS)
def test_out_of_range_action_is_clipped(env_id):
    env = gym.make(env_id, duration=0.05)
    env.reset(seed=0)
    hi = env.action_space.high
    _, _, _, _, info_big = env.step(hi * 10.0)
    env.reset(seed=0)
    _, _, _, _, info_hi = env.step(hi.copy())
    np.testing.assert_array_equal(info_big["control"], info_hi["control"])
    np.testing.assert_array_equal(info_big["state"], info_hi["state"])


@pytest.mark.parametrize("env_id", IDS)
def test_float32_action_accepted(env_id):
    env = gym.make(env_id, duration=0.05)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, dtype=np.float32))


@pytest.mark.parametrize("env_id", IDS)
def test_unknown_scenario_lists_valid_ones(env_id):
    with pytest.raises(UnknownScenarioError) as exc:
        gym.make(env_id, scenario="no_such_scenario")
    assert list_scenarios(PLANT[env_id])[0] in str(exc.value)


@pytest.mark.parametrize("env_id", IDS)
def test_unknown_kwarg_is_type_error_naming_it(env_id):
    with pytest.raises(TypeError) as exc:
        gym.make(env_id, no_such_kwarg=1)
    assert "no_such_kwarg" in str(exc.value)


def test_bad_setting_value_names_key():
    with pytest.raises(ConfigError, match="disturbance_scale"):
        gym.make("smc_gym/CartPole-v0", disturbance_scale=float("nan"))
    with pytest.raises(ConfigError, match="uncertainty_scale"):
        gym.make("smc_gym/CartPole-v0", uncertainty_scale="lots")
    with pytest.raises(ConfigError, match="duration"):
        gym.make("smc_gym/CartPole-v0", duration=-1.0)


def test_duration_kwarg_truncates():
    env = gym.make("smc_gym/CartPole-v0", duration=0.1)
    env.reset(seed=0)
    for k in range(10):
        *_, trunc, _ = env.step(np.zeros(1))
        assert trunc == (k == 9)


def test_divergence_ends_episode_with_flag_and_finite_obs():
    sc = get_scenario("cartpole_paper_case1", "cartpole").replace(
        name="blowup", initial_state=FixedState((0.1, 9.0e3, 0.0, 0.0))
    )
    env = gym.make("smc_gym/CartPole-v0", scenario=sc)
    obs0, _ = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.zeros(1))
    assert term and info["diverged"]
    assert np.isfinite(obs).all() and np.isfinite(r)


def test_user_scenario_object():
    sc = get_scenario("cartpole_paper_case1", "cartpole").replace(name="mine", duration=0.5)
    env = gym.make("smc_gym/CartPole-v0", scenario=sc)
    env.reset(seed=0)
    assert env.unwrapped.max_steps == 50


def test_invalid_action_error_is_value_error():
    assert issubclass(InvalidActionError, ValueError)


@pytest.mark.parametrize("env_id", IDS)
def test_render_rgb_array(env_id):
    env = gym.make(env_id, duration=0.05, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape))
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    env.close()
