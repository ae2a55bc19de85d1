"""The behaviour-cloning warm start of smc-train (train/warmstart.py): experts, fit, run record."""

import json
import math

import numpy as np
import pytest

import smc_gym  # noqa: F401
from smc_gym.errors import ConfigError
from train import runner, warmstart


def test_pd_expert_formula_and_clipping():
    obs = np.array([[0.1, -0.2, 0.0, 0.0, 0.0, 0.05, 9.0]])  # y = obs[0:3], r = obs[3:6]
    a = warmstart.pd_action(obs, [0, 1, 2], [3, 4, 5], kp=20.0, scale=(2.0, 2.0, 2.0))
    np.testing.assert_allclose(a, [[-1.0, 1.0, 0.5]])  # -20 e / 2, clipped to [-1, 1]
    # a rate term, on a 1-D observation (one row)
    o = np.array([0.01, 0.0, 0.5, 0.0])  # y, r, ydot, rdot
    a = warmstart.pd_action(o, [0], [1], kp=100.0, scale=(5.0,), kd=2.0, yd=[2], rd=[3])
    np.testing.assert_allclose(a, [[-(100 * 0.01 + 2.0 * 0.5) / 5.0]])


def _usv_obs(eta, etad, neighbours):
    """One follower's residual observation (2 slots) with the given neighbour (eta_j + E_ij, etadot_j, w)."""
    from smc_gym.envs.usv_formation import OWN, SLOT

    o = np.zeros(OWN + 2 * SLOT + 4 + 3)
    o[0:3], o[3:6] = eta, etad
    for k, (pos, vel, w) in enumerate(neighbours):
        b = OWN + SLOT * k
        o[b], o[b + 2], o[b + 3:b + 6], o[b + 6:b + 9] = 1.0, w, pos, vel
    return o


def test_usv_expert_zero_in_formation_and_rotates_into_body_frame():
    scale = (200.0, 200.0, 50.0)
    on = _usv_obs([3.0, 4.0, 0.3], [1.0, 0.0, 0.0], [([3.0, 4.0, 0.3], [1.0, 0.0, 0.0], 1.0)])
    np.testing.assert_allclose(warmstart.usv_pd_action(on, 10.0, 0.0, scale), 0.0, atol=1e-15)
    # 1 m north of the formation point, heading east (psi = pi/2): the inertial force is kp * 1 m
    # towards the south, and for psi = pi/2 the body y axis points south (y_b = -x_n): +kp on y_b
    off = _usv_obs([1.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0], [([0.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0], 0.5),
                                                             ([0.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0], 0.5)])
    a = warmstart.usv_pd_action(off, 100.0, 0.0, scale)
    np.testing.assert_allclose(a, [[0.0, 0.5, 0.0]], atol=1e-12)  # 100 N / 200 N
    # an absent slot (present = 0) does not count, whatever its contents; the plain
    # observation (without the 3 base-action entries) reads the same
    one = _usv_obs([1.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0], [([0.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0], 1.0),
                                                             ([7.0, -3.0, 1.0], [2.0, 1.0, 0.5], 0.5)])
    one[9 + 12] = 0.0
    np.testing.assert_allclose(warmstart.usv_pd_action(one, 100.0, 0.0, scale), [[0.0, 0.5, 0.0]], atol=1e-12)
    np.testing.assert_allclose(warmstart.usv_pd_action(one[:-3], 100.0, 0.0, scale), [[0.0, 0.5, 0.0]], atol=1e-12)


def test_unknown_expert_and_missing_keys_are_clear_errors():
    with pytest.raises(ConfigError, match="unknown warm_start expert"):
        warmstart.make_expert(warmstart.resolve({"expert": "lqr"}), (1.0,))
    with pytest.raises(ConfigError, match="needs 'kp'"):
        warmstart.make_expert(warmstart.resolve({"expert": "pd", "y": [0], "r": [1]}), (1.0,))


def test_returns_stop_at_episode_ends():
    r = np.ones((4, 2))
    d = np.zeros((4, 2))
    d[1, 0] = 1.0  # env 0 ends after step 1
    g = warmstart._returns(r, d, 0.5)
    np.testing.assert_allclose(g[:, 0], [1.5, 1.0, 1.5, 1.0])
    np.testing.assert_allclose(g[:, 1], [1.875, 1.75, 1.5, 1.0])


def test_cli_warm_start_fits_the_expert_and_is_recorded(tmp_path):
    """A short QTR residual run with a warm start: the behaviour-cloned mean is much closer to
    the PD expert than the untrained (zero) residual is, the run folder records it, and the
    PPO timesteps exclude the expert's collection steps."""
    out = tmp_path / "run"
    ws = "{expert: pd, y: [0, 1, 2], r: [3, 4, 5], kp: 20.0, steps: 400, epochs: 20, log_std: -3.0}"
    args = {"env": "smc_gym/QTRAttitudeResidual-v0", "algo": "ppo", "timesteps": 512, "seed": 0, "n_envs": 2,
            "out": str(out), "progress": False, "set": [f"warm_start={ws}", "n_steps=256", "eval_episodes=1"]}
    run_dir, code = runner.train(args, argv=["smc-train", "--env", args["env"]])
    assert code == 0
    meta = json.loads((run_dir / "run.json").read_text())
    rec = meta["warm_start"]
    assert rec["env_steps"] == 800 and meta["timesteps"] == 512
    assert rec["expert"]["kp"] == 20.0 and rec["value_mse"] is not None
    # how far the expert is from a zero residual, on observations it visits
    import gymnasium as gym

    env = gym.make("smc_gym/QTRAttitudeResidual-v0", scenario="qtr_train")
    obs, _ = env.reset(seed=0)
    acts = []
    for _ in range(100):
        a = warmstart.pd_action(obs, [0, 1, 2], [3, 4, 5], 20.0, (2.0, 2.0, 2.0))[0]
        acts.append(a)
        obs, *_ = env.step(a.astype(np.float32))
    zero_mse = float(np.mean(np.square(acts)))
    assert zero_mse > 0.01
    assert rec["bc_mse"] < 0.2 * zero_mse, (rec["bc_mse"], zero_mse)
    # the log std was set after the fit, and the policy kept it until PPO's updates
    from stable_baselines3 import PPO

    ck = sorted((run_dir / "checkpoints").glob("step_000000000000"))
    assert ck, "a checkpoint right after the warm start"
    m0 = PPO.load(ck[0] / "model.zip", device="cpu")
    np.testing.assert_allclose(m0.policy.log_std.detach().numpy(), -3.0)


def _clone_gap_on_own_states(rounds: int) -> tuple[float, dict]:
    """Warm-start a small PPO on the cart-pole residual (P expert on the angle error), then
    roll the clone's mean out and measure its squared distance to the expert on the states the
    clone itself visits."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.manual_seed(0)
    rid = "smc_gym/CartPoleResidual-v0"
    venv = DummyVecEnv([lambda k=k: gym.make(rid, scenario="cartpole_paper_case2_train") for k in range(2)])
    venv.seed(3)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu",
                policy_kwargs={"net_arch": [16, 16]})
    ws = {"expert": "pd", "y": [0], "r": [2], "kp": 30.0, "steps": 150, "epochs": 15,
          "dagger_rounds": rounds, "dagger_steps": 150, "dagger_epochs": 15}
    rec = warmstart.warm_start(model, venv, ws, scale=(5.0,), seed=0)
    env = gym.make(rid, scenario="cartpole_paper_case2_train")
    gaps = []
    for seed in (11, 12):
        obs, _ = env.reset(seed=seed)
        for _ in range(300):
            a, _ = model.predict(obs, deterministic=True)
            gaps.append(float(np.sum((a - warmstart.pd_action(obs, [0], [2], 30.0, (5.0,))[0]) ** 2)))
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
    return float(np.mean(gaps)), rec


def test_dagger_rounds_relabel_the_clones_own_states():
    """DAgger: the expert labels the states the clone visits; the record counts those steps,
    and the clone is closer to the expert on its own trajectories than plain cloning left it."""
    plain, rec0 = _clone_gap_on_own_states(0)
    dagger, rec2 = _clone_gap_on_own_states(2)
    assert rec0["env_steps"] == 300 and rec0["dagger_env_steps"] == 0
    assert rec2["env_steps"] == 300 + 2 * 150 * 2 and rec2["dagger_rounds"] == 2
    assert dagger < plain, (dagger, plain)  # measured 0.31 against 0.72
