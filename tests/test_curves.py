"""Learning curves from run folders (eval/curves.py, docs/curves.md).

One tiny smc-train run (cart-pole residual, no warm start, normalised observations,
``--keep-checkpoints 0``: 3 checkpoints, the initial policy at step 0 included) is trained once per
module; two copies of it stand for a second training seed and for a warm-started run (their
run.json / config.yml relabelled: same weights, so the test checks the tool's grouping,
bookkeeping, bootstrap, cache and refusals, not any learning).
"""

from __future__ import annotations

import csv
import json
import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from agents import load_run
from agents.runs import run_steps
from eval.cli import main as smc_eval_main
from eval.curves import CURVE_SEED_BASE, CurveError, CurvesConfig, main, run_curves
from smc_gym.yamlio import dump_yaml, load_yaml_file

ROOT = Path(__file__).resolve().parent.parent
EPISODES = 2
SCENARIOS = ("cartpole_paper_case1_train", "cartpole_paper_case2_train")  # the cart-pole heldout suite


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("curve_runs")
    r0 = root / "zero_s0"
    cmd = [sys.executable, "-m", "train", "--env", "smc_gym/CartPoleResidual-v0", "--algo", "ppo", "--timesteps", "512",
           "--n-envs", "2", "--set", "n_steps=128", "--set", "batch_size=128", "--set", "warm_start=null",
           "--set", "eval_episodes=1", "--set", "normalize=true", "--vec", "dummy", "--checkpoint-freq", "256",
           "--keep-checkpoints", "0", "--eval-freq", "0",
           "--out", str(r0), "--no-progress"]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240,
                       env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert p.returncode == 0, p.stderr[-3000:]
    assert run_steps(r0) == [0, 256, 512]
    r1 = root / "zero_s1"
    shutil.copytree(r0, r1)
    meta = json.loads((r1 / "run.json").read_text())
    (r1 / "run.json").write_text(json.dumps(dict(meta, seed=1)))
    warm = root / "warm_s0"
    shutil.copytree(r0, warm)
    cfg = load_yaml_file(warm / "config.yml")
    (warm / "config.yml").write_text(dump_yaml(dict(cfg, warm_start={"expert": "pd", "kp": 30.0, "steps": 8000})))
    return [r0, r1, warm]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def curves(runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("curves") / "out"
    mp = pytest.MonkeyPatch()
    mp.setenv("SMC_EVAL_COMMIT", "pinned-for-test")  # others commit to this checkout meanwhile
    try:
        res = run_curves(CurvesConfig(runs=[str(r) for r in runs], out=str(out), episodes=EPISODES))
        first = {f: Path(f).read_bytes() for f in res.files}
        again = run_curves(CurvesConfig(runs=[str(r) for r in runs], out=str(out), episodes=EPISODES))
        second = {f: Path(f).read_bytes() for f in again.files}
        # delete one entry of the cache: it is recomputed from fresh episodes, the same bytes
        n_cache = len(list((out / "cache").glob("*.json")))
        sorted((out / "cache").glob("*.json"))[0].unlink()
        third_res = run_curves(CurvesConfig(runs=[str(r) for r in runs], out=str(out), episodes=EPISODES))
        third = {f: Path(f).read_bytes() for f in third_res.files}
    finally:
        mp.undo()
    return out, res, again, third_res, first, second, third, n_cache


def test_rows_methods_seeds_and_steps(curves):
    out, res, *_ = curves
    eps = _rows(out / "cartpole_curves.csv")
    # 3 runs x 3 checkpoints x 2 scenarios x 2 seeds, plus the base on the same 2 x 2
    assert len(eps) == 3 * 3 * 2 * EPISODES + 2 * EPISODES
    assert res.n_computed == 3 * 2 * EPISODES + 2 * EPISODES  # the two copies share the original's scores
    assert {e["method"] for e in eps} == {"residual-zero", "residual-warm", "base cartpole/ftsmc_sta"}
    assert {e["scenario"] for e in eps} == set(SCENARIOS) and {e["metric"] for e in eps} == {"iae"}
    assert {int(e["episode_seed"]) for e in eps} == {CURVE_SEED_BASE, CURVE_SEED_BASE + 1}
    learned = [e for e in eps if not e["method"].startswith("base")]
    assert {(e["method"], e["seed"]) for e in learned} == {("residual-zero", "0"), ("residual-zero", "1"), ("residual-warm", "0")}
    assert {int(e["agent_steps"]) for e in learned} == {0, 256, 512}
    assert all(e["control_steps"] == e["agent_steps"] for e in learned)  # cart-pole agent period 1
    assert all(np.isfinite(float(e["value"])) and float(e["value"]) > 0 for e in eps)


def test_summary_means_and_bands(curves):
    out, *_ = curves
    eps = _rows(out / "cartpole_curves.csv")
    summ = _rows(out / "cartpole_curves_summary.csv")
    assert [(r["method"], r["agent_steps"]) for r in summ] == [
        ("residual-zero", "0"), ("residual-zero", "256"), ("residual-zero", "512"),
        ("residual-warm", "0"), ("residual-warm", "256"), ("residual-warm", "512"), ("base cartpole/ftsmc_sta", "")]
    for r in summ:
        lo, m, hi = float(r["ci_low"]), float(r["mean"]), float(r["ci_high"])
        assert lo <= m <= hi and lo < hi, r
        sel = [e for e in eps if e["method"] == r["method"] and e["agent_steps"] == r["agent_steps"]]
        assert int(r["n"]) == len(sel)
        # the mean over scenarios of the per-scenario mean over (seed, episode) units
        want = np.mean([np.mean([float(e["value"]) for e in sel if e["scenario"] == s]) for s in SCENARIOS])
        assert m == pytest.approx(want, rel=1e-12)
    assert [int(r["n_seeds"]) for r in summ] == [2, 2, 2, 1, 1, 1, 1]
    assert (out / "cartpole_curves.png").stat().st_size > 10_000


def test_rerun_is_byte_identical_and_cached(curves):
    out, res, again, third_res, first, second, third, n_cache = curves
    assert again.n_computed == 0 and again.n_cached == len(_rows(out / "cartpole_curves.csv"))
    assert first == second  # csv and png
    assert third_res.n_computed == 2 * EPISODES and third == first  # recomputed from fresh episodes
    assert len(list((out / "cache").glob("*.json"))) == n_cache


def _tampered_copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst / "checkpoints" / "step_000000000256"


class _Boom:
    """Unpickling this runs code: it would create the marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def test_tampered_checkpoint_weights_are_refused_without_running_code(runs, tmp_path):
    ck = _tampered_copy(runs[0], tmp_path / "bad")
    marker = tmp_path / "code_ran"
    zpath = ck / "model.zip"
    with zipfile.ZipFile(zpath) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    members["policy.pth"] = pickle.dumps({"w": _Boom(marker)}, protocol=2)
    with zipfile.ZipFile(zpath, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    out = tmp_path / "out"
    with pytest.raises(CurveError, match="policy.pth"):
        run_curves(CurvesConfig(runs=[str(tmp_path / "bad")], out=str(out), episodes=EPISODES))
    assert not marker.exists() and not out.exists()


def test_tampered_checkpoint_arrays_are_refused_without_running_code(runs, tmp_path):
    ck = _tampered_copy(runs[0], tmp_path / "bad")
    marker = tmp_path / "code_ran"
    obj = np.empty(1, dtype=object)
    obj[0] = _Boom(marker)
    np.savez(ck / "arrays.npz", vn_obs_mean=obj)
    with pytest.raises(CurveError, match="arrays.npz.*refused"):
        run_curves(CurvesConfig(runs=[str(tmp_path / "bad")], out=str(tmp_path / "out"), episodes=EPISODES))
    assert not marker.exists()


def test_cli_refuses_bad_arguments(runs, tmp_path, capsys):
    assert main(["--runs", str(runs[0]), "--out", str(tmp_path / "o"), "--episodes", "0"]) == 2
    assert "--episodes must be an integer in [1, 1000]" in capsys.readouterr().err
    assert main(["--runs", str(runs[0]), str(runs[0]), "--out", str(tmp_path / "o")]) == 2
    assert "give one per seed" in capsys.readouterr().err
    assert main(["--runs", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    # the same tool as `smc-eval curves`
    assert smc_eval_main(["curves", "--runs", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "smc-eval curves: error:" in (err := capsys.readouterr().err) and "not a run folder" in err
    assert not (tmp_path / "o").exists()


def test_load_run_step_uses_the_checkpoints_own_statistics(runs):
    import gymnasium as gym

    env = gym.make("smc_gym/CartPole-v0")
    pols = {s: load_run(runs[0], env, step=s) for s in run_steps(runs[0])}
    for s, pol in pols.items():
        with np.load(runs[0] / "checkpoints" / f"step_{s:012d}" / "arrays.npz") as z:
            assert np.array_equal(pol.mean, z["vn_obs_mean"]) and np.array_equal(pol.var, z["vn_obs_var"])
    assert not np.array_equal(pols[0].mean, pols[512].mean)  # the statistics moved during training
    final = load_run(runs[0] / "model.zip", env)  # the last checkpoint is the final model
    obs, _ = env.reset(seed=CURVE_SEED_BASE)
    pols[512].reset(), final.reset()
    for _ in range(20):
        a = pols[512].act(obs)
        assert np.array_equal(a, final.act(obs))
        obs, *_ = env.step(a)
    pols[0].reset(), final.reset()  # the same fresh base states: only the agents differ
    assert not np.array_equal(pols[0].act(obs), final.act(obs))  # the initial policy acts otherwise
    with pytest.raises(FileNotFoundError, match=r"available steps: \[0, 256, 512\]"):
        load_run(runs[0], env, step=100)
    with pytest.raises(FileNotFoundError, match="needs an smc-train run folder"):
        load_run(runs[0] / "model.zip", env, step=0)
    with pytest.raises(TypeError, match="step must be an integer >= 0"):
        load_run(runs[0], env, step=-1)
    env.close()
