"""USV leader-follower formation: a PettingZoo parallel env (docs/usv.md).

Import it PettingZoo-style: ``from smc_gym.envs import usv_formation_v0`` and call
``usv_formation_v0.parallel_env(...)``; the class below is the parallel env itself.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from smc_gym import jit
from smc_gym.backend import SCALAR
from smc_gym.config import (
    MAX_EPISODE_STEPS,
    integer_in,
    time_settings,
)
from smc_gym.dynamics import usv as dyn
from smc_gym.dynamics.integrators import rk4
from smc_gym.envs import step as sp
from smc_gym.envs.base import F64, validate_action
from smc_gym.envs.settings import USVSettings
from smc_gym.envs.usv_task import (  # noqa: F401 - re-exported: the env card's constants and facts
    DS_RANGE,
    EFFORT_WEIGHT,
    INFO_ARRAYS,
    OWN,
    SLOT,
    STATE_BOUNDS,
    TAU_MAX,
    Z_SCALE,
    FormationTask,
    USVEpisode,
    USVNominal,
    measured_accel,
    obs_size,
)
from smc_gym.errors import ConfigError, InvalidActionError
from smc_gym.render import RealTimeMetadata, RenderedEnv
from smc_gym.scenarios import Scenario, resolve_scenario


class USVFormationParallelEnv(RenderedEnv, sp.EpisodeStep, ParallelEnv):
    """## Description

    Leader-follower formation of fully actuated unmanned surface vehicles, after D. Wang, M.
    Kong, G. Zhang, X. Liang, "Adaptive Second-Order Fast Terminal Sliding-Mode Formation
    Control for Unmanned Surface Vehicles", J. Mar. Sci. Eng. 10 (2022) 1782
    (``docs/usv.md``). The leader L is a virtual reference on a circle; the followers
    ``usv_1 ... usv_N`` are simulated vessels and the agents. Each follower must hold its
    slot ``eta_L + E_iL`` using only what its in-neighbours on the communication graph send
    it: the generalised error ``z_i = eta_i - sum_j w_ij (eta_j + E_ij)``
    (docs/usv.md#graph-and-formation-errors, w_ij = a_ij / d_i) must go to zero. Graph, offsets and
    N are scenario data (:mod:`smc_gym.scenarios.usv`).

    | Import             | `from smc_gym.envs import usv_formation_v0`                 |
    |--------------------|-------------------------------------------------------------|
    | Actions            | Continuous                                                  |
    | Parallel API       | Yes (parallel-native; `env()` is the AEC view)              |
    | Manual Control     | No                                                          |
    | Agents             | `agents = ['usv_1', ..., 'usv_N']` (paper: N = 2)           |
    | Action Shape       | (3,)                                                        |
    | Action Values      | [-2500, 2500] N, [-2500, 2500] N, [-1000, 1000] N m         |
    | Observation Shape  | (13 + 12 D,), D = maximum in-degree (paper: (37,))         |
    | Observation Values | (-inf, inf)                                                 |
    | State Shape        | (9 N + 10,)                                                 |

    ## Dynamics

    Fossen 3-DOF model per follower (paper eqs. 1-2, restored in docs/usv.md#dynamics):
    ``etadot = R(psi) nu``, ``M nudot + C(nu) nu + Dbar nu + Deltad(nu) = tau + tau_w(t)``,
    m11 = 200 kg, m22 = 250 kg, m33 = 80 kg m^2, d11 = 70 kg/s, d22 = 100 kg/s,
    d33 = 50 kg m^2/s (:mod:`smc_gym.dynamics.usv`). Control period dt = 0.01 s; RK4 with
    ``substeps`` = 10 sub-steps of 1 ms, tau held (ZOH); tau_w and Deltad evaluated at every
    RK4 stage. All followers are integrated over the same step. psi is never wrapped.
    With numba installed (``pip install "smc-gym[fast]"``) the integration runs compiled
    from the same equations and gives the same floats (:mod:`smc_gym.jit`; ``SMC_GYM_JIT``).
    The leader eta_L = [3 sin t, 3 cos t, -t] is evaluated in closed form.

    ## Action Space

    Per agent ``Box([-2500, -2500, -1000], [2500, 2500, 1000], (3,), float64)``: the
    body-frame force/moment tau_i = [tau_u (N), tau_v (N), tau_r (N m)]. Finite actions
    outside the Box are clipped (that is the actuator limit); a wrong shape/type, NaN/inf,
    an action for an unknown agent or a missing live agent raise ``InvalidActionError`` (a
    ``ValueError``).

    ## Observation Space

    Per agent ``Box(-inf, inf, (13 + 12 D,), float64)``, D = the scenario's maximum
    in-degree. Slot k (k = 0..D-1) holds the k-th in-neighbour of the agent (the leader
    first if it is one, then followers by index); unused slots are all zeros (present = 0).

    | idx | observation | unit |
    | --- | --- | --- |
    | 0-2 | eta_i = [x_i (north), y_i (east), psi_i (unwrapped)] | m, m, rad |
    | 3-5 | etadot_i = R(psi_i) nu_i | m/s, m/s, rad/s |
    | 6-8 | a_i, measured inertial acceleration etaddot_i at t_k under tau_(k-1) (0 at reset) | m/s^2, m/s^2, rad/s^2 |
    | 9+12k | present: 1 if slot k is an in-neighbour, else 0 | - |
    | 10+12k | is_leader: 1 if the neighbour is the leader L | - |
    | 11+12k | w_ij = a_ij / d_i, the neighbour's weight in z_i | - |
    | 12+12k .. 14+12k | eta_j + E_ij (E_ij = E_iL - E_jL; E_iL for the leader) | m, m, rad |
    | 15+12k .. 17+12k | etadot_j | m/s, m/s, rad/s |
    | 18+12k .. 20+12k | a_j (the leader: etaddot_L) | m/s^2, m/s^2, rad/s^2 |
    | 9+12D .. 11+12D | leader jerk etadddot_L (broadcast) | m/s^3, m/s^3, rad/s^3 |
    | 12+12D | t | s |

    For the paper's two followers (D = 2): 37 floats; slot 0 is the leader, slot 1 the
    other follower (docs/usv.md#observation-and-action lists 31 of them; the 6 flags/weights are
    added [C]). ``state()`` (centralised critics): followers' [eta_i, nu_i] (6 N), z_i (3 N), eta_L,
    etadot_L, etaddot_L (9), t (1).

    ## Disturbances

    tau_w(t) = [100 + 50 sin(0.02 t) cos t, 200 + 50 sin(0.03 t) cos(0.8 t), 50 cos(0.01 t)]
    (N, N, N m, body frame) and Deltad(nu) (``deltaD_mode`` "vector" (default), "diag-matrix"
    or "off"; docs/usv.md#disturbances-and-uncertainty), both times ``disturbance_scale`` (1 =
    paper, 0 = nominal, "random" = U[0, 2] per episode). Controllers never observe them;
    ``infos[agent] ["disturbance"]`` = [tau_w (3), Deltad (3)] for logging.

    ## Rewards

    Per agent, at t_(k+1): ``r_i = -dt [ sum_c (z_ic / zs_c)^2 + 0.01 sum_c (tau_ic /
    tau_max_c)^2 ]`` with zs = (1 m, 1 m, 0.2 rad): formation error plus a small effort
    penalty.

    ## Starting State

    From the scenario (6 numbers per follower, nu = 0 in the paper scenarios):
    ``usv_paper_ex1``: eta_1(0) = [-3, 3, 5 pi/6], eta_2(0) = [-1, -5, pi]; ``usv_train``
    draws them uniformly around those.

    ## Episode End

    Truncated for all agents at the scenario's duration (30 s = 3000 steps) or after
    ``max_cycles`` steps, whichever comes first (``max_steps``); a step after
    the episode ended (or before the first reset) raises ``gymnasium.error.ResetNeeded``. A non-finite
    state or one beyond ``STATE_BOUNDS`` terminates all agents (``infos[a]["diverged"]``
    True) and the last finite observations are returned.

    ## Arguments

    ``usv_formation_v0.parallel_env(scenario="usv_paper_ex1", dt=0.01, substeps=10,
    duration=None, max_cycles=None, disturbance_scale=None, deltaD_mode=None,
    render_mode=None)`` (``env(...)``: the same); None means "the scenario's value"
    (``max_cycles``: PettingZoo's, an integer >= 1 of steps; None = no limit beyond the
    duration). ``scenario`` is a name or a ``USVScenario``
    (:func:`smc_gym.scenarios.usv.formation_scenario`). ``reset(seed=..., options=...)``:
    options are accepted and ignored.

    ## Infos

    ``infos[agent]``: ``t``, ``state`` (eta_i, nu_i: 6), ``reference`` (eta_L + E_iL: 3),
    ``formation_error`` (z_i: 3), ``control`` (applied tau over [t_k, t_(k+1)); zero at
    reset), ``disturbance`` (6), ``acceleration`` (a_i), ``disturbance_scale``,
    ``diverged``. After step k everything but ``control`` is at t_(k+1).

    ## Version History

    * v0: initial release (docs/usv.md).
    """

    # render_fps = 1 / dt (one frame per step plays in real time; smc_gym.render.RealTimeMetadata)
    metadata: ClassVar[dict] = RealTimeMetadata({
        "name": "usv_formation_v0",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
    })
    env_id: ClassVar[str] = "usv_formation_v0"
    plant: ClassVar[str] = "usv"
    default_dt: ClassVar[float] = 0.01
    default_substeps: ClassVar[int] = 10
    settings_type = USVSettings  # smc_gym/envs/settings.py: every setting, its type, range and unit
    schema = USVSettings.schema()

    def __init__(
        self,
        scenario: str | Scenario | None = None,
        *,
        dt: float | None = None,
        duration: float | None = None,
        substeps: int | None = None,
        max_cycles: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        sc = resolve_scenario(scenario, self.plant)
        self.scenario = sc
        where = f"{self.env_id} (scenario {sc.name!r})"
        self.cfg = self.settings_type.resolve(sc.settings, kwargs, where)
        if not hasattr(sc, "n_followers"):
            raise ConfigError(
                f"{where}: a USV scenario needs the formation (graph and offsets); build it with "
                "smc_gym.scenarios.usv.formation_scenario"
            )
        self.dt, self.duration, self.substeps, self._duration_steps = time_settings(
            dt, duration, substeps, (self.default_dt, sc.duration, self.default_substeps), where)
        self.max_cycles = max_cycles  # sets max_steps
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"{where}: render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.jit = jit.enabled()  # compiled RK4 of the followers (same floats), see smc_gym.jit
        self._stepper = None

        n = sc.n_followers
        self.n_followers = n
        self._diverged_reward = (0.0,) * n  # the rewards of a diverged step
        self.possible_agents = [f"usv_{i + 1}" for i in range(n)]
        # where each info array sits in the infos' one buffer: per key over all agents, per agent
        size_n = [size * n for _, size in INFO_ARRAYS]
        starts = [sum(size_n[:j]) for j in range(len(size_n))]
        self._key_spans = tuple((key, slice(k, k + s)) for (key, _), k, s in zip(INFO_ARRAYS, starts, size_n))
        self._agent_spans = tuple(
            (agent, tuple((key, slice(k + size * i, k + size * (i + 1))) for (key, size), k in zip(INFO_ARRAYS, starts)))
            for i, agent in enumerate(self.possible_agents))
        self.agents: list[str] = []
        adj = sc.adjacency
        self.task = task = FormationTask(adj, sc.offsets)  # graph, observation, z, reward (written once)
        self._obs_spans = tuple((a, slice(i * task.obs_size, (i + 1) * task.obs_size))
                                for i, a in enumerate(self.possible_agents))
        self._offsets = sc.offsets
        self._consts = task.constants()
        d_max = task.max_in_degree
        self.nominal = USVNominal(
            dyn.USVParams(), tuple(self.possible_agents), adj, sc.offsets, task.neighbours, task.weights,
            d_max, task.obs_size,
        )
        self._true = dyn.USVParams()
        self._bound_list = STATE_BOUNDS * n  # |x| above this ends the episode (every follower's entries)
        high = np.array(TAU_MAX, dtype=np.float64)
        self._act_low, self._act_high = -high, high
        self._action_spaces = {a: spaces.Box(-high, high, dtype=np.float64) for a in self.possible_agents}
        self._obs_spaces = {
            a: spaces.Box(-np.inf, np.inf, shape=(task.obs_size,), dtype=np.float64) for a in self.possible_agents
        }
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(9 * n + 10,), dtype=np.float64)
        self.np_random, self.np_random_seed = seeding.np_random(None)
        self._seeded = False
        self._x: list[list[float]] = []
        self._history: list | None = None
        self._renderer: Any = None  # smc_gym.render.Renderer, made at the first render()

    # ------------------------------------------------------------------------- spaces
    def observation_space(self, agent: str) -> spaces.Box:
        try:
            return self._obs_spaces[agent]
        except KeyError:
            raise KeyError(f"{self.env_id}: unknown agent {agent!r}; possible agents: {self.possible_agents}") from None

    def action_space(self, agent: str) -> spaces.Box:
        try:
            return self._action_spaces[agent]
        except KeyError:
            raise KeyError(f"{self.env_id}: unknown agent {agent!r}; possible agents: {self.possible_agents}") from None

    @property
    def t(self) -> float:
        return self._t

    @property
    def max_cycles(self) -> int | None:
        """PettingZoo's ``max_cycles``: every agent is truncated after this many steps (None:
        at the duration only); ``max_steps`` is whichever comes first. Settable, as
        ``parallel_api_test`` does: the next step truncates if the episode is that long."""
        return self._max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int | None) -> None:
        if value is not None:
            value = integer_in("max_cycles", value, f"{self.env_id} (scenario {self.scenario.name!r})", 1,
                               MAX_EPISODE_STEPS)
        self._max_cycles = value
        self.max_steps = self._duration_steps if value is None else min(value, self._duration_steps)

    # ------------------------------------------------------------------------ dynamics
    def _deriv_fn(self, ep: USVEpisode, xp):
        # followers share one float time: tau_w(t) is memoised per stage time on floats
        return dyn.make_rhs(self._true, ep.disturbance_scale, ep.deltad_mode, xp, SCALAR, memo=True)

    def _measure_acc(self, t: float, x: list, u: list) -> list:
        """a_i = etaddot_i at (t, x) under the applied u (true acceleration,
        docs/usv.md#measured-acceleration)."""
        return measured_accel(self._f, t, x, u, SCALAR)

    # ----------------------------------------------------------------------------- API
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        rng = self.np_random
        sc = self.scenario
        x0 = sc.initial_state.sample(rng)
        self._leader = sc.reference.sample(rng)
        ds = self.cfg.disturbance_scale
        if ds == "random":
            ds = float(rng.uniform(*DS_RANGE))
        self._ep = USVEpisode(float(ds), dyn.deltad_mode_code(self.cfg.deltaD_mode))
        self._f = self._deriv_fn(self._ep, SCALAR)
        if self.jit:
            from smc_gym.dynamics import usv_kernel  # imports numba: only when enabled

            self._stepper = usv_kernel.make_stepper(self._true, self._ep.disturbance_scale, self._ep.deltad_mode,
                                                    self.dt, self.substeps, STATE_BOUNDS)
        n = self.n_followers
        self._x = [[float(v) for v in x0[6 * i: 6 * i + 6]] for i in range(n)]
        self._u = [[0.0, 0.0, 0.0] for _ in range(n)]
        self._k = 0
        self._t = 0.0
        self.agents = list(self.possible_agents)
        self._acc = [self._measure_acc(0.0, x, u) for x, u in zip(self._x, self._u)]
        self._update_leader()
        self._last_obs = obs = self._observations()
        if self.render_mode is not None:
            self._history = [self._snapshot()]
        return self._per_agent(obs.copy()), self._infos()

    def step(self, actions: dict):
        if not self.agents:
            raise gym.error.ResetNeeded(self.reset_needed_message())
        agents = self.agents
        obs, rewards, terminated, truncated, infos = sp.protocol_step(self, actions)  # smc_gym.envs.step
        return (self._per_agent(obs), dict(zip(agents, rewards)), dict.fromkeys(agents, terminated),
                dict.fromkeys(agents, truncated), infos)

    def reset_needed_message(self) -> str:
        """Why a step is refused: never reset, or the episode (every agent) has ended."""
        if not self._x:
            return f"{self.env_id}: call reset() before step()"
        return (f"{self.env_id}: the episode has ended (terminated or truncated at t = {self._t:.6g} s, "
                f"step {self._k} of {self.max_steps}; no live agents); call reset() before step()")

    def _per_agent(self, flat: np.ndarray) -> dict:
        """{agent: its observation}, views of the flat array of all agents' observations."""
        return {a: flat[span] for a, span in self._obs_spans}

    # --------------- the step protocol's hooks (smc_gym.envs.step.protocol_step; the view's own _check)
    # actions: clipped [tau_u, tau_v, tau_r] per follower; obs: one flat array; rewards per agent
    def _integrate(self, us, resetting):
        t0, t1 = self._t, (self._k + 1) * self.dt
        if self._stepper is not None:  # compiled, same floats and checks
            x_new, acc, why = self._stepper(t0, t1, self._x, us)
            return x_new, (us, acc, why)
        cache = getattr(self._f, "cache", None)
        if cache is not None:
            cache.clear()  # tau_w at this step's stage times, shared by the followers
        x_new = [rk4(self._f, t0, x, u, self.dt, self.substeps) for x, u in zip(self._x, us)]
        why = sp.divergence([v for x in x_new for v in x], self._bound_list)
        acc = None
        if why is None:
            acc = [self._measure_acc(t1, x, u) for x, u in zip(x_new, us)]
            if not all(math.isfinite(v) for a in acc for v in a):
                why = sp.NON_FINITE
        return x_new, (us, acc, why)

    def _diverges(self, x_new, extra):
        why = extra[2]  # the state's check and the accelerations', in _integrate
        return (False, False) if why is None else (True, why == sp.BEYOND_BOUNDS)

    def _commit(self, live, bad, x_new, extra):
        self._k += 1
        us, acc, _ = extra
        if bad:  # the last finite state, leader and acceleration; the applied control and t_(k+1)
            self._u, self._t = us, self._k * self.dt
            return None, 0.0, False, False
        self._x, self._u, self._acc, self._t = x_new, us, acc, self._k * self.dt
        self._update_leader()
        self._last_obs = obs = self._observations()
        return obs, self._rewards(), False, False

    def _step_infos(self, live, diverged, beyond, terminated, truncated, extra) -> dict:
        if terminated or truncated:
            self._end_episode()
        infos = self._infos()
        if diverged:
            why = sp.reason(beyond)
            for inf in infos.values():
                inf["diverged"] = True
                inf["termination"] = why
        elif self._history is not None:
            self._record()
        return infos

    def _end_episode(self) -> None:
        self.agents = []

    def _record(self) -> None:
        self._history.append(self._snapshot())
        if self.render_mode == "human":
            self.render()

    def _check(self, actions: Any) -> list[list[float]]:
        if not isinstance(actions, dict):
            raise InvalidActionError(
                f"{self.env_id}: actions must be a dict {{agent: array of shape (3,)}} for agents {self.agents}, "
                f"got {type(actions).__name__}"
            )
        unknown = sorted(set(actions) - set(self.agents), key=str)
        if unknown:
            raise InvalidActionError(
                f"{self.env_id}: actions given for unknown or finished agent(s) {unknown}; live agents: {self.agents}"
            )
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise InvalidActionError(
                f"{self.env_id}: no action for live agent(s) {missing}; give one body-frame [tau_u (N), tau_v (N), "
                f"tau_r (N m)] per agent in {self.agents}"
            )
        return [
            validate_action(actions[a], self._act_low, self._act_high, f"{self.env_id} agent {a!r}").tolist()
            for a in self.possible_agents
        ]

    # -------------------------------------------------------------------- internals
    def _update_leader(self) -> None:
        t = self._t
        r, rd, rdd = self._leader(t, SCALAR)
        self._lead = (r, rd, rdd, self._leader.jerk(t, SCALAR))

    def _observations(self) -> np.ndarray:
        """Every agent's observation at t_k in one flat array (agent order; layout in the
        class docstring), and each z_i (docs/usv.md#graph-and-formation-errors) into ``self._z``
        (:meth:`FormationTask.observe`)."""
        flat, self._z = self.task.observe(self._x, self._acc, self._lead, self._t, self._consts, SCALAR)
        return np.array(flat, dtype=F64)

    def _rewards(self) -> list:
        """Per agent: -dt [sum_c (z_c / zs_c)^2 + 0.01 sum_c (tau_c / tau_max_c)^2] (class docstring)."""
        return self.task.rewards(self._z, self._u, self.dt)

    def _infos(self) -> dict:
        """Per-agent info dicts. Their arrays (:data:`INFO_ARRAYS`) are views of one fresh float64
        buffer ``self._flat`` laid out key by key over the agents (state of usv_1, usv_2, ..., then
        reference, ...): the single-agent view hands out a view per key (``_key_spans``)."""
        l0, l1, l2 = self._lead[0]
        ds, mode = self._ep.disturbance_scale, self._ep.deltad_mode
        tw = dyn.wave(self._t, ds, math.sin, math.cos)  # ds tau_w(t), the same for every follower
        xs = self._x
        buf: list = []
        for x in xs:
            buf += x
        for off in self._offsets:
            buf += (l0 + off[0], l1 + off[1], l2 + off[2])
        for v in (*self._z, *self._u):
            buf += v
        for x in xs:
            d0, d1, d2 = dyn.delta_d(x[3], x[4], x[5], mode, SCALAR)
            buf += tw
            buf += (ds * d0, ds * d1, ds * d2)
        for a in self._acc:
            buf += a
        self._flat = flat = np.array(buf, dtype=F64)
        t = self._t
        out = {}
        for agent, spans in self._agent_spans:
            inf = {"t": t}
            for key, span in spans:
                inf[key] = flat[span]
            inf["disturbance_scale"] = ds
            inf["diverged"] = False
            out[agent] = inf
        return out

    def state(self) -> np.ndarray:
        """Global view: [eta_i, nu_i] per follower (6 N), z_i (3 N), eta_L, etadot_L, etaddot_L, t."""
        if not self._x:
            raise gym.error.ResetNeeded(f"{self.env_id}: call reset() before state()")
        v = [c for x in self._x for c in x] + [c for z in self._z for c in z]
        v += list(self._lead[0]) + list(self._lead[1]) + list(self._lead[2]) + [self._t]
        return np.array(v, dtype=np.float64)

    # -------------------------------------------------------------------------- render
    # render() and close(): smc_gym.render.RenderedEnv (a Renderer drawing _draw)
    def _snapshot(self):
        return (self._t, [list(x[:3]) for x in self._x], list(self._lead[0]))

    def _draw(self, canvas) -> None:
        """The vessels as hulls in the north-east plane with the leader, the desired slots and
        trails; each follower's distance to its slot and heading error over time."""
        from smc_gym.render import draw_usv

        draw_usv(canvas, env_id=self.env_id, scenario=self.scenario.name, t=self._t, positions=[x[:3] for x in self._x],
                 leader=self._lead[0], offsets=self._offsets, hist=self._history, names=self.possible_agents)
