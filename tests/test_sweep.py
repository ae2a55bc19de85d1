"""Training sweeps (train/sweep.py), local backend: planning, checks, run, skip, resume."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from smc_gym.errors import ConfigError
from train import sweep as sw

RID = "smc_gym/CartPoleResidual-v0"
TINY = {"n_steps": 256, "batch_size": 128, "n_epochs": 1, "eval_episodes": 1}


def _write(tmp_path: Path, **kw) -> Path:
    spec = {"envs": [RID], "seeds": [0, 1], **kw}
    p = tmp_path / "SWEEP.yml"
    p.write_text(json.dumps(spec))  # JSON is YAML
    return p


def test_plan_is_deterministic_and_named_by_env_algo_seed_hash(tmp_path):
    p = _write(tmp_path, algos=["ppo", "sac"], grid={"learning_rate": [3e-4, 1e-5]}, set={"gamma": 0.98})
    a, b = sw.load_sweep(p), sw.load_sweep(p)
    assert a == b
    assert len(a.trials) == 2 * 2 * 2
    assert Path(a.out) == tmp_path / "sweeps" / "SWEEP"  # default: sweeps/<stem>, beside the file
    names = [t.name for t in a.trials]
    assert len(set(names)) == 8
    t = a.trials[0]
    assert t.name == f"CartPoleResidual-v0-ppo-s0-{sw.trial_hash(t.hp, t.flags)}"
    assert t.hp == {"gamma": 0.98, "learning_rate": 3e-4}
    assert len({sw.trial_hash(t.hp, t.flags) for t in a.trials}) == 2  # one per grid point
    # the trial's command line reads back as the same values through smc-train's own parser
    from train.cli import parse_args
    from train.config import apply_set

    args = parse_args(a.trials[1].argv())
    assert (args.env, args.algo, args.seed, args.out) == (RID, "ppo", 1, a.trials[1].run_dir)
    assert apply_set({}, args.set) == {"gamma": 0.98, "learning_rate": 3e-4}
    assert apply_set({}, parse_args(a.trials[2].argv()).set)["learning_rate"] == 1e-5
    for v in (1e-5, [64, 64], "tanh", True, {"a": 1.5}):
        assert apply_set({}, [f"k={json.dumps(v)}"]) == {"k": v}


@pytest.mark.parametrize("kw, match", [
    ({"bogus": 1}, "unknown keys"),
    ({"seeds": []}, "empty"),
    ({"seeds": [0, 0]}, "repeats"),
    ({"seeds": ["a"]}, "int"),
    ({"flags": {"seed": 3}}, "flags"),
    ({"set": {"gamma": 0.9}, "grid": {"gamma": [0.9]}}, "both"),
    ({"grid": {"gamma": 0.9}}, "non-empty list"),
    ({"timesteps": 0}, "timesteps"),
    ({"envs": ["nope/Nope-v0"]}, "not an smc_gym env id"),
    ({"flags": {"n_envs": 0}}, "n.envs|n_envs"),
])
def test_bad_sweep_files_are_refused(tmp_path, kw, match):
    with pytest.raises(ConfigError, match=match):
        sw.load_sweep(_write(tmp_path, **kw))


def test_cli_exit_codes(tmp_path, capsys):
    assert sw.main([str(_write(tmp_path, bogus=1))]) == 2
    assert "unknown keys" in capsys.readouterr().err
    assert sw.main([str(tmp_path / "missing.yml")]) == 2
    assert sw.main([str(_write(tmp_path)), "--address", "127.0.0.1:1"]) == 2  # --address needs --backend ray


def test_local_sweep_runs_skips_and_resumes_to_a_new_total(tmp_path):
    p = _write(tmp_path, seeds=[3], timesteps=512, set=TINY, flags={"n_envs": 2, "eval_freq": 0},
               out="out")
    sweep = sw.load_sweep(p)
    (t,) = sweep.trials
    rows = sw.run_sweep(sweep, log=lambda m: None)
    assert [r["status"] for r in rows] == ["done"]
    meta = json.loads((Path(t.run_dir) / "run.json").read_text())
    assert meta["argv"] == ["smc-train", *t.argv()] and meta["timesteps"] == 512
    assert (Path(t.run_dir) / "model.zip").exists() and (Path(t.run_dir) / "model.zip.json").exists()
    with open(tmp_path / "out" / "summary.csv") as f:
        (row,) = list(csv.DictReader(f))
    assert row["env"] == RID and row["seed"] == "3" and row["status"] == "done"
    assert float(row["return"]) == pytest.approx(meta["final_eval"]["return"], rel=1e-9)
    assert json.loads(row["hyperparameters"]) == TINY
    assert "| trial |" in (tmp_path / "out" / "summary.md").read_text()
    assert sw.trial_state(t) == "done"
    # the same sweep with a larger total: same folder (timesteps is not part of the hash), resumed
    p2 = _write(tmp_path, seeds=[3], timesteps=1024, set=TINY, flags={"n_envs": 2, "eval_freq": 0}, out="out")
    sweep2 = sw.load_sweep(p2)
    assert sweep2.trials[0].run_dir == t.run_dir and sw.trial_state(sweep2.trials[0]) == "unfinished"
    rows = sw.run_sweep(sweep2, log=lambda m: None)
    assert [r["status"] for r in rows] == ["done"]
    meta = json.loads((Path(t.run_dir) / "run.json").read_text())
    assert meta["timesteps"] == 1024 and meta["resumes"][-1]["from_timesteps"] == 512


def test_a_trial_that_fails_is_reported_and_the_others_run(tmp_path):
    p = _write(tmp_path, seeds=[0], set={"no_such_hyperparameter": 1}, out="out")
    rows = sw.run_sweep(sw.load_sweep(p), log=lambda m: None)
    assert rows[0]["status"].startswith("failed: ConfigError"), rows


@pytest.mark.slow
def test_killed_sweep_driver_is_resumed_by_rerunning_it(tmp_path, request):
    if "slow" not in (request.config.getoption("-m") or ""):
        pytest.skip("CI runs the Ray sweep whose trial worker is killed and resumed (tests/test_ray.py) and the "
                    "local sweep's resume to a new total; this local killed-driver case: run with -m slow")
    import os
    import signal
    import subprocess
    import sys
    import time

    from train import checkpoint as ck

    root = Path(__file__).resolve().parents[1]
    p = _write(tmp_path, seeds=[4], timesteps=1536, set=TINY, flags={"n_envs": 2, "eval_freq": 0, "checkpoint_freq": 512},
               out="out")
    (t,) = sw.load_sweep(p).trials
    proc = subprocess.Popen([sys.executable, "-m", "train.sweep", str(p)], cwd=root, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    t0 = time.monotonic()
    try:
        while True:
            d = ck.latest_checkpoint(t.run_dir)
            if d is not None and json.loads((d / "state.json").read_text())["num_timesteps"] > 0:
                break
            assert proc.poll() is None, proc.stderr.read()[-2000:]
            assert time.monotonic() - t0 < 180, "no checkpoint in time"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert sw.trial_state(t) == "unfinished"
    assert sw.main([str(p)]) == 0  # the same command again: the trial resumes from its checkpoint
    meta = json.loads((Path(t.run_dir) / "run.json").read_text())
    assert meta["status"] == "done" and meta["timesteps"] == 1536
    assert meta["resumes"][-1]["from_timesteps"] > 0
