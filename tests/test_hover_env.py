"""Env tests of smc_gym/QuanserHover3DOF-v0: spaces, events, sensors, actuators, errors, determinism."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents
import smc_gym  # noqa: F401
from smc_gym.dynamics import hover as hv
from smc_gym.scenarios import FixedState, get_scenario, list_scenarios

ID = "smc_gym/QuanserHover3DOF-v0"
DEG = math.pi / 180


def make(**kw):
    return gym.make(ID, **kw).unwrapped


def run(env, actions, seed=0):
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, info))
        if term or trunc:
            break
    return out


def test_scenarios_listed():
    assert list_scenarios("hover") == [
        "hover_stab_mstw_ic", "hover_stab_stw_ic", "hover_track", "hover_motor_off", "hover_mass_manual", "hover_train",
    ]
    assert make().scenario.name == "hover_track"


@pytest.mark.parametrize("scenario", ["hover_track", "hover_mass_manual", "hover_train"])
@pytest.mark.parametrize("mode", ["torque", "voltage"])
def test_check_env(scenario, mode):
    check_env(gym.make(ID, scenario=scenario, action_mode=mode).unwrapped, skip_render_check=True)


def test_spaces_and_info_layout():
    env = make()
    assert env.action_space.shape == (3,)
    np.testing.assert_allclose(env.action_space.high, (1.1228, 1.1228, 0.3456), atol=1e-4)
    assert env.observation_space.shape == (19,)
    assert env.dt == 0.001 and env.substeps == 1 and env.max_steps == 50000
    obs, info = env.reset(seed=0)
    for k in ("t", "state", "reference", "control", "disturbance", "voltage"):
        assert k in info
    assert info["control"].shape == (3,) and info["voltage"].shape == (4,) and info["disturbance"].shape == (6,)
    venv = make(action_mode="voltage")
    assert venv.action_space.shape == (4,) and np.all(venv.action_space.high == 24.0)


def test_control_is_torque_of_applied_voltages_and_clip():
    env = make()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0, -0.3, 0.2]))  # roll clipped to 1.123 N m
    V = info["voltage"]
    assert np.all(np.abs(V) <= 24.0 + 1e-12)
    p = env.nominal
    T, *tau = hv.body_torques(*V, p.l, p.Kf, p.Kt, p.yaw_sign)
    np.testing.assert_allclose(info["control"], tau, atol=1e-14)
    obs = env._last_obs
    np.testing.assert_allclose(obs[15:19], V)
    # voltage mode: info["control"] still the 3 body torques
    venv = make(action_mode="voltage")
    venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.array([30.0, 1.0, 2.0, 3.0]))
    np.testing.assert_allclose(info["voltage"], [24.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(info["control"], hv.body_torques(24.0, 1.0, 2.0, 3.0, p.l, p.Kf, p.Kt)[1:])


def test_policy_in_voltage_mode_reproduces_torque_mode():
    trajs = []
    for mode in ("torque", "voltage"):
        env = make(scenario="hover_stab_mstw_ic", action_mode=mode, duration=0.3)
        pol = agents.make_policy("hover/mstw", env)
        obs, info = env.reset(seed=0)
        xs = []
        for _ in range(300):
            obs, _, _, _, info = env.step(pol.act(obs))
            xs.append(np.concatenate([info["state"], info["voltage"]]))
        trajs.append(np.array(xs))
    np.testing.assert_allclose(trajs[0], trajs[1], rtol=0, atol=1e-9)


def test_motor_off_event_timing_and_not_otherwise():
    a = np.array([0.0, -0.1, 0.0])  # pitch-down command: V1 (back) > 0
    env = make(motor_off_time=0.003)
    out = run(env, [a] * 6)
    V1 = [info["voltage"][0] for _, info in out[1:]]
    assert all(v > 0 for v in V1[:3]) and all(v == 0.0 for v in V1[3:])
    assert [info["motor_failed"] for _, info in out[1:4]] == [False, False, True]
    # the same with failed_motor=3 leaves motor 1 alone and kills motor 3 (front)
    env = make(motor_off_time=0.003, failed_motor=3)
    out = run(env, [a] * 6)
    assert all(info["voltage"][0] > 0 for _, info in out[1:]) and all(info["voltage"][2] == 0.0 for _, info in out[4:])
    # default hover_track: no event
    out = run(make(), [a] * 6)
    assert all(info["voltage"][0] > 0 and not info["motor_failed"] for _, info in out[1:])


def test_added_mass_first_acts_in_step_k():
    """mass_time = 5 dt: states at t_1..t_5 equal the no-mass run, from t_6 on they differ."""
    a = np.zeros(3)
    base = run(make(), [a] * 8)
    mass = run(make(mass_time=0.005), [a] * 8)
    for k in range(6):
        np.testing.assert_array_equal(base[k][1]["state"], mass[k][1]["state"])
    assert mass[6][1]["state"][4] < 0.0  # the gravity torque pitches the nose down
    assert [info["mass_attached"] for _, info in mass[:7]] == [False] * 5 + [True, True]
    np.testing.assert_allclose(mass[6][1]["disturbance"][3:], [0.0, -0.115 * 9.81 * 0.1969, 0.0], rtol=1e-3)
    assert np.all(base[6][1]["disturbance"] == 0.0)


def test_pushes_evaluated_at_rk4_stage_times():
    a = np.zeros(3)
    # all 7 random pulses start at t = 0.5 ms, inside the first step: only stage times see them
    env = make(pushes=True, push_mode="random", push_window=(0.0005, 0.0005))
    out = run(env, [a])
    assert np.any(out[1][1]["state"] != 0.0)
    env = make(pushes=True, push_mode="random", push_window=(0.001, 0.001))  # starts at t_1
    out = run(env, [a])
    assert np.all(out[1][1]["state"] == 0.0)


def test_fixed_pushes_and_disturbance_scale():
    env = make(scenario="hover_mass_manual")
    env.reset(seed=0)
    g = lambda t: env._gext(t, env._ep, __import__("smc_gym").backend.SCALAR)  # noqa: E731
    np.testing.assert_allclose(g(31.5), [0.1, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(g(35.5), [0.0, 0.0, 0.03], atol=1e-12)
    np.testing.assert_allclose(g(43.5), [0.1, 0.1, 0.03], atol=1e-12)
    np.testing.assert_allclose(g(37.25), [-0.1 * math.sin(math.pi / 4), 0.0, 0.0], atol=1e-12)
    for t in (30.9, 32.0, 32.5, 44.0, 50.0):
        assert g(t) == [0.0, 0.0, 0.0]
    env = make(scenario="hover_mass_manual", disturbance_scale=2.0, gext_bias=(0.01, 0.0, -0.02))
    env.reset(seed=0)
    np.testing.assert_allclose(env._gext(31.5, env._ep, __import__("smc_gym").backend.SCALAR), [0.22, 0.0, -0.04])


def test_random_pushes_and_training_scenario_draws():
    env = make(scenario="hover_train")
    eps = []
    for seed in range(6):
        env.reset(seed=seed)
        eps.append(env._ep)
        assert 0.85 <= env._ep.inertia_scale <= 1.15 and 0.0 <= env._ep.disturbance_scale <= 2.0
        assert all(1.0 <= t0 <= 18.0 for t0 in env._ep.push_t0) and len(env._ep.push_t0) == 7
    assert len({e.push_t0 for e in eps}) == 6 and len({e.inertia_scale for e in eps}) == 6
    env.reset(seed=3)
    assert env._ep == eps[3]
    _, info = env.reset(seed=3)
    assert info["inertia_scale"] == eps[3].inertia_scale
    np.testing.assert_allclose(env._ep.Jzz, eps[3].inertia_scale * 0.1104)


def test_determinism_same_seed():
    for scenario in ("hover_train", "hover_stab_stw_ic"):
        res = []
        for _ in range(2):
            env = gym.make(ID, scenario=scenario, duration=0.2)
            pol = agents.make_policy("hover/stw", env)
            obs, _ = env.reset(seed=7)
            seq = [obs]
            done = False
            while not done:
                obs, r, te, tr, info = env.step(pol.act(obs))
                seq.append(np.concatenate([obs, info["state"], [r]]))
                done = te or tr
            res.append(np.array(seq[1:]))
        np.testing.assert_array_equal(res[0], res[1])


def test_encoder_quantization_and_rate_filter():
    env = make(scenario="hover_stab_mstw_ic")
    obs, info = env.reset(seed=0)
    q = 2 * math.pi / 8192
    np.testing.assert_allclose(obs[:3] / q, np.round(obs[:3] / q), atol=1e-9)
    assert np.all(np.abs(obs[:3] - info["state"][:3]) <= q / 2 + 1e-15)
    assert np.all(obs[3:6] == 0.0)
    ideal = make(scenario="hover_stab_mstw_ic", encoder_counts=math.inf, rate_filter_wc=math.inf)
    obs_i, info_i = ideal.reset(seed=0)
    np.testing.assert_array_equal(obs_i[:6], info_i["state"])
    obs_i, _, _, _, info_i = ideal.step(np.array([0.5, 0.5, 0.1]))
    np.testing.assert_array_equal(obs_i[:6], info_i["state"])


def test_rate_filter_recursion():
    env = make(scenario="hover_stab_mstw_ic")
    obs0, _ = env.reset(seed=0)
    a = math.exp(-50.0 * 0.001)
    prev = obs0
    for _ in range(5):
        obs, *_ = env.step(np.array([0.3, -0.2, 0.1]))
        expect = a * prev[3:6] + (1 - a) * (obs[:3] - prev[:3]) / 0.001
        np.testing.assert_allclose(obs[3:6], expect, rtol=1e-12, atol=1e-12)
        prev = obs


def test_motor_lag():
    env = make(motor_tau=0.02)
    env.reset(seed=0)
    k = 1 - math.exp(-0.001 / 0.02)
    _, _, _, _, info = env.step(np.array([0.0, -0.1, 0.0]))
    v_cmd = hv.allocate(0.0, 0.0, -0.1, 0.0, 0.1969, hv.KF_MANUAL, hv.KT_MANUAL)
    np.testing.assert_allclose(info["voltage"], k * np.array(v_cmd), rtol=1e-12)


def test_variant_paper_literal_and_switches():
    env = make(variant="paper_literal")
    assert env.mass_matrix_mode == "printed" and env.actuator_constants == "paper_table1" and env.voltage_limit is None
    assert env.nominal.Kf == hv.KF_TABLE1 and env.nominal.m22_printed == 1.0
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(info["control"], [1.0, 0.0, 0.0], rtol=1e-9, atol=1e-15)  # no clip: exact torque
    assert np.max(np.abs(info["voltage"])) > 1e5
    env = make(variant="paper_literal", voltage_limit=24.0, mass_matrix="exact")
    assert env.voltage_limit == 24.0 and env.mass_matrix_mode == "exact"
    env = make(yaw_sign=-1)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.1]))
    V = info["voltage"]
    assert V[1] > 0 > V[0]  # with yaw_sign = -1 the right/left pair makes +tau_psi
    np.testing.assert_allclose(info["control"], [0, 0, 0.1], atol=1e-14)


def test_inertia_scale_changes_true_not_nominal():
    env = make(inertia_scale=1.1)
    env.reset(seed=0)
    assert env._ep.Jxx == pytest.approx(1.1 * 0.0552) and env.nominal.Jxx == 0.0552


def test_termination_above_45_deg():
    sc = get_scenario("hover_track", "hover").replace(name="tilted", initial_state=FixedState((44.9 * DEG, 0, 0, 10.0, 0, 0)))
    env = make(scenario=sc)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.zeros(3))
    assert term and not trunc and info["termination"] == "task"


@pytest.mark.parametrize(
    "kw",
    [
        {"mass_matrix": "wrong"}, {"action_mode": "thrust"}, {"inertia_scale": -1.0}, {"disturbance_scale": "big"},
        {"gext_bias": (1.0, 2.0)}, {"failed_motor": 5}, {"encoder_counts": 0}, {"rate_filter_wc": -5.0},
        {"motor_tau": 0.0}, {"yaw_sign": 2}, {"push_window": (20.0, 10.0)}, {"voltage_limit": "off"},
    ],
)
def test_bad_settings_raise_value_error(kw):
    with pytest.raises(ValueError):
        gym.make(ID, **kw)


def test_bad_actions_and_kwargs():
    env = gym.make(ID)
    env.reset(seed=0)
    for bad in (np.zeros(4), np.array([np.nan, 0, 0]), np.array([np.inf, 0, 0]), "abc", [[0.0, 0.0, 0.0]]):
        with pytest.raises(ValueError):
            env.step(bad)
    with pytest.raises(TypeError):
        gym.make(ID, not_a_setting=1)
    with pytest.raises(KeyError):
        gym.make(ID, scenario="hover_nope")
    with pytest.raises(TypeError):
        agents.make_policy("hover/mstw", env, k3=1.0)
    with pytest.raises(ValueError):
        agents.make_policy("hover/mstw", env, sigma1=0.5)
    with pytest.raises(ValueError):
        agents.make_policy("hover/stw", env, k1=(1.0, -1.0, 1.0))
    with pytest.raises(TypeError):
        agents.make_policy("hover/mstw", gym.make("smc_gym/CartPole-v0"))


def test_render_rgb_array():
    env = gym.make(ID, render_mode="rgb_array", duration=0.01)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(3))
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    env.close()


def test_hooks_on_array_backend_match_scalar():
    """The hooks a vector env would call, on stacked episodes, equal the scalar ones per column."""
    from smc_gym.backend import ARRAY, SCALAR
    from smc_gym.dynamics.integrators import rk4
    from smc_gym.scenarios import stack

    env = make(scenario="hover_train", mass_time=0.0, motor_off_time=0.0, motor_tau=0.01)
    eps, xs = [], []
    for seed in range(4):
        env.reset(seed=seed)
        eps.append(env._ep)
        xs.append(env._x)
    ep = stack(eps)
    X = [np.array(c) for c in zip(*xs)]
    rng = np.random.default_rng(0)
    U = [rng.uniform(-0.5, 0.5, 4) for _ in range(3)]
    aux_a = env._init_aux(X, ep, None, ARRAY)
    t5 = eps[0].push_t0[0] + 0.3  # inside episode 0's first pulse
    t = np.full(4, t5)
    ua, aux_a = env._actuate(U, t, aux_a, ep, ARRAY)
    xa = rk4(env._deriv_fn(ep, ARRAY), t, X, ua, 0.001)
    da = env._disturbance(t, X, ua, ep, ARRAY)
    for i in range(4):
        aux_s = env._init_aux(xs[i], eps[i], None, SCALAR)
        us, aux_s = env._actuate([u[i] for u in U], t5, aux_s, eps[i], SCALAR)
        np.testing.assert_allclose([c[i] for c in ua], us, atol=1e-15)
        np.testing.assert_allclose([c[i] for c in aux_a], aux_s, atol=1e-15)
        xsn = rk4(env._deriv_fn(eps[i], SCALAR), t5, xs[i], us, 0.001)
        np.testing.assert_allclose([c[i] for c in xa], xsn, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose([c[i] for c in da], env._disturbance(t5, xs[i], us, eps[i], SCALAR), atol=1e-15)
    assert np.any(da[0] != 0.0) or np.any(da[1] != 0.0) or np.any(da[2] != 0.0)
