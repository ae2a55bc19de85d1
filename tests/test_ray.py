"""The Ray backends: leaderboard episodes as Ray tasks and training sweeps as Ray tasks.

One local Ray (2 CPUs, loopback only, no dashboard, usage statistics off) is started for the
whole module and shut down at its end; skipped when Ray is not installed.
"""

from __future__ import annotations

import importlib.util
import io
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

if importlib.util.find_spec("ray") is None:
    pytest.skip("ray is not installed (pip install -c constraints.txt '.[ray]')", allow_module_level=True)

from eval.leaderboard import LeaderboardConfig, run_leaderboard  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENVS = ["cartpole", "qtr"]  # the two cheapest --quick envs (20 + 12 episodes)
COMMIT = "pinned-for-ray-test"  # others commit to this checkout while the tests run
RID = "smc_gym/CartPoleResidual-v0"
TINY = {"n_steps": 256, "batch_size": 128, "n_epochs": 2, "eval_episodes": 1}
TINY_FLAGS = {"n_envs": 2, "eval_freq": 0, "checkpoint_freq": 512}
STEPS = 2048


@pytest.fixture(scope="module")
def ray_local():
    from eval.ray_backend import ray_session

    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("RAY_ADDRESS", raising=False)  # never another cluster
        mp.setenv("SMC_EVAL_COMMIT", COMMIT)
        with ray_session(None, num_cpus=2) as ray:
            yield ray


@pytest.fixture(autouse=True)
def _pinned(monkeypatch):
    monkeypatch.setenv("SMC_EVAL_COMMIT", COMMIT)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)


def _cfg(out: Path, backend: str, resume: bool = False) -> LeaderboardConfig:
    return LeaderboardConfig(envs=ENVS, quick=True, workers=2, plots=False, out=str(out), resume=resume,
                             backend=backend)


@pytest.fixture(scope="module")
def local_csv(tmp_path_factory) -> bytes:
    """The reference: the same --quick leaderboard with the default local backend."""
    out = tmp_path_factory.mktemp("local")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SMC_EVAL_COMMIT", COMMIT)
        cfg = _cfg(out, "local")
        cfg.workers = 1
        run_leaderboard(cfg, progress=False)
    return (out / "leaderboard.csv").read_bytes()


def test_local_backend_never_imports_ray():
    code = ("import sys, eval.cli, eval.leaderboard as L; "
            "L.validate_config(L.LeaderboardConfig(envs=['cartpole'])); "
            "assert 'ray' not in sys.modules, 'ray imported'")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


def test_flags_are_checked_before_anything_runs(tmp_path):
    from eval.cli import build_parser
    from eval.leaderboard import InvalidArgument, validate_config

    ns = build_parser().parse_args(["leaderboard", "--backend", "ray", "--address", "127.0.0.1:1"])
    assert (ns.backend, ns.address) == ("ray", "127.0.0.1:1")
    with pytest.raises(InvalidArgument, match="--address needs --backend ray"):
        validate_config(LeaderboardConfig(envs=["cartpole"], address="127.0.0.1:1"))
    with pytest.raises(InvalidArgument, match="--backend"):
        validate_config(LeaderboardConfig(envs=["cartpole"], backend="spark"))


def test_quick_leaderboard_on_ray_equals_local(ray_local, local_csv, tmp_path):
    res = run_leaderboard(_cfg(tmp_path / "ray", "ray"), progress=False)
    assert res.n_cached == 0
    assert (tmp_path / "ray" / "leaderboard.csv").read_bytes() == local_csv
    # a resumed run reuses every episode: nothing is submitted again
    again = run_leaderboard(_cfg(tmp_path / "ray", "ray", resume=True), progress=False)
    assert again.n_cached == again.n_tasks
    assert (tmp_path / "ray" / "leaderboard.csv").read_bytes() == local_csv


