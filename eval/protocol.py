"""The leaderboard protocol: what is evaluated, on which scenarios and seeds, and how it is scored.

Per environment (:class:`EnvProtocol`): the primary metric (lower is better) and its exact
definition, the ``paper`` suite (the paper scenarios, docs/envs.md#scenarios) and the ``heldout``
suite (randomised evaluation scenarios), the default episode counts, the horizon of ``--quick``
and a suite version string carried by every result row.

Episodes and seeds
------------------
An *episode* is one ``(entry, scenario, seed)`` run. ``N`` episodes of a scenario use the
first ``N`` seeds of the suite's fixed list:

* ``paper``:   seeds ``PAPER_SEED_BASE + i`` = 200000, 200001, ...
* ``heldout``: seeds ``HELDOUT_SEED_BASE + i`` = 100000, 100001, ... (:func:`heldout_seeds`)

Both lists are disjoint from the training seeds ``TRAINING_SEED_RANGE = range(0, 1000)``
(the training helper trains on seeds 0-999), so no evaluated episode replays a training one.

A scenario is *stochastic* when it draws anything per episode (``Scenario.random``: random
initial state, reference steps, parameter or disturbance magnitudes, random pushes) or when
the env adds measurement noise (``noise_dim > 0``: the QTR's 0.05 deg encoder noise, so
``qtr_step`` differs from seed to seed although its scenario is fixed). A deterministic
scenario (every cart-pole, hover and USV paper scenario) gives the same trajectory for every
seed, so it is run ONCE, on the first seed, whatever ``--episodes`` says; its spread is 0.

Suite versions
--------------
``suite_version`` names the protocol of one (env, suite): scenario list, seed rule, metric
definitions. It is bumped whenever any of them changes, and it is part of every csv row and
every cache key, together with each scenario's own ``Scenario.version``, so results of
different versions are never mixed silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

TRAINING_SEED_RANGE = range(0, 1000)  # seeds the training helper uses (train/ documents it)
HELDOUT_SEED_BASE = 100_000
PAPER_SEED_BASE = 200_000
MAX_EPISODES = 1000  # seed lists have this many entries: 100000..100999, 200000..200999

SUITES = ("paper", "heldout")
DEG = 180.0 / math.pi


@dataclass(frozen=True)
class EnvProtocol:
    """How one environment is evaluated.

    Error signal: ``e = (tracked states - reference) * error_scale`` (the env's
    ``position_index`` states against ``info["reference"]``), or, for the USV, the followers'
    generalized formation errors z_i (``info["formation_error"]``). Samples follow the env's
    plant page: ``"post"`` = the states after each step, t_1..t_K
    (docs/cartpole.md#metrics-and-sampling), ``"pre"`` = the states at the start of each step,
    t_0..t_(K-1) (docs/qtr.md#metrics-and-logs, docs/hover.md#metrics-and-logs,
    docs/usv.md#metrics-and-sampling).
    """

    env_id: str
    plant: str
    title: str
    primary: str  # key of the primary metric in the episode metrics
    primary_definition: str
    primary_unit: str
    paper: tuple[str, ...]
    heldout: tuple[str, ...]
    paper_episodes: int  # default seeds per STOCHASTIC paper scenario
    heldout_episodes: int  # default seeds per heldout scenario
    quick_duration: float  # horizon (s) of --quick
    error_scale: float = 1.0  # multiplies the error (rad -> deg for QTR and hover)
    error_unit: str = "rad"
    error_source: str = "position"  # "position" or "formation_error"
    sample: str = "pre"  # "pre" (t_0..t_(K-1)) or "post" (t_1..t_K)
    ss_from: float = 0.5  # steady-state window: t >= ss_from * T
    settle_tol: float = 0.01  # settling band on max_c |e_c| (error_unit)
    control_key: str = "control"  # info key of the physical control used for control metrics
    control_unit: str = ""
    control_limit: tuple[float, ...] | None = None  # None: the env's action_space.high
    ci_mode: str = "sum"  # "sum" | "mean" over channels | "normalized" (sum of CI_c / limit_c)
    ci_unit: str = ""
    plot_scenario: str = ""  # paper scenario whose responses are plotted
    version: str = "1"
    info_keys: tuple[str, ...] = field(default_factory=tuple)

    def suite_version(self, suite: str) -> str:
        return f"{self.plant}-{suite}-v{self.version}"

    def scenarios(self, suite: str) -> tuple[str, ...]:
        if suite == "paper":
            return self.paper
        if suite == "heldout":
            return self.heldout
        raise ValueError(f"unknown suite {suite!r}; valid suites: {list(SUITES)}")

    def default_episodes(self, suite: str) -> int:
        return self.paper_episodes if suite == "paper" else self.heldout_episodes


# the error signal the QTR and the hover protocols share: three Euler angles, scored in deg at
# t_0..t_(K-1) (docs/qtr.md#metrics-and-logs, docs/hover.md#metrics-and-logs), the steady state over
# the second half of the episode
_ANGLES_DEG = dict(error_scale=DEG, error_unit="deg", sample="pre", ss_from=0.5)

PROTOCOLS: dict[str, EnvProtocol] = {
    p.env_id: p
    for p in (
        EnvProtocol(
            env_id="smc_gym/CartPole-v0",
            plant="cartpole",
            title="Inverted pendulum on a cart (FTSMC-STA paper)",
            primary="iae",
            primary_definition="IAE of the angle error e = theta - theta_d: dt * sum_(k=1..K) |e(t_k)| (rad s)",
            primary_unit="rad s",
            paper=("cartpole_paper_case1", "cartpole_paper_case2"),
            heldout=("cartpole_paper_case1_train", "cartpole_paper_case2_train"),
            paper_episodes=5,
            heldout_episodes=8,
            quick_duration=3.0,
            error_unit="rad",
            sample="post",
            ss_from=0.5,
            settle_tol=0.01,
            control_unit="N",
            ci_mode="sum",
            ci_unit="N/s",
            plot_scenario="cartpole_paper_case2",
        ),
        EnvProtocol(
            env_id="smc_gym/QTRAttitude-v0",
            plant="qtr",
            title="Quad tilt-rotor attitude (LFNTSM + ESO paper)",
            primary="ise",
            primary_definition=(
                "ISE of the three angle errors, summed: dt * sum_(k=0..K-1) sum_c e_c(t_k)^2, "
                "e in deg (deg^2 s)"
            ),
            primary_unit="deg^2 s",
            paper=("qtr_step", "qtr_step_paper_scale"),
            heldout=("qtr_train",),
            paper_episodes=2,
            heldout_episodes=2,
            quick_duration=1.0,
            **_ANGLES_DEG,
            settle_tol=0.5,
            control_unit="N m",
            ci_mode="sum",
            ci_unit="N m/s",
            plot_scenario="qtr_step",
        ),
        EnvProtocol(
            env_id="smc_gym/QuanserHover3DOF-v0",
            plant="hover",
            title="Quanser 3-DOF Hover (MSTW paper)",
            primary="mqe",
            primary_definition=(
                "MQE of the three angle errors, summed: sum_c mean_(k=0..K-1) e_c(t_k)^2, e in deg (deg^2)"
            ),
            primary_unit="deg^2",
            paper=("hover_stab_mstw_ic", "hover_stab_stw_ic", "hover_track", "hover_motor_off", "hover_mass_manual"),
            heldout=("hover_train",),
            paper_episodes=1,
            heldout_episodes=2,
            quick_duration=1.0,
            **_ANGLES_DEG,
            settle_tol=1.0,
            control_key="voltage",
            control_unit="V",
            control_limit=(24.0, 24.0, 24.0, 24.0),
            ci_mode="mean",
            ci_unit="V/s",
            plot_scenario="hover_track",
            info_keys=("voltage",),
        ),
        EnvProtocol(
            env_id="smc_gym/USVFormation-v0",
            plant="usv",
            title="USV leader-follower formation (ASOFNTSMC paper)",
            primary="iae",
            primary_definition=(
                "IAE_z = sum_i dt * sum_(k=0..K-1) ||z_i(t_k)||_1 over the followers i, z_i the "
                "generalized formation error (m and rad, summed as in docs/usv.md#leaderboard-metrics) (m s)"
            ),
            primary_unit="m s",
            paper=("usv_paper_ex1", "usv_paper_ex1_pos", "usv_paper_ex1_alt4"),
            heldout=("usv_train",),
            paper_episodes=1,
            heldout_episodes=3,
            quick_duration=3.0,
            error_unit="m|rad",
            error_source="formation_error",
            sample="pre",
            ss_from=2.0 / 3.0,
            settle_tol=0.1,
            control_unit="N|N m",
            ci_mode="normalized",
            ci_unit="1/s",
            plot_scenario="usv_paper_ex1",
        ),
    )
}


def get_protocol(env_id: str) -> EnvProtocol:
    if env_id not in PROTOCOLS:
        raise KeyError(f"no leaderboard protocol for {env_id!r}; known envs: {list(PROTOCOLS)}")
    return PROTOCOLS[env_id]


def _check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_EPISODES:
        raise ValueError(f"episodes must be an integer in [1, {MAX_EPISODES}], got {n!r}")
    return n


def heldout_seeds(env_id: str, n: int | None = None) -> list[int]:
    """The fixed held-out seed list of ``env_id``: 100000 + i for i < n (default: the
    protocol's ``heldout_episodes``). Disjoint from :data:`TRAINING_SEED_RANGE`."""
    p = get_protocol(env_id)
    return [HELDOUT_SEED_BASE + i for i in range(_check_n(p.heldout_episodes if n is None else n))]


def paper_seeds(env_id: str, n: int | None = None) -> list[int]:
    """The fixed paper-suite seed list: 200000 + i for i < n (default ``paper_episodes``)."""
    p = get_protocol(env_id)
    return [PAPER_SEED_BASE + i for i in range(_check_n(p.paper_episodes if n is None else n))]


def suite_seeds(env_id: str, suite: str, n: int | None = None) -> list[int]:
    return paper_seeds(env_id, n) if suite == "paper" else heldout_seeds(env_id, n)
