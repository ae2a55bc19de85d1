"""``smc-train --vec native``: the batched training path (train.native).

* the CLI end to end on a residual id (PPO, 4 envs = 2 scenarios x 2 slots, short episodes
  that end and restart inside the run): ``run.json`` has ``fps`` and the segment's vec, the
  progress bar counts to exactly the requested total (never past it), the last stdout lines
  are the final evaluation against the base SMC on the same seeds with ratios;
* a SIGTERM at a rollout boundary and ``--resume`` end bit-identical to that uninterrupted
  run (every tensor of model.zip and the evaluations), with every env replayed mid-episode;
* with one scenario the batch equals SB3's DummyVecEnv of the single envs, transition for
  transition, every shaping term on (same seeds, same episode-seed ranges);
* ``--vec native`` is refused, naming ``--vec dummy``, where it cannot train the config; a
  resume may not switch between native and dummy.
"""

import json
import os
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_resume_exact import _cli, assert_same_training

from train import checkpoint as ck
from train import native, runner
from train.cli import main

ROOT = Path(__file__).resolve().parents[1]
RID = "smc_gym/CartPoleResidual-v0"
TOTAL = 2000  # not a multiple of the 4 x 64 rollout: learn() ends at 2048
SETS = ["warm_start=null", "eval_episodes=2", "env_kwargs={duration: 1.0}", "eval_env_kwargs={duration: 0.3}",
        "policy_kwargs={net_arch: [8]}", "normalize=true", "n_steps=64", "batch_size=128", "n_epochs=1",
        "chatter_coef=0.05", "action_coef=0.1"]


