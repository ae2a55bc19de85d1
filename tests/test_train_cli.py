"""smc-train: config resolution, CLI parsing, seed protocol, and an end-to-end smoke run."""

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import smc_gym  # noqa: F401
from smc_gym.errors import ConfigError
from train import cli, runner
from train.config import RUN_KEYS, apply_set, resolve_config, split_config

ROOT = Path(__file__).resolve().parents[1]
RID = "smc_gym/CartPoleResidual-v0"


def test_config_entry_default_and_overrides(tmp_path):
    cfg = resolve_config(RID, "ppo")
    assert cfg["train_scenarios"] == ["cartpole_paper_case1_train", "cartpole_paper_case2_train"]
    assert cfg["obs_indices"] == [0, 1, 4, 5, 6, 7] and cfg["env_kwargs"] == {"duration": 7.0}
    dflt = resolve_config("smc_gym/NoSuchEntry-v0", "ppo")
    assert dflt["n_steps"] == 256 and dflt["train_scenarios"] is None
    extra = tmp_path / "extra.yml"
    extra.write_text(yaml.safe_dump({RID: {"n_steps": 64, "policy_kwargs": {"net_arch": [8]}}}))
    cfg2 = resolve_config(RID, "ppo", extra, ["learning_rate=1e-3", "policy_kwargs.log_std_init=-2", "gamma=0.995"])
    assert cfg2["n_steps"] == 64
    assert cfg2["policy_kwargs"] == {"net_arch": [8], "log_std_init": -2}  # nested merge, then --set
    assert cfg2["learning_rate"] == pytest.approx(1e-3) and isinstance(cfg2["learning_rate"], float)
    assert cfg2["gamma"] == 0.995
    run, algo = split_config(cfg2)
    assert set(run) <= RUN_KEYS and "n_steps" in algo and "train_scenarios" in run
    flat = tmp_path / "flat.yml"
    flat.write_text("n_epochs: 3\n")
    assert resolve_config(RID, "ppo", flat)["n_epochs"] == 3


def test_config_errors():
    with pytest.raises(ConfigError, match="unknown algorithm"):
        resolve_config(RID, "dqn")
    with pytest.raises(ConfigError, match="key=value"):
        apply_set({}, ["nonsense"])
    with pytest.raises(ConfigError, match="unknown env id"):
        runner.resolve_env("smc_gym/Nope-v0", None)


def test_cli_every_field_documented_and_parsed():
    helptext = cli.build_parser().format_help()
    docs = cli._field_docs(cli.TrainArgs)
    for name in ("env", "base", "algo", "timesteps", "seed", "config", "set", "out", "n_envs", "vec",
                 "eval_freq", "checkpoint_freq", "resume"):
        assert docs.get(name), name
        assert "--" + name.replace("_", "-") in helptext
    a = cli.parse_args(["--env", RID, "--algo", "sac", "--timesteps", "100", "--set", "a=1", "--set", "b=2", "--n-envs", "3"])
    assert (a.algo, a.timesteps, a.set, a.n_envs, a.vec) == ("sac", 100, ["a=1", "b=2"], 3, None)
    assert cli.parse_args(["--resume", "somewhere"]).resume == "somewhere"
    with pytest.raises(SystemExit):
        cli.parse_args([])


def test_env_resolution_kinds():
    assert runner.resolve_env(RID, None)["base"] == "cartpole/ftsmc_sta"
    assert runner.resolve_env(RID, "cartpole/gftsmc")["base"] == "cartpole/gftsmc"
    assert runner.resolve_env("smc_gym/CartPole-v0", None)["kind"] == "rl"
    r = runner.resolve_env("smc_gym/CartPole-v0", "cartpole/tsmc")
    assert r["kind"] == "residual" and r["env_id"] == RID and r["scale"] == [5.0]
    assert runner.resolve_env("usv_formation_v0", None)["kind"] == "multiagent"


