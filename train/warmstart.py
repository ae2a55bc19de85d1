"""Behaviour-cloning warm start of a PPO residual policy from a scripted correction (run key ``warm_start``).

PPO from a zero residual did not find, within the 30-minute budget, the corrections that a
hand-set PD term on the observed tracking error shows to exist (``scripts/residual_bounds.py``:
QTR ISE 0.40-0.61 of the base). So a run may start from a demonstration instead:

1. the scripted expert drives the training vec env for ``steps`` vec-env steps (its actions are
   the residual actions, in [-1, 1]); the raw observations and the normalised rewards are kept;
2. the policy mean is fitted to the expert's actions (``epochs`` passes, Adam ``lr``; the
   squared error, or with ``loss: relative`` the squared error over ``a^2 + rel_eps^2``, so
   that the tiny corrections of a near-perfect base are cloned as precisely as large ones) on the
   observations normalised with the VecNormalize statistics reached at the end of the
   collection, and the value net to the discounted returns of the collected rewards (so that
   PPO's first advantages are not those of an untrained critic);
3. with ``dagger_rounds: k`` (DAgger, Ross et al. 2011), k times: the fitted policy's mean
   drives the venv for ``dagger_steps`` steps, the expert labels the states it visits, and the
   policy is refitted (``dagger_epochs`` passes) on all labelled data so far, so that the clone
   also knows what the expert does where the clone's own errors lead it;
4. the policy's log std is set to ``log_std`` (small: PPO explores around the demonstration).

PPO then fine-tunes as usual. The expert sees only the agent's observation (plus the residual
scale of the env id), as any policy. The collection steps are env interactions: they are
recorded in ``run.json`` (``warm_start.env_steps``, DAgger's included) apart from the PPO timesteps.

Experts (``warm_start.expert``):

* ``pd``: ``a = clip(-(kp (y - r) + kd (ydot - rdot)) / scale, -1, 1)`` with ``y, r, yd, rd``
  index lists into the agent observation (after ``obs_indices``), ``kp`` in control units per
  unit of error (N m/rad, N/rad), ``kd`` per unit of error rate; ``yd``/``rd`` may be omitted
  (``kd`` then unused).
* ``usv_pd``: the USV formation correction of :func:`usv_pd_action`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from smc_gym.errors import ConfigError

DEFAULTS: dict[str, Any] = {
    "steps": 8000,  # vec-env steps of expert collection (x n_envs samples)
    "epochs": 30,
    "lr": 1e-3,
    "batch_size": 512,
    "value_epochs": 30,
    "log_std": None,  # None: keep the policy's log_std_init
    "loss": "mse",  # "relative": (mean - a)^2 / (a^2 + rel_eps^2), as precise for small corrections as for large
    "rel_eps": 0.02,
    "kd": 0.0,
    "yd": None,
    "rd": None,
    "dagger_rounds": 0,
    "dagger_steps": None,  # None: steps
    "dagger_epochs": None,  # None: epochs
}


def pd_action(obs: np.ndarray, y: list[int], r: list[int], kp, scale, kd=0.0,
              yd: list[int] | None = None, rd: list[int] | None = None) -> np.ndarray:
    """The ``pd`` expert on a batch of raw agent observations ``(n, obs_dim)`` -> ``(n, m)``."""
    obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    e = obs[:, y] - obs[:, r]
    u = np.asarray(kp, dtype=np.float64) * e
    if yd is not None and rd is not None:
        u = u + np.asarray(kd, dtype=np.float64) * (obs[:, yd] - obs[:, rd])
    return np.clip(-u / np.asarray(scale, dtype=np.float64)[: e.shape[1]], -1.0, 1.0)


def usv_pd_action(obs: np.ndarray, kp, kd, scale) -> np.ndarray:
    """The USV formation expert on a batch of one follower's observations ``(n, obs_dim)``.

    From the observation alone (layout: ``smc_gym.envs.usv_formation``; the plain 13 + 12 D
    floats, optionally followed by the 3 of the normalised base action): the generalized
    formation error ``z_i = eta_i - sum_j w_ij (eta_j + E_ij)`` (the weights of the present
    slots sum to 1) and its rate from the etadot's, a PD force in the inertial frame
    ``f = -(kp z + kd zdot)`` rotated into the body frame with ``psi_i``:
    ``a = clip(R(psi_i)^T f / scale, -1, 1)`` (scripts/usv_residual_bound.py measures it).
    """
    from smc_gym.envs.usv_formation import OWN, SLOT

    obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    z, zd = obs[:, 0:3].copy(), obs[:, 3:6].copy()
    for k in range((obs.shape[1] - OWN - 4) // SLOT):
        b = OWN + SLOT * k
        w = (obs[:, b] * obs[:, b + 2])[:, None]  # present * w_ij
        z -= w * obs[:, b + 3:b + 6]
        zd -= w * obs[:, b + 6:b + 9]
    f = -(np.asarray(kp, dtype=np.float64) * z + np.asarray(kd, dtype=np.float64) * zd)
    c, s = np.cos(obs[:, 2]), np.sin(obs[:, 2])
    body = np.stack([c * f[:, 0] + s * f[:, 1], -s * f[:, 0] + c * f[:, 1], f[:, 2]], axis=1)
    return np.clip(body / np.asarray(scale, dtype=np.float64), -1.0, 1.0)


def make_expert(ws: dict[str, Any], scale) -> Callable[[np.ndarray], np.ndarray]:
    """The expert named by a ``warm_start`` mapping, as a function of raw observations."""
    name = ws.get("expert")
    if name == "pd":
        for key in ("y", "r", "kp"):
            if key not in ws:
                raise ConfigError(f"warm_start expert 'pd' needs {key!r} (got keys {sorted(ws)})")
        return lambda o: pd_action(o, ws["y"], ws["r"], ws["kp"], scale, ws["kd"], ws["yd"], ws["rd"])
    if name == "usv_pd":
        for key in ("kp", "kd"):
            if key not in ws:
                raise ConfigError(f"warm_start expert 'usv_pd' needs {key!r} (got keys {sorted(ws)})")
        return lambda o: usv_pd_action(o, ws["kp"], ws["kd"], scale)
    raise ConfigError(f"unknown warm_start expert {name!r}; allowed: ['pd', 'usv_pd']")


def resolve(ws: dict[str, Any] | None) -> dict[str, Any] | None:
    if not ws:
        return None
    if not isinstance(ws, dict):
        raise ConfigError(f"warm_start must be a mapping, got {ws!r}")
    return {**DEFAULTS, **ws}


def _returns(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted returns-to-go per env column (zero beyond an episode end or the data's end)."""
    g = np.zeros(rewards.shape[1])
    out = np.empty_like(rewards)
    for t in range(rewards.shape[0] - 1, -1, -1):
        g = rewards[t] + gamma * g * (1.0 - dones[t])
        out[t] = g
    return out


