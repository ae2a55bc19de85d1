"""smc-train refuses nonsense flags and hyperparameters BEFORE training (exit 2, one line
``smc-train: error: ...`` naming the flag/key, no run folder), and ``train.make_env`` rebuilds
a run folder's env so that the run's model acts on its observations."""

import json

import numpy as np
import pytest
import yaml

import smc_gym  # noqa: F401
from smc_gym.errors import ConfigError
from train import cli, runner, validate
from train.config import HYPERPARAMS_DIR, resolve_config

RID = "smc_gym/CartPoleResidual-v0"


def _cheap(out, algo="ppo"):
    """Flags of a tiny run (so that, without validation, a case trains for seconds, not hours)."""
    sets = ["eval_episodes=1", "eval_env_kwargs={duration: 0.5}", "env_kwargs={duration: 0.5}"]
    if algo == "ppo":
        sets += ["n_steps=64", "batch_size=32", "n_epochs=1", "warm_start=null"]
    else:
        sets += ["learning_starts=0", "batch_size=32", "buffer_size=1000"]
    argv = ["--env", RID, "--algo", algo, "--timesteps", "64", "--n-envs", "1", "--eval-freq", "0",
            "--checkpoint-freq", "0", "--no-progress", "--out", str(out)]
    for s in sets:
        argv += ["--set", s]
    return argv


