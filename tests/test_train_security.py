"""A run folder is untrusted input: no file smc-train (resume, export_policy) reads runs code.

Each payload is crafted for real, with a marker file as its effect (``open(marker, 'w')``),
and shown to be live where that is cheap (SB3's own ``load`` does run the ``:serialized:``
one); then ``--resume`` / ``export_policy`` on the tampered run must leave no marker, and
refuse a tampered file with an error naming it. Also here: what the training writes for the
leaderboard (``<zip>.json`` sidecars) and a run that crashed before its first checkpoint.
"""

import base64
import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import smc_gym  # noqa: F401
from smc_gym.errors import ConfigError
from train import checkpoint as ck
from train import runner

RID = "smc_gym/CartPoleResidual-v0"
SMALL = ["warm_start=null", "eval_episodes=1", "env_kwargs={duration: 1.0}", "eval_env_kwargs={duration: 0.3}",
         "policy_kwargs={net_arch: [8]}"]


class Payload:
    """Unpickling this calls ``open(marker, 'w')``: the marker file appears iff code ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _args(out: Path, algo: str = "ppo", total: int = 256, extra: tuple = ()) -> dict:
    sets = list(SMALL)
    if algo == "ppo":
        sets += ["n_steps=64", "batch_size=64", "n_epochs=1"]
    else:
        sets += ["learning_starts=50", "batch_size=16", "buffer_size=2000"]
    return {"env": RID, "algo": algo, "timesteps": total, "seed": 1, "n_envs": 2 if algo == "ppo" else 1,
            "out": str(out), "set": sets + list(extra), "eval_freq": 128, "checkpoint_freq": 128, "progress": False}


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory) -> Path:
    """A finished, normalised PPO run (template: every test tampers with a copy)."""
    out = tmp_path_factory.mktemp("tpl") / "run"
    _, code = runner.train(_args(out, extra=("normalize=true",)), argv=["test"])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tpl_sac") / "run"
    _, code = runner.train(_args(out, "sac", total=128), argv=["test"])
    assert code == 0
    return out


def _copy(run: Path, tmp_path: Path) -> tuple[Path, Path]:
    dst = tmp_path / "run"
    shutil.copytree(run, dst)
    return dst, tmp_path / "MARKER"


def _rewrite_zip(path: Path, replace: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    members.update(replace)
    with zipfile.ZipFile(path, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)


def _serialized_data(path: Path, marker: Path) -> None:
    """Put a cloudpickle ``:serialized:`` payload into the zip's ``data`` JSON (as SB3 writes them)."""
    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data"))
    blob = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": blob}
    data["lr_schedule"] = {":type:": "<class 'function'>", ":serialized:": blob}
    _rewrite_zip(path, {"data": json.dumps(data).encode()})


def _pth_payload(path: Path, marker: Path, member: str = "policy.pth") -> None:
    buf = io.BytesIO()
    torch.save({"w": Payload(marker)}, buf)
    _rewrite_zip(path, {member: buf.getvalue()})


# ------------------------------------------------------------------------------ model.zip
def test_serialized_payload_in_checkpoint_data_never_runs_on_resume(ppo_run, tmp_path):
    from stable_baselines3 import PPO

    run, marker = _copy(ppo_run, tmp_path)
    d = ck.latest_checkpoint(run)
    _serialized_data(d / "model.zip", marker)
    try:  # the payload is live: SB3's own load runs it
        PPO.load(d / "model.zip", device="cpu")
    except Exception:  # noqa: BLE001 - the payload returns a file, not a class
        pass
    assert marker.exists()
    marker.unlink()
    _, code = runner.resume(run, argv=["test"], overrides={"timesteps": 384})  # data is never read
    assert code == 0 and not marker.exists()
    assert json.loads((run / "run.json").read_text())["timesteps"] >= 384


def _pth_payload_in_the_optimizer(run: Path, d: Path, marker: Path) -> None:
    _pth_payload(d / "model.zip", marker, "policy.optimizer.pth")


# ------------------------------------------------------------------- normalisation / env state
def _reduce_pickle_in_place_of_the_statistics(run: Path, d: Path, marker: Path) -> None:
    (d / ck.ARRAYS).write_bytes(pickle.dumps(Payload(marker)))
    # the pre-safe file names are ignored, whatever they hold
    (d / "vecnormalize.pkl").write_bytes(pickle.dumps(Payload(marker)))
    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(Payload(marker)))


