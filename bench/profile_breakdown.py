"""Where each microsecond of one control step goes: the pieces of a step timed directly.

    python -m bench.profile_breakdown smc_gym/QTRAttitude-v0 [--policy qtr/lfntsm_eso] [--jit on|off]
        [--steps 3000] [--repeats 5] [--coarse]
    python -m bench.profile_breakdown smc_gym/QTRAttitudeResidual-v0   # + its shipped residual policy

For one env + its baseline through ``gym.make`` (``env.step(policy.act(obs))`` per control
step, as ``bench.bench_envs`` measures it), the wall microseconds per step spent in each piece:
the policy's ``act``; gym.make's wrappers (``OrderEnforcing``, ``PassiveEnvChecker``: their
``step`` minus the env's own); the env's action check and actuator (``_check``, ``_actuate``);
its integration (``_integrate``, the compiled ``_stepper`` inside); the divergence check
(``_diverges``); the commit and outputs (``_commit``: sensors, reference, observation, reward,
termination); the ``info`` (``_step_infos``, ``_info``); the step protocol's own glue (the
env's ``step``, :func:`smc_gym.envs.step.protocol_step`, minus the hooks it calls: a piece is
a method, so the protocol function's own time shows as the env's ``step``, less
the hooks); and the benchmark loop. For a residual id the agent is its shipped
residual actor (``agents.learned``, one torch forward per agent step and follower) and the
residual wrapper and its base policy are pieces of their own; figures are per agent step and
per control step.

Not cProfile: each piece is a method of that env (or policy) instance replaced by a timing
wrapper on the instance; a piece counts its own time only (a nested piece's time, and the
wrapper's own cost, calibrated on a no-op, are taken out of its caller), so the pieces add up
to the step. Pieces that an env does not have are skipped, so the tool follows the envs as
they change. The plain step (nothing wrapped) is timed in alternation with the instrumented
one (medians of ``--repeats`` runs of ``--steps``): both totals are printed, and their gap is
what the correction missed. ``--coarse`` wraps only the top-level pieces (fewer wrappers).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import types
from collections import defaultdict

import gymnasium as gym
import numpy as np

import agents
import smc_gym
from bench.bench_envs import BASELINE, _rate, single_loop

# group -> (role, method) pieces; roles: the objects of one step (see _roles)
GROUPS = {
    "agent (shipped actor)": [("agent", "forward")],
    "policy.act": [("policy", "act")],
    "residual wrapper": [("residual", "step"), ("residual", "_agent_obs")],
    "base policy.act": [("base", "act")],
    "gym.make wrappers": [("wrappers", "step")],
    "env step glue (check, protocol)": [(r, m) for r in ("env", "inner") for m in ("step", "_step", "_protocol_step")],
    "actuate / check": [(r, m) for r in ("env", "inner") for m in ("_check", "_actuate", "_check_actions")],
    "integrate": [(r, m) for r in ("env", "inner") for m in ("_integrate", "_stepper", "_measure_acc")],
    "divergence check": [(r, "_diverges") for r in ("env", "inner")],
    "commit / outputs": [(r, m) for r in ("env", "inner") for m in (
        "_commit", "_outputs", "_update_aux", "_noise", "_ref_obj", "_observe", "_reward", "_termination",
        "_update_leader", "_leader", "_observations", "_rewards")],
    "info": [(r, m) for r in ("env", "inner") for m in (
        "_step_infos", "_info", "_infos", "_diverged_info", "_disturbance", "_info_values", "_extra_info", "_stack",
        "_end_episode", "_record")],
}
TOP = {"forward", "act", "step", "_step", "_protocol_step", "_check", "_actuate", "_check_actions", "_integrate",
       "_diverges", "_commit", "_outputs", "_info", "_infos", "_step_infos", "_diverged_info", "_stack"}
PER_EPISODE = {"_stepper", "_ref_obj", "_leader"}  # instance attributes an env sets anew at reset


def shipped_actor(res_id: str):
    """``(plant, actor)``: the shipped residual actor of the residual id's plant (``agents.learned``)."""
    from agents import learned

    plant = BASELINE[smc_gym.RESIDUAL_ENVS[res_id][0]].split("/")[0]
    return plant, learned.load_actor(str(learned.shipped_folders(plant)["residual"]))


