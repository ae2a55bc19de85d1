"""The episode cache: ``<out>/cache/<task key>.json`` and ``<out>/trajectories/<task key>.npz``.

Cache files carry ``digest`` = sha256 over a canonical JSON of their content and the task key
(:func:`cache_digest`; a guard against corruption and casual edits, not a signature). The
content of a completed episode holds ``trajectory`` = {"file": "trajectories/<key>.npz",
"sha256": ...}: the episode's trajectory (:mod:`eval.trajectories`) is written first (atomically),
then the JSON, so the digest covers the npz file's hash too. On ``--resume`` an entry that cannot
be read, fails its digest, has no digest or no trajectory reference (older caches), whose npz is
missing or differs from its recorded hash, or that holds impossible metrics
(:func:`impossible_metrics`) is recomputed with a warning naming the file. Importable from
:mod:`eval.leaderboard` too.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

from eval import trajectories
from eval.episodes import GENERIC_METRICS, EpisodeTask, metric_names
from eval.protocol import PROTOCOLS, EnvProtocol
from smc_gym import atomic


def cache_dir(out: str | os.PathLike) -> Path:
    return Path(out) / "cache"


def cache_digest(key: str, content: dict) -> str:
    """sha256 over a canonical JSON of a cache entry's content (as stored, without its
    ``digest``) and the task key it is stored under. Detects corruption and casual edits; it
    is not a signature (anyone can recompute it)."""
    blob = json.dumps({"key": key, "content": content}, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


# every metric is a magnitude, a time or a 0/1 flag: never negative, never NaN; only these
# times are inf by definition (the response never settles / never reaches 90 %)
_MAY_BE_INF = ("settling_time", "t90_", "t_set_")
_NEVER_EMPTY = tuple(m for m in GENERIC_METRICS if m not in ("rms_ss", "overshoot"))


def impossible_metrics(proto: EnvProtocol, metrics: dict) -> str:
    """Why a metrics dict cannot come from :func:`eval.episodes.run_episode` ('' if it can)."""
    allowed = set(metric_names(proto))
    missing = sorted(set(GENERIC_METRICS) - set(metrics))
    if missing:
        return f"missing metrics {missing}"
    unknown = sorted(set(metrics) - allowed, key=str)
    if unknown:
        return f"unknown metrics {unknown}"
    for k in sorted(metrics):
        v = metrics[k]
        if v is None:
            if k in _NEVER_EMPTY:
                return f"{k} is empty"
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return f"{k} is not a number ({v!r})"
        if math.isnan(v):
            return f"{k} is NaN"
        if math.isinf(v) and not (v > 0 and k.startswith(_MAY_BE_INF)):
            return f"{k} = {v} (must be finite)"
        if v < 0:
            return f"{k} = {v} is negative"
        if k == "success" and v not in (0.0, 1.0):
            return f"success = {v} (must be 0 or 1)"
    return ""


def check_cached(out: str | os.PathLike, task: EpisodeTask) -> tuple[dict | None, str]:
    """(the cached result, '') if ``task``'s cache entry is usable; (None, why) if it is not
    ('' when there is simply none, or it recorded an error: errors are recomputed silently,
    they may have been transient)."""
    key = task.key()
    f = cache_dir(out) / f"{key}.json"
    try:
        raw = f.read_bytes()
    except FileNotFoundError:
        return None, ""
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or type(exc).__name__})"
    try:
        d = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        return None, "not UTF-8 text (binary or corrupted)"
    except json.JSONDecodeError as exc:
        return None, f"not valid JSON ({exc.msg} at line {exc.lineno})"
    except (ValueError, RecursionError) as exc:
        return None, f"not valid JSON ({type(exc).__name__})"
    if not isinstance(d, dict):
        return None, f"a JSON {type(d).__name__}, not an object"
    if "digest" not in d:
        return None, "no digest (written before cache entries carried one)"
    digest = d.pop("digest")
    try:
        expected = cache_digest(key, d)
    except (TypeError, ValueError) as exc:
        return None, f"content cannot be hashed ({type(exc).__name__})"
    if digest != expected:
        return None, "digest mismatch (the file was corrupted or edited, or belongs to another task)"
    if d.get("key") != key:
        return None, "written for another task"
    if d.get("status") == "error":
        return None, ""
    if d.get("status") != "ok":
        return None, f"unknown status {d.get('status')!r}"
    if not isinstance(d.get("task"), dict):
        return None, "no task"
    m = d.get("metrics")
    if not isinstance(m, dict):
        return None, "no metrics" if m is None else f"metrics are a {type(m).__name__}, not an object"
    m = {k: _unjson(v) for k, v in m.items()}
    why = impossible_metrics(PROTOCOLS[task.env_id], m)
    if why:
        return None, f"impossible metrics: {why}"
    if task.record and not isinstance(d.get("trace"), dict):
        return None, "no trace (needed for the plots)"
    why = "" if d.get("trajectory") is None and d.get("trajectory_error") else \
        _check_trajectory(out, key, d.get("trajectory"))
    if why:
        return None, why
    d["metrics"] = m
    return d, ""


def load_cached(out: str | os.PathLike, task: EpisodeTask) -> dict | None:
    """The usable cached result of ``task`` or None (see :func:`check_cached`)."""
    return check_cached(out, task)[0]


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def _unjson(v: Any) -> Any:
    if isinstance(v, str) and v in ("nan", "inf", "-inf"):
        return float(v)
    return v


def trajectory_ref(out: str | os.PathLike, key: str, traj: dict) -> dict:
    """Write an episode's trajectory (a worker's ``res["trajectory"]``, see
    :func:`eval.trajectories.as_dict`) to ``<out>/trajectories/<key>.npz`` atomically; the
    reference recorded in its cache entry: {"file": relative path, "sha256": of the file}."""
    path = trajectories.path_for(out, key)
    data = trajectories.to_bytes(trajectories.from_dict(traj))
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(path, data)
    return {"file": f"{trajectories.DIRNAME}/{path.name}", "sha256": hashlib.sha256(data).hexdigest()}


def _is_ref(tr: Any) -> bool:
    return isinstance(tr, dict) and set(tr) == {"file", "sha256"}


def store(out: str | os.PathLike, res: dict) -> None:
    """Write ``res`` to ``<out>/cache/<key>.json`` atomically, with its digest; its trajectory
    (if it carries one, as arrays) first, to ``<out>/trajectories/<key>.npz``, the JSON keeping
    the file's reference and hash, which then also replaces the arrays in ``res`` (so a run of
    thousands of episodes does not keep them all in memory)."""
    r = {k: v for k, v in res.items() if k not in ("wall_s", "digest")}
    tr = r.get("trajectory")
    if tr is not None and not _is_ref(tr):  # None: the episode's trajectory could not be made
        r["trajectory"] = trajectory_ref(out, res["key"], tr)
    r = _jsonable(r)
    r["digest"] = cache_digest(res["key"], r)
    atomic.write_json(cache_dir(out) / f"{res['key']}.json", r)
    if tr is not None:
        res["trajectory"] = r["trajectory"]


def _check_trajectory(out: str | os.PathLike, key: str, ref: Any) -> str:
    """Why an entry's trajectory reference is unusable ('' if the npz is there, unchanged)."""
    if ref is None:
        return "no trajectory reference (written before cache entries recorded trajectories)"
    if not _is_ref(ref) or not isinstance(ref["sha256"], str):
        return "a malformed trajectory reference"
    f = trajectories.path_for(out, key)
    if ref["file"] != f"{trajectories.DIRNAME}/{f.name}":
        return f"a trajectory reference to another file ({ref['file']!r})"
    try:
        h = trajectories.file_sha256(f)
    except FileNotFoundError:
        return f"its trajectory {f} is missing"
    except OSError as exc:
        return f"its trajectory {f} is unreadable ({exc.strerror or type(exc).__name__})"
    if h != ref["sha256"]:
        return f"its trajectory {f} differs from the recorded sha256 (corrupted or edited)"
    return ""
