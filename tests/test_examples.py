"""examples/*.py run as a newcomer runs them (``python examples/NAME.py``), shortened.

Each example runs as a subprocess with ``sys.executable``, cwd a fresh tmp dir (the examples
write their files relative to it), ``SMC_EXAMPLES_QUICK=1`` and small-size flags; the test
checks exit 0 and the key lines of its output.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name: str, *args: str, cwd: Path, timeout: float = 120.0) -> str:
    env = dict(os.environ, SMC_EXAMPLES_QUICK="1", MPLBACKEND="Agg", OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{name} exited {proc.returncode}\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"
    return proc.stdout


def number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m, f"no line matching {pattern!r} in:\n{text}"
    return float(m.group(1))


def test_examples_listed_in_readme():
    readme = (EXAMPLES / "README.md").read_text(encoding="utf-8")
    scripts = sorted(p.name for p in EXAMPLES.glob("[0-9][0-9]_*.py"))
    assert len(scripts) == 4
    for s in scripts:
        assert s in readme, s


def test_01_baseline(tmp_path):
    out = run_example("01_baseline.py", "--duration", "1", cwd=tmp_path)
    assert "env smc_gym/QTRAttitude-v0" in out and "policy qtr/lfntsm_eso" in out
    assert "steps 1000," in out and "diverged False" in out
    ise = number(r"ISE \(summed\)\s*: ([0-9.eE+-]+) rad\^2 s", out)
    assert 0 < ise < 1
    assert "IAE per channel  : phi" in out and "chattering index" in out


def test_01_baseline_cartpole(tmp_path):
    out = run_example("01_baseline.py", "--env", "smc_gym/CartPole-v0", "--policy", "cartpole/ftsmc_sta",
                      "--duration", "1", cwd=tmp_path)
    assert "steps 100," in out and "IAE per channel  : theta" in out


def test_02_train_residual(tmp_path):
    out = run_example("02_train_residual.py", "--timesteps", "512", "--duration", "2", "--seeds", "900", cwd=tmp_path)
    assert "trained PPO for 512 steps on smc_gym/CartPoleResidual-v0" in out
    base = number(r"mean IAE: base ([0-9.]+)", out)
    res = number(r"mean IAE: base [0-9.]+, residual ([0-9.]+)", out)
    assert 0 < base < 10 and 0 < res < 10
    assert "smc-train equivalent: smc-train --env smc_gym/CartPoleResidual-v0" in out
    assert (tmp_path / "residual_ppo.zip").is_file()


def test_03_pettingzoo_usv(tmp_path):
    out = run_example("03_pettingzoo_usv.py", "--duration", "1", cwd=tmp_path)
    assert "agents ['usv_1', 'usv_2']" in out
    assert re.search(r"^\s*usv_1\s+[0-9.]+", out, re.M) and re.search(r"^\s*usv_2\s+[0-9.]+", out, re.M)
    assert number(r"formation error IAE_z \(sum over followers\): ([0-9.]+) m s", out) > 0


def test_04_evaluate_own_checkpoint(tmp_path):
    out = run_example("04_evaluate_own_checkpoint.py", "--timesteps", "512", "--seeds", "900",
                      "--duration", "3", cwd=tmp_path, timeout=240.0)
    run = tmp_path / "runs" / "example_tiny"
    assert (run / "model.zip").is_file() and (run / "model.zip.json").is_file()
    assert "$ smc-train --env smc_gym/CartPoleResidual-v0" in out
    assert "with agents.load_run: trained on smc_gym/CartPoleResidual-v0, acts on smc_gym/CartPole-v0" in out
    mine = number(r"mean IAE over 1 seed\(s\): base [0-9.]+, mine ([0-9.]+)", out)
    # the SB3 route (train.make_env + PPO.load) plays the same episode as agents.load_run
    sb3 = number(r"SB3 route .*: IAE ([0-9.]+)", out)
    assert abs(sb3 - mine) <= 1e-4 * max(1.0, mine), (sb3, mine)
    # the leaderboard command is printed (scoring a run folder on the leaderboard is run by
    # tests/test_readme.py and tests/test_run_policy.py; `--leaderboard` runs it here too)
    assert "$ smc-eval leaderboard --quick --envs smc_gym/CartPole-v0 --policy mine=" in out
