"""Per-episode trajectories for the web page: ``<out>/trajectories/<task key>.npz``.

One file per episode that completed, named by its :meth:`eval.episodes.EpisodeTask.key`:
``smc-eval leaderboard`` records it from the very episode the table scores
(:func:`eval.episodes.episode_trajectory` in the worker, which returns it in its result as
:func:`as_dict`), and the driver writes it (:func:`eval.cache.store`: ``np.savez_compressed``,
written atomically, its sha256 recorded in the episode's cache entry under the entry's digest,
so ``--resume`` recomputes an episode whose file is missing or changed). Read with
``np.load(allow_pickle=False)`` (plain arrays only: no pickled objects, so a results folder from
elsewhere can be opened safely). Every series is decimated to at most ``points`` samples
(default :data:`POINTS`) on ONE time grid.

What the leaderboard records per env (``disturbance`` is the env's ``info["disturbance"]``):

* cart-pole: error ``theta [rad]``; control ``u [N]``; disturbance ``D``, ``Delta_f``,
  ``Delta_g u``, ``d`` [rad/s^2] (the lumped term and its parts);
* QTR: error ``phi, theta, psi [deg]``; control ``L, M, N [N m]``; disturbance
  ``sigma_roll/pitch/yaw [rad/s^2]`` (the composite disturbance) and ``tau_d_* [N m]``;
* hover: error ``phi, theta, psi [deg]``; control ``V1..V4 [V]``; disturbance
  ``Gamma_ext_roll/pitch/yaw [N m]`` and ``tau_mass_x/y/z [N m]`` (the added mass);
* USV: error ``z<i>_x, z<i>_y [m], z<i>_psi [rad]`` per follower; control ``tau_u<i>, tau_v<i>
  [N], tau_r<i> [N m]``; disturbance ``tau_w_*<i>`` and ``Deltad_*<i>`` per follower; ``xy``
  (leader, follower 1, follower 2) positions (x, y) [m] and ``xy_ref`` (the leader, then each
  follower's slot eta_L + E_iL).

Keys (``N`` samples, ``ne`` error channels, ``nu`` control channels, ``nd`` disturbance channels):

=================== ============ ===============================================================
``t``               (N,)         time [s]
``error``           (N, ne)      tracking error e = y - r in the protocol's unit (the USV: the
                                 followers' formation errors z_i, components x, y, psi)
``control``         (N, nu)      physical control applied from t_k on (zero-order hold; the
                                 episode's K actions are extended by the last one to t_K)
``disturbance``     (N, nd)      the disturbance acting on the plant (nd may be 0)
``error_labels``    (ne,)        str, e.g. ``"theta [rad]"`` (name and unit)
``control_labels``  (nu,)        str
``disturbance_labels`` (nd,)     str
``terminated``      ()           bool: the episode ended before its horizon (a fall / divergence)
``meta``            ()           str: JSON of {"env_id", "suite", "suite_version", "scenario",
                                 "scenario_version", "entry", "seed", "key", "commit"}
``xy``              (N, nv, 2)   optional (the USV): planar positions [m] of the vessels
``xy_labels``       (nv,)        optional: vessel names, the leader first (``"leader"``)
``xy_ref``          (N, nv, 2)   optional: desired positions of the vessels (the formation)
=================== ============ ===============================================================

Decimation keeps the first and the last sample and an evenly strided subset in between
(indices ``round(linspace(0, n-1, points))``): enough for the plots, small enough to embed a
few hundred of them in one page. A chattering control is aliased by it; its chattering index
(the leaderboard metric) is computed on the full signal.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from smc_gym import atomic

POINTS = 400  # samples kept per episode
DIRNAME = "trajectories"
REQUIRED = ("t", "error", "control", "disturbance")


@dataclass
class Trajectory:
    """One decimated episode (see the module docstring for the meaning of each field)."""

    t: np.ndarray
    error: np.ndarray
    control: np.ndarray
    disturbance: np.ndarray
    error_labels: list[str] = field(default_factory=list)
    control_labels: list[str] = field(default_factory=list)
    disturbance_labels: list[str] = field(default_factory=list)
    terminated: bool = False
    meta: dict[str, Any] = field(default_factory=dict)
    xy: np.ndarray | None = None
    xy_labels: list[str] = field(default_factory=list)
    xy_ref: np.ndarray | None = None


def path_for(out_dir: str | os.PathLike, key: str) -> Path:
    """``<out>/trajectories/<key>.npz``; ``key`` must be a task key (hex), never a path."""
    if not key or not all(c in "0123456789abcdef" for c in key):
        raise ValueError(f"a trajectory is named by its task key (lowercase hex), got {key!r}")
    return Path(out_dir) / DIRNAME / f"{key}.npz"


def decimation_index(n: int, points: int = POINTS) -> np.ndarray:
    """Indices kept of ``n`` samples: all if ``n <= points``, else ``points`` evenly spread
    ones including the first and the last."""
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    if points < 2:
        raise ValueError(f"points must be >= 2, got {points}")
    if n <= points:
        return np.arange(n, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n - 1, points)).astype(np.int64))


def _as2d(a: Any, n: int, name: str) -> np.ndarray:
    a = np.asarray(a if a is not None else np.zeros((n, 0)), dtype=np.float64)
    if a.ndim == 1:
        a = a.reshape(-1, 1) if a.size else np.zeros((n, 0))
    a = a.reshape(a.shape[0], -1)
    if a.shape[0] == n - 1 and n >= 1:  # K actions for K+1 instants: hold the last one
        a = np.vstack([a, a[-1:]]) if a.shape[0] else np.zeros((n, a.shape[1]))
    if a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} rows, t has {n}")
    return a


def make(t, error, control, disturbance=None, *, points: int = POINTS, error_labels=(), control_labels=(),
         disturbance_labels=(), terminated: bool = False, meta: dict | None = None, xy=None, xy_labels=(),
         xy_ref=None) -> Trajectory:
    """A decimated :class:`Trajectory` from full-resolution arrays (``control`` and
    ``disturbance`` may have one row fewer than ``t``: the K actions of K+1 instants)."""
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    n = t.size
    e, u, d = _as2d(error, n, "error"), _as2d(control, n, "control"), _as2d(disturbance, n, "disturbance")
    idx = decimation_index(n, points)
    P = None
    Pr = None
    if xy is not None:
        P = np.asarray(xy, dtype=np.float64)
        if P.ndim != 3 or P.shape[0] != n or P.shape[2] != 2:
            raise ValueError(f"xy must be (N, n_vessels, 2) with N = {n}, got {P.shape}")
        P = P[idx]
        if xy_ref is not None:
            Pr = np.asarray(xy_ref, dtype=np.float64)
            if Pr.shape[0] != n or Pr.shape[1:] != (P.shape[1], 2):
                raise ValueError(f"xy_ref must be shaped like xy, got {Pr.shape}")
            Pr = Pr[idx]
    return Trajectory(t=t[idx], error=e[idx], control=u[idx], disturbance=d[idx],
                      error_labels=[str(s) for s in error_labels], control_labels=[str(s) for s in control_labels],
                      disturbance_labels=[str(s) for s in disturbance_labels], terminated=bool(terminated),
                      meta=dict(meta or {}), xy=P, xy_labels=[str(s) for s in xy_labels], xy_ref=Pr)


def _labels(labels: list[str], n: int, default: str) -> np.ndarray:
    labels = list(labels) + [f"{default}{i + 1}" for i in range(len(labels), n)]
    return np.asarray(labels[:n], dtype=str) if n else np.zeros(0, dtype="<U1")


def to_bytes(tr: Trajectory) -> bytes:
    """The ``.npz`` file of ``tr`` (``np.savez_compressed``; plain arrays, no pickles)."""
    arrays: dict[str, np.ndarray] = {
        "t": np.asarray(tr.t, dtype=np.float64),
        "error": np.asarray(tr.error, dtype=np.float64),
        "control": np.asarray(tr.control, dtype=np.float64),
        "disturbance": np.asarray(tr.disturbance, dtype=np.float64),
        "error_labels": _labels(tr.error_labels, np.shape(tr.error)[1], "e"),
        "control_labels": _labels(tr.control_labels, np.shape(tr.control)[1], "u"),
        "disturbance_labels": _labels(tr.disturbance_labels, np.shape(tr.disturbance)[1], "d"),
        "terminated": np.asarray(bool(tr.terminated)),
        "meta": np.asarray(json.dumps(tr.meta, sort_keys=True, default=str)),
    }
    if tr.xy is not None:
        arrays["xy"] = np.asarray(tr.xy, dtype=np.float64)
        arrays["xy_labels"] = _labels(tr.xy_labels, arrays["xy"].shape[1], "vessel ")
        if tr.xy_ref is not None:
            arrays["xy_ref"] = np.asarray(tr.xy_ref, dtype=np.float64)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def save(path: str | os.PathLike, tr: Trajectory) -> Path:
    """Write ``tr`` to ``path`` atomically (:func:`smc_gym.atomic.write_bytes`: a temporary file
    in the same folder, fsync, then a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(path, to_bytes(tr))
    return path


def load(path: str | os.PathLike) -> Trajectory:
    """Read a file written by :func:`save` (``allow_pickle=False``); ValueError if it lacks a key."""
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in REQUIRED if k not in z.files]
        if missing:
            raise ValueError(f"{path}: not a trajectory file (missing {missing})")
        t = np.asarray(z["t"], dtype=np.float64)
        n = t.size

        def arr(k: str) -> np.ndarray:
            a = np.asarray(z[k], dtype=np.float64)
            return a.reshape(n, -1) if a.size else np.zeros((n, 0))

        def strs(k: str) -> list[str]:
            return [str(s) for s in z[k].tolist()] if k in z.files else []

        meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
        return Trajectory(
            t=t, error=arr("error"), control=arr("control"), disturbance=arr("disturbance"),
            error_labels=strs("error_labels"), control_labels=strs("control_labels"),
            disturbance_labels=strs("disturbance_labels"),
            terminated=bool(z["terminated"]) if "terminated" in z.files else False, meta=meta,
            xy=np.asarray(z["xy"], dtype=np.float64) if "xy" in z.files else None, xy_labels=strs("xy_labels"),
            xy_ref=np.asarray(z["xy_ref"], dtype=np.float64) if "xy_ref" in z.files else None,
        )


