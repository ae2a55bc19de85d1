"""Property-based tests (hypothesis, fixed CI profile) over every registered single-agent id.

Random seeds, random valid actions, actions at and far beyond the bounds, random scenario
parameters within their documented ranges: nothing non-finite ever leaves reset or step; an
invalid action raises a ValueError naming the env; a finite out-of-range action is clipped.
"""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import smc_gym
from smc_gym.scenarios import list_scenarios

try:
    from tests.test_env_contract import PLANT, _available
except ImportError:  # pragma: no cover
    from test_env_contract import PLANT, _available

IDS = [i for i in smc_gym.ENVS if _available(i)]

# documented ranges of the scale-type settings each plant offers (absent ones are skipped)
RANGES = {
    "disturbance_scale": (0.0, 2.0),
    "uncertainty_scale": (0.0, 1.5),
    "inertia_scale": (0.82, 1.18),
    "noise_std_deg": (0.0, 0.2),
}


def _finite(x):
    return np.all(np.isfinite(np.asarray(x, dtype=np.float64)))


def _check_info(info):
    for k in ("state", "reference", "control", "disturbance"):
        assert _finite(info[k]), (k, info[k])


@pytest.mark.parametrize("env_id", IDS)
@given(data=st.data())
def test_fuzz_steps_stay_finite(env_id, data):
    probe = gym.make(env_id, duration=0.05)
    schema = getattr(probe.unwrapped, "schema", {})
    scen = data.draw(st.sampled_from(list_scenarios(PLANT[env_id])), label="scenario")
    kw = {}
    for name, (lo, hi) in RANGES.items():
        if name in schema and data.draw(st.booleans(), label=f"set {name}"):
            kw[name] = data.draw(st.floats(lo, hi, allow_nan=False), label=name)
    dt = probe.unwrapped.dt
    env = gym.make(env_id, scenario=scen, duration=40 * dt, **kw)
    seed = data.draw(st.integers(0, 2**31 - 1), label="seed")
    obs, info = env.reset(seed=seed)
    assert _finite(obs)
    _check_info(info)
    hi = env.action_space.high
    m = hi.shape[0]
    for _ in range(40):
        kind = data.draw(st.sampled_from(["inside", "bound", "beyond"]), label="kind")
        if kind == "inside":
            a = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=m, max_size=m))) * hi
        elif kind == "bound":
            a = np.array(data.draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=m, max_size=m))) * hi
        else:
            a = np.array(data.draw(st.lists(st.floats(-1e12, 1e12, allow_nan=False), min_size=m, max_size=m)))
        obs, r, term, trunc, info = env.step(a)
        assert _finite(obs) and np.isfinite(r)
        _check_info(info)
        if info["control"].shape == hi.shape:  # the applied control respects the actuator limits
            assert np.all(np.abs(info["control"]) <= hi * (1 + 1e-9)), (a, info["control"])
        if term or trunc:
            with pytest.raises(gym.error.ResetNeeded):  # a finished episode is never stepped on
                env.step(a)
            break


@pytest.mark.parametrize("env_id", IDS)
@given(
    bad=st.one_of(
        st.lists(st.floats(allow_nan=False), min_size=0, max_size=8).map(np.array),
        st.just(np.array([np.nan])),
        st.just(np.array([np.inf])),
        st.text(max_size=5),
        st.just(None),
        st.just({"u": 1}),
    )
)
def test_fuzz_invalid_actions_raise_value_error(env_id, bad):
    env = gym.make(env_id, duration=0.05)
    env.reset(seed=0)
    m = env.action_space.shape[0]
    if isinstance(bad, np.ndarray) and bad.shape == (1,) and not np.isfinite(bad).all():
        bad = np.full(m, bad[0])
    if isinstance(bad, np.ndarray) and bad.shape == (m,) and np.isfinite(bad).all():
        return  # a valid action
    with pytest.raises(ValueError) as exc:
        env.step(bad)
    assert "smc_gym" in str(exc.value) or "USV" in str(exc.value)


@given(data=st.data())
def test_fuzz_usv_parallel_env(data):
    """The PettingZoo USV env: random scenario, seed, disturbance scale and actions at/beyond the bounds."""
    from smc_gym.envs import usv_formation_v0

    scen = data.draw(st.sampled_from(list_scenarios("usv")), label="scenario")
    ds = data.draw(st.floats(0.0, 2.0), label="disturbance_scale")
    env = usv_formation_v0.parallel_env(scenario=scen, disturbance_scale=ds, duration=0.3)
    obs, infos = env.reset(seed=data.draw(st.integers(0, 2**31 - 1), label="seed"))
    assert all(_finite(o) for o in obs.values())
    hi = env.action_space(env.possible_agents[0]).high
    while env.agents:
        acts = {}
        for a in env.agents:
            scale = data.draw(st.sampled_from([0.5, 1.0, 1e6]), label="scale")
            acts[a] = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3))) * hi * scale
        obs, rew, term, trunc, infos = env.step(acts)
        for a in obs:
            assert _finite(obs[a]) and np.isfinite(rew[a])
            _check_info(infos[a])
            assert np.all(np.abs(infos[a]["control"]) <= hi * (1 + 1e-9))
    with pytest.raises(gym.error.ResetNeeded):
        env.step({a: np.zeros(3) for a in env.possible_agents})
    env.reset(seed=0)
    bad = data.draw(st.sampled_from([np.array([np.nan, 0, 0]), np.zeros(4), "x"]), label="bad")
    with pytest.raises(ValueError):
        env.step({a: (bad if i == 0 else np.zeros(3)) for i, a in enumerate(env.agents)})
