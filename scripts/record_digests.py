"""Record / check sha256 digests of trajectories, to prove a refactor keeps the same numbers.

Every case (single env x scripted SMC baseline x scenario, vector envs at N = 4 with batched
baselines and autoresets, the USV PettingZoo parallel env, the residual ids with a zero
residual, a random-action case per env) is run with public APIs only (``gym.make``,
``gym.make_vec``, ``agents.make_policy``, ``agents.list_policies``,
``smc_gym.envs.usv_formation_v0.parallel_env``), so the same script runs on old and new code.
For each case it stores the sha256 of the float64 (little-endian) bytes of every recorded
array -- observations, actions, rewards, terminated/truncated flags and every numeric
``info`` entry stacked over the steps it appears in -- plus the shape of each stacked array
and the structure of ``info`` (keys, each value's shape and dtype, the steps it appears in).

    python scripts/record_digests.py --record tests/data/recorded_digests.json   # on the base commit
    python scripts/record_digests.py --check tests/data/recorded_digests.json    # on the current code
    python scripts/record_digests.py --check tests/data/recorded_digests.json --leaderboard

``--leaderboard`` also runs ``smc-eval leaderboard --quick --no-plots`` and records / checks
the sha256 of its csv without the ``commit`` column. ``tests/test_recorded_digests.py``
imports this file (``load_module()`` there) and checks every recorded case.
The digests hold on either float path (``SMC_GYM_JIT=off`` or compiled): both give the same floats.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

FORMAT = 1
SEED = 7  # reset seed of single / parallel cases
VEC_SEED = 11  # reset seed of vector cases (env j gets VEC_SEED + j)
NUM_ENVS = 4
DIGITS = 16  # hex digits of each sha256 kept in the file

ENV_IDS = {
    "cartpole": "smc_gym/CartPole-v0",
    "qtr": "smc_gym/QTRAttitude-v0",
    "hover": "smc_gym/QuanserHover3DOF-v0",
    "usv": "smc_gym/USVFormation-v0",
}
RESIDUAL_IDS = {
    "cartpole": "smc_gym/CartPoleResidual-v0",
    "qtr": "smc_gym/QTRAttitudeResidual-v0",
    "hover": "smc_gym/QuanserHover3DOFResidual-v0",
    "usv": "smc_gym/USVFormationResidual-v0",
}
# default baseline of each plant (the residual ids' base policy)
DEFAULT_POLICY = {"cartpole": "cartpole/ftsmc_sta", "qtr": "qtr/lfntsm_eso", "hover": "hover/mstw", "usv": "usv/asofntsmc"}

# Single-env scenarios per plant: (scenario name or None for the env's default, env kwargs).
# Durations are shortened (CI budget) but keep each scenario's events inside the episode:
# qtr's random steps switch again at t = 10 s; hover's motor failure / added mass are moved
# to t = 1 s and hover_train's 7 random pushes into [0.2, 1.5] s.
SINGLE_SCENARIOS: dict[str, list[tuple[str | None, dict]]] = {
    "cartpole": [  # full 10 s episodes (1000 steps)
        (None, {}),
        ("cartpole_paper_case2", {}),
        ("cartpole_paper_case1_randomized", {}),
        ("cartpole_paper_case1_train", {}),
        ("cartpole_paper_case2_train", {}),
    ],
    "qtr": [
        (None, {"duration": 1.5}),
        ("qtr_step_clean", {"duration": 1.0}),
        ("qtr_random_steps", {"duration": 10.3}),
        ("qtr_train", {"duration": 10.3}),
    ],
    "hover": [
        (None, {"duration": 2.0}),
        ("hover_stab_mstw_ic", {"duration": 1.5}),
        ("hover_motor_off", {"duration": 2.0, "motor_off_time": 1.0}),
        ("hover_mass_manual", {"duration": 2.0, "mass_time": 1.0}),
        ("hover_train", {"duration": 2.5, "push_window": [0.2, 1.5]}),
    ],
    "usv": [
        (None, {"duration": 5.0}),
        ("usv_triangle3", {"duration": 5.0}),
        ("usv_nominal", {"duration": 3.0}),
        ("usv_train", {"duration": 5.0}),
    ],
}
# one long case per plant event that cannot be moved: hover_mass_manual's fixed push train (31-44 s)
EXTRA_SINGLE: list[tuple[str, str, str, dict]] = [
    ("hover", "hover/mstw", "hover_mass_manual", {"duration": 31.6}),
]
# random-action cases (actions ~ U[-1.5 high, 1.5 high]: clipping, often an early termination)
RANDOM_SCENARIOS: dict[str, tuple[str | None, dict]] = {
    "cartpole": ("cartpole_paper_case1_train", {}),
    "qtr": ("qtr_train", {"duration": 2.0}),
    "hover": ("hover_train", {"duration": 2.0, "push_window": [0.2, 1.5]}),
    "usv": ("usv_train", {"duration": 3.0}),
}
# vector envs: (scenario, kwargs with a short duration, steps) -- several autoresets per env
VECTOR_SCENARIOS: dict[str, list[tuple[str | None, dict, int]]] = {
    "cartpole": [(None, {"duration": 0.6}, 150), ("cartpole_paper_case2_train", {"duration": 0.5}, 130)],
    "qtr": [(None, {"duration": 0.2}, 500), ("qtr_train", {"duration": 0.2}, 500)],
    "hover": [(None, {"duration": 0.2}, 500), ("hover_train", {"duration": 0.25, "push_window": [0.02, 0.2]}, 600)],
    "usv": [(None, {"duration": 0.6}, 150), ("usv_train", {"duration": 0.5}, 130)],
}
PARALLEL_SCENARIOS: list[tuple[str | None, dict]] = [
    (None, {"duration": 3.0}),
    ("usv_triangle3", {"duration": 3.0}),
    ("usv_train", {"duration": 3.0}),
]
# residual ids, zero residual: (scenario, kwargs)
RESIDUAL_SCENARIOS: dict[str, list[tuple[str | None, dict]]] = {
    "cartpole": [(None, {}), ("cartpole_paper_case1_train", {"duration": 3.0})],
    "qtr": [(None, {"duration": 1.0}), ("qtr_train", {"duration": 1.0})],
    "hover": [(None, {"duration": 1.0}), ("hover_train", {"duration": 1.5, "push_window": [0.2, 1.2]})],
    "usv": [(None, {"duration": 3.0}), ("usv_train", {"duration": 3.0})],
}
MAX_STEPS = 100_000  # safety bound for "run to the end" cases


# ------------------------------------------------------------------------------ case list
def scripted_policies(plant: str) -> list[str]:
    """The plant's scripted SMC baselines (learned policies "residual" / "rl" are skipped)."""
    import agents

    return [p for p in agents.list_policies(plant) if "residual" not in p and "/rl" not in p]


