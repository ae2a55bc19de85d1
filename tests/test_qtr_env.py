"""QTRAttitude-v0 env and its two baselines: layout, settings, sensors, disturbances, contract."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents
import smc_gym  # noqa: F401 - registers the ids
from agents.qtr import LFNTSMESOGains, fntsm_terms, lfntsm_terms
from agents.qtr.eso import ESO, ESOGains
from smc_gym.backend import ARRAY, SCALAR
from smc_gym.dynamics import qtr as qd
from smc_gym.errors import ConfigError
from smc_gym.scenarios import list_scenarios

ID = "smc_gym/QTRAttitude-v0"
DEG = math.pi / 180


def make(**kw):
    return gym.make(ID, **kw)


@pytest.mark.parametrize("scenario", list_scenarios("qtr"))
def test_check_env_and_layout(scenario):
    env = make(scenario=scenario)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == (15,) and env.observation_space.shape == (15,)
    assert env.action_space.shape == (3,) and np.all(env.action_space.high == 50.0)
    assert np.allclose(obs[3:6], info["reference"]) and np.all(obs[6:15] == 0.0)
    assert info["state"].shape == (6,) and info["disturbance"].shape == (6,)
    assert env.unwrapped.dt == 0.001 and env.unwrapped.max_steps == 20000
    assert set(["t", "state", "reference", "control", "disturbance", "sigma_true"]) <= set(info)


def test_reference_values():
    _, info = make().reset(seed=0)
    assert np.allclose(info["reference"], np.radians([3.0, 5.0, 2.0]), rtol=1e-15)
    env = make(scenario="qtr_random_steps")
    env.reset(seed=1)
    e = env.unwrapped
    r0 = np.array(e._ref_obj(0.0)[0])
    r1 = np.array(e._ref_obj(10.0)[0])
    assert np.all(np.abs(r0) <= 6 * DEG) and np.all(np.abs(r1) <= 6 * DEG) and not np.allclose(r0, r1)


def test_previous_torque_and_clip():
    env = make()
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.array([100.0, -3.0, -80.0]))
    assert np.array_equal(info["control"], [50.0, -3.0, -50.0])
    assert np.array_equal(obs[12:15], [50.0, -3.0, -50.0])
    assert make(torque_limit=None).unwrapped.torque_limit == 50.0  # None: the scenario's value
    env = make(torque_limit=math.inf)  # no clip
    assert np.all(env.action_space.high == 1e4) and env.unwrapped.torque_limit is None
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([100.0, 0.0, -2000.0]))
    assert np.array_equal(info["control"], [100.0, 0.0, -2000.0])
    env = make(torque_limit=10.0)
    env.reset(seed=0)
    assert np.array_equal(env.step(np.array([20.0, 0, 0]))[4]["control"], [10.0, 0, 0])


def test_measurement_stream_and_filter():
    """y_k = a y_(k-1) + (1 - a)(angle_k + n_k), one rng.normal(size=3) per step
    (docs/qtr.md#measurement-noise-and-filter)."""
    env = make(scenario="qtr_step")
    obs, info = env.reset(seed=7)
    rng = np.random.default_rng(7)
    a = math.exp(-50 * 0.001)
    sd = 0.05 * DEG
    x = info["state"][[0, 2, 4]]
    y = a * x + (1 - a) * (x + sd * rng.normal(size=3))
    assert np.allclose(obs[:3], y, rtol=0, atol=1e-17)
    act = np.array([-5.0, -7.5, -2.0])  # about -Delta M(0): stays well inside 90 deg
    for _ in range(1500):  # crosses a noise block boundary (1024)
        obs, _, _, _, info = env.step(act)
        x = info["state"][[0, 2, 4]]
        y = a * y + (1 - a) * (x + sd * rng.normal(size=3))
    assert np.allclose(obs[:3], y, rtol=0, atol=1e-15)


def test_noise_levels():
    env = make(scenario="qtr_step", measurement_filter=False, disturbance_scale=0.0)
    obs, info = env.reset(seed=0)
    r = [obs[:3] - info["state"][[0, 2, 4]]]
    for _ in range(4000):
        obs, _, _, _, info = env.step(np.zeros(3))
        r.append(obs[:3] - info["state"][[0, 2, 4]])
    assert np.std(np.degrees(r)) == pytest.approx(0.05, rel=0.05)
    env = make(scenario="qtr_step", noise_std_deg=0.0, measurement_filter=False)
    obs, info = env.reset(seed=0)
    # clean measurement: y is the true angle exactly
    for _ in range(50):
        obs, _, _, _, info = env.step(np.array([1.0, -2.0, 3.0]))
    assert np.array_equal(obs[:3], info["state"][[0, 2, 4]])


def test_filtered_noise_std():
    """Filtered noise std ~ 0.05 sqrt((1-a)/(1+a)) ~ 0.0079 deg
    (docs/qtr.md#measurement-noise-and-filter: ~0.008 deg)."""
    env = make(scenario="qtr_step", disturbance_scale=0.0, inertia_scale=1.0)
    obs, info = env.reset(seed=0)
    r = []
    for _ in range(8000):
        obs, _, _, _, info = env.step(np.zeros(3))  # at rest: the true angle stays 0
        r.append(obs[:3])
    assert np.all(np.array(env.unwrapped._x) == 0.0)
    assert np.std(np.degrees(r[200:])) == pytest.approx(0.0079, rel=0.08)


def test_delta_m_at_rk4_stage_times():
    """Delta M is evaluated at t_k, t_k + dt/2 (twice), t_k + dt; one step equals a fine solution."""
    kw = dict(scenario="qtr_step_clean", disturbance_scale=1.0, disturbance_entry="acceleration")
    env = make(**kw)
    env.reset(seed=0)
    e = env.unwrapped
    e._stepper = None  # spy on the pure-Python RK4 (the compiled one: tests/test_qtr_single_kernel.py)
    seen, f = [], e._f
    e._f = lambda t, x, u: (seen.append(t), f(t, x, u))[1]
    for _ in range(3):
        _, _, _, _, info = env.step(np.zeros(3))
    assert np.allclose(seen, [0.0, 0.0005, 0.0005, 0.001, 0.001, 0.0015, 0.0015, 0.002, 0.002, 0.0025, 0.0025, 0.003],
                       rtol=0, atol=1e-15)
    fine = make(substeps=100, **kw)
    fine.reset(seed=0)
    for _ in range(3):
        ref = fine.step(np.zeros(3))[4]["state"]
    assert np.allclose(info["state"], ref, rtol=1e-9, atol=0)  # RK4 error O(dt^5)
    # a ZOH Delta M (held at t_k) would give p(3 dt) ~ 6 * 3 dt, off by ~1.2e-5 rad/s
    assert abs(info["state"][1] - 6 * 0.003) > 1e-5


def test_disturbance_info():
    for scen, k in [("qtr_step", 1.0), ("qtr_step_paper_scale", DEG), ("qtr_step_clean", 0.0)]:
        env = make(scenario=scen)
        env.reset(seed=0)
        for _ in range(300):
            _, _, _, _, info = env.step(np.array([2.0, 1.0, -1.0]))
        t = info["t"]
        assert t == pytest.approx(0.3)
        assert np.allclose(info["disturbance"][3:], k * np.array(qd.delta_m(t)), rtol=1e-12, atol=0)
        assert np.array_equal(info["sigma_true"], info["disturbance"][:3])
    # default: sigma_true = (g_true - g_nom) u + g_true Delta M + f_true - f_nom
    env = make()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([2.0, 1.0, -1.0]))
    x, u, t = info["state"], info["control"], info["t"]
    tm = qd.QTRParams().scaled(1.12).model
    ft = qd.rhs(t, tuple(x), tuple(u), tm, 1.0, 0.0)
    fn = qd.rhs(t, tuple(x), tuple(u), qd.QTRParams().model, 0.0, 0.0)
    assert np.allclose(info["sigma_true"], [ft[1] - fn[1], ft[3] - fn[3], ft[5] - fn[5]], rtol=1e-12)


