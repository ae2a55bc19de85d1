"""Attitude of a quad tilt-rotor in VTOL mode under inertia uncertainty, Delta M and noise."""

from __future__ import annotations

import math
from dataclasses import dataclass

from smc_gym import jit
from smc_gym.backend import SCALAR
from smc_gym.dynamics import qtr as qd
from smc_gym.envs.attitude import MEASURED_ANGLE_NAMES, REFERENCE_OBS_NAMES
from smc_gym.envs.base import SMCEnv
from smc_gym.envs.settings import NO_CLIP_BOUND, QTRSettings  # noqa: F401 - NO_CLIP_BOUND re-exported

DEG = math.pi / 180.0
INERTIA_RANGE = (0.88, 1.12)  # inertia_scale="random": one factor per entry per episode
DS_RANGE = (0.0, 2.0)  # disturbance_scale="random"
FILTER_WC = 50.0  # measurement filter 50 / (s + 50) (rad/s), paper section 7


@dataclass(frozen=True)
class QTREpisode:
    """True parameters of one episode."""

    inertia_scale: tuple[float, float, float, float]  # factors on Ixx, Iyy, Izz, Ixz (-)
    disturbance_scale: float  # factor on Delta M(t) (-)


class QTRAttitudeEnv(SMCEnv):
    """## Description

    Attitude control of a quad tilt-rotor (QTR) in helicopter mode, after H. Liu, H. Wang,
    J. Sun, "Novel Logarithmic Non-Singular Terminal Sliding Mode and Its Application in
    Attitude Control of QTR", J. Harbin Inst. Technol. 26(5), 2019
    (``docs/qtr.md``). The three body moments are the input (the paper gives no actuator
    constants); the task is to track roll/pitch/yaw commands (3 / 5 / 2 deg in the paper)
    from noisy, low-pass-filtered angle measurements only (no rate sensor).

    ## Dynamics

    Paper eq. 1 with the small-angle kinematics phidot = p, thetadot = q, psidot = r:
    ``xdot_(2k) = f_k(omega) + [g (u + tau_d)]_k``, in :mod:`smc_gym.dynamics.qtr`.
    ``dynamics="rigid_body"`` (default) is exactly omegadot = J^-1 (tau - omega x J omega)
    (docs/qtr.md#rigid-body-form); ``"printed"`` uses the paper's printed f1, f3 and g33 = Ixz/Gamma
    (docs/qtr.md#printed-form, typos kept). Nominal Ixx = 4.782, Iyy = 3.258, Izz = 2.837, Ixz =
    0.032 kg m^2. RK4 at the control period dt = 1 ms (one sub-step), torque held (ZOH), Delta M(t)
    evaluated at the RK4 stage times.

    ## Action Space

    ``Box(-50, 50, (3,), float64)``: rolling, pitching, yawing moments [L, M, N] (N m) about
    body x (forward), y (right), z (down). Finite actions outside the Box are clipped (the
    clip is the actuator limit ``torque_limit``); with ``torque_limit=math.inf`` the Box is
    +-1e4 N m (finite so that samplers and wrappers work; never reached). Wrong shape,
    non-numeric, NaN or inf raise ``ValueError``.

    ## Observation Space

    ``Box(-inf, inf, (15,), float64)``:

    | idx | observation | unit |
    | --- | --- | --- |
    | 0-2 | y: measured roll, pitch, yaw (noisy, filtered by 50/(s+50)) | rad |
    | 3-5 | phi_d, theta_d, psi_d | rad |
    | 6-8 | their first derivatives | rad/s |
    | 9-11 | their second derivatives | rad/s^2 |
    | 12-14 | torque applied over the previous step [L, M, N] (after the clip; 0 at reset) | N m |

    Rates are not measured: a controller estimates them (the baselines with an ESO). The true
    state is ``info["state"]`` = [phi, p, theta, q, psi, r] (rad, rad/s).

    ## Disturbances

    * Inertia: the plant uses ``inertia_scale`` x nominal on all four of Ixx, Iyy, Izz, Ixz
      (default 1.12, i.e. +12 %, docs/qtr.md#inertia-uncertainty); ``"random"`` draws one U[0.88,
      1.12] factor per entry per episode. Controllers get the nominal model (``env.nominal``).
    * Delta M(t) = [3 sin 0.9t + 6 cos 0.2t, 2 sin 0.3t + 7 cos 0.6t, 6 sin 0.7t + 2 cos 0.5t]
      times ``disturbance_scale`` (default 1, N m; ``"random"``: U[0, 2] per episode), added
      to the body torque (``disturbance_entry="torque"``) or directly to the angular
      accelerations in rad/s^2 (``"acceleration"``).
    * Measurement: per step one draw of 3 standard normals (roll, pitch, yaw) times
      ``noise_std_deg`` (deg std, default 0.05) added to the true angle, then (if
      ``measurement_filter``) the exact ZOH filter y_k = a y_(k-1) + (1 - a)(angle_k + n_k),
      a = exp(-50 dt), y_(-1) = initial angle; without the filter y_k = angle_k + n_k.

    ``info["disturbance"]`` = [sigma_true (3, rad/s^2), tau_d (3)] at the info instant
    (t_(k+1), x(t_(k+1)) and the torque u_k just applied): sigma_true = f_true - f_nom +
    (g_true - g_nom) u + g_true tau_d (docs/qtr.md#disturbance-torque, the composite disturbance the
    ESO estimates) and tau_d = scale x Delta M(t) (N m; rad/s^2 for the acceleration entry).
    ``info["sigma_true"]`` repeats the first three. :meth:`composite_disturbance` evaluates
    the same at any (t, x, u) (the logs of docs/qtr.md#metrics-and-logs use (t_k, x(t_k), u_k)).

    ## Rewards

    ``r_k = -dt [ sum_c e_c^2 + 1e-4 sum_c u_c^2 + 1e-3 sum_c (u_c,k - u_c,k-1)^2 ]`` with
    e the true angle error in deg at t_(k+1) and u in N m: the ISE in deg^2 s plus small
    effort and chattering penalties.

    ## Starting State

    x(0) = 0 (at rest, level) in every scenario.

    ## Episode End

    Terminated when |phi|, |theta| or |psi| exceeds 90 deg or a rate exceeds 1e3 rad/s
    (``info["diverged"] = True``, ``info["termination"] = "state_bounds"``), or on a
    non-finite state. Truncated at the scenario's duration (20 s = 20 000 steps).

    ## Arguments

    ``gym.make("smc_gym/QTRAttitude-v0", scenario="qtr_step", dt=0.001, duration=None,
    variant=None, dynamics=None, inertia_scale=None, disturbance_scale=None,
    disturbance_entry=None, noise_std_deg=None, measurement_filter=None,
    torque_limit=None, render_mode=None)``. None means "the scenario's value" for every
    argument (defaults of the paper scenario: variant "reconstructed", inertia 1.12,
    disturbance 1.0, entry "torque", noise 0.05 deg, filter on, torque limit 50 N m).
    ``dynamics=None`` follows ``variant`` ("paper_literal" -> "printed", else "rigid_body");
    an explicit ``dynamics`` wins. ``torque_limit=math.inf`` removes the clip (Box +-1e4 N m;
    the string ``"none"`` is a deprecated alias; ``torque_limit=None`` no longer removes it).
    Scenarios: ``qtr_step`` (default), ``qtr_step_paper_scale``, ``qtr_step_clean``,
    ``qtr_random_steps``, ``qtr_train``.

    ## Version History

    * v0: initial release (docs/qtr.md). ``torque_limit=None`` now means the scenario's
      value; no clip is ``math.inf`` (``"none"`` deprecated); same default trajectories.
    """

    env_id = "smc_gym/QTRAttitude-v0"
    plant = "qtr"
    state_names = ("phi [rad]", "p [rad/s]", "theta [rad]", "q [rad/s]", "psi [rad]", "r [rad/s]")
    obs_names = (
        *MEASURED_ANGLE_NAMES,
        *REFERENCE_OBS_NAMES,
        "L_prev [N m]", "M_prev [N m]", "N_prev [N m]",
    )
    action_names = ("L [N m]", "M [N m]", "N [N m]")
    position_index = (0, 2, 4)
    default_dt = 0.001
    default_substeps = 1
    noise_dim = 3
    state_bounds = (0.5 * math.pi, 1e3, 0.5 * math.pi, 1e3, 0.5 * math.pi, 1e3)
    info_after = (("sigma_true", 3),)  # the true lumped disturbance (rad/s^2), disturbance[:3]
    settings_type = QTRSettings  # smc_gym/envs/settings.py: every setting, its type, range and unit
    schema = QTRSettings.schema()

    # ------------------------------------------------------------------------------ hooks
    def _configure(self) -> None:
        c = self.cfg
        form = c.dynamics
        if form is None:
            form = "printed" if c.variant == "paper_literal" else "rigid_body"
        self.dynamics = form
        self._nominal = qd.QTRParams(form=form)
        self._nom_model = self._nominal.model
        self.torque_limit = None if c.torque_limit == math.inf else c.torque_limit  # None: no clip
        self._a = math.exp(-FILTER_WC * self.dt) if c.measurement_filter else 0.0
        self._sd = c.noise_std_deg * DEG
        self._torque_entry = c.disturbance_entry == "torque"
        self._dist_cache: tuple = (None, None)
        self._kernel = None  # smc_gym.dynamics.qtr_kernel.Stepper of the episode (compiled path only)
        self._dist_at: tuple | None = None  # (t, x, u, ep, value): info's disturbance the compiled step computed
        self.jit = jit.enabled()  # compiled RK4 of the plant, one env or a batch (same floats), see smc_gym.jit

    def action_high(self):
        lim = NO_CLIP_BOUND if self.torque_limit is None else self.torque_limit
        return (lim, lim, lim)

    def _sample_params(self, rng):
        s = self.cfg.inertia_scale
        s = tuple(rng.uniform(*INERTIA_RANGE, size=4).tolist()) if s == "random" else (s,) * 4
        ds = self.cfg.disturbance_scale
        if ds == "random":
            ds = float(rng.uniform(*DS_RANGE))
        return QTREpisode(s, ds)

    def _scales(self, ep):
        """(ds, da): Delta M factor as a torque (N m) and as an acceleration (rad/s^2)."""
        return (ep.disturbance_scale, 0.0) if self._torque_entry else (0.0, ep.disturbance_scale)

    def _true_model(self, ep) -> qd.QTRModel:
        n = self._nominal
        s = ep.inertia_scale
        return qd.model_of(n.Ixx * s[0], n.Iyy * s[1], n.Izz * s[2], n.Ixz * s[3], n.form)

    def _deriv_fn(self, ep, xp):
        ds, da = self._scales(ep)
        return qd.QTRRHS(self._true_model(ep), ds, da, xp).f

    def _make_stepper(self, ep):
        self._dist_at = None
        if not self.jit:
            return None
        from smc_gym.dynamics import qtr_kernel  # imports numba: only when enabled

        ds, da = self._scales(ep)
        self._kernel = qtr_kernel.Stepper(self._true_model(ep), self._nom_model, ds, da, self.dt, self.substeps)
        return self._compiled_step

    def _compiled_step(self, t0, x, u) -> list:
        """The compiled RK4 (the same floats as ``rk4(self._f, ...)``), which also evaluates
        info's disturbance at the new state x(t_(k+1)) under u_k, at the time the step protocol
        will give it (t_(k+1) = (k + 1) dt, :mod:`smc_gym.envs.step`): one compiled call
        instead of ~4 us of Python per step. :meth:`_disturbance` uses it only when asked for
        exactly that (t, x, u) of this episode (a guess that misses costs nothing but the
        Python evaluation), so info's values never depend on the path."""
        t1 = (self._k + 1) * self.dt
        out = self._kernel.step(t0, x, u, t1)
        x1 = list(out[:6])
        self._dist_at = (t1, x1, u, self._ep, out[6:])
        return x1

    def _make_batch_stepper(self, ep_b, n: int):
        if not self.jit:
            return None
        from smc_gym.dynamics import qtr_kernel  # imports numba: only when enabled

        ds, da = self._scales(ep_b)
        return qtr_kernel.make_batch_stepper(self._true_model(ep_b), ds, da, n, self.dt, self.substeps)

    def _init_aux(self, x, ep, noise, xp):
        # y_(-1) = initial angle, then one filter update with the noisy angle at t_0
        a, b, sd = self._a, 1.0 - self._a, self._sd
        return [a * x[0] + b * (x[0] + sd * noise[0]),
                a * x[2] + b * (x[2] + sd * noise[1]),
                a * x[4] + b * (x[4] + sd * noise[2])]

    def _update_aux(self, aux, x, u, ep, noise, xp):
        a, b, sd = self._a, 1.0 - self._a, self._sd
        return [a * aux[0] + b * (x[0] + sd * noise[0]),
                a * aux[1] + b * (x[2] + sd * noise[1]),
                a * aux[2] + b * (x[4] + sd * noise[2])]

    def _observe(self, t, x, aux, u, ref, ep, xp):
        r, rd, rdd = ref
        return [aux[0], aux[1], aux[2], r[0], r[1], r[2], rd[0], rd[1], rd[2],
                rdd[0], rdd[1], rdd[2], u[0], u[1], u[2]]

    def _reward(self, t, x, u, u_prev, ref, ep, xp):
        r = ref[0]
        e1, e2, e3 = (x[0] - r[0]) / DEG, (x[2] - r[1]) / DEG, (x[4] - r[2]) / DEG
        d1, d2, d3 = u[0] - u_prev[0], u[1] - u_prev[1], u[2] - u_prev[2]
        return -self.dt * (
            e1 * e1 + e2 * e2 + e3 * e3
            + 1e-4 * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
            + 1e-3 * (d1 * d1 + d2 * d2 + d3 * d3)
        )

    def _disturbance(self, t, x, u, ep, xp):
        """[sigma_true (3, rad/s^2), tau_d (3)] at (t, x, u); see the env card."""
        c = self._dist_at
        if c is not None and c[1] is x and c[2] is u and c[3] is ep and c[0] == t:
            return c[4]  # computed by the compiled step (the same floats)
        return self.composite_disturbance(t, x, u, ep, xp)

    def composite_disturbance(self, t, x, u, ep=None, xp=None) -> tuple:
        """(sigma_true (3, rad/s^2), tau_d (3)) of this episode at time t, state x, torque u.

        For logging and tests only (uses the true parameters); never for controllers.
        """
        ep = self._ep if ep is None else ep
        if self._dist_cache[0] is not ep:
            self._dist_cache = (ep, self._true_model(ep))
        ds, da = self._scales(ep)
        return qd.composite_disturbance(t, x, u, self._dist_cache[1], self._nom_model, ds, da, SCALAR if xp is None else xp)

    def _info_values(self, d):
        return d[:3]  # info["sigma_true"] (rad/s^2), after the _extra_info keys (info_after)

    def _extra_info(self):
        return {"inertia_scale": self._ep.inertia_scale, "disturbance_scale": self._ep.disturbance_scale}

    def _draw(self, canvas):
        """The tilt-rotor in 3-D at its attitude and the reference's (dashed), roll/pitch/yaw in
        deg over time (smc_gym.render)."""
        from smc_gym.render import draw_attitude

        x = self._x
        draw_attitude(canvas, "qtr", env_id=self.env_id, scenario=self.scenario.name, t=self._t,
                      angles=(x[0], x[2], x[4]), refs=self._ref[0], hist=self._history, idx=self.position_index)
