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
from agents.qtr.eso import ESO, ESOGains, eso_step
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


def eso_phase(o, s, m, ek):
    """Step (2) of the module docstring: the ESO step with y_k, u_(k-1) and the estimates of
    step k-1. From the observation ``o`` (15), the state ``s`` (12), the nominal model ``m``
    (the fields of :class:`~smc_gym.dynamics.qtr.QTRModel`) and the ESO's ``ek`` = (dt, k1, k2,
    k3) (:attr:`ESO.constants`): the updated estimates ``e`` = (phi, p, theta, q, psi, r)_hat
    (rad, rad/s) and sigma_hat (3, rad/s^2), and the channels' errors (lambda (rad), lambdadot
    (rad/s)) for roll, pitch, yaw."""
    x1, x2, x3, x4, x5, x6, z1, z2, z3 = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
    dt, k1, k2, k3 = ek
    f1, f2, f3 = qd.f_terms(x2, x4, x6, m)
    b1, b2, b3 = qd.g_times(o[12], o[13], o[14], m)
    x1, x2, z1 = eso_step(x1, x2, z1, o[0], f1 + b1, dt, k1, k2, k3)
    x3, x4, z2 = eso_step(x3, x4, z2, o[1], f2 + b2, dt, k1, k2, k3)
    x5, x6, z3 = eso_step(x5, x6, z3, o[2], f3 + b3, dt, k1, k2, k3)
    e = (x1, x2, x3, x4, x5, x6, z1, z2, z3)
    return e, (x1 - o[3], x2 - o[6], x3 - o[4], x4 - o[7], x5 - o[5], x6 - o[8])


def qtr_output(o, e, r1, r2, r3, m, h):
    """Steps (3)-(4) of the module docstring: ``(u (3, N m), next state (12))`` from the
    estimates ``e`` of :func:`eso_phase`, the channels' ``(nu_smc, s)`` r1, r2, r3 (roll, pitch,
    yaw), the nominal model ``m`` and g_hat^-1 ``h`` = (h11, h13, h22, h31, h33)
    (:attr:`QTRModel.ginv`): nu = nu_smc + f_hat - xddot_d + sigma_hat, u = -g_hat^-1 nu.

    A scheme's ``kernel_law`` is :func:`eso_phase`, its channel on the three errors, then this
    (module-level functions all, so the law runs compiled as it stands: agents.compiled)."""
    x1, x2, x3, x4, x5, x6, z1, z2, z3 = e
    f1, f2, f3 = qd.f_terms(x2, x4, x6, m)
    n1 = r1[0] + f1 - o[9] + z1
    n2 = r2[0] + f2 - o[10] + z2
    n3 = r3[0] + f3 - o[11] + z3
    h11, h13, h22, h31, h33 = h
    u = (-(h11 * n1 + h13 * n3), -h22 * n2, -(h31 * n1 + h33 * n3))
    return u, (x1, x2, x3, x4, x5, x6, z1, z2, z3, r1[1], r2[1], r3[1])


class QTRPolicy(ComponentPolicy):
    """Base of the ESO-based QTR controllers. A scheme writes its channel as a module-level
    function ``channel(lam, lamd, c, xp) -> (nu_smc, s)`` over its constants ``c`` (set in
    :meth:`_setup`, a namedtuple class made at import) and declares ``kernel_law``, a
    module-level ``law(o, s, c, model, h, ek, xp)``: :func:`eso_phase`, the channel on each
    error pair, :func:`qtr_output`; ``kernel_helpers`` = (the channel,); and ``kernel_module()``,
which imports :mod:`agents.qtr.kernel` (only the owner of a law imports it). The law then runs
    compiled on one env and on a batch when numba is installed (:mod:`agents.compiled`, same
    floats)."""

    gains_cls: type = object
    literal: dict = LITERAL
    kernel_helpers: tuple = ()  # the scheme's own functions its kernel_law calls (its channel)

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
        eg = ESOGains(gains.rho1, gains.rho2, gains.rho3, gains.eso_xi)
        self.eso = ESO(eg, dt)
        self._h, self._ek = self.model.ginv, self.eso.constants  # qtr_law's h and ek
        self._setup(gains)
        super().__init__(env, gains)

    def _setup(self, gains: Any) -> None:  # pragma: no cover - abstract
        """Set ``self._c``, the scheme's channel constants."""
        raise NotImplementedError

    def initial_state(self):
        return [0.0] * 12

    def channel(self, lam, lamd, xp):  # pragma: no cover - abstract
        """(nu_smc, s) of one channel: nu without f_hat - xddot_d + sigma_hat, and s."""
        raise NotImplementedError

    def law(self, o, s, xp):
        return type(self).kernel_law(o, s, self._c, self.model, self._h, self._ek, xp)

    # kernel_law's arguments: law(o, s, c, model, h, ek, xp), built by the plant's kernel module,
    # which the class that owns the law hands over (kernel_module: imported on first use, so
    # importing agents.qtr stays light; it imports nothing of agents.qtr)
    def kernel_env(self) -> dict:
        return self.kernel_module().env((eso_step, eso_phase, qtr_output, *self.kernel_helpers))

    def kernel_args(self) -> tuple:
        return self.kernel_module().args(self._c, self.model, self._h, self._ek)

    def kernel_pack(self, c, model, rest) -> tuple:
        return self.kernel_module().pack(c, model, rest)  # kernel_args' values in one float array

    # ------------------------------------------------------------- read-outs for logging
    @property
    def sigma_hat(self) -> list:
        """sigma_hat after the last ESO update (the value used for the last u), rad/s^2."""
        return [self.state[i] for i in SIGMA_HAT]

    @property
    def sliding_variable(self) -> list:
        """s of the last step, per channel."""
        return [self.state[i] for i in S_DIAG]
