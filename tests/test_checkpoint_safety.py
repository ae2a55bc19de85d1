"""User checkpoints load without running code; genuine SB3 models load and are scored."""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from stable_baselines3 import PPO, SAC, TD3  # noqa: E402

import smc_gym  # noqa: E402,F401
from eval import checkpoints as C  # noqa: E402
from eval.leaderboard import LeaderboardConfig, run_leaderboard  # noqa: E402


class _Payload:
    """Unpickling this writes a marker file (what a malicious checkpoint would do)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('pwned')",))


def _evil_bytes(marker: Path) -> bytes:
    return pickle.dumps(_Payload(str(marker)))


@pytest.fixture(scope="module")
def ppo_residual(tmp_path_factory):
    """A genuine (just initialised) PPO for the cart-pole residual env, saved by SB3."""
    d = tmp_path_factory.mktemp("ckpt")
    env = gym.make("smc_gym/CartPoleResidual-v0", duration=1.0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, device="cpu")
    path = d / "ppo_res.zip"
    model.save(path)
    return model, path


def _rezip(src: Path, dst: Path, replace: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = replace.get(item.filename, zin.read(item.filename))
            zout.writestr(item.filename, data)
    return dst


def test_payload_is_real(tmp_path):
    marker = tmp_path / "proof"
    pickle.loads(_evil_bytes(marker))  # the payload does run when unpickled normally
    assert marker.exists()


def test_malicious_policy_pth_refused(tmp_path, ppo_residual):
    _, good = ppo_residual
    marker = tmp_path / "marker_pth"
    raw = _rezip(good, tmp_path / "raw.zip", {"policy.pth": _evil_bytes(marker)})
    buf = io.BytesIO()
    torch.save({"w": _Payload(str(marker))}, buf)  # torch's own zip format around the payload
    tz = _rezip(good, tmp_path / "torchfmt.zip", {"policy.pth": buf.getvalue()})
    for p in (raw, tz):
        with pytest.raises(C.UnsafeCheckpointError, match="weights_only"):
            C.read_checkpoint(p)
    assert not marker.exists()


def test_non_tensor_weights_refused(tmp_path, ppo_residual):
    _, good = ppo_residual
    buf = io.BytesIO()
    torch.save({"w": torch.zeros(2), "note": "a string"}, buf)
    p = _rezip(good, tmp_path / "nontensor.zip", {"policy.pth": buf.getvalue()})
    with pytest.raises(C.UnsafeCheckpointError, match="not a tensor"):
        C.read_checkpoint(p)
    with pytest.raises(C.UnsafeCheckpointError, match="not an SB3 checkpoint"):
        (tmp_path / "x.zip").write_bytes(b"not a zip")
        C.read_checkpoint(tmp_path / "x.zip")


def test_malicious_data_ignored_and_scored(tmp_path, ppo_residual):
    """``data``'s :serialized: fields would run code under SB3's load; here they are never read."""
    _, good = ppo_residual
    marker = tmp_path / "marker_data"
    with zipfile.ZipFile(good) as z:
        data = json.loads(z.read("data"))
    evil = base64.b64encode(_evil_bytes(marker)).decode()
    data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": evil}
    data["observation_space"] = {":type:": "x", ":serialized:": evil}
    p = _rezip(good, tmp_path / "evil_data.zip", {"data": json.dumps(data).encode()})
    res = run_leaderboard(LeaderboardConfig(
        envs=["cartpole"], suite="paper", quick=True, workers=1, plots=False, out=str(tmp_path / "lb"),
        policies=[f"mine={p}:smc_gym/CartPoleResidual-v0"],
    ), progress=False)
    rank = {r["entry"]: r for r in res.envs["smc_gym/CartPole-v0"]["suites"]["paper"]["ranking"]}
    assert rank["mine"]["rank"] is not None and rank["mine"]["n_errors"] == 0, rank["mine"]
    assert np.isfinite(rank["mine"]["score"])
    assert not marker.exists()
    csv = (tmp_path / "lb" / "leaderboard.csv").read_text()
    assert ",mine," in csv


def test_residual_checkpoint_matches_sb3_on_the_wrapper(ppo_residual):
    """The base-env adapter reproduces model.predict on the ResidualSMC env step for step."""
    model, path = ppo_residual
    with torch.no_grad():  # make the residual visible (the fresh action net outputs ~0)
        model.policy.action_net.weight.mul_(300.0)
    buf = Path(str(path).replace(".zip", "_big.zip"))
    model.save(buf)
    wrapped = gym.make("smc_gym/CartPoleResidual-v0", duration=0.5)
    base = gym.make("smc_gym/CartPole-v0", duration=0.5)
    spec = C.resolve_spec("smc_gym/CartPoleResidual-v0", {}, "test")
    pol = C.build_policy(C.read_checkpoint(buf), spec, base)
    obs_w, _ = wrapped.reset(seed=3)
    obs_b, _ = base.reset(seed=3)
    pol.reset()
    diffs, residuals = [], []
    for _ in range(50):
        a, _ = model.predict(obs_w, deterministic=True)
        obs_w, _, term, trunc, info_w = wrapped.step(a)
        obs_b, _, _, _, info_b = base.step(pol.act(obs_b))
        diffs.append(abs(float(info_w["control"][0] - info_b["control"][0])))
        residuals.append(abs(float(info_w["control"][0] - info_w["base_action"][0])))
        if term or trunc:
            break
    assert len(diffs) == 50 and max(diffs) < 1e-9
    assert max(residuals) > 0.1  # the residual really acts, so the match is not trivial


@pytest.mark.parametrize("algo", [SAC, TD3])
def test_off_policy_models_rebuild_exactly(tmp_path, algo):
    env = gym.make("smc_gym/CartPole-v0", duration=1.0)
    model = algo("MlpPolicy", env, seed=0, device="cpu", learning_starts=10**9, buffer_size=100)
    p = tmp_path / f"{algo.__name__}.zip"
    model.save(p)
    spec = C.resolve_spec("smc_gym/CartPole-v0", {}, "test")
    net = C.build_network(C.read_checkpoint(p), spec, env)
    obs = np.random.default_rng(0).normal(size=(5, 7))
    for o in obs:
        a_ref, _ = model.predict(o, deterministic=True)
        a, _ = net.predict(o, deterministic=True)
        np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-6)


def test_sidecar_and_arguments(tmp_path, ppo_residual):
    _, good = ppo_residual
    assert C.parse_policy_arg("a=/x/y.zip:smc_gym/CartPole-v0") == ("a", "/x/y.zip", "smc_gym/CartPole-v0")
    assert C.parse_policy_arg("a=/x/y.zip") == ("a", "/x/y.zip", None)
    with pytest.raises(ValueError, match="NAME=PATH"):
        C.parse_policy_arg("nothing")
    with pytest.raises(ValueError, match="cannot tell which env"):
        C.resolve_user_entry(f"a={good}")
    side = Path(str(good) + ".json")
    side.write_text(json.dumps({"env_id": "smc_gym/CartPoleResidual-v0", "agent_period": 2}))
    try:
        ue = C.resolve_user_entry(f"a={good}")
        assert ue.spec.env_id == "smc_gym/CartPole-v0" and ue.spec.residual and ue.spec.agent_period == 2
        side.write_text(json.dumps({"env_id": "smc_gym/CartPole-v0", "evil": 1}))
        with pytest.raises(ValueError, match="unknown sidecar keys"):
            C.resolve_user_entry(f"a={good}")
    finally:
        os.unlink(side)


def test_pure_rl_rescaled_and_obs_selected_like_smc_train(tmp_path):
    """smc-train's pure-RL convention: RescaleAction to [-1, 1] and an ObsSelect of entries."""
    idx = [0, 1, 4, 5]
    env = gym.wrappers.RescaleAction(gym.make("smc_gym/CartPole-v0", duration=1.0), -1.0, 1.0)
    env = gym.wrappers.TransformObservation(
        env, lambda o: o[idx], gym.spaces.Box(-np.inf, np.inf, (len(idx),), np.float64))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=1, device="cpu")
    with torch.no_grad():
        model.policy.action_net.weight.mul_(100.0)
    p = tmp_path / "rl.zip"
    model.save(p)
    Path(str(p) + ".json").write_text(json.dumps({"rescale_action": True, "obs_indices": idx}))
    ue = C.resolve_user_entry(f"rl={p}:smc_gym/CartPole-v0")
    base = gym.make("smc_gym/CartPole-v0", duration=1.0)
    pol = C.build_policy(C.read_checkpoint(p), ue.spec, base)
    acts = []
    for o in np.random.default_rng(1).normal(size=(6, 7)):
        a_ref, _ = model.predict(o[idx], deterministic=True)
        u_ref = -50.0 + (np.clip(a_ref, -1, 1) + 1.0) * 50.0
        pol.reset()
        u = pol.act(o)
        np.testing.assert_allclose(u, u_ref, atol=1e-5)
        acts.append(float(u[0]))
    assert np.ptp(acts) > 1.0  # the outputs really vary with the observation
