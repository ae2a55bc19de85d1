"""Reliability: atomic result files, interrupted runs leave old results intact, --resume is exact."""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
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


def _signal_midway(out: Path, n: int, sig: int, *extra: str, timeout: float) -> int:
    """Start the CLI (``extra`` flags), send ``sig`` to its process group once ``n`` episodes
    are cached, and return its exit code (it is killed in any case, if still alive)."""
    p = _start(out, *extra)
    try:
        _wait_for(p, out, n)
        os.killpg(p.pid, sig)
        return p.wait(timeout=timeout)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)


CACHED_MD = "| episodes from the cache (--resume) |"


def _stable_json(p: Path) -> dict:
    j = json.loads(p.read_text())
    j["protocol"].pop("date")
    j["protocol"].pop("wall_time_s")
    j["protocol"].pop("n_cached")
    return j


def _stable_md(p: Path) -> list[str]:
    return [ln for ln in p.read_text().splitlines() if not ln.startswith(("| date |", "| wall time (s) |", CACHED_MD))]


def _md_cached(p: Path) -> int:
    (line,) = [ln for ln in p.read_text().splitlines() if ln.startswith(CACHED_MD)]
    return int(line[len(CACHED_MD):].strip(" |").split()[0])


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
    assert _signal_midway(out, 8, signal.SIGTERM, timeout=60) == 130
    for n, text in old.items():
        assert (out / n).read_text() == text

    # 2) resume, then SIGKILL midway (no chance to clean up): still untouched, cache valid
    n1 = _n_cached(out)
    _signal_midway(out, n1 + 15, signal.SIGKILL, "--resume", timeout=30)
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
    assert _md_cached(ref / "leaderboard.md") == 0 and _md_cached(out / "leaderboard.md") == res.n_cached
    # a second resume computes nothing
    again = run_leaderboard(_cfg(out, resume=True), progress=False)
    assert again.n_cached == total
    assert _md_cached(out / "leaderboard.md") == total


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


# --------------------------------------------------------------- damaged or edited cache files
def _quick_cfg(out: Path, resume: bool = False) -> LeaderboardConfig:
    return LeaderboardConfig(envs=["cartpole"], suite="paper", quick=True, workers=1, plots=False, out=str(out),
                             resume=resume)


@pytest.fixture(scope="module")
def fresh_quick(tmp_path_factory):
    """One fresh cart-pole paper --quick run (10 episodes): its folder, csv and result."""
    mp = pytest.MonkeyPatch()
    mp.setenv("SMC_EVAL_COMMIT", "pinned-for-test")
    try:
        out = tmp_path_factory.mktemp("fresh") / "lb"
        res = run_leaderboard(_quick_cfg(out), progress=False)
    finally:
        mp.undo()
    return out, (out / "leaderboard.csv").read_bytes(), res


def _cache_file(out: Path, entry: str, scenario: str = "cartpole_paper_case1") -> Path:
    for f in sorted((out / "cache").glob("*.json")):
        t = json.loads(f.read_text())["task"]
        if t["entry"] == entry and t["scenario"] == scenario:
            return f
    raise AssertionError(f"no cache file for {entry} {scenario}")


def _edit(f: Path, change, redigest: bool = False) -> None:
    d = json.loads(f.read_text())
    change(d)
    if redigest:  # a consistent entry (digest recomputed): only the plausibility checks can catch it
        try:
            from eval.leaderboard import cache_digest
        except ImportError:  # the code before digests: it accepted any number it could parse
            return f.write_text(json.dumps(d))
        d.pop("digest", None)
        d["digest"] = cache_digest(f.stem, d)
    f.write_text(json.dumps(d))


def _set_iae(v):
    def change(d):
        d["metrics"]["iae"] = v
    return change


