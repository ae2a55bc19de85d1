"""Native vector env of the USV formation's single-agent view (``smc_gym/USVFormation-v0``).

``gym.make_vec("smc_gym/USVFormation-v0", num_envs=N, vectorization_mode="vector_entry_point",
**kwargs)`` builds a :class:`USVFormationVectorEnv`: N copies of
:class:`~smc_gym.envs.usv_single.USVFormationGymEnv` stepped together, with every kwarg of the
single env (``scenario``, ``dt``, ``substeps``, ``duration``, ``disturbance_scale`` including
``"random"``, ``deltaD_mode``).

One copy of the equations: the plant is :func:`smc_gym.dynamics.usv.make_rhs` with
``xp = tp = ARRAY`` (no memo: the envs' times differ after an autoreset) and the measured
acceleration :func:`smc_gym.dynamics.usv.accel`, evaluated on state components of shape
(n, N) (n followers, N envs); the times (N,) and the disturbance scales (N,) broadcast over
the followers, so tau_w(t) is evaluated once per env and stage. The observation, formation-error and reward
functions are those of :mod:`smc_gym.envs.usv_task` (the ones the parallel env uses), evaluated
on (N,) components; a test checks N vector envs against N single envs to 1e-12.

With numba (:func:`smc_gym.jit.enabled`) the plant runs compiled instead:
:class:`smc_gym.dynamics.usv_kernel.BatchStepper` loops over the envs and followers calling the
same :func:`smc_gym.dynamics.usv.deriv` (RK4 of the control period and the measured
accelerations), with the numpy path's floats bit for bit (``tests/test_usv_batched_kernels.py``).

Randomness per env, as in the single env: env i is seeded with ``seed + i`` and draws, at
every (auto)reset from its own generator, the scenario's initial state, the leader, then the
disturbance scale when ``disturbance_scale="random"``.

Autoreset: ``autoreset_mode=`` (``"NextStep"`` by default, ``"SameStep"``, ``"Disabled"`` or
the :class:`gymnasium.vector.AutoresetMode`), as :class:`smc_gym.envs.vector.SMCVectorEnv`;
the modes' semantics (``SAME_STEP``'s ``final_obs`` / ``final_info``, ``DISABLED``'s frozen
envs) are :class:`smc_gym.envs.step.BatchStep`'s. In ``NEXT_STEP``, when env i ends at step
t, the call at step t + 1 ignores its action, resets it and returns its first observation
with reward 0 and terminated = truncated = False. A batched policy
(``agents.make_policy("usv/asofntsmc", venv)``) should ``reset(indices)`` those envs before
acting on that observation (:func:`smc_gym.rollout.run_batched` does it).
``reset(options={"reset_mask": mask})`` resets only the masked envs (Gymnasium 1.x).

Divergence (a non-finite state or acceleration, or a state beyond ``STATE_BOUNDS``) ends that
env's episode as in the single env: terminated, reward 0, the last finite observation, and
``info["diverged"]`` / ``info["termination"]`` set. Nothing non-finite leaves the env.

Infos follow Gymnasium's vector convention (what ``SyncVectorEnv`` builds from the single
envs' infos): every key holds an array over the envs and ``"_key"`` its boolean mask; the
per-agent dicts sit under ``"agents"`` the same way. ``"termination"`` (an object array of
reasons) appears only when some env diverged, masked to those envs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from smc_gym import jit
from smc_gym.backend import ARRAY, SCALAR
from smc_gym.dynamics import usv as dyn
from smc_gym.dynamics.integrators import rk4
from smc_gym.envs.step import BatchStep, divergence
from smc_gym.envs.usv_single import USVFormationGymEnv
from smc_gym.envs.usv_task import DS_RANGE, STATE_BOUNDS, measured_accel
from smc_gym.envs.vector import same_step
from smc_gym.errors import InvalidActionError
from smc_gym.scenarios import set_index, stack


class USVFormationVectorEnv(BatchStep, VectorEnv):
    """N USV formation envs (single-agent view) stepped together; see the module docstring.

    Action (N, 3 n): row i is env i's [tau_1, ..., tau_n] (body frame, N, N, N m), clipped to
    the single env's Box; a wrong shape/dtype or a non-finite entry raises
    ``InvalidActionError``. Observation (N, n n_obs): row i is env i's single-env observation.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    #: while every env is at the same step (always, unless an env diverged), hand the plant one
    #: float time (tau_w once per RK4 stage for the whole batch, as the single env computes it);
    #: False always passes the (N,) time array (same values; for benchmarks and debugging)
    share_time: bool = True

    def __init__(self, num_envs: int = 1, scenario: Any = None, autoreset_mode: Any = AutoresetMode.NEXT_STEP,
                 **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        kwargs.pop("render_mode", None)
        self.num_envs = N = int(num_envs)
        self.proto = USVFormationGymEnv(scenario, **kwargs)  # configuration and spaces; never stepped
        par = self.proto.par
        self.par = par
        self.env_id = self.proto.env_id + f" (vector, N={N})"
        self._set_autoreset_mode(autoreset_mode)
        self.dt, self.max_steps, self.substeps = par.dt, par.max_steps, par.substeps
        self.duration, self.scenario, self.cfg = par.duration, par.scenario, par.cfg
        self.agents = list(self.proto.agents)
        self.n_followers = self.proto.n_followers
        self.position_index = self.proto.position_index
        self.n_obs = self.proto.n_obs
        self.single_observation_space = self.proto.observation_space
        self.single_action_space = self.proto.action_space
        self.observation_space = batch_space(self.single_observation_space, N)
        self.action_space = batch_space(self.single_action_space, N)
        self._low, self._high = self.proto._act_low, self.proto._act_high

        # the task (observation, z, reward) is the parallel env's, evaluated on (N,) components;
        # its constant entries (slot headers, padding) as (N,) rows: the observation is one array call
        self.task = par.task
        self._consts = self.task.constants(lambda v: np.full(N, v))
        self._offs_b = np.array(par._offsets, dtype=np.float64).T[:, :, None]  # E_iL as (3, n, 1)
        self._bounds = np.array(STATE_BOUNDS)[:, None, None]
        self._dmode = dyn.deltad_mode_code(self.cfg.deltaD_mode)
        self._ds = np.zeros(N)  # disturbance scale per env; the rhs closure reads it in place
        self._f = dyn.make_rhs(par._true, self._ds, self._dmode, ARRAY, ARRAY, memo=False)  # per-env times
        self._f_shared = dyn.make_rhs(par._true, self._ds, self._dmode, ARRAY, SCALAR, memo=True)  # one float time
        self._stepper = None  # the compiled plant (same floats) when smc_gym.jit is enabled
        if jit.enabled():
            from smc_gym.dynamics import usv_kernel  # imports numba: only when enabled

            self._stepper = usv_kernel.BatchStepper(par._true, self._ds, self._dmode, self.dt, self.substeps)
        self._rngs: list[np.random.Generator] = []

    @property
    def nominal(self) -> Any:
        return self.par.nominal

    # ------------------------------------------------------------------------- resets
    def _draw(self, idx, x: np.ndarray) -> None:
        """New episodes for envs ``idx`` from their own generators, in the single env's order
        of draws: initial state, leader, disturbance scale ("random"). Writes x (6, n, N)."""
        sc, n = self.scenario, self.n_followers
        ds_cfg = self.cfg.disturbance_scale
        for i in idx:
            rng = self._rngs[i]
            x0 = np.asarray(sc.initial_state.sample(rng), dtype=np.float64)
            leader = sc.reference.sample(rng)
            ds = float(rng.uniform(*DS_RANGE)) if ds_cfg == "random" else float(ds_cfg)
            x[:, :, i] = x0.reshape(n, 6).T
            self._ds[i] = ds
            self._leaders[i] = leader
            if self._lead_b is not None:
                set_index(self._lead_b, i, leader)

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every env (an int ``s`` seeds env i with ``s + i``, a list one seed per env,
        None continues each env's own stream), or only the envs of ``options["reset_mask"]``
        (see :class:`~smc_gym.envs.step.BatchStep`)."""
        masked = self._masked_reset(seed, options)
        if masked is not None:
            return masked
        N, n = self.num_envs, self.n_followers
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        self._seed_streams(seed)
        self._x = np.zeros((6, n, N))
        self._u = np.zeros((3, n, N))
        self._acc = np.zeros((3, n, N))
        self._k = np.zeros(N, dtype=np.int64)
        self._t = np.zeros(N)
        self._done = np.zeros(N, dtype=bool)
        self._leaders = [None] * N
        self._lead_b = None
        self._lead = None
        self._last_obs = np.zeros((N, n * self.n_obs))
        return self._reset_masked(np.ones(N, dtype=bool))

    def _reset_masked(self, mask: np.ndarray):
        """New episodes for the envs in ``mask`` (their streams as they are); the others keep
        everything. Returns the observations (the others' rows as last returned) and the infos."""
        N = self.num_envs
        x = self._x.copy()
        self._draw(np.flatnonzero(mask), x)
        if self._lead_b is None:
            self._lead_b = stack(self._leaders)
        u = np.where(mask[None, None], 0.0, self._u)
        k = np.where(mask, 0, self._k)
        t = np.where(mask, 0.0, self._t)
        with np.errstate(all="ignore"):
            acc = self._measure(k, t, x, u)
        self._commit_masked(mask, x, u, acc, k, t)
        obs = self._observe()
        obs = np.where(mask[:, None], obs, self._last_obs)
        self._last_obs = obs.copy()
        self._done = self._done & ~mask
        return obs, self._infos(mask, np.zeros(N, dtype=bool), None)

    # ------------------------------------------------ the step protocol's plant parts
    # (the protocol itself is smc_gym.envs.step.protocol_step, run by BatchStep.step)
    def _integrate(self, a, resetting):
        N, n = self.num_envs, self.n_followers
        # U[c, f, e] = a[e, 3 f + c]
        u = np.ascontiguousarray(a.T.reshape(n, 3, N).transpose(1, 0, 2))
        with np.errstate(all="ignore"):
            stepper = self._plant_kernel()
            if stepper is not None:
                x = stepper.step(self._t, self._x, u)
            else:
                f, t0 = self._rhs(self._k, self._t)
                x = np.array(rk4(f, t0, list(self._x), list(u), self.dt, self.substeps))
            k = self._k + 1
            if resetting.any():
                idx = np.flatnonzero(resetting)
                self._draw(idx, x)
                u[:, :, idx] = 0.0
                k[idx] = 0
            t = k * self.dt
            acc = self._measure(k, t, x, u)
        return x, (u, k, t, acc)

    def _diverges(self, x, extra):
        """The state's check, then a non-finite measured acceleration ends the episode too (the
        single env's checks, in its order)."""
        nonfinite, beyond = divergence(x, self._bounds, ARRAY)
        nonfinite |= ~np.isfinite(extra[3]).all(axis=(0, 1)) & ~beyond
        return nonfinite | beyond, beyond

    def _commit(self, live, bad, x, extra):
        u, k, t, acc = extra
        ok, frozen = ~(bad & live), self._frozen
        if frozen is not None:  # DISABLED: the ended envs keep state, time and step counter
            ok = ok & ~frozen
            u = np.where(frozen, 0.0, u)  # nothing applied
            k, t = np.where(frozen, self._k, k), np.where(frozen, self._t, t)
        self._commit_masked(ok, x, u, acc, k, t)
        return self._observe(), self._rewards(), False, False

    def _step_infos(self, live, diverged, beyond, terminated, truncated, extra) -> dict:
        N = self.num_envs
        reason = None
        if diverged.any():  # the single env's order of checks: non-finite state, bounds, acceleration
            reason = np.full(N, None, dtype=object)
            reason[diverged] = np.where(beyond[diverged], "state_bounds", "non_finite").tolist()
        return self._infos(np.ones(N, dtype=bool), diverged, reason)

    def _check(self, actions) -> np.ndarray:
        N, m = self.num_envs, 3 * self.n_followers
        try:
            a = np.asarray(actions)
        except Exception as exc:  # noqa: BLE001 - anything unconvertible is a bad action
            raise InvalidActionError(f"{self.env_id}: actions must be a real array of shape {(N, m)}") from exc
        if a.dtype.kind not in "iuf" or a.shape != (N, m):
            raise InvalidActionError(
                f"{self.env_id}: actions must be a real array of shape {(N, m)} (row i: env i's followers' "
                f"body-frame [tau_u, tau_v, tau_r] stacked in the order {self.agents}), got shape "
                f"{getattr(a, 'shape', None)} dtype {a.dtype}"
            )
        a = a.astype(np.float64, copy=False)
        fin = np.isfinite(a).all(axis=1)
        if not fin.all():
            raise InvalidActionError(f"{self.env_id}: actions must be finite; envs {np.flatnonzero(~fin).tolist()} are not")
        return np.minimum(np.maximum(a, self._low), self._high)

    # ------------------------------------------------------------------------ helpers
    def _plant_kernel(self):
        """The compiled plant, or None: numba off, or ``_rhs`` replaced on the instance (a
        patched right-hand side, e.g. an injected fault, runs on the numpy path it patches)."""
        return None if "_rhs" in self.__dict__ else self._stepper

    def _rhs(self, k, t):
        """(plant rhs, its time argument): one float time while all envs are at step k[0]."""
        if self.share_time and same_step(k):
            self._f_shared.cache.clear()  # tau_w memo of this step's stage times (ds may have changed)
            return self._f_shared, float(t[0])
        return self._f, t

    def _measure(self, k, t, x, u) -> np.ndarray:
        """a_i = etaddot_i at (t, x) under the applied u, the single env's _measure_acc."""
        stepper = self._plant_kernel()
        if stepper is not None:
            return stepper.accel(t, x, u)
        f, t = self._rhs(k, t)
        return np.array(measured_accel(f, t, x, u, ARRAY))

    def _commit_masked(self, ok, x, u, acc, k, t) -> None:
        """Take the new state of the envs in ``ok``; the others keep the last finite state,
        leader and acceleration but take the applied control and the new time (single env)."""
        lead = self._lead_b(t, ARRAY)
        lead = np.array([*lead, self._lead_b.jerk(t, ARRAY)])  # (4, 3, N): eta_L and 3 derivatives
        if ok.all() or self._lead is None:
            self._x, self._acc, self._lead = x, acc, lead
        else:
            self._x = np.where(ok, x, self._x)
            self._acc = np.where(ok, acc, self._acc)
            self._lead = np.where(ok, lead, self._lead)
        self._u, self._k, self._t = u, k, t

    def _observe(self) -> np.ndarray:
        """Observations (N, n n_obs) and z (3, n, N): :meth:`FormationTask.observe` on (N,) components."""
        x, acc, n = self._x, self._acc, self.n_followers
        # components as lists of (N,) rows (a list += an ndarray would be numpy's broadcast add)
        flat, zs = self.task.observe([list(x[:, i]) for i in range(n)], [list(acc[:, i]) for i in range(n)],
                                     [list(v) for v in self._lead], self._t, self._consts, ARRAY)
        self._z = np.array(zs).transpose(1, 0, 2)
        return np.array(flat).T.copy()

    def _rewards(self) -> np.ndarray:
        """Sum over followers of the task's per-agent rewards (:meth:`FormationTask.rewards`)."""
        # all followers at once: components (n, N), so r_i is (n, N) (same floats as per follower)
        r_i = self.task.rewards([self._z], [self._u], self.dt)[0]
        total = r_i[0]
        for i in range(1, self.n_followers):
            total = total + r_i[i]
        return total

    def _infos(self, mask: np.ndarray, diverged: np.ndarray, reason: np.ndarray | None) -> dict:
        """The single envs' infos batched as SyncVectorEnv batches them (values, ``_key`` masks)."""
        N, n = self.num_envs, self.n_followers
        x, t, ds = self._x, self._t, self._ds
        tw = dyn.tau_w(t, ARRAY)
        dd = dyn.delta_d(x[3], x[4], x[5], self._dmode, ARRAY)
        dist = np.empty((6, n, N))
        for c in range(3):
            dist[c] = ds * tw[c]
            dist[3 + c] = ds * dd[c]
        ref = self._lead[0][:, None, :] + self._offs_b  # eta_L + E_iL, (3, n, N)
        per = {  # (k, n, N) arrays -> (N, n, k)
            "state": x, "reference": ref, "formation_error": self._z, "control": self._u,
            "disturbance": dist, "acceleration": self._acc,
        }
        per = {key: np.ascontiguousarray(v.transpose(2, 1, 0)) for key, v in per.items()}
        def entry(values: dict) -> dict:
            out: dict[str, Any] = {}
            for key, v in values.items():
                out[key] = v
                out["_" + key] = mask.copy()
            if reason is not None:
                out["termination"] = reason.copy()
                out["_termination"] = diverged & mask
            return out

        agents: dict[str, Any] = {}
        for i, ag in enumerate(self.agents):
            d = {"t": t.copy()}
            d.update({key: v[:, i].copy() for key, v in per.items()})
            d["disturbance_scale"] = ds.copy()
            d["diverged"] = diverged.copy()
            agents.update({ag: entry(d), "_" + ag: mask.copy()})
        top = {"t": t.copy(), "diverged": diverged.copy()}
        top.update({key: v.reshape(N, -1) for key, v in per.items()})
        top["disturbance_scale"] = ds.copy()
        out = entry(top)
        # SyncVectorEnv's key order: the single env's info order
        out["agents"], out["_agents"] = agents, mask.copy()
        return out
