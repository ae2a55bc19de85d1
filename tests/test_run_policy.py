"""smc-train's output round trip: a run folder (zip + plain-JSON sidecar) -> ``agents.load_run``
on the plain env and ``--policy mine=RUN_DIR`` on the leaderboard, no ``:ENV_ID`` needed."""

from __future__ import annotations

import ast
import json
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from helpers import cartpole_paper_ranking, residual_lockstep  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import agents  # noqa: E402
import smc_gym  # noqa: E402,F401
from eval import checkpoints as C  # noqa: E402
from train.runner import ObsSelect  # noqa: E402 - the observation selection smc-train applies

RES_IDX = [0, 1, 4, 5, 6, 7]  # train/hyperparams/ppo.smc.yml, smc_gym/CartPoleResidual-v0
RL_IDX = [0, 1, 4, 5, 6]  # train/hyperparams/ppo.smc.yml, smc_gym/CartPole-v0
REPO = Path(__file__).resolve().parents[1]


def _sidecar(zip_path: Path, d: dict) -> None:
    Path(str(zip_path) + ".json").write_text(json.dumps(d))


@pytest.fixture(scope="module")
def residual_run(tmp_path_factory):
    """A run folder as smc-train leaves it for the cart-pole residual id: a (briefly) trained
    PPO on ObsSelect(CartPoleResidual-v0), model.zip + best_model.zip, each with its sidecar."""
    run = tmp_path_factory.mktemp("run_res")
    env = ObsSelect(gym.make("smc_gym/CartPoleResidual-v0", duration=1.0), RES_IDX)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"net_arch": [32, 32], "log_std_init": -3.0})
    model.learn(256)
    model.save(run / "model.zip")
    with torch.no_grad():  # make the residual visible (a fresh action head outputs ~0)
        model.policy.action_net.weight.mul_(300.0)
    model.save(run / "best_model.zip")
    side = {"env_id": "smc_gym/CartPoleResidual-v0", "base": "cartpole/ftsmc_sta", "scale": [5.0], "agent_period": 1,
            "base_action_in_obs": True, "algo": "PPO", "net_arch": [32, 32], "obs_indices": RES_IDX,
            "obs_mean": None, "obs_var": None, "rescale_action": False}
    _sidecar(run / "model.zip", side)
    _sidecar(run / "best_model.zip", side)
    return run, model


@pytest.fixture(scope="module")
def rl_run(tmp_path_factory):
    """A pure-RL run on smc_gym/CartPole-v0: RescaleAction, ObsSelect and VecNormalize as
    smc-train builds them; the statistics go into the sidecar as plain lists."""
    run = tmp_path_factory.mktemp("run_rl")

    def make():
        e = gym.wrappers.RescaleAction(gym.make("smc_gym/CartPole-v0", duration=1.0), -1.0, 1.0)
        return ObsSelect(e, RL_IDX)

    venv = VecNormalize(DummyVecEnv([make]), norm_obs=True, norm_reward=True, clip_obs=10.0)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=1, device="cpu",
                policy_kwargs={"net_arch": [32, 32]})
    model.learn(256)
    with torch.no_grad():
        model.policy.action_net.weight.mul_(30.0)
    model.save(run / "model.zip")
    rms = venv.obs_rms
    _sidecar(run / "model.zip", {"env_id": "smc_gym/CartPole-v0", "rescale_action": True, "obs_indices": RL_IDX,
                                 "obs_mean": rms.mean.tolist(), "obs_var": rms.var.tolist(),
                                 "clip_obs": float(venv.clip_obs), "epsilon": float(venv.epsilon), "algo": "PPO"})
    return run, model, venv