CORRUPTIONS = {
    "binary": lambda f: f.write_bytes(b"\x80\x81\xfe\xff binary garbage \x00"),
    "truncated": lambda f: f.write_text(f.read_text()[:100]),
    "json_array": lambda f: f.write_text("[1, 2, 3]"),
    "no_metrics": lambda f: _edit(f, lambda d: d.pop("metrics")),
    "metrics_not_a_dict": lambda f: _edit(f, lambda d: d.update(metrics=[0.1]), redigest=True),
    "edited_iae": lambda f: _edit(f, _set_iae(0.001)),  # a hand edit (the old code ranked it higher)
    "negative_iae": lambda f: _edit(f, _set_iae(-1.0), redigest=True),
    "infinite_iae": lambda f: _edit(f, _set_iae("inf"), redigest=True),
    "nan_energy": lambda f: _edit(f, lambda d: d["metrics"].update(energy="nan"), redigest=True),
    "negative_ci": lambda f: _edit(f, lambda d: d["metrics"].update(ci=-0.5), redigest=True),
    "string_metric": lambda f: _edit(f, lambda d: d["metrics"].update(mqe="0.1"), redigest=True),
    "no_digest": lambda f: _edit(f, lambda d: d.pop("digest", None)),  # written before digests existed
    "other_key": lambda f: f.write_text((f.parent / sorted(p.name for p in f.parent.glob("*.json")
                                                            if p.name != f.name)[0]).read_text()),
    # the episode's trajectory file (its sha256 is in the entry, under the digest)
    "npz_missing": lambda f: _npz(f).unlink(),
    "npz_tampered": lambda f: _npz(f).write_bytes(_npz(f).read_bytes()[:-40] + b"\0" * 40),
    "npz_of_another_episode": lambda f: _npz(f).write_bytes(sorted(p for p in _npz(f).parent.glob("*.npz")
                                                                  if p != _npz(f))[0].read_bytes()),
    "npz_reference_dropped": lambda f: _edit(f, lambda d: d.pop("trajectory"), redigest=True),  # a pre-npz cache
    "npz_reference_edited": lambda f: _edit(f, lambda d: d["trajectory"].update(sha256="0" * 64)),
}


def _npz(f: Path) -> Path:
    return f.parent.parent / "trajectories" / f"{f.stem}.npz"


@pytest.mark.parametrize("kind", sorted(CORRUPTIONS))
def test_damaged_cache_entry_is_recomputed_with_a_warning(tmp_path, monkeypatch, capsys, fresh_quick, kind):
    monkeypatch.setenv("SMC_EVAL_COMMIT", "pinned-for-test")
    src, csv, full = fresh_quick
    out = tmp_path / "lb"
    shutil.copytree(src, out)
    f = _cache_file(out, "cartpole/tsmc")
    CORRUPTIONS[kind](f)
    capsys.readouterr()
    res = run_leaderboard(_quick_cfg(out, resume=True), progress=False)
    err = capsys.readouterr().err
    assert res.n_cached == full.n_tasks - 1  # only the damaged episode was recomputed
    assert f.name in err and "recomput" in err, err  # a warning naming the file
    assert (out / "leaderboard.csv").read_bytes() == csv  # the same numbers as the fresh run
    assert _md_cached(out / "leaderboard.md") == full.n_tasks - 1
    ref = json.loads(f.read_text())["trajectory"]  # the trajectory was rewritten with the entry
    assert ref["file"] == f"trajectories/{f.stem}.npz"
    assert hashlib.sha256(_npz(f).read_bytes()).hexdigest() == ref["sha256"]
    # the recomputed entry replaced the damaged file: the next resume uses everything, silently
    res2 = run_leaderboard(_quick_cfg(out, resume=True), progress=False)
    assert res2.n_cached == full.n_tasks and "warning" not in capsys.readouterr().err


def test_fresh_cache_entries_pass_their_own_checks(fresh_quick):
    """Every metric of a real run is accepted (no false alarm), and a fresh md says 0 from the cache."""
    from eval.leaderboard import cache_digest

    out, _, full = fresh_quick
    assert _md_cached(out / "leaderboard.md") == 0
    for f in (out / "cache").glob("*.json"):
        d = json.loads(f.read_text())
        dig = d.pop("digest")
        assert dig == cache_digest(f.stem, d)
        assert all(v is None or isinstance(v, (int, float, str)) for v in d["metrics"].values())
        assert all(math.isfinite(v) for k, v in d["metrics"].items() if k in ("iae", "ise", "mqe", "ci"))