def as_dict(tr: Trajectory) -> dict[str, Any]:
    """``tr`` as a plain dict (small numpy arrays, lists, a bool, a dict): what a worker returns
    in its result, pickled to the driver (also by Ray) that writes the file."""
    return {f.name: getattr(tr, f.name) for f in fields(Trajectory)}


def from_dict(d: dict[str, Any]) -> Trajectory:
    """The inverse of :func:`as_dict` (lists accepted for the arrays)."""
    kw = {f.name: d[f.name] for f in fields(Trajectory) if f.name in d}
    for k in ("t", "error", "control", "disturbance"):
        kw[k] = np.asarray(kw[k], dtype=np.float64)
    for k in ("xy", "xy_ref"):
        if kw.get(k) is not None:
            kw[k] = np.asarray(kw[k], dtype=np.float64)
    return Trajectory(**kw)


def file_sha256(path: str | os.PathLike) -> str:
    """sha256 (hex) of a file's bytes (the cache entry of an episode records its npz's)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_for_task(out_dir: str | os.PathLike, key: str, tr: Trajectory) -> Path:
    return save(path_for(out_dir, key), tr)


def load_for_task(out_dir: str | os.PathLike, key: str) -> Trajectory | None:
    """The trajectory of task ``key`` in ``out_dir``, or None when there is none."""
    p = path_for(out_dir, key)
    return load(p) if p.is_file() else None
