"""Quanser 3-DOF Hover attitude with the paper's robustness events."""

from __future__ import annotations

import math
from dataclasses import dataclass

from smc_gym import jit
from smc_gym.disturbances.sensors import quantize
from smc_gym.dynamics import hover as hv
from smc_gym.envs.attitude import MEASURED_ANGLE_NAMES, REFERENCE_OBS_NAMES
from smc_gym.envs.base import SMCEnv
from smc_gym.envs.settings import HoverSettings
from smc_gym.errors import ConfigError

DEG = math.pi / 180.0
TERMINATION_ANGLE = 45.0 * DEG  # |phi| or |theta| above it ends the episode (rad) [chosen, docs/hover.md#frames-states-and-units]
TORQUE_HIGH = hv.torque_authority()  # (1.123, 1.123, 0.346) N m: each axis at 24 V (manual constants)
IS_RANGE = (0.85, 1.15)  # inertia_scale="random" draws from here
DS_RANGE = (0.0, 2.0)  # disturbance_scale="random" draws from here
N_PULSES = 7
PULSE_WIDTH = 1.0  # s
# fixed push train of docs/hover.md#manual-pushes: (t0 [s], (roll, pitch, yaw) signs)
FIXED_PUSHES = (
    (31.0, (1, 0, 0)), (33.0, (0, 1, 0)), (35.0, (0, 0, 1)), (37.0, (-1, 0, 0)),
    (39.0, (0, -1, 0)), (41.0, (0, 0, -1)), (43.0, (1, 1, 1)),
)
E_SCALE = 5.0 * DEG  # tracking-error scale of the reward (rad)


PlantInput = hv.PlantInput  # the plant input of _actuate (defined with the plant, the compiled step builds it too)


@dataclass(frozen=True)
class HoverEpisode:
    """Per-episode true parameters and external torques (floats / float tuples, stackable)."""

    inertia_scale: float  # true J = scale x nominal J (-)
    disturbance_scale: float  # scales pushes and gext_bias (-)
    Jxx: float  # true inertias before any added mass (kg m^2)
    Jyy: float
    Jzz: float
    gext: tuple[float, float, float]  # constant Gamma_ext (N m), already scaled
    push_t0: tuple[float, ...]  # pulse start times (s)
    push_c: tuple[float, ...]  # cos(pi t0 / width)
    push_s: tuple[float, ...]  # sin(pi t0 / width)
    push_roll: tuple[float, ...]  # signed amplitudes (N m), already scaled
    push_pitch: tuple[float, ...]
    push_yaw: tuple[float, ...]


