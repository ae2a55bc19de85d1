"""Edge inputs: YAML that expands without bound, stepping a finished episode, edge kwargs and
scenario data. Every bad input is refused with a ConfigError (or ResetNeeded) naming the key
or the file, before any simulation; valid inputs give the same floats as before."""

import math

import gymnasium as gym
import numpy as np
import pytest
import yaml
from helpers import CART_SCENARIO

import smc_gym
from smc_gym.errors import ConfigError
from smc_gym.scenarios import get_scenario, load_scenario, scenario_from_dict

QTR = {
    "name": "mine",
    "plant": "qtr",
    "duration": 0.02,
    "initial_state": {"fixed": [0, 0, 0, 0, 0, 0]},
    "reference": {"type": "constant", "values": [0.05, 0.09, 0.03]},
}
CART = CART_SCENARIO
ALL_IDS = list(smc_gym.ENVS) + list(smc_gym.RESIDUAL_ENVS)

BOMB = """\
name: bomb
plant: cartpole
duration: 1.0
initial_state: {fixed: [0, 0, 0, 0]}
reference: {type: constant, values: [0.0]}
a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
description: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
"""


# ------------------------------------------------------------------ item 2: YAML bounds
def _write(tmp_path, text, name="s.yml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_scenario_yaml_alias_chain_refused_naming_file(tmp_path):
    p = _write(tmp_path, BOMB)
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    msg = str(exc.value)
    assert str(p) in msg and ("alias" in msg.lower() or "anchor" in msg.lower())


def test_scenario_yaml_anchor_alone_refused(tmp_path):
    text = yaml.safe_dump(CART).replace("name: mine", "name: &n mine")
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError, match="anchor"):
        load_scenario(p)


def test_merge_key_refused(tmp_path):
    p = _write(tmp_path, "base: &b {x: 1}\nother:\n  <<: *b\n")
    with pytest.raises(ConfigError):
        load_scenario(p)


@pytest.mark.parametrize("text", ["name: [1, 2\n", "a: b: c\n", "\tname: x\n"])
def test_bad_yaml_names_the_file(tmp_path, text):
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    assert str(p) in str(exc.value) and "<unicode string>" not in str(exc.value)


