"""Experiment (not wired into smc-train): a PPO residual on the QTR warm-started by behaviour cloning.

    python scripts/experiments/qtr_residual_warmstart.py LR LOG_STD STEPS

1. It collects 8 x 8,000 agent steps of the PD correction of ``scripts/residual_bounds.py`` on
   ``qtr_train``, with SB3 PPO's policy mean fitted to it (MSE, 30 epochs).
2. It then fine-tunes with PPO (8 DummyVecEnv envs, VecNormalize), printing every 40 k steps an
   approximate ISE (sampled at the 100 Hz agent period) on qtr_step ds 1, qtr_step ds 2 and
   qtr_step_paper_scale, at the held-out seed 200000.

Measured on 2026-12-13 on the 2-core machine; base qtr/lfntsm_eso: [51.6, 88.2, 46.4].
- After BC: [29.0, 42.4, 33.3].
- ``3e-5 -3.0 400000``: [27.8, 40.8, 29.3] at 240 k steps and [28.5, 39.0, 31.4] at 360 k steps.
  PPO keeps the warm start and improves on it a little, ratio about 0.44-0.68 to the base.
- ``1e-4 -2.5 400000``: [39.7, 57.2, 38.0] at 240 k steps and [43.3, 56.6, 43.0] at 360 k steps.
  PPO erodes the warm start.
- PPO from scratch, with the same observation and the same reward, did not beat the base in
  20 min (the shipped qtr/residual: 0.84-0.97).

This is the lead for issue #6. What remains: wire a warm start into smc-train (recorded in the
run folder), then check the whole acceptance grid.
"""

from __future__ import annotations

import sys
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import smc_gym  # noqa: F401 - registers the ids

DEG = np.pi / 180.0
KP, SCALE = 20.0, 2.0  # the PD correction of scripts/residual_bounds.py (N m/rad) and the residual scale (N m)
EVAL = (("qtr_step", 1.0), ("qtr_step", 2.0), ("qtr_step_paper_scale", DEG))


def pd_action(o: np.ndarray) -> np.ndarray:
    """Residual action in [-1, 1] from the residual env's raw observation: -kp (y - r) / scale."""
    return np.clip(-KP * (o[0:3] - o[3:6]) / SCALE, -1.0, 1.0)


def make(seed: int):
    def thunk():
        env = gym.make("smc_gym/QTRAttitudeResidual-v0", scenario="qtr_train", disable_env_checker=True)
        env.reset(seed=seed)
        return env

    return thunk


def approx_ise(model, venv) -> list[float]:
    out = []
    for scenario, ds in EVAL:
        env = gym.make("smc_gym/QTRAttitudeResidual-v0", scenario=scenario, disturbance_scale=ds, disable_env_checker=True)
        obs, _ = env.reset(seed=200_000)
        err, done = [], False
        while not done:
            a, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
            obs, _, te, tr, info = env.step(a)
            done = te or tr
            s, r = info["state"], info["reference"]
            err.append([s[0] - r[0], s[2] - r[1], s[4] - r[2]])
        e = np.array(err) / DEG
        out.append(float(10 * 0.001 * np.sum(e**2)))  # one sample per 10 ms agent step
    return out


def main(lr: float, log_std: float, steps: int) -> None:
    torch.set_num_threads(1)
    venv = VecNormalize(DummyVecEnv([make(i) for i in range(8)]), norm_obs=True, norm_reward=True, clip_obs=10.0)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=10, learning_rate=lr, gamma=0.99, seed=0,
                policy_kwargs={"log_std_init": log_std, "net_arch": [64, 64]}, verbose=0)
    # 1. behaviour cloning of the PD correction on its own state distribution
    obs_b, act_b = [], []
    obs = venv.reset()
    for _ in range(8000):
        a = np.stack([pd_action(o) for o in venv.get_original_obs()])
        obs_b.append(obs.copy())
        act_b.append(a)
        obs, _, _, _ = venv.step(a)
    O = torch.tensor(np.concatenate(obs_b), dtype=torch.float32)
    A = torch.tensor(np.concatenate(act_b), dtype=torch.float32)
    opt = torch.optim.Adam(model.policy.parameters(), lr=1e-3)
    for _epoch in range(30):
        perm = torch.randperm(len(O))
        for i in range(0, len(O), 512):
            b = perm[i:i + 512]
            loss = ((model.policy.get_distribution(O[b]).distribution.mean - A[b]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        model.policy.log_std.fill_(log_std)
    venv.training = False
    print(f"BC loss {float(loss.detach()):.2e}; after BC approx ISE {np.round(approx_ise(model, venv), 2)}", flush=True)
    venv.training = True
    # 2. PPO fine-tuning
    t0, n = time.time(), 0
    while n < steps:
        model.learn(40_000, reset_num_timesteps=False)
        n += 40_000
        venv.training = False
        print(f"{n} steps, {time.time() - t0:.0f} s: approx ISE {np.round(approx_ise(model, venv), 2)}", flush=True)
        venv.training = True


if __name__ == "__main__":
    main(float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]))
