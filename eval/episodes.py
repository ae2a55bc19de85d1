"""One leaderboard episode: (entry, env, scenario, seed) -> a metrics dict; failures captured.

:func:`run_episode` never raises for a problem of the entry or the env: an exception while
building the env or the policy, during the rollout, or a NaN metric gives a result with
``status = "error"`` and the message, so the rest of the leaderboard still completes.

Metric definitions (all from :mod:`smc_gym.metrics` where it has them; ``e`` is the error
signal of the env's protocol, sampled as its plant page (docs/<plant>.md) says, see
:class:`eval.protocol.EnvProtocol`; ``T`` is the horizon, ``K`` the steps actually run, ``u_k`` the
physical control applied over ``[t_k, t_(k+1))``):

============== ==============================================================================
iae            sum_c dt sum_k |e_c|
ise            sum_c dt sum_k e_c^2
mqe            sum_c mean_k e_c^2
rms_ss         steady-state RMS: sqrt(sum_c mean e_c^2) over the samples with t >= ss_from T
               (t >= 5 s of 10 s for the cart-pole and 10 s of 20 s for the QTR, as in
               docs/cartpole.md#metrics-and-sampling and docs/qtr.md#metrics-and-logs; the last
               third for the USV)
settling_time  t of the first sample after the last one with max_c |e_c| > settle_tol; inf
               when the last sample is outside the band
overshoot      constant references only (else empty): max over channels of
               max(0, max_k (y_k - r) sign(r - y_0)) / |r - y_0| * 100 %, i.e. how far the
               response goes past the target, as a percentage of the initial distance; equals
               the max(0, max(y/r) - 1) 100 % of docs/qtr.md#metrics-and-logs when y_0 = 0 (QTR),
               and is also defined for regulation to 0 from y_0 != 0 (cart-pole case 1, hover
               stabilisation), where smc_gym.metrics.overshoot returns 0
ci             chattering index sum_(k>=1) |u_k - u_(k-1)| / (K dt) per channel, then summed
               (cart-pole, QTR), averaged over the motors (docs/hover.md#metrics-and-logs) or summed
               after division by each channel's limit (docs/usv.md#metrics-and-sampling)
energy         sum_c dt sum_k u_c^2
peak_u         max_(k,c) |u_c|
sat_time       dt * #{k : some |u_c| >= limit_c (1 - 1e-9)}
max_du         max_(k>=1, c) |u_c,k - u_c,(k-1)| (the first action is not compared with 0)
success        1 if the episode ran its full horizon: no termination, no divergence
============== ==============================================================================
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import sys
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from eval.protocol import EnvProtocol, get_protocol
from smc_gym import metrics as M

GENERIC_METRICS = (
    "iae", "ise", "mqe", "rms_ss", "settling_time", "overshoot",
    "ci", "energy", "peak_u", "sat_time", "max_du", "success",
)
TRACE_POINTS = 1500  # samples kept of a plotted episode


@dataclass(frozen=True)
class EpisodeTask:
    """Everything that determines one episode's numbers (hashed into the cache key)."""

    env_id: str
    suite: str
    suite_version: str
    scenario: str
    scenario_version: str
    entry: str
    seed: int
    duration: float | None  # horizon (s); None = the scenario's
    source: dict = field(default_factory=lambda: {"kind": "registry"})  # or a checkpoint's spec
    fingerprint: dict = field(default_factory=dict)  # package version, commit, tree hash
    record: bool = False  # keep a downsampled trace for the plots

    def key(self) -> str:
        d = dataclasses.asdict(self)
        src = dict(d["source"])
        src.pop("path", None)  # the file's hash identifies it, not where it lies
        d["source"] = src
        blob = json.dumps(d, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(blob.encode()).hexdigest()

    @property
    def sort_key(self) -> tuple:
        return (self.env_id, self.suite, self.scenario, self.entry, self.seed)


# ------------------------------------------------------------------------------- metrics
def _f(x: Any) -> float | None:
    """A plain float (None stays None)."""
    if x is None:
        return None
    return float(x)


def error_signal(traj, proto: EnvProtocol, env) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """(e, y, r, channel names) at every instant t_0..t_K, in the protocol's error unit."""
    base = env.unwrapped
    if proto.error_source == "formation_error":
        z = np.asarray(traj.extras["formation_error"], dtype=np.float64)
        z = z.reshape(z.shape[0], -1)
        n = z.shape[1] // 3
        names = [f"z{i + 1}_{c}" for i in range(n) for c in ("x", "y", "psi")]
        return z * proto.error_scale, z * proto.error_scale, np.zeros_like(z), names
    idx = list(base.position_index)
    y = np.asarray(traj.states, dtype=np.float64)[:, idx] * proto.error_scale
    r = np.asarray(traj.references, dtype=np.float64)[:, : len(idx)] * proto.error_scale
    names = [base.state_names[i].split(" ")[0] for i in idx]
    return y - r, y, r, names


def _samples(a: np.ndarray, sample: str) -> np.ndarray:
    return a[1:] if sample == "post" else a[:-1]


def control_signal(traj, proto: EnvProtocol) -> np.ndarray:
    """(K, m) physical control applied over [t_k, t_(k+1))."""
    if proto.control_key == "control":
        u = np.asarray(traj.controls, dtype=np.float64)
    else:
        u = np.asarray(traj.extras[proto.control_key], dtype=np.float64)[1:]
    return u.reshape(u.shape[0], -1)


def _step_overshoot(y: np.ndarray, r: np.ndarray) -> float | None:
    """Largest per-channel overshoot (%) of a step to the constant reference r[0]; None if no step."""
    vals = M.overshoot(y, r[0])
    vals = np.atleast_1d(vals)
    vals = vals[np.isfinite(vals)]
    return float(vals.max()) if vals.size else None


def episode_metrics(traj, proto: EnvProtocol, env, scenario) -> dict[str, float | None]:
    """Generic metrics (module docstring) plus the cheap paper-specific ones (the claims section of
    each docs/<plant>.md)."""
    from smc_gym.scenarios.base import ConstantReference

    base = env.unwrapped
    dt = float(traj.dt)
    K = traj.n_steps
    T = float(base.duration)
    e_all, y_all, r_all, names = error_signal(traj, proto, env)
    e = _samples(e_all, proto.sample)
    ts = _samples(traj.t, proto.sample)
    u = control_signal(traj, proto)
    limit = np.asarray(proto.control_limit if proto.control_limit is not None else env.action_space.high, dtype=np.float64)
    T_run = max(K * dt, dt)
    ae = np.max(np.abs(e), axis=1)
    ss = ts >= proto.ss_from * T - 1e-9
    out: dict[str, float | None] = {}
    out["iae"] = float(np.sum(M.iae(e, dt)))
    out["ise"] = float(np.sum(M.ise(e, dt)))
    out["mqe"] = float(np.sum(M.mean_square(e)))
    out["rms_ss"] = float(np.sqrt(np.sum(np.mean(e[ss] ** 2, axis=0)))) if ss.any() else None
    out["settling_time"] = float(M.settling_time(ts, ae, proto.settle_tol))
    out["overshoot"] = (
        _step_overshoot(y_all, r_all) if isinstance(scenario.reference, ConstantReference)
        and proto.error_source == "position" else None
    )
    ci_c = M.chattering_index(u, T_run)
    if proto.ci_mode == "sum":
        out["ci"] = float(np.sum(ci_c))
    elif proto.ci_mode == "mean":
        out["ci"] = float(np.mean(ci_c))
    else:
        out["ci"] = float(np.sum(ci_c / limit))
    out["energy"] = float(np.sum(M.control_energy(u, dt)))
    out["peak_u"] = float(np.max(M.peak(u)))
    out["sat_time"] = float(dt * np.sum(np.any(np.abs(u) >= limit * (1.0 - 1e-9), axis=1)))
    out["max_du"] = float(np.max(np.abs(np.diff(u, axis=0)))) if K > 1 else 0.0
    out["success"] = float(not traj.terminated and not traj.diverged and K >= base.max_steps)
    out.update(_paper_metrics(proto, traj, e, ts, u, names, T, scenario, y_all, r_all))
    return out


def _window(ts: np.ndarray, a: float, b: float = math.inf) -> np.ndarray:
    return (ts >= a - 1e-9) & (ts < b - 1e-9)


def _paper_metrics(proto, traj, e, ts, u, names, T, scenario, y_all, r_all) -> dict[str, float | None]:
    """The cheap metrics of each plant page's claims section (names prefixed by nothing, documented in
    :data:`PAPER_METRICS`)."""
    from smc_gym.scenarios.base import ConstantReference

    out: dict[str, float | None] = {}
    dt = float(traj.dt)
    if proto.plant == "cartpole":
        # TV of edot over t >= T/2 (C4 in docs/cartpole.md#claim-table), final |x_c| (reported, not
        # scored)
        th_dot = np.asarray(traj.states, dtype=np.float64)[1:, 1]
        thd_dot = np.asarray(traj.observations, dtype=np.float64)[1:, 5]
        w = _window(ts, 0.5 * T)
        edot = (th_dot - thd_dot)[w]
        out["tv_edot_ss"] = float(np.sum(np.abs(np.diff(edot)))) if edot.size > 1 else None
        out["final_abs_xc"] = float(abs(traj.states[-1, 2]))
    elif proto.plant == "qtr":
        w = _window(ts, 0.5 * T)
        const = isinstance(scenario.reference, ConstantReference)
        for c, nm in enumerate(("roll", "pitch", "yaw")):
            out[f"ise_{nm}"] = float(M.ise(e[:, c], dt))
            out[f"max_e_ss_{nm}"] = float(np.max(np.abs(e[w, c]))) if w.any() else None
            out[f"tv_u_{nm}"] = float(M.total_variation(u[:, c]))
            if const:
                xd = float(r_all[0, c])
                ang = _samples(y_all, proto.sample)[:, c]
                out[f"overshoot_{nm}"] = float(M.overshoot(ang, xd)) if xd != 0 else None
                hit = np.flatnonzero(ang * np.sign(xd) >= 0.9 * abs(xd)) if xd != 0 else np.array([])
                out[f"t90_{nm}"] = float(ts[hit[0]]) if hit.size else math.inf
    elif proto.plant == "hover":
        w = _window(ts, 0.5 * T)
        for c, nm in enumerate(("roll", "pitch", "yaw")):
            out[f"mqe_{nm}"] = float(M.mean_square(e[:, c]))
            out[f"max_e_ss_{nm}"] = float(np.max(np.abs(e[w, c]))) if w.any() else None
        out["effort"] = float(np.mean(u**2))
        out_band = np.flatnonzero(np.max(np.abs(e), axis=1) > 1.0)
        out["t_last_out_1deg"] = float(ts[out_band[-1]]) if out_band.size else 0.0
    elif proto.plant == "usv":
        n = e.shape[1] // 3
        for i in range(n):
            zi = np.max(np.abs(e[:, 3 * i: 3 * i + 3]), axis=1)
            out[f"t_set_f{i + 1}"] = float(M.settling_time(ts, zi, 0.1))
            out[f"t_set_psi_f{i + 1}"] = float(M.settling_time(ts, np.abs(e[:, 3 * i + 2]), 0.1))
    return out


def _per_axis(metrics: tuple[tuple[str, str, str], ...]) -> tuple[tuple[str, str, str], ...]:
    """(name, unit, description) of each metric for each attitude axis, axis-major."""
    return tuple((f"{k}_{nm}", unit, desc) for nm in ("roll", "pitch", "yaw") for k, unit, desc in metrics)


PAPER_METRICS: dict[str, tuple[tuple[str, str, str], ...]] = {
    # plant -> (name, unit, description)
    "cartpole": (
        ("tv_edot_ss", "rad/s", "total variation of edot = thetadot - thetadot_d over t >= T/2 (C4 in docs/cartpole.md#claim-table)"),
        ("final_abs_xc", "m", "final |x_c| (reported, not scored)"),
    ),
    "qtr": _per_axis(
        (
            ("ise", "deg^2 s", "ISE of one channel"),
            ("max_e_ss", "deg", "max |e| on [T/2, T] (docs/qtr.md#acceptance-tests: [10, 20] s)"),
            ("tv_u", "N m", "TV(u) = sum_(k>=1) |u_k - u_(k-1)| (T2 in docs/qtr.md#acceptance-tests)"),
            ("overshoot", "%", "max(0, max(angle/xd) - 1) 100 (step scenarios)"),
            ("t90", "s", "first t_k with angle >= 0.9 xd (step scenarios)"),
        )
    ),
    "hover": _per_axis(
        (
            ("mqe", "deg^2", "MQE of one axis (paper Table 3)"),
            ("max_e_ss", "deg", "max |e| on [T/2, T]"),
        )
    ) + (
        ("effort", "V^2", "mean over rows and motors of V^2 (docs/hover.md#metrics-and-logs)"),
        ("t_last_out_1deg", "s", "last t_k with |e| > 1 deg on any axis (the settling time of docs/hover.md#acceptance-tests)"),
    ),
    "usv": tuple(
        (k.format(i=i), "s", d.format(i=i))
        for i in (1, 2, 3)
        for k, d in (
            ("t_set_f{i}", "t_set of follower {i}: first sample after the last with ||z_{i}||_inf > 0.1"),
            ("t_set_psi_f{i}", "t_set,psi of follower {i} (yaw component only)"),
        )
    ),
}


def metric_units(proto: EnvProtocol) -> dict[str, str]:
    eu, cu = proto.error_unit, proto.control_unit
    units = {
        "iae": f"{eu} s", "ise": f"{eu}^2 s", "mqe": f"{eu}^2", "rms_ss": eu, "settling_time": "s",
        "overshoot": "%", "ci": proto.ci_unit, "energy": (f"({cu})^2 s" if " " in cu or "|" in cu else f"{cu}^2 s"), "peak_u": cu, "sat_time": "s",
        "max_du": cu, "success": "-",
    }
    for name, unit, _ in PAPER_METRICS.get(proto.plant, ()):
        units[name] = unit
    return units


def metric_names(proto: EnvProtocol) -> list[str]:
    names = [proto.primary] + [m for m in GENERIC_METRICS if m != proto.primary]
    names += [n for n, _, _ in PAPER_METRICS.get(proto.plant, ())]
    return names


# ------------------------------------------------------------------------------ running
_WEIGHTS: dict[str, Any] = {}  # per-process cache of loaded checkpoint weights (pure data)


def make_env(task: EpisodeTask):
    import gymnasium as gym

    import smc_gym  # noqa: F401 - registers the ids

    kw: dict[str, Any] = {"scenario": task.scenario, "disable_env_checker": True}
    if task.duration is not None:
        kw["duration"] = float(task.duration)
    return gym.make(task.env_id, **kw)


def make_entry_policy(task: EpisodeTask, env):
    """A fresh policy for every episode (so no state leaks from one episode to the next and the
    numbers do not depend on which worker ran what before)."""
    src = task.source
    if src.get("kind") == "checkpoint":
        from eval import checkpoints

        key = src["sha256"] + src.get("sidecar_sha256", "")
        if key not in _WEIGHTS:
            _WEIGHTS[key] = checkpoints.read_checkpoint(src["path"], expected_sha256=src["sha256"])
        return checkpoints.build_policy(_WEIGHTS[key], checkpoints.CheckpointSpec.from_dict(src["spec"]), env)
    import agents

    return agents.make_policy(task.entry, env)


def _trace(traj, proto: EnvProtocol, env, points: int | None = TRACE_POINTS) -> dict:
    """The plotted trace of an episode (``points=None``: only its labels)."""
    _, y, r, names = error_signal(traj, proto, env)
    u = control_signal(traj, proto)
    K = traj.n_steps
    stride = max(1, int(math.ceil((K + 1) / TRACE_POINTS)))
    idx = np.arange(0, K + 1, stride)
    uidx = idx[idx < K]
    base = env.unwrapped
    m = u.shape[1]
    if proto.error_source == "formation_error":
        yunits = ["m", "m", "rad"] * (len(names) // 3)
        unames = [f"tau_{c}{i + 1} [{un}]" for i in range(m // 3) for c, un in (("u", "N"), ("v", "N"), ("r", "N m"))]
    else:
        yunits = [proto.error_unit] * len(names)
        if proto.control_key == "voltage":
            unames = [f"V{c + 1} [V]" for c in range(m)]
        else:
            acts = tuple(getattr(base, "action_names", ()) or ())
            unames = list(acts) if len(acts) == m else [f"u{c + 1} [{proto.control_unit}]" for c in range(m)]
    ylabels = [f"{n} [{un}]" for n, un in zip(names, yunits)]
    if points is None:
        return {"ylabels": ylabels, "ulabels": unames}
    return {
        "ylabels": ylabels,
        "ulabels": unames,
        "t": np.round(traj.t[idx], 9).tolist(),
        "y": y[idx].tolist(),
        "r": r[idx].tolist(),
        "tu": np.round(traj.t[uidx], 9).tolist(),
        "u": u[uidx].tolist(),
        "names": names,
    }


# disturbance channels of info["disturbance"] per plant (the env cards): name [unit]
_DIST_LABELS: dict[str, tuple[str, ...]] = {
    "cartpole": ("D [rad/s^2]", "Delta_f [rad/s^2]", "Delta_g u [rad/s^2]", "d [rad/s^2]"),
    "qtr": tuple(f"sigma_{c} [rad/s^2]" for c in ("roll", "pitch", "yaw"))
    + tuple(f"tau_d_{c} [N m]" for c in ("roll", "pitch", "yaw")),
    "hover": tuple(f"Gamma_ext_{c} [N m]" for c in ("roll", "pitch", "yaw"))
    + tuple(f"tau_mass_{c} [N m]" for c in ("x", "y", "z")),
}


def _dist_labels(plant: str, nd: int) -> list[str]:
    if plant == "usv":  # per follower [tau_w (3), Deltad (3)], body frame
        per = [f"{k}_{c}{{i}} [{un}]" for k in ("tau_w", "Deltad") for c, un in (("u", "N"), ("v", "N"), ("r", "N m"))]
        labels = [lab.format(i=i + 1) for i in range(nd // 6) for lab in per]
    else:
        labels = list(_DIST_LABELS.get(plant, ()))
    return labels if len(labels) == nd else [f"d{c + 1}" for c in range(nd)]


def episode_trajectory(traj, proto: EnvProtocol, env, task: EpisodeTask, scenario) -> dict:
    """The decimated trajectory of an episode (:mod:`eval.trajectories`) as a dict of small
    numpy arrays, lists and plain values (what a worker returns; the driver writes the npz)."""
    from eval import trajectories

    tr = _trace(traj, proto, env, points=None)
    e_all = error_signal(traj, proto, env)[0]
    d = np.asarray(traj.disturbances, dtype=np.float64)
    d = d.reshape(d.shape[0], -1)
    xy = xy_ref = None
    xy_labels: list[str] = []
    if proto.plant == "usv":
        st = np.asarray(traj.states, dtype=np.float64)
        ref = np.asarray(traj.references, dtype=np.float64)
        nf = ref.shape[1] // 3
        off = np.asarray(scenario.offsets, dtype=np.float64)[0]
        lead = ref[:, 0:2] - off[:2]  # eta_L = (eta_L + E_1L) - E_1L
        fol = [st[:, 6 * i: 6 * i + 2] for i in range(nf)]
        xy = np.stack([lead] + fol, axis=1)
        xy_ref = np.stack([lead] + [ref[:, 3 * i: 3 * i + 2] for i in range(nf)], axis=1)
        xy_labels = ["leader"] + [f"follower {i + 1}" for i in range(nf)]
    meta = {"env_id": task.env_id, "suite": task.suite, "suite_version": task.suite_version,
            "scenario": task.scenario, "scenario_version": task.scenario_version, "entry": task.entry,
            "seed": task.seed, "key": task.key(), "commit": task.fingerprint.get("commit", "")}
    z = trajectories.make(traj.t, e_all, control_signal(traj, proto), d, error_labels=tr["ylabels"],
                          control_labels=tr["ulabels"], disturbance_labels=_dist_labels(proto.plant, d.shape[1]),
                          terminated=bool(traj.terminated or traj.diverged), meta=meta, xy=xy, xy_labels=xy_labels,
                          xy_ref=xy_ref)
    return trajectories.as_dict(z)


def close_quietly(env) -> None:
    """Close an env (or nothing) at the end of an episode or a probe; a failing close is no result."""
    if env is not None:
        try:
            env.close()
        except Exception:  # noqa: BLE001
            pass


def run_episode(task: EpisodeTask) -> dict:
    """Run one episode; return ``{"key", "task", "status", "error", "metrics", "trace",
    "trajectory"}`` (``trajectory``: :func:`episode_trajectory` of an episode that completed)."""
    from smc_gym.rollout import rollout
    from smc_gym.scenarios import get_scenario

    proto = get_protocol(task.env_id)
    res: dict[str, Any] = {
        "key": task.key(), "task": dataclasses.asdict(task), "status": "ok", "error": "", "metrics": {}, "trace": None,
    }
    t0 = time.perf_counter()
    env = None
    try:
        env = make_env(task)
        policy = make_entry_policy(task, env)
        if "torch" in sys.modules:  # one intra-op thread per worker: same numbers, no oversubscription
            sys.modules["torch"].set_num_threads(1)
        keys = tuple(proto.info_keys) + (("formation_error",) if proto.error_source == "formation_error" else ())
        traj = rollout(env, policy, seed=task.seed, info_keys=keys)
        scenario = get_scenario(task.scenario, proto.plant)
        m = episode_metrics(traj, proto, env, scenario)
        bad = sorted(k for k, v in m.items() if v is not None and math.isnan(v))
        if bad:
            raise FloatingPointError(f"non-finite (NaN) metrics {bad}")
        res["metrics"] = m
        if task.record:
            res["trace"] = _trace(traj, proto, env)
        try:  # the page's data: its failure never changes the episode's numbers
            res["trajectory"] = episode_trajectory(traj, proto, env, task, scenario)
        except Exception as exc:  # noqa: BLE001
            res["trajectory"] = None
            res["trajectory_error"] = " ".join(f"{type(exc).__name__}: {exc}".split())[:400]
    except Exception as exc:  # noqa: BLE001 - every failure of an entry is recorded, never raised
        res["status"] = "error"
        msg = f"{type(exc).__name__}: {exc}".strip()
        res["error"] = " ".join(msg.split())[:400]
        res["traceback"] = traceback.format_exc(limit=6)[-2000:]
    finally:
        close_quietly(env)
    res["wall_s"] = time.perf_counter() - t0  # informational; never written to the result files
    return res
