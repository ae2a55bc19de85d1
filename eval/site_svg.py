"""Small hand-written SVG line charts for the leaderboard page (:mod:`eval.site`).

No dependency beyond numpy: each chart is one ``<svg>`` string with a ``viewBox`` (it scales
with the page), axis ticks, axis labels with units, optional log y axis, overlaid series
(each a colour AND a dash pattern, so the lines stay apart without colour vision), optional
min/max envelope bands (for chattering controls, drawn under the lines so they do not bury
them) and ``x`` markers (falls / early terminations).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field

import numpy as np

# Okabe & Ito (2008) colour-blind-safe palette (yellow left out: too light on white)
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999999")
DASHES = ("", "7 3", "2 2.5", "9 3 2 3", "4 4", "1 3")

W, H = 420, 230  # viewBox of a time-series panel
ML, MR, MT, MB = 64, 12, 26, 42  # margins: room for tick labels and axis labels


@dataclass
class Series:
    label: str
    x: np.ndarray
    y: np.ndarray
    color: str = PALETTE[0]
    dash: str = ""
    band: bool = False  # draw as a min/max envelope (chattering signal)
    kind: str = ""  # entry kind, for the page's filter (data-kind)
    entry: str = ""
    width: float = 1.6
    marker_end: bool = False  # an x at the last point (the episode ended early)


@dataclass
class Panel:
    title: str
    xlabel: str
    ylabel: str
    series: list[Series] = field(default_factory=list)
    log: bool = False
    note: str = ""  # one short line under the title
    equal_aspect: bool = False  # x-y paths (same scale on both axes)
    width: int = W
    height: int = H


def _e(s: str) -> str:
    return html.escape(str(s), quote=True)


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """About ``n`` round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return []
    if hi <= lo:
        return [lo]
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    start = math.ceil(lo / step - 1e-9) * step
    out = []
    v = start
    while v <= hi + step * 1e-9 and len(out) < 50:
        out.append(0.0 if abs(v) < step * 1e-9 else v)
        v += step
    return out


def sci_parts(x: float, digits: int, large: float) -> tuple[str, int] | None:
    """``(mantissa, exponent)`` of ``x`` with ``digits`` significant digits when it is at least
    ``large`` or below 1e-3 in magnitude (written in powers of ten), else None (0 is never)."""
    a = abs(x)
    if x == 0 or 1e-3 <= a < large:
        return None
    m, ex = f"{x:.{digits - 1}e}".split("e")
    return m, int(ex)


def fmt_tick(v: float, step: float | None = None) -> str:
    if v == 0:
        return "0"
    sp = sci_parts(v, 1, 1e4)
    if sp is not None:
        return f"{sp[0]}e{sp[1]}"
    if step is not None and step < 1:
        d = min(6, max(0, -math.floor(math.log10(step) + 1e-9)))
        return f"{v:.{d}f}"
    return f"{v:.6g}"


def _log_ticks(lo: float, hi: float) -> list[float]:
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    step = max(1, math.ceil((b - a) / 6))
    return [10.0 ** k for k in range(a, b + 1, step) if lo * (1 - 1e-9) <= 10.0 ** k <= hi * (1 + 1e-9)]


def _envelope(x: np.ndarray, y: np.ndarray, bins: int = 120) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = x.size
    if n <= 2:
        return x, y, y
    edges = np.linspace(0, n, min(bins, n) + 1).astype(int)
    xs, lo, hi = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        if b > a:
            seg = y[a:b]
            xs.append(0.5 * (x[a] + x[b - 1]))
            lo.append(np.nanmin(seg))
            hi.append(np.nanmax(seg))
    return np.asarray(xs), np.asarray(lo), np.asarray(hi)