def test_load_run_residual_matches_sb3_on_the_training_wrapper(residual_run):
    """load_run(RUN_DIR, plain env) = SB3's predict on ObsSelect(ResidualSMC env), step for step."""
    run, model = residual_run
    plain = gym.make("smc_gym/CartPole-v0", duration=0.5)
    pol = agents.load_run(run, plain)
    wrapped = ObsSelect(gym.make("smc_gym/CartPoleResidual-v0", duration=0.5), RES_IDX)
    diffs, residuals = residual_lockstep(model, wrapped, plain, pol, seed=1000)
    assert len(diffs) == 50 and max(diffs) < 1e-9
    assert max(residuals) > 0.1  # the residual acts, so the match is not trivial
    # the zip named directly gives the same policy; reset() / act() like agents.make_policy's
    again = agents.load_run(run / "best_model.zip", plain)
    o, _ = plain.reset(seed=1001)
    pol.reset()
    np.testing.assert_array_equal(again.act(o), pol.act(o))


def test_load_run_pure_rl_rescaled_normalised(rl_run):
    """Pure RL: obs selection, VecNormalize statistics and the [-1, 1] -> Box rescaling inside."""
    run, model, venv = rl_run
    plain = gym.make("smc_gym/CartPole-v0", duration=1.0)
    pol = agents.load_run(run, plain)
    low, high = plain.action_space.low.astype(np.float64), plain.action_space.high.astype(np.float64)
    acts = []
    for o in np.random.default_rng(3).normal(size=(8, 7)):
        a_ref, _ = model.predict(venv.normalize_obs(o[RL_IDX]), deterministic=True)
        u_ref = low + (np.clip(a_ref, -1.0, 1.0) + 1.0) * 0.5 * (high - low)
        pol.reset()
        u = pol.act(o)
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-5)
        acts.append(float(u[0]))
    assert np.ptp(acts) > 1.0
    o, _ = plain.reset(seed=1000)
    pol.reset()
    o, *_ = plain.step(pol.act(o))


def test_resolve_user_entry_takes_a_run_folder_without_env_id(residual_run, rl_run, tmp_path):
    run, _ = residual_run
    ue = C.resolve_user_entry(f"mine={run}")
    assert ue.path == str((run / "best_model.zip").resolve())  # best_model.zip is preferred
    s = ue.spec
    assert (s.env_id, s.trained_env_id, s.residual, s.obs_indices) == (
        "smc_gym/CartPole-v0", "smc_gym/CartPoleResidual-v0", True, tuple(RES_IDX))
    assert ue.source()["path"] == ue.path and ue.sha256 == C.file_sha256(run / "best_model.zip")
    # either zip named directly
    assert C.resolve_user_entry(f"mine={run / 'model.zip'}").path == str((run / "model.zip").resolve())
    # no best_model.zip: model.zip
    only = tmp_path / "only_final"
    only.mkdir()
    for f in ("model.zip", "model.zip.json"):
        shutil.copy(run / f, only / f)
    assert C.resolve_user_entry(f"mine={only}").path == str((only / "model.zip").resolve())
    # the pure-RL run
    rl, _, _ = rl_run
    ue = C.resolve_user_entry(f"rl={rl}")
    assert ue.spec.env_id == "smc_gym/CartPole-v0" and ue.spec.rescale_action and not ue.spec.residual
    assert ue.spec.obs_mean is not None and len(ue.spec.obs_mean) == len(RL_IDX)
    # an explicit :ENV_ID still wins over the folder's sidecar
    assert C.parse_policy_arg(f"a={run}:smc_gym/CartPoleResidual-v0") == ("a", str(run), "smc_gym/CartPoleResidual-v0")
    # a folder with no model, a path that does not exist
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match="needs best_model.zip or model.zip"):
        C.resolve_user_entry(f"mine={empty}")
    with pytest.raises(FileNotFoundError, match="no such file or run folder"):
        C.resolve_user_entry(f"mine={tmp_path / 'nope'}")


