"""Shipped learned policies: safe loading, wrapper-exact residual semantics, recorded metrics
reproduced, and the acceptance of issue #6 measured against the base SMC."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import agents
import smc_gym  # noqa: F401
from agents import learned
from eval import acceptance
from smc_gym.errors import ConfigError

SHIPPED = [(plant, kind, d) for plant in ("cartpole", "qtr", "hover", "usv") for kind, d in learned.shipped_folders(plant).items()]
IDS = [f"{p}_{k}" for p, k, _ in SHIPPED]


def test_something_is_shipped():
    assert ("cartpole", "residual") in {(p, k) for p, k, _ in SHIPPED}


@pytest.mark.parametrize("plant,kind,folder", SHIPPED, ids=IDS)
def test_weights_are_plain_tensors_and_config_plain_json(plant, kind, folder):
    state = torch.load(folder / "policy.pth", map_location="cpu", weights_only=True)  # refuses pickled code
    assert state and all(isinstance(v, torch.Tensor) for v in state.values())
    meta = json.loads((folder / "policy.json").read_text())
    assert meta["plant"] == plant and meta["kind"] == kind
    assert meta["sha256"] == learned._sha256(folder / "policy.pth")
    assert (folder / "run.json").exists() and (folder / "config.yml").exists() and (folder / "eval.json").exists()
    run = json.loads((folder / "run.json").read_text())
    assert run["status"] == "done" and run["timesteps"] >= 1000


@pytest.mark.parametrize("plant,kind,folder", SHIPPED, ids=IDS)
def test_registry_names(plant, kind, folder):
    assert f"{plant}/{kind}" in agents.list_policies(plant)


def test_residual_policy_matches_wrapper_semantics():
    """The shipped residual on the plain env = ResidualSMC + the same actor (bitwise)."""
    folder = learned.shipped_folders("cartpole").get("residual")
    if folder is None:
        pytest.skip("no cartpole residual shipped")
    actor = learned.load_actor(str(folder))
    plain = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case2_randomized")
    pol = agents.make_policy("cartpole/residual", plain)
    renv = gym.make("smc_gym/CartPoleResidual-v0", scenario="cartpole_paper_case2_randomized", base=actor.meta["residual"]["base"])
    o, _ = plain.reset(seed=950)
    ro, _ = renv.reset(seed=950)
    pol.reset()
    for _ in range(200):
        o, *_, info = plain.step(pol.act(o))
        ro, *_, rinfo = renv.step(actor(ro).astype(np.float32))
        np.testing.assert_array_equal(info["control"], rinfo["control"])
        np.testing.assert_array_equal(info["state"], rinfo["state"])


def test_zero_actor_residual_reproduces_base(monkeypatch):
    folder = learned.shipped_folders("cartpole").get("residual")
    if folder is None:
        pytest.skip("no cartpole residual shipped")
    env = gym.make("smc_gym/CartPole-v0")
    pol = learned.ResidualPolicy(env, folder)
    monkeypatch.setattr(pol, "actor", lambda o: np.zeros(1))
    base = agents.make_policy(pol.base_name, env)
    o, _ = env.reset(seed=0)
    for _ in range(100):
        u = base.act(o)
        np.testing.assert_array_equal(pol.act(o), u)
        o, *_ = env.step(u)


# ------------------------------------------------------------------ recorded evaluation
def _slow_requested(request) -> bool:
    return "slow" in (request.config.getoption("-m") or "")


def _rec(folder):
    return json.loads((folder / "eval.json").read_text())


def _first_row(rec):
    return next(r for r in rec["rows"] if r["policy"] == rec["policy"])


REPRO_KEYS = ("primary", "ci")  # the primary metric and the chattering index


@pytest.mark.parametrize("plant,kind,folder", SHIPPED, ids=IDS)
def test_recorded_eval_seeds_are_not_training_seeds(plant, kind, folder):
    """eval.json's seeds lie outside the run's training seed range and its periodic-evaluation plan."""
    rec, run = _rec(folder), json.loads((folder / "run.json").read_text())
    lo, hi = run["seeds"]["train_seed_range"]
    used = set(range(lo, hi)) | {s for _, s in run["seeds"]["eval_plan"]}
    seeds = {r["seed"] for r in rec["rows"]}
    assert seeds == set(rec["seeds"]) and not seeds & used, (seeds, lo, hi)
    assert rec["primary_metric"] == {"cartpole": "iae", "qtr": "ise", "hover": "mqe", "usv": "iae"}[plant]
    assert rec["tolerance"]["rtol"] <= 1e-6


def test_record_refuses_training_seeds(tmp_path):
    folder = learned.shipped_folders("cartpole")["residual"]
    (tmp_path / "run.json").write_text((folder / "run.json").read_text())
    with pytest.raises(ConfigError, match="used in training"):
        acceptance.record_shipped_eval("cartpole", "residual", folder=tmp_path, seeds=(0, 200000))


@pytest.fixture(scope="module")
def first_rows():
    """Each shipped policy re-run on the first recorded (setting, seed) of its eval.json."""
    out = {}
    for plant, kind, folder in SHIPPED:
        rec = _rec(folder)
        old = _first_row(rec)
        out[plant, kind] = (rec, old, acceptance.policy_episode(acceptance.PLAIN_IDS[plant], old["policy"], old["setting"], old["seed"]))
    return out


@pytest.mark.parametrize("plant,kind,folder", SHIPPED, ids=IDS)
def test_recorded_metrics_reproduced(first_rows, plant, kind, folder):
    """The shipped policy loads and reproduces its recorded primary metric and chattering index
    (rtol 1e-6, stated in eval.json) on one recorded evaluation seed; the whole grid: -m slow."""
    rec, old, new = first_rows[plant, kind]
    tol = rec["tolerance"]
    for k in REPRO_KEYS:
        assert new[k] == pytest.approx(old[k], rel=tol["rtol"], abs=tol["atol"]), (old["setting"], k)


@pytest.mark.slow
@pytest.mark.parametrize("plant,kind,folder", SHIPPED, ids=IDS)
def test_recorded_grid_reproduced(request, plant, kind, folder):
    if not _slow_requested(request):
        pytest.skip("whole recorded grid: run with -m slow")
    rec = _rec(folder)
    tol = rec["tolerance"]
    for old in rec["rows"]:
        new = acceptance.policy_episode(acceptance.PLAIN_IDS[plant], old["policy"], old["setting"], old["seed"])
        for k in REPRO_KEYS:
            assert new[k] == pytest.approx(old[k], rel=tol["rtol"], abs=tol["atol"]), (old["setting"], old["policy"], k)


def test_acceptance_grids_cover_the_trained_ranges():
    """Each paper scenario x disturbance factor {0, 1, 2} x the plant's parameter range; the
    factor multiplies the scenario's OWN disturbance_scale (qtr_step_paper_scale: pi/180)."""
    from smc_gym.scenarios import get_scenario

    A = acceptance.ACCEPTANCE_SETTINGS
    assert len(A["cartpole"]) == 18 and len(A["qtr"]) == 18 and len(A["hover"]) == 45 and len(A["usv"]) == 9
    deg = math.pi / 180.0
    own = get_scenario("qtr_step_paper_scale", "qtr").settings["disturbance_scale"]
    assert own == pytest.approx(deg)
    for sc, base_ds in (("qtr_step", 1.0), ("qtr_step_paper_scale", deg)):
        got = sorted({st["disturbance_scale"] for st in A["qtr"] if st["scenario"] == sc})
        assert got == pytest.approx([0.0, base_ds, 2.0 * base_ds])
    assert {st["inertia_scale"] for st in A["qtr"]} == {0.82, 1.0, 1.18}
    assert {st["inertia_scale"] for st in A["hover"]} == {0.85, 1.0, 1.15}
    assert {st["disturbance_scale"] for st in A["hover"] + A["usv"]} == {0.0, 1.0, 2.0}
    assert {st["scenario"] for st in A["hover"]} == set(acceptance.PAPER_SCENARIOS["hover"])
    # the env runs the scenario's Delta M scaled as intended
    st = next(s for s in A["qtr"] if s["scenario"] == "qtr_step_paper_scale" and s["disturbance_scale"] > 1.5 * deg)
    env = gym.make("smc_gym/QTRAttitude-v0", **st)
    env.reset(seed=0)
    assert env.unwrapped._ep.disturbance_scale == pytest.approx(2.0 * deg)
    assert env.unwrapped._ep.inertia_scale[0] == st["inertia_scale"]


