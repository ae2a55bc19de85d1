"""Seed entries ``<plant>/<kind>#k``: name resolution, listing, errors; the leaderboard's seed
groups (a grouped row over seed x episode units, per-seed rows in csv/json/md) and its
confidence intervals and "not separable" marks."""

from __future__ import annotations

import csv
import io
import json
import re
import shutil

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401 - registers the ids
from agents import learned
from agents.registry import _EXTRA, seed_of, split_seed
from eval import report
from eval.episodes import EpisodeTask
from eval.leaderboard import LeaderboardConfig, aggregate, run_leaderboard
from eval.planning import EnvPlan, _with_groups, seed_groups
from eval.protocol import PROTOCOLS
from eval.stats import stratified_bootstrap_ci
from smc_gym.errors import UnknownPolicyError

QTR = "smc_gym/QTRAttitude-v0"


# ------------------------------------------------------------------------- name resolution
def _weights(policy) -> dict:
    return {k: v.detach().numpy().copy() for k, v in policy.actor.policy.state_dict().items()}


def test_seed0_is_the_entry():
    env = gym.make(QTR)
    a, b = agents.make_policy("qtr/residual#0", env), agents.make_policy("qtr/residual", env)
    assert a.actor.folder == b.actor.folder == learned.TRAINED_DIR / "qtr_residual"
    wa, wb = _weights(a), _weights(b)
    assert wa.keys() == wb.keys() and all(np.array_equal(wa[k], wb[k]) for k in wa)
    obs, _ = env.reset(seed=200000)
    for _ in range(25):  # the same actions, bitwise, through the agent period's hold
        ua, ub = a.act(obs), b.act(obs)
        assert np.array_equal(ua, ub)
        obs, *_ = env.step(ua)


def test_one_seed_today_no_seed_names_listed():
    for plant in ("cartpole", "qtr", "hover", "usv"):
        names = agents.list_policies(plant)
        assert not [n for n in names if "#" in n], names
        assert learned.shipped_seeds(plant, "residual") == [0]


def test_missing_seed_names_its_folder():
    env = gym.make(QTR)
    with pytest.raises(UnknownPolicyError, match=r"seed 1 of 'qtr/residual' is not shipped: .*qtr_residual_s1") as e:
        agents.make_policy("qtr/residual#1", env)
    assert "shipped seeds: [0]" in str(e.value)
    with pytest.raises(UnknownPolicyError, match="usv_rl"):  # no pure-RL USV entry at all
        agents.make_policy("usv/rl#0", gym.make("smc_gym/USVFormation-v0"))


@pytest.mark.parametrize("suffix", ["x", "-1", "01", "", "1.0", " 1", "+1"])
def test_bad_suffix_refused(suffix):
    with pytest.raises(UnknownPolicyError, match=re.escape(f"bad seed suffix {suffix!r}")):
        agents.make_policy(f"qtr/residual#{suffix}", gym.make(QTR))
    assert seed_of(f"qtr/residual#{suffix}") is None


def test_seed_suffix_of_a_scripted_or_unknown_policy():
    with pytest.raises(UnknownPolicyError, match="'qtr/lfntsm_eso' has no seed entries"):
        agents.make_policy("qtr/lfntsm_eso#0", gym.make(QTR))
    with pytest.raises(UnknownPolicyError, match="unknown policy 'qtr/nope#2'"):
        agents.make_policy("qtr/nope#2", gym.make(QTR))
    assert split_seed("qtr/residual#12") == ("qtr/residual", 12) and split_seed("qtr/rl") == ("qtr/rl", None)


def test_shipped_seed_folders_load_and_are_listed(tmp_path, monkeypatch):
    """The layout the next session ships: <plant>_<kind>/ = seed 0, <plant>_<kind>_s<k>/ = k."""
    src = learned.TRAINED_DIR
    for name in ("qtr_residual", "qtr_rl", "cartpole_rl"):
        shutil.copytree(src / name, tmp_path / name)
    for k in (1, 2):
        shutil.copytree(src / "qtr_residual", tmp_path / f"qtr_residual_s{k}")
    shutil.copytree(src / "qtr_rl", tmp_path / "qtr_rl_s01")  # not a seed folder (leading zero)
    (tmp_path / "qtr_rl_s3").mkdir()  # no model files: not shipped
    monkeypatch.setattr(learned, "TRAINED_DIR", tmp_path)
    names = agents.list_policies("qtr")
    assert [n for n in names if n.startswith("qtr/residual")] == [
        "qtr/residual", "qtr/residual#0", "qtr/residual#1", "qtr/residual#2"]
    assert "qtr/rl" in names and not [n for n in names if n.startswith("qtr/rl#")]
    assert learned.shipped_seeds("qtr", "rl") == [0]
    env = gym.make(QTR)
    assert agents.make_policy("qtr/residual#2", env).actor.folder == tmp_path / "qtr_residual_s2"
    assert agents.make_policy("qtr/rl#0", env).actor.folder == tmp_path / "qtr_rl"
    with pytest.raises(UnknownPolicyError, match="qtr_residual_s3"):
        agents.make_policy("qtr/residual#3", env)
    assert seed_groups(names) == {"qtr/residual": ["qtr/residual#0", "qtr/residual#1", "qtr/residual#2"]}


def test_seed_groups_and_order():
    names = ["a/x", "a/y#1", "a/y#0", "a/z#0", "u#best", "a/w#0", "a/w#10", "a/w#2"]
    g = seed_groups(names)
    assert g == {"a/y": ["a/y#0", "a/y#1"], "a/w": ["a/w#0", "a/w#2", "a/w#10"]}  # a/z#0 alone: no group
    assert _with_groups(names, g) == ["a/x", "a/y", "a/y#1", "a/y#0", "a/z#0", "u#best", "a/w", "a/w#0",
                                      "a/w#10", "a/w#2"]


# ------------------------------------------------------------------- aggregation, by hand
def _synthetic(values: dict[str, dict[str, list[float]]], success: dict[str, float] | None = None):
    """Plan, tasks and results of a cart-pole heldout suite whose primary metric (iae) per
    entry and scenario is given; entries with '#k' form seed groups as the planner makes them."""
    p = PROTOCOLS["smc_gym/CartPole-v0"]
    scens = list(next(iter(values.values())))
    names = list(values)
    groups = seed_groups(names)
    entries = _with_groups(names, groups)
    n = max(len(v) for d in values.values() for v in d.values())
    plan = EnvPlan(p, "ok", entries, {e: {"kind": "registry"} for e in entries}, {"heldout": scens},
                   {"heldout": []}, {s: "1" for s in scens}, {("heldout", s): [100000 + i for i in range(n)] for s in scens},
                   None, {s: True for s in scens}, groups)
    tasks, results = [], {}
    for e, per in values.items():
        for s, vals in per.items():
            for i, v in enumerate(vals):
                t = EpisodeTask(p.env_id, "heldout", "cartpole-heldout-v1", s, "1", e, 100000 + i, None)
                tasks.append(t)
                results[t.key()] = {"status": "ok", "metrics": {"iae": v, "success": (success or {}).get(e, 1.0)}}
    return aggregate([plan], tasks, results)["smc_gym/CartPole-v0"]


def test_group_row_is_the_mean_over_seeds_with_a_stratified_interval():
    vals = {"c/smc": {"s1": [1.0, 1.2, 0.9], "s2": [3.0, 3.5, 2.9]},
            "c/res#0": {"s1": [0.5, 0.6, 0.4], "s2": [2.0, 2.2, 2.1]},
            "c/res#1": {"s1": [0.7, 0.9, 0.8], "s2": [1.0, 1.4, 1.2]},
            "c/res#2": {"s1": [0.6, 0.5, 0.55], "s2": [1.5, 1.9, 1.7]}}
    env = _synthetic(vals)
    s = env["suites"]["heldout"]
    assert env["entries"] == ["c/smc", "c/res", "c/res#0", "c/res#1", "c/res#2"]
    assert env["seed_groups"] == {"c/res": ["c/res#0", "c/res#1", "c/res#2"]}
    by = {r["entry"]: r for r in s["ranking"]}
    seeds = ["c/res#0", "c/res#1", "c/res#2"]
    assert by["c/res"]["score"] == pytest.approx(np.mean([by[k]["score"] for k in seeds]), rel=1e-15)
    assert by["c/res"]["n_episodes"] == 18 and by["c/res"]["rank"] == 1 and by["c/smc"]["rank"] == 2
    units = {sc: [v for k in seeds for v in vals[k][sc]] for sc in ("s1", "s2")}
    ci = stratified_bootstrap_ci(units)
    assert (by["c/res"]["score_ci_lo"], by["c/res"]["score_ci_hi"]) == (ci.low, ci.high)
    smc = stratified_bootstrap_ci(vals["c/smc"])  # an SMC row: over its episodes, by scenario
    assert (by["c/smc"]["score_ci_lo"], by["c/smc"]["score_ci_hi"]) == (smc.low, smc.high)
    cell = s["scenarios"]["s1"]["entries"]["c/res"]
    assert cell["seed_entries"] == seeds and cell["n_episodes"] == 9
    assert cell["stats"]["iae"]["mean"] == pytest.approx(np.mean(units["s1"]))
    one = stratified_bootstrap_ci({"episodes": units["s1"]})
    assert (cell["stats"]["iae"]["ci_lo"], cell["stats"]["iae"]["ci_hi"]) == (one.low, one.high)
    for k in seeds:  # per-seed rows: listed after the ranked ones, unranked, pointing at their group
        assert by[k]["rank"] is None and by[k]["seed_of"] == "c/res" and by[k]["status"] == "ok"
    assert [r["entry"] for r in s["ranking"]] == ["c/res", "c/smc"] + seeds
    # intervals [~0.9, ~1.3] and [~1.5, ~2.4]: apart
    assert not by["c/res"]["not_separable"] and by["c/res"]["separable_group"] != by["c/smc"]["separable_group"]

    header = {"package_version": "0", "commit": "c", "date": "d", "wall_time_s": 1.0, "suite": "heldout",
              "quick": False, "episodes_arg": None, "n_episodes": 0, "n_cached": 0}
    envs = {"smc_gym/CartPole-v0": env}
    rows = list(csv.DictReader(io.StringIO(report.csv_text(header, envs))))
    score = {r["entry"]: r for r in rows if r["metric"] == "score"}
    assert set(score) == {"c/smc", "c/res"} | set(seeds)
    assert score["c/res"]["rank"] == "1" and score["c/res#1"]["rank"] == ""
    assert float(score["c/res"]["mean"]) == pytest.approx(by["c/res"]["score"], rel=1e-9)
    assert {r["entry"] for r in rows if r["scenario"] == "s2" and r["metric"] == "iae"} == set(score)
    js = json.loads(json.dumps(report.json_obj(header, envs)))
    jr = {r["entry"]: r for r in js["envs"]["smc_gym/CartPole-v0"]["suites"]["heldout"]["ranking"]}
    assert jr["c/res#2"]["seed_of"] == "c/res" and jr["c/res"]["score_ci_lo"] == ci.low
    assert js["protocol"]["confidence_interval"]["n_resamples"] == 2000
    md = report.md_text(header, envs)
    assert f"| 1 | `c/res` | {report._md(by['c/res']['score'])} | [{report._md(ci.low)}, {report._md(ci.high)}] |" in md
    assert "| seed | `c/res#0` |" in md