def test_python_tags_still_refused(tmp_path):
    p = _write(tmp_path, "name: !!python/object/apply:os.system ['echo hacked']\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    assert str(p) in str(exc.value)


def test_deep_nesting_refused_not_recursion_error(tmp_path):
    p = _write(tmp_path, "description: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError):
        load_scenario(p)


def test_scenario_top_level_must_be_mapping(tmp_path):
    p = _write(tmp_path, "- 1\n- 2\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    assert str(p) in str(exc.value)


@pytest.mark.parametrize("desc", [["a", "b"], {"x": 1}, 3, "x" * 10_001])
def test_description_plain_bounded_string(desc):
    with pytest.raises(ConfigError, match="description"):
        scenario_from_dict({**CART, "description": desc})


def test_description_at_bound_accepted():
    assert scenario_from_dict({**CART, "description": "x" * 10_000}).description == "x" * 10_000
    with pytest.raises(ConfigError, match="description"):
        get_scenario("cartpole_paper_case1", "cartpole").replace(description=["x"])


def test_exponent_floats_read_as_numbers(tmp_path):
    text = yaml.safe_dump({**QTR, "duration": 0.5}).replace("duration: 0.5", "duration: 2e-2")
    text = text.replace("- 0.05", "- 5E-2")
    p = _write(tmp_path, text)
    sc = load_scenario(p)
    assert sc.duration == 0.02 and sc.reference.values[0] == 0.05
    assert gym.make("smc_gym/QTRAttitude-v0", scenario=sc).unwrapped.max_steps == 20
    # a quoted exponent stays a string (and is refused as a duration)
    p2 = _write(tmp_path, text.replace("duration: 2e-2", "duration: '2e-2'"), "q.yml")
    with pytest.raises(ConfigError, match="duration"):
        load_scenario(p2)


def test_one_shared_safe_loader():
    import train.config as tc
    from smc_gym import yamlio

    assert tc.SafeLoader is yamlio.SafeLoader
    assert tc.parse_value("3e-4") == 3e-4 and tc.parse_value("1E5") == 1e5
    with pytest.raises(ConfigError):
        tc.parse_value("&a [1, *a]")


def test_train_config_alias_refused_naming_file(tmp_path):
    from train.config import resolve_config

    p = _write(tmp_path, "default: &d {n_envs: 2}\nsmc_gym/CartPole-v0: *d\n", "cfg.yml")
    with pytest.raises(ConfigError) as exc:
        resolve_config("smc_gym/CartPole-v0", "ppo", config_file=p)
    msg = str(exc.value)
    assert str(p) in msg and ("alias" in msg.lower() or "anchor" in msg.lower())


def test_train_config_bad_yaml_names_file(tmp_path):
    from train.config import resolve_config

    p = _write(tmp_path, "n_envs: [1, 2\n", "cfg.yml")
    with pytest.raises(ConfigError) as exc:
        resolve_config("smc_gym/CartPole-v0", "ppo", config_file=p)
    assert str(p) in str(exc.value) and "<unicode string>" not in str(exc.value)
    p = _write(tmp_path, "n_envs: !!python/name:os.system\n", "cfg2.yml")
    with pytest.raises(ConfigError) as exc:
        resolve_config("smc_gym/CartPole-v0", "ppo", config_file=p)
    assert str(p) in str(exc.value)


def test_dump_yaml_writes_no_aliases_and_reads_back(tmp_path):
    from train.config import dump_yaml, load_yaml_file, resolve_config

    cfg = resolve_config("smc_gym/CartPole-v0", "ppo")
    shared = [64, 64]
    cfg["policy_kwargs"] = {"net_arch": {"pi": shared, "vf": shared}}
    cfg["eval_env_kwargs"] = cfg["env_kwargs"] = {"duration": 1e-3 * 5000}
    cfg["learning_rate"] = 3e-5
    p = tmp_path / "config.yml"
    dump_yaml(cfg, p)
    text = p.read_text()
    assert "&" not in text and "*" not in text
    back = load_yaml_file(p)
    assert back == cfg
    assert yaml.safe_load(text) == cfg  # a reader with plain PyYAML gets the same
    # strings the reader would take for numbers are quoted
    dump_yaml({"a": "1e-3", "b": ".5e3", "c": 1e-30}, p)
    assert load_yaml_file(p) == {"a": "1e-3", "b": ".5e3", "c": 1e-30}


def test_yaml_file_size_bounded(tmp_path):
    p = _write(tmp_path, "description: " + "x" * (2 * 1024 * 1024) + "\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    assert str(p) in str(exc.value)


# ------------------------------------------------- item 11: stepping a finished episode
def _make(env_id, **kw):
    return gym.make(env_id, duration=0.05, **kw)


def _layer(env, cls):
    while not isinstance(env, cls):
        env = env.env
    return env


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_step_after_truncation_raises_reset_needed(env_id):
    env = _make(env_id)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    for _ in range(1000):
        obs, r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert trunc and not term
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(a)
    # and the unwrapped env too (gym.make's wrappers do not check this)
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.unwrapped.step(np.zeros(env.unwrapped.action_space.shape))
    env.reset(seed=0)
    env.step(a)  # a reset starts a new episode
    env.close()


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_step_before_reset_raises_reset_needed(env_id):
    env = _make(env_id)
    with pytest.raises(gym.error.ResetNeeded):
        env.unwrapped.step(np.zeros(env.unwrapped.action_space.shape))
    if env_id in smc_gym.RESIDUAL_ENVS:
        from smc_gym.wrappers.residual import ResidualSMC

        with pytest.raises(gym.error.ResetNeeded):
            _layer(env, ResidualSMC).step(np.zeros(env.action_space.shape, dtype=np.float32))


def test_step_after_termination_raises_reset_needed():
    from smc_gym.scenarios import FixedState

    sc = get_scenario("cartpole_paper_case1", "cartpole").replace(
        name="blowup", initial_state=FixedState((0.1, 9.0e3, 0.0, 0.0))
    )
    env = gym.make("smc_gym/CartPole-v0", scenario=sc)
    env.reset(seed=0)
    *_, term, trunc, info = env.step(np.zeros(1))
    assert term and info["diverged"]
    with pytest.raises(gym.error.ResetNeeded, match="ended"):
        env.step(np.zeros(1))


def test_same_trajectory_after_a_finished_episode():
    env = _make("smc_gym/QTRAttitude-v0", scenario="qtr_random_steps")

    def run():
        out = [env.reset(seed=3)[0]]
        for k in range(100):
            obs, r, term, trunc, _ = env.step(np.full(3, 0.01 * k))
            out.append(obs)
            if term or trunc:
                return out

    a, b = run(), run()
    assert len(a) == 51
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_usv_parallel_step_after_end_raises_reset_needed():
    from smc_gym.envs import usv_formation_v0

    env = usv_formation_v0.parallel_env(duration=0.03)
    with pytest.raises(gym.error.ResetNeeded):
        env.step({a: np.zeros(3) for a in env.possible_agents})
    env.reset(seed=0)
    while env.agents:
        _, _, _, trunc, _ = env.step({a: np.zeros(3) for a in env.agents})
    assert all(trunc.values())
    with pytest.raises(gym.error.ResetNeeded, match="ended"):
        env.step({a: np.zeros(3) for a in env.possible_agents})


# ------------------------------------------------- item 12: edge kwargs and scenario data
@pytest.mark.parametrize("env_id", list(smc_gym.ENVS))
@pytest.mark.parametrize(
    "kw,key",
    [
        ({"substeps": 1.5}, "substeps"),
        ({"substeps": 0}, "substeps"),
        ({"substeps": True}, "substeps"),
        ({"substeps": "2"}, "substeps"),
        ({"substeps": 10**9}, "substeps"),
        ({"duration": 1e308}, "duration"),
        ({"duration": float("nan")}, "duration"),
        ({"dt": 1e308}, "dt"),
        ({"dt": 0.0}, "dt"),
        ({"dt": np.float64("inf")}, "dt"),
        ({"dt": 0.02, "duration": 0.01}, "dt"),
        ({"dt": 1e-9, "duration": 1e5}, "steps"),
    ],
    ids=lambda v: repr(v) if not isinstance(v, str) else v,
)
def test_edge_kwargs_refused_naming_key_and_range(env_id, kw, key):
    with pytest.raises(ConfigError) as exc:
        gym.make(env_id, **kw)
    msg = str(exc.value)
    assert key in msg
    assert "allowed" in msg or "integer in [" in msg or "number in (" in msg  # the allowed range is stated


@pytest.mark.parametrize("env_id", list(smc_gym.ENVS))
def test_numpy_integers_accepted_same_floats(env_id):
    def run(**kw):
        env = gym.make(env_id, **kw)
        obs, _ = env.reset(seed=1)
        out = [obs]
        for _ in range(3):
            out.append(env.step(env.action_space.high * 0.1)[0])
        return env.unwrapped, out

    e1, a = run(substeps=2, duration=1, dt=0.01)
    e2, b = run(substeps=np.int64(2), duration=np.int64(1), dt=np.float64(0.01))
    e3, c = run(substeps=2.0, duration=np.int32(1), dt=np.float32(0.01).item())
    assert type(e2.substeps) is int and e2.substeps == 2 and type(e2.duration) is float
    assert e1.max_steps == e2.max_steps == 100
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert e3.substeps == 2


def test_numpy_numbers_in_settings_accepted():
    e = gym.make("smc_gym/CartPole-v0", disturbance_scale=np.int64(1), uncertainty_scale=np.float32(0.5))
    assert e.unwrapped.cfg["disturbance_scale"] == 1.0 and type(e.unwrapped.cfg["disturbance_scale"]) is float
    h = gym.make("smc_gym/QuanserHover3DOF-v0", encoder_counts=np.int64(4096), gext_bias=np.array([0.0, 0.1, 0.0]))
    assert h.unwrapped.cfg["encoder_counts"] == 4096 and type(h.unwrapped.cfg["encoder_counts"]) is int
    with pytest.raises(ConfigError, match="encoder_counts"):
        gym.make("smc_gym/QuanserHover3DOF-v0", encoder_counts=4096.5)
    with pytest.raises(ConfigError, match="encoder_counts"):
        gym.make("smc_gym/QuanserHover3DOF-v0", encoder_counts=np.bool_(True))


@pytest.mark.parametrize(
    "ref,key",
    [
        ({"type": "constant", "values": [0.05]}, "reference"),
        ({"type": "constant", "values": [0.05, 0.1, 0.1, 0.1]}, "reference"),
        ({"type": "sine", "amplitude": [0.1, 0.1], "omega": [1.0, 1.0]}, "reference"),
        ({"type": "steps", "times": [0, 1], "values": [[0.1], [0.2]]}, "reference"),
        ({"type": "random_steps", "times": [0, 1], "low": [0.0], "high": [0.1]}, "reference"),
    ],
)
def test_reference_with_wrong_channel_count_refused_at_make(ref, key):
    sc = scenario_from_dict({**QTR, "reference": ref})
    with pytest.raises(ConfigError) as exc:
        gym.make("smc_gym/QTRAttitude-v0", scenario=sc)
    assert key in str(exc.value) and "3" in str(exc.value)


@pytest.mark.parametrize(
    "ref,key",
    [
        ({"type": "steps", "times": [0, 1, 2], "values": [[0.1, 0, 0], [0.2, 0, 0]]}, "times"),
        ({"type": "steps", "times": [0], "values": [[0.1, 0, 0], [0.2, 0, 0]]}, "times"),
        ({"type": "steps", "times": [0, 1], "values": [[0.1, 0, 0], [0.2, 0]]}, "values"),
        ({"type": "steps", "times": [0, 2, 1], "values": [[0, 0, 0], [1, 0, 0], [2, 0, 0]]}, "times"),
        ({"type": "steps", "times": [0, 1, 1], "values": [[0, 0, 0], [1, 0, 0], [2, 0, 0]]}, "times"),
        ({"type": "steps", "times": [-1, 1], "values": [[0, 0, 0], [1, 0, 0]]}, "times"),
        ({"type": "steps", "times": [1, 2], "values": [[0, 0, 0], [1, 0, 0]]}, "times"),
        ({"type": "random_steps", "times": [0, 5, 3], "low": [0, 0, 0], "high": [1, 1, 1]}, "times"),
        ({"type": "random_steps", "times": [0, 5], "low": [0, 0], "high": [1, 1, 1]}, "low"),
        ({"type": "random_steps", "times": [0, 5], "low": [0, 2, 0], "high": [1, 1, 1]}, "low"),
        ({"type": "sine", "amplitude": [0.1, 0.1, 0.1], "omega": [1.0, 1.0]}, "omega"),
        ({"type": "sine", "amplitude": [0.1, 0.1, 0.1], "omega": [1.0] * 3, "phase": [0.0]}, "phase"),
        ({"type": "sine", "amplitude": [0.1, 0.1, 0.1], "omega": [1.0] * 3, "offset": [0.0] * 4}, "offset"),
    ],
)
def test_inconsistent_reference_refused_at_load(ref, key, tmp_path):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict({**QTR, "reference": ref})
    assert key in str(exc.value)
    p = tmp_path / "s.yml"
    p.write_text(yaml.safe_dump({**QTR, "reference": ref}))
    with pytest.raises(ConfigError, match=key):
        load_scenario(p)


@pytest.mark.parametrize("dur", [1e308, 1e7, 0.0, True, "1e-3"])
def test_scenario_duration_bounded(dur):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict({**QTR, "duration": dur})
    assert "duration" in str(exc.value)


def test_scenario_numpy_numbers_accepted():
    sc = scenario_from_dict({**QTR, "duration": np.int64(1), "initial_state": {"fixed": list(np.zeros(6))}})
    assert sc.duration == 1.0 and sc.initial_state.values == (0.0,) * 6


def test_valid_scenarios_still_build():
    for plant in ("cartpole", "qtr", "hover", "usv"):
        from smc_gym.scenarios import list_scenarios

        for name in list_scenarios(plant):
            assert math.isfinite(get_scenario(name, plant).duration)
