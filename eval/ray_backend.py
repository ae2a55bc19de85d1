"""Ray backend of the leaderboard: ``smc-eval leaderboard --backend ray [--address ADDR]``.

Only imported for ``--backend ray`` (``--backend local``, the default, never imports Ray).

* Where: ``--address ADDR`` (or a non-empty ``RAY_ADDRESS``) connects to that running cluster;
  with neither, a local Ray is started for the run (``num_cpus = --workers``) bound to the
  loopback address only, without the dashboard, and shut down at the end. Ray's usage
  statistics are always off (``RAY_USAGE_STATS_ENABLED=0`` is set before Ray is imported). A
  Ray already initialised in this process (a test fixture, a notebook) is used as it is and
  left running.
* What: each Ray task runs a small batch of :class:`eval.episodes.EpisodeTask` (a frozen
  dataclass of strings, numbers and the user checkpoint's spec; a checkpoint is referenced by
  its absolute path and sha256, so the file must be readable at the same path on every node;
  the worker checks the hash) through :func:`eval.episodes.run_episode` and returns its dicts
  (metrics, trace). The driver writes each result as it arrives with
  :func:`eval.leaderboard.store` (atomic, with its digest), so ``--resume`` after a killed
  driver works as with the local pool, and episodes already in the cache are never submitted.
* Faults: a worker process that dies (OOM, node lost, SIGKILL) has its batch retried by Ray
  (``max_retries``); an exception inside an episode is already a result with status "error"
  (:func:`run_episode` catches it) and anything that still escapes is never retried
  (``retry_exceptions=False``): it is recorded as that episode's failure, as the local pool does.
* Numbers: the csv does not depend on where or in which order episodes ran (aggregation is
  sorted by key; every episode builds a fresh env and policy, torch uses one thread).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import os
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

MAX_RETRIES = 3  # retries of a task whose worker process died (system failures only)
# test-only fault injection: a folder; the first task that finds no marker file in it creates
# one and SIGKILLs its own worker after computing (and before returning) its first episode
CRASH_ONCE_ENV = "SMC_EVAL_TEST_CRASH_ONCE"
WRITERS = 8  # driver threads storing results (measured: 1 thread ~120 stores/s here, 8 threads ~1000/s)
_LOOPBACK = ("127.0.0.1", "localhost", "::1", "[::1]")


class RayUnavailable(RuntimeError):
    """``--backend ray`` without Ray installed."""


def ray_installed() -> bool:
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def resolve_address(address: str | None) -> str | None:
    """The cluster to connect to: ``address``, else a non-empty ``RAY_ADDRESS``, else None (start a local Ray)."""
    if address:
        return address
    env = os.environ.get("RAY_ADDRESS", "").strip()
    return env or None


def _is_loopback(address: str) -> bool:
    host = address.split("://", 1)[-1].rsplit(":", 1)[0]
    return host in _LOOPBACK


def _import_ray(local: bool):
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"  # before the import: nothing is sent anywhere
    if local:
        # Ray on Linux resolves 127.0.0.1 to the machine's outward address unless this is off;
        # with it off, the GCS, raylet and workers listen on the loopback address only
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        consts = sys.modules.get("ray._private.ray_constants")
        if consts is not None:  # Ray was imported before: the flag was read then
            consts.ENABLE_RAY_CLUSTER = False
    try:
        import ray
    except ImportError as exc:
        raise RayUnavailable("--backend ray needs Ray: pip install -c constraints.txt '.[ray]'") from exc
    return ray


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """Yield the initialised ``ray`` module (see the module docstring for which Ray)."""
    addr = resolve_address(address)
    ray = _import_ray(local=addr is None or _is_loopback(addr))
    if ray.is_initialized():
        yield ray
        return
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": "warning"}
    if addr is None:
        if os.environ.get("RAY_ADDRESS", None) is not None:
            os.environ.pop("RAY_ADDRESS")  # empty: ray.init must not read it
        ray.init(num_cpus=num_cpus, _node_ip_address="127.0.0.1", **kw)
    else:
        ray.init(address=addr, **kw)
    try:
        yield ray
    finally:
        ray.shutdown()


# ------------------------------------------------------------------------------ worker side
def _crash_once(marker_dir: str | None) -> None:
    if not marker_dir:
        return
    try:
        fd = os.open(os.path.join(marker_dir, "crashed"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    os.kill(os.getpid(), signal.SIGKILL)


def run_batch(tasks: list, init: Callable[[], None] | None = None, crash_marker: str | None = None) -> list[dict]:
    """Worker side: ``init()`` (the caller's per-worker setup, e.g.
    :func:`eval.leaderboard.worker_init`, sent by reference), then run a batch of EpisodeTasks;
    their result dicts, in order."""
    from eval.episodes import run_episode

    if init is not None:
        init()
    out = []
    for t in tasks:
        res = run_episode(t)
        _crash_once(crash_marker)
        out.append(res)
    return out


def empty_task() -> None:
    """For the benchmark: the round trip of a task that does nothing."""
    return None


# ------------------------------------------------------------------------------ driver side
def crashed(task, exc: BaseException, raised: bool = False) -> dict:
    """The result of an episode whose task failed: it raised (never retried), or its worker
    died more than MAX_RETRIES times."""
    what = "episode raised" if raised else "worker crashed"
    cause = getattr(exc, "cause", None) if raised else None
    exc = cause if isinstance(cause, BaseException) else exc
    return {"key": task.key(), "task": dataclasses.asdict(task), "status": "error",
            "error": f"{what}: {type(exc).__name__}: {' '.join(str(exc).split())}"[:400],
            "metrics": {}, "trace": None}


def batches(todo: list, n_cpus: int, batch: int | None = None) -> list[list]:
    """Split ``todo`` (already ordered, longest first) into batches of ``batch`` episodes
    (default 1: one task per episode. bench/bench_ray.py measured ~2-4 ms of overhead per task
    against >= 18 ms for the cheapest --quick episode, and batches of 4 within the noise of
    this machine, -7 % to +11 %; one episode per task also balances best and loses the least to
    a dead worker), never so large that a CPU would be left idle."""
    if batch is None:
        batch = 1
    batch = max(1, min(int(batch), max(1, len(todo) // max(1, 2 * n_cpus))))
    return [todo[i:i + batch] for i in range(0, len(todo), batch)]


def run_tasks(todo: list, out: str | os.PathLike, store: Callable[[str | os.PathLike, dict], None],
              on_done: Callable[[dict], None], workers: int | None = None, address: str | None = None,
              batch: int | None = None, init: Callable[[], None] | None = None) -> None:
    """Run ``todo`` on Ray. Per episode, as results arrive: ``store(out, res)`` on the driver (in
    a pool of WRITERS threads: each store is an atomic write with fsync, ~8 ms here, and
    concurrent ones overlap), then ``on_done(res)`` in this thread once the file is written."""
    if not todo:
        return
    marker = os.environ.get(CRASH_ONCE_ENV) or None
    if marker:
        marker = str(Path(marker).resolve())
    with ray_session(address, num_cpus=workers) as ray, cf.ThreadPoolExecutor(WRITERS, "smc-eval-store") as writer:
        n_cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        fn = ray.remote(run_batch).options(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)
        queue = batches(todo, n_cpus, batch)
        queue.reverse()  # pop() from the end: longest first
        window = 2 * n_cpus  # in flight: every CPU busy, one more queued each; bounded driver memory
        pending: dict[Any, list] = {}
        writes: set[cf.Future] = set()

        def submit() -> None:
            while queue and len(pending) < window:
                b = queue.pop()
                pending[fn.remote(b, init, marker)] = b

        def written(block: bool) -> None:
            if block:  # back-pressure (or the end): wait for the oldest writes
                cf.wait(writes, return_when=cf.FIRST_COMPLETED)
            for f in [f for f in writes if f.done()]:
                writes.discard(f)
                on_done(f.result())  # a failed write (disk full) raises here, as it does locally

        def write(res: dict) -> dict:
            store(out, res)
            return res

        submit()
        try:
            while pending:
                refs = list(pending)
                done, rest = ray.wait(refs, num_returns=1, timeout=0.5 if writes else None)
                if rest and done:  # everything else already finished too (one pass over the list)
                    more, _ = ray.wait(rest, num_returns=len(rest), timeout=0)
                    done += more
                for ref in done:
                    b = pending.pop(ref)
                    try:
                        got = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - retries exhausted, or it raised: the batch failed
                        raised = isinstance(exc, ray.exceptions.RayTaskError)
                        got = [crashed(t, exc, raised) for t in b]
                    for res in got:
                        writes.add(writer.submit(write, res))
                submit()
                written(block=len(writes) > 4 * WRITERS)
            while writes:
                written(block=True)
        except BaseException:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise
