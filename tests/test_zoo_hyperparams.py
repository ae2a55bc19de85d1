"""rl-baselines3-zoo reads ``train/hyperparams/<algo>.yml`` as it is; smc-train's own keys live
beside it in ``<algo>.smc.yml`` (train/config.py), and smc-train's TensorBoard logs.

The layout tests need neither rl_zoo3 nor tensorboard; the zoo runs skip without rl_zoo3
(``pip install -e ".[zoo]"``), the TensorBoard test without tensorboard (``.[tb]``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import yaml

from smc_gym.errors import ConfigError
from smc_gym.yamlio import load_yaml_file
from train.config import ALGOS, HYPERPARAMS_DIR, SMC_KEYS, SMC_SUFFIX, ZOO_RUN_KEYS, resolve_config
from train.validate import algo_keywords

RESIDUAL_IDS = ["smc_gym/CartPoleResidual-v0", "smc_gym/QTRAttitudeResidual-v0",
                "smc_gym/QuanserHover3DOFResidual-v0", "smc_gym/USVFormationResidual-v0"]
# tiny runs: one PPO update of 128 steps; SAC/TD3 learn from step 64 (the files' other keys are kept)
PPO_TINY = ["n_envs:1", "n_steps:128", "batch_size:64", "n_epochs:1"]
OFF_TINY = ["learning_starts:64", "batch_size:32", "buffer_size:1000"]
ZOO_RUNS = [("ppo", eid, PPO_TINY, 256) for eid in RESIDUAL_IDS] + [
    ("sac", "smc_gym/CartPoleResidual-v0", OFF_TINY, 128), ("td3", "smc_gym/CartPoleResidual-v0", OFF_TINY, 128)]


def _zoo_file(algo: str) -> dict:
    path = HYPERPARAMS_DIR / f"{algo}.yml"
    data = yaml.safe_load(path.read_text())  # the zoo's own reader
    assert data == load_yaml_file(path)  # smc-train's reader sees the same values
    return data


@pytest.mark.parametrize("algo", ALGOS)
def test_zoo_files_hold_only_keys_the_zoo_takes(algo):
    """Every entry of <algo>.yml is one the zoo can build: its keys are run keys the zoo pops
    (n_timesteps, n_envs, policy, normalize, env_kwargs, noise_*) or keywords of the SB3
    constructor; ``policy`` and ``n_timesteps`` are there (the zoo requires both); values the zoo
    would evaluate or parse are plain (numbers, no strings of Python)."""
    allowed = ZOO_RUN_KEYS | algo_keywords(algo)
    for env_id, entry in _zoo_file(algo).items():
        assert isinstance(entry, dict), env_id
        extra = set(entry) - allowed
        assert not extra, f"{algo}.yml {env_id}: rl_zoo3 would pass {sorted(extra)} to the constructor"
        assert entry["policy"] == "MlpPolicy" and entry["n_timesteps"] > 0, env_id
        for key in ("learning_rate", "clip_range"):  # the zoo takes a number or "lin_<x>"
            assert isinstance(entry.get(key, 0.0), (int, float)), (env_id, key)
        pk = entry.get("policy_kwargs", {})
        assert isinstance(pk, dict) and "activation_fn" not in pk, env_id  # a name is smc-train's only
        assert isinstance(entry.get("normalize", False), (bool, dict)), env_id


@pytest.mark.parametrize("algo", ALGOS)
def test_smc_files_hold_smc_train_keys_for_listed_ids(algo):
    """<algo>.smc.yml holds smc-train's own keys only, for ids that <algo>.yml lists (so the
    validation of every shipped entry, tests/test_train_inputs.py, reaches them), and the shipped
    split moved the recipe there (the warm start of each PPO residual entry)."""
    own = load_yaml_file(HYPERPARAMS_DIR / f"{algo}{SMC_SUFFIX}")
    zoo = _zoo_file(algo)
    assert own and set(own) <= set(zoo)
    for env_id, entry in own.items():
        assert set(entry) <= SMC_KEYS, (env_id, set(entry) - SMC_KEYS)
        assert not set(entry) & set(zoo[env_id]), env_id  # disjoint: the merge order cannot matter
    if algo == "ppo":
        for eid in ("smc_gym/CartPoleResidual-v0", "smc_gym/QTRAttitudeResidual-v0",
                    "smc_gym/QuanserHover3DOFResidual-v0", "usv_formation_v0"):
            assert resolve_config(eid, "ppo")["warm_start"]["expert"] in ("pd", "usv_pd"), eid


def test_resolve_config_merges_both_files_and_refuses_misplaced_keys(tmp_path):
    """smc-train reads <algo>.yml then <algo>.smc.yml (each with its own default fallback); a
    folder of zoo files alone works; a key in the wrong file is refused with the file to move it to."""
    eid = "smc_gym/CartPoleResidual-v0"
    cfg = resolve_config(eid, "ppo")
    assert cfg["learning_rate"] == pytest.approx(3e-5) and cfg["train_scenarios"][0] == "cartpole_paper_case1_train"
    assert cfg["eval_env_kwargs"] == {"duration": 10.0} and cfg["env_kwargs"] == {"duration": 7.0}
    (tmp_path / "ppo.yml").write_text("default: {n_timesteps: 100, policy: MlpPolicy, n_steps: 64}\n")
    alone = resolve_config(eid, "ppo", hyperparams_dir=tmp_path)
    assert alone["n_steps"] == 64 and alone["train_scenarios"] is None and alone["chatter_coef"] == 0.0
    (tmp_path / "ppo.smc.yml").write_text(f"{eid}: {{chatter_coef: 0.5}}\ndefault: {{eval_episodes: 3}}\n")
    both = resolve_config(eid, "ppo", hyperparams_dir=tmp_path)
    assert (both["n_steps"], both["chatter_coef"], both["eval_episodes"]) == (64, 0.5, 10)
    assert resolve_config("smc_gym/CartPole-v0", "ppo", hyperparams_dir=tmp_path)["eval_episodes"] == 3
    (tmp_path / "ppo.smc.yml").write_text(f"{eid}: {{gamma: 0.9}}\n")
    with pytest.raises(ConfigError, match=r"ppo.smc.yml: key 'gamma' does not belong.*move it to ppo.yml"):
        resolve_config(eid, "ppo", hyperparams_dir=tmp_path)
    (tmp_path / "ppo.smc.yml").unlink()
    (tmp_path / "ppo.yml").write_text(f"{eid}: {{n_timesteps: 100, warm_start: null, eval_env_kwargs: {{}}}}\n")
    with pytest.raises(ConfigError, match=r"ppo.yml: key 'eval_env_kwargs'.*rl_zoo3 would pass it to the PPO"
                                          r".*move it to ppo.smc.yml.*'warm_start'"):
        resolve_config(eid, "ppo", hyperparams_dir=tmp_path)
    (tmp_path / "ppo.yml").write_text(f"{eid}: [1, 2]\n")
    with pytest.raises(ConfigError, match="must be a mapping"):
        resolve_config(eid, "ppo", hyperparams_dir=tmp_path)


# --------------------------------------------------------------------------- rl_zoo3 runs
# One subprocess runs each command as `python -m rl_zoo3.train ARGV` does (runpy, __main__), so
# the imports (~3 s CPU: optuna, torch._dynamo) are paid once; each outcome is recorded apart.
_DRIVER = """
import json, runpy, sys, traceback
runs, result, out = json.loads(sys.argv[1]), sys.argv[2], {}
for name, argv in runs:
    sys.argv = ["rl_zoo3.train", *argv]
    try:
        runpy.run_module("rl_zoo3.train", run_name="__main__", alter_sys=True)
        out[name] = "ok"
    except SystemExit as exc:
        out[name] = "ok" if exc.code in (0, None) else f"exit {exc.code}"
    except BaseException:
        out[name] = traceback.format_exc()
