"""The typed settings of every env: one frozen dataclass per env (:class:`smc_gym.config.Settings`).

A setting is followed from ``gym.make(id, name=value)`` to the equation through one field
here: its type, default, allowed range and unit (the :func:`~smc_gym.config.setting`'s
:class:`~smc_gym.config.Param`), then ``env.cfg.<name>`` in the env's ``_configure`` /
``_sample_params``. Conventions, the same for every env: ``math.inf`` means off / no limit /
never; ``None`` passed to ``gym.make`` means "not given" (the scenario's value, else the
default below); a default of ``None`` is documented per field. ``"random"`` (where allowed)
draws the value per episode from the range the env card gives.
"""

from __future__ import annotations

from dataclasses import dataclass

from smc_gym.config import Settings, setting
from smc_gym.dynamics import qtr as qd
from smc_gym.dynamics import usv as dyn

#: action Box bound (N m) of the QTR with ``torque_limit=math.inf``: finite, never reached (peak ~1.7 kN m)
NO_CLIP_BOUND = 1.0e4


@dataclass(frozen=True)
class QTRSettings(Settings):
    """``smc_gym/QTRAttitude-v0`` (docs/qtr.md)."""

    variant: str = setting("choice", "reconstructed", "reconstructed | paper_literal (printed dynamics)",
                           choices=("reconstructed", "paper_literal"))
    dynamics: str | None = setting("choice", None, "rigid_body | printed; None follows variant",
                                   choices=qd.FORMS, allow_none=True)
    inertia_scale: float | str = setting("float", 1.12, "true/nominal factor on Ixx, Iyy, Izz, Ixz (-)",
                                         low=0.1, high=10.0, extra_choices=("random",))
    disturbance_scale: float | str = setting("float", 1.0, "factor on Delta M(t) (-; Delta M in N m)",
                                             low=0.0, high=100.0, extra_choices=("random",))
    disturbance_entry: str = setting("choice", "torque", "where Delta M enters", choices=("torque", "acceleration"))
    noise_std_deg: float = setting("float", 0.05, "angle measurement noise std (deg)", low=0.0, high=10.0)
    measurement_filter: bool = setting("bool", True, "apply the 50/(s+50) filter to the measured angles")
    torque_limit: float = setting("float", 50.0, "per-axis torque clip (N m); math.inf = no clip",
                                  low=1e-6, high=NO_CLIP_BOUND, inf_off=True)


@dataclass(frozen=True)
class HoverSettings(Settings):
    """``smc_gym/QuanserHover3DOF-v0`` (docs/hover.md)."""

    action_mode: str = setting("choice", "torque", "torque: body torques (N m); voltage: motor voltages (V)",
                               choices=("torque", "voltage"))
    variant: str = setting("choice", "reconstructed", "defaults of mass_matrix, actuator_constants, voltage_limit",
                           choices=("reconstructed", "paper_literal"))
    mass_matrix: str | None = setting("choice", None, "exact (Psi^T J Psi) or printed M22; None = variant's",
                                      choices=("exact", "printed"), allow_none=True)
    actuator_constants: str | None = setting("choice", None, "Kf, Kt source; None = variant's",
                                             choices=("quanser_manual", "paper_table1"), allow_none=True)
    voltage_limit: float | None = setting("float", None, "motor voltage clip (V); math.inf = no clip; None = variant's",
                                          low=1e-9, allow_none=True, inf_off=True)
    yaw_sign: int = setting("choice", 1, "+1: front/back pair gives +tau_psi", choices=(1, -1))
    bias_voltage: float = setting("float", 0.0, "allocation bias: T_cmd = 4 Kf bias (V)", low=-1e3, high=1e3)
    encoder_counts: float = setting("int", 8192, "encoder counts per revolution; math.inf = ideal angles",
                                    low=1, inf_off=True)
    rate_filter_wc: float = setting("float", 50.0, "rate-estimate filter corner (rad/s); math.inf = true rates",
                                    low=1e-9, inf_off=True)
    motor_tau: float | None = setting("float", None, "first-order motor lag (s); None = no lag", low=1e-9,
                                      allow_none=True)
    failed_motor: int = setting("choice", 1, "motor disabled at motor_off_time (1 back, 2 right, 3 front, 4 left)",
                                choices=(1, 2, 3, 4))
    motor_off_time: float | None = setting("float", None,
                                           "failed_motor gives 0 V for t_k >= this (s); math.inf = never",
                                           low=0.0, allow_none=True, inf_off=True)
    added_mass: float = setting("float", 0.115, "point mass at the front motor tip (kg)", low=0.0, high=10.0)
    mass_time: float | None = setting("float", None, "the added mass is attached for t_k >= this (s); math.inf = never",
                                      low=0.0, allow_none=True, inf_off=True)
    pushes: bool = setting("bool", False, "half-sine manual pushes (docs/hover.md#manual-pushes)")
    push_mode: str = setting("choice", "fixed", "fixed train of docs/hover.md#manual-pushes or random per episode",
                             choices=("fixed", "random"))
    push_amplitude: tuple[float, float, float] = setting("vector", (0.10, 0.10, 0.03),
                                                         "pulse amplitudes roll, pitch, yaw (N m)", low=0.0, length=3)
    push_window: tuple[float, float] = setting("vector", (30.0, 44.0), "random pulse start times ~ U[a, b] (s)",
                                               low=0.0, length=2)
    inertia_scale: float | str = setting("float", 1.0, "true J = scale x nominal J (-)", low=0.01, high=100.0,
                                         extra_choices=("random",))
    disturbance_scale: float | str = setting("float", 1.0, "scale of pushes and gext_bias (-)", low=0.0, high=100.0,
                                             extra_choices=("random",))
    gext_bias: tuple[float, float, float] = setting("vector", (0.0, 0.0, 0.0), "constant Gamma_ext (N m)",
                                                    low=-100.0, high=100.0, length=3)


@dataclass(frozen=True)
class CartPoleSettings(Settings):
    """``smc_gym/CartPole-v0`` (docs/cartpole.md)."""

    uncertainty_scale: float | str = setting("float", 1.0, "scale of Delta_f, Delta_g (-)", low=0.0, high=10.0,
                                             extra_choices=("random",))
    disturbance_scale: float | str = setting("float", 1.0, "scale of d(t) = sin t (-)", low=0.0, high=10.0,
                                             extra_choices=("random",))
    track_limit: float | None = setting("float", None, "terminate when |x_c| exceeds it (m); math.inf = no limit",
                                        low=0.0, allow_none=True, inf_off=True)


@dataclass(frozen=True)
class USVSettings(Settings):
    """``smc_gym/USVFormation-v0`` and the PettingZoo env (docs/usv.md)."""

    disturbance_scale: float | str = setting("float", 1.0, "scale of tau_w and Deltad (-)", low=0.0, high=10.0,
                                             extra_choices=("random",))
    deltaD_mode: str = setting("choice", "vector", "reading of Deltad (docs/usv.md#disturbances-and-uncertainty, "
                               "docs/usv.md#uncertain-damping)", choices=dyn.DELTAD_MODES)