def numpy_actor(actor):
    """The same actor evaluated in float64 numpy instead of torch (observation indices and
    normalisation, the MLP, the float32 rounding and clip of :class:`agents.learned.SB3Actor`),
    or None when its network is not a plain stack of Linear layers and Tanh/ReLU."""
    import torch

    if not getattr(actor, "_f64", False):
        return None
    acts = {torch.nn.Tanh: np.tanh, torch.nn.ReLU: lambda x: np.maximum(x, 0.0)}
    mods = [*actor.policy.mlp_extractor.policy_net, actor.policy.action_net]
    if not all(isinstance(m, torch.nn.Linear) or type(m) in acts for m in mods):
        return None
    layers = [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy()) if isinstance(m, torch.nn.Linear)
              else acts[type(m)] for m in mods]
    idx, norm = actor.obs_indices, actor._norm

    def forward(o):
        x = np.asarray(o, dtype=np.float64)
        x = x if idx is None else x[idx]
        if norm is not None:
            x = np.clip((x - norm[0]) / norm[1], -norm[2], norm[2])
        for lay in layers:
            x = lay[0] @ x + lay[1] if isinstance(lay, tuple) else lay(x)
        return np.clip(x.astype(np.float32).astype(np.float64), -1.0, 1.0)

    return forward


def numpy_forward(res_id: str, observations, seconds: float = 0.2) -> dict | None:
    """The torch actor against :func:`numpy_actor` on recorded agent observations (one
    follower's slice each): us per forward of each, and how many give the same floats."""
    _, actor = shipped_actor(res_id)
    fn = numpy_actor(actor)
    if fn is None:
        return None
    obs = [o for x in observations for o in np.asarray(x).reshape(-1, int(actor.meta["obs_dim"]))]
    us = {name: 1e6 / _rate(lambda n, f=f: sum(f(obs[i % len(obs)]) is not None for i in range(n)), seconds, 3)
          for name, f in (("torch", actor), ("numpy", fn))}
    same = sum(np.array_equal(actor(o), fn(o)) for o in obs)
    return {**us, "same": same, "of": len(obs)}


def shipped_residual(res_id: str):
    """``(env, agent, meta)``: ``gym.make(res_id)`` with the residual settings of the shipped
    residual policy of its plant (``agents/trained/<plant>_residual``: base, scale, agent
    period, base action in the observation) and that policy's actor as the agent: the
    observation -> action in [-1, 1] (float32, the agent's Box dtype); per follower on its
    own slice of the stacked USV observation, as :class:`agents.learned.ResidualPolicy`."""
    plant, actor = shipped_actor(res_id)
    r = actor.meta["residual"]
    env = gym.make(res_id, base=r["base"], scale=r["scale"], agent_period=r["agent_period"],
                   base_action_in_obs=r.get("base_action_in_obs", True))
    n_f = env.action_space.shape[0] // int(actor.meta["act_dim"])

    def agent(o):
        return (actor(o) if n_f == 1 else np.concatenate([actor(p) for p in o.reshape(n_f, -1)])).astype(np.float32)

    return env, agent, {"policy": f"{plant}/residual", "agent period": int(r["agent_period"]), "forwards": n_f}


