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

    For 2-D e the test is per channel. If the last sample is still outside the band the
    response has not settled within the record: ``inf``.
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


def overshoot(y, target, y0=None):
    """Percent overshoot of a step response, per channel (NaN where there is no step).

    ``max(0, max_k (y_k - target) sign(target - y0)) / |target - y0| * 100`` with ``y0`` the
    initial value (``y[0]`` by default). From y0 = 0 this is the usual
    ``max(0, max(y / target) - 1) * 100`` (docs/qtr.md#metrics-and-logs); unlike that form it also
    measures regulation to 0 from a non-zero start (how far the response crosses zero).
    """
    y = _a(y)
    target = np.broadcast_to(_a(target), y.shape[1:]) if y.ndim > 1 else _a(target)
    start = y[0] if y0 is None else np.broadcast_to(_a(y0), target.shape)
    span = target - start
    with np.errstate(divide="ignore", invalid="ignore"):
        past = np.max((y - target) * np.sign(span), axis=0)
        out = np.maximum(0.0, past) / np.abs(span) * 100.0
    out = np.where(np.abs(span) > 1e-12, out, np.nan)
    return float(out) if np.ndim(out) == 0 else out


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
