import os

os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402

# Fixed, CI-sized hypothesis profile (deterministic: derandomized, no example database).
settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True, database=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


# ------------------------------------------------------------- the shared quick leaderboard
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
_QUICK: dict[str, object] = {}


def make_quick_leaderboard(tmp_path_factory) -> tuple[Path, str]:
    """(folder, stdout) of THE ``smc-eval leaderboard --quick`` run of a test session: the CLI
    in a subprocess, 2 workers, plots, PYTHONHASHSEED=12345 and a pinned commit (others commit
    to this checkout meanwhile). Made once per session, for every module that uses the
    ``quick_leaderboard`` fixture; ``SMC_TEST_QUICK_LEADERBOARD=DIR`` copies an existing
    results folder instead (its stdout is then "")."""
    if "dir" in _QUICK:
        return _QUICK["dir"], _QUICK["stdout"]  # type: ignore[return-value]
    out = tmp_path_factory.getbasetemp() / "quick_leaderboard"
    given = os.environ.get("SMC_TEST_QUICK_LEADERBOARD")
    stdout = ""
    if given:
        shutil.copytree(given, out, dirs_exist_ok=True)
    else:
        env = dict(os.environ, SMC_EVAL_COMMIT="pinned-for-test", MPLBACKEND="Agg", PYTHONHASHSEED="12345")
        cmd = [sys.executable, "-m", "eval", "leaderboard", "--quick", "--workers", "2", "--out", str(out)]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900, env=env)
        assert proc.returncode == 0, proc.stderr[-3000:]
        stdout = proc.stdout
    assert (out / "leaderboard.json").is_file()
    _QUICK["dir"], _QUICK["stdout"] = out, stdout
    return out, stdout


@pytest.fixture(scope="session")
def quick_leaderboard(tmp_path_factory) -> Path:
    """The results folder of the session's one ``smc-eval leaderboard --quick`` run (shared,
    read-only by convention: copy it before writing derived files)."""
    return make_quick_leaderboard(tmp_path_factory)[0]


@pytest.fixture(scope="session")
def quick_leaderboard_stdout(tmp_path_factory) -> str:
    """What that run printed ("" when the folder was given by SMC_TEST_QUICK_LEADERBOARD)."""
    return make_quick_leaderboard(tmp_path_factory)[1]
