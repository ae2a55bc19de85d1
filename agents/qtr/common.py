"""What both QTR baselines share (docs/qtr.md#common-rules): observation layout, nominal
model, the ESO over the three channels, ESO-based errors and u = -g_hat^-1 nu.

Per control step k (docs/qtr.md#common-rules): (1) read y_k and the torque applied at k-1 from the
observation; (2) advance the ESO one Euler step with y_k and u_(k-1), every term at the old
estimates; (3) compute nu_k from the *updated* estimates (lambda, lambdadot, f_hat, sigma_hat);
(4) u_k = -g_hat^-1 nu_k (the env clips it; the clipped value returns in the next observation).

Policy state (12 components): ESO estimates [phi, p, theta, q, psi, r]_hat (rad, rad/s),
sigma_hat (3, rad/s^2), then the sliding variables s of the last step (3, diagnostics only,
never read back). All start at 0 (the known x(0) = 0; docs/qtr.md#scenarios).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from agents.base import ComponentPolicy, env_facts
from agents.qtr.eso import ESO, ESOGains
from smc_gym.dynamics import qtr as qd
from smc_gym.errors import ConfigError, check_keys

# observation layout of smc_gym/QTRAttitude-v0
Y = (0, 1, 2)  # measured angles (rad)
XD, XD_DOT, XD_DDOT = (3, 4, 5), (6, 7, 8), (9, 10, 11)
U_PREV = (12, 13, 14)  # torque applied over the previous step (N m)

VARIANTS = ("reconstructed", "paper_literal")
# printed values that variant="paper_literal" restores (docs/qtr.md#extended-state-observer,
# docs/qtr.md#lfntsm-scheme-1, docs/qtr.md#fntsm-scheme-2)
LITERAL = {"beta": 40.0, "eso_xi": 3.0, "reach_factor": "lambda"}

# state indices
SIGMA_HAT = (6, 7, 8)
S_DIAG = (9, 10, 11)


class QTRPolicy(ComponentPolicy):
    """Base of the ESO-based QTR controllers; subclasses write :meth:`channel`."""

    gains_cls: type = object
    literal: dict = LITERAL

    @classmethod
    def build(cls, env: Any, **kwargs: Any):
        """make_policy entry: gains as kwargs; ``variant="paper_literal"`` -> printed gains.

        An explicit gain wins over the variant's value.
        """
        allowed = [f.name for f in dataclasses.fields(cls.gains_cls)]
        check_keys(kwargs, allowed, f"make_policy({cls.name!r})")
        variant = kwargs.get("variant", "reconstructed")
        if variant not in VARIANTS:
            raise ConfigError(f"make_policy({cls.name!r}): variant={variant!r}; choose one of {list(VARIANTS)}")
        base = {k: v for k, v in cls.literal.items() if k in allowed} if variant == "paper_literal" else {}
        return cls(env, cls.gains_cls(**{**base, **kwargs}))

    def __init__(self, env: Any, gains: Any) -> None:
        nominal, dt, _, _ = env_facts(env)
        if not isinstance(nominal, qd.QTRParams):
            raise TypeError(f"{self.name} needs an smc_gym QTR env, got nominal {nominal!r}")
        rf = getattr(gains, "reach_factor", "lambda_dot")
        if rf not in ("lambda_dot", "lambda"):
            raise ConfigError(f"{self.name}: reach_factor={rf!r}; choose 'lambda_dot' or 'lambda'")
        # the nominal model follows the env's dynamics form ("rigid_body" or "printed")
        self.model = nominal.model
        self.h11, self.h13, self.h22, self.h31, self.h33 = self.model.ginv
        eg = ESOGains(gains.rho1, gains.rho2, gains.rho3, gains.eso_xi)
        self.eso = ESO(eg, dt)
        self._setup(gains)
        super().__init__(env, gains)

    def _setup(self, gains: Any) -> None:
        """Precompute the controller's constants."""

    def initial_state(self):
        return [0.0] * 12

    def channel(self, lam, lamd, xp):  # pragma: no cover - abstract
        """(nu_smc, s) of one channel: nu without f_hat - xddot_d + sigma_hat, and s."""
        raise NotImplementedError

    def law(self, o, s, xp):
        m, eso = self.model, self.eso
        x1, x2, x3, x4, x5, x6, z1, z2, z3 = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
        u1, u2, u3 = o[12], o[13], o[14]
        # (2) ESO step with y_k, u_(k-1) and the estimates of step k-1
        f1, f2, f3 = qd.f_terms(x2, x4, x6, m)
        b1, b2, b3 = qd.g_times(u1, u2, u3, m)
        x1, x2, z1 = eso.step(x1, x2, z1, o[0], f1 + b1)
        x3, x4, z2 = eso.step(x3, x4, z2, o[1], f2 + b2)
        x5, x6, z3 = eso.step(x5, x6, z3, o[2], f3 + b3)
        # (3) control from the updated estimates
        f1, f2, f3 = qd.f_terms(x2, x4, x6, m)
        n1, s1 = self.channel(x1 - o[3], x2 - o[6], xp)
        n2, s2 = self.channel(x3 - o[4], x4 - o[7], xp)
        n3, s3 = self.channel(x5 - o[5], x6 - o[8], xp)
        n1 = n1 + f1 - o[9] + z1
        n2 = n2 + f2 - o[10] + z2
        n3 = n3 + f3 - o[11] + z3
        u = [-(self.h11 * n1 + self.h13 * n3), -self.h22 * n2, -(self.h31 * n1 + self.h33 * n3)]
        return u, [x1, x2, x3, x4, x5, x6, z1, z2, z3, s1, s2, s3]

    # ------------------------------------------------------------- read-outs for logging
    @property
    def sigma_hat(self) -> list:
        """sigma_hat after the last ESO update (the value used for the last u), rad/s^2."""
        return [self.state[i] for i in SIGMA_HAT]

    @property
    def sliding_variable(self) -> list:
        """s of the last step, per channel."""
        return [self.state[i] for i in S_DIAG]