def test_weights_that_do_not_fit_name_the_tensor_and_both_shapes(residual_run, tmp_path):
    run, _ = residual_run
    bad = tmp_path / "bad"
    bad.mkdir()
    shutil.copy(run / "best_model.zip", bad / "best_model.zip")
    side = json.loads((run / "best_model.zip.json").read_text())
    _sidecar(bad / "best_model.zip", side | {"obs_indices": [0, 1, 4, 5]})  # 4 entries, trained on 6
    with pytest.raises(C.UnsafeCheckpointError) as ei:
        C.resolve_user_entry(f"mine={bad}")
    msg = str(ei.value)
    assert "mlp_extractor.policy_net.0.weight" in msg and "(32, 6) in the checkpoint" in msg and "(32, 4) in the rebuilt" in msg, msg
    assert "mlp_extractor.value_net.0.weight" in msg and "obs_indices" in msg
    with pytest.raises(C.UnsafeCheckpointError, match=r"policy_net.0.weight': shape \(32, 6\) in the checkpoint, \(32, 4\)"):
        agents.load_run(bad, gym.make("smc_gym/CartPole-v0"))
    _sidecar(bad / "best_model.zip", side | {"net_arch": [32, 16]})  # hidden sizes wrong
    with pytest.raises(C.UnsafeCheckpointError, match=r"policy_net.2.weight': shape \(32, 32\) in the checkpoint, \(16, 32\)"):
        C.resolve_user_entry(f"mine={bad}")


def test_load_run_refuses_the_wrong_env(residual_run):
    run, _ = residual_run
    with pytest.raises(ValueError, match="acts on the plain env smc_gym/CartPole-v0"):
        agents.load_run(run, gym.make("smc_gym/CartPoleResidual-v0"))


def test_leaderboard_scores_a_run_folder(residual_run, tmp_path):
    """``--policy mine=RUN_DIR`` end to end (no :ENV_ID)."""
    run, _ = residual_run
    rank = cartpole_paper_ranking(tmp_path / "lb", f"mine={run}")
    assert rank["mine"]["rank"] is not None and rank["mine"]["n_errors"] == 0, rank["mine"]


def test_agents_never_imports_eval_or_train():
    """``agents`` sits below ``eval`` and ``train``: no module of it imports them."""
    for f in sorted((REPO / "agents").rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            for n in names:
                assert n.split(".")[0] not in ("eval", "train"), f"{f}: imports {n}"
    code = ("import sys, agents, agents.runs, agents.checkpoint, agents.sb3_net, agents.learned; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('eval', 'train')]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


def test_smc_train_run_folder_round_trip(tmp_path):
    """A real (tiny) smc-train run, normalised observations: load_run(RUN, plain env) acts as
    the run's best model does on the run's own env (``train.make_env``) with its saved
    statistics (``train.obs_normalizer``), step for step; ``mine=RUN`` resolves with no :ENV_ID."""
    import train
    from train import runner

    out = tmp_path / "run"
    args = {"env": "smc_gym/CartPoleResidual-v0", "algo": "ppo", "timesteps": 1024, "seed": 1, "n_envs": 2,
            "out": str(out), "set": ["n_steps=256", "batch_size=128", "n_epochs=1", "eval_episodes=1", "normalize=true",
                                     "env_kwargs={duration: 2.0}", "eval_env_kwargs={duration: 1.0}"],
            "eval_freq": 512, "checkpoint_freq": 0, "progress": False}
    _, code = runner.train(args, argv=["test"])
    assert code == 0
    if not (out / "best_model.zip.json").exists():
        pytest.skip("this smc-train writes no sidecar yet")
    ue = C.resolve_user_entry(f"mine={out}")
    assert ue.path == str((out / "best_model.zip").resolve()) and ue.spec.env_id == "smc_gym/CartPole-v0"
    assert ue.spec.obs_mean is not None and ue.spec.obs_indices == tuple(RES_IDX)
    model = PPO.load(out / "best_model.zip", device="cpu")  # our own file: SB3's loader is fine here
    ref_env = train.make_env(out, scenario="cartpole_paper_case1")
    norm = train.obs_normalizer(out, "best_model.zip")
    plain = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case1", duration=1.0)
    pol = agents.load_run(out, plain)
    o_r, _ = ref_env.reset(seed=1000)
    o_p, _ = plain.reset(seed=1000)
    pol.reset()
    for _ in range(50):
        a, _ = model.predict(norm(o_r), deterministic=True)
        o_r, _, term, trunc, info_r = ref_env.step(a)
        o_p, _, _, _, info_p = plain.step(pol.act(o_p))
        np.testing.assert_allclose(info_p["control"], info_r["control"], rtol=0, atol=1e-6)
        if term or trunc:
            break
