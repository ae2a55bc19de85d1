"""Reliability: atomic result files, interrupted runs leave old results intact, --resume is exact."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from eval.leaderboard import LeaderboardConfig, run_leaderboard
from smc_gym import atomic

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--envs", "cartpole", "--suite", "heldout", "--quick", "--episodes", "12", "--workers", "1", "--no-plots"]


def _cfg(out: Path, resume: bool = False) -> LeaderboardConfig:
    return LeaderboardConfig(envs=["cartpole"], suite="heldout", quick=True, episodes=12, workers=1, plots=False,
                             out=str(out), resume=resume)


def _start(out: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "eval", "leaderboard", *ARGS, "--out", str(out), *extra]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)


def _n_cached(out: Path) -> int:
    d = out / "cache"
    return len(list(d.glob("*.json"))) if d.is_dir() else 0


def _wait_for(proc: subprocess.Popen, out: Path, n: int, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while _n_cached(out) < n:
        assert proc.poll() is None, f"run ended before {n} episodes were cached: {proc.stderr.read()[-2000:]}"
        assert time.monotonic() - t0 < timeout, "run too slow"
        time.sleep(0.05)


def _stable_json(p: Path) -> dict:
    j = json.loads(p.read_text())
    j["protocol"].pop("date")
    j["protocol"].pop("wall_time_s")
    return j


def _stable_md(p: Path) -> list[str]:
    return [ln for ln in p.read_text().splitlines() if not ln.startswith(("| date |", "| wall time (s) |"))]


def test_killed_run_then_resume_equals_uninterrupted_run(tmp_path, monkeypatch):
    monkeypatch.setenv("SMC_EVAL_COMMIT", "pinned-for-test")  # others commit to this checkout meanwhile
    ref = tmp_path / "ref"
    full = run_leaderboard(_cfg(ref), progress=False)
    total = full.n_tasks
    assert total >= 3 * 2 * 12  # (entries) x 2 scenarios x 12 seeds

    out = tmp_path / "run"
    out.mkdir()
    old = {n: f"old {n}\n" for n in ("leaderboard.csv", "leaderboard.md", "leaderboard.json")}
    for n, text in old.items():
        (out / n).write_text(text)

    # 1) SIGTERM midway: the CLI stops cleanly (exit 130), old results untouched
    p = _start(out)
    try:
        _wait_for(p, out, 8)
        os.killpg(p.pid, signal.SIGTERM)
        assert p.wait(timeout=60) == 130
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    for n, text in old.items():
        assert (out / n).read_text() == text

    # 2) resume, then SIGKILL midway (no chance to clean up): still untouched, cache valid
    n1 = _n_cached(out)
    p = _start(out, "--resume")
    try:
        _wait_for(p, out, n1 + 15)
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    for n, text in old.items():
        assert (out / n).read_text() == text
    n2 = _n_cached(out)
    assert n1 < n2 < total

    # 3) resume to the end: only the missing episodes run; identical results
    res = run_leaderboard(_cfg(out, resume=True), progress=False)
    assert res.n_cached >= n2 - 1 and res.n_cached < total
    assert (out / "leaderboard.csv").read_bytes() == (ref / "leaderboard.csv").read_bytes()
    assert _stable_md(out / "leaderboard.md") == _stable_md(ref / "leaderboard.md")
    assert _stable_json(out / "leaderboard.json") == _stable_json(ref / "leaderboard.json")
    # a second resume computes nothing
    again = run_leaderboard(_cfg(out, resume=True), progress=False)
    assert again.n_cached == total


def test_cache_key_changes_with_what_determines_the_numbers(tmp_path):
    from eval.episodes import EpisodeTask

    base = dict(env_id="smc_gym/CartPole-v0", suite="paper", suite_version="cartpole-paper-v1",
                scenario="cartpole_paper_case1", scenario_version="1", entry="cartpole/tsmc", seed=200000,
                duration=None, fingerprint={"version": "0.1.0", "commit": "abc", "tree": ""})
    k0 = EpisodeTask(**base).key()
    assert EpisodeTask(**base).key() == k0
    for change in ({"seed": 200001}, {"scenario_version": "2"}, {"suite_version": "cartpole-paper-v2"},
                   {"duration": 3.0}, {"entry": "cartpole/gftsmc"},
                   {"fingerprint": {"version": "0.1.0", "commit": "abd", "tree": ""}},
                   {"source": {"kind": "checkpoint", "sha256": "00", "path": "/a"}}):
        assert EpisodeTask(**(base | change)).key() != k0, change
    moved = {"kind": "checkpoint", "sha256": "00", "path": "/elsewhere"}
    assert EpisodeTask(**(base | {"source": moved})).key() == EpisodeTask(
        **(base | {"source": {"kind": "checkpoint", "sha256": "00", "path": "/a"}})).key()


@pytest.mark.parametrize("writer", ["text", "json", "with"])
def test_write_interrupted_before_rename_leaves_old_file(tmp_path, monkeypatch, writer):
    target = tmp_path / "leaderboard.x"
    target.write_text("previous complete content\n")

    def boom(tmp, dst):
        assert Path(tmp).exists() and Path(tmp).parent == Path(dst).parent  # temp is complete, same dir
        raise KeyboardInterrupt("killed between the temp file and the rename")

    monkeypatch.setattr(atomic, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        if writer == "text":
            atomic.write_text(target, "new content")
        elif writer == "json":
            atomic.write_json(target, {"new": 1})
        else:
            atomic.write_with(target, lambda tmp: Path(tmp).write_text("new"))
    assert target.read_text() == "previous complete content\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["leaderboard.x"]  # no temp left behind
    monkeypatch.undo()
    atomic.write_text(target, "new content")
    assert target.read_text() == "new content"
