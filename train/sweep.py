"""Training sweeps: ``python -m train.sweep SWEEP.yml [--backend ray] [--address ADDR]``.

A sweep is the cartesian product envs x algos x grid points x seeds; each trial is one plain
``smc-train`` run, written to a deterministic run folder::

    <out>/<env>-<algo>-s<seed>-<hash>/     exactly what `smc-train ... --out <that folder>` writes
    <out>/summary.md, <out>/summary.csv    one row per trial (written at the end)

``<hash>`` is the first 8 hex digits of sha256 over the trial's hyperparameters (``set`` merged
with its grid point) and its other smc-train flags, so a changed setting is a new trial and an
unchanged one finds its folder again.

SWEEP.yml (read with the project's safe YAML reader; unknown keys are refused)::

    out: sweeps/cartpole        # sweep folder, relative to this file (default: sweeps/<file stem>)
    envs: [smc_gym/CartPoleResidual-v0]
    algos: [ppo]                # default [ppo]
    seeds: [0, 1]
    timesteps: 100000           # optional: --timesteps of every trial
    set: {n_steps: 256}         # optional: fixed hyperparameters (as --set key=value)
    grid:                       # optional: key -> list of values (the cartesian product)
      learning_rate: [3.0e-4, 1.0e-3]
    flags: {n_envs: 2, eval_freq: 0}   # optional smc-train flags: base, config, n_envs, vec,
                                       # eval_freq, checkpoint_freq, keep_checkpoints, threads

Each trial is ``train.runner.train`` with the argument dict that ``smc-train`` builds from the
equivalent command line (recorded in its run.json, so the run can be reproduced by hand), or
``train.runner.resume`` of its folder when the folder already holds an unfinished run (a
restarted sweep, or a Ray retry after the worker died: the trial continues from its last
checkpoint). A trial whose run.json says ``done`` at its target is not run again. Nothing
of a previous sweep driver is unpickled: the sweep re-reads SWEEP.yml and each run folder.

Backends: ``local`` (default) runs the trials one after another in this process; ``ray`` runs
one Ray task per trial (``max_retries`` for a dead worker, ``retry_exceptions=False``) on the
cluster of ``--address`` (or a non-empty ``RAY_ADDRESS``), else on a local Ray bound to the
loopback address (see :mod:`eval.ray_backend`). On a cluster the sweep folder must be on a file
system shared by every node, at the same absolute path. Exit status: 0 when every trial is
done, 1 otherwise (the summary says which; rerun the same command to resume them), 2 for a bad
SWEEP.yml or flag.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from smc_gym.errors import ConfigError

SWEEP_KEYS = ("out", "envs", "algos", "seeds", "timesteps", "set", "grid", "flags")
TRIAL_FLAGS = ("base", "config", "n_envs", "vec", "eval_freq", "checkpoint_freq", "keep_checkpoints", "threads")
MAX_RETRIES = 3  # Ray retries of a trial whose worker died; each retry resumes from the last checkpoint
FINAL_METRICS = ("return", "return_std", "iae", "ci", "mean_log_iae")
# test-only fault injection: a folder; the first trial to find no marker in it creates one and
# SIGKILLs its own worker right after its first periodic checkpoint (> 0 steps) is complete
CRASH_ONCE_ENV = "SMC_TRAIN_TEST_CRASH_ONCE"


# ---------------------------------------------------------------------------- the sweep file
def _read_yaml(path: Path) -> Any:
    from smc_gym.yamlio import load_yaml_file  # the one safe reader: errors name the file

    return load_yaml_file(path)


def _list(d: dict, key: str, typ: type | tuple, where: str, default: list | None = None) -> list:
    v = d.get(key, default)
    if v is None:
        raise ConfigError(f"{where}: `{key}` is required (a list)")
    if not isinstance(v, list):
        v = [v]
    if not v:
        raise ConfigError(f"{where}: `{key}` is empty")
    for x in v:
        if isinstance(x, bool) or not isinstance(x, typ):
            raise ConfigError(f"{where}: `{key}` holds {x!r}; expected {getattr(typ, '__name__', typ)} values")
    if len(set(map(json.dumps, v))) != len(v):
        raise ConfigError(f"{where}: `{key}` repeats a value: {v}")
    return v


@dataclasses.dataclass(frozen=True)
class Trial:
    env: str
    algo: str
    seed: int
    hp: dict  # hyperparameters: set + grid point (sorted keys)
    flags: dict  # other smc-train flags
    timesteps: int | None
    run_dir: str  # absolute

    @property
    def name(self) -> str:
        return Path(self.run_dir).name

    def argv(self) -> list[str]:
        """The equivalent ``smc-train`` command line (without the program name)."""
        a = ["--env", self.env, "--algo", self.algo, "--seed", str(self.seed)]
        if self.timesteps is not None:
            a += ["--timesteps", str(self.timesteps)]
        for k in TRIAL_FLAGS:
            if k in self.flags:
                a += ["--" + k.replace("_", "-"), str(self.flags[k])]
        for k, v in self.hp.items():
            a += ["--set", f"{k}={json.dumps(v)}"]  # JSON is YAML: read back as the same value
        return a + ["--out", self.run_dir, "--no-progress"]


@dataclasses.dataclass(frozen=True)
class Sweep:
    path: str
    out: str  # absolute
    trials: tuple


def trial_hash(hp: dict, flags: dict) -> str:
    blob = json.dumps({"hp": hp, "flags": flags}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:8]


def env_slug(env_id: str) -> str:
    return env_id.replace("smc_gym/", "").replace("/", "_")


def load_sweep(path: str | os.PathLike, out: str | None = None) -> Sweep:
    """Read and check SWEEP.yml; every trial planned (nothing run, nothing written)."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise ConfigError(f"{where}: no such sweep file")
    d = _read_yaml(path)
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: a sweep file is a mapping with keys {list(SWEEP_KEYS)}")
    unknown = sorted(set(d) - set(SWEEP_KEYS), key=str)
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown}; allowed: {list(SWEEP_KEYS)}")
    envs = _list(d, "envs", str, where)
    algos = _list(d, "algos", str, where, default=["ppo"])
    seeds = _list(d, "seeds", int, where)
    timesteps = d.get("timesteps")
    if timesteps is not None and (isinstance(timesteps, bool) or not isinstance(timesteps, int) or timesteps < 1):
        raise ConfigError(f"{where}: `timesteps` must be an integer >= 1, got {timesteps!r}")
    fixed = d.get("set") or {}
    grid = d.get("grid") or {}
    flags = d.get("flags") or {}
    for key, v in (("set", fixed), ("grid", grid), ("flags", flags)):
        if not isinstance(v, dict) or not all(isinstance(k, str) and k for k in v):
            raise ConfigError(f"{where}: `{key}` must be a mapping of names to values")
    bad = sorted(set(flags) - set(TRIAL_FLAGS))
    if bad:
        raise ConfigError(f"{where}: `flags` may hold {list(TRIAL_FLAGS)}, not {bad} (env, algo, seed, timesteps and "
                          f"hyperparameters have their own keys)")
    both = sorted(set(fixed) & set(grid))
    if both:
        raise ConfigError(f"{where}: {both} are both in `set` and in `grid`")
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"{where}: grid `{k}` must be a non-empty list of values, got {vals!r}")
    flags = dict(flags)
    if isinstance(flags.get("config"), str) and not os.path.isabs(flags["config"]):
        flags["config"] = str((path.parent / flags["config"]).resolve())
    root = Path(out) if out else Path(d["out"]) if d.get("out") else Path("sweeps") / path.stem
    if not isinstance(d.get("out", ""), str):
        raise ConfigError(f"{where}: `out` must be a folder name")
    if not out and not root.is_absolute():
        root = path.parent / root  # relative to the sweep file, so a restart finds the same folders
    root = root.resolve()
    keys = sorted(grid)
    trials = []
    for env, algo, point in itertools.product(envs, algos, itertools.product(*(grid[k] for k in keys))):
        hp = dict(sorted({**fixed, **dict(zip(keys, point))}.items()))
        h = trial_hash(hp, flags)
        for seed in seeds:
            run_dir = root / f"{env_slug(env)}-{algo}-s{seed}-{h}"
            trials.append(Trial(env, algo, int(seed), hp, flags, timesteps, str(run_dir)))
    names = [t.name for t in trials]
    if len(set(names)) != len(names):  # pragma: no cover - only if two env ids share a slug
        raise ConfigError(f"{where}: two trials would share a run folder")
    _check_trials(trials)
    return Sweep(str(path), str(root), tuple(trials))


