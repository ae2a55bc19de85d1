"""What the attitude envs (QTR, hover) share: the measured angles and the reference block of
their observations."""

from __future__ import annotations

# the measured roll, pitch, yaw (the first entries of both observations)
MEASURED_ANGLE_NAMES = ("phi_m [rad]", "theta_m [rad]", "psi_m [rad]")

# the desired roll/pitch/yaw, their rates and accelerations (the reference part of the obs)
REFERENCE_OBS_NAMES = (
    "phi_d [rad]", "theta_d [rad]", "psi_d [rad]",
    "phidot_d [rad/s]", "thetadot_d [rad/s]", "psidot_d [rad/s]",
    "phiddot_d [rad/s^2]", "thetaddot_d [rad/s^2]", "psiddot_d [rad/s^2]",
)
