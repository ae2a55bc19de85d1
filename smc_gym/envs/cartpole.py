"""Inverted pendulum on a cart with the paper's uncertainty and disturbance."""

from __future__ import annotations

import math
from dataclasses import dataclass

from smc_gym import jit
from smc_gym.dynamics import cartpole as cp
from smc_gym.envs.base import SMCEnv
from smc_gym.envs.settings import CartPoleSettings

U_MAX = 50.0  # actuator limit |u| (N), docs/cartpole.md#actuator-limit-and-termination, chosen
US_RANGE = (0.0, 1.5)  # uncertainty_scale="random" draws from here
DS_RANGE = (0.0, 2.0)  # disturbance_scale="random" draws from here
FALLEN = 0.5 * math.pi  # |theta| at which the pole has fallen (rad)


@dataclass(frozen=True)
class CartPoleEpisode:
    uncertainty_scale: float  # multiplies Delta_f and Delta_g (-)
    disturbance_scale: float  # multiplies d(t) = sin t (-)


class CartPoleEnv(SMCEnv):
    """## Description

    The inverted pendulum on a cart of H. D. Long, "Fast Terminal Sliding Mode Control based
    on Super-twisting Algorithm ..." (``docs/cartpole.md``), with the paper's
    bounded model uncertainty and external disturbance. The task is to make the pole angle
    track theta_d(t) (the cart is not controlled and runs away, as in the paper).

    ## Dynamics

    ``thetaddot = f0(x) + g0(x) u + Delta_f(x) + Delta_g(x) u + d(t)`` (paper eqs. 1-3; the
    lost eq. 1 restored as in docs/cartpole.md#states-input-and-observation) and the cart equation
    of docs/cartpole.md#dynamics, in :mod:`smc_gym.dynamics.cartpole`. mc = 1 kg, m = 0.1 kg, l =
    0.5 m, g = 9.81 m/s^2. RK4 with ``substeps`` = 10 sub-steps per control period dt = 0.01 s, u
    held (ZOH); Delta_f, Delta_g and d are evaluated at every RK4 stage. With numba installed
    (``pip install "smc-gym[fast]"``) the integration runs compiled from the same equations
    (:class:`smc_gym.dynamics.cartpole.CartPoleRHS`) and gives the same floats
    (:mod:`smc_gym.jit`; ``SMC_GYM_JIT``).

    ## Action Space

    ``Box(-50, 50, (1,), float64)``: the horizontal force on the cart u (N), positive right.
    A finite action outside the Box is clipped; wrong shape, non-numeric, NaN or inf raise
    ``ValueError``.

    ## Observation Space

    ``Box(-inf, inf, (7,), float64)``:

    | idx | observation | unit |
    | --- | --- | --- |
    | 0 | theta, pole angle from upright (positive: top leans left) | rad |
    | 1 | thetadot | rad/s |
    | 2 | x_c, cart position (positive right) | m |
    | 3 | x_cdot | m/s |
    | 4 | theta_d(t) | rad |
    | 5 | thetadot_d(t) | rad/s |
    | 6 | thetaddot_d(t) | rad/s^2 |

    ## Disturbances

    d(t) = ``disturbance_scale`` sin t (rad/s^2, paper); Delta_f = 0.5 (sin theta + cos
    thetadot), Delta_g = 0.2 cos theta, both times ``uncertainty_scale`` [chosen,
    docs/cartpole.md#model-uncertainty]. ``"random"`` draws the scale per episode from U[0, 1.5]
    (uncertainty) / U[0, 2] (disturbance). The true D, Delta_f, Delta_g, d are in ``info`` only.

    ## Rewards

    ``r_k = -dt [ (e/0.1)^2 + 0.01 (u/50)^2 + 0.1 ((u_k - u_(k-1))/50)^2 ]`` with e = theta -
    theta_d at t_(k+1): quadratic tracking error with small effort and chattering penalties.

    ## Starting State

    From the scenario: theta(0) = 0.2 rad at rest (paper cases), 0 (``*_zero_start``) or
    U(-0.3, 0.3) rad, U(-0.5, 0.5) rad/s (``*_randomized``, ``*_train``).

    ## Episode End

    Terminated when |theta| >= pi/2 (fallen; g0 = 0 there), when |x_c| exceeds the optional
    ``track_limit``, or on divergence (``info["diverged"]``). Truncated at the scenario's
    duration (10 s = 1000 steps).

    ## Arguments

    ``gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case1", dt=0.01,
    substeps=10, duration=None, uncertainty_scale=None, disturbance_scale=None,
    track_limit=None, render_mode=None)``. None means "the scenario's value" (no scenario
    sets ``track_limit``: no limit); ``track_limit=math.inf`` is no limit explicitly.

    ## Version History

    * v0: initial release (docs/cartpole.md).
    """

    env_id = "smc_gym/CartPole-v0"
    plant = "cartpole"
    state_names = ("theta [rad]", "thetadot [rad/s]", "x_c [m]", "x_cdot [m/s]")
    obs_names = state_names + ("theta_d [rad]", "thetadot_d [rad/s]", "thetaddot_d [rad/s^2]")
    action_names = ("u [N]",)
    position_index = (0,)
    default_dt = 0.01
    default_substeps = 10
    state_bounds = (10.0, 1e4, 1e7, 1e6)
    settings_type = CartPoleSettings  # smc_gym/envs/settings.py: every setting, its type, range and unit
    schema = CartPoleSettings.schema()

    def _configure(self) -> None:
        self._true = cp.CartPoleParams()
        self._nominal = cp.CartPoleParams()
        self.l_d = 1.1  # disturbance bound known to the controllers (paper)
        lim = self.cfg.track_limit
        self._track_limit = None if lim in (None, math.inf) else lim  # None: no limit
        self.jit = jit.enabled()  # compiled RK4 of the plant, one env or a batch (same floats), see smc_gym.jit

    def action_high(self):
        return (U_MAX,)

    def _sample_params(self, rng):
        us, ds = self.cfg.uncertainty_scale, self.cfg.disturbance_scale
        if us == "random":
            us = float(rng.uniform(*US_RANGE))
        if ds == "random":
            ds = float(rng.uniform(*DS_RANGE))
        return CartPoleEpisode(us, ds)

    def _deriv_fn(self, ep, xp):
        return cp.make_rhs(self._true, ep.uncertainty_scale, ep.disturbance_scale, xp)

    def _make_stepper(self, ep):
        if not self.jit:
            return None
        from smc_gym.dynamics import cartpole_kernel  # imports numba: only when enabled

        return cartpole_kernel.make_stepper(self._true, ep.uncertainty_scale, ep.disturbance_scale, self.dt,
                                            self.substeps)

    def _make_batch_stepper(self, ep_b, n: int):
        if not self.jit:
            return None
        from smc_gym.dynamics import cartpole_kernel  # imports numba: only when enabled

        return cartpole_kernel.make_batch_stepper(self._true, ep_b.uncertainty_scale, ep_b.disturbance_scale, n,
                                                  self.dt, self.substeps)

    def _observe(self, t, x, aux, u, ref, ep, xp):
        r, rd, rdd = ref
        return [x[0], x[1], x[2], x[3], r[0], rd[0], rdd[0]]

    def _reward(self, t, x, u, u_prev, ref, ep, xp):
        e = (x[0] - ref[0][0]) / 0.1
        un = u[0] / U_MAX
        du = (u[0] - u_prev[0]) / U_MAX
        return -self.dt * (e * e + 0.01 * un * un + 0.1 * du * du)

    def _termination(self, x, ref, xp):
        fallen = xp.abs(x[0]) >= FALLEN
        lim = self._track_limit
        if lim is not None:
            fallen = fallen | (xp.abs(x[2]) > lim)
        return fallen

    def _disturbance(self, t, x, u, ep, xp):
        """[D, Delta_f, Delta_g * u, d] (rad/s^2) at the info instant, with the applied u."""
        return cp.disturbance_terms(t, x[0], x[1], u[0], ep.uncertainty_scale, ep.disturbance_scale, xp)

    def _extra_info(self):
        return {"uncertainty_scale": self._ep.uncertainty_scale, "disturbance_scale": self._ep.disturbance_scale}

    def _draw(self, canvas):
        """The cart and pole (side view), the reference pole, theta in deg (smc_gym.render)."""
        from smc_gym.render import draw_cartpole

        draw_cartpole(canvas, env_id=self.env_id, scenario=self.scenario.name, t=self._t, theta=self._x[0],
                      theta_d=self._ref[0][0], x_c=self._x[2], u=self._u[0], u_max=U_MAX,
                      pole_length=2 * self._true.l, hist=self._history)