def _args(out: Path) -> dict:
    return {"env": RID, "algo": "ppo", "timesteps": TOTAL, "seed": 3, "n_envs": 4, "out": str(out), "set": list(SETS),
            "eval_freq": 512, "checkpoint_freq": 512, "progress": False, "vec": "native"}


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """The uninterrupted run, through the CLI with its progress bar: (folder, stdout, stderr)."""
    out = tmp_path_factory.mktemp("native") / "run"
    cmd = [c for c in _cli(_args(out)) if c != "--no-progress"] + ["--vec", "native"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    return out, p.stdout, p.stderr


def test_cli_records_fps_progress_total_and_final_comparison(cli_run):
    out, stdout, stderr = cli_run
    meta = json.loads((out / "run.json").read_text())
    seg = meta["segments"][-1]
    assert seg["vec"] == "native" and seg["vec_backend"] in ("native", "sync")
    assert meta["timesteps"] == 2048 and meta["target_timesteps"] == TOTAL
    assert meta["fps"] > 0 and seg["fps"] == pytest.approx(meta["fps"])
    assert seg["learn_s"] < seg["wall_time_s"]  # the build, warm start and final evaluation are not in it
    assert seg["fps"] == pytest.approx((2048 - 0) / seg["learn_s"])
    counts = [(int(a), int(b)) for a, b in re.findall(r"(\d+)/(\d+) \[", stderr)]
    assert counts and all(b == TOTAL for _, b in counts)
    assert max(a for a, _ in counts) == TOTAL  # shown to the requested total, never 2048/2000
    assert "smc-train: building the envs" in stderr  # visible before learn() starts
    cmp_ = meta["final_vs_base"]
    assert cmp_["base"]["controller"] == "cartpole/ftsmc_sta"
    assert cmp_["ratio"]["iae"] == pytest.approx(meta["final_eval"]["iae"] / cmp_["base"]["iae"])
    last = stdout.strip().splitlines()[-5:]
    assert last[0].startswith("final evaluation (2 episodes")
    assert "trained policy : IAE" in last[1] and "chattering" in last[1]
    assert "base cartpole/ftsmc_sta" in last[2]
    assert f"IAE {cmp_['ratio']['iae']:.4g}" in last[3] and "ratio trained/base" in last[3]
    assert f"{meta['fps']:,.0f} agent steps/s" in last[4]


def _sigterm_after_checkpoint(monkeypatch, steps: int) -> None:
    """SIGTERM this process once, right after the first checkpoint at >= ``steps`` agent steps."""
    orig, sent = ck.save_checkpoint, []

    def save_then_signal(model, run_dir, extra=None, keep=2, **kw):
        d = orig(model, run_dir, extra, keep, **kw)
        if model.num_timesteps >= steps and not sent:
            sent.append(int(model.num_timesteps))
            os.kill(os.getpid(), signal.SIGTERM)
        return d

    monkeypatch.setattr(ck, "save_checkpoint", save_then_signal)


def test_sigterm_then_resume_is_bit_identical(cli_run, tmp_path, monkeypatch):
    ref = cli_run[0]
    out = tmp_path / "run"
    replayed = []
    _sigterm_after_checkpoint(monkeypatch, 512)
    _, code = runner.train(_args(out), argv=["test"])
    monkeypatch.undo()
    assert code == 128 + signal.SIGTERM
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "interrupted" and 0 < meta["timesteps"] < TOTAL
    st = json.loads((ck.latest_checkpoint(out) / "state.json").read_text())
    assert all(e["native"] for e in st["envs"]) and len(st["envs"]) == 4
    replay = native.TrainingVectorEnv._replay

    def spy(self, *a, **kw):
        replayed.append(replay(self, *a, **kw))
        return replayed[-1]

    monkeypatch.setattr(native.TrainingVectorEnv, "_replay", spy)
    _, code = runner.resume(out, argv=["test"])
    assert code == 0
    assert len(replayed) == 2 and min(replayed) > 0  # both members put back mid-episode
    assert_same_training(ref, out)


def _steps(venv, n: int, seed: int = 5):
    rng = np.random.default_rng(seed)
    venv.seed(11)
    obs = [venv.reset()]
    rows = []
    for _ in range(n):
        a = rng.uniform(-1, 1, size=(venv.num_envs, *venv.action_space.shape)).astype(np.float32)
        o, r, d, infos = venv.step(a)
        obs.append(o)
        ends = [(i, inf["terminal_observation"], inf["episode"]["r"], inf["episode"]["l"])
                for i, inf in enumerate(infos) if d[i]]
        rows.append((r, d, ends))
    return np.stack(obs), rows


def _native_and_dummy(spec, run, n_envs: int, stepper, steps: int, num_envs: int | None = None):
    """``stepper`` run on the native and the dummy vec env of the same run (seed 7); asserts
    equal observations (and ``num_envs`` entries in both) and returns both runs' rows."""
    a = runner.build_vec_env(spec, run, 7, n_envs, "native")
    b = runner.build_vec_env(spec, run, 7, n_envs, "dummy")
    try:
        if num_envs is not None:
            assert a.num_envs == b.num_envs == num_envs
        oa, ra = stepper(a, steps)
        ob, rb = stepper(b, steps)
    finally:
        a.close()
        b.close()
    np.testing.assert_array_equal(oa, ob)
    return ra, rb


@pytest.mark.parametrize("env_id", [RID, "smc_gym/CartPole-v0"])
def test_one_scenario_batch_equals_dummy_vec_env(env_id):
    spec = runner.resolve_env(env_id, None)
    run = runner.RunConfig.of({"train_scenarios": ["cartpole_paper_case1_train"], "env_kwargs": {"duration": 0.4},
                               "chatter_coef": 0.05, "abs_error_coef": 1.0, "action_coef": 0.1,
                               "termination_penalty": 5.0, "train_seed_range": [10, 20], "obs_indices": [1, 2, 3]})
    ra, rb = _native_and_dummy(spec, run, 3, _steps, 150)
    assert sum(len(e) for _, _, e in ra) >= 6  # episodes ended and restarted in every env
    for (r1, d1, e1), (r2, d2, e2) in zip(ra, rb):
        np.testing.assert_allclose(r1, r2, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(d1, d2)
        assert [(i, l) for i, _, _, l in e1] == [(i, l) for i, _, _, l in e2]
        for (_, t1, g1, _), (_, t2, g2, _) in zip(e1, e2):
            np.testing.assert_array_equal(t1, t2)
            assert g1 == pytest.approx(g2, rel=1e-6)


def test_native_refused_where_it_cannot_train(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["--env", RID, "--vec", "native", "--n-envs", "1", "--timesteps", "64", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "--vec dummy" in err and "mixture" in err
    assert not out.exists()
    # without --vec the same config trains on the dummy path (no run needed to see the choice)
    spec = runner.resolve_env(RID, None)
    run = runner.RunConfig.of({"train_scenarios": ["cartpole_paper_case1_train", "cartpole_paper_case2_train"]})
    assert runner.choose_vec(spec, run, 1, None) == "dummy" and runner.choose_vec(spec, run, 2, "native") == "native"
    # the default: native from NATIVE_MIN_ENVS_PER_MEMBER envs per member (measured faster), dummy below
    k = runner.NATIVE_MIN_ENVS_PER_MEMBER
    assert runner.choose_vec(spec, run, 2 * k, None) == "native" and runner.choose_vec(spec, run, 2 * k - 1, None) == "dummy"
    assert runner.choose_vec(runner.resolve_env("smc_gym/CartPole-v0", None), run, 2 * k, None) == "native"


def test_resume_may_not_switch_native_and_dummy(cli_run):
    out = cli_run[0]
    with pytest.raises(runner.ConfigError, match="--vec native"):
        runner.resume(out, argv=["test"], overrides={"vec": "dummy"})


def _follower_steps(venv, n: int):
    rng = np.random.default_rng(1)
    venv.seed(5)
    obs, rows = [venv.reset()], []
    for _ in range(n):
        o, r, d, infos = venv.step(rng.uniform(-1, 1, size=(venv.num_envs, 3)).astype(np.float32))
        obs.append(o)
        rows.append((r, d, [(i, inf["terminal_observation"]) for i, inf in enumerate(infos) if d[i]]))
    return np.stack(obs), rows


def test_usv_shared_native_equals_supersuit_transitions(monkeypatch):
    """N formations x F followers as N F entries: the native batch and SuperSuit's route of the
    parallel env give the same observations, rewards (chatter and action terms on), dones and
    terminal observations, through two episode ends of every formation."""
    monkeypatch.setenv("SMC_GYM_JIT", "off")  # same floats either way; skips compiling on a fresh checkout
    spec = runner.resolve_env("usv_formation_v0", None)
    run = runner.RunConfig.of({"train_scenarios": ["usv_train"], "env_kwargs": {"duration": 0.3},
                               "chatter_coef": 0.01, "action_coef": 0.1})
    assert runner.choose_vec(spec, run, 2, "native") == "native"
    assert runner.choose_vec(spec, run, runner.NATIVE_MIN_ENVS_PER_MEMBER, None) == "native"
    ra, rb = _native_and_dummy(spec, run, 2, _follower_steps, 70, num_envs=2 * 2)  # 2 formations x 2 followers
    assert sum(len(e) for _, _, e in ra) == 8  # each of the 4 entries ended twice (30-step episodes)
    for (r1, d1, e1), (r2, d2, e2) in zip(ra, rb):
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        assert [i for i, _ in e1] == [i for i, _ in e2]
        for (_, t1), (_, t2) in zip(e1, e2):
            np.testing.assert_array_equal(t1, t2)


def test_usv_native_sigterm_then_resume_is_bit_identical(tmp_path, monkeypatch):
    """The formations' episodes (N F entries of one batch) are replayed on resume as well."""
    monkeypatch.setenv("SMC_GYM_JIT", "off")

    def args(out: Path) -> dict:
        return {"env": "usv_formation_v0", "algo": "ppo", "timesteps": 1024, "seed": 2, "n_envs": 2, "out": str(out),
                "set": ["warm_start=null", "eval_episodes=1", "env_kwargs={duration: 0.5}", "train_scenarios=[usv_train]",
                        "policy_kwargs={net_arch: [8]}", "normalize=true", "n_steps=64", "batch_size=64", "n_epochs=1",
                        "chatter_coef=0.01", "action_coef=0.1"],
                "eval_freq": 256, "checkpoint_freq": 256, "progress": False, "vec": "native"}

    _, code = runner.train(args(tmp_path / "ref"), argv=["test"])
    assert code == 0
    _sigterm_after_checkpoint(monkeypatch, 256)
    _, code = runner.train(args(tmp_path / "run"), argv=["test"])
    monkeypatch.undo()
    monkeypatch.setenv("SMC_GYM_JIT", "off")
    assert code == 128 + signal.SIGTERM
    st = json.loads((ck.latest_checkpoint(tmp_path / "run") / "state.json").read_text())
    assert len(st["envs"]) == 4 and any(e["episode_seed"] is not None for e in st["envs"])
    _, code = runner.resume(tmp_path / "run", argv=["test"])
    assert code == 0
    assert json.loads((tmp_path / "run" / "run.json").read_text())["segments"][-1]["vec"] == "native"
    assert_same_training(tmp_path / "ref", tmp_path / "run")