def _check_trials(trials: list[Trial]) -> None:
    """Flags and hyperparameters of every trial as smc-train checks them, before any trial runs."""
    from train.args import parse_args
    from train.validate import check_args

    for t in trials:
        try:
            args = parse_args(t.argv())
        except SystemExit as exc:
            raise ConfigError(f"trial {t.name}: smc-train refuses its flags {t.argv()}") from exc
        check_args(dataclasses.asdict(args))


# ------------------------------------------------------------------------------ one trial
def _read_json(p: Path) -> dict | None:
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def trial_state(t: Trial) -> str:
    """'new' (no run.json), 'done' (finished at its target) or 'unfinished'."""
    meta = _read_json(Path(t.run_dir) / "run.json")
    if meta is None:
        return "new"
    target = t.timesteps if t.timesteps is not None else meta.get("target_timesteps")
    done = meta.get("status") == "done" and int(meta.get("timesteps") or 0) >= int(target or 0)
    return "done" if done else "unfinished"


def run_trial(t: Trial) -> int:
    """Run, resume or skip one trial in this process; the smc-train exit code (0: done)."""
    from train import runner
    from train.args import parse_args

    state = trial_state(t)
    if state == "done":
        return 0
    argv = t.argv()
    if state == "new":
        d = dataclasses.asdict(parse_args(argv))
        d.pop("resume")
        _, code = runner.train(d, argv=["smc-train", *argv])
        return code
    cmd = ["smc-train", "--resume", t.run_dir, "--no-progress"]
    over: dict[str, Any] = {"progress": False, "vec": t.flags.get("vec"), "threads": t.flags.get("threads", 1)}
    if t.timesteps is not None:
        over["timesteps"] = t.timesteps
    _, code = runner.resume(t.run_dir, argv=cmd, overrides=over)
    return code