def _spec(kind: str, env_id: str, policy: str | None, scenario: str | None, kwargs: dict, **extra) -> dict:
    kw = dict(kwargs)
    if scenario is not None:
        kw["scenario"] = scenario
    spec = {"kind": kind, "env_id": env_id, "policy": policy, "kwargs": kw, **extra}
    return json.loads(json.dumps(spec, sort_keys=True))  # the form it has once stored


def case_name(spec: dict) -> str:
    kw = dict(spec["kwargs"])
    scen = kw.pop("scenario", "default")
    extra = ",".join(f"{k}={v}" for k, v in sorted(kw.items()))
    who = spec["policy"] or spec["action"]
    return f"{spec['kind']}|{spec['env_id']}|{who}|{scen}" + (f"|{extra}" if extra else "")


def build_cases() -> dict[str, dict]:
    """Every case: name -> spec (plain JSON)."""
    specs = []
    for plant, env_id in ENV_IDS.items():
        for pol in scripted_policies(plant):
            for scen, kw in SINGLE_SCENARIOS[plant]:
                specs.append(_spec("single", env_id, pol, scen, kw, seed=SEED))
        for p, pol, scen, kw in EXTRA_SINGLE:
            if p == plant:
                specs.append(_spec("single", env_id, pol, scen, kw, seed=SEED))
        scen, kw = RANDOM_SCENARIOS[plant]
        specs.append(_spec("single", env_id, None, scen, kw, seed=SEED, action="uniform_1.5_high", action_seed=0))
        for scen, kw, steps in VECTOR_SCENARIOS[plant]:
            pols = scripted_policies(plant) if scen is None else [DEFAULT_POLICY[plant]]
            for pol in pols:
                specs.append(_spec("vector", env_id, pol, scen, kw, seed=VEC_SEED, num_envs=NUM_ENVS, steps=steps))
        for scen, kw in RESIDUAL_SCENARIOS[plant]:
            specs.append(_spec("residual", RESIDUAL_IDS[plant], None, scen, kw, seed=SEED, action="zero_residual"))
    for pol in scripted_policies("usv"):
        for scen, kw in PARALLEL_SCENARIOS:
            specs.append(_spec("parallel", "usv_formation_v0", pol, scen, kw, seed=SEED))
    out = {}
    for s in specs:
        name = case_name(s)
        assert name not in out, name
        out[name] = s
    return out


