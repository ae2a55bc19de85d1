"""PettingZoo's own test suite on the USV formation env, and its ``max_cycles``.

The six ``pettingzoo.test`` checks (``parallel_api_test``, ``api_test``, ``parallel_seed_test``,
``seed_test``, ``max_cycles_test``, ``render_test``) on ``smc_gym.envs.usv_formation_v0``, with
short durations (5 steps of 0.01 s) so that every episode reaches its end inside the checks;
then ``max_cycles`` itself: truncation at whichever of ``max_cycles`` and the duration comes
first, no number changed before it, validation, and PettingZoo's attribute assignment.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)

from smc_gym.envs import usv_formation_v0
from smc_gym.errors import ConfigError

SHORT = 0.05  # s: 5 control steps of dt = 0.01 s


@pytest.fixture(autouse=True)
def _quiet():
    # PettingZoo's checks warn about float64 Boxes and inf bounds; matplotlib (Agg) about "human"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


def _zero_actions(env) -> dict:
    return {a: np.zeros(3) for a in env.agents}


# ------------------------------------------------------------------ pettingzoo.test, all six
def test_parallel_api_test_runs_to_the_duration():
    env = usv_formation_v0.parallel_env(duration=SHORT)
    parallel_api_test(env, num_cycles=20)
    # the check set max_cycles = 20 > 5 steps: the duration ended both episodes
    assert env.max_cycles == 20 and env.max_steps == 5
    assert env.agents == [] and env.t == pytest.approx(SHORT)


def test_parallel_api_test_max_cycles_assignment_truncates():
    env = usv_formation_v0.parallel_env()  # 30 s = 3000 steps
    parallel_api_test(env, num_cycles=3)  # sets env.max_cycles = 3 before its episodes
    assert env.max_steps == 3 and env.agents == [] and env._k == 3


def test_api_test_aec_three_followers(monkeypatch):
    aec = usv_formation_v0.env(scenario="usv_triangle3", duration=SHORT)
    par = aec.unwrapped
    ends = []
    end = par._end_episode
    monkeypatch.setattr(par, "_end_episode", lambda: (ends.append(par._k), end()))
    api_test(aec, num_cycles=20)
    assert aec.possible_agents == ["usv_1", "usv_2", "usv_3"]
    assert ends == [5]  # api_test's play loop (20 cycles) ran one episode to its truncation


def test_parallel_seed_test_random_scenario():
    parallel_seed_test(
        lambda: usv_formation_v0.parallel_env(scenario="usv_train", duration=SHORT, disturbance_scale="random"),
        num_cycles=20,
    )


def test_seed_test_aec_random_scenario():
    seed_test(
        lambda: usv_formation_v0.env(scenario="usv_train", duration=SHORT, disturbance_scale="random"), num_cycles=20
    )


def test_seed_tests_can_fail_reset_seed_matters():
    # what the seed tests compare is seed-dependent: usv_train draws the initial state
    a, _ = usv_formation_v0.parallel_env(scenario="usv_train").reset(seed=42)
    b, _ = usv_formation_v0.parallel_env(scenario="usv_train").reset(seed=43)
    c, _ = usv_formation_v0.parallel_env(scenario="usv_train").reset(seed=42)
    assert not np.array_equal(a["usv_1"], b["usv_1"])
    np.testing.assert_array_equal(a["usv_1"], c["usv_1"])


def test_max_cycles_test_on_the_module():
    max_cycles_test(usv_formation_v0)  # parallel_env(max_cycles=4) and env(max_cycles=4)


def test_render_test_every_mode():
    def env_fn(render_mode=None):
        return usv_formation_v0.env(render_mode=render_mode, duration=SHORT)

    frames = []

    def rgb_ok(img) -> bool:
        frames.append(img)
        return img.shape == (400, 640, 3) and img.std() > 0

    assert usv_formation_v0.parallel_env().metadata["render_modes"] == ["human", "rgb_array"]
    render_test(env_fn, custom_tests={"rgb_array": rgb_ok})
    assert len(frames) == 5  # reset + 4 rounds of steps


# ------------------------------------------------------------------------------- max_cycles
@pytest.mark.parametrize(
    ("max_cycles", "duration", "end"),
    [(3, SHORT, 3), (5, SHORT, 5), (7, SHORT, 5), (None, SHORT, 5), (2, None, 2)],
)
def test_truncates_at_whichever_comes_first(max_cycles, duration, end):
    env = usv_formation_v0.parallel_env(max_cycles=max_cycles, duration=duration)
    assert env.max_steps == end
    env.reset(seed=0)
    for k in range(1, end + 1):
        _, _, term, trunc, _ = env.step(_zero_actions(env))
        assert not any(term.values())
        assert all(trunc.values()) == (k == end) and len(set(trunc.values())) == 1
    assert env.agents == []
    with pytest.raises(gym.error.ResetNeeded, match=f"step {end} of {end}"):
        env.step({})
    env.reset(seed=0)  # a new episode counts again from 0
    assert env.agents == env.possible_agents


def test_default_is_the_duration_and_max_cycles_changes_no_number():
    ref = usv_formation_v0.parallel_env()
    assert ref.max_cycles is None and ref.max_steps == 3000 and ref.duration == 30.0
    cut = usv_formation_v0.parallel_env(max_cycles=40)
    o_ref, _ = ref.reset(seed=7)
    o_cut, _ = cut.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(40):
        acts = {a: rng.uniform(-500.0, 500.0, 3) for a in ref.agents}
        o_ref, r_ref, _, tr_ref, _ = ref.step(acts)
        o_cut, r_cut, _, tr_cut, _ = cut.step(acts)
        for a in ref.possible_agents:
            np.testing.assert_array_equal(o_ref[a], o_cut[a])
            assert r_ref[a] == r_cut[a]
    assert all(tr_cut.values()) and not any(tr_ref.values())
    np.testing.assert_array_equal(ref.state(), cut.state())


def test_aec_view_truncates_every_agent_at_max_cycles():
    aec = usv_formation_v0.env(max_cycles=2)
    aec.reset(seed=0)
    turns = []
    for agent in aec.agent_iter():
        _, _, term, trunc, _ = aec.last()
        turns.append((agent, trunc))
        aec.step(None if term or trunc else np.zeros(3))
    # 2 cycles of 2 agents, then each agent's last turn (truncated) with action None
    assert turns == [("usv_1", False), ("usv_2", False)] * 2 + [("usv_1", True), ("usv_2", True)]


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "4", 10**10, float("nan")])
def test_bad_max_cycles_is_a_clear_config_error(bad):
    with pytest.raises(ConfigError, match=r"usv_formation_v0 \(scenario 'usv_paper_ex1'\): max_cycles.*integer"):
        usv_formation_v0.parallel_env(max_cycles=bad)
    with pytest.raises(ConfigError, match="max_cycles"):
        usv_formation_v0.env(max_cycles=bad)
    env = usv_formation_v0.parallel_env(max_cycles=9)
    with pytest.raises(ValueError, match="max_cycles"):  # ConfigError is a ValueError
        env.max_cycles = bad
    assert env.max_cycles == 9 and env.max_steps == 9  # a rejected value changes nothing


def test_max_cycles_accepts_numpy_integers_and_can_be_cleared():
    env = usv_formation_v0.parallel_env(max_cycles=np.int64(12))
    assert env.max_cycles == 12 and type(env.max_cycles) is int and env.max_steps == 12
    env.max_cycles = None
    assert env.max_cycles is None and env.max_steps == 3000


def test_unknown_keyword_still_rejected_with_max_cycles_not_among_settings():
    with pytest.raises(TypeError, match=r"unknown keyword argument\(s\) \['max_cycle'\]"):
        usv_formation_v0.parallel_env(max_cycle=4)