def _object_array_npz(run: Path, d: Path, marker: Path) -> None:
    good = ck.read_npz(d / ck.ARRAYS)
    with open(d / ck.ARRAYS, "wb") as f:  # np.savez pickles object arrays into the .npy members
        np.savez(f, **dict(good, vn_obs_mean=np.array([Payload(marker)], dtype=object)))


def _state_json_that_is_not_json(run: Path, d: Path, marker: Path) -> None:
    (d / "state.json").write_bytes(pickle.dumps(Payload(marker)))


@pytest.mark.parametrize("tamper,match", [
    (_pth_payload_in_the_optimizer, r"model\.zip.*policy\.optimizer\.pth.*weights_only"),
    (_reduce_pickle_in_place_of_the_statistics, r"arrays\.npz"),
    (_object_array_npz, r"arrays\.npz"),
    (_state_json_that_is_not_json, r"state\.json"),
], ids=["pth_payload", "reduce_pickle_statistics", "object_array_npz", "state_json_not_json"])
def test_tampered_checkpoint_file_is_refused_naming_it(ppo_run, tmp_path, tamper, match):
    """A pickle in a .pth member, in place of the statistics or of state.json, or an object
    array in arrays.npz: ``--resume`` refuses it, naming the file, and runs no payload."""
    run, marker = _copy(ppo_run, tmp_path)
    tamper(run, ck.latest_checkpoint(run), marker)
    with pytest.raises(ck.UnsafeRunFileError, match=match):
        runner.resume(run, argv=["test"], overrides={"timesteps": 384})
    assert not marker.exists()


# ---------------------------------------------------------------------------- replay buffer
def test_replay_buffer_pickle_or_object_npz_is_refused(sac_run, tmp_path):
    run, marker = _copy(sac_run, tmp_path)
    d = ck.latest_checkpoint(run)
    assert (d / ck.REPLAY_BUFFER).exists() and not list(run.rglob("*.pkl"))
    (d / "replay_buffer.pkl").write_bytes(pickle.dumps(Payload(marker)))  # the old name: never read
    good = ck.read_npz(d / ck.REPLAY_BUFFER)
    (d / ck.REPLAY_BUFFER).write_bytes(pickle.dumps(Payload(marker)))
    with pytest.raises(ck.UnsafeRunFileError, match=r"replay_buffer\.npz"):
        runner.resume(run, argv=["test"], overrides={"timesteps": 256})
    with open(d / ck.REPLAY_BUFFER, "wb") as f:
        np.savez(f, **dict(good, observations=np.array([Payload(marker)], dtype=object)))
    with pytest.raises(ck.UnsafeRunFileError, match=r"replay_buffer\.npz"):
        runner.resume(run, argv=["test"], overrides={"timesteps": 256})
    with open(d / ck.REPLAY_BUFFER, "wb") as f:  # plain arrays of the wrong shape: refused too
        np.savez(f, **dict(good, observations=good["observations"][:-1]))
    with pytest.raises(ck.UnsafeRunFileError, match=r"replay_buffer\.npz.*observations"):
        runner.resume(run, argv=["test"], overrides={"timesteps": 256})
    assert not marker.exists()
    # the untampered buffer rebuilds SB3's buffer and the run continues
    ck.atomic_write_npz(d / ck.REPLAY_BUFFER, good)
    _, code = runner.resume(run, argv=["test"], overrides={"timesteps": 256})
    assert code == 0 and not marker.exists()


# ---------------------------------------------------------------------------- export_policy
def test_export_policy_reads_only_safe_formats(ppo_run, tmp_path):
    run, marker = _copy(ppo_run, tmp_path)
    _serialized_data(run / "best_model.zip", marker)  # ignored: exported fine, nothing runs
    dest = runner.export_policy(run, tmp_path / "ship", model_file="best_model.zip")
    assert not marker.exists()
    desc = json.loads((dest / "policy.json").read_text())
    assert desc["obs_norm_file"] == runner.BEST_VECNORMALIZE
    assert torch.load(dest / "policy.pth", weights_only=True)
    _pth_payload(run / "model.zip", marker)
    with pytest.raises(ck.UnsafeRunFileError, match=r"model\.zip.*policy\.pth"):
        runner.export_policy(run, tmp_path / "ship2")
    (run / runner.BEST_VECNORMALIZE).write_bytes(pickle.dumps(Payload(marker)))
    with pytest.raises(ck.UnsafeRunFileError, match=runner.BEST_VECNORMALIZE):
        runner.export_policy(run, tmp_path / "ship3", model_file="best_model.zip")
    assert not marker.exists()


