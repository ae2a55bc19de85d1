"""Short animations of the leaderboard page: ``<out>/animations/<plant>.gif``, one per env.

Each env's default scenario of the leaderboard protocol (the first scenario of its ``paper``
suite) runs under the best-ranked entry of that suite (rank 1; a user checkpoint, or an entry
whose policy cannot be built or that fails while recorded, falls back to the next ranked one),
on the suite's first seed (``PAPER_SEED_BASE`` = 200000), with ``render_mode="rgb_array"``; a
frame is taken every k steps (:func:`smc_gym.render.record`, real time: fps x k x dt = 1) and
the frames are written by Pillow (:func:`smc_gym.render.save_gif`, a shared 64-colour palette),
scaled down to ``SIZE`` (``QUICK_SIZE`` and a shorter clip in ``--quick``).

``animations/animations.json`` records, per env, the scenario, seed, entry, sim seconds, fps,
frame count, size and render time; the page (:mod:`eval.site`) embeds each GIF as a data URI
(the page stays one self-contained file) with an alt text and a caption built from it.

Nothing here changes a result: the animations are written after the csv/json/md, from a
fresh env and a fresh policy, and their failure is reported as a warning, never raised.
``smc-eval leaderboard`` renders them in ``--workers`` - 1 spawned processes (at least one)
while its own process writes the reports and plots. ``smc-eval site`` does not re-render: it embeds the animations
that exist (``python -m eval.animations --out DIR`` renders them again).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

SIZE = (480, 300)  # px of the default run's GIFs (frames are drawn at 640 x 400, then scaled)
QUICK_SIZE = (320, 200)
FPS = 20.0
# plant: sim seconds of the clip (default run, --quick), fps
CLIPS: dict[str, tuple[float, float, float]] = {
    "cartpole": (6.0, 3.0, 20.0),
    "qtr": (8.0, 3.0, 20.0),
    "hover": (8.0, 3.0, 20.0),
    "usv": (12.0, 6.0, 8.0),  # slow formation motion: a longer clip at fewer fps (its trails weigh)
}
META = "animations.json"


def _candidates(env: dict, registered: set[str] | None) -> list[str]:
    from eval.site_common import entry_kind

    s = (env.get("suites") or {}).get("paper")
    if not s:
        return []
    ranked = [r for r in s.get("ranking", []) if r.get("rank") is not None]
    ranked.sort(key=lambda r: (r["rank"], "#" in r["entry"], r["entry"]))
    return [r["entry"] for r in ranked if entry_kind(r["entry"], env.get("plant", ""), registered) != "user"]


def _policy(entry: str, env):
    import agents

    try:
        return agents.make_policy(entry, env)
    except Exception:
        if "#" not in entry:
            raise
        return agents.make_policy(entry.split("#", 1)[0], env)


def render_one(env_id: str, plant: str, scenario: str, seed: int, entry: str, path: Path, quick: bool) -> dict:
    """Record and write one GIF; returns its metadata."""
    import gymnasium as gym
    from PIL import Image

    import smc_gym  # noqa: F401 - registers the ids
    from smc_gym import render

    t0 = time.perf_counter()
    sec_full, sec_quick, fps = CLIPS.get(plant, (6.0, 3.0, FPS))
    seconds = sec_quick if quick else sec_full
    size = QUICK_SIZE if quick else SIZE
    env = gym.make(env_id, scenario=scenario, render_mode="rgb_array", disable_env_checker=True)
    try:
        policy = _policy(entry, env)
        if "torch" in __import__("sys").modules:  # one intra-op thread, as the episode workers
            __import__("sys").modules["torch"].set_num_threads(1)
        frames, fps_out, _ = render.record(env, policy, seconds=seconds, fps=fps, seed=seed)
        seconds_run = float(len(frames) - 1) / fps_out
    finally:
        env.close()
    frames = [f if (f.shape[1], f.shape[0]) == size else
              __import__("numpy").asarray(Image.fromarray(f).resize(size, Image.Resampling.LANCZOS)) for f in frames]
    tmp = path.with_name(f".tmp.{path.name}")
    render.save_gif(frames, tmp, fps_out)
    os.replace(tmp, path)
    return {"env_id": env_id, "plant": plant, "scenario": scenario, "seed": int(seed), "entry": entry,
            "file": path.name, "seconds": round(seconds_run, 3), "fps": round(float(fps_out), 3),
            "frames": len(frames), "width": size[0], "height": size[1], "bytes": path.stat().st_size,
            "render_s": round(time.perf_counter() - t0, 2)}


def plan_jobs(envs: dict, quick: bool, out: Path, registered: set[str] | None = None) -> list[dict]:
    """One job per evaluated env (of an aggregate or of ``leaderboard.json``'s ``envs``)."""
    from eval.protocol import PAPER_SEED_BASE, PROTOCOLS

    jobs = []
    for env_id, env in envs.items():
        if env.get("status") != "ok":
            continue
        scens = ((env.get("suites") or {}).get("paper") or {}).get("scenarios") or {}
        if not scens:
            continue
        proto = PROTOCOLS.get(env_id)  # the protocol's first paper scenario (json keys may be sorted)
        scenario = next((x for x in (proto.paper if proto else ()) if x in scens), next(iter(scens)))
        seeds = scens[scenario].get("seeds") or []
        plant = env.get("plant") or env_id.split("/")[-1]
        jobs.append({"env_id": env_id, "plant": plant, "scenario": scenario,
                     "seed": int(seeds[0]) if seeds else PAPER_SEED_BASE, "entries": _candidates(env, registered),
                     "path": str(out / "animations" / f"{plant}.gif"), "quick": bool(quick)})
    return jobs


def _worker_init() -> None:
    """A rendering process: one thread, Agg backend, quiet warnings (as the episode workers)."""
    import warnings

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    warnings.filterwarnings("ignore")


def render_job(job: dict) -> tuple[str, dict | None, list[str]]:
    """The first candidate entry that records; (env id, metadata or None, errors)."""
    errors: list[str] = []
    for entry in job["entries"]:
        try:
            m = render_one(job["env_id"], job["plant"], job["scenario"], job["seed"], entry, Path(job["path"]),
                           job["quick"])
            m["fallbacks"] = errors
            if job.get("job_key") is not None:
                m["job_key"] = job["job_key"]
            return job["env_id"], m, errors
        except Exception as exc:  # noqa: BLE001 - the next entry
            errors.append(" ".join(f"{entry}: {type(exc).__name__}: {exc}".split())[:300])
    return job["env_id"], None, errors


def job_key(job: dict, code: dict | None) -> str | None:
    """What an animation depends on: the job (env, scenario, seed, candidate entries, quick)
    and the code identity ``code`` (:func:`eval.planning.code_fingerprint`); None without one."""
    if code is None:
        return None
    import hashlib

    data = {k: v for k, v in job.items() if k != "path"} | {"code": code}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def write_animations(out: str | os.PathLike, quick: bool | None = None, warn=None, envs: dict | None = None,
                     processes: int = 0, code: dict | None = None) -> dict[str, dict]:
    """Write ``<out>/animations/<plant>.gif`` for every evaluated env (``envs``, else those of
    ``<out>/leaderboard.json``) and ``animations.json``; returns the metadata by env id.
    ``processes`` > 0 renders the envs in that many spawned processes (0: in this one). ``warn(msg)`` per env
    without an animation. With ``code`` (the code identity), an animation whose job and code
    are those recorded with its existing GIF is kept as it is (a resumed run does not render
    the same clip again); without, every one is rendered."""
    from eval.site_common import _registered

    out = Path(out)
    previous = read_animations(out)
    if envs is None or quick is None:
        lb = json.loads((out / "leaderboard.json").read_text(encoding="utf-8"))
        envs = lb.get("envs", {}) if envs is None else envs
        quick = bool(lb.get("protocol", {}).get("quick")) if quick is None else quick
    d = out / "animations"
    d.mkdir(parents=True, exist_ok=True)
    try:  # a run that dies here leaves no stale metadata for the page
        (d / META).unlink()
    except FileNotFoundError:
        pass
    jobs = plan_jobs(envs, bool(quick), out, _registered())
    kept: list[tuple[str, dict, list[str]]] = []
    for j in list(jobs):
        key = job_key(j, code)
        old = previous.get(j["env_id"])
        if key is not None and old is not None and old.get("job_key") == key and old.get("file") == Path(j["path"]).name:
            kept.append((j["env_id"], old, []))
            jobs.remove(j)
        j["job_key"] = key
    if processes > 0 and jobs:
        import concurrent.futures as cf
        import multiprocessing as mp

        with cf.ProcessPoolExecutor(max_workers=min(processes, len(jobs)), mp_context=mp.get_context("spawn"),
                                    initializer=_worker_init) as pool:
            done = list(pool.map(render_job, jobs))
    else:
        done = [render_job(j) for j in jobs]
    done = kept + done
    meta: dict[str, dict] = {}
    for env_id, m, errors in done:
        if m is not None:
            meta[env_id] = m
        elif warn is not None:
            warn(f"no animation for {env_id}: " + ("; ".join(errors) or "no ranked entry"))
    tmp = d / f".{META}.tmp"
    tmp.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, d / META)
    return meta


def read_animations(out: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """The metadata of the animations that exist in ``<out>/animations/`` ({} without any)."""
    d = Path(out) / "animations"
    try:
        meta = json.loads((d / META).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {k: v for k, v in meta.items() if isinstance(v, dict) and (d / str(v.get("file", ""))).is_file()}


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m eval.animations", description="(Re)write <out>/animations/ "
                                 "from an existing results folder; then `smc-eval site --out DIR` embeds them.")
    ap.add_argument("--out", default="results/leaderboard")
    ap.add_argument("--processes", type=int, default=0, help="spawned processes (default 0: this one)")
    ns = ap.parse_args(argv)
    import sys

    meta = write_animations(ns.out, processes=ns.processes, warn=lambda m: print(f"warning: {m}", file=sys.stderr))
    for env_id, m in meta.items():
        print(f"{env_id}: {m['file']} {m['bytes'] / 1024:.0f} KB, {m['frames']} frames, {m['entry']} ({m['render_s']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
