"""Third-order linear extended state observer (paper eq. 16; docs/qtr.md#extended-state-observer).

A reusable component for any second-order channel ``xddot = b(x, u) + sigma`` with a
measured position y: it estimates the position, the rate and the lumped disturbance sigma.
Per channel, with e = y - x1_hat:

    d/dt x1_hat = x2_hat + (rho1 / xi) e
    d/dt x2_hat = b + sigma_hat + (rho2 / xi^2) e        (b: the known part, e.g. f_hat + g_hat u)
    d/dt sigma_hat = (rho3 / xi^3) e

discretized by forward Euler at the controller period dt, every right-hand-side term taken
*before* the update. :func:`eso_step` is pure and written over components (floats or (N,)
arrays), so one instance serves a single env and a batch; :meth:`ESO.step` calls it with the
observer's constants, and the compiled QTR laws compile it as it stands (:mod:`agents.qtr.kernel`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smc_gym.errors import ConfigError


@dataclass(frozen=True)
class ESOGains:
    """Observer gains: rho_i (-) and the time-scale parameter xi (s). Paper: rho_i = 10, xi = 3."""

    rho1: float = 10.0
    rho2: float = 10.0
    rho3: float = 10.0
    xi: float = 0.05  # [reconstructed] docs/qtr.md#extended-state-observer (printed 3.0: too slow, the loop diverges)

    @property
    def l1(self) -> float:  # (1/s)
        return self.rho1 / self.xi

    @property
    def l2(self) -> float:  # (1/s^2)
        return self.rho2 / self.xi**2

    @property
    def l3(self) -> float:  # (1/s^3)
        return self.rho3 / self.xi**3

    def poles(self) -> np.ndarray:
        """Roots of the error dynamics s^3 + l1 s^2 + l2 s + l3 (1/s), sorted by real part."""
        r = np.roots([1.0, self.l1, self.l2, self.l3])
        return r[np.argsort(r.real)]


def eso_step(x1, x2, z, y, b, dt, k1, k2, k3):
    """One forward-Euler ESO step: (x1_hat, x2_hat, sigma_hat) at k+1 from the values at k.

    y: measured position at step k; b: the known acceleration at step k (e.g. f_hat at the old
    rate estimate plus g_hat u_(k-1)); dt the period (s); k1 = dt l1 (-), k2 = dt l2 (1/s),
    k3 = dt l3 (1/s^2).
    """
    e = y - x1
    return x1 + dt * x2 + k1 * e, x2 + dt * (b + z) + k2 * e, z + k3 * e


class ESO:
    """Forward-Euler ESO of one or more identical channels (see the module docstring)."""

    def __init__(self, gains: ESOGains, dt: float) -> None:
        if gains.xi <= 0.0:
            raise ConfigError(f"ESO: xi must be > 0 (s), got {gains.xi!r}")
        if dt * gains.l1 > 0.5:
            raise ConfigError(
                f"ESO: forward Euler needs dt * rho1 / xi <= 0.5, got dt={dt!r}, rho1/xi={gains.l1!r}; "
                f"increase xi or reduce the control period"
            )
        self.gains = gains
        self.dt = float(dt)
        self.k1 = self.dt * gains.l1
        self.k2 = self.dt * gains.l2
        self.k3 = self.dt * gains.l3

    @property
    def constants(self) -> tuple[float, float, float, float]:
        """(dt, k1, k2, k3): :func:`eso_step`'s constants of this observer."""
        return self.dt, self.k1, self.k2, self.k3

    def step(self, x1, x2, z, y, b):
        """One Euler step (:func:`eso_step`) with this observer's constants."""
        return eso_step(x1, x2, z, y, b, self.dt, self.k1, self.k2, self.k3)
