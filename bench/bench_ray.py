"""Cost of running leaderboard episodes as Ray tasks, on this machine (local Ray, loopback only).

    python -m bench.bench_ray [--out bench/results_ray.md] [--repeats 5]

Measures, in one run:

* the round trip of an empty Ray task (sequential ``ray.get(f.remote())``) and the
  throughput of many empty tasks in flight;
* one ``--quick`` leaderboard episode (cart-pole, a registered baseline) run in-process
  vs through Ray (``ray.get`` of a one-episode task on a warm worker): the per-episode overhead;
* the driver's cost per result (``eval.leaderboard.store``: canonical JSON, digest, atomic
  write with fsync);
* the wall time of the ``--quick`` episodes of cart-pole and QTR (32 episodes) with the
  local backend at 1 and 2 workers and with Ray at 1 and 2 CPUs (cold: a fresh Ray whose
  workers still import everything; warm: the same again), and with batches of 4 episodes;
* one full-length cart-pole episode (the protocol's horizon), the per-episode cost used for
  the cluster estimate printed at the end.

Ray's usage statistics are off and the local Ray listens on 127.0.0.1 only (eval.ray_backend).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ["RAY_USAGE_STATS_ENABLED"] = "0"  # before Ray is imported (eval.ray_backend does the same)
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # the local Ray on the loopback only
os.environ.setdefault("SMC_EVAL_COMMIT", "bench")


def _tasks(envs: list[str], quick: bool = True):
    from eval.leaderboard import (
        LeaderboardConfig,
        code_fingerprint,
        plan_env,
        plan_tasks,
        validate_config,
    )

    cfg = LeaderboardConfig(envs=envs, quick=quick, plots=False)
    protos, users = validate_config(cfg)
    return plan_tasks([plan_env(p, cfg, users) for p in protos], code_fingerprint())


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _local_wall(tasks, workers: int) -> float:
    from eval.leaderboard import check_out, execute

    with tempfile.TemporaryDirectory() as d:
        check_out(d, plots=False)
        t0 = time.perf_counter()
        execute(tasks, d, workers, False, warn=None)
        return time.perf_counter() - t0


def _ray_wall(tasks, batch: int | None = None) -> float:
    from eval.leaderboard import check_out, store, worker_init
    from eval.ray_backend import run_tasks

    with tempfile.TemporaryDirectory() as d:
        check_out(d, plots=False)
        todo = sorted(tasks, key=lambda t: t.sort_key)
        t0 = time.perf_counter()
        run_tasks(todo, d, store, lambda r: None, batch=batch, init=worker_init)
        return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="bench/results_ray.md")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args(argv)

    import ray

    from eval.episodes import run_episode
    from eval.leaderboard import check_out, store, worker_init
    from eval.ray_backend import empty_task, ray_session, run_batch

    worker_init()
    quick = _tasks(["cartpole", "qtr"])
    one = next(t for t in quick if t.env_id == "smc_gym/CartPole-v0" and t.entry == "cartpole/ftsmc_sta")
    full = next(t for t in _tasks(["cartpole"], quick=False) if t.entry == "cartpole/ftsmc_sta" and t.suite == "heldout")
    r: dict = {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version(), "ray": ray.__version__,
               "cpus": os.cpu_count(), "n_quick_episodes": len(quick)}

    # in-process episode costs
    run_episode(one)
    r["episode_quick_local_s"] = _median_time(lambda: run_episode(one), a.repeats)
    run_episode(full)
    r["episode_full_local_s"] = _median_time(lambda: run_episode(full), max(2, a.repeats // 2))
    with tempfile.TemporaryDirectory() as d:
        check_out(d, plots=False)
        res = run_episode(one)
        r["store_s"] = _median_time(lambda: store(d, res), 20)
        import concurrent.futures as cf

        from eval.ray_backend import WRITERS

        rs = [dict(res, key=f"{i:064x}") for i in range(400)]
        t0 = time.perf_counter()
        with cf.ThreadPoolExecutor(WRITERS) as ex:
            list(ex.map(lambda x: store(d, x), rs))
        r["store_pool_per_s"] = len(rs) / (time.perf_counter() - t0)
        r["writers"] = WRITERS
    r["local_w1_s"] = _local_wall(quick, 1)
    r["local_w2_s"] = _local_wall(quick, 2)

    for n_cpus in (1, 2):
        t0 = time.perf_counter()
        with ray_session(None, num_cpus=n_cpus):
            r[f"ray_init_s_{n_cpus}"] = time.perf_counter() - t0
            r[f"ray_w{n_cpus}_cold_s"] = _ray_wall(quick)
            r[f"ray_w{n_cpus}_warm_s"] = _ray_wall(quick)
            r[f"ray_w{n_cpus}_warm_batch4_s"] = _ray_wall(quick, batch=4)
            if n_cpus == 2:
                f = ray.remote(empty_task)
                ray.get([f.remote() for _ in range(20)])
                n = 200
                t0 = time.perf_counter()
                for _ in range(n):
                    ray.get(f.remote())
                r["empty_roundtrip_s"] = (time.perf_counter() - t0) / n
                n = 2000
                t0 = time.perf_counter()
                ray.get([f.remote() for _ in range(n)])
                r["empty_throughput_per_s"] = n / (time.perf_counter() - t0)
                g = ray.remote(run_batch).options(num_cpus=1)
                ray.get(g.remote([one], worker_init))
                r["episode_quick_ray_s"] = _median_time(lambda g=g: ray.get(g.remote([one], worker_init)), a.repeats)

    r["overhead_per_episode_s"] = max(0.0, r["episode_quick_ray_s"] - r["episode_quick_local_s"])
    # cluster estimate: 100 nodes x 8 cores, full-length cart-pole episodes
    cores = 800
    per_task = r["episode_full_local_s"] + r["overhead_per_episode_s"]
    workers_rate = cores / per_task
    driver_rate = r["store_pool_per_s"]  # the driver stores every result itself (WRITERS threads)
    r["cluster_800_episodes_per_s"] = min(workers_rate, driver_rate)
    r["cluster_800_workers_bound_per_s"] = workers_rate
    r["cluster_800_driver_bound_per_s"] = driver_rate

    lines = [
        "# Ray backend benchmark",
        "",
        f"Command: `python -m bench.bench_ray --repeats {a.repeats}`; {r['date']}, Python {r['python']}, "
        f"Ray {r['ray']}, {r['cpus']} cores (shared, loaded), local Ray on 127.0.0.1.",
        "",
        "| measurement | value |",
        "| --- | ---: |",
        f"| empty task round trip (sequential) | {r['empty_roundtrip_s'] * 1e3:.2f} ms |",
        f"| empty tasks in flight | {r['empty_throughput_per_s']:,.0f} tasks/s |",
        f"| one --quick cart-pole episode in-process | {r['episode_quick_local_s'] * 1e3:.1f} ms |",
        f"| the same episode as a Ray task (warm worker) | {r['episode_quick_ray_s'] * 1e3:.1f} ms |",
        f"| overhead per episode | {r['overhead_per_episode_s'] * 1e3:.1f} ms |",
        f"| one full-length cart-pole episode in-process | {r['episode_full_local_s'] * 1e3:.0f} ms |",
        f"| driver: store one result (atomic write + fsync) | {r['store_s'] * 1e3:.2f} ms |",
        f"| driver: stores/s with {r['writers']} writer threads | {r['store_pool_per_s']:,.0f} /s |",
        f"| Ray start (1 / 2 CPUs) | {r['ray_init_s_1']:.1f} s / {r['ray_init_s_2']:.1f} s |",
        "",
        f"{r['n_quick_episodes']} --quick episodes (cart-pole + QTR), wall time (s):",
        "",
        "| backend | 1 worker | 2 workers | speed-up |",
        "| --- | ---: | ---: | ---: |",
        f"| local (in-process / process pool) | {r['local_w1_s']:.2f} | {r['local_w2_s']:.2f} | "
        f"{r['local_w1_s'] / r['local_w2_s']:.2f} |",
        f"| ray, cold workers | {r['ray_w1_cold_s']:.2f} | {r['ray_w2_cold_s']:.2f} | "
        f"{r['ray_w1_cold_s'] / r['ray_w2_cold_s']:.2f} |",
        f"| ray, warm workers, 1 episode per task | {r['ray_w1_warm_s']:.2f} | {r['ray_w2_warm_s']:.2f} | "
        f"{r['ray_w1_warm_s'] / r['ray_w2_warm_s']:.2f} |",
        f"| ray, warm workers, 4 episodes per task | {r['ray_w1_warm_batch4_s']:.2f} | {r['ray_w2_warm_batch4_s']:.2f} | "
        f"{r['ray_w1_warm_batch4_s'] / r['ray_w2_warm_batch4_s']:.2f} |",
        "",
        f"Estimate for 100 nodes x 8 cores, full-length cart-pole episodes: "
        f"{r['cluster_800_workers_bound_per_s']:,.0f} episodes/s from the workers "
        f"(800 / ({r['episode_full_local_s']:.3f} s + {r['overhead_per_episode_s'] * 1e3:.0f} ms)), "
        f"{r['cluster_800_driver_bound_per_s']:,.0f} episodes/s the driver can store: "
        f"about {r['cluster_800_episodes_per_s']:,.0f} episodes/s.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    Path(a.out).write_text(text)
    Path(a.out).with_suffix(".json").write_text(json.dumps(r, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
