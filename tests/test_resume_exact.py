"""A resumed run is the same training: bit-identical weights to the uninterrupted run.

For PPO, SAC and TD3 on the cart-pole residual (tiny nets, short episodes so that they end
and restart inside the run, periodic evaluation on): a run stopped right after a periodic
checkpoint (a real SIGKILL of a subprocess for PPO, a simulated kill in-process for
SAC/TD3, a SIGTERM for PPO) and continued with ``--resume`` ends with every tensor of the
final model.zip (policy and optimizer states) ``torch.equal`` to the uninterrupted run's,
and with the same evaluations. A finished PPO run of 2048 steps extended with
``--resume --timesteps 4096`` equals one run of 4096 (constant schedules).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from train import checkpoint as ck
from train import runner

ROOT = Path(__file__).resolve().parents[1]
RID = "smc_gym/CartPoleResidual-v0"
COMMON = ["warm_start=null", "eval_episodes=1", "env_kwargs={duration: 1.0}", "eval_env_kwargs={duration: 0.3}",
          "policy_kwargs={net_arch: [8]}", "normalize=true"]
PER_ALGO = {
    "ppo": (["n_steps=64", "batch_size=64", "n_epochs=1"], 2),
    "sac": (["learning_starts=200", "batch_size=32", "buffer_size=5000", "policy_kwargs={net_arch: [8]}"], 1),
    "td3": (["learning_starts=200", "batch_size=32", "buffer_size=5000", "policy_kwargs={net_arch: [8]}"], 1),
}
FREQ = 128


def _args(out: Path, algo: str, total: int, freq: int = FREQ, extra: tuple = ()) -> dict:
    sets, n_envs = PER_ALGO[algo]
    return {"env": RID, "algo": algo, "timesteps": total, "seed": 4, "n_envs": n_envs, "out": str(out),
            "set": COMMON + sets + list(extra), "eval_freq": freq, "checkpoint_freq": freq, "progress": False}


def _cli(a: dict) -> list[str]:
    cmd = [sys.executable, "-m", "train", "--env", a["env"], "--algo", a["algo"], "--timesteps", str(a["timesteps"]),
           "--seed", str(a["seed"]), "--n-envs", str(a["n_envs"]), "--out", a["out"], "--eval-freq", str(a["eval_freq"]),
           "--checkpoint-freq", str(a["checkpoint_freq"]), "--no-progress"]
    for s in a["set"]:
        cmd += ["--set", s]
    return cmd


def _tensors(zip_path: Path) -> dict:
    params, variables = ck.read_zip_tensors(zip_path)
    flat = {}

    def walk(prefix, v):
        if isinstance(v, torch.Tensor):
            flat[prefix] = v
        elif isinstance(v, dict):
            for k, x in v.items():
                walk(f"{prefix}/{k}", x)
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                walk(f"{prefix}/{i}", x)

    walk("", params)
    walk("vars", variables)
    return flat


def assert_same_training(a: Path, b: Path) -> None:
    ta, tb = _tensors(a / "model.zip"), _tensors(b / "model.zip")
    assert ta.keys() == tb.keys()
    assert any(k.startswith("/policy/") for k in ta) and any("optimizer" in k for k in ta)
    diff = [k for k in ta if not torch.equal(ta[k], tb[k])]
    assert not diff, f"tensors differ: {diff[:5]}"
    ea, eb = (json.loads((d / "evaluations.json").read_text()) for d in (a, b))
    assert [e["timesteps"] for e in ea] == [e["timesteps"] for e in eb]
    assert [e["return"] for e in ea] == [e["return"] for e in eb]
    ma, mb = (json.loads((d / "run.json").read_text()) for d in (a, b))
    assert ma["timesteps"] == mb["timesteps"] and ma["final_eval"]["return"] == mb["final_eval"]["return"]


_CACHE: dict = {}


def uninterrupted(tmp_path_factory, algo: str, total: int, extra: tuple = (), freq: int = FREQ) -> Path:
    """One uninterrupted in-process run per (algo, total, extra, freq), shared by the tests."""
    key = (algo, total, extra, freq)
    if key not in _CACHE:
        out = tmp_path_factory.mktemp(f"{algo}{total}") / "run"
        _, code = runner.train(_args(out, algo, total, freq, extra=extra), argv=["test"])
        assert code == 0
        _CACHE[key] = out
    return _CACHE[key]


class _Killed(BaseException):
    """Stands for SIGKILL right after a checkpoint: nothing after it runs."""


def _kill_after_first_checkpoint(monkeypatch, at: int = 1):
    """The first checkpoint at >= ``at`` steps is the last thing the process does."""
    orig = ck.save_checkpoint

    def save_then_die(model, run_dir, extra=None, keep=2, **kw):
        d = orig(model, run_dir, extra, keep, **kw)
        if model.num_timesteps >= at:
            raise _Killed
        return d

    monkeypatch.setattr(ck, "save_checkpoint", save_then_die)


def test_ppo_sigkill_after_checkpoint_then_resume_is_bit_identical(tmp_path, tmp_path_factory):
    total = 1024
    ref = uninterrupted(tmp_path_factory, "ppo", total)
    out = tmp_path / "run"
    a = _args(out, "ppo", total)
    proc = subprocess.Popen(_cli(a), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while True:
        d = ck.latest_checkpoint(out)
        if d is not None and json.loads((d / "state.json").read_text())["num_timesteps"] > 0:
            break
        assert proc.poll() is None, f"ended before its first checkpoint: {proc.communicate()[1][-2000:]}"
        assert time.time() - t0 < 120
        time.sleep(0.02)
    proc.kill()  # SIGKILL: no handler runs, at whatever point after the checkpoint it is
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert json.loads((out / "run.json").read_text())["status"] == "running"
    step = json.loads((ck.latest_checkpoint(out) / "state.json").read_text())["num_timesteps"]
    assert 0 < step < total
    _, code = runner.resume(out, argv=["smc-train", "--resume", str(out)])  # in-process: one import less
    assert code == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "done" and meta["resumes"][-1]["from_timesteps"] >= step
    assert_same_training(ref, out)


def test_ppo_sigterm_stops_at_rollout_boundary_and_resumes_bit_identical(tmp_path, tmp_path_factory, monkeypatch):
    total = 1024
    ref = uninterrupted(tmp_path_factory, "ppo", total)
    out = tmp_path / "run"
    orig = ck.save_checkpoint
    sent = []

    def save_then_signal(model, run_dir, extra=None, keep=2, **kw):
        d = orig(model, run_dir, extra, keep, **kw)
        if model.num_timesteps > 0 and not sent:
            sent.append(int(model.num_timesteps))
            os.kill(os.getpid(), signal.SIGTERM)  # caught by GracefulExit: stop at the next boundary
        return d

    monkeypatch.setattr(ck, "save_checkpoint", save_then_signal)
    _, code = runner.train(_args(out, "ppo", total), argv=["test"])
    monkeypatch.undo()
    assert code == 128 + signal.SIGTERM
    meta = json.loads((out / "run.json").read_text())
    stopped = meta["timesteps"]
    assert meta["status"] == "interrupted" and stopped == sent[0] + 2 * 64  # the next rollout boundary
    assert json.loads((ck.latest_checkpoint(out) / "state.json").read_text())["num_timesteps"] == stopped
    _, code = runner.resume(out, argv=["test"])
    assert code == 0
    assert_same_training(ref, out)


@pytest.mark.parametrize("algo, kill_at", [("sac", FREQ), ("td3", 2 * FREQ)])
def test_off_policy_killed_after_checkpoint_then_resume_is_bit_identical(algo, kill_at, tmp_path, tmp_path_factory,
                                                                         monkeypatch):
    """SAC stopped before learning_starts (200: random actions from the action space's RNG),
    TD3 after it (gradient steps done, ``_n_updates`` drives its delayed policy updates)."""
    total = 384
    ref = uninterrupted(tmp_path_factory, algo, total)
    out = tmp_path / "run"
    _kill_after_first_checkpoint(monkeypatch, kill_at)
    with pytest.raises(_Killed):
        runner.train(_args(out, algo, total), argv=["test"])
    monkeypatch.undo()
    d = ck.latest_checkpoint(out)
    state = json.loads((d / "state.json").read_text())
    assert state["num_timesteps"] == kill_at and (d / ck.REPLAY_BUFFER).exists()
    assert state["action_space_rng"] is not None
    assert (state["counters"]["_n_updates"] > 0) == (kill_at > 200)
    _, code = runner.resume(out, argv=["test"])
    assert code == 0
    assert_same_training(ref, out)


def test_ppo_extension_2048_to_4096_equals_one_run_of_4096(tmp_path, tmp_path_factory):
    ref = uninterrupted(tmp_path_factory, "ppo", 4096, freq=512)
    out = tmp_path / "run"
    a = _args(out, "ppo", 2048, freq=512)
    _, code = runner.train(a, argv=["test"])
    assert code == 0
    # the same flags again are accepted; only --timesteps changes the run
    _, code = runner.resume(out, argv=["test"], overrides={"timesteps": 4096, "seed": 4, "algo": "ppo", "progress": False})
    assert code == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["resumes"][-1]["target_timesteps"] == {"old": 2048, "new": 4096}
    assert_same_training(ref, out)


def test_sac_extension_equals_one_longer_run(tmp_path, tmp_path_factory):
    ref = uninterrupted(tmp_path_factory, "sac", 384)
    out = tmp_path / "run"
    _, code = runner.train(_args(out, "sac", 256), argv=["test"])
    assert code == 0
    _, code = runner.resume(out, argv=["test"], overrides={"timesteps": 384})
    assert code == 0
    assert_same_training(ref, out)


def test_ppo_gsde_noise_drawn_before_the_checkpoint_is_kept(tmp_path, tmp_path_factory, monkeypatch):
    """gSDE: SB3 draws the collection's exploration noise just before ``on_rollout_start``
    (where the checkpoint is taken); the resumed run reuses the saved noise instead of
    drawing again."""
    sde = ("use_sde=true", "sde_sample_freq=-1")
    total = 512
    ref = uninterrupted(tmp_path_factory, "ppo", total, sde)
    out = tmp_path / "run"
    _kill_after_first_checkpoint(monkeypatch)
    with pytest.raises(_Killed):
        runner.train(_args(out, "ppo", total, extra=sde), argv=["test"])
    monkeypatch.undo()
    assert (ck.latest_checkpoint(out) / ck.SDE).exists()
    _, code = runner.resume(out, argv=["test"])
    assert code == 0
    assert_same_training(ref, out)