def _base_rows(plant):
    """The base's rows: from the residual's eval.json (the rl one does not repeat them)."""
    for kind in ("residual", "rl"):
        folder = learned.shipped_folders(plant).get(kind)
        if folder is not None and _rec(folder).get("base"):
            rec = _rec(folder)
            return rec["base"], [r for r in rec["rows"] if r["policy"] == rec["base"]]
    return None, []


def acceptance_failures(plant):
    """(setting, primary ratio, CI ratio) of every grid setting where the shipped residual does
    not beat its base by >= 10 % on the primary metric with a CI at most 20 % higher."""
    folder = learned.shipped_folders(plant).get("residual")
    if folder is None:
        pytest.skip(f"no {plant} residual shipped")
    rec = _rec(folder)
    base, brows = _base_rows(plant)
    assert base == rec["base"] and brows
    key = lambda r: (json.dumps(r["setting"], sort_keys=True), r["seed"])  # noqa: E731
    by_base = {key(r): r for r in brows}
    res_rows = [r for r in rec["rows"] if r["policy"] == rec["policy"]]
    assert len(res_rows) == len(acceptance.ACCEPTANCE_SETTINGS[plant]) * len(rec["seeds"])
    assert [r["setting"] for r in res_rows[:: len(rec["seeds"])]] == acceptance.ACCEPTANCE_SETTINGS[plant]
    fails = []
    for r in res_rows:
        b = by_base[key(r)]
        pr, cr = r["primary"] / b["primary"], r["ci"] / b["ci"]
        if not (pr <= 0.9 and cr <= 1.2):
            st = r["setting"]
            rest = [st[k] for k in sorted(st) if k not in ("scenario", "disturbance_scale")]
            fails.append((st["scenario"], round(st["disturbance_scale"], 6), *rest, round(pr, 3), round(cr, 3)))
    return fails


