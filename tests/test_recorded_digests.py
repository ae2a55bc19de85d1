"""Same numbers as recorded: every case of ``scripts/record_digests.py`` (every env single and
vector, every scripted SMC baseline, several scenarios including the random training ones,
the USV PettingZoo env, the residual ids with a zero residual) recomputed on the current code
equals, bit for bit, the digests recorded on the source commit named in
``tests/data/recorded_digests.json``; ``info`` keeps its keys, shapes and dtypes.

Runs on whichever float path is active (``SMC_GYM_JIT``): both give the same floats. To see
every difference at once: ``python scripts/record_digests.py --check tests/data/recorded_digests.json``.
"""

import importlib.util
import json
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "recorded_digests.json"


def load_module():
    """scripts/record_digests.py as a module (scripts/ is not a package)."""
    name = "record_digests"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / "record_digests.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


RD = load_module()
RECORDED = json.loads(DATA.read_text())
CASES = sorted(RECORDED["cases"])


@pytest.mark.parametrize("name", CASES)
def test_case_matches_recording(name):
    rec = RECORDED["cases"][name]
    got = RD.digest_case(rec["spec"])
    diffs = RD.compare_case(name, rec, got)
    assert not diffs, f"differs from the recording on {RECORDED['source_commit']}:\n" + "\n".join(diffs)


def test_recording_covers_every_scripted_baseline():
    """Every recorded policy still exists, every scripted baseline of every plant is recorded,
    and the script's case list has not drifted from the recorded specs."""
    import agents

    recorded_policies = {c["spec"]["policy"] for c in RECORDED["cases"].values()} - {None}
    assert recorded_policies <= set(agents.list_policies())
    for plant in RD.ENV_IDS:
        missing = set(RD.scripted_policies(plant)) - recorded_policies
        assert not missing, f"scripted baselines without a recording: {sorted(missing)}"
    current = RD.build_cases()
    for name, c in RECORDED["cases"].items():
        assert name in current and current[name] == c["spec"], f"case list drifted from the recording: {name}"


@pytest.mark.slow
def test_leaderboard_quick_csv_matches_recording(request):
    """``smc-eval leaderboard --quick --no-plots`` writes the recorded csv (commit column aside)."""
    if "slow" not in (request.config.getoption("-m") or ""):
        pytest.skip("runs the whole quick leaderboard (~40 s CPU): run with -m slow")
    got = RD.run_leaderboard_quick()
    exp = RECORDED["leaderboard_quick_csv"]
    assert (got["columns"], got["rows"]) == (exp["columns"], exp["rows"])
    assert got["sha256"] == exp["sha256"], "leaderboard csv (without the commit column) differs from the recording"