def test_inertia_uncertainty_settings():
    e = make().unwrapped
    e.reset(seed=0)
    assert e._ep.inertia_scale == (1.12,) * 4 and e.nominal == qd.QTRParams()
    e = make(scenario="qtr_step_clean").unwrapped
    e.reset(seed=0)
    assert e._ep.inertia_scale == (1.0,) * 4 and e._ep.disturbance_scale == 0.0
    e = make(scenario="qtr_train").unwrapped
    seen = set()
    for s in range(5):
        _, info = e.reset(seed=s)
        sc = info["inertia_scale"]
        assert len(set(sc)) == 4 and all(0.88 <= v <= 1.12 for v in sc)
        assert 0.0 <= info["disturbance_scale"] <= 2.0
        seen.add(sc)
    assert len(seen) == 5
    assert e.nominal == qd.QTRParams()  # controllers always get the nominal model
    e = make(inertia_scale=0.88).unwrapped
    e.reset(seed=0)
    assert e._ep.inertia_scale == (0.88,) * 4


def test_variant_and_dynamics_switch():
    assert make().unwrapped.nominal.form == "rigid_body"
    assert make(variant="paper_literal").unwrapped.nominal.form == "printed"
    assert make(variant="paper_literal", dynamics="rigid_body").unwrapped.nominal.form == "rigid_body"
    assert make(dynamics="printed").unwrapped.nominal.form == "printed"
    # the plant follows the form: printed g33 almost removes yaw authority
    r = {}
    for form in qd.FORMS:
        env = make(scenario="qtr_step_clean", dynamics=form)
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 10.0]))
        r[form] = info["state"][5]
    assert r["rigid_body"] / r["printed"] == pytest.approx(4.782 / 0.032, rel=1e-6)