def _kwargs(spec: dict) -> dict:
    """Stored kwargs -> env kwargs (JSON lists back to tuples)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in spec["kwargs"].items()}


# ------------------------------------------------------------------------------ recording
class Trace:
    """Collects named values step by step; nested dicts are flattened to "a/b/c" paths."""

    def __init__(self) -> None:
        self.values: dict[str, list] = {}
        self.index: dict[str, list[int]] = {}

    def add(self, name: str, value: Any, step: int) -> None:
        if isinstance(value, dict):
            for k in value:
                self.add(f"{name}/{k}", value[k], step)
            return
        if isinstance(value, np.ndarray):
            value = value.copy()  # envs may reuse buffers
        elif isinstance(value, (list, tuple)):
            value = np.array(value)
        self.values.setdefault(name, []).append(value)
        self.index.setdefault(name, []).append(step)


def _is_numeric(values: list) -> bool:
    for v in values:
        a = np.asarray(v)
        if a.dtype.kind not in "biuf":
            return False
    return True


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def digest_values(values: list) -> tuple[str, list]:
    """sha256 of the float64 bytes of the stacked values and the stacked shape (when the
    values' shapes differ: of their concatenated ravels, and the shape becomes ["var", n,
    digest of the shapes]). Non-numeric values: "json:" + sha256 of their JSON text."""
    shapes = [np.shape(v) for v in values]
    if len(set(shapes)) == 1:
        shape: list = [len(values), *shapes[0]]
    else:
        shape = ["var", len(values), _sha(json.dumps([list(s) for s in shapes]).encode())[:DIGITS]]
    if not _is_numeric(values):
        txt = json.dumps([np.asarray(v, dtype=object).tolist() for v in values], default=str, sort_keys=True)
        return "json:" + _sha(txt.encode()), shape
    flat = np.concatenate([np.asarray(v, dtype="<f8").ravel() for v in values])
    return _sha(np.ascontiguousarray(flat).tobytes()), shape


def _structure(trace: Trace, n_steps: int) -> dict:
    """Info keys -> shape, dtype (of np.asarray of the value) and where the key appears."""
    out = {}
    for name, vals in trace.values.items():
        if not name.startswith("info"):
            continue
        kinds = sorted({f"{np.asarray(v).dtype.str}{json.dumps(list(np.shape(v)), separators=(',', ':'))}" for v in vals})
        idx = trace.index[name]
        if idx == list(range(n_steps + 1)):
            where = "all"
        elif idx == list(range(1, n_steps + 1)):
            where = "steps"
        elif idx == [0]:
            where = "reset"
        else:
            where = "at:" + (",".join(map(str, idx)) if len(idx) <= 20 else _sha(json.dumps(idx).encode())[:DIGITS])
        out[name] = f"{' '.join(kinds)} {where}"
    return out


def _reset_policy(pol, indices=None) -> None:
    if hasattr(pol, "reset"):
        pol.reset() if indices is None else pol.reset(indices)


def run_case(spec: dict) -> tuple[Trace, int]:
    """Run one case; returns the trace (step 0 = the reset) and the number of steps."""
    import gymnasium as gym

    import agents
    import smc_gym  # noqa: F401  (registers the ids)

    kind, kw, tr = spec["kind"], _kwargs(spec), Trace()
    if kind in ("single", "residual"):
        env = gym.make(spec["env_id"], **kw)
        obs, info = env.reset(seed=spec["seed"])
        tr.add("obs", obs, 0)
        tr.add("info", info, 0)
        if spec["policy"] is not None:
            pol = agents.make_policy(spec["policy"], env)
            _reset_policy(pol)
            act = pol.act
        elif kind == "residual":
            zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
            act = lambda o: zero  # noqa: E731
        else:
            rng = np.random.default_rng(spec["action_seed"])
            hi = np.asarray(env.action_space.high, dtype=np.float64)
            act = lambda o: rng.uniform(-1.5 * hi, 1.5 * hi)  # noqa: E731
        k = 0
        while k < MAX_STEPS:
            a = act(obs)
            obs, r, te, trunc, info = env.step(a)
            k += 1
            for n, v in (("action", a), ("obs", obs), ("reward", r), ("terminated", te), ("truncated", trunc), ("info", info)):
                tr.add(n, v, k)
            if te or trunc:  # never step past the end
                break
        env.close()
        return tr, k
    if kind == "vector":
        venv = gym.make_vec(spec["env_id"], num_envs=spec["num_envs"], vectorization_mode="vector_entry_point", **kw)
        pol = agents.make_policy(spec["policy"], venv)
        obs, info = venv.reset(seed=spec["seed"])
        _reset_policy(pol)
        tr.add("obs", obs, 0)
        tr.add("info", info, 0)
        done = np.zeros(spec["num_envs"], dtype=bool)
        for k in range(1, spec["steps"] + 1):
            a = pol.act(obs)
            obs, r, te, trunc, info = venv.step(a)  # NEXT_STEP autoreset of the envs done at k - 1
            if done.any():
                pol.reset(np.flatnonzero(done))
            done = np.asarray(te) | np.asarray(trunc)
            for n, v in (("action", a), ("obs", obs), ("reward", r), ("terminated", te), ("truncated", trunc), ("info", info)):
                tr.add(n, v, k)
        n_resets = int(np.sum(np.asarray(tr.values["terminated"]) | np.asarray(tr.values["truncated"])))
        assert n_resets >= spec["num_envs"], f"no autoreset in {case_name(spec)}"
        venv.close()
        return tr, spec["steps"]
    if kind == "parallel":
        from smc_gym.envs import usv_formation_v0

        env = usv_formation_v0.parallel_env(**kw)
        obs, infos = env.reset(seed=spec["seed"])
        pol = agents.make_policy(spec["policy"], env)
        _reset_policy(pol)
        tr.add("obs", obs, 0)
        tr.add("info", infos, 0)
        k = 0
        while env.agents and k < MAX_STEPS:
            a = pol.act(obs)
            obs, r, te, trunc, infos = env.step(a)
            k += 1
            for n, v in (("action", a), ("obs", obs), ("reward", r), ("terminated", te), ("truncated", trunc), ("info", infos)):
                tr.add(n, v, k)
        env.close()
        return tr, k
    raise ValueError(f"unknown case kind {kind!r}")


def digest_case(spec: dict) -> dict:
    """{"steps": n, "arrays": {name: "<sha256[:16]> <stacked shape>"}, "info": {key: "<dtype+shape
    of each value> <where>"}}. 16 hex digits (64 bits) of the sha256 per array keep the file
    small and still catch any change."""
    tr, n = run_case(spec)
    arrays = {}
    for name, vals in tr.values.items():
        d, shape = digest_values(vals)
        arrays[name] = f"{d[:DIGITS] if not d.startswith('json:') else d[:5 + DIGITS]} {json.dumps(shape, separators=(',', ':'))}"
    return {"steps": n, "arrays": arrays, "info": _structure(tr, n)}


def compare_case(name: str, expected: dict, got: dict) -> list[str]:
    """Human-readable differences between a recorded and a recomputed case (empty: equal)."""
    diffs = []
    if expected["steps"] != got["steps"]:
        diffs.append(f"{name}: steps {expected['steps']} recorded, {got['steps']} now")
    for section in ("arrays", "info"):
        e, g = expected[section], got[section]
        for k in sorted(set(e) | set(g)):
            if k not in g:
                diffs.append(f"{name}: {section} {k!r} missing now (recorded {e[k]})")
            elif k not in e:
                diffs.append(f"{name}: {section} {k!r} new (not recorded): {g[k]}")
            elif e[k] != g[k]:
                diffs.append(f"{name}: {section} {k!r} differs: recorded {e[k]}, now {g[k]}")
    return diffs


# ------------------------------------------------------------------------------ leaderboard
def leaderboard_csv_digest(csv_path: str) -> dict:
    """sha256 of the leaderboard csv without its commit column (rows re-written as csv, "\\n")."""
    with open(csv_path, newline="") as f:
        rows = list(csv.reader(f))
    drop = rows[0].index("commit")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for r in rows:
        w.writerow(r[:drop] + r[drop + 1:])
    return {"sha256": _sha(buf.getvalue().encode()), "rows": len(rows) - 1,
            "columns": rows[0][:drop] + rows[0][drop + 1:],
            "command": "smc-eval leaderboard --quick --no-plots --out <dir>"}


def run_leaderboard_quick(workers: int | None = None) -> dict:
    """Run ``python -m eval leaderboard --quick --no-plots`` in a temp dir; its csv digest."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "eval", "leaderboard", "--quick", "--no-plots", "--out", out]
        if workers:
            cmd += ["--workers", str(workers)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=_root())  # cwd: sys.path[0] of -m
        return leaderboard_csv_digest(os.path.join(out, "leaderboard.csv"))


# ------------------------------------------------------------------------------ main
def _root() -> str:
    """The source tree smc_gym is imported from (the base copy when recording)."""
    import smc_gym

    return os.path.dirname(os.path.dirname(os.path.abspath(smc_gym.__file__)))


def _commit() -> str:
    root = _root()
    try:
        c = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return c + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def record(only: str | None = None, leaderboard: bool = False) -> dict:
    import gymnasium

    import smc_gym
    from smc_gym import jit

    cases = {n: s for n, s in build_cases().items() if only is None or only in n}
    out = {
        "format": FORMAT,
        "source_commit": _commit(),
        "recorded_with": {"smc_gym_file": smc_gym.__file__, "numpy": np.__version__, "gymnasium": gymnasium.__version__,
                          "python": sys.version.split()[0], "jit": jit.enabled()},
        "note": ("arrays: first 16 hex digits of the sha256 of the float64 little-endian bytes of each array "
                 "stacked over its steps (step 0 = reset), then its shape; info: dtype+shape of each value, where it "
                 "appears; see scripts/record_digests.py"),
        "cases": {},
    }
    for name, spec in cases.items():
        out["cases"][name] = {"spec": spec, **digest_case(spec)}
    if leaderboard:
        out["leaderboard_quick_csv"] = run_leaderboard_quick()
    return out


def check(recorded: dict, only: str | None = None, leaderboard: bool = False) -> list[str]:
    diffs = []
    for name, rec in recorded["cases"].items():
        if only is not None and only not in name:
            continue
        try:
            got = digest_case(rec["spec"])
        except Exception as exc:  # noqa: BLE001 - reported as a difference
            diffs.append(f"{name}: raised {type(exc).__name__}: {exc}")
            continue
        diffs += compare_case(name, rec, got)
    if leaderboard:
        got = run_leaderboard_quick()
        exp = recorded["leaderboard_quick_csv"]
        if got["sha256"] != exp["sha256"] or got["columns"] != exp["columns"] or got["rows"] != exp["rows"]:
            diffs.append(f"leaderboard csv (no commit column) differs: recorded {exp}, now {got}")
    return diffs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--record", metavar="JSON", help="compute every case and write the digests here")
    g.add_argument("--check", metavar="JSON", help="recompute every recorded case and compare")
    g.add_argument("--list", action="store_true", help="print the case names")
    p.add_argument("--only", help="only cases whose name contains this")
    p.add_argument("--leaderboard", action="store_true", help="also record / check the smc-eval --quick csv digest")
    a = p.parse_args(argv)
    t0 = time.process_time()
    if a.list:
        for n in build_cases():
            print(n)
        return 0
    if a.record:
        out = record(a.only, a.leaderboard)
        os.makedirs(os.path.dirname(os.path.abspath(a.record)), exist_ok=True)
        with open(a.record, "w") as f:
            json.dump(out, f, sort_keys=True, indent=1)
            f.write("\n")
        print(f"{len(out['cases'])} cases from {out['source_commit']} -> {a.record} "
              f"({os.path.getsize(a.record)} bytes, {time.process_time() - t0:.1f} s CPU)")
        return 0
    with open(a.check) as f:
        recorded = json.load(f)
    diffs = check(recorded, a.only, a.leaderboard)
    for d in diffs:
        print(d)
    n = sum(1 for k in recorded["cases"] if a.only is None or a.only in k)
    print(f"{n} cases checked against {recorded['source_commit']}: {len(diffs)} differences "
          f"({time.process_time() - t0:.1f} s CPU)")
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