def warm_start(model: Any, venv: Any, ws: dict[str, Any], scale, seed: int) -> dict[str, Any]:
    """Fit ``model`` (SB3 PPO) to the expert of ``ws`` on the training ``venv``; returns the record."""
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.vec_env import VecNormalize

    ws = resolve(ws)
    if not isinstance(model.policy, ActorCriticPolicy):
        raise ConfigError("warm_start supports on-policy actor-critic algorithms (ppo) only")
    expert = make_expert(ws, scale)
    norm = venv if isinstance(venv, VecNormalize) else None

    def original(obs: np.ndarray) -> np.ndarray:  # the raw observation the expert reads
        return norm.get_original_obs() if norm is not None else obs
    t0 = time.time()
    steps = int(ws["steps"])
    obs = venv.reset()
    raw = original(obs)
    O, A, R, D = [], [], [], []
    for _ in range(steps):
        a = expert(raw).astype(np.float32)
        O.append(np.asarray(raw, dtype=np.float64).copy())
        A.append(a)
        obs, rew, done, _ = venv.step(a)
        raw = original(obs)
        R.append(np.asarray(rew, dtype=np.float64))
        D.append(np.asarray(done, dtype=np.float64))
    gamma = float(model.gamma)
    horizon = min(steps, int(np.ceil(3.0 / max(1.0 - gamma, 1e-3))))  # returns truncated by the data's end
    G = _returns(np.stack(R), np.stack(D), gamma)[: steps - horizon]
    raw_all = np.concatenate(O)  # (steps * n_envs, obs_dim), time-major
    obs_all = norm.normalize_obs(raw_all) if norm is not None else raw_all
    X = torch.as_tensor(obs_all, dtype=torch.float32)
    Y = torch.as_tensor(np.concatenate(A), dtype=torch.float32)
    n_val = (steps - horizon) * venv.num_envs
    Xv, Gv = X[:n_val], torch.as_tensor(G.reshape(-1, 1), dtype=torch.float32)
    gen = torch.Generator().manual_seed(int(seed))
    pol = model.policy
    bs = int(ws["batch_size"])
    actor = [p for n, p in pol.named_parameters() if not n.startswith(("value_net", "mlp_extractor.value_net"))
             and n != "log_std"]
    critic = [p for n, p in pol.named_parameters() if n.startswith(("value_net", "mlp_extractor.value_net"))]
    opt = torch.optim.Adam(actor, lr=float(ws["lr"]))
    if ws["loss"] not in ("mse", "relative"):
        raise ConfigError(f"warm_start loss must be 'mse' or 'relative', got {ws['loss']!r}")
    relative, eps2 = ws["loss"] == "relative", float(ws["rel_eps"]) ** 2

    def fit(X: Any, Y: Any, epochs: int) -> float:
        last = float("nan")
        for _ in range(epochs):
            perm = torch.randperm(len(X), generator=gen)
            for i in range(0, len(X), bs):
                b = perm[i:i + bs]
                sq = (pol.get_distribution(X[b]).distribution.mean - Y[b]) ** 2
                loss = (sq / (Y[b] ** 2 + eps2)).mean() if relative else sq.mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
            last = float(loss.detach())
        return last

    bc_loss = fit(X, Y, int(ws["epochs"]))
    rounds, d_steps = int(ws["dagger_rounds"]), int(ws["dagger_steps"] or steps)
    raw_d, act_d = [raw_all], [np.concatenate(A)]
    for _ in range(rounds):
        obs = venv.reset()
        raw = original(obs)
        for _ in range(d_steps):
            raw_d.append(np.asarray(raw, dtype=np.float64).copy())
            act_d.append(expert(raw).astype(np.float32))
            with torch.no_grad():
                a = pol.get_distribution(torch.as_tensor(obs, dtype=torch.float32)).distribution.mean.numpy()
            obs, _, _, _ = venv.step(np.clip(a, -1.0, 1.0).astype(np.float32))
            raw = original(obs)
        r_all = np.concatenate(raw_d)
        X = torch.as_tensor(norm.normalize_obs(r_all) if norm is not None else r_all, dtype=torch.float32)
        Y = torch.as_tensor(np.concatenate(act_d), dtype=torch.float32)
        bc_loss = fit(X, Y, int(ws["dagger_epochs"] or ws["epochs"]))
    if rounds and norm is not None:  # the critic's inputs under the statistics reached by now
        Xv = torch.as_tensor(norm.normalize_obs(raw_all[:n_val]), dtype=torch.float32)
    v_loss = float("nan")
    if n_val > 0 and int(ws["value_epochs"]) > 0 and critic:
        vopt = torch.optim.Adam(critic, lr=float(ws["lr"]))
        for _ in range(int(ws["value_epochs"])):
            perm = torch.randperm(n_val, generator=gen)
            for i in range(0, n_val, bs):
                b = perm[i:i + bs]
                loss = ((pol.predict_values(Xv[b]) - Gv[b]) ** 2).mean()
                vopt.zero_grad()
                loss.backward()
                vopt.step()
            v_loss = float(loss.detach())
    if ws["log_std"] is not None:
        with torch.no_grad():
            pol.log_std.fill_(float(ws["log_std"]))
    with torch.no_grad():
        err = (pol.get_distribution(X).distribution.mean - Y) ** 2
        fit_all = float(err.mean())
        small = Y.abs() < 0.05  # the corrections of a near-perfect base
        fit_small = float(err[small].mean().sqrt()) if bool(small.any()) else None
    return {
        "expert": {k: v for k, v in ws.items() if k not in ("steps", "epochs", "lr", "batch_size", "value_epochs",
                                                             "dagger_rounds", "dagger_steps", "dagger_epochs")},
        "steps": steps, "env_steps": (steps + rounds * d_steps) * int(venv.num_envs), "epochs": int(ws["epochs"]),
        "lr": float(ws["lr"]), "bc_mse": fit_all, "bc_rmse_small_actions": fit_small,
        "dagger_rounds": rounds, "dagger_env_steps": rounds * d_steps * int(venv.num_envs),
        "bc_last_batch_loss": bc_loss,
        "value_mse": None if np.isnan(v_loss) else v_loss,
        "expert_mean_step_reward": float(np.mean(R)), "wall_time_s": time.time() - t0,
    }