def residual_rate(res_id: str, seconds: float, repeats: int, peer=None) -> dict:
    """A residual id with its shipped residual policy choosing every agent action
    (:func:`shipped_residual`): agent steps/s (one torch forward per
    agent step and follower), control steps/s (``agent_period`` per agent step), both as ratios
    to CartPole-v1, and the forward alone (on recorded observations): us per agent step, share."""
    env, agent, meta = shipped_residual(res_id)
    seen: list = []
    obs, _ = env.reset(seed=1)
    single_loop(env, None, obs, act=lambda o: seen.append(o) or agent(o))(256)
    obs, _ = env.reset(seed=0)
    rate, ratio = _rate(single_loop(env, None, obs, act=agent), seconds, repeats, peer)
    fwd = _rate(lambda n: sum(agent(seen[i & 255]) is not None for i in range(n)), seconds / 2, max(3, repeats // 3))
    k = meta["agent period"]
    return {"id": res_id, **meta, "agent steps/s": rate, "agent ratio": ratio, "control steps/s": rate * k,
            "control ratio": ratio * k, "forward us": 1e6 / fwd, "forward share": rate / fwd}


class _Proxy:
    """A callable object whose calls are timed; its other attributes are the object's."""

    __slots__ = ("__wrapped__", "_timed")

    def __init__(self, obj, timed) -> None:
        self.__wrapped__, self._timed = obj, timed

    def __call__(self, *a, **k):
        return self._timed(*a, **k)

    def __getattr__(self, name):
        return getattr(self.__wrapped__, name)


class Pieces:
    """Exclusive wall time per wrapped method (see the module docstring)."""

    def __init__(self) -> None:
        self.rec: dict = {}  # key -> [exclusive s, calls]
        self.stack: list = []
        self.ovh_in = self.ovh_out = 0.0

    def clear(self) -> None:
        for r in self.rec.values():
            r[0], r[1] = 0.0, 0

    def wrap(self, key, fn):
        pc, stack, me = time.perf_counter, self.stack, self
        rec = self.rec.setdefault(key, [0.0, 0])

        def timed(*a, **k):
            stack.append(0.0)
            t0 = pc()
            try:
                return fn(*a, **k)
            finally:
                dt = pc() - t0
                rec[0] += dt - stack.pop()
                rec[1] += 1
                if stack:
                    stack[-1] += dt + me.ovh_out

        timed.__wrapped__ = fn
        if isinstance(fn, (types.FunctionType, types.MethodType)):
            return timed
        return _Proxy(fn, timed)  # a callable object (a reference, a compiled stepper): keep its attributes

    def calibrate(self, n: int = 20000) -> None:
        """The wrapper's cost per call: inside the timed window (``ovh_in``, counted in the
        piece, removed at report time) and outside it (``ovh_out``, kept out of the caller)."""
        def noop():
            return None

        w = self.wrap("noop", noop)
        rec = self.rec["noop"]
        ins, outs = [], []
        for _ in range(7):  # minima: a shared machine only ever adds time
            rec[0] = 0.0
            t0 = time.perf_counter()
            for _ in range(n):
                pass
            loop = time.perf_counter() - t0
            t0 = time.perf_counter()
            for _ in range(n):
                noop()
            call = time.perf_counter() - t0 - loop
            t0 = time.perf_counter()
            for _ in range(n):
                w()
            total = time.perf_counter() - t0
            ins.append(max(0.0, (rec[0] - call) / n))
            outs.append(max(0.0, (total - rec[0] - loop) / n))
        self.ovh_in, self.ovh_out = min(ins), min(outs)
        del self.rec["noop"]


def _roles(env, pol, agent) -> dict:
    """The objects whose methods are pieces: the agent or policy, the residual wrapper and its
    base, gym.make's outermost wrapper of the plain env, the plain env, the env it drives."""
    roles = {"agent": agent, "policy": pol}
    e = env
    if hasattr(e, "base_policy"):  # a residual id: gym.make returns the wrapper itself
        roles["residual"], roles["base"] = e, e.base_policy
        e = e.env
    if isinstance(e, gym.Wrapper):
        roles["wrappers"] = e
    u = env.unwrapped
    roles["env"] = u
    roles["inner"] = next((v for v in vars(u).values() if hasattr(v, "_integrate") and v is not u), None)
    return {k: v for k, v in roles.items() if v is not None}


def instrument(pieces: Pieces, roles: dict, coarse: bool, names=None) -> None:
    """Replace each piece's method on its instance by a timing wrapper (``names``: only these)."""
    for group, members in GROUPS.items():
        for role, meth in members:
            obj = roles.get(role)
            if obj is None or (coarse and meth not in TOP) or (names is not None and meth not in names):
                continue
            fn = getattr(obj, meth, None)
            if callable(fn) and not hasattr(fn, "__wrapped__"):
                setattr(obj, meth, pieces.wrap((group, role, meth), fn))


def uninstrument(roles: dict) -> None:
    """Undo :func:`instrument`: the class's methods again, the env's own per-episode objects."""
    for obj in roles.values():
        for meth, v in list(vars(obj).items()):
            if hasattr(v, "__wrapped__"):
                if meth in PER_EPISODE:
                    setattr(obj, meth, v.__wrapped__)
                else:
                    delattr(obj, meth)


class _Agent:
    """The residual actor as a method (``forward``), so that it can be timed like the others."""

    def __init__(self, fn) -> None:
        self.fn = fn

    def forward(self, obs):
        return self.fn(obs)


def breakdown(env_id: str, policy: str | None, steps: int, repeats: int, coarse: bool = False) -> dict:
    """``{"plain us", "instrumented us", "pieces": {(group, role, method): (calls/step, us/step)},
    "loop us", "per": "control step"|"agent step", "meta"}``: medians of ``repeats`` runs."""
    meta = {}
    if env_id in smc_gym.RESIDUAL_ENVS:
        env, fn, meta = shipped_residual(env_id)
        pol, agent = None, _Agent(fn)
    else:
        env = gym.make(env_id)
        pol, agent = (agents.make_policy(policy, env) if policy else None), None
    obs, _ = env.reset(seed=0)
    roles = _roles(env, pol, agent)
    pieces = Pieces()
    pieces.calibrate()
    # looked up at each call (not bound once), so that the wrappers put on the instances count
    act = (lambda o: agent.forward(o)) if agent is not None else (lambda o: pol.act(o)) if pol else None
    on = [False]

    def rewrap() -> None:  # a reset made new per-episode objects (compiled stepper, reference)
        if on[0]:
            instrument(pieces, roles, coarse, PER_EPISODE)

    run = single_loop(env, pol, obs, act=act, after_reset=rewrap)
    run(100)
    plain, inst, loop, per_piece = [], [], [], defaultdict(list)
    for _ in range(repeats):
        uninstrument(roles)
        on[0] = False
        t0 = time.perf_counter()
        run(steps)
        plain.append((time.perf_counter() - t0) / steps)
        instrument(pieces, roles, coarse)
        on[0] = True
        pieces.clear()
        t0 = time.perf_counter()
        run(steps)
        total = time.perf_counter() - t0
        inst.append(total / steps)
        recs = {k: v for k, v in pieces.rec.items() if v[1]}
        n_calls = sum(v[1] for v in recs.values())
        own = {k: (c / steps, (t - c * pieces.ovh_in) / steps) for k, (t, c) in recs.items()}
        for k, v in own.items():
            per_piece[k].append(v)
        loop.append((total - n_calls * (pieces.ovh_in + pieces.ovh_out)) / steps - sum(v[1] for v in own.values()))
    uninstrument(roles)
    if agent is not None:  # the torch forward against a float64 numpy one on this run's observations
        seen: list = []
        single_loop(env, None, env.reset(seed=1)[0], act=lambda o: seen.append(o) or agent.fn(o))(200)
        meta = {**meta, "numpy": numpy_forward(env_id, seen)}
    med = {k: (statistics.median(c for c, _ in v), statistics.median(t for _, t in v)) for k, v in per_piece.items()}
    return {"plain us": 1e6 * statistics.median(plain), "instrumented us": 1e6 * statistics.median(inst),
            "loop us": 1e6 * statistics.median(loop), "pieces": {k: (c, 1e6 * t) for k, (c, t) in med.items()},
            "wrapper us": (1e6 * pieces.ovh_in, 1e6 * pieces.ovh_out), "meta": meta,
            "per": "agent step" if meta else "control step"}


def report(env_id: str, policy: str | None, b: dict) -> str:
    from smc_gym import jit

    per, k = b["per"], b["meta"].get("agent period", 1)
    who = b["meta"].get("policy", policy) or "zero action"
    lines = [f"{env_id} + {who}, SMC_GYM_JIT={jit.mode()} (compiled kernels: {jit.available() and jit.enabled()})",
             f"plain step {b['plain us']:.1f} us per {per}"
             + (f" ({b['plain us'] / k:.1f} us per control step, agent period {k})" if k > 1 else "")
             + f"; instrumented {b['instrumented us']:.1f} us (wrapper {b['wrapper us'][0]:.2f} + "
             f"{b['wrapper us'][1]:.2f} us per wrapped call, taken out)", "",
             f"{'piece':<52} {'calls':>7} {'us':>8} {'share':>6}"]
    total = sum(t for _, t in b["pieces"].values()) + b["loop us"]
    for group in GROUPS:
        rows = [(f"{r}.{m}", c, t) for (g, r, m), (c, t) in b["pieces"].items() if g == group]
        if rows:
            g_us = sum(t for *_, t in rows)
            lines.append(f"{group:<52} {'':>7} {g_us:>8.2f} {g_us / total:>6.1%}")
            lines += [f"  {name:<50} {c:>7.2f} {t:>8.2f}" for name, c, t in sorted(rows, key=lambda x: -x[2])]
    lines.append(f"{'benchmark loop (and what no piece holds)':<52} {'':>7} {b['loop us']:>8.2f} {b['loop us'] / total:>6.1%}")
    lines.append(f"{'sum of the pieces':<52} {'':>7} {total:>8.2f}   (plain step {b['plain us']:.2f}: "
                 f"{b['plain us'] - total:+.2f} us the correction missed)")
    npf = b["meta"].get("numpy")
    if npf:
        lines.append(f"the actor alone, per forward: torch {npf['torch']:.1f} us, the same MLP in float64 numpy "
                     f"{npf['numpy']:.1f} us (same floats on {npf['same']} of {npf['of']} recorded observations)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id", help="a plain id (+ its baseline) or a ...Residual-v0 id (+ its shipped residual policy)")
    ap.add_argument("--policy", default=None, help="default: the env's paper baseline; 'none' for a zero action")
    ap.add_argument("--jit", choices=("auto", "on", "off"), default=None, help="SMC_GYM_JIT for this run (default: as set)")
    ap.add_argument("--steps", type=int, default=3000, help="steps per timed run (agent steps for a residual id)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--coarse", action="store_true", help="wrap only the top-level pieces")
    args = ap.parse_args(argv)
    if args.env_id not in smc_gym.ENVS and args.env_id not in smc_gym.RESIDUAL_ENVS:
        ap.error(f"unknown env id {args.env_id!r}; one of {[*smc_gym.ENVS, *smc_gym.RESIDUAL_ENVS]}")
    if args.steps < 1 or args.repeats < 1:
        ap.error(f"--steps and --repeats must be >= 1, got {args.steps} and {args.repeats}")
    if args.jit:
        os.environ["SMC_GYM_JIT"] = args.jit
    import torch

    torch.set_num_threads(1)
    name = BASELINE.get(args.env_id) if args.policy is None else (None if args.policy == "none" else args.policy)
    print(report(args.env_id, name, breakdown(args.env_id, name, args.steps, args.repeats, args.coarse)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
