"""Helpers several test modules share: ``from helpers import ...`` (pytest puts tests/, which
has no ``__init__.py``, on ``sys.path`` for the modules in it)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# a small valid cart-pole scenario as plain data (tests read it and build variants of it with
# ``{**CART_SCENARIO, key: value}``; never change it in place)
CART_SCENARIO = {
    "name": "mine",
    "plant": "cartpole",
    "duration": 0.5,
    "initial_state": {"fixed": [0.1, 0, 0, 0]},
    "reference": {"type": "sine", "amplitude": [0.5], "omega": [2.0]},
}


def load_script(name: str):
    """``scripts/<name>.py`` as a module (scripts/ is not a package), loaded once."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def residual_lockstep(model, wrapped, base, pol, seed: int, steps: int = 50) -> tuple[list, list]:
    """SB3's ``model`` on the residual env ``wrapped`` and ``pol`` on the plain env ``base``,
    side by side from ``reset(seed)`` for up to ``steps`` steps (the first to end stops both).

    Returns per step |u_wrapped - u_base| (the two controls) and |u_wrapped - u_base_action|
    (the residual's own share of the wrapped control)."""
    obs_w, _ = wrapped.reset(seed=seed)
    obs_b, _ = base.reset(seed=seed)
    pol.reset()
    diffs, residuals = [], []
    for _ in range(steps):
        a, _ = model.predict(obs_w, deterministic=True)
        obs_w, _, term, trunc, info_w = wrapped.step(a)
        obs_b, _, _, _, info_b = base.step(pol.act(obs_b))
        diffs.append(abs(float(info_w["control"][0] - info_b["control"][0])))
        residuals.append(abs(float(info_w["control"][0] - info_w["base_action"][0])))
        if term or trunc:
            break
    return diffs, residuals


def cartpole_paper_ranking(out: Path, policy: str) -> dict:
    """``--policy policy`` on the cart-pole paper suite (quick, 1 worker, no plots) into ``out``:
    the ranking rows by entry name."""
    from eval.leaderboard import LeaderboardConfig, run_leaderboard

    res = run_leaderboard(LeaderboardConfig(
        envs=["cartpole"], suite="paper", quick=True, workers=1, plots=False, out=str(out),
        policies=[policy],
    ), progress=False)
    return {r["entry"]: r for r in res.envs["smc_gym/CartPole-v0"]["suites"]["paper"]["ranking"]}


def usv_edge_scenario(name: str = "usv_edge_test"):
    """A USV formation whose follower 1 starts 0.2-1 m south of the north state bound (1e5 m)
    heading north at 3 m/s: each env leaves the bounds (divergence, then autoreset in a vector
    env) after its own number of steps."""
    import math

    from smc_gym.scenarios.base import UniformState
    from smc_gym.scenarios.usv import formation_scenario

    x0 = [1e5 - 1.0, 3.0, 0.0, 3.0, 0.0, 0.0, -1.0, -5.0, math.pi, 0.0, 0.0, 0.0]
    hi = list(x0)
    hi[0] = 1e5 - 0.2
    return formation_scenario(
        name, ((0, 0, 0), (1, 0, 1), (1, 1, 0)), ((-48**0.5, 4.0, 0.0), (-48**0.5, -4.0, 0.0)),
        UniformState(tuple(x0), tuple(hi)), duration=1.0, settings={"disturbance_scale": "random"},
    )