# (extra argv, words the one-line error must contain); later flags/--set win over _cheap's
CASES = [
    (["--timesteps", "-5"], ["--timesteps", "-5", ">= 1"]),
    (["--timesteps", "0"], ["--timesteps", ">= 1"]),
    (["--n-envs", "0"], ["--n-envs", ">= 1"]),
    (["--n-envs", "-2"], ["--n-envs", ">= 1"]),
    (["--env", "CartPole-v1"], ["--env", "CartPole-v1", "smc_gym/CartPoleResidual-v0"]),
    (["--eval-freq", "-1"], ["--eval-freq", ">= 0"]),
    (["--checkpoint-freq", "-100"], ["--checkpoint-freq", ">= 0"]),
    (["--threads", "0"], ["--threads", ">= 1"]),
    (["--seed", "-1"], ["--seed", ">= 0"]),
    (["--seed", str(2**32)], ["--seed", "4294967295"]),  # numpy's seeding (SB3 set_random_seed) limit
    (["--base", "cartpole/nope"], ["--base 'cartpole/nope'", "cartpole/gftsmc"]),
    (["--base", "qtr/lfntsm_eso"], ["--base 'qtr/lfntsm_eso'", "cartpole/gftsmc"]),  # another plant's
    # hyperparameters of the algorithm (checked against PPO.__init__ and by type/range)
    (["--set", "n_stepz=64"], ["n_stepz", "did you mean 'n_steps'", "allowed"]),
    (["--set", "n_steps=-3"], ["n_steps=-3", "integer >= 1"]),
    (["--set", "learning_rate=abc"], ["learning_rate='abc'", "number > 0"]),
    (["--set", "learning_rate=0"], ["learning_rate=0", "number > 0"]),
    (["--set", "batch_size=1.5"], ["batch_size=1.5", "integer >= 1"]),
    (["--set", "batch_size=1"], ["batch_size", "> 1"]),
    (["--set", "n_epochs=0"], ["n_epochs=0", "integer >= 1"]),
    (["--set", "gamma=1.5"], ["gamma=1.5", "(0, 1]"]),
    (["--set", "gae_lambda=0"], ["gae_lambda=0", "(0, 1]"]),
    (["--set", "clip_range=-0.2"], ["clip_range=-0.2", "> 0"]),
    (["--set", "ent_coef=-0.1"], ["ent_coef=-0.1", ">= 0"]),
    (["--set", "normalize_advantage=maybe"], ["normalize_advantage", "true or false"]),
    (["--set", "seed=3"], ["'seed'", "--seed"]),
    (["--set", "device=cuda"], ["'device'", "CPU"]),
    (["--set", "policy=LstmPolicy"], ["policy='LstmPolicy'", "MlpPolicy"]),
    (["--set", "policy=CnnPolicy"], ["policy='CnnPolicy'", "vector"]),
    (["--set", "policy_kwargs.net_arch=[0, 64]"], ["policy_kwargs.net_arch", "layer sizes"]),
    (["--set", "policy_kwargs.activation_fn=swish"], ["policy_kwargs.activation_fn", "tanh"]),
    (["--set", "policy_kwargs.log_std=-1"], ["policy_kwargs.log_std", "did you mean 'log_std_init'"]),
    # the project's run keys
    (["--set", "obs_indicez=[0, 1]"], ["obs_indicez", "did you mean 'obs_indices'"]),
    (["--set", "obs_indices=[0, 99]"], ["obs_indices", "out of range"]),
    (["--set", "obs_indices=[]"], ["obs_indices", "non-empty list"]),
    (["--set", "train_scenarios=[nope]"], ["train_scenarios", "nope", "cartpole_paper_case1_train"]),
    (["--set", "eval_scenarios=[nope]"], ["eval_scenarios", "nope"]),
    (["--set", "env_kwargs.foo=1"], ["env_kwargs", "foo", "allowed"]),
    (["--set", "eval_env_kwargs={duration: -1}"], ["evaluation env", "duration"]),
    (["--set", "train_variants={inertia_scale: 1.0}"], ["train_variants", "list"]),
    (["--set", "select_by=median"], ["select_by='median'", "log_iae"]),
    (["--set", "eval_episodes=0"], ["eval_episodes=0", ">= 1"]),
    (["--set", "eval_episodes=5", "--set", "eval_seeds=[900, 903]"], ["eval_episodes=5", "3 seeds"]),
    (["--set", "train_seed_range=[5, 2]"], ["train_seed_range", "low < high"]),
    (["--set", "eval_seeds=[-3, 10]"], ["eval_seeds", "0 <= low"]),
    (["--set", "chatter_coef=-1"], ["chatter_coef=-1", ">= 0"]),
    (["--set", "abs_error_scale=0"], ["abs_error_scale=0", "> 0"]),
    (["--set", "rescale_action=maybe"], ["rescale_action", "true or false"]),
    (["--set", "base_action_in_obs=2"], ["base_action_in_obs", "true or false"]),
    (["--set", "max_wall_time_s=-1"], ["max_wall_time_s", "> 0"]),
    (["--set", "normalize={gamma: 0.9}"], ["normalize.gamma", "VecNormalize"]),
    (["--set", "noise_type=normal"], ["noise_type", "td3"]),
    (["--set", "warm_start={expert: magic, y: [0], r: [2], kp: 30}"], ["warm_start.expert", "pd"]),
    (["--set", "warm_start={expert: pd, y: [42], r: [2], kp: 30, steps: 10, epochs: 1}"], ["warm_start.y", "size 6"]),
    (["--set", "warm_start={expert: pd, y: [0], r: [2], kp: 30, stepz: 10}"], ["warm_start.stepz", "'steps'"]),
    (["--set", "warm_start={expert: pd, y: [0], r: [2], kp: 30, steps: 0}"], ["warm_start.steps=0", ">= 1"]),
    (["--set", "warm_start={expert: pd, r: [2], kp: 30, steps: 10}"], ["warm_start", "'y'"]),
    # off-policy algorithms: their own constructors
    (["--algo", "sac", "--set", "n_epochs=3"], ["n_epochs", "sac", "SAC"]),
    (["--algo", "sac", "--set", "buffer_size=0"], ["buffer_size=0", ">= 1"]),
    (["--algo", "sac", "--set", "train_freq=0"], ["train_freq=0", "'episode'"]),
    (["--algo", "sac", "--set", "tau=2"], ["tau=2", "(0, 1]"]),
    (["--algo", "sac", "--set", "ent_coef=-1"], ["ent_coef=-1", "'auto'"]),
    (["--algo", "sac", "--set", "gradient_steps=0"], ["gradient_steps=0", "-1"]),
    (["--algo", "td3", "--set", "policy_delay=0"], ["policy_delay=0", ">= 1"]),
    (["--algo", "td3", "--set", "noise_type=uniform"], ["noise_type='uniform'", "normal"]),
    (["--algo", "td3", "--set", "action_noise=0.1"], ["'action_noise'", "noise_type"]),
]
REFUSED = [c for c in CASES if c[1] is not None]