def _crash_after_first_checkpoint(run_dir: str, marker_dir: str) -> None:
    """Test-only: SIGKILL this process once ``run_dir`` has a complete checkpoint past step 0."""
    from train import checkpoint as ck

    def watch() -> None:
        while True:
            d = ck.latest_checkpoint(run_dir)
            st = _read_json(d / "state.json") if d is not None else None
            if st and int(st.get("num_timesteps") or 0) > 0:
                try:
                    fd = os.open(os.path.join(marker_dir, "crashed"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    return
                os.write(fd, f"{os.getpid()} {Path(run_dir).name} {st['num_timesteps']}".encode())
                os.close(fd)
                os.kill(os.getpid(), signal.SIGKILL)
            time.sleep(0.05)

    if not os.path.exists(os.path.join(marker_dir, "crashed")):
        threading.Thread(target=watch, daemon=True).start()


def trial_task(t: Trial, crash_marker: str | None = None) -> dict:
    """One trial (Ray worker or local); never raises: a failure is the row's status."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if crash_marker:
        _crash_after_first_checkpoint(t.run_dir, crash_marker)
    try:
        code = run_trial(t)
        err = ""
    except ConfigError as exc:
        code, err = 2, f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:400]
    except Exception as exc:  # noqa: BLE001 - reported in the summary, the other trials go on
        code, err = 1, f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:400]
    return {"name": t.name, "code": code, "error": err}


# ------------------------------------------------------------------------------- summary
def summary_rows(sweep: Sweep, outcome: dict[str, dict]) -> list[dict]:
    rows = []
    for t in sorted(sweep.trials, key=lambda t: t.name):
        meta = _read_json(Path(t.run_dir) / "run.json") or {}
        o = outcome.get(t.name, {})
        status = meta.get("status", "not started")
        if o.get("error"):
            status = f"failed: {o['error']}"
        elif o.get("code") not in (None, 0) and status == "done":
            status = f"exit {o['code']}"
        final = meta.get("final_eval") or {}
        row = {"trial": t.name, "env": t.env, "algo": t.algo, "seed": t.seed,
               "hyperparameters": json.dumps(t.hp, sort_keys=True, separators=(",", ":")),
               "timesteps": meta.get("timesteps", 0), "status": status}
        for k in FINAL_METRICS:
            v = final.get(k)
            row[k] = "" if v is None else f"{float(v):.10g}"
        rows.append(row)
    return rows


def summary_texts(rows: list[dict]) -> tuple[str, str]:
    cols = list(rows[0]) if rows else ["trial"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)

    def cell(v: Any) -> str:
        return str(v).replace("|", "\\|")

    md = ["# Sweep summary", "", "final evaluation metrics from each run's run.json (`final_eval`)", "",
          "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    md += ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for r in rows]
    return buf.getvalue(), "\n".join(md) + "\n"


def write_summary(sweep: Sweep, outcome: dict[str, dict]) -> list[dict]:
    from smc_gym import atomic

    rows = summary_rows(sweep, outcome)
    text_csv, text_md = summary_texts(rows)
    Path(sweep.out).mkdir(parents=True, exist_ok=True)
    atomic.write_text(Path(sweep.out) / "summary.csv", text_csv)
    atomic.write_text(Path(sweep.out) / "summary.md", text_md)
    return rows


# -------------------------------------------------------------------------------- driving
def run_sweep(sweep: Sweep, backend: str = "local", address: str | None = None, workers: int | None = None,
              log=None) -> list[dict]:
    """Run every trial (skipping finished ones) and write the summary; returns its rows."""
    log = log or (lambda msg: print(f"smc-train sweep: {msg}", file=sys.stderr, flush=True))
    Path(sweep.out).mkdir(parents=True, exist_ok=True)
    outcome: dict[str, dict] = {}
    todo = [t for t in sweep.trials if trial_state(t) != "done"]
    log(f"{len(sweep.trials)} trials, {len(sweep.trials) - len(todo)} already done; folder {sweep.out}")
    if backend == "local":
        for t in todo:
            log(f"trial {t.name}: {trial_state(t)}")
            outcome[t.name] = trial_task(t)
    elif backend == "ray":
        from eval.ray_backend import ray_session

        marker = os.environ.get(CRASH_ONCE_ENV) or None
        with ray_session(address, num_cpus=workers) as ray:
            fn = ray.remote(trial_task)
            pending = {}
            for t in todo:
                opts = {"num_cpus": int(t.flags.get("threads", 1)), "max_retries": MAX_RETRIES, "retry_exceptions": False}
                pending[fn.options(**opts).remote(t, marker)] = t
            try:
                while pending:
                    done, _ = ray.wait(list(pending), num_returns=1)
                    for ref in done:
                        t = pending.pop(ref)
                        try:
                            outcome[t.name] = ray.get(ref)
                        except Exception as exc:  # noqa: BLE001 - worker died MAX_RETRIES + 1 times
                            outcome[t.name] = {"name": t.name, "code": 1,
                                               "error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:400]}
                        log(f"trial {t.name}: exit {outcome[t.name]['code']}")
            except BaseException:
                for ref in pending:
                    try:
                        ray.cancel(ref)  # not forced: SIGINT-like, the trial checkpoints and stops
                    except Exception:  # noqa: BLE001
                        pass
                raise
    else:
        raise ConfigError(f"--backend must be 'local' or 'ray', got {backend!r}")
    return write_summary(sweep, outcome)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="smc-train sweep", description="Run a training sweep (see train/sweep.py).")
    p.add_argument("sweep", metavar="SWEEP.yml", help="the sweep file")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: trials one after another here; ray: one Ray task per trial")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="Ray cluster (default: RAY_ADDRESS if set, else a local Ray on the loopback address)")
    p.add_argument("--workers", type=int, default=None, help="CPUs of a local Ray (default: all)")
    p.add_argument("--out", default=None, help="sweep folder (default: the file's `out`)")
    return p


def main(argv: list[str] | None = None) -> int:
    ns = build_parser().parse_args(argv)
    try:
        if ns.address and ns.backend != "ray":
            raise ConfigError("--address needs --backend ray")
        if ns.workers is not None and ns.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {ns.workers}")
        if ns.backend == "ray":
            from eval.ray_backend import ray_installed

            if not ray_installed():
                raise ConfigError("--backend ray needs Ray: pip install -c constraints.txt '.[ray]'")
        sweep = load_sweep(ns.sweep, out=ns.out)
        rows = run_sweep(sweep, backend=ns.backend, address=ns.address, workers=ns.workers)
    except ConfigError as exc:
        print(f"smc-train sweep: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("smc-train sweep: interrupted; rerun the same command to resume the trials", file=sys.stderr)
        return 130
    n_done = sum(r["status"] == "done" for r in rows)
    print(f"smc-train sweep: {n_done}/{len(rows)} trials done; summary in {Path(sweep.out) / 'summary.md'}",
          file=sys.stderr)
    return 0 if n_done == len(rows) else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
