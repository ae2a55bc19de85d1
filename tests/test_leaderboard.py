"""The leaderboard: --quick covers every env and entry, is reproducible, reports failures and ties."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import agents
from agents.registry import _EXTRA
from eval.leaderboard import LeaderboardConfig, run_leaderboard
from eval.protocol import (
    HELDOUT_SEED_BASE,
    MAX_EPISODES,
    PROTOCOLS,
    TRAINING_SEED_RANGE,
    heldout_seeds,
    paper_seeds,
)

ROOT = Path(__file__).resolve().parents[1]
VOLATILE_MD = ("| date |", "| wall time (s) |")


def _md_stable(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if not ln.startswith(VOLATILE_MD)]


def test_heldout_seeds_disjoint_from_training():
    train = set(TRAINING_SEED_RANGE)
    assert TRAINING_SEED_RANGE == range(0, 1000)
    for env_id in PROTOCOLS:
        held = heldout_seeds(env_id, MAX_EPISODES)
        assert len(set(held)) == MAX_EPISODES and not (set(held) & train)
        assert held[:3] == [HELDOUT_SEED_BASE, HELDOUT_SEED_BASE + 1, HELDOUT_SEED_BASE + 2]
        assert heldout_seeds(env_id) == held[: PROTOCOLS[env_id].heldout_episodes]  # a fixed list
        assert not (set(paper_seeds(env_id, MAX_EPISODES)) & (train | set(held)))
    with pytest.raises(ValueError):
        heldout_seeds("smc_gym/CartPole-v0", MAX_EPISODES + 1)


@pytest.fixture(scope="module")
def quick_runs(quick_leaderboard, quick_leaderboard_stdout, tmp_path_factory):
    """The same --quick command twice: the session's shared run (tests/conftest.py: the CLI in
    a subprocess with 2 workers, plots and PYTHONHASHSEED=12345) and in-process here with 1
    worker (the commit is pinned: others commit to this checkout meanwhile)."""
    b = tmp_path_factory.mktemp("quick") / "b"
    mp = pytest.MonkeyPatch()
    mp.setenv("SMC_EVAL_COMMIT", "pinned-for-test")
    try:
        # another process, another PYTHONHASHSEED (this pytest process has its own, random one
        # unless the caller fixed it), another worker count: the same numbers
        res_b = run_leaderboard(LeaderboardConfig(quick=True, workers=1, plots=False, out=str(b)), progress=False)
    finally:
        mp.undo()
    return quick_leaderboard, b, quick_leaderboard_stdout, res_b


def test_quick_is_byte_identical_and_worker_independent(quick_runs):
    a, b, _, _ = quick_runs
    assert (a / "leaderboard.csv").read_bytes() == (b / "leaderboard.csv").read_bytes()
    assert _md_stable((a / "leaderboard.md").read_text()) == _md_stable((b / "leaderboard.md").read_text())
    ja, jb = (json.loads((p / "leaderboard.json").read_text()) for p in (a, b))
    for j in (ja, jb):
        j["protocol"].pop("date")
        j["protocol"].pop("wall_time_s")
    assert ja == jb


def test_quick_covers_every_env_and_entry(quick_runs):
    a, _, stdout, res = quick_runs
    import smc_gym  # noqa: F401

    csv = (a / "leaderboard.csv").read_text()
    md = (a / "leaderboard.md").read_text()
    assert "git commit" in md and "package version" in md and "held-out seeds" in md
    evaluated = [e for e, v in res.envs.items() if v["status"] == "ok"]
    assert "smc_gym/CartPole-v0" in evaluated
    for env_id in evaluated:
        plant = PROTOCOLS[env_id].plant
        names = agents.list_policies(plant)
        assert names, plant
        for s in res.envs[env_id]["suites"].values():
            assert {r["entry"] for r in s["ranking"]} == set(names)
            assert all(r["n_errors"] == 0 for r in s["ranking"]), s["ranking"]
            assert all(np.isfinite(r["score"]) for r in s["ranking"])
        for n in names:
            assert f",{n}," in csv
        assert (a / "plots" / f"{plant}_responses.png").stat().st_size > 1000
        assert (a / "plots" / f"{plant}_metrics.png").stat().st_size > 1000
        assert f"`{env_id}`" in md
    assert "lower is better" in stdout or not stdout  # the rich table ended the CLI run (unless given)
    header = (a / "leaderboard.csv").read_text().splitlines()[0]
    assert "date" not in header and "wall" not in header
    assert all(",cartpole-paper-v1," in ln or ",cartpole-heldout-v1," in ln
               for ln in csv.splitlines() if ln.startswith("smc_gym/CartPole-v0"))


def _raise_factory(env, **kw):
    class Broken:
        def reset(self, indices=None):
            pass

        def act(self, obs):
            raise RuntimeError("boom from a broken policy")

    return Broken()


def _nan_factory(env, **kw):
    class NaNPolicy:
        def reset(self, indices=None):
            pass

        def act(self, obs):
            return np.array([np.nan])

    return NaNPolicy()


def _build_fails(env, **kw):
    raise ValueError("cannot build this one")


def test_failing_entries_reported_rest_scored_and_ties_shown(tmp_path):
    extra = {"cartpole/zz_broken": _raise_factory, "cartpole/zz_nan": _nan_factory,
             "cartpole/zz_nobuild": _build_fails,
             "cartpole/zz_sta_copy": lambda env, **kw: agents.make_policy("cartpole/ftsmc_sta", env)}
    for k, v in extra.items():
        agents.register_policy(k, v)
    try:
        res = run_leaderboard(LeaderboardConfig(envs=["smc_gym/CartPole-v0"], suite="paper", quick=True, workers=1,
                                                plots=False, out=str(tmp_path)), progress=False)
    finally:
        for k in extra:
            _EXTRA.pop(k, None)
    ranking = res.envs["smc_gym/CartPole-v0"]["suites"]["paper"]["ranking"]
    by = {r["entry"]: r for r in ranking}
    for bad, msg in (("cartpole/zz_broken", "boom from a broken policy"), ("cartpole/zz_nan", "finite"),
                     ("cartpole/zz_nobuild", "cannot build this one")):
        assert by[bad]["rank"] is None and by[bad]["status"].startswith("failed"), by[bad]
        assert msg in by[bad]["status"]
    for good in ("cartpole/tsmc", "cartpole/gftsmc", "cartpole/ftsmc_sta"):
        assert by[good]["rank"] is not None and np.isfinite(by[good]["score"])
    assert by["cartpole/zz_sta_copy"]["rank"] == by["cartpole/ftsmc_sta"]["rank"]
    assert by["cartpole/zz_sta_copy"]["tie"] and by["cartpole/ftsmc_sta"]["tie"]
    md = (tmp_path / "leaderboard.md").read_text()
    assert f"| {by['cartpole/ftsmc_sta']['rank']}= | `cartpole/zz_sta_copy`" in md
    assert "boom from a broken policy" in md
    csv = (tmp_path / "leaderboard.csv").read_text()
    assert "error: RuntimeError: boom from a broken policy" in csv
    assert ranking[-1]["rank"] is None  # failures listed after the ranked entries, never dropped
