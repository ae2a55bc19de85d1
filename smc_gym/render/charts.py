"""Strip charts: lines over the last ``WINDOW`` s, the attitude charts and the generic
tracking frame (see :mod:`smc_gym.render`)."""

from __future__ import annotations

import math

import numpy as np

from smc_gym.render.canvas import AXIS_COLORS, BLACK, DEG, GREY, LIGHT, OKABE_ITO, WINDOW, Canvas


def _nice_step(span: float) -> float:
    raw = span / 3.0
    p = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    for m in (1, 2, 2.5, 5, 10):
        if m * p >= raw:
            return m * p
    return 10 * p


def strip_chart(c: Canvas, box, t: np.ndarray, series, t_now: float, label: str, unit: str,
                readout: str = "", min_span: float = 1.0, time_labels: bool = True) -> None:
    """Lines over the last WINDOW s in ``box`` = (x0, y0, x1, y1).

    ``series``: (values, color, dashed) with values aligned with ``t``."""
    x0, y0, x1, y1 = box
    d = c.draw
    t1 = max(t_now, WINDOW)
    t0 = t1 - WINDOW
    i0 = int(np.searchsorted(t, t0, side="left")) if len(t) else 0
    i0 = max(i0 - 1, 0)
    tt = t[i0:]
    vals = [(np.asarray(v)[i0:], col, da) for v, col, da in series]
    lo = min((float(v.min()) for v, _, _ in vals if len(v)), default=-min_span / 2)
    hi = max((float(v.max()) for v, _, _ in vals if len(v)), default=min_span / 2)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = -min_span / 2, min_span / 2
    if hi - lo < min_span:
        mid = 0.5 * (hi + lo)
        lo, hi = mid - min_span / 2, mid + min_span / 2
    step = _nice_step(hi - lo)
    lo, hi = math.floor(lo / step) * step, math.ceil(hi / step) * step
    if hi - lo > 4.5 * step:  # keep at most 5 grid lines
        step *= 2
        lo, hi = math.floor(lo / step) * step, math.ceil(hi / step) * step
    py0, py1 = y0 + 16, y1  # plot area under the label row
    px0, px1 = x0 + 40, x1

    def sx(v):
        return px0 + (v - t0) / (t1 - t0) * (px1 - px0)

    def sy(v):
        return py1 - (v - lo) / (hi - lo) * (py1 - py0)

    c.text((x0, y0 + 6), label, 12, anchor="lm", bold=True)
    if isinstance(readout, str):
        readout = [(readout, BLACK)] if readout else []
    xr = x1
    for txt, col in reversed(readout):  # right-aligned, one colour per part
        c.text((xr, y0 + 6), txt, 11, fill=col, anchor="rm", bold=col is not BLACK)
        xr -= c.textlength(txt, 11, col is not BLACK) + 6
    d.rectangle((px0, py0, px1, py1), fill=(250, 250, 250), outline=LIGHT)
    v = lo
    decimals = 0 if step >= 1 else (1 if step >= 0.1 else 2)
    while v <= hi + 1e-9 * step:
        y = sy(v)
        d.line((px0, y, px1, y), fill=LIGHT if abs(v) > 1e-12 else (190, 190, 190))
        c.text((px0 - 4, y), f"{v:.{decimals}f}", 10, fill=GREY, anchor="rm")
        v += step
    if unit:
        c.text((x0, py1), unit, 10, fill=GREY, anchor="ls")
    if time_labels:
        c.text((px0, py1 + 3), f"{t0:.0f} s", 10, fill=GREY, anchor="lt")
        c.text((px1, py1 + 3), f"{t1:.1f} s", 10, fill=GREY, anchor="rt")
    if len(tt) >= 2:
        stride = max(1, len(tt) // int(2 * (px1 - px0)))
        idx = np.arange(0, len(tt), stride)
        if idx[-1] != len(tt) - 1:
            idx = np.append(idx, len(tt) - 1)
        xs = sx(tt[idx])
        for vv, col, da in vals:
            ys = np.clip(sy(vv[idx]), py0, py1)
            pts = np.column_stack((xs, ys))
            if da:
                c.dashed(pts, fill=col, width=2, dash=6, gap=4)
            else:
                c.line(pts, fill=col, width=2)


def attitude_charts(c: Canvas, hist, idx: tuple[int, ...], names, t_now: float, box, key: str = "att") -> None:
    """Roll/pitch/yaw (deg) actual vs reference from a base-env history (t, x, ref, u)."""
    n = len(idx)
    a = c.series(key, hist, lambda h: [h[0], *(h[1][i] for i in idx), *h[2][:n]], 1 + 2 * n)
    t = a[:, 0]
    x0, y0, x1, y1 = box
    h = (y1 - y0) / n
    for j in range(n):
        act, ref = a[:, 1 + j] * DEG, a[:, 1 + n + j] * DEG
        cur = f"{act[-1]:+.2f}° (ref {ref[-1]:+.2f}°)" if len(act) else ""
        strip_chart(c, (x0, y0 + j * h, x1, y0 + (j + 1) * h - 18), t, [(act, AXIS_COLORS[j % 3], False), (ref, BLACK, True)],
                    t_now, names[j], "deg", cur, time_labels=(j == n - 1))


def draw_tracking(c: Canvas, *, env_id: str, scenario: str | None, t: float, hist, idx, names) -> None:
    """Generic frame: each tracked state against its reference over time (units as given)."""
    c.title(env_id, scenario, t)
    n = len(idx)
    a = c.series("trk", hist, lambda h: [h[0], *(h[1][i] for i in idx), *h[2][:n]], 1 + 2 * n)
    w, h = c.size
    hh = (h - 40) / max(n, 1)
    for j in range(n):
        strip_chart(c, (12, 34 + j * hh, w - 12, 34 + (j + 1) * hh - 18), a[:, 0],
                    [(a[:, 1 + j], OKABE_ITO[j % 7], False), (a[:, 1 + n + j], BLACK, True)], t, names[j], "", "",
                    min_span=1e-6, time_labels=(j == n - 1))