def test_usv_residual_per_follower_equals_stacked_view():
    """The parameter-shared USV residual: per follower (agent=) on the PettingZoo env and on
    the stacked single-agent view (each follower's slice) give the same controls."""
    folder = learned.shipped_folders("usv").get("residual")
    if folder is None:
        pytest.skip("no usv residual shipped")
    from smc_gym.envs import usv_formation_v0

    par = usv_formation_v0.parallel_env(scenario="usv_paper_ex1")
    per = {a: agents.make_policy("usv/residual", par, agent=a) for a in par.possible_agents}
    stacked_env = gym.make("smc_gym/USVFormation-v0", scenario="usv_paper_ex1")
    stacked = agents.make_policy("usv/residual", stacked_env)
    obs, _ = par.reset(seed=200000)
    so, _ = stacked_env.reset(seed=200000)
    for p in per.values():
        p.reset()
    stacked.reset()
    for _ in range(50):
        u = {a: per[a].act(obs[a]) for a in par.agents}
        us = stacked.act(so)
        np.testing.assert_array_equal(us, np.concatenate([u[a] for a in par.possible_agents]))
        obs, *_ = par.step(u)
        so, *_ = stacked_env.step(us)


# Issue #6's acceptance per plant; the plants listed here do not meet it yet (strict xfail with
# the measured numbers), the others must.
ACCEPTANCE_XFAIL: dict[str, str] = {}  # every shipped residual meets it (2026-12-16)


@pytest.mark.parametrize("plant", [
    pytest.param(p, marks=[pytest.mark.xfail(strict=True, reason=ACCEPTANCE_XFAIL[p])] if p in ACCEPTANCE_XFAIL else [])
    for p in ("cartpole", "qtr", "hover", "usv")
])
def test_residual_acceptance(plant):
    """Issue #6 on the recorded held-out evaluation: >= 10 % better primary metric than the
    base SMC with a chattering index at most 20 % higher, at every grid setting."""
    fails = acceptance_failures(plant)
    assert not fails, f"(scenario, ds, param, primary ratio, CI ratio) failing: {fails}"


def test_grid_eval_workers_give_the_same_rows():
    st = acceptance.ACCEPTANCE_SETTINGS["cartpole"][:2]
    one = acceptance.grid_eval("cartpole", ["cartpole/ftsmc_sta"], settings=st)
    two = acceptance.grid_eval("cartpole", ["cartpole/ftsmc_sta"], settings=st, workers=2)
    assert one == two and len(one) == 2


@pytest.mark.parametrize("plant,kind,folder", SHIPPED, ids=IDS)
def test_float64_actor_is_sb3s_deterministic_action(plant, kind, folder):
    """SB3Actor evaluates PPO's mean in float64 (CPU-independent recordings): the same function
    as SB3's own float32 ``predict``, to float32 precision."""
    import copy

    actor = learned.SB3Actor(folder)
    n = int(actor.meta["obs_dim"]) if actor.obs_indices is None else int(actor.obs_indices.max()) + 1
    obs = np.random.default_rng(0).normal(size=(16, n))
    ours = actor(obs)
    ref = copy.deepcopy(actor)
    ref._f64 = False
    ref.policy.float()
    np.testing.assert_allclose(ours, ref(obs), atol=1e-5)
    assert actor._f64 and ours.shape == (16, int(actor.meta["act_dim"]))
