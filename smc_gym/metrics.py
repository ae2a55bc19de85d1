"""Pure metrics over a sampled trajectory (numpy arrays in, floats or per-channel arrays out).

Conventions: ``e`` has shape (K,) or (K, c) (channels in columns), sampled every ``dt`` s;
integrals are rectangle sums ``dt * sum(...)``; a control sequence ``u`` has shape (K,) or
(K, m). Per-channel metrics return one value per channel (an array) for 2-D input.
"""

from __future__ import annotations

import numpy as np


def _a(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def ise(e, dt: float):
    """Integral of squared error, dt * sum e^2 (unit of e squared times s)."""
    return dt * np.sum(_a(e) ** 2, axis=0)


def iae(e, dt: float):
    """Integral of absolute error, dt * sum |e|."""
    return dt * np.sum(np.abs(_a(e)), axis=0)


def itae(t, e, dt: float):
    """Integral of time-weighted absolute error, dt * sum t |e|."""
    e = _a(e)
    t = _a(t).reshape((-1,) + (1,) * (e.ndim - 1))
    return dt * np.sum(t * np.abs(e), axis=0)


def mean_square(e):
    """Mean of e^2 over the samples (e.g. the hover paper's MQE)."""
    return np.mean(_a(e) ** 2, axis=0)


def rms(e, t=None, t_from: float | None = None, t_to: float | None = None):
    """Root mean square of e over the samples with t_from <= t < t_to (all when None)."""
    e = _a(e)
    if t is not None:
        t = _a(t)
        m = np.ones(t.shape, bool)
        if t_from is not None:
            m &= t >= t_from - 1e-12
        if t_to is not None:
            m &= t < t_to - 1e-12
        e = e[m]
    if e.shape[0] == 0:
        return np.full(e.shape[1:], np.nan) if e.ndim > 1 else float("nan")
    return np.sqrt(np.mean(e**2, axis=0))


def settling_time(t, e, tol: float):
    """t of the first sample after the last sample with |e| > tol (0 if there is none).

    For 2-D e the test is per channel. Never settling within the record gives ``inf``... only
    when the last sample itself is outside the band.
    """
    t, e = _a(t), np.abs(_a(e))
    out = []
    cols = e.reshape(e.shape[0], -1)
    for c in range(cols.shape[1]):
        idx = np.flatnonzero(cols[:, c] > tol)
        if idx.size == 0:
            out.append(0.0)
        elif idx[-1] + 1 >= t.shape[0]:
            out.append(float("inf"))
        else:
            out.append(float(t[idx[-1] + 1]))
    return out[0] if e.ndim == 1 else np.array(out)


def overshoot(y, target):
    """Percent overshoot max(0, max(y / target) - 1) * 100, per channel; 0 where target == 0."""
    y, target = _a(y), _a(target)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(target != 0, y / np.where(target == 0, 1.0, target), 0.0)
    return np.maximum(0.0, np.max(ratio, axis=0) - 1.0) * 100.0 * (np.any(target != 0, axis=0))


def control_energy(u, dt: float):
    """dt * sum u^2 (N^2 s, (N m)^2 s, ...), per channel."""
    return dt * np.sum(_a(u) ** 2, axis=0)


def peak(u):
    """max |u| per channel."""
    return np.max(np.abs(_a(u)), axis=0)


def total_variation(u):
    """sum_(k>=1) |u_k - u_(k-1)| per channel (the first sample is not compared with zero)."""
    return np.sum(np.abs(np.diff(_a(u), axis=0)), axis=0)


def chattering_index(u, duration: float):
    """CI = sum_(k>=1) |u_k - u_(k-1)| / T, per channel (unit of u per s)."""
    return total_variation(u) / float(duration)


def time_in_saturation(u, limit, dt: float, rtol: float = 1e-9):
    """Time (s) during which |u| is at its limit (within rtol), per channel."""
    u, limit = np.abs(_a(u)), _a(limit)
    return dt * np.sum(u >= limit * (1.0 - rtol), axis=0)