@pytest.mark.parametrize("extra,words", REFUSED, ids=[" ".join(c[0]) for c in REFUSED])
def test_nonsense_refused_before_training(tmp_path, capsys, extra, words):
    """exit 2, one stderr line ``smc-train: error: ...`` naming the flag/key and what is allowed,
    no run folder (nothing was built or trained)."""
    out = tmp_path / "run"
    algo = extra[extra.index("--algo") + 1] if "--algo" in extra else "ppo"
    code = cli.main(_cheap(out, algo) + extra)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("smc-train: error: "), err
    for w in words:
        assert w in err[0], (w, err[0])
    assert not out.exists()


@pytest.mark.parametrize("key,value,words", [
    ("n_timesteps", -5, ["n_timesteps=-5", ">= 1"]),
    ("n_timesteps", 0.5, ["n_timesteps=0.5", "integer"]),
    ("n_envs", 0, ["n_envs=0", ">= 1"]),
    ("n_steps", True, ["n_steps=True", "integer"]),
    ("learning_rate", "lin_3e-4", ["learning_rate='lin_3e-4'", "number > 0"]),
    ("policy_kwargs", "dict(net_arch=[64])", ["policy_kwargs", "mapping"]),
    ("policy_kwargs", {"use_sde": True}, ["policy_kwargs.use_sde", "top-level"]),
])
def test_config_values_refused(key, value, words):
    """Config values the CLI cannot reach with --timesteps/--n-envs (a --config file, the yml)."""
    cfg = resolve_config(RID, "ppo")
    cfg[key] = value
    with pytest.raises(ConfigError) as exc:
        validate.check_config(cfg, "ppo", runner.resolve_env(RID, None))
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))