class QuanserHoverEnv(SMCEnv):
    """## Description

    Attitude of the Quanser 3 DOF Hover (a quadrotor frame on a 3-DOF pivot) as in M.
    Kahouadji et al., "Real-Time Attitude Control of 3 DOF Quadrotor UAV using Modified Super
    Twisting Algorithm", J. Franklin Inst. 2020 (``docs/hover.md``): make
    roll, pitch and yaw track Theta_d(t) through four motor voltages, with the paper's
    robustness experiments (motor failure, added mass, manual pushes) as scenarios.

    ## Dynamics

    Euler-Lagrange model ``Thetaddot = M^-1 [Psi^T Gamma_b - C Thetadot + Gamma_ext]``
    (paper eqs. 1, 3, 4) with ``M = Psi^T J Psi`` (``mass_matrix="exact"``; ``"printed"``
    uses the printed M22, docs/hover.md#mass-matrix-entries) and ``C = Psi^T J Psidot - Psi^T sk(J
    Psi Thetadot) Psi``, in :mod:`smc_gym.dynamics.hover`. Motors (paper eq. 2 reconstructed,
    docs/hover.md#thrust-and-torque-allocation): ``tau_phi = l Kf (V4 - V2)``, ``tau_theta = l Kf
    (V3 - V1)``, ``tau_psi = yaw_sign Kt (V1
    - V2 + V3 - V4)``, V = [back, right, front, left]. Jxx = Jyy = 0.0552, Jzz = 0.1104 kg m^2,
    l = 0.1969 m, Kf = 0.1188 N/V, Kt = 0.0036 N m/V (Quanser manual; paper Table 1's values
    with ``actuator_constants="paper_table1"``). RK4, one step per control period dt = 1 ms,
    voltages held (ZOH); pushes are evaluated at every RK4 stage, events once per step.
    With numba installed (``pip install "smc-gym[fast]"``) the actuators and the integration
    of a step run compiled in one call from the same equations
    (:func:`smc_gym.dynamics.hover.motor_voltages`, :func:`smc_gym.dynamics.hover.plant_deriv`;
    :func:`smc_gym.dynamics.hover_kernel.plant_step`) and give the same floats
    (:mod:`smc_gym.jit`; ``SMC_GYM_JIT``).

    ## Action Space

    ``action_mode="torque"`` (default): ``Box(-(1.123, 1.123, 0.346), (1.123, 1.123, 0.346),
    (3,), float64)``, the body torque command [tau_phi, tau_theta, tau_psi] (N m) (each
    axis' authority at 24 V with the others idle). The command is clipped to the Box,
    allocated to voltages (V = B^-1 [4 Kf bias_voltage, tau]), each voltage clipped to
    +-``voltage_limit``, the failed motor forced to 0 V after ``motor_off_time``, then the
    optional first-order lag ``motor_tau``. ``action_mode="voltage"``: ``Box(-24, 24, (4,))``,
    the motor voltages [V1 back, V2 right, V3 front, V4 left] (V) (Box +-1e6 V when
    ``voltage_limit=math.inf``). In both modes ``info["control"]`` is the body torque (N m, 3
    values) that the *applied* voltages produce, and ``info["voltage"]`` the applied
    voltages (V, 4 values). Wrong shape, non-numeric, NaN or inf actions raise ``ValueError``.

    ## Observation Space

    ``Box(-inf, inf, (19,), float64)``:

    | idx | observation | unit |
    | --- | --- | --- |
    | 0-2 | Theta_m: encoder roll, pitch, yaw (quantized, 8192 counts/rev) | rad |
    | 3-5 | Thetadot_m: filtered backward difference of Theta_m (wc = 50 rad/s) | rad/s |
    | 6-8 | Theta_d(t) | rad |
    | 9-11 | Thetadot_d(t) | rad/s |
    | 12-14 | Thetaddot_d(t) | rad/s^2 |
    | 15-18 | last applied voltages V1 (back), V2 (right), V3 (front), V4 (left) | V |

    Measurement (docs/hover.md#measurement): ``Theta_m = q round(Theta / q)``, q = 2 pi /
    ``encoder_counts``; ``Thetadot_m,k = a Thetadot_m,k-1 + (1 - a)(Theta_m,k - Theta_m,k-1) / dt``,
    a = exp(-wc dt), Thetadot_m,0 = 0. The true state is ``info["state"]``.

    ## Disturbances

    Scenario events (docs/hover.md#disturbances-uncertainty-and-measurement), each decided once per
    step from t_k (on from step round(t_event / dt)): motor ``failed_motor`` gives 0 V for t_k >=
    ``motor_off_time`` (allocation not informed); a point mass ``added_mass`` (115 g) at the front
    motor tip for t_k >= ``mass_time`` adds m_a diag(0, l^2, l^2) to J and the body gravity torque
    m_a g l [0, -c(phi)c(theta), s(phi)c(theta)]; ``pushes``: half-sine generalized torques
    ``A sin(pi (t - t0))`` on [t0, t0 + 1) s, A = ``push_amplitude`` = (0.10, 0.10, 0.03) N m,
    the fixed train of docs/hover.md#manual-pushes (t0 = 31, 33, ..., 43 s) or,
    ``push_mode="random"``, 7 pulses drawn at reset (start ~ U[``push_window``], axis in {roll,
    pitch, yaw, all}, random sign, amplitude factor U[0.5, 1.5]). ``gext_bias``: constant Gamma_ext
    (N m). Pushes and bias are scaled by ``disturbance_scale``; true J = ``inertia_scale`` x nominal
    J (``"random"`` draws U[0.85, 1.15] / U[0, 2] per episode). ``info["disturbance"]`` (6 values,
    at ``info["t"]``): Gamma_ext (roll, pitch, yaw; N m, Euler coordinates) and the body
    gravity torque of the added mass (x, y, z; N m, zero before ``mass_time``).

    ## Rewards

    ``r_k = -dt [ sum_i (e_i / 5 deg)^2 + 0.01 sum_i (tau_i / tau_max,i)^2 + 0.1 sum_i
    ((tau_i,k - tau_i,k-1) / tau_max,i)^2 ]`` with e = Theta - Theta_d (true angles at
    t_(k+1)) and tau the applied body torque: tracking error with small effort and
    chattering penalties.

    ## Starting State

    From the scenario: (12, 10, -22) deg or (8, 15, -21) deg at rest (stabilization), zero
    (tracking and robustness), U(+-5, +-5, +-10) deg (``hover_train``). Theta_m,0 is its
    quantization, Thetadot_m,0 = 0, the applied voltages 0.

    ## Episode End

    Terminated when |phi| or |theta| > 45 deg (mechanical stops; ``info["termination"] =
    "task"``) or on divergence. Truncated at the scenario's duration: 20 s
    (``hover_stab_*``, ``hover_train``), 50 s (``hover_track``), 30 s (``hover_motor_off``),
    60 s (``hover_mass_manual``), at 1 kHz.

    ## Arguments

    ``gym.make("smc_gym/QuanserHover3DOF-v0", scenario="hover_track", dt=0.001,
    duration=None, action_mode="torque", variant="reconstructed", mass_matrix=None,
    actuator_constants=None, voltage_limit=None, yaw_sign=1, bias_voltage=0.0,
    encoder_counts=8192, rate_filter_wc=50.0, motor_tau=None, failed_motor=1,
    motor_off_time=None, mass_time=None, added_mass=0.115, pushes=None, push_mode=None,
    push_amplitude=(0.1, 0.1, 0.03), push_window=None, inertia_scale=None,
    disturbance_scale=None, gext_bias=(0, 0, 0), render_mode=None)``.
    None means "the scenario's value" for every argument (or the ``variant``'s, for
    ``mass_matrix``, ``actuator_constants``, ``voltage_limit``; a setting that neither sets is
    off: no motor lag, no motor failure, no added mass). ``variant="paper_literal"`` = printed
    M22 + Table 1 constants + no voltage limit. ``math.inf`` turns a setting off where the
    original spec wrote ``None`` for "off" (docs/hover.md#code-beyond-the-spec):
    ``voltage_limit=math.inf`` (no clip), ``encoder_counts=math.inf`` (ideal angles),
    ``rate_filter_wc=math.inf`` (true rates), ``motor_off_time=math.inf`` / ``mass_time=math.inf``
    (never, also in a scenario that sets them). The string ``"none"`` is a deprecated alias of
    ``math.inf``.

    ## Version History

    * v0: initial release (docs/hover.md). Off is ``math.inf`` (``"none"`` deprecated); same
      trajectories.
    """

    env_id = "smc_gym/QuanserHover3DOF-v0"
    plant = "hover"
    state_names = ("phi [rad]", "theta [rad]", "psi [rad]", "phidot [rad/s]", "thetadot [rad/s]", "psidot [rad/s]")
    obs_names = (
        *MEASURED_ANGLE_NAMES,
        "phidot_m [rad/s]", "thetadot_m [rad/s]", "psidot_m [rad/s]",
        *REFERENCE_OBS_NAMES,
        "V1 [V]", "V2 [V]", "V3 [V]", "V4 [V]",
    )
    action_names = ("tau_phi [N m]", "tau_theta [N m]", "tau_psi [N m]")
    position_index = (0, 1, 2)
    default_dt = 0.001
    default_substeps = 1
    state_bounds = (2 * math.pi, 2 * math.pi, 1e3, 1e3, 1e3, 1e3)
    info_arrays = (("voltage", 4),)  # applied motor voltages (V), from _info_values
    settings_type = HoverSettings  # smc_gym/envs/settings.py: every setting, its type, range and unit
    schema = HoverSettings.schema()

    # ---------------------------------------------------------------------- configuration
    def _configure(self) -> None:
        c = self.cfg
        self.jit = jit.enabled()  # compiled RK4 of the plant (same floats), see smc_gym.jit
        literal = c.variant == "paper_literal"
        mm = c.mass_matrix or ("printed" if literal else "exact")
        ac = c.actuator_constants or ("paper_table1" if literal else "quanser_manual")
        vl = c.voltage_limit
        if vl is None:
            vl = math.inf if literal else hv.V_RATING
        # internally None = off (no clip, ideal angles, true rates, never)
        self.mass_matrix_mode, self.actuator_constants, self.voltage_limit = mm, ac, (None if vl == math.inf else float(vl))
        kf, kt = (hv.KF_MANUAL, hv.KT_MANUAL) if ac == "quanser_manual" else (hv.KF_TABLE1, hv.KT_TABLE1)
        self._nominal = hv.HoverParams(
            Kf=kf, Kt=kt, yaw_sign=float(c.yaw_sign), m22_printed=1.0 if mm == "printed" else 0.0,
            bias_voltage=c.bias_voltage,
        )
        self._true = self._nominal  # the actuators are known; J is scaled per episode
        p = self._nominal
        self._T_cmd = 4.0 * p.Kf * p.bias_voltage
        self._q = None if c.encoder_counts == math.inf else 2.0 * math.pi / c.encoder_counts
        self._a_rate = None if c.rate_filter_wc == math.inf else math.exp(-c.rate_filter_wc * self.dt)
        self._lag = None if c.motor_tau is None else 1.0 - math.exp(-self.dt / c.motor_tau)
        self._failed = int(c.failed_motor) - 1
        ma, l = c.added_mass, p.l
        self._dJ = ma * l * l  # inertia of the added mass about y and z (kg m^2)
        self._magl = ma * p.g * l  # its gravity torque scale (N m)
        self._half = 0.5 * self.dt  # events switch on at the first t_k >= t_event - dt/2
        self._torque_mode = c.action_mode == "torque"
        self._t_off = None if c.motor_off_time in (None, math.inf) else c.motor_off_time - self._half
        self._t_mass = None if c.mass_time in (None, math.inf) else c.mass_time - self._half
        self._no_ext = not c.pushes and not any(c.gext_bias)
        # the same settings as floats for hv.motor_voltages and the compiled step (inf / -1: off)
        inf = math.inf
        self._vlim = inf if self.voltage_limit is None else self.voltage_limit
        self._t_off_f = inf if self._t_off is None else self._t_off
        self._t_mass_f = inf if self._t_mass is None else self._t_mass
        self._lag_f = -1.0 if self._lag is None else self._lag
        self._k_rate = None if self._a_rate is None else (1.0 - self._a_rate) / self.dt
        if self.cfg.push_window[0] > self.cfg.push_window[1]:
            raise ConfigError(f"{self.env_id}: push_window must be (a, b) with a <= b, got {self.cfg['push_window']}")

    def action_high(self):
        if self.cfg.action_mode == "torque":
            return TORQUE_HIGH
        v = 1e6 if self.voltage_limit is None else self.voltage_limit
        return (v, v, v, v)

    def _sample_params(self, rng):
        c = self.cfg
        isc, dsc = c.inertia_scale, c.disturbance_scale
        if isc == "random":
            isc = float(rng.uniform(*IS_RANGE))
        if dsc == "random":
            dsc = float(rng.uniform(*DS_RANGE))
        amp = c.push_amplitude
        t0s, signs = [], []
        if c.pushes and c.push_mode == "fixed":
            t0s = [t0 for t0, _ in FIXED_PUSHES]
            signs = [[float(v) for v in sg] for _, sg in FIXED_PUSHES]
        elif c.pushes:
            a, b = c.push_window
            t0s = rng.uniform(a, b, N_PULSES).tolist()
            axis = rng.integers(0, 4, N_PULSES).tolist()
            sgn = rng.choice([-1.0, 1.0], N_PULSES).tolist()
            fac = rng.uniform(0.5, 1.5, N_PULSES).tolist()
            for ax, sg, fa in zip(axis, sgn, fac):
                signs.append([sg * fa * (ax == i or ax == 3) for i in range(3)])
        else:
            t0s = [0.0] * N_PULSES
            signs = [[0.0, 0.0, 0.0]] * N_PULSES
        w = math.pi / PULSE_WIDTH
        p = self._nominal
        return HoverEpisode(
            inertia_scale=isc,
            disturbance_scale=dsc,
            Jxx=isc * p.Jxx,
            Jyy=isc * p.Jyy,
            Jzz=isc * p.Jzz,
            gext=tuple(dsc * g for g in c.gext_bias),
            push_t0=tuple(t0s),
            push_c=tuple(math.cos(w * t0) for t0 in t0s),
            push_s=tuple(math.sin(w * t0) for t0 in t0s),
            push_roll=tuple(dsc * amp[0] * s[0] for s in signs),
            push_pitch=tuple(dsc * amp[1] * s[1] for s in signs),
            push_yaw=tuple(dsc * amp[2] * s[2] for s in signs),
        )

    # ---------------------------------------------------------------------------- plant
    def _gext(self, t, ep, xp) -> list:
        """Gamma_ext(t) (N m): the pushes plus the constant bias (both already scaled)."""
        g0, g1, g2 = ep.gext
        if not self.cfg.pushes:
            z = t * 0.0
            return [g0 + z, g1 + z, g2 + z]
        p = hv.pulse_torque(t, ep.push_t0, ep.push_c, ep.push_s, ep.push_roll, ep.push_pitch, ep.push_yaw, PULSE_WIDTH, xp)
        return [p[0] + g0, p[1] + g1, p[2] + g2]

    def _plant_constants(self, ep) -> tuple:
        """The episode's :func:`~smc_gym.dynamics.hover.plant_constants`."""
        push = self.cfg.pushes
        return hv.plant_constants(ep.Jxx, ep.Jyy, ep.Jzz, self._dJ, self._magl, self._nominal.m22_printed, ep.gext, push,
                                  PULSE_WIDTH, *((ep.push_t0, ep.push_c, ep.push_s, ep.push_roll, ep.push_pitch,
                                                  ep.push_yaw) if push else ((),) * 6))

    def _deriv_fn(self, ep, xp):
        # u: the PlantInput of _actuate (torques + the step's mass decision)
        return hv.PlantRHS(self._plant_constants(ep), xp).f

    def _make_stepper(self, ep):
        if not self.jit:
            return None
        from smc_gym.dynamics import hover_kernel  # imports numba: only when enabled

        p = self._nominal
        act = (0.0 if self._torque_mode else 1.0, self._T_cmd, p.l, p.Kf, p.Kt, p.yaw_sign, self._vlim, self._t_off_f,
               self._failed, self._lag_f, self._t_mass_f)
        return hover_kernel.make_stepper(self._plant_constants(ep), act, self.dt, self.substeps)

    def _make_batch_stepper(self, ep_b, n: int):
        if not self.jit:
            return None
        from smc_gym.dynamics import hover_kernel  # imports numba: only when enabled

        return hover_kernel.make_batch_stepper(self._plant_constants(ep_b), n, self.dt, self.substeps)

    def _actuate(self, u, t, aux, ep, xp):
        """Allocation, voltage clip, motor event and lag, decided once at t_k
        (docs/hover.md#thrust-and-torque-allocation, docs/hover.md#motor-failure,
        docs/hover.md#actuators; :func:`~smc_gym.dynamics.hover.motor_voltages`).

        aux = [Theta_m (3), Thetadot_m (3), applied V (4)]; returns the body torque of the
        applied voltages (a :class:`PlantInput`, with the added-mass decision) and aux with
        the new applied voltages. With the jit on, the env's own step runs the same rules
        compiled, with the plant's RK4, in one call (``hover_kernel.Stepper.step_actuated``).
        """
        p = self._nominal
        if self._torque_mode:
            V = hv.allocate(self._T_cmd, u[0], u[1], u[2], p.l, p.Kf, p.Kt, p.yaw_sign)
        else:
            V = u
        V = hv.motor_voltages(V[0], V[1], V[2], V[3], t, self._vlim, self._t_off_f, self._failed, self._lag_f,
                              aux[6], aux[7], aux[8], aux[9], xp)
        _, tp, tt, ty = hv.body_torques(V[0], V[1], V[2], V[3], p.l, p.Kf, p.Kt, p.yaw_sign)
        out = PlantInput((tp, tt, ty))
        out.mass_on = self._mass_on(t)
        return out, [aux[0], aux[1], aux[2], aux[3], aux[4], aux[5], V[0], V[1], V[2], V[3]]

    def _mass_on(self, t):
        """1.0 when the added mass is attached during the step starting at t (else 0.0)."""
        return 0.0 * t if self._t_mass is None else hv.switched_on(t, self._t_mass)

    # -------------------------------------------------------------------------- sensors
    def _init_aux(self, x, ep, noise, xp):
        q = self._q
        th = [x[0], x[1], x[2]] if q is None else [quantize(x[i], q, xp) for i in range(3)]
        rates = [x[3], x[4], x[5]] if self._a_rate is None else [0.0 * x[i] for i in range(3)]
        return th + rates + [0.0 * x[0]] * 4

    def _update_aux(self, aux, x, u, ep, noise, xp):
        q = self._q
        if q is None:
            t0, t1, t2 = x[0], x[1], x[2]
        else:
            t0, t1, t2 = quantize(x[0], q, xp), quantize(x[1], q, xp), quantize(x[2], q, xp)
        a = self._a_rate
        if a is None:
            return [t0, t1, t2, x[3], x[4], x[5], aux[6], aux[7], aux[8], aux[9]]
        k = self._k_rate  # (1 - a) / dt
        return [t0, t1, t2, a * aux[3] + k * (t0 - aux[0]), a * aux[4] + k * (t1 - aux[1]),
                a * aux[5] + k * (t2 - aux[2]), aux[6], aux[7], aux[8], aux[9]]

    def _observe(self, t, x, aux, u, ref, ep, xp):
        r, rd, rdd = ref
        return [*aux[:6], *r, *rd, *rdd, *aux[6:]]

    # ----------------------------------------------------------------------------- task
    def _reward(self, t, x, u, u_prev, ref, ep, xp):
        r = ref[0]
        h0, h1, h2 = TORQUE_HIGH
        e0, e1, e2 = (x[0] - r[0]) / E_SCALE, (x[1] - r[1]) / E_SCALE, (x[2] - r[2]) / E_SCALE
        u0, u1, u2 = u[0] / h0, u[1] / h1, u[2] / h2
        d0, d1, d2 = (u[0] - u_prev[0]) / h0, (u[1] - u_prev[1]) / h1, (u[2] - u_prev[2]) / h2
        cost = e0 * e0 + e1 * e1 + e2 * e2 + 0.01 * (u0 * u0 + u1 * u1 + u2 * u2) + 0.1 * (d0 * d0 + d1 * d1 + d2 * d2)
        return -self.dt * cost

    def _termination(self, x, ref, xp):
        return (xp.abs(x[0]) > TERMINATION_ANGLE) | (xp.abs(x[1]) > TERMINATION_ANGLE)

    def _disturbance(self, t, x, u, ep, xp):
        """[Gamma_ext (3, N m, Euler coordinates), gravity torque of the added mass (3, N m, body)]."""
        z = 0.0 * t
        g = [z, z, z] if self._no_ext else self._gext(t, ep, xp)
        if self._t_mass is None:
            return g + [z, z, z]
        return g + hv.gravity_torque(x[0], x[1], self._mass_on(t) * self._magl, xp)

    def _info_values(self, d):
        return self._aux[6:10]  # info["voltage"]

    def _extra_info(self):
        t = self._t
        ep = self._ep
        # the event flags of _mass_on / motor_voltages at t (inf: never)
        return {
            "mass_attached": t >= self._t_mass_f,
            "motor_failed": t >= self._t_off_f,
            "inertia_scale": ep.inertia_scale,
            "disturbance_scale": ep.disturbance_scale,
        }

    def _draw(self, canvas):
        """The hover frame on its pivot in 3-D at its attitude and the reference's (dashed,
        front motor vermillion), roll/pitch/yaw in deg over time (smc_gym.render)."""
        from smc_gym.render import draw_attitude

        ev = self._extra_info()  # the info flags of the events (reads the state, draws nothing)
        events = [f"motor {self.cfg['failed_motor']} off"] if ev.get("motor_failed") else []
        events += ["added mass on"] if ev.get("mass_attached") else []
        draw_attitude(canvas, "hover", env_id=self.env_id, scenario=self.scenario.name, t=self._t, angles=self._x[:3],
                      refs=self._ref[0], hist=self._history, idx=self.position_index, extra=", ".join(events))
