"""Reliability of smc-train: SIGTERM/SIGKILL then --resume, atomic writes, checkpoint loading."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from train import checkpoint as ck

ROOT = Path(__file__).resolve().parents[1]
RID = "smc_gym/CartPoleResidual-v0"
TOTAL = 4096  # small: a few thousand steps


def _start(out: Path, total: int = TOTAL, algo: str = "ppo", extra: tuple[str, ...] = ()) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "train", "--env", RID, "--algo", algo, "--timesteps", str(total), "--seed", "5",
           "--checkpoint-freq", "512", "--eval-freq", "0", "--set", "eval_episodes=1", "--out", str(out), "--no-progress",
           *extra]
    if algo == "ppo":
        cmd += ["--n-envs", "2", "--set", "n_steps=256", "--set", "batch_size=128", "--set", "n_epochs=2"]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_checkpoint(out: Path, proc: subprocess.Popen, timeout: float = 180.0) -> Path:
    """The first periodic checkpoint: one taken during learning (> 0 steps), not the one saved
    right after the warm start (0 steps), so that a signal sent now lands after some steps."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        d = ck.latest_checkpoint(out)
        if d is not None and json.loads((d / "state.json").read_text())["num_timesteps"] > 0:
            return d
        if proc.poll() is not None:
            raise AssertionError(f"training ended before its first checkpoint: {proc.communicate()[1][-2000:]}")
        time.sleep(0.2)
    proc.kill()
    raise AssertionError("no periodic checkpoint within the timeout")


def _resume(out: Path, timeout: float = 240.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "train", "--resume", str(out), "--no-progress"], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def _check_finished(out: Path, algo_cls, total: int = TOTAL) -> dict:
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "done"
    assert meta["timesteps"] >= total
    assert meta["resumes"] and meta["resumes"][-1]["from_timesteps"] is not None
    d = ck.latest_checkpoint(out)
    state = json.loads((d / "state.json").read_text())
    assert state["num_timesteps"] >= total
    model = algo_cls.load(d / "model.zip", device="cpu")  # the final checkpoint loads
    assert model.num_timesteps >= total
    assert algo_cls.load(out / "model.zip", device="cpu").num_timesteps >= total
    return meta


@pytest.mark.slow
def test_sigterm_saves_checkpoint_exits_and_resumes(tmp_path, request):
    PPO = _slow_only(request, "PPO", "superseded in CI by tests/test_resume_exact.py::test_ppo_sigterm_stops_at_rollout_"
                     "boundary_and_resumes_bit_identical and tests/test_train_native.py's SIGTERM tests (the same handler, "
                     "weights equal after resume); this one signals a child smc-train process: run with -m slow")
    out = tmp_path / "run"
    proc = _start(out)
    _wait_for_checkpoint(out, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]  # non-zero but clean
    assert "--resume" in err
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "interrupted" and meta["segments"][-1]["stopped_by_signal"] == signal.SIGTERM
    stopped_at = meta["timesteps"]
    assert 0 < stopped_at < TOTAL
    d = ck.latest_checkpoint(out)
    assert json.loads((d / "state.json").read_text())["num_timesteps"] == stopped_at  # saved on the signal
    r = _resume(out)
    assert r.returncode == 0, r.stderr[-2000:]
    meta = _check_finished(out, PPO)
    assert meta["resumes"][-1]["from_timesteps"] == stopped_at
    assert len(meta["segments"]) == 2 and meta["segments"][1]["start_timesteps"] == stopped_at


@pytest.mark.slow
def test_sigkill_after_periodic_checkpoint_loses_only_recent_steps(tmp_path, request):
    PPO = _slow_only(request, "PPO", "superseded in CI by tests/test_resume_exact.py::test_ppo_sigkill_after_checkpoint_then_resume_"
                    "is_bit_identical (a real SIGKILL, weights equal); run with -m slow")
    out = tmp_path / "run"
    proc = _start(out)
    d = _wait_for_checkpoint(out, proc)
    ckpt_steps = json.loads((d / "state.json").read_text())["num_timesteps"]
    proc.kill()  # SIGKILL: no handler runs
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "running"  # never got to record anything
    r = _resume(out)
    assert r.returncode == 0, r.stderr[-2000:]
    meta = _check_finished(out, PPO)
    assert meta["resumes"][-1]["from_timesteps"] >= ckpt_steps  # the newest complete checkpoint


@pytest.mark.slow
def test_sac_checkpoint_holds_replay_buffer_and_resumes(tmp_path, request):
    SAC = _slow_only(request, "SAC", "superseded in CI by tests/test_resume_exact.py's SAC kill-and-resume (weights equal) and "
                    "tests/test_train_security.py's replay-buffer files; run with -m slow")
    out = tmp_path / "run"
    total = 1200
    proc = _start(out, total=total, algo="sac", extra=("--set", "learning_starts=100", "--set", "batch_size=64"))
    d = _wait_for_checkpoint(out, proc, timeout=300)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGINT
    d = ck.latest_checkpoint(out)
    assert (d / ck.REPLAY_BUFFER).exists() and not list(d.glob("*.pkl"))  # plain arrays, no pickle
    rb = ck.read_npz(d / ck.REPLAY_BUFFER)
    assert int(rb["pos"]) > 0 and rb["observations"].shape[0] == int(rb["pos"])
    r = _resume(out, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    _check_finished(out, SAC, total)


def test_interrupted_write_leaves_old_file_readable(tmp_path, monkeypatch):
    path = tmp_path / "state.json"
    ck.atomic_write_json(path, {"v": 1})

    def boom(src, dst):  # the temp file is fully written, then the process "dies" before the rename
        assert Path(src).read_text().strip().startswith("{")
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", boom)  # smc_gym.atomic renames with os.replace
    with pytest.raises(KeyboardInterrupt):
        ck.atomic_write_json(path, {"v": 2})
    monkeypatch.undo()
    assert json.loads(path.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["state.json"]  # no temp file left behind


def test_temp_file_without_rename_is_ignored_and_incomplete_checkpoint_skipped(tmp_path):
    root = tmp_path / ck.CKPT_DIR
    good = root / "step_000000000512"
    good.mkdir(parents=True)
    ck.atomic_write_json(good / "state.json", {"num_timesteps": 512})
    ck.atomic_write_json(root / ck.LATEST, {"dir": good.name, "num_timesteps": 512})
    # a crash while writing the next checkpoint: model written, state.json never renamed, latest.json temp only
    bad = root / "step_000000001024"
    bad.mkdir()
    (bad / "model.zip").write_bytes(b"partial")
    (bad / ".state.json.abc.tmp").write_text('{"num_timesteps": 10')
    (root / ".latest.json.xyz.tmp").write_text('{"dir": "step_000000001024"')
    assert ck.latest_checkpoint(tmp_path) == good
    # even with latest.json lost, the newest COMPLETE folder is found
    os.unlink(root / ck.LATEST)
    assert ck.latest_checkpoint(tmp_path) == good


def test_rng_state_roundtrip():
    import random

    import numpy as np
    import torch

    s = ck.rng_state()
    a = (random.random(), np.random.rand(), torch.rand(1).item())
    json.dumps(s)  # JSON-able
    ck.set_rng_state(s)
    assert (random.random(), np.random.rand(), torch.rand(1).item()) == a


def _slow_only(request, algo: str, why: str):
    """Skip (saying ``why``) unless the run selected ``-m slow``; else SB3's class ``algo``."""
    if "slow" not in (request.config.getoption("-m") or ""):
        pytest.skip(why)
    import stable_baselines3

    return getattr(stable_baselines3, algo)
