"""Cart-pole scenarios (docs/cartpole.md#scenarios). State order [theta, thetadot, x_c, x_cdot]."""

from __future__ import annotations

from smc_gym.scenarios.base import (
    ConstantReference,
    FixedState,
    Scenario,
    SineReference,
    UniformState,
)

DEFAULT = "cartpole_paper_case1"

_X0 = FixedState((0.2, 0.0, 0.0, 0.0))  # [C] theta(0) = 0.2 rad: e(0) != 0 in both cases
_X0_ZERO = FixedState((0.0, 0.0, 0.0, 0.0))
_X0_RAND = UniformState((-0.3, -0.5, 0.0, 0.0), (0.3, 0.5, 0.0, 0.0))

_CASES = {
    "cartpole_paper_case1": (ConstantReference((0.0,)), "regulation to theta_d = 0 (paper case 1)"),
    # theta_d = sin t, thetadot_d = cos t, thetaddot_d = -sin t (paper case 2)
    "cartpole_paper_case2": (SineReference((1.0,), (1.0,)), "tracking theta_d = sin t (paper case 2)"),
}

SCENARIOS: dict[str, Scenario] = {}
for _name, (_ref, _desc) in _CASES.items():
    SCENARIOS[_name] = Scenario(_name, "cartpole", 10.0, _X0, _ref, {}, "1", _desc + ", theta(0) = 0.2 rad")
    SCENARIOS[_name + "_nominal"] = Scenario(
        _name + "_nominal", "cartpole", 10.0, _X0, _ref, {"uncertainty_scale": 0.0}, "1",
        _desc + ", nominal plant (Delta_f = Delta_g = 0)",
    )
    SCENARIOS[_name + "_zero_start"] = Scenario(
        _name + "_zero_start", "cartpole", 10.0, _X0_ZERO, _ref, {}, "1", _desc + ", theta(0) = 0 (singularity guard)"
    )
    SCENARIOS[_name + "_randomized"] = Scenario(
        _name + "_randomized", "cartpole", 10.0, _X0_RAND, _ref, {}, "1",
        _desc + ", theta(0) ~ U(-0.3, 0.3), thetadot(0) ~ U(-0.5, 0.5)", random=True,
    )

# Training / held-out evaluation: random initial state, reference case, and per-episode
# disturbance and uncertainty magnitudes (drawn by the env from these ranges).
for _name, (_ref, _desc) in _CASES.items():
    SCENARIOS[_name + "_train"] = Scenario(
        _name + "_train", "cartpole", 10.0, _X0_RAND, _ref,
        {"uncertainty_scale": "random", "disturbance_scale": "random"}, "1",
        _desc + ", random start, uncertainty_scale ~ U[0, 1.5], disturbance_scale ~ U[0, 2]", random=True,
    )
