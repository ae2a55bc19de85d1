"""The learning-curve runs of issue #19: a resumable driver over ``smc-train``.

36 runs: 4 plants x {residual from a zero residual (``residual-zero``), residual with the
shipped warm start (``residual-warm``, every shipped residual uses one), pure RL (``rl-ppo``:
the action-repeat recipes ``train/hyperparams/<plant>_rl_repeat.smc.yml``)} x training seeds
0, 1, 2. Each run::

    python -m train --env ID --algo ppo --seed S --vec native --keep-checkpoints 0
        --checkpoint-freq F --eval-freq E --timesteps 100000000 --no-progress
        --set max_wall_time_s=600 --set eval_seeds=[900,1000] --set train_seed_range=[0,900]
        [--set warm_start=null | --config train/hyperparams/<plant>_rl_repeat.smc.yml] --out OUT/<name>

The budget is smc-train's run key ``max_wall_time_s`` (600 s of the run's whole wall time,
warm start and periodic evaluations included, summed over resumed segments; the run then ends
as done); ``--timesteps`` is only a ceiling. ``F`` gives about ``--points`` checkpoints (the
curve points, scored offline by ``smc-eval curves``) from an estimate of the agent steps in
the budget: the control-step rate of the shipped run of that plant and kind on this machine
(``agents/trained/<plant>_<kind>/run.json``: timesteps x agent period / wall time) divided by
the new run's agent period, rounded up to whole rollouts; the same F for the three seeds of a
method, so their checkpoints share x values; ``E`` = F x ceil(points / ``--evals``) (default 5
periodic evaluations: each one's episodes count against the wall-time budget; measured here, the
step-0 evaluation and start-up of a cart-pole residual run took ~48 s of a loaded machine).

Model selection (``best_model.zip``) is smc-train's periodic evaluator: the deterministic
policy on the fixed plan ``eval_seeds`` = range(900, 1000) (first ``eval_episodes``, cycled over
``eval_scenarios``), recorded by smc-train in ``run.json`` ``seeds.eval_plan``; training
episodes draw from ``train_seed_range`` [0, 900). The driver passes both explicitly, refuses a
plan outside them, and writes ``curve_run.json`` (name, command, budget, the selection seeds)
into each run folder.

Runs start detached (own session, stdin closed, stdout/stderr in ``<run>/train.log``, pid in
``<run>/curve_run.pid``), at most ``--parallel`` (default 2) at once, torch at 1 thread
(``OMP_NUM_THREADS=1``, ``--threads 1``). Re-invoked, the driver skips finished runs
(``run.json`` status ``done``) and live ones, and resumes the others with ``smc-train --resume``
(bit-identical to an uninterrupted run; a run with no complete checkpoint restarts afresh).
Blocked runs (no ``usv/rl`` target yet; pure RL needs the ``action_repeat`` run key) are listed
with the reason and not started. ``--detach`` runs the driver itself in the background
(log ``OUT/driver.log``). ``--dry-run`` prints the plan and starts nothing.

    python scripts/curve_runs.py --out runs/curves --dry-run
    python scripts/curve_runs.py --out runs/curves --parallel 2 --detach
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PLANTS = ("cartpole", "qtr", "hover", "usv")
METHODS = ("residual-zero", "residual-warm", "rl-ppo")
RESIDUAL_ID = {"cartpole": "smc_gym/CartPoleResidual-v0", "qtr": "smc_gym/QTRAttitudeResidual-v0",
               "hover": "smc_gym/QuanserHover3DOFResidual-v0", "usv": "usv_formation_v0"}
RL_ID = {"cartpole": "smc_gym/CartPole-v0", "qtr": "smc_gym/QTRAttitude-v0", "hover": "smc_gym/QuanserHover3DOF-v0"}
SELECTION_SEEDS = (900, 1000)  # [start, stop): the periodic evaluation's seeds (best_model.zip)
TRAIN_SEEDS = (0, 900)  # [start, stop): the training episodes' seeds
CEILING = 100_000_000  # --timesteps: never reached within the wall-time budget


@dataclass
class Run:
    """One planned run: its folder, smc-train command and state."""

    name: str
    plant: str
    method: str
    seed: int
    out: str
    command: list[str] = field(default_factory=list)
    checkpoint_freq: int = 0
    est_steps: int = 0
    blocked: str | None = None
    state: str = "new"


def _shipped_rate(plant: str, kind: str) -> float | None:
    """Control steps per second of the shipped ``<plant>_<kind>`` run on this machine."""
    path = ROOT / "agents" / "trained" / f"{plant}_{kind}" / "run.json"
    if not path.is_file():
        return None
    meta = json.loads(path.read_text())
    period = int((meta.get("spec") or {}).get("agent_period") or 1)
    wall = float(meta.get("wall_time_s") or 0.0)
    return int(meta.get("timesteps") or 0) * period / wall if wall > 0 else None


def _config(env: str, extra: list[str], config: str | None) -> dict:
    from train.config import resolve_config

    return resolve_config(env, "ppo", config, extra)


def plan(out: Path, seeds: list[int], budget_s: float, points: int, plants: list[str], evals: int = 5) -> list[Run]:
    """Every run of the curves with its command (seed-major: an interrupted campaign has whole seeds)."""
    import smc_gym  # noqa: F401 - registers the ids
    from train.config import RUN_KEYS
    from train.targets import resolve_env

    runs: list[Run] = []
    freq: dict[tuple[str, str], tuple[int, int]] = {}
    for seed in seeds:
        for plant in plants:
            for method in METHODS:
                run = Run(f"{plant}-{method}-s{seed}", plant, method, seed, str(out / f"{plant}-{method}-s{seed}"))
                runs.append(run)
                config, sets = None, [f"max_wall_time_s={budget_s:g}", f"eval_seeds=[{SELECTION_SEEDS[0]},{SELECTION_SEEDS[1]}]",
                                      f"train_seed_range=[{TRAIN_SEEDS[0]},{TRAIN_SEEDS[1]}]"]
                if method == "rl-ppo":
                    if plant not in RL_ID:
                        run.blocked = ("no parameter-shared pure-RL target for the USV formation yet (issue #19 item 2: "
                                       "usv/rl); smc-train trains only its residual")
                        continue
                    if "action_repeat" not in RUN_KEYS:
                        run.blocked = ("the action_repeat run key is not in train/config.py RUN_KEYS / train/run_config.py "
                                       "RunConfig yet (docs/training.md#pure-rl-with-action-repeat)")
                    env, config = RL_ID[plant], str(ROOT / "train" / "hyperparams" / f"{plant}_rl_repeat.smc.yml")
                else:
                    env = RESIDUAL_ID[plant]
                    if method == "residual-zero":
                        sets.append("warm_start=null")
                if run.blocked:
                    continue
                cfg = _config(env, sets, config)
                if method != "rl-ppo" and bool(cfg.get("warm_start")) != (method == "residual-warm"):
                    raise SystemExit(f"curve_runs: {run.name}: the recipe's warm_start does not fit the method")
                check_seeds(cfg, run.name)
                if (plant, method) not in freq:
                    freq[(plant, method)] = checkpoint_plan(plant, method, env, cfg, budget_s, points, resolve_env)
                run.checkpoint_freq, run.est_steps = freq[(plant, method)]
                run.command = [sys.executable, "-m", "train", "--env", env, "--algo", "ppo", "--seed", str(seed),
                               "--vec", "native", "--keep-checkpoints", "0", "--checkpoint-freq", str(run.checkpoint_freq),
                               "--eval-freq", str(math.ceil(points / evals) * run.checkpoint_freq), "--timesteps", str(CEILING), "--threads", "1",
                               "--no-progress", "--out", run.out]
                if config:
                    run.command += ["--config", config]
                for s in sets:
                    run.command += ["--set", s]
    return runs


def check_seeds(cfg: dict, name: str) -> None:
    """Selection on training-side seeds only: eval_seeds inside [900, 1000), training in [0, 900)."""
    lo, hi = cfg.get("eval_seeds") or SELECTION_SEEDS
    tlo, thi = cfg.get("train_seed_range") or TRAIN_SEEDS
    if not (SELECTION_SEEDS[0] <= lo < hi <= SELECTION_SEEDS[1] and TRAIN_SEEDS[0] <= tlo < thi <= TRAIN_SEEDS[1]):
        raise SystemExit(f"curve_runs: {name}: eval_seeds {[lo, hi]} / train_seed_range {[tlo, thi]} leave the "
                         f"training-side seeds {list(SELECTION_SEEDS)} / {list(TRAIN_SEEDS)}")


def checkpoint_plan(plant: str, method: str, env: str, cfg: dict, budget_s: float, points: int, resolve_env) -> tuple[int, int]:
    """(checkpoint_freq, estimated agent steps in the budget) of a (plant, method)."""
    spec = resolve_env(env, None)
    period = int(spec.get("agent_period") or cfg.get("action_repeat") or 1)
    rate = _shipped_rate(plant, "rl" if method == "rl-ppo" else "residual") or 1000.0
    est = int(rate * budget_s / period)
    rollout = int(cfg.get("n_envs") or 1) * int(cfg.get("n_steps") or 2048)
    if spec.get("kind") == "multiagent":
        rollout *= 4  # every formation has four followers, each one SB3 entry (train.multiagent)
    return max(rollout, math.ceil(est / max(points, 1) / rollout) * rollout), est


# ---------------------------------------------------------------------------------- state
def _alive(run: Run) -> bool:
    pid_file = Path(run.out) / "curve_run.pid"
    if not pid_file.is_file():
        return False
    try:
        pid = int(pid_file.read_text().split()[0])
        os.kill(pid, 0)
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        zombie = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"  # exited, not yet reaped
    except (ValueError, OSError, IndexError):
        return False
    return run.out in cmd and not zombie  # the pid was not re-used by another process


def state_of(run: Run) -> str:
    """``blocked``, ``done``, ``running`` (a live process), ``resume`` (run.json, not done) or ``new``."""
    if run.blocked:
        return "blocked"
    meta = Path(run.out) / "run.json"
    if _alive(run):
        return "running"
    if meta.is_file():
        try:
            status = json.loads(meta.read_text()).get("status")
        except (OSError, ValueError):
            status = None
        return "done" if status == "done" else "resume"
    return "new"


def launch(run: Run) -> subprocess.Popen:
    """Start (or resume) ``run`` detached: own session, logs in its folder, torch at 1 thread."""
    out = Path(run.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = run.command if run.state == "new" else [sys.executable, "-m", "train", "--resume", run.out, "--vec", "native",
                                                  "--threads", "1", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    record = {**asdict(run), "selection_seeds": list(SELECTION_SEEDS), "train_seed_range": list(TRAIN_SEEDS),
              "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "launched": cmd}
    (out / "curve_run.json").write_text(json.dumps(record, indent=1))
    log = open(out / "train.log", "ab")  # noqa: SIM115 - handed to the child
    log.write(f"\n# {record['started']} {' '.join(cmd)}\n".encode())
    log.flush()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    (out / "curve_run.pid").write_text(f"{proc.pid}\n")
    log.close()
    return proc


def drive(runs: list[Run], parallel: int, poll_s: float = 5.0) -> dict[str, int]:
    """Run every pending run, at most ``parallel`` at once; {name: exit code} of those started."""
    pending = [r for r in runs if r.state in ("new", "resume")]
    active: dict[str, tuple[Run, subprocess.Popen]] = {}
    codes: dict[str, int] = {}
    while pending or active:
        while pending and len(active) < parallel:
            r = pending.pop(0)
            active[r.name] = (r, launch(r))
            print(f"started {r.name} ({r.state}) pid {active[r.name][1].pid}", flush=True)
        time.sleep(poll_s)
        for name, (r, p) in list(active.items()):
            if p.poll() is not None:
                codes[name] = p.returncode
                del active[name]
                print(f"finished {name}: exit {p.returncode} ({state_of(r)}; log {r.out}/train.log)", flush=True)
    return codes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/curves", help="folder of the run folders (default runs/curves)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    ap.add_argument("--plants", nargs="+", choices=PLANTS, default=list(PLANTS))
    ap.add_argument("--parallel", type=int, default=2, help="runs at once (default 2: one per core)")
    ap.add_argument("--budget-s", type=float, default=600.0, help="wall time per run, s (max_wall_time_s; default 600)")
    ap.add_argument("--points", type=int, default=20, help="checkpoints per run aimed at (default 20)")
    ap.add_argument("--evals", type=int, default=5,
                    help="periodic evaluations per run aimed at (best_model.zip; each costs wall time in the budget)")
    ap.add_argument("--dry-run", action="store_true", help="print the plan, start nothing")
    ap.add_argument("--detach", action="store_true", help="run the driver itself in the background (OUT/driver.log)")
    a = ap.parse_args(argv)
    if a.parallel < 1 or a.budget_s <= 0 or a.points < 1 or a.evals < 1:
        ap.error("--parallel, --points and --evals must be >= 1 and --budget-s > 0")
    out = Path(a.out).resolve()
    if a.detach and not a.dry_run:
        out.mkdir(parents=True, exist_ok=True)
        rest = [x for x in (argv if argv is not None else sys.argv[1:]) if x != "--detach"]
        with open(out / "driver.log", "ab") as log:
            p = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), *rest], cwd=ROOT, stdin=subprocess.DEVNULL,
                                 stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        print(f"driver pid {p.pid}, log {out / 'driver.log'}")
        return 0
    runs = plan(out, a.seeds, a.budget_s, a.points, a.plants, a.evals)
    for r in runs:
        r.state = state_of(r)
    for r in runs:
        what = r.blocked if r.blocked else " ".join(r.command)
        extra = "" if r.blocked else f"  [checkpoint every {r.checkpoint_freq} agent steps, ~{r.est_steps} in the budget]"
        print(f"{r.name:<28} {r.state:<8} {what}{extra}")
    counts = {s: sum(r.state == s for r in runs) for s in ("new", "resume", "running", "done", "blocked")}
    print(f"{len(runs)} runs: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    if a.dry_run:
        return 0
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps([asdict(r) for r in runs], indent=1))
    codes = drive(runs, a.parallel)
    return 0 if all(c == 0 for c in codes.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
