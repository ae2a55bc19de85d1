"""The USV formation frame: the north-east plane view and the formation-error charts (see
:mod:`smc_gym.render`)."""

from __future__ import annotations

import math

import numpy as np

from smc_gym.render.canvas import (
    BLACK,
    BLUE,
    GREEN,
    GREY,
    LIGHT,
    ORANGE,
    PURPLE,
    SKY,
    TRAIL,
    VERMILLION,
    YELLOW,
    Canvas,
    _lighten,
)
from smc_gym.render.charts import _nice_step, strip_chart

HULL = np.array([[0.5, 0.0], [0.25, 0.2], [-0.5, 0.2], [-0.5, -0.2], [0.25, -0.2]])  # x fwd, y stbd (per length)


def _hull(x: float, y: float, psi: float, length: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    hx, hy = HULL[:, 0] * length, HULL[:, 1] * length
    return np.column_stack((x + c * hx - s * hy, y + s * hx + c * hy))  # (north, east)


def draw_usv(c: Canvas, *, env_id: str, scenario: str | None, t: float, positions, leader, offsets, hist,
             names) -> None:
    """North-up plane view: leader (black hull), followers (Okabe-Ito hulls), desired slots
    (eta_L + E_iL, hollow hulls), trails of the last TRAIL s; distance to the slot over time."""
    w, h = c.size
    d = c.draw
    c.title(env_id, scenario, t)
    n = len(positions)
    cols = [BLUE, VERMILLION, GREEN, ORANGE, SKY, PURPLE, YELLOW][: max(n, 1)]
    cols = [cols[i % len(cols)] for i in range(n)]
    a = c.series("usv", hist, lambda e: [e[0], *e[2][:3], *(v for p in e[1] for v in p[:3])], 4 + 3 * n)
    slots = [(leader[0] + o[0], leader[1] + o[1], leader[2] + o[2]) for o in offsets]
    pts = np.array([leader[:2]] + [p[:2] for p in positions] + [s[:2] for s in slots])
    centre = pts.mean(axis=0)
    need = float(np.abs(pts - centre).max()) * 1.25 + 3.0
    half = max(need, c.cache.get("usv_half", 0.0) if c.cache.get("usv_src") is hist else 0.0)
    half = 5.0 * math.ceil(half / 5.0)  # quantised, never shrinking within an episode: no zoom jitter
    c.cache["usv_half"], c.cache["usv_src"] = half, hist
    box = (8, 34, 384, h - 40)  # plane view area (px)
    bw, bh = box[2] - box[0], box[3] - box[1]
    scale = min(bw, bh) / (2 * half)
    ox, oy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2

    def to_px(ne: np.ndarray) -> np.ndarray:
        ne = np.atleast_2d(ne)
        return np.column_stack((ox + (ne[:, 1] - centre[1]) * scale, oy - (ne[:, 0] - centre[0]) * scale))

    d.rectangle(box, fill=(244, 249, 252), outline=LIGHT)
    step = _nice_step(2 * half)
    for k in range(math.floor((centre[1] - half * bw / bh) / step), math.ceil((centre[1] + half * bw / bh) / step) + 1):
        px = ox + (k * step - centre[1]) * scale
        if box[0] < px < box[2]:
            d.line((px, box[1], px, box[3]), fill=(222, 232, 240))
            c.text((px, box[3] + 3), f"{k * step:g}", 10, fill=GREY, anchor="mt")
    for k in range(math.floor((centre[0] - half) / step), math.ceil((centre[0] + half) / step) + 1):
        py = oy - (k * step - centre[0]) * scale
        if box[1] < py < box[3]:
            d.line((box[0], py, box[2], py), fill=(222, 232, 240))
            c.text((box[0] + 3, py - 2), f"{k * step:g}", 10, fill=GREY, anchor="lb")
    c.text((box[2] - 4, box[3] - 4), "east y [m] →", 10, fill=GREY, anchor="rb")
    c.text((box[2] - 4, box[1] + 3), "↑ north x [m]", 10, fill=GREY, anchor="rt")
    # trails
    tt = a[:, 0]
    i0 = max(int(np.searchsorted(tt, t - TRAIL)) - 1, 0)
    sub = a[i0:]
    stride = max(1, len(sub) // 300)
    sub = sub[::stride]
    if len(sub) >= 2:
        c.dashed(to_px(sub[:, 1:3]), fill=(80, 80, 80), width=1, dash=5, gap=4)
        for i in range(n):
            c.line(to_px(sub[:, 4 + 3 * i: 6 + 3 * i]), fill=_lighten(cols[i], 0.35), width=2)
    length = max(2.0, 22.0 / scale)  # hull glyph length (m): at least 22 px
    for i, s in enumerate(slots):
        c.polygon(to_px(_hull(s[0], s[1], s[2], length)), fill=None, outline=cols[i], width=1)
        c.dashed(to_px(np.array([positions[i][:2], s[:2]])), fill=cols[i], width=1, dash=3, gap=3)
    c.polygon(to_px(_hull(leader[0], leader[1], leader[2], length * 1.1)), fill=(40, 40, 40), outline=BLACK)
    lp = to_px(np.array(leader[:2]))[0]
    c.text((lp[0] + 12, lp[1] - 12), "L", 11, anchor="lm", bold=True)
    for i, p in enumerate(positions):
        c.polygon(to_px(_hull(p[0], p[1], p[2], length)), fill=cols[i], outline=BLACK)
    # legend
    items = [("leader", (40, 40, 40), False)] + [(names[i], cols[i], False) for i in range(min(n, 3))]
    c.legend(12, h - 12, items)
    lx = 250
    c.polygon(np.array([[lx, h - 12]]) + _hull(0, 0, math.pi / 2, 18)[:, ::-1] * [1, -1], fill=None, outline=BLACK)
    c.text((lx + 14, h - 12), "desired slot", 11, anchor="lm")
    # distance to the slot over time
    dist = []
    for i, o in enumerate(offsets):
        dn = a[:, 4 + 3 * i] - (a[:, 1] + o[0])
        de = a[:, 5 + 3 * i] - (a[:, 2] + o[1])
        dist.append((np.hypot(dn, de), cols[i], False))
    cur = [(f"{v[0][-1]:.2f} m", v[1]) for v in dist] if len(a) else []
    strip_chart(c, (400, 34, w - 10, 200), tt, dist, t, "distance to slot", "m", cur, min_span=1.0)
    herr = []
    for i, o in enumerate(offsets):
        e = a[:, 6 + 3 * i] - (a[:, 3] + o[2])
        herr.append((np.degrees(np.arctan2(np.sin(e), np.cos(e))), cols[i], False))
    cur = [(f"{v[0][-1]:+.1f}°", v[1]) for v in herr] if len(a) else []
    strip_chart(c, (400, 226, w - 10, h - 20), tt, herr, t, "heading error", "deg", cur, min_span=2.0)