def test_training_seeds_come_from_train_range_and_scenarios_mix():
    cfg = resolve_config(RID, "ppo")
    run, _ = split_config(cfg)
    env = runner.train_env_fn(runner.resolve_env(RID, None), run, rank=0, seed=0, in_subprocess=False)()
    seeds, scen = [], []
    for i in range(40):
        _, info = env.reset(seed=0 if i == 0 else None)
        seeds.append(info["episode_seed"])
        scen.append(info["scenario_index"])
    lo, hi = cfg["train_seed_range"]
    assert all(lo <= s < hi for s in seeds) and hi <= 900
    plan = runner.eval_plan(run)
    assert all(900 <= s < 1000 for _, s in plan)  # evaluation seeds disjoint from training seeds
    assert not set(seeds) & {s for _, s in plan}
    assert set(scen) == {0, 1}
    assert env.observation_space.shape == (6,)  # obs_indices applied
    # the same run seed gives the same episode seeds (reproducible)
    env2 = runner.train_env_fn(runner.resolve_env(RID, None), run, rank=0, seed=0, in_subprocess=False)()
    seeds2 = [env2.reset(seed=0 if i == 0 else None)[1]["episode_seed"] for i in range(40)]
    assert seeds2 == seeds


def test_training_reward_terms():
    plain = gym.make(RID, scenario="cartpole_paper_case1")
    shaped = runner.TerminationPenalty(
        runner.AbsErrorPenalty(runner.ChatterPenalty(gym.make(RID, scenario="cartpole_paper_case1"), coef=2.0), 1.0, 0.1), 7.0
    )
    plain.reset(seed=0)
    shaped.reset(seed=0)
    u_prev = None
    for k, a in enumerate((0.0, 1.0, -1.0)):
        _, r0, *_, i0 = plain.step(np.array([a], np.float32))
        _, r1, *_, i1 = shaped.step(np.array([a], np.float32))
        np.testing.assert_array_equal(i0["control"], i1["control"])  # shaping never changes the dynamics
        e = abs(i0["state"][0] - i0["reference"][0])
        chatter = 0.0 if u_prev is None else 2.0 * abs(i0["control"][0] - u_prev) / 50.0
        assert r0 - r1 == pytest.approx(chatter + 0.01 * e / 0.1, rel=1e-9, abs=1e-12), k
        u_prev = i0["control"][0]
    assert chatter > 2.0 * 9.0 / 50.0  # the last step swung the residual from +5 N to -5 N


def test_cli_smoke_run_writes_loadable_run_folder(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "train", "--env", RID, "--algo", "ppo", "--timesteps", "2048", "--seed", "3",
           "--n-envs", "2", "--set", "n_steps=512", "--set", "batch_size=128", "--set", "eval_episodes=2",
           "--eval-freq", "1024", "--checkpoint-freq", "1024", "--out", str(out), "--no-progress"]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr[-3000:]
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "done" and meta["timesteps"] >= 2048
    assert meta["command"].startswith("smc-train --env") and meta["seed"] == 3
    assert meta["package_version"] == smc_gym.__version__ and "commit" in meta["git"]
    assert meta["wall_time_s"] > 0 and meta["segments"][0]["steps_per_s"] > 0
    assert meta["seeds"]["train_seed_range"] == [0, 900]
    fe = meta["final_eval"]
    assert np.isfinite(fe["iae"]) and np.isfinite(fe["ci"]) and len(fe["episodes"]) == 2
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["n_steps"] == 512 and cfg["n_timesteps"] == 2048
    evals = json.loads((out / "evaluations.json").read_text())
    # the starting policy is evaluated too (a warm start may be the best model), then every 1024 steps
    assert [e["timesteps"] for e in evals][:2] == [0, 1024] and all(np.isfinite(e["return"]) for e in evals)
    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip", device="cpu")
    env = runner.make_single_env(meta["spec"], "cartpole_paper_case1", cfg, training=False)
    obs, _ = env.reset(seed=900)
    a, _ = model.predict(obs, deterministic=True)
    assert a.shape == (1,) and np.all(np.abs(a) <= 1)
    # exporting it gives a shipped-policy folder the loader accepts
    dest = runner.export_policy(out, tmp_path / "ship" / "cartpole_residual")
    from agents.learned import ResidualPolicy

    pol = ResidualPolicy(gym.make("smc_gym/CartPole-v0"), dest)
    plain = gym.make("smc_gym/CartPole-v0")
    o, _ = plain.reset(seed=0)
    assert pol.act(o).shape == (1,)
    # a second run into the same folder is refused (resume instead)
    p2 = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p2.returncode != 0 and "--resume" in p2.stderr


