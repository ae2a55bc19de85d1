"""``smc-train --keep-checkpoints``: 0 keeps every checkpoint (the points of a learning curve,
docs/curves.md) and adds one at step 0, the initial policy; saving it draws no random number, so
the training is the very same: the final tensors and evaluations equal a keep=2 run's, and a run
resumed from that step-0 checkpoint ends bit-identical too. Bad values are refused (exit 2).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from test_resume_exact import COMMON, PER_ALGO, RID, assert_same_training

from agents.runs import run_steps
from smc_gym.errors import ConfigError
from train import checkpoint as ck
from train import cli, runner
from train.sweep import TRIAL_FLAGS, Trial, _check_trials

TOTAL, FREQ = 384, 128


def _args(out: Path, keep: int | None, vec: str = "dummy") -> dict:
    sets, n_envs = PER_ALGO["ppo"]
    a = {"env": RID, "algo": "ppo", "timesteps": TOTAL, "seed": 4, "n_envs": n_envs, "out": str(out), "vec": vec,
         "set": COMMON + sets, "eval_freq": FREQ, "checkpoint_freq": FREQ, "progress": False}
    return a if keep is None else dict(a, keep_checkpoints=keep)


@pytest.fixture(scope="module", params=["dummy", "native"])
def runs(request, tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp(f"keep_{request.param}")
    every, newest = root / "keep0", root / "keep2"
    assert runner.train(_args(every, 0, request.param))[1] == 0
    assert runner.train(_args(newest, None, request.param))[1] == 0  # the default: 2
    return every, newest


def test_keep0_keeps_every_checkpoint_from_step0_and_trains_the_same(runs):
    every, newest = runs
    assert run_steps(every) == [0, 128, 256, 384]
    assert run_steps(newest) == [256, 384]
    assert json.loads((every / "run.json").read_text())["args"]["keep_checkpoints"] == 0
    assert_same_training(every, newest)  # every tensor of model.zip, and the evaluations


def test_resume_from_the_step0_checkpoint_is_exact(runs, tmp_path):
    every, newest = runs
    cut = tmp_path / "cut"
    shutil.copytree(every, cut)
    for d in (cut / ck.CKPT_DIR).glob("step_*"):  # as if stopped right after the step-0 checkpoint
        if d.name != "step_000000000000":
            shutil.rmtree(d)
    (cut / ck.CKPT_DIR / ck.LATEST).write_text(json.dumps({"dir": "step_000000000000", "num_timesteps": 0}))
    for f in ("model.zip", "model.zip.json", "best_model.zip", "best_model.zip.json", "evaluations.json",
              "vecnormalize.npz", "vecnormalize_best.npz"):
        (cut / f).unlink(missing_ok=True)
    meta = json.loads((cut / "run.json").read_text())
    (cut / "run.json").write_text(json.dumps(dict(meta, status="interrupted", timesteps=0, segments=[])))
    assert runner.resume(cut)[1] == 0
    assert json.loads((cut / "run.json").read_text())["resumes"][-1]["from_checkpoint"] == "step_000000000000"
    assert run_steps(cut) == [0, 128, 256, 384]
    assert_same_training(cut, newest)


def test_flag_parsed_documented_and_refused_when_bad(tmp_path, capsys):
    assert "--keep-checkpoints" in cli.build_parser().format_help()
    assert cli.parse_args(["--env", RID]).keep_checkpoints == 2
    assert cli.parse_args(["--env", RID, "--keep-checkpoints", "0"]).keep_checkpoints == 0
    for bad in ("-1", "-5"):
        out = tmp_path / f"run{bad}"
        assert cli.main(["--env", RID, "--keep-checkpoints", bad, "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert f"--keep-checkpoints {int(bad)}: must be an integer >= 0 (0: keep every checkpoint)" in err, err
        assert not out.exists()
    with pytest.raises(SystemExit):  # not an integer: argparse refuses it (exit 2)
        cli.parse_args(["--env", RID, "--keep-checkpoints", "two"])
    # a sweep may set it per trial, checked as smc-train checks it before any trial runs
    ok = Trial(RID, "ppo", 0, {}, {"keep_checkpoints": 0}, 256, str(tmp_path / "t0"))
    assert "keep_checkpoints" in TRIAL_FLAGS and ok.argv()[-5:-3] == ["--keep-checkpoints", "0"]
    _check_trials([ok])
    with pytest.raises(ConfigError, match="--keep-checkpoints -1: must be an integer >= 0"):
        _check_trials([Trial(RID, "ppo", 0, {}, {"keep_checkpoints": -1}, 256, str(tmp_path / "t1"))])