def test_worker_killed_mid_run_is_retried(ray_local, local_csv, tmp_path, monkeypatch):
    from eval.ray_backend import CRASH_ONCE_ENV

    marker = tmp_path / "marker"
    marker.mkdir()
    monkeypatch.setenv(CRASH_ONCE_ENV, str(marker))
    res = run_leaderboard(_cfg(tmp_path / "ray", "ray"), progress=False)
    assert (marker / "crashed").exists(), "no worker was killed"
    pid = int((marker / "crashed").read_text())
    assert pid != os.getpid()
    assert all(r["rank"] is not None for e in res.envs.values() for s in e["suites"].values()
               for r in s["ranking"] if not r["status"].startswith("failed")), res.envs
    assert (tmp_path / "ray" / "leaderboard.csv").read_bytes() == local_csv


def test_task_that_raises_is_reported_not_retried(ray_local, tmp_path):
    import dataclasses

    from eval.episodes import EpisodeTask
    from eval.leaderboard import check_out, store
    from eval.ray_backend import run_tasks

    check_out(tmp_path, plots=False)
    # run_episode catches every failure of an entry; an unknown env id escapes it (a bug, not
    # a transient fault): the task raises, Ray must not retry it, the episode is a failure
    bad = EpisodeTask(env_id="smc_gym/Nope-v0", suite="paper", suite_version="x", scenario="s",
                      scenario_version="1", entry="e", seed=1, duration=0.1)
    # a user checkpoint that is gone from its path: run_episode reports it (status "error")
    gone = dataclasses.replace(bad, env_id="smc_gym/CartPole-v0", scenario="cartpole_paper_case1", entry="mine",
                               source={"kind": "checkpoint", "path": str(tmp_path / "gone.zip"), "sha256": "0" * 64,
                                       "spec": {}})
    got = []
    t0 = time.perf_counter()
    run_tasks([bad, gone], tmp_path, store, got.append)
    assert time.perf_counter() - t0 < 60
    by_key = {r["key"]: r for r in got}
    res = by_key[bad.key()]
    assert res["status"] == "error" and res["error"].startswith("episode raised:"), res["error"]
    assert res["task"] == dataclasses.asdict(bad)
    assert by_key[gone.key()]["status"] == "error" and "gone.zip" in by_key[gone.key()]["error"]
    for t in (bad, gone):
        assert json.loads((tmp_path / "cache" / f"{t.key()}.json").read_text())["status"] == "error"


def test_killed_driver_then_resume_equals_local(ray_local, local_csv, tmp_path):
    address = ray_local.get_runtime_context().gcs_address
    assert address.startswith("127.0.0.1:"), address  # the local Ray listens on the loopback only
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "eval", "leaderboard", "--envs", *ENVS, "--quick", "--no-plots",
           "--backend", "ray", "--address", address, "--out", str(out)]
    env = {**os.environ, "SMC_EVAL_COMMIT": COMMIT}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    t0 = time.monotonic()
    try:
        while len(list((out / "cache").glob("*.json"))) < 4:
            assert proc.poll() is None, proc.stderr.read()[-2000:]
            assert time.monotonic() - t0 < 150, "driver too slow"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver (its own session): no handler runs
        proc.wait(timeout=30)
    n_before = len(list((out / "cache").glob("*.json")))
    assert not (out / "leaderboard.csv").exists()
    res = run_leaderboard(_cfg(out, "ray", resume=True), progress=False)
    assert res.n_cached >= n_before
    assert (out / "leaderboard.csv").read_bytes() == local_csv


# ----------------------------------------------------------------------------- sweeps
def _policy_tensors(model_zip: Path) -> dict:
    import torch

    with zipfile.ZipFile(model_zip) as z:
        return torch.load(io.BytesIO(z.read("policy.pth")), weights_only=True, map_location="cpu")