# ------------------------------------------------------------------ what training writes
def test_sidecars_are_read_by_the_leaderboard_reader(ppo_run, tmp_path):
    """model.zip.json / best_model.zip.json: accepted by eval.checkpoints (unknown keys are
    refused there), the residual cart-pole with its default obs_indices, the statistics of
    the moment of the best; the weights fit the network the reader rebuilds."""
    from eval.checkpoints import build_policy, read_checkpoint, read_sidecar, resolve_spec

    run = ppo_run
    assert not list(run.rglob("*.pkl"))
    for name, stats in (("model.zip", runner.FINAL_VECNORMALIZE), ("best_model.zip", runner.BEST_VECNORMALIZE)):
        side, _ = read_sidecar(run / name)
        assert side and side == json.loads((run / (name + ".json")).read_text())
        spec = resolve_spec(None, side, name)
        assert spec.residual and spec.trained_env_id == RID and spec.env_id == "smc_gym/CartPole-v0"
        assert spec.base == "cartpole/ftsmc_sta" and spec.obs_indices == (0, 1, 4, 5, 6, 7)
        assert spec.algo == "PPO" and spec.base_action_in_obs is True
        a = ck.read_npz(run / stats)
        assert spec.obs_mean == tuple(a["obs_mean"]) and spec.obs_var == tuple(a["obs_var"])
        env = gym.make("smc_gym/CartPole-v0")
        pol = build_policy(read_checkpoint(run / name), spec, env)
        obs, _ = env.reset(seed=0)
        assert np.all(np.isfinite(pol.act(obs)))
    best = ck.read_npz(run / runner.BEST_VECNORMALIZE)
    final = ck.read_npz(run / runner.FINAL_VECNORMALIZE)
    hist = json.loads((run / "evaluations.json").read_text())
    best_step = max(hist, key=lambda h: h["return"])["timesteps"]
    # the best model's own statistics: VecNormalize counted the 2 first observations, then 1 per step
    assert best["obs_count"] == pytest.approx(1e-4 + 2 + best_step, abs=1e-9)
    assert final["obs_count"] == pytest.approx(1e-4 + 2 + 256, abs=1e-9)


def test_pure_rl_sidecar_says_rescale_action(tmp_path):
    from eval.checkpoints import read_sidecar, resolve_spec

    out = tmp_path / "run"
    a = _args(out, total=128)
    a["env"], a["eval_freq"] = "smc_gym/CartPole-v0", 0
    _, code = runner.train(a, argv=["test"])
    assert code == 0
    side, _ = read_sidecar(out / "model.zip")
    spec = resolve_spec(None, side, "model.zip")
    assert not spec.residual and spec.rescale_action is True and spec.env_id == "smc_gym/CartPole-v0"
    assert spec.obs_indices == (0, 1, 4, 5, 6) and spec.obs_mean is None  # not normalised


# ---------------------------------------------------------- a crash before the first checkpoint
def test_resume_of_a_run_without_checkpoint_starts_afresh(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"

    class Crash(BaseException):
        pass

    def crash(*a, **k):
        raise Crash

    monkeypatch.setattr(runner.Evaluator, "__init__", crash)  # dies before any checkpoint
    with pytest.raises(Crash):
        runner.train(_args(out, total=128), argv=["test"])
    monkeypatch.undo()
    assert json.loads((out / "run.json").read_text())["status"] == "running" and ck.latest_checkpoint(out) is None
    with pytest.raises(ConfigError, match="--resume"):  # a second `smc-train` into it points to --resume
        runner.train(_args(out, total=128), argv=["test"])
    with pytest.raises(ConfigError, match="--seed 7"):  # a conflicting flag is refused, naming it
        runner.resume(out, argv=["test"], overrides={"seed": 7})
    capsys.readouterr()
    _, code = runner.resume(out, argv=["test"], overrides={"seed": 1, "env": RID})  # equal flags: accepted
    assert code == 0
    assert "afresh" in capsys.readouterr().err
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "done" and meta["timesteps"] >= 128 and meta["resumes"][-1]["restarted_fresh"]