def _finite(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return a[np.isfinite(a)]


def render(p: Panel, uid: str = "") -> str:
    """The panel as an ``<svg>`` element string (``role="img"`` with a text alternative)."""
    w, h = p.width, p.height
    x0, x1, y0, y1 = ML, w - MR, MT, h - MB
    xs = [_finite(s.x) for s in p.series]
    ys = [_finite(s.y) for s in p.series]
    if p.log:
        ys = [v[v > 0] for v in ys]
    allx = np.concatenate(xs) if xs else np.zeros(0)
    ally = np.concatenate(ys) if ys else np.zeros(0)
    desc = f"{p.title}: {p.ylabel} against {p.xlabel}; " + ", ".join(s.label for s in p.series)
    head = (f'<svg class="plot" viewBox="0 0 {w} {h}" role="img" aria-label="{_e(desc)}" '
            f'xmlns="http://www.w3.org/2000/svg"><title>{_e(desc)}</title>')
    title = f'<text class="ptitle" x="{x0}" y="16">{_e(p.title)}</text>'
    if p.note:
        title += f'<text class="pnote" x="{x1}" y="16" text-anchor="end">{_e(p.note)}</text>'
    if allx.size == 0 or ally.size == 0:
        return (head + title + f'<text class="pnote" x="{w / 2}" y="{h / 2}" text-anchor="middle">no data</text></svg>')
    xa, xb = float(allx.min()), float(allx.max())
    if p.log:
        yb = float(ally.max())
        ya = max(float(ally.min()), yb * 1e-5)  # at most 5 decades: zero crossings do not dive forever
        if yb <= ya:
            ya, yb = ya / 10, yb * 10
        la, lb = math.log10(ya), math.log10(yb)
        la, lb = la - 0.03 * (lb - la), lb + 0.03 * (lb - la)
        ya, yb = 10 ** la, 10 ** lb
    else:
        ya, yb = float(ally.min()), float(ally.max())
        if yb - ya < 1e-12 * max(1.0, abs(ya)):
            ya, yb = ya - 1.0 if ya == 0 else ya - 0.1 * abs(ya), yb + 1.0 if yb == 0 else yb + 0.1 * abs(yb)
        pad = 0.05 * (yb - ya)
        ya, yb = ya - pad, yb + pad
    if xb <= xa:
        xb = xa + 1.0
    if p.equal_aspect:  # same metres per pixel on both axes
        sx = (xb - xa) / (x1 - x0)
        sy = (yb - ya) / (y1 - y0)
        s = max(sx, sy)
        cx, cy = 0.5 * (xa + xb), 0.5 * (ya + yb)
        xa, xb = cx - s * (x1 - x0) / 2, cx + s * (x1 - x0) / 2
        ya, yb = cy - s * (y1 - y0) / 2, cy + s * (y1 - y0) / 2

    def X(v):
        return x0 + (np.asarray(v, dtype=np.float64) - xa) / (xb - xa) * (x1 - x0)

    def Y(v):
        v = np.asarray(v, dtype=np.float64)
        if p.log:
            v = np.log10(np.clip(v, ya, None))
            return y1 - (v - math.log10(ya)) / (math.log10(yb) - math.log10(ya)) * (y1 - y0)
        return y1 - (v - ya) / (yb - ya) * (y1 - y0)

    parts = [head, title]
    clip = f"c{uid}"
    parts.append(f'<defs><clipPath id="{clip}"><rect x="{x0}" y="{y0}" width="{x1 - x0}" height="{y1 - y0}"/></clipPath></defs>')
    parts.append(f'<rect class="frame" x="{x0}" y="{y0}" width="{x1 - x0}" height="{y1 - y0}"/>')
    # grid and ticks
    xt = nice_ticks(xa, xb, 6)
    xstep = xt[1] - xt[0] if len(xt) > 1 else None
    for v in xt:
        px = float(X(v))
        parts.append(f'<line class="grid" x1="{px:.1f}" y1="{y0}" x2="{px:.1f}" y2="{y1}"/>')
        parts.append(f'<text class="tick" x="{px:.1f}" y="{y1 + 15}" text-anchor="middle">{_e(fmt_tick(v, xstep))}</text>')
    if p.log:
        yt = _log_ticks(ya, yb)
        ystep = None
    else:
        yt = nice_ticks(ya, yb, 5)
        ystep = yt[1] - yt[0] if len(yt) > 1 else None
    for v in yt:
        py = float(Y(v))
        parts.append(f'<line class="grid" x1="{x0}" y1="{py:.1f}" x2="{x1}" y2="{py:.1f}"/>')
        lab = fmt_tick(v, ystep) if not p.log else (f"1e{round(math.log10(v))}" if not 1e-3 <= v < 1e4 else f"{v:g}")
        parts.append(f'<text class="tick" x="{x0 - 5}" y="{py + 4:.1f}" text-anchor="end">{_e(lab)}</text>')
    if not p.log and ya < 0 < yb:
        parts.append(f'<line class="zero" x1="{x0}" y1="{float(Y(0)):.1f}" x2="{x1}" y2="{float(Y(0)):.1f}"/>')
    parts.append(f'<text class="alabel" x="{(x0 + x1) / 2}" y="{h - 6}" text-anchor="middle">{_e(p.xlabel)}</text>')
    parts.append(f'<text class="alabel" transform="translate(15 {(y0 + y1) / 2}) rotate(-90)" text-anchor="middle">'
                 f'{_e(p.ylabel)}</text>')
    # data: bands first (under), then lines, then markers
    body = [f'<g clip-path="url(#{clip})">']
    order = sorted(range(len(p.series)), key=lambda i: not p.series[i].band)
    marks = []
    for i in order:
        s = p.series[i]
        x = np.asarray(s.x, dtype=np.float64)
        y = np.asarray(s.y, dtype=np.float64)
        ok = np.isfinite(x) & np.isfinite(y)
        if p.log:
            ok &= y > 0
        x, y = x[ok], y[ok]
        if x.size == 0:
            continue
        attrs = f'data-entry="{_e(s.entry)}" data-kind="{_e(s.kind)}"'
        if s.band:
            bx, lo, hi = _envelope(x, y)
            pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X(bx), Y(hi)))
            pts += " " + " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X(bx[::-1]), Y(lo[::-1])))
            body.append(f'<polygon class="band series" {attrs} points="{pts}" fill="{s.color}" fill-opacity="0.22" '
                        f'stroke="{s.color}" stroke-width="0.8" stroke-opacity="0.7"><title>{_e(s.label)}</title></polygon>')
        else:
            pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X(x), Y(y)))
            dash = f' stroke-dasharray="{s.dash}"' if s.dash else ""
            body.append(f'<polyline class="line series" {attrs} points="{pts}" fill="none" stroke="{s.color}" '
                        f'stroke-width="{s.width}"{dash} stroke-linejoin="round"><title>{_e(s.label)}</title></polyline>')
        if s.marker_end:
            mx, my = float(X(x[-1])), float(Y(y[-1]))
            marks.append(f'<path class="fall series" {attrs} d="M{mx - 5:.1f},{my - 5:.1f}L{mx + 5:.1f},{my + 5:.1f}'
                         f'M{mx - 5:.1f},{my + 5:.1f}L{mx + 5:.1f},{my - 5:.1f}" stroke="{s.color}" stroke-width="2.4">'
                         f'<title>{_e(s.label)}: episode ended at t = {x[-1]:.3g}</title></path>')
    body.append("</g>")
    parts += body + marks
    parts.append("</svg>")
    return "".join(parts)
