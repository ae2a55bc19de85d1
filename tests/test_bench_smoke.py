"""The benchmark tools' argument handling and bookkeeping (quick: nothing here times an env)."""

import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # bench/ is not an installed package (plain `pytest` runs from any folder)
    sys.path.append(str(ROOT))
from bench import bench_envs, profile_breakdown, profile_step  # noqa: E402


@pytest.mark.parametrize("argv", [["--only", "vector"], ["--before", "/nonexistent/tree"], ["--repeats", "0"],
                                  ["--seconds", "-1"]])
def test_bench_envs_refuses_bad_arguments_before_measuring(argv, capsys):
    t0 = time.perf_counter()
    with pytest.raises(SystemExit) as exc:
        bench_envs.main(argv)
    assert exc.value.code == 2
    assert time.perf_counter() - t0 < 2.0  # refused at once, not after a benchmark
    err = capsys.readouterr().err
    assert ("vector" in err) if "--only" in argv else (argv[1] in err or "must be > 0" in err)


@pytest.mark.parametrize("argv", [["smc_gym/NoSuchEnv-v0"], ["smc_gym/QTRAttitude-v0", "--steps", "0"]])
def test_profile_breakdown_refuses_bad_arguments(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        profile_breakdown.main(argv)
    assert exc.value.code == 2
    assert ("NoSuchEnv" in capsys.readouterr().err) if "NoSuchEnv" in argv[0] else True


def test_profile_step_first_needs_a_policy(capsys):
    with pytest.raises(SystemExit):
        profile_step.main(["smc_gym/QTRAttitude-v0", "--first", "--policy", "none"])
    assert "--first needs a policy" in capsys.readouterr().err


def _spin(us: float) -> None:
    end = time.perf_counter() + us * 1e-6
    while time.perf_counter() < end:
        pass


def test_pieces_count_their_own_time_only():
    """A caller's piece excludes the nested piece it calls (the wrapper's cost aside)."""
    p = profile_breakdown.Pieces()
    p.calibrate(2000)
    child = p.wrap("child", lambda: _spin(600))

    def parent():
        _spin(300)
        child()

    wrapped = p.wrap("parent", parent)
    ratios = []
    for _ in range(7):  # a shared machine only adds time: judge the best trial
        p.clear()
        for _ in range(3):
            wrapped()
        (t_parent, n_parent), (t_child, n_child) = p.rec["parent"], p.rec["child"]
        assert n_parent == n_child == 3
        assert t_child / 3 >= 600e-6 and t_parent / 3 >= 300e-6
        ratios.append(t_parent / t_child)
    # 0.5 when the child's time is taken out of the parent; 1.5 or more if it were not
    assert min(ratios) < 0.8
    assert not p.stack


def test_targets_and_first_step_tables_say_met_or_not():
    jits = {"smc_gym/QTRAttitude-v0": {"on": {"single+baseline ratio": 0.52}, "off": {"single+baseline ratio": 0.2},
                                       "same floats": True},
            "smc_gym/QuanserHover3DOF-v0": {"on": {"single+baseline ratio": 0.49}, "off": {"single+baseline ratio": 0.3},
                                            "same floats": False}}
    lines = bench_envs.targets22_lines([], jits)
    qtr = next(x for x in lines if x.startswith("| smc_gym/QTRAttitude-v0"))
    hover = next(x for x in lines if x.startswith("| smc_gym/QuanserHover3DOF-v0"))
    assert "| 0.520 | yes | 0.200 | yes |" in qtr
    assert "| 0.490 | no | 0.300 | NO |" in hover
    now = {"smc_gym/QTRAttitude-v0": {"on": {"warm": 1.0, "cold": 5.4}}}
    was = {"smc_gym/QTRAttitude-v0": {"on": {"warm": 1.2, "cold": 5.0}}}
    row = bench_envs.first_lines(now, was, ("on",), "old")[-1]
    assert row.endswith("| 1.00 | 5.40 | 1.20 | 5.00 | yes, within 10% |")
    was["smc_gym/QTRAttitude-v0"]["on"]["cold"] = 4.0
    assert bench_envs.first_lines(now, was, ("on",), "old")[-1].endswith("yes, no |")