def test_usv_residual_parallel_zero_residual_is_base_and_vec_env_builds():
    pytest.importorskip("supersuit")
    import agents
    from smc_gym.envs import usv_formation_v0
    from train import multiagent

    par = usv_formation_v0.parallel_env(scenario="usv_paper_ex1")
    res = multiagent.ResidualParallelEnv(usv_formation_v0.parallel_env(scenario="usv_paper_ex1"))
    base = {a: agents.make_policy("usv/asofntsmc", par, agent=a) for a in par.possible_agents}
    obs, _ = par.reset(seed=4)
    robs, _ = res.reset(seed=4)
    for p in base.values():
        p.reset()
    for _ in range(25):
        obs, _, _, _, infos = par.step({a: base[a].act(obs[a]) for a in obs})
        robs, _, _, _, rinfos = res.step({a: np.zeros(3, np.float32) for a in robs})
        for a in obs:
            np.testing.assert_array_equal(rinfos[a]["state"], infos[a]["state"])
            np.testing.assert_array_equal(robs[a][: obs[a].shape[0]], obs[a])
    assert robs["usv_1"].shape == (obs["usv_1"].shape[0] + 3,)
    # residual actions are scaled per vessel and clipped to the actuator box
    u_b = res._u_base["usv_1"].copy()
    _, _, _, _, rinfos = res.step({a: np.ones(3, np.float32) for a in res.agents})
    np.testing.assert_allclose(rinfos["usv_1"]["control"], np.clip(u_b + np.array(multiagent.USV_SCALE), res._low, res._high))
    spec = runner.resolve_env("usv_formation_v0", None)
    run, _ = split_config(resolve_config("usv_formation_v0", "ppo"))
    venv = multiagent.make_multiagent_vec_env(spec, run, seed=0, n_envs=2, vec="dummy")
    assert venv.num_envs == 2 * len(par.possible_agents)  # one entry per follower per formation
    venv.seed(0)
    o = venv.reset()
    # the yml entry hides the base's torques from the agent (base_action_in_obs: false)
    assert o.shape == (venv.num_envs, robs["usv_1"].shape[0] - (0 if run["base_action_in_obs"] else 3))
    o, r, d, i = venv.step(np.zeros((venv.num_envs, 3), np.float32))
    assert np.isfinite(r).all()
    venv.close()


def test_action_penalty_pulls_residual_to_zero():
    plain = gym.make(RID, scenario="cartpole_paper_case1")
    pen = runner.ActionPenalty(gym.make(RID, scenario="cartpole_paper_case1"), coef=0.5)
    plain.reset(seed=0)
    pen.reset(seed=0)
    for a in (0.5, -1.0, 2.0):  # 2.0 is clipped to 1 by the wrapper and by the penalty
        r0 = plain.step(np.array([a], np.float32))[1]
        r1 = pen.step(np.array([a], np.float32))[1]
        assert r0 - r1 == pytest.approx(0.5 * 0.01 * min(abs(a), 1.0) ** 2, rel=1e-9)


def test_best_model_exported_with_the_statistics_saved_with_it(tmp_path):
    """best_model.zip pairs with vecnormalize_best.npz (saved at the new best), never with the
    run's final vecnormalize.npz: evaluations at 0 and 1024 steps, then 512 more training steps
    that keep updating the running statistics."""
    from train.checkpoint import read_npz

    out = tmp_path / "run"
    args = {"env": RID, "algo": "ppo", "timesteps": 1536, "seed": 1, "n_envs": 2, "out": str(out),
            "set": ["n_steps=256", "batch_size=128", "n_epochs=1", "eval_episodes=1", "normalize=true",
                    "env_kwargs={duration: 2.0}", "eval_env_kwargs={duration: 1.0}"],
            "eval_freq": 1024, "checkpoint_freq": 0, "progress": False}
    _, code = runner.train(args, argv=["test"])
    assert code == 0
    # plain .npz statistics (no pickle): train.checkpoint.vecnormalize_arrays
    best = read_npz(out / runner.BEST_VECNORMALIZE)
    final = read_npz(out / runner.FINAL_VECNORMALIZE)
    assert best["obs_count"] < final["obs_count"]  # statistics of the moment of the best
    assert not np.allclose(best["obs_mean"], final["obs_mean"])
    d_best = json.loads((runner.export_policy(out, tmp_path / "b", model_file="best_model.zip") / "policy.json").read_text())
    d_final = json.loads((runner.export_policy(out, tmp_path / "f") / "policy.json").read_text())
    np.testing.assert_array_equal(d_best["obs_norm"]["mean"], best["obs_mean"])
    np.testing.assert_array_equal(d_best["obs_norm"]["var"], best["obs_var"])
    np.testing.assert_array_equal(d_final["obs_norm"]["mean"], final["obs_mean"])
    assert d_best["obs_norm_file"] == runner.BEST_VECNORMALIZE
    hist = json.loads((out / "evaluations.json").read_text())
    assert [h["timesteps"] for h in hist] == [0, 1024]  # the starting policy is a candidate too
    # the count saved inside the model: the best evaluation's (by return, the default select_by)
    assert d_best["model_timesteps"] == max(hist, key=lambda h: h["return"])["timesteps"]
    assert d_final["model_timesteps"] == d_final["timesteps"] >= 1536
    # a normalised best model without its statistics is refused, not silently paired
    (out / runner.BEST_VECNORMALIZE).unlink()
    with pytest.raises(ConfigError, match="vecnormalize_best.npz"):
        runner.export_policy(out, tmp_path / "c", model_file="best_model.zip")


