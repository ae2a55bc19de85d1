"""The same command gives the same numbers in another process with another PYTHONHASHSEED."""

import hashlib
import os
import subprocess
import sys

import pytest

SCRIPT = r"""
import hashlib, numpy as np, gymnasium as gym, smc_gym, agents
from smc_gym.rollout import rollout
h = hashlib.sha256()
for env_id, sc, pol in [("smc_gym/CartPole-v0", "cartpole_paper_case2_train", "cartpole/ftsmc_sta")]:
    env = gym.make(env_id, scenario=sc, duration=0.5)
    tr = rollout(env, agents.make_policy(pol, env), seed=42)
    h.update(tr.states.tobytes()); h.update(tr.controls.tobytes()); h.update(tr.rewards.tobytes())
print(h.hexdigest())
"""


def _run(hashseed: str) -> str:
    env = dict(os.environ, PYTHONHASHSEED=hashseed)
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


@pytest.mark.parametrize("other", ["1", "987654"])
def test_same_numbers_across_hash_seeds(other):
    a, b = _run("0"), _run(other)
    assert len(a) == 64 and a == b
    assert hashlib.sha256(b"").hexdigest() != a
