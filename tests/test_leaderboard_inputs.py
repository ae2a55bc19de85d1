"""Bad leaderboard inputs are refused before any work, with a non-zero exit and a message naming
the argument, and never replace the results already in ``--out``."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import signal
import subprocess
import zipfile
from pathlib import Path

import pytest

from eval import cli

FAST = ["--envs", "cartpole", "--suite", "paper", "--quick", "--workers", "1", "--no-plots"]
OLD = {n: f"previous {n}: 291 lines of results\n" for n in ("leaderboard.csv", "leaderboard.md", "leaderboard.json")}


@pytest.fixture(autouse=True)
def _pinned(monkeypatch):
    monkeypatch.setenv("SMC_EVAL_COMMIT", "pinned-for-test")
    old = signal.getsignal(signal.SIGTERM)  # cli.main installs a SIGTERM handler
    yield
    signal.signal(signal.SIGTERM, old)


def _results(out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    for n, text in OLD.items():
        (out / n).write_text(text)
    return out


def _intact(out: Path) -> bool:
    return all((out / n).read_text() == text for n, text in OLD.items())


def _n_cached(out: Path) -> int:
    d = out / "cache"
    return len(list(d.glob("*.json"))) if d.is_dir() else 0


def _run(argv: list[str], capsys) -> tuple[int, str]:
    rc = cli.main(["leaderboard", *argv])
    return rc, capsys.readouterr().err


def _garbage(tmp_path: Path) -> Path:
    p = tmp_path / "broken.zip"
    p.write_bytes(b"this is not an SB3 zip\x00\xff")
    return p


def _sb3_zip(path: Path, obs_dim: int, nan: bool = False) -> Path:
    """An SB3 zip holding only ``policy.pth``: a fresh PPO policy for ``obs_dim`` observations
    (``nan``: its action layer is NaN, so it loads but cannot act)."""
    pytest.importorskip("stable_baselines3")
    import numpy as np
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    pol = ActorCriticPolicy(spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64), spaces.Box(-50.0, 50.0, (1,), np.float32),
                            lambda _: 0.0)
    sd = pol.state_dict()
    if nan:
        sd["action_net.bias"].fill_(float("nan"))
    buf = io.BytesIO()
    torch.save(sd, buf)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("policy.pth", buf.getvalue())
    return path


# ------------------------------------------------------------------ scalar arguments
@pytest.mark.parametrize("argv, flag", [
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "-3"], "--episodes"),
    (["--episodes", "1001"], "--episodes"),
    (["--workers", "0"], "--workers"),
    (["--workers", "-2"], "--workers"),
    (["--envs", "cartpole", "nosuchplant"], "--envs"),
])
def test_bad_argument_refused_before_work_and_results_kept(tmp_path, capsys, argv, flag):
    out = _results(tmp_path / "lb")
    base = [a for a in FAST if a not in ("--workers", "1")] if flag == "--workers" else list(FAST)
    if flag == "--envs":
        base = base[2:]
    rc, err = _run([*base, *argv, "--out", str(out)], capsys)
    assert rc == 2, err
    assert flag in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert _intact(out) and _n_cached(out) == 0


# ---------------------------------------------------------------------- --policy names
def test_policy_name_clashing_with_a_registered_entry(tmp_path, capsys):
    out = _results(tmp_path / "lb")
    zp = _garbage(tmp_path)
    rc, err = _run([*FAST, "--policy", f"cartpole/tsmc={zp}:smc_gym/CartPole-v0", "--out", str(out)], capsys)
    assert rc == 2, err
    assert "--policy cartpole/tsmc" in err and "registered" in err
    assert _intact(out) and _n_cached(out) == 0


def test_policy_name_given_twice(tmp_path, capsys):
    out = _results(tmp_path / "lb")
    zp = _garbage(tmp_path)
    arg = f"mine={zp}:smc_gym/CartPole-v0"
    rc, err = _run([*FAST, "--policy", arg, "--policy", arg, "--out", str(out)], capsys)
    assert rc == 2, err
    assert "--policy mine" in err and "twice" in err
    assert "registered" not in err  # its own message, not the clash one
    assert _intact(out) and _n_cached(out) == 0


# ------------------------------------------------------------- entries that cannot be scored
@pytest.mark.parametrize("kind, why", [("not_a_zip", "not a zip"), ("wrong_shapes", "do not fit"),
                                       ("wrong_shapes_unchecked", "do not fit"), ("nan_action", "nan")])
def test_unscorable_user_entry_refused_before_the_others_run(tmp_path, capsys, monkeypatch, kind, why):
    """Refused at planning time, before any entry runs: by the argument check (a file that is
    not a zip, weights that do not fit) or by the probe (the entry is built and acts once on a
    reset observation): it catches the same misfit when the argument check does not load the
    weights ("unchecked") and an entry that loads but cannot act (a NaN action)."""
    if kind == "wrong_shapes_unchecked":
        import inspect

        from eval import checkpoints

        resolve = checkpoints.resolve_user_entry
        if "check" in inspect.signature(resolve).parameters:
            monkeypatch.setattr(checkpoints, "resolve_user_entry", lambda arg: resolve(arg, check=False))
    out = _results(tmp_path / "lb")
    if kind == "not_a_zip":
        bad = _garbage(tmp_path)
    else:
        bad = _sb3_zip(tmp_path / "misfit.zip", obs_dim=3) if kind.startswith("wrong") else \
            _sb3_zip(tmp_path / "nan.zip", obs_dim=7, nan=True)
    good = _sb3_zip(tmp_path / "good.zip", obs_dim=7)  # the cart-pole's observation: passes the probe
    rc, err = _run([*FAST, "--policy", f"good={good}:smc_gym/CartPole-v0",
                    "--policy", f"broken={bad}:smc_gym/CartPole-v0", "--out", str(out)], capsys)
    assert rc == 2, err
    assert "--policy broken" in err and "--policy good" not in err and why in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert _intact(out) and _n_cached(out) == 0  # no episode of any entry ran


def test_good_user_entry_passes_the_probe_and_is_scored(tmp_path, capsys):
    out = tmp_path / "lb"
    good = _sb3_zip(tmp_path / "good.zip", obs_dim=7)
    rc, err = _run([*FAST, "--policy", f"good={good}:smc_gym/CartPole-v0", "--out", str(out)], capsys)
    assert rc == 0, err
    assert ",good," in (out / "leaderboard.csv").read_text()


# ------------------------------------------------------------------ a run that scores nothing
def test_run_that_scored_nothing_keeps_the_old_results(tmp_path, capsys, monkeypatch):
    import eval.leaderboard as L

    def all_fail(task):
        return {"key": task.key(), "task": dataclasses.asdict(task), "status": "error",
                "error": "RuntimeError: simulated failure", "metrics": {}, "trace": None}

    monkeypatch.setattr(L, "run_episode", all_fail)
    out = _results(tmp_path / "lb")
    rc, err = _run([*FAST, "--out", str(out)], capsys)
    assert rc != 0, err
    assert "nothing" in err.lower() and "Traceback" not in err
    assert _intact(out)


# ------------------------------------------------------------------------------- --out
def _assert_out_refused(out: Path, capsys, before: dict[Path, bytes]) -> None:
    rc, err = _run([*FAST, "--out", str(out)], capsys)
    assert rc == 2, err
    assert "--out" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for p, data in before.items():
        assert p.read_bytes() == data


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "results.txt"
    f.write_bytes(b"not a folder\n")
    _assert_out_refused(f, capsys, {f: f.read_bytes()})


def test_out_under_a_file(tmp_path, capsys):
    f = tmp_path / "results.txt"
    f.write_bytes(b"not a folder\n")
    _assert_out_refused(f / "lb", capsys, {f: f.read_bytes()})


@contextlib.contextmanager
def _read_only(d: Path):
    """A folder nobody can write to, root included: mode 0555 and, as root (who ignores the
    mode), the immutable attribute (chattr +i). Skips if the file system cannot do either."""
    os.chmod(d, 0o555)
    immutable = False
    if os.geteuid() == 0:
        immutable = subprocess.run(["chattr", "+i", str(d)], capture_output=True).returncode == 0
    try:
        probe = d / ".can-i-write"
        try:
            probe.write_text("x")
        except OSError:
            pass
        else:
            probe.unlink()
            pytest.skip("cannot make a read-only folder here (root without chattr +i)")
        yield d
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(d)], check=True)
        os.chmod(d, 0o755)


def test_out_read_only_folder(tmp_path, capsys):
    out = _results(tmp_path / "lb")
    before = {out / n: (out / n).read_bytes() for n in OLD}
    with _read_only(out):
        _assert_out_refused(out, capsys, before)
