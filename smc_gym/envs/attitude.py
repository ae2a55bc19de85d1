"""What the attitude envs (QTR, hover) share: the reference block of their observations."""

from __future__ import annotations

# the desired roll/pitch/yaw, their rates and accelerations (the reference part of the obs)
REFERENCE_OBS_NAMES = (
    "phi_d [rad]", "theta_d [rad]", "psi_d [rad]",
    "phidot_d [rad/s]", "thetadot_d [rad/s]", "psidot_d [rad/s]",
    "phiddot_d [rad/s^2]", "thetaddot_d [rad/s^2]", "psiddot_d [rad/s^2]",
)
