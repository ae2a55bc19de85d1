"""Adaptive second-order fast nonsingular terminal SMC of the paper (ASOFNTSMC,
docs/usv.md#asofntsmc).

Per follower, in the inertial frame (paper eqs. 10-21, restored in docs/usv.md#asofntsmc)::

    s1    = zdot + K1 z,   s1dot = zddot + K1 zdot           (zddot from measured a_i, a_j)
    s2    = s1 + K2 sig(s1)^(g/h) + K3 sig(s1dot)^(a/b)
    taubardot = tau_eq + tau_sw                               (the sign sits in taubardot)
    tau_eq = M_eta [ -K1 M_eta^-1 X - Minvdot X + K1 SA + SJ
                     - (b/a) K3^-1 (1 + (g/h) K2 |s1|^(g/h-1)) sig(s1dot)^(2-a/b) ] + Ndot
    tau_sw = -M_eta (bh0 + bh1 q1 + bh2 q2) sgn(s2),   q1 = ||nu|| ||etadot||, q2 = q1 ||etadot||
    bhdot_k = (a/b) phi_k kappa q_k,   kappa = sum_c k3c |s1dot_c|^(a/b-1) |s2_c|

with X = taubar - N, SA = sum_j w_ij a_j, SJ = sum_j w_ij jerk_j (leader: its broadcast
jerk; a follower: (a_j,k - a_j,k-1) / dt, 0 at k = 0). Discrete update (docs/usv.md#asofntsmc, order
matters): tau_k = clip(R^T taubar_k); taubar_(k+1) = taubar_k + dt (tau_eq + tau_sw);
anti-windup taubar_(k+1) <- R clip(R^T taubar_(k+1)); bh_(k+1) = clip(bh_k + dt bhdot, 0, bh_max).
Internal states: taubar (3), bh (3), a started flag, the previous a_j of every slot (3 each).
ASONTSMC (docs/usv.md#asontsmc) is the same law with K2 = 0 (:mod:`agents.usv.asontsmc`).

:func:`law` is a pure function over components; on one env with numba installed it runs
compiled as it stands (same floats): :class:`ASOFNTSMC` declares it (``kernel_law``, its
helpers ``kernel_helpers`` and :data:`GainsTuple`), built from the plant's compiled pieces of
:mod:`agents.usv.kernel` by :mod:`agents.compiled`.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, fields

from agents.usv.common import USVPolicy, generalized_errors, parse
from smc_gym.backend import sig
from smc_gym.dynamics import usv as dyn


@dataclass(frozen=True)
class ASOFNTSMCGains:
    K1: tuple[float, float, float] = (2.0, 1.0, 1.0)  # [P]
    K2: tuple[float, float, float] = (1.0, 1.0, 1.0)  # [P]
    K3: tuple[float, float, float] = (2.0, 1.0, 1.0)  # [P]
    a: int = 7  # a/b = 7/5, odd a, b, 1 < a/b < 2 [C]
    b: int = 5
    g: int = 9  # g/h = 9/5 > a/b, odd g, h [C]
    h: int = 5
    phi: tuple[float, float, float] = (0.05, 0.005, 0.0005)  # adaptation rates [C]
    bh0: tuple[float, float, float] = (0.0, 0.0, 0.0)  # initial adaptive gains [C]
    bh_max: tuple[float, float, float] = (5.0, 0.5, 0.1)  # projection caps [C]
    anti_windup: bool = True  # [C]


# the gains as the compiled law reads them (agents.compiled.as_tuple): made at import, since numba
# pickles a namedtuple class by name into its on-disk cache index
GainsTuple = namedtuple("GainsTuple", [f.name for f in fields(ASOFNTSMCGains)])


def follower_law(o, st, g, p, dt, tmax, n_slots, j_idx, xp):
    """One follower's ASOFNTSMC step (module docstring): ``(tau_k, states_(k+1))``.

    ``o``: its observation components, ``st``: the states of :meth:`ASOFNTSMC.initial_state`,
    ``g``: the gains (attributes of :class:`ASOFNTSMCGains`), ``p``: the nominal vessel model
    (attributes of :class:`~smc_gym.dynamics.usv.USVParams`), ``dt`` the control period (s),
    ``tmax`` the actuator limits (N, N, N m), ``n_slots``/``j_idx`` the observation layout.
    Vectors are 3-tuples, written out per component.
    """
    K1, K2, K3 = g.K1, g.K2, g.K3
    ab, gh, ba = g.a / g.b, g.g / g.h, g.b / g.a
    tb = (st[0], st[1], st[2])
    bh0, bh1, bh2 = st[3], st[4], st[5]
    started = st[6]
    eta, etad, a, slots, jL = parse(o, n_slots, j_idx)
    z, zd, zdd, sa = generalized_errors(eta, etad, a, slots)
    # neighbour jerks: the leader's is broadcast, a follower's is a backward difference
    sj0 = sj1 = sj2 = 0.0 * eta[0]
    for k, (pres, lead, w, _, _, A) in enumerate(slots):
        b = 7 + 3 * k  # a_j,prev of slot k in st
        sj0 = sj0 + w * (lead * jL[0] + (1.0 - lead) * pres * (started * (A[0] - st[b]) / dt))
        sj1 = sj1 + w * (lead * jL[1] + (1.0 - lead) * pres * (started * (A[1] - st[b + 1]) / dt))
        sj2 = sj2 + w * (lead * jL[2] + (1.0 - lead) * pres * (started * (A[2] - st[b + 2]) / dt))
    a_next = [slots[k][5][c] for k in range(n_slots) for c in range(3)]

    s1_0, s1d_0, s2_0 = _surfaces(z[0], zd[0], zdd[0], K1[0], K2[0], K3[0], ab, gh, xp)
    s1_1, s1d_1, s2_1 = _surfaces(z[1], zd[1], zdd[1], K1[1], K2[1], K3[1], ab, gh, xp)
    s1_2, s1d_2, s2_2 = _surfaces(z[2], zd[2], zdd[2], K1[2], K2[2], K3[2], ab, gh, xp)

    psi = eta[2]
    cs, sn = xp.cos(psi), xp.sin(psi)
    nu = dyn.rot_t(cs, sn, etad)
    r = nu[2]
    N = dyn.n_eta(p, cs, sn, nu)
    Nd = dyn.n_eta_dot(p, cs, sn, nu, a)
    X = (tb[0] - N[0], tb[1] - N[1], tb[2] - N[2])
    mix = dyn.m_eta_inv_mul(p, cs, sn, X)
    mdx = dyn.m_eta_inv_dot_mul(p, cs, sn, r, X)
    # switching part: one M_eta product for the equivalent and switching terms
    nv2 = etad[0] * etad[0] + etad[1] * etad[1] + etad[2] * etad[2]
    nrm = xp.sqrt(nv2)
    q1 = nrm * nrm  # ||nu|| ||etadot|| (equal norms)
    q2 = q1 * nrm
    bq = bh0 + bh1 * q1 + bh2 * q2
    inner = (
        _inner(mix[0], mdx[0], sa[0], sj0, s1_0, s1d_0, s2_0, K1[0], K2[0], K3[0], ab, gh, ba, bq, xp),
        _inner(mix[1], mdx[1], sa[1], sj1, s1_1, s1d_1, s2_1, K1[1], K2[1], K3[1], ab, gh, ba, bq, xp),
        _inner(mix[2], mdx[2], sa[2], sj2, s1_2, s1d_2, s2_2, K1[2], K2[2], K3[2], ab, gh, ba, bq, xp),
    )
    m = dyn.m_eta_mul(p, cs, sn, inner)
    tdot = (m[0] + Nd[0], m[1] + Nd[1], m[2] + Nd[2])

    # applied action from the state before the update (step 1)
    body = dyn.rot_t(cs, sn, tb)
    u = [xp.clip(body[0], -tmax[0], tmax[0]), xp.clip(body[1], -tmax[1], tmax[1]), xp.clip(body[2], -tmax[2], tmax[2])]
    # steps 3-4: Euler, anti-windup in the body frame
    tb_new = (tb[0] + dt * tdot[0], tb[1] + dt * tdot[1], tb[2] + dt * tdot[2])
    if g.anti_windup:
        bn = dyn.rot_t(cs, sn, tb_new)
        tb_new = dyn.rot(cs, sn, (xp.clip(bn[0], -tmax[0], tmax[0]), xp.clip(bn[1], -tmax[1], tmax[1]),
                                  xp.clip(bn[2], -tmax[2], tmax[2])))
    # step 5: projected adaptation
    kappa = K3[0] * xp.abs(s1d_0) ** (ab - 1.0) * xp.abs(s2_0)
    kappa = kappa + K3[1] * xp.abs(s1d_1) ** (ab - 1.0) * xp.abs(s2_1)
    kappa = kappa + K3[2] * xp.abs(s1d_2) ** (ab - 1.0) * xp.abs(s2_2)
    rate = dt * ab
    return u, [tb_new[0], tb_new[1], tb_new[2],
               xp.clip(bh0 + rate * g.phi[0] * kappa * 1.0, 0.0, g.bh_max[0]),
               xp.clip(bh1 + rate * g.phi[1] * kappa * q1, 0.0, g.bh_max[1]),
               xp.clip(bh2 + rate * g.phi[2] * kappa * q2, 0.0, g.bh_max[2]),
               started * 0.0 + 1.0] + a_next


def _surfaces(z, zd, zdd, K1, K2, K3, ab, gh, xp):
    """One component's s1 = zdot + K1 z, s1dot = zddot + K1 zdot, s2 = s1 + K2 sig(s1)^(g/h)
    + K3 sig(s1dot)^(a/b) (paper eqs. 10-12)."""
    s1 = zd + K1 * z
    s1d = zdd + K1 * zd
    return s1, s1d, s1 + K2 * sig(s1, gh, xp) + K3 * sig(s1d, ab, xp)


def _inner(mix, mdx, sa, sj, s1, s1d, s2, K1, K2, K3, ab, gh, ba, bq, xp):
    """One component of M_eta^-1 (taubardot - Ndot): the equivalent part -K1 M_eta^-1 X -
    Minvdot X + K1 SA + SJ - (b/a) K3^-1 (1 + (g/h) K2 |s1|^(g/h-1)) sig(s1dot)^(2-a/b), then
    the switching part - (bh0 + bh1 q1 + bh2 q2) sgn(s2)."""
    eq = -K1 * mix - mdx + K1 * sa + sj - ba / K3 * (1.0 + gh * K2 * xp.abs(s1) ** (gh - 1.0)) * sig(s1d, 2.0 - ab, xp)
    return eq - bq * xp.sign(s2)


class ASOFNTSMC(USVPolicy):
    name = "usv/asofntsmc"
    gains_cls = ASOFNTSMCGains
    # the compiled kernel this class owns (on one env when numba is installed, agents.compiled):
    # follower_law as it stands, with its own helpers compiled alongside
    kernel_law = staticmethod(follower_law)
    kernel_helpers = (_surfaces, _inner)

    def initial_state(self):
        g = self.gains
        return [0.0, 0.0, 0.0] + [float(v) for v in g.bh0] + [0.0] + [0.0] * (3 * self.n_slots)

    def law(self, o, st, xp):
        return follower_law(o, st, self.gains, self.p, self.dt, self.tau_max, self.n_slots, self.j_idx, xp)

    # follower_law's arguments: f(o, st, gains, vessel, dt, tau_max, n_slots, j_idx, xp). The
    # plant's kernel builder is imported on first use (importing agents.usv stays light); it
    # imports only downward, never this module
    def kernel_env(self) -> dict:
        from agents.usv import kernel

        return kernel.env(self.kernel_helpers)

    def kernel_args(self) -> tuple:
        from agents.usv import kernel

        return kernel.args(self, GainsTuple)

    def stacked_kernel(self):
        from agents.usv import kernel

        return kernel.stacked_act(self)