@pytest.mark.parametrize("bad", [{"variant": "x"}, {"dynamics": "euler"}, {"inertia_scale": -1.0},
                                 {"noise_std_deg": "big"}, {"disturbance_entry": "force"}])
def test_bad_settings(bad):
    with pytest.raises(ConfigError):
        make(**bad)
    with pytest.raises(TypeError):
        make(not_a_setting=1)


@pytest.mark.parametrize("action", [np.zeros(2), np.zeros((3, 1)), np.array([np.nan, 0, 0]),
                                    np.array([0, np.inf, 0]), "abc"])
def test_bad_actions(action):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)


def test_termination_at_90_deg():
    env = make(scenario="qtr_step_clean")
    env.reset(seed=0)
    for _ in range(5000):
        _, _, term, trunc, info = env.step(np.array([50.0, 0.0, 0.0]))
        if term:
            break
    assert term and not trunc and info["diverged"] and info["termination"] == "state_bounds"
    # phi = 0.5 * (50 g11) t^2 reaches pi/2 at t ~ sqrt(pi / (50 * 0.2091)) ~ 0.548 s
    assert info["t"] == pytest.approx(math.sqrt(math.pi / (50 * qd.QTRParams().model.g11)), abs=2e-3)


def test_reward_formula():
    env = make(scenario="qtr_step_clean")
    env.reset(seed=0)
    env.step(np.array([1.0, 2.0, 3.0]))
    _, r, _, _, info = env.step(np.array([2.0, 2.0, -1.0]))
    e = np.degrees(info["state"][[0, 2, 4]] - info["reference"])
    exp = -0.001 * (np.sum(e**2) + 1e-4 * (4 + 4 + 1) + 1e-3 * (1 + 0 + 16))
    assert r == pytest.approx(exp, rel=1e-12)