with open(result, "w") as f:
    json.dump(out, f)
"""


@pytest.fixture(scope="module")
def zoo_runs(tmp_path_factory):
    pytest.importorskip("rl_zoo3")
    logs = tmp_path_factory.mktemp("zoo")
    runs = [(f"{algo}:{eid}", ["--algo", algo, "--env", eid, "--gym-packages", "smc_gym",
                               "-conf", str(HYPERPARAMS_DIR / f"{algo}.yml"), "-n", str(n), "--eval-freq", "-1",
                               "-f", str(logs), "--seed", "0", "--num-threads", "1", "-params", *tiny])
            for algo, eid, tiny, n in ZOO_RUNS]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    result = logs / "results.json"
    proc = subprocess.run([sys.executable, "-c", _DRIVER, json.dumps(runs), str(result)], cwd=logs, env=env,
                          capture_output=True, text=True, timeout=300)
    assert result.is_file(), proc.stderr[-3000:]
    return logs, json.loads(result.read_text())


@pytest.mark.parametrize(("algo", "env_id", "tiny", "n"), ZOO_RUNS, ids=[f"{a}-{e}" for a, e, _, _ in ZOO_RUNS])
def test_rl_zoo3_trains_with_the_shipped_file(zoo_runs, algo, env_id, tiny, n):
    """``python -m rl_zoo3.train --algo A --env ID --gym-packages smc_gym -conf
    train/hyperparams/A.yml`` exits cleanly and saves a model trained with the file's values."""
    from stable_baselines3 import PPO, SAC, TD3

    logs, results = zoo_runs
    assert results[f"{algo}:{env_id}"] == "ok", results[f"{algo}:{env_id}"]
    name = env_id.replace("/", "-")
    zips = sorted((logs / algo).glob(f"{name}_*/{name}.zip"))
    assert len(zips) == 1, zips
    model = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo].load(zips[0], device="cpu")
    entry = _zoo_file(algo)[env_id]
    assert model.num_timesteps >= n and model.gamma == entry["gamma"]
    assert model.lr_schedule(1.0) == pytest.approx(entry["learning_rate"])  # the file's value reached SB3
    assert model.policy_kwargs["net_arch"] == entry["policy_kwargs"]["net_arch"]
    if algo == "ppo":
        assert model.n_steps == 128  # the -params override
    normalized = (zips[0].parent / name / "vecnormalize.pkl").is_file()
    assert normalized == bool(entry.get("normalize")), "normalize of the entry not applied"


# --------------------------------------------------------------------------- TensorBoard
def test_smc_train_writes_tensorboard_logs(tmp_path):
    """With tensorboard installed (``.[tb]``) an smc-train run logs to RUN/tb, which
    ``tensorboard --logdir RUN/tb`` opens: the event file holds SB3's training scalars."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from train import cli

    out = tmp_path / "run"
    argv = ["--env", "smc_gym/CartPoleResidual-v0", "--timesteps", "256", "--seed", "0", "--n-envs", "1",
            "--set", "n_steps=128", "--set", "batch_size=64", "--set", "n_epochs=1", "--set", "warm_start=null",
            "--set", "eval_episodes=1", "--set", "env_kwargs={duration: 1.0}", "--eval-freq", "0", "--checkpoint-freq", "0",
            "--no-progress", "--out", str(out)]
    assert cli.main(argv) == 0
    events = sorted((out / "tb").rglob("events.out.tfevents.*"))
    assert events, sorted(p.name for p in out.iterdir())
    acc = EventAccumulator(str(events[0].parent))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    assert "train/learning_rate" in tags and "time/fps" in tags, tags
    assert acc.Scalars("train/learning_rate")[-1].value == pytest.approx(3e-5)