def test_train_variants_cross_the_scenarios():
    """train_variants x train_scenarios members, one drawn per episode; a variant's kwargs
    reach the env (here the QTR's true inertia factor)."""
    qid = "smc_gym/QTRAttitudeResidual-v0"
    cfg = resolve_config(qid, "ppo", overrides=["train_scenarios=[qtr_train, qtr_step]",
                                                 "train_variants=[{inertia_scale: 0.82}, {inertia_scale: 1.18}]"])
    run, _ = split_config(cfg)
    members = runner.train_mixture(run)
    assert [(s, r["env_kwargs"].get("inertia_scale")) for s, r in members] == [
        ("qtr_train", 0.82), ("qtr_train", 1.18), ("qtr_step", 0.82), ("qtr_step", 1.18)]
    env = runner.train_env_fn(runner.resolve_env(qid, None), run, rank=0, seed=0, in_subprocess=False)()
    seen = set()
    for i in range(30):
        _, info = env.reset(seed=0 if i == 0 else None)
        seen.add(round(float(env.unwrapped._ep.inertia_scale[0]), 2))
    assert seen == {0.82, 1.18}
    with pytest.raises(ConfigError, match="train_variants"):
        runner.train_mixture({"train_variants": {"inertia_scale": 1.0}})


def test_usv_parallel_action_penalty():
    """The parameter-shared USV residual's training reward: - coef * dt * mean(a^2) per follower,
    the dynamics untouched."""
    pytest.importorskip("supersuit")
    from smc_gym.envs import usv_formation_v0
    from train import multiagent

    plain = multiagent.ResidualParallelEnv(usv_formation_v0.parallel_env(scenario="usv_paper_ex1"))
    pen = multiagent.ResidualParallelEnv(usv_formation_v0.parallel_env(scenario="usv_paper_ex1"), action_coef=0.5)
    plain.reset(seed=3)
    pen.reset(seed=3)
    for a in (0.5, -1.0, 3.0):
        act = {ag: np.full(3, a, np.float32) for ag in plain.agents}
        _, r0, _, _, i0 = plain.step(act)
        _, r1, _, _, i1 = pen.step(act)
        for ag in r0:
            np.testing.assert_array_equal(i0[ag]["state"], i1[ag]["state"])
            assert r0[ag] - r1[ag] == pytest.approx(0.5 * plain.par.dt * min(abs(a), 1.0) ** 2, rel=1e-9)


def test_wall_time_limit_ends_the_run_as_done(tmp_path):
    out = tmp_path / "run"
    args = {"env": RID, "algo": "ppo", "timesteps": 10**7, "seed": 0, "n_envs": 1, "out": str(out),
            "set": ["n_steps=64", "batch_size=64", "n_epochs=1", "eval_episodes=1", "max_wall_time_s=1.0",
                    "eval_env_kwargs={duration: 0.5}"],
            "eval_freq": 0, "checkpoint_freq": 0, "progress": False}
    _, code = runner.train(args, argv=["test"])
    meta = json.loads((out / "run.json").read_text())
    assert code == 0 and meta["status"] == "done" and (out / "model.zip").exists()
    assert 0 < meta["timesteps"] < 10**6
    assert meta["stopped_at_wall_limit"]["timesteps"] == meta["timesteps"]
    assert 1.0 < meta["segments"][0]["wall_time_s"] < 60


