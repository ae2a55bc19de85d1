"""Quanser 3-DOF Hover scenarios (docs/hover.md#scenarios).

State order [phi, theta, psi, phidot, thetadot, psidot] (rad, rad/s). Robustness events are
settings the env reads (``motor_off_time``, ``mass_time``, ``pushes``), decided once per
control step from t_k (docs/hover.md#integration-and-event-timing); they never hold code.
"""

from __future__ import annotations

import math

from smc_gym.scenarios.base import (
    ConstantReference,
    FixedState,
    Scenario,
    SineReference,
    UniformState,
)

DEFAULT = "hover_track"

_D = math.pi / 180.0
_W = 2.0 * math.pi / 25.0  # tracking frequency (rad/s), period 25 s [chosen]
# Theta_d = A sin(w t) with A = (10, 8, 12) deg [chosen phase: starts at zero]
TRACK = SineReference((10.0 * _D, 8.0 * _D, 12.0 * _D), (_W, _W, _W))
ZERO = ConstantReference((0.0, 0.0, 0.0))
_X0 = FixedState((0.0,) * 6)

SCENARIOS: dict[str, Scenario] = {
    "hover_stab_mstw_ic": Scenario(
        "hover_stab_mstw_ic", "hover", 20.0, FixedState((12 * _D, 10 * _D, -22 * _D, 0.0, 0.0, 0.0)), ZERO, {}, "1",
        "stabilization to 0 from the MSTW initial angles (12, 10, -22) deg (paper 4.1)",
    ),
    "hover_stab_stw_ic": Scenario(
        "hover_stab_stw_ic", "hover", 20.0, FixedState((8 * _D, 15 * _D, -21 * _D, 0.0, 0.0, 0.0)), ZERO, {}, "1",
        "stabilization to 0 from the STW initial angles (8, 15, -21) deg (paper 4.1)",
    ),
    "hover_track": Scenario(
        "hover_track", "hover", 50.0, _X0, TRACK, {}, "1",
        "tracking of sinusoids (10, 8, 12) deg, period 25 s, two periods (paper 4.2, Table 3)",
    ),
    "hover_motor_off": Scenario(
        "hover_motor_off", "hover", 30.0, _X0, TRACK, {"motor_off_time": 10.0}, "1",
        "tracking; motor `failed_motor` (default 1, back) forced to 0 V for t >= 10 s (paper 4.3, Figs. 7, 9)",
    ),
    "hover_mass_manual": Scenario(
        "hover_mass_manual", "hover", 60.0, _X0, TRACK, {"mass_time": 15.0, "pushes": True}, "1",
        "tracking; +115 g at the front motor tip at t = 15 s; half-sine pushes in 30-45 s (paper Figs. 8, 10)",
    ),
    # Training / held-out evaluation for residual RL: random start, random pushes inside the
    # episode, inertia and disturbance magnitudes drawn per episode.
    "hover_train": Scenario(
        "hover_train", "hover", 20.0,
        UniformState((-5 * _D, -5 * _D, -10 * _D, 0.0, 0.0, 0.0), (5 * _D, 5 * _D, 10 * _D, 0.0, 0.0, 0.0)),
        TRACK,
        {"pushes": True, "push_mode": "random", "push_window": (1.0, 18.0),
         "inertia_scale": "random", "disturbance_scale": "random"},
        "1",
        "tracking from a random start; 7 random pushes in 1-19 s; inertia_scale ~ U[0.85, 1.15], "
        "disturbance_scale ~ U[0, 2]",
        random=True,
    ),
}
