"""Every example in the README runs: its Python blocks and its commands (all but the two install
lines of the quick start, which CI itself runs), in order, in a fresh folder, as a reader would."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.MULTILINE | re.DOTALL)
CLI = {"smc-train": [sys.executable, "-m", "train"], "smc-eval": [sys.executable, "-m", "eval"]}


def readme_blocks() -> list[tuple[str, str]]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return [(lang, body) for lang, body in BLOCK.findall(text)]


def test_readme_has_the_two_quick_start_commands_first():
    bash = [b.strip() for lang, b in readme_blocks() if lang == "bash"]
    assert "pip install -c constraints.txt" in bash[0] and bash[0].endswith("smc-eval leaderboard")
    assert "pip install -c constraints.txt" in bash[1] and bash[1].endswith("pytest")


def test_every_readme_example_runs(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    ran = 0
    for i, (lang, body) in enumerate(readme_blocks()):
        if lang == "bash":
            if "pip install" in body:  # the quick start's install lines: CI runs them itself
                continue
            for line in body.strip().splitlines():
                argv = shlex.split(line)
                assert argv[0] in CLI, f"README block {i}: unexpected command {argv[0]!r}"
                res = subprocess.run(CLI[argv[0]] + argv[1:], cwd=tmp_path, env=env, capture_output=True,
                                     text=True, timeout=600)
                assert res.returncode == 0, f"README block {i}: {line}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
                ran += 1
        elif lang == "python":
            res = subprocess.run([sys.executable, "-c", body], cwd=tmp_path, env=env, capture_output=True,
                                 text=True, timeout=600)
            assert res.returncode == 0, f"README block {i}:\n{body}\n{res.stderr[-3000:]}"
            assert res.stdout.strip(), f"README block {i} printed nothing"
            ran += 1
    if ran == 0:
        pytest.fail("no README example found")