def test_usv_training_mixture_draws_every_scenario_and_restores_its_seed_state():
    """usv_formation_v0 trains over train_scenarios x train_variants (one member per episode,
    drawn from the reset seed), and the episode-seed state survives a checkpoint round trip."""
    pytest.importorskip("supersuit")
    from train import multiagent

    spec = {"kind": "multiagent", "env_id": "usv_formation_v0", "base": "usv/asofntsmc"}
    run = {"train_scenarios": ["usv_train", "usv_paper_ex1_pos"], "train_variants": [{"disturbance_scale": "random"}]}
    venv = multiagent.make_multiagent_vec_env(dict(spec), run, seed=0, n_envs=1, vec="dummy")
    members = [multiagent.make_residual_parallel(spec, r, sc, training=True, seed=k)
               for k, (sc, r) in enumerate(runner.train_mixture(run))]
    env = multiagent.ScenarioMixtureParallel(members, seed=0)
    seen = []
    obs, _ = env.reset(seed=5)
    for _ in range(12):
        seen.append(env.current.par.scenario.name)
        env.reset()
    assert set(seen) == {"usv_train", "usv_paper_ex1_pos"}
    assert obs[env.possible_agents[0]].shape == env.observation_space(env.possible_agents[0]).shape
    st = env.get_seed_state()
    a = [(env.reset()[1][env.possible_agents[0]]["episode_seed"], env.current.par.scenario.name) for _ in range(4)]
    env.set_seed_state(st)
    b = [(env.reset()[1][env.possible_agents[0]]["episode_seed"], env.current.par.scenario.name) for _ in range(4)]
    assert a == b
    o = venv.reset()  # the SB3 vec env over the mixture: one row per follower
    assert o.shape[0] == 2
    o, r, d, _ = venv.step(np.zeros((2, 3), np.float32))
    assert np.all(np.isfinite(o)) and np.all(np.isfinite(r))
    venv.close()


def test_base_action_in_obs_run_key_reaches_both_training_paths():
    """``base_action_in_obs: false`` drops u_base / action_high from the agent's observation, in
    the single-agent residual training env and in the parameter-shared USV one."""
    spec = runner.resolve_env(RID, None)
    run, _ = split_config(resolve_config(RID, "ppo"))
    run["obs_indices"] = None
    with_b = runner.make_single_env(spec, None, run, training=True)
    without = runner.make_single_env(spec, None, dict(run, base_action_in_obs=False), training=True)
    plain = gym.make("smc_gym/CartPole-v0")
    assert with_b.observation_space.shape[0] == plain.observation_space.shape[0] + 1
    assert without.observation_space.shape == plain.observation_space.shape
    pytest.importorskip("supersuit")
    from smc_gym.envs import usv_formation_v0
    from train import multiagent

    uspec = {"kind": "multiagent", "env_id": "usv_formation_v0", "base": "usv/asofntsmc"}
    n = usv_formation_v0.parallel_env().observation_space("usv_1").shape[0]
    for flag, dim in ((True, n + 3), (False, n)):
        par = multiagent.make_residual_parallel(uspec, {"base_action_in_obs": flag}, "usv_paper_ex1", training=False)
        assert par.observation_space("usv_1").shape == (dim,)
        obs, _ = par.reset(seed=0)
        assert obs["usv_1"].shape == (dim,)


def test_selection_score_by_return_or_log_iae():
    """best_model.zip follows select_by: the mean return, or minus the mean log IAE, which
    weighs a 9x regression on a tiny-error episode above a 12 % gain on a large one."""
    a = {"return": -3.92, "mean_log_iae": float(np.mean(np.log([12.6, 0.0017])))}  # start
    b = {"return": -3.90, "mean_log_iae": float(np.mean(np.log([11.1, 0.0135])))}  # after PPO
    assert runner.selection_score(b) > runner.selection_score(a)
    assert runner.selection_score(a, "log_iae") > runner.selection_score(b, "log_iae")
    assert runner.selection_score({"return": 0.0}, "log_iae") == -np.inf  # older records
    with pytest.raises(ConfigError, match="select_by"):
        runner.selection_score(a, "median")
