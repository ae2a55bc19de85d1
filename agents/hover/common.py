"""What both hover controllers share (docs/hover.md#controllers): layout, surface, law.

Both baselines are paper eq. 13,

    s = deltadot + Lambda delta,   delta = Theta_m - Theta_d,   deltadot = Thetadot_m - Thetadot_d
    psi_nom = -M^-1 C Thetadot - Thetaddot_d + Lambda deltadot                     (eq. 12)
    Gamma = J Psi(Theta_m) [ -psi_nom - k1 sig(s)^sigma1 - k2 I ],   I = int sig(s)^sigma2

with M, C, Psi at the measured angles and rates and the nominal J (componentwise products).
-M^-1 C Thetadot is the plant rhs of :mod:`smc_gym.dynamics.hover` at zero torque, so the
linear solve is the same explicit Cramer formula as the plant's. Per step
(docs/hover.md#controllers): Gamma_k with I_k, then I_(k+1) = I_k + dt sig(s_k)^sigma2 (forward
Euler; no reset, no anti-windup). sig(s)^0 is sign(s) (sign(0) = 0), never 0^0.

Output: body torques in ``action_mode="torque"``. If the env takes voltages
(``action_mode="voltage"``), the policy clips Gamma to the torque Box +-(1.123, 1.123,
0.346) N m and allocates it with the nominal constants (V = B^-1 [4 Kf bias, Gamma],
docs/hover.md#thrust-and-torque-allocation), exactly what the torque-mode env does before its own
voltage clip, so both modes give the same applied voltages.
"""

from __future__ import annotations

from collections import namedtuple
from typing import Any

from agents.base import ComponentPolicy
from smc_gym.backend import sig
from smc_gym.dynamics import hover as hv
from smc_gym.errors import ConfigError

# observation layout of smc_gym/QuanserHover3DOF-v0
THETA, THETADOT, THETA_D, THETADOT_D, THETADDOT_D, VOLTAGE = 0, 3, 6, 9, 12, 15
TORQUE_HIGH = hv.torque_authority()
_ZERO3 = (0.0, 0.0, 0.0)
# what stw_law reads of MSTWGains / STWGains, as the compiled law takes it (agents.compiled.as_tuple):
# made at import, since numba pickles a namedtuple class by name into its on-disk cache index
GainsTuple = namedtuple("GainsTuple", ["k1", "k2", "lam"])


def stw_law(o, s, g, p, dt, s1, s2, voltage_out, xp):
    """Eq. 13 for one step (module docstring): ``(u, I_(k+1))`` from the observation ``o``,
    the integrals ``s`` = I_k, the gains ``g`` (k1, k2, lam), the nominal model ``p``
    (attributes of :class:`~smc_gym.dynamics.hover.HoverParams`), dt (s) and the exponents
    sigma1, sigma2; voltages (4) if ``voltage_out``, else body torques (3, N m)."""
    k1, k2, lam = g.k1, g.k2, g.lam
    phi, th = o[0], o[1]
    # -M^-1 C Thetadot at the measured state (the explicit Cramer solve of the plant rhs)
    _, _, _, n1, n2, n3 = hv.rhs(o[0:6], _ZERO3, _ZERO3, p.Jxx, p.Jyy, p.Jzz, 0.0, p.m22_printed, xp)
    d1, d2, d3 = o[0] - o[6], o[1] - o[7], o[2] - o[8]
    e1, e2, e3 = o[3] - o[9], o[4] - o[10], o[5] - o[11]
    z1, z2, z3 = e1 + lam[0] * d1, e2 + lam[1] * d2, e3 + lam[2] * d3
    # v = -psi_nom - k1 sig(s)^sigma1 - k2 I,  psi_nom = -M^-1 C Thetadot - Thetaddot_d + Lambda deltadot
    v1 = o[12] - n1 - lam[0] * e1 - k1[0] * sig(z1, s1, xp) - k2[0] * s[0]
    v2 = o[13] - n2 - lam[1] * e2 - k1[1] * sig(z2, s1, xp) - k2[1] * s[1]
    v3 = o[14] - n3 - lam[2] * e3 - k1[2] * sig(z3, s1, xp) - k2[2] * s[2]
    s_next = [s[0] + dt * sig(z1, s2, xp), s[1] + dt * sig(z2, s2, xp), s[2] + dt * sig(z3, s2, xp)]
    sp, cp, st, ct = xp.sin(phi), xp.cos(phi), xp.sin(th), xp.cos(th)
    # Gamma = J Psi(Theta_m) v
    u = [p.Jxx * (v1 - st * v3), p.Jyy * (cp * v2 + sp * ct * v3), p.Jzz * (cp * ct * v3 - sp * v2)]
    if voltage_out:
        h = TORQUE_HIGH
        u = [xp.clip(u[i], -h[i], h[i]) for i in range(3)]
        u = hv.allocate(4.0 * p.Kf * p.bias_voltage, u[0], u[1], u[2], p.l, p.Kf, p.Kt, p.yaw_sign)
    return u, s_next


class HoverSTWPolicy(ComponentPolicy):
    """The (modified) super-twisting law :func:`stw_law`; subclasses set ``gains_cls`` and the
    exponents. It owns the law, so it declares its compiled kernel (``kernel_law``), built from
    the plant's compiled pieces of :mod:`agents.hover.kernel` (which imports nothing of
    agents.hover)."""

    gains_cls: type | None = None
    nominal_cls = hv.HoverParams  # the base's build() and __init__ check gains and the plant
    kernel_law = staticmethod(stw_law)  # the kernel it owns: compiled on one env when numba is installed

    def __init__(self, env: Any, gains: Any) -> None:
        super().__init__(env, gains)
        shape = tuple(self.action_space.shape)
        if shape not in ((3,), (4,)):
            raise ConfigError(f"{self.name}: expected a torque (3,) or voltage (4,) action space, got {shape}")
        self.voltage_out = shape == (4,)
        self._law_args = (self.dt, *self.exponents(), self.voltage_out)  # law's (dt, sigma1, sigma2, voltage_out)
        for name in ("k1", "k2", "lam"):
            v = getattr(gains, name)
            if len(v) != 3 or any(not (float(a) > 0.0) for a in v):
                raise ConfigError(f"{self.name}: {name} must be 3 positive numbers (roll, pitch, yaw), got {v!r}")

    def exponents(self) -> tuple[float, float]:  # pragma: no cover - abstract
        raise NotImplementedError

    def initial_state(self):
        return [0.0, 0.0, 0.0]  # I (roll, pitch, yaw), rad/s^2 per unit gain

    def law(self, o, s, xp):
        return stw_law(o, s, self.gains, self.nominal, *self._law_args, xp)

    # kernel_law's arguments: stw_law(o, s, gains, nominal, dt, sigma1, sigma2, voltage_out, xp).
    # The plant's kernel builder is imported on first use (importing agents.hover stays light); it
    # imports only downward, never this module
    def kernel_env(self) -> dict:
        from agents.hover import kernel

        return kernel.env()

    def kernel_args(self) -> tuple:
        from agents.hover import kernel

        return kernel.args(self, GainsTuple)

    def kernel_pack(self, gains, nominal, rest) -> tuple:
        from agents.hover import kernel

        return kernel.pack(gains, nominal, rest)  # kernel_args' values in one float array