@pytest.mark.parametrize("scenario", ["qtr_step", "qtr_train"])
def test_determinism(scenario):
    def traj(seed):
        env = make(scenario=scenario)
        pol = agents.make_policy("qtr/lfntsm_eso", env)
        obs, _ = env.reset(seed=seed)
        pol.reset()
        out = [obs]
        for _ in range(400):
            obs, r, *_ = env.step(pol.act(obs))
            out.append(np.r_[obs, r])
        return np.concatenate(out)

    a, b, c = traj(5), traj(5), traj(6)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


# --------------------------------------------------------------------------- policies
def test_policy_kwargs_and_variant():
    env = make()
    p = agents.make_policy("qtr/lfntsm_eso", env)
    assert (p.gains.beta, p.gains.eso_xi, p.gains.reach_factor) == (0.025, 0.05, "lambda_dot")
    p = agents.make_policy("qtr/lfntsm_eso", env, variant="paper_literal")
    assert (p.gains.beta, p.gains.eso_xi, p.gains.reach_factor) == (40.0, 3.0, "lambda")
    p = agents.make_policy("qtr/lfntsm_eso", env, variant="paper_literal", beta=1.0)
    assert p.gains.beta == 1.0
    p = agents.make_policy("qtr/fntsm_eso", env, variant="paper_literal")
    assert (p.gains.beta, p.gains.eso_xi) == (40.0, 3.0)
    with pytest.raises(TypeError, match="reach_factor"):
        agents.make_policy("qtr/fntsm_eso", env, reach_factor="lambda")
    with pytest.raises(TypeError):
        agents.make_policy("qtr/lfntsm_eso", env, gain=1.0)
    with pytest.raises(ConfigError):
        agents.make_policy("qtr/lfntsm_eso", env, reach_factor="x")
    with pytest.raises(ConfigError):
        agents.make_policy("qtr/lfntsm_eso", env, eso_xi=0.001)  # Euler: dt rho1/xi = 10 > 0.5
    with pytest.raises(TypeError):
        agents.make_policy("qtr/lfntsm_eso", gym.make("smc_gym/CartPole-v0"))


def test_policy_nominal_follows_env_dynamics():
    for form in qd.FORMS:
        p = agents.make_policy("qtr/lfntsm_eso", make(dynamics=form))
        assert p.model == qd.QTRParams(form=form).model


def test_step_order_of_6_0():
    """One law step: ESO advanced with y_k and u_(k-1) from the observation, u from the update."""
    env = make()
    p = agents.make_policy("qtr/lfntsm_eso", env)
    g = p.gains
    o = [0.001, -0.002, 0.0005, 0.05, 0.08, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0, -2.0, 1.0]
    s0 = [0.0] * 12
    s0[1], s0[3], s0[5], s0[6] = 0.1, -0.2, 0.3, 0.5  # rates and sigma_hat_1
    u, s1 = p.law(o, s0, SCALAR)
    dt, l1, l2, l3 = 0.001, 200.0, 4000.0, 80000.0
    m = qd.QTRParams().model
    f = qd.f_terms(0.1, -0.2, 0.3, m)
    gu = qd.g_times(4.0, -2.0, 1.0, m)
    x1 = 0.0 + dt * 0.1 + dt * l1 * 0.001
    x2 = 0.1 + dt * (f[0] + gu[0] + 0.5) + dt * l2 * 0.001
    z1 = 0.5 + dt * l3 * 0.001
    assert s1[0] == pytest.approx(x1, rel=1e-14) and s1[1] == pytest.approx(x2, rel=1e-14)
    assert s1[6] == pytest.approx(z1, rel=1e-14)
    fn = qd.f_terms(s1[1], s1[3], s1[5], m)
    nu = []
    for c, (i, j) in enumerate([(0, 1), (2, 3), (4, 5)]):
        sv, h, eq, reach = lfntsm_terms(s1[i] - o[3 + c], s1[j], g)
        nu.append(eq + fn[c] - 0.0 + s1[6 + c] + reach)
        assert s1[9 + c] == pytest.approx(sv, rel=1e-13)
    h11, h13, h22, h31, h33 = m.ginv
    assert u == pytest.approx([-(h11 * nu[0] + h13 * nu[2]), -h22 * nu[1], -(h31 * nu[0] + h33 * nu[2])], rel=1e-12)