def _plain_run(out: Path, seed: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "train", "--env", RID, "--algo", "ppo", "--timesteps", str(STEPS), "--seed", str(seed),
           "--n-envs", str(TINY_FLAGS["n_envs"]), "--eval-freq", "0", "--checkpoint-freq", "512", "--out", str(out),
           "--no-progress"]
    for k, v in sorted(TINY.items()):
        cmd += ["--set", f"{k}={v}"]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def test_sweep_on_ray_equals_plain_runs_and_resumes_a_killed_trial(ray_local, tmp_path, monkeypatch):
    import torch

    from train import sweep as sw

    plain = {s: tmp_path / f"plain-s{s}" for s in (0, 1)}
    procs = {s: _plain_run(d, s) for s, d in plain.items()}  # meanwhile (both cores are shared anyway)
    spec = {"out": "sw", "envs": [RID], "algos": ["ppo"], "seeds": [0, 1], "timesteps": STEPS, "set": TINY,
            "flags": TINY_FLAGS}
    yml = tmp_path / "SWEEP.yml"
    yml.write_text(json.dumps(spec))  # JSON is YAML
    sweep = sw.load_sweep(yml)
    assert [Path(t.run_dir).parent for t in sweep.trials] == [tmp_path / "sw"] * 2
    marker = tmp_path / "marker"
    marker.mkdir()
    monkeypatch.setenv(sw.CRASH_ONCE_ENV, str(marker))
    rows = sw.run_sweep(sweep, backend="ray", log=lambda m: None)
    assert (marker / "crashed").exists(), "no trial worker was killed"
    killed = (marker / "crashed").read_text().split()[1]
    assert [r["status"] for r in rows] == ["done", "done"], rows
    for p in procs.values():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
    by_seed = {t.seed: Path(t.run_dir) for t in sweep.trials}
    for s, run in by_seed.items():
        meta = json.loads((run / "run.json").read_text())
        assert meta["status"] == "done" and meta["timesteps"] >= STEPS
        plain_meta = json.loads((plain[s] / "run.json").read_text())
        assert meta["args"] == {**plain_meta["args"], "out": str(run)}
        assert sorted(p.name for p in run.iterdir() if p.name != "checkpoints") == \
            sorted(p.name for p in plain[s].iterdir() if p.name != "checkpoints")
        if run.name == killed:
            assert meta["resumes"] and meta["resumes"][-1]["from_timesteps"] > 0  # resumed from a checkpoint
        a, b = _policy_tensors(run / "model.zip"), _policy_tensors(plain[s] / "model.zip")
        assert a.keys() == b.keys()
        diff = [k for k in a if not torch.equal(a[k], b[k])]
        assert not diff, f"{run.name} ({'resumed' if run.name == killed else 'uninterrupted'}): " \
                         f"final weights differ from the plain run in {diff}"
    csv_text = (tmp_path / "sw" / "summary.csv").read_text()
    assert csv_text.count("\n") == 3 and "done" in csv_text and (tmp_path / "sw" / "summary.md").exists()
    # a restarted sweep re-reads SWEEP.yml and finds every trial done: nothing runs again
    monkeypatch.delenv(sw.CRASH_ONCE_ENV)
    t0 = time.perf_counter()
    assert sw.main([str(yml)]) == 0
    assert time.perf_counter() - t0 < 30
    assert (tmp_path / "sw" / "summary.csv").read_text() == csv_text


def test_address_resolution(monkeypatch):
    from eval.ray_backend import _is_loopback, resolve_address

    assert resolve_address(None) is None  # no --address, no RAY_ADDRESS: a local Ray
    monkeypatch.setenv("RAY_ADDRESS", "")
    assert resolve_address(None) is None  # an empty RAY_ADDRESS counts as unset
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:6379")
    assert resolve_address(None) == "127.0.0.1:6379"
    assert resolve_address("127.0.0.1:7000") == "127.0.0.1:7000"  # --address wins
    assert _is_loopback("127.0.0.1:6379") and _is_loopback("ray://localhost:10001")
    assert not _is_loopback("10.0.0.5:6379")
