"""QTR attitude scenarios (docs/qtr.md#scenarios).

State order [phi, p, theta, q, psi, r] (rad, rad/s); the reference is the three angles
[phi_d, theta_d, psi_d] (rad) with their two derivatives. Every scenario starts at rest at
x(0) = 0 and lasts 20 s (20 000 control steps of 1 ms).
"""

from __future__ import annotations

import math

from smc_gym.scenarios.base import ConstantReference, FixedState, RandomSteps, Scenario

DEFAULT = "qtr_step"

DEG = math.pi / 180.0
_X0 = FixedState((0.0,) * 6)
_STEP = ConstantReference((3.0 * DEG, 5.0 * DEG, 2.0 * DEG))  # paper section 7: 3 / 5 / 2 deg
_RANDOM = RandomSteps((0.0, 10.0), (-6.0 * DEG,) * 3, (6.0 * DEG,) * 3)  # [chosen] docs/qtr.md#scenarios

_DESC = "x(0) = 0, step to phi_d = 3, theta_d = 5, psi_d = 2 deg at t = 0"

SCENARIOS: dict[str, Scenario] = {
    "qtr_step": Scenario(
        "qtr_step", "qtr", 20.0, _X0, _STEP, {}, "1",
        _DESC + "; +12 % inertia, Delta M in N m, noise 0.05 deg std + 50/(s+50) filter (paper section 7)",
    ),
    "qtr_step_paper_scale": Scenario(
        "qtr_step_paper_scale", "qtr", 20.0, _X0, _STEP, {"disturbance_scale": DEG}, "1",
        _DESC + "; as qtr_step but Delta M scaled by pi/180 (a degree-unit simulation)",
    ),
    "qtr_step_clean": Scenario(
        "qtr_step_clean", "qtr", 20.0, _X0, _STEP,
        {"inertia_scale": 1.0, "disturbance_scale": 0.0, "noise_std_deg": 0.0, "measurement_filter": False},
        "1", _DESC + "; nominal inertia, no Delta M, no noise, no filter (regression only)",
    ),
    "qtr_random_steps": Scenario(
        "qtr_random_steps", "qtr", 20.0, _X0, _RANDOM, {}, "1",
        "x(0) = 0, per channel a step to U[-6, 6] deg at t = 0 and a new one at t = 10 s; as qtr_step",
        random=True,
    ),
    # Training / held-out evaluation for residual RL: random steps, random inertia factors
    # U[0.88, 1.12] per entry and a random Delta M scale U[0, 2] per episode.
    "qtr_train": Scenario(
        "qtr_train", "qtr", 20.0, _X0, _RANDOM, {"inertia_scale": "random", "disturbance_scale": "random"}, "1",
        "as qtr_random_steps with inertia_scale ~ U[0.88, 1.12] per entry and disturbance_scale ~ U[0, 2]",
        random=True,
    ),
}