def test_not_separable_chains_overlapping_neighbours():
    vals = {"c/a": {"s1": [1.0, 1.4], "s2": [1.0, 1.4]},  # score interval [1.0, 1.4]
            "c/b": {"s1": [1.3, 1.7], "s2": [1.3, 1.7]},  # [1.3, 1.7]: overlaps a
            "c/c": {"s1": [1.6, 2.0], "s2": [1.6, 2.0]},  # [1.6, 2.0]: overlaps b, not a
            "c/d": {"s1": [5.0, 5.1], "s2": [5.0, 5.1]},  # apart
            "c/e": {"s1": [0.1, 0.2], "s2": [0.1, 0.2]}}  # best score, but fell: ranked last
    env = _synthetic(vals, success={"c/e": 0.0})
    rk = env["suites"]["heldout"]["ranking"]
    assert [r["entry"] for r in rk] == ["c/a", "c/b", "c/c", "c/d", "c/e"]
    assert [r["separable_group"] for r in rk] == [1, 1, 1, 2, 3]
    assert [r["not_separable"] for r in rk] == [True, True, True, False, False]
    assert rk[0]["score_ci_lo"] == 1.0 and rk[0]["score_ci_hi"] == 1.4
    assert "not separable (group 1)" in report._separable_md(rk[1]) and report._separable_md(rk[3]) == "separable"


# ----------------------------------------------------------------------- a real, quick run
def test_leaderboard_groups_registered_seed_entries(tmp_path, monkeypatch):
    """Two seed entries registered at run time (seed 0 = the FTSMC-STA baseline, seed 1 =
    TSMC) form one ranked row, run once per seed; their own rows are in csv, json and md."""
    monkeypatch.setitem(_EXTRA, "cartpole/zz_fake#0", lambda env, **kw: agents.make_policy("cartpole/ftsmc_sta", env))
    monkeypatch.setitem(_EXTRA, "cartpole/zz_fake#1", lambda env, **kw: agents.make_policy("cartpole/tsmc", env))
    cfg = LeaderboardConfig(envs=["cartpole"], suite="paper", quick=True, workers=1, plots=False, out=str(tmp_path))
    res = run_leaderboard(cfg, progress=False)
    assert res.n_tasks == 2 * len(agents.list_policies("cartpole"))  # two scenarios; the group is not run
    by = {r["entry"]: r for r in res.envs["smc_gym/CartPole-v0"]["suites"]["paper"]["ranking"]}
    g, s0, s1 = by["cartpole/zz_fake"], by["cartpole/zz_fake#0"], by["cartpole/zz_fake#1"]
    assert s0["score"] == by["cartpole/ftsmc_sta"]["score"] and s1["score"] == by["cartpole/tsmc"]["score"]
    assert g["score"] == pytest.approx((s0["score"] + s1["score"]) / 2, rel=1e-12)
    assert g["rank"] is not None and s0["rank"] is None and s1["seed_of"] == "cartpole/zz_fake"
    # each deterministic scenario ran once per seed: the seed x episode units of the group
    assert g["score_ci_lo"] <= g["score"] <= g["score_ci_hi"] and g["score_ci_lo"] < g["score_ci_hi"]
    csv_text = (tmp_path / "leaderboard.csv").read_text()
    for e in ("cartpole/zz_fake", "cartpole/zz_fake#0", "cartpole/zz_fake#1"):
        assert f",{e}," in csv_text
    js = json.loads((tmp_path / "leaderboard.json").read_text())
    assert js["envs"]["smc_gym/CartPole-v0"]["seed_groups"] == {"cartpole/zz_fake": ["cartpole/zz_fake#0",
                                                                                       "cartpole/zz_fake#1"]}
    assert "| seed | `cartpole/zz_fake#1` |" in (tmp_path / "leaderboard.md").read_text()