@pytest.mark.parametrize("name", ["qtr/lfntsm_eso", "qtr/fntsm_eso"])
def test_policy_batched_equals_scalar(name):
    env = make()
    p = agents.make_policy(name, env, **({"reach_factor": "lambda"} if name == "qtr/lfntsm_eso" else {}))
    rng = np.random.default_rng(0)
    O = rng.normal(scale=0.05, size=(15, 6))
    O[:, 0] = 0.0  # lambda = lambdadot = 0 entries exercise sign(0) = 0
    S = rng.normal(scale=0.05, size=(12, 6))
    S[:, 0] = 0.0
    ub, sb = p.law(list(O), list(S), ARRAY)
    for i in range(6):
        us, ss = p.law(list(O[:, i]), list(S[:, i]), SCALAR)
        assert np.allclose([c[i] for c in ub], us, rtol=1e-13, atol=1e-15)
        assert np.allclose([c[i] for c in sb], ss, rtol=1e-13, atol=1e-15)


def test_inlined_channels_match_formulas():
    env = make()
    rng = np.random.default_rng(4)
    for rf in ("lambda_dot", "lambda"):
        p = agents.make_policy("qtr/lfntsm_eso", env, reach_factor=rf)
        for lam, lamd in list(rng.normal(scale=0.1, size=(20, 2))) + [(0.0, 0.0), (0.0, 0.01), (-0.02, 0.0)]:
            s, h, eq, reach = lfntsm_terms(lam, lamd, p.gains)
            nu, s2 = p.channel(lam, lamd, SCALAR)
            assert nu == pytest.approx(eq + reach, rel=1e-13, abs=1e-16) and s2 == pytest.approx(s, rel=1e-13, abs=1e-16)
    p = agents.make_policy("qtr/fntsm_eso", env)
    for lam, lamd in rng.normal(scale=0.1, size=(20, 2)):
        s, eq, reach = fntsm_terms(lam, lamd, p.gains)
        nu, s2 = p.channel(lam, lamd, SCALAR)
        assert nu == pytest.approx(eq + reach, rel=1e-13) and s2 == pytest.approx(s, rel=1e-13)


def test_nonsingular_at_zero_rate():
    """The equivalent term is finite and continuous at lambdadot = 0
    (docs/qtr.md#lfntsm-scheme-1)."""
    g = LFNTSMESOGains()
    vals = [lfntsm_terms(-0.05, d, g)[2] for d in (-1e-12, 0.0, 1e-12)]
    assert vals[1] == 0.0 and vals[0] == -vals[2] and 0.0 < vals[2] < 1e-5  # ~ |lamd|^0.3


def test_eso_component_tracks_constant_disturbance():
    """The reusable ESO on xddot = b + sigma: estimates converge to x, xdot and sigma."""
    dt = 0.001
    eso = ESO(ESOGains(), dt)
    x, v, sigma = 0.0, 0.0, 0.7
    xh, vh, zh = 0.0, 0.0, 0.0
    for _ in range(3000):
        b = -2.0 * x - 1.0 * v  # a known stabilising feedback as the "known part"
        xh, vh, zh = eso.step(xh, vh, zh, x, b)
        a = b + sigma
        x, v = x + dt * v + 0.5 * dt * dt * a, v + dt * a
    assert zh == pytest.approx(sigma, rel=1e-3) and vh == pytest.approx(v, abs=1e-4)
    # batched form
    xs = eso.step(np.zeros(2), np.zeros(2), np.zeros(2), np.array([0.1, -0.1]), np.zeros(2))
    assert np.allclose(xs[0], [0.02, -0.02]) and np.allclose(xs[2], [8.0, -8.0])  # dt rho3/xi^3 = 80 (1/s^2)