def test_config_file_keys_checked(tmp_path, capsys):
    """A --config file's keys go through the same checks (here a typo in the env's entry)."""
    extra = tmp_path / "extra.yml"
    extra.write_text(yaml.safe_dump({RID: {"n_stepz": 64}}))
    out = tmp_path / "run"
    assert cli.main(_cheap(out) + ["--config", str(extra)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'n_stepz'" in err[0] and "did you mean 'n_steps'" in err[0]
    assert not out.exists()


def test_library_train_refuses_too(tmp_path):
    """runner.train (the library entry point) runs the same checks before making the folder."""
    out = tmp_path / "run"
    with pytest.raises(ConfigError, match="n_steps=-3"):
        runner.train({"env": RID, "algo": "ppo", "seed": 0, "out": str(out), "set": ["n_steps=-3"]}, argv=["test"])
    with pytest.raises(ConfigError, match="--n-envs"):
        runner.train({"env": RID, "algo": "ppo", "seed": 0, "out": str(out), "n_envs": 0}, argv=["test"])
    assert not out.exists()


def test_resume_flags_checked(tmp_path, capsys):
    """``--resume RUN --timesteps -1`` is refused before the run folder is even read."""
    code = cli.main(["--resume", str(tmp_path / "missing"), "--timesteps", "-1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--timesteps" in err[0]


def test_every_shipped_config_passes_validation():
    """The shipped train/hyperparams/*.yml entries (and the zoo-style numeric strings they may
    hold) are all accepted, envs included."""
    for algo in ("ppo", "sac", "td3"):
        for env_id in yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text()):
            eid = "smc_gym/CartPole-v0" if env_id == "default" else env_id
            spec = runner.resolve_env(eid, None)
            cfg = resolve_config(eid if spec["kind"] == "multiagent" else spec["env_id"], algo)
            if not cfg.get("train_scenarios"):
                cfg["train_scenarios"] = runner.default_train_scenarios(runner.plant_of(spec["env_id"]))
            validate.check_run({"env": eid, "algo": algo, "seed": 0}, spec, cfg)
    validate.check_config(dict(resolve_config(RID, "ppo"), learning_rate="3e-4"), "ppo")  # YAML 1.1 string
    validate.check_config(dict(resolve_config(RID, "sac"), ent_coef="auto_0.1", train_freq=[1, "episode"]), "sac")


def test_make_env_round_trip(tmp_path):
    """A tiny real run (512 steps); train.make_env(RUN) rebuilds its env: PPO.load(model.zip)
    predicts on its observations, the observation is the one training saw (obs_indices of the
    config, u_base appended), the residual base is the run's, the run's final evaluation is reproduced with
    the saved observation statistics, and training=True gives the
    training sub-env (seeds from train_seed_range, shaped reward)."""
    from stable_baselines3 import PPO

    import train

    out = tmp_path / "run"
    argv = ["--env", RID, "--timesteps", "512", "--seed", "2", "--n-envs", "1", "--base", "cartpole/gftsmc",
            "--set", "n_steps=256", "--set", "batch_size=64", "--set", "n_epochs=1", "--set", "warm_start=null",
            "--set", "eval_episodes=1", "--set", "env_kwargs={duration: 1.0}", "--set", "obs_indices=[0, 1, 4, 6]", "--set", "normalize=true",
            "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress", "--out", str(out)]
    assert cli.main(argv) == 0
    env = train.make_env(out)
    model = PPO.load(out / "model.zip", device="cpu")
    assert env.observation_space == model.observation_space and env.action_space == model.action_space
    assert isinstance(env, runner.ObsSelect) and env.indices.tolist() == [0, 1, 4, 6]
    w = env
    while not hasattr(w, "base_policy"):  # the residual wrapper, with the run's --base
        w = w.env
    assert w.base_policy.name == "cartpole/gftsmc" and w.base_action_in_obs
    norm = train.obs_normalizer(out)  # the run's VecNormalize statistics (normalize: true)
    obs, _ = env.reset(seed=900)
    a, _ = model.predict(norm(obs), deterministic=True)
    assert a.shape == (1,) and np.all(np.abs(a) <= 1)
    obs, r, *_ = env.step(a)
    assert obs.shape == (4,) and np.isfinite(r)
    # the round trip reproduces the run's own final evaluation (episode seed 900) exactly
    meta = json.loads((out / "run.json").read_text())
    ep = meta["final_eval"]["episodes"][0]
    m = runner.episode_metrics(train.make_env(out, scenario=ep["scenario"]),
                               lambda o: model.predict(norm(o), deterministic=True)[0], ep["seed"])
    assert (m["return"], m["iae"], m["steps"]) == (ep["return"], ep["iae"], ep["steps"])
    # the same observations as the run's own evaluator env (same builder, same config)
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert meta["spec"]["base"] == "cartpole/gftsmc"
    ev = runner.Evaluator(meta["spec"], cfg).envs[cfg["train_scenarios"][0]]
    o1, _ = train.make_env(out).reset(seed=905)
    o2, _ = ev.reset(seed=905)
    np.testing.assert_array_equal(o1, o2)
    assert train.make_env(out).unwrapped.duration == pytest.approx(10.0)  # eval_env_kwargs of the config
    assert train.make_env(out, env_kwargs={"duration": 2.0}).unwrapped.duration == pytest.approx(2.0)
    # the training sub-env: episode seeds from train_seed_range, reward shaping on, same spaces
    tr = train.make_env(out, training=True)
    _, info = tr.reset(seed=0)
    assert 0 <= info["episode_seed"] < 900 and tr.observation_space == model.observation_space
    tr.step(model.predict(tr.reset()[0], deterministic=True)[0])
    with pytest.raises(ConfigError, match="not a run folder"):
        train.make_env(tmp_path / "nowhere")
    with pytest.raises(ConfigError, match="scenario must be None"):
        train.make_env(out, training=True, scenario="cartpole_paper_case1")


def test_run_config_is_typed_over_every_run_key():
    """train.run_config.RunConfig has one field per run key; an absent key takes the default
    smc-train has always used for it, a key given as null stays None; a mapping is read at the
    boundary, never written back (config.yml keeps the resolved mapping)."""
    import dataclasses

    from train.config import RUN_KEYS, split_config
    from train.run_config import RunConfig

    assert {f.name for f in dataclasses.fields(RunConfig)} == set(RUN_KEYS)
    empty = RunConfig.of({})
    assert (empty.rescale_action, empty.base_action_in_obs, empty.policy, empty.noise_std) == (True, True, "MlpPolicy", 0.1)
    assert RunConfig.of({"rescale_action": None}).rescale_action is None
    cfg = resolve_config(RID, "ppo", overrides=["chatter_coef=0.25", "train_variants=[{duration: 1.0}]"])
    run = RunConfig.of(cfg)  # the algorithm keywords are left out
    assert run == RunConfig.of(split_config(cfg)[0]) and run.chatter_coef == 0.25
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.chatter_coef = 1.0  # type: ignore[misc]
    before = json.dumps(cfg, sort_keys=True)
    members = runner.train_mixture(cfg)
    assert all(isinstance(r, RunConfig) for _, r in members) and members[0][1].env_kwargs["duration"] == 1.0
    assert json.dumps(cfg, sort_keys=True) == before  # the mapping is never written to
