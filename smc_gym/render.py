"""The envs' ``rgb_array`` frames: the vehicles drawn with numpy + Pillow (no figure per frame).

Every env's ``render()`` builds a :class:`Renderer` once and hands it its ``_draw(canvas)``;
``_draw`` passes plain numbers (the current state, the reference, the env's render history)
to one of the ``draw_*`` functions here. This module imports nothing from the envs.

Frames (``FRAME_SIZE`` = 640 x 400 RGB uint8): a title bar (env id, scenario, time in s),
the vehicle on the left (cart-pole side view; QTR and hover frame in a 3-D view with the
reference attitude as a dashed ghost; USV formation in the north-east plane with hulls,
heading, the leader, the desired slots and trails) and strip charts on the right (the
angles in deg, actual solid, reference dashed, over the last ``WINDOW`` s). Colours are
Okabe-Ito (colour-blind safe). A frame costs ~1-4 ms (Pillow rasterises the projected
polygons and lines; the history is converted incrementally, so the cost does not grow with
the episode).

Rendering never changes a trajectory: it reads the env's state, reference and history and
draws no random numbers.

Frame rate (``metadata["render_fps"]``): Gymnasium's convention (its MuJoCo envs assert it)
is one frame per env step, ``render_fps = 1 / dt``: ``RecordVideo`` calls ``render()`` after
every step and writes the frames at ``render_fps``, so that video plays in real time. The envs
follow it (:class:`RealTimeMetadata`: 100 fps for the cart-pole and the USV, 1000 fps for the
QTR and the hover at their default dt, and 1 / dt for any other dt). A 1 kHz video of every
step is heavy (RecordVideo keeps every frame in memory); :func:`record` samples frames every
k steps for a chosen ``fps`` (real time again: ``fps * k * dt = 1``) and :func:`save_gif`
writes them with Pillow (GIF delays are whole centiseconds and browsers clamp delays under
20 ms, so 20-50 fps GIFs).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

FRAME_SIZE = (640, 400)  # (width, height) px
WINDOW = 5.0  # s of history in the strip charts
TRAIL = 15.0  # s of USV trails

# Okabe-Ito
BLACK = (0, 0, 0)
ORANGE = (230, 159, 0)
SKY = (86, 180, 233)
GREEN = (0, 158, 115)
YELLOW = (240, 228, 66)
BLUE = (0, 114, 178)
VERMILLION = (213, 94, 0)
PURPLE = (204, 121, 167)
OKABE_ITO = (ORANGE, SKY, GREEN, YELLOW, BLUE, VERMILLION, PURPLE, BLACK)
AXIS_COLORS = (BLUE, VERMILLION, GREEN)  # roll, pitch, yaw
GREY = (120, 120, 120)
LIGHT = (225, 225, 225)
BG = (255, 255, 255)

DEG = 180.0 / math.pi


# ------------------------------------------------------------------------ metadata
class RealTimeMetadata:
    """A class attribute ``metadata`` whose ``render_fps`` is 1 / dt of the instance.

    On the class it gives the default (1 / ``default_dt``); on an instance 1 / ``dt`` (so a
    video of one frame per step plays in real time at ``render_fps``). The instance's dict
    is computed once ``dt`` is set and then kept on the instance. ``dt_attr`` names the
    instance attribute holding the step (a dotted path, e.g. ``"par.dt"``); ``default_dt``
    the class attribute holding the default step, or the step itself.
    """

    def __init__(self, base: dict, dt_attr: str = "dt", default_dt: str | float = "default_dt") -> None:
        self.base = dict(base)
        self.dt_attr = dt_attr
        self.default_dt = default_dt  # the class attribute naming the default step, or the step (s)

    def __set_name__(self, owner, name) -> None:
        self.name = name

    def __get__(self, obj, owner=None) -> dict:
        if obj is None:
            dt = getattr(owner, self.default_dt, None) if isinstance(self.default_dt, str) else self.default_dt
            return {**self.base, "render_fps": fps_of(dt)} if dt else dict(self.base)
        dt = obj
        for part in self.dt_attr.split("."):
            dt = getattr(dt, part, None)
        if dt is None:  # during __init__, before dt is known: the class default, not cached
            return self.__get__(None, type(obj))
        meta = {**self.base, "render_fps": fps_of(dt)}
        obj.__dict__[self.name] = meta  # the instance's own dict from now on
        return meta


def fps_of(dt: float) -> float | int:
    """1 / dt, as an int when it is one (1000 for 1 ms)."""
    f = 1.0 / float(dt)
    r = round(f)
    return int(r) if abs(f - r) < 1e-9 * max(1.0, f) else f


# -------------------------------------------------------------------------- fonts
_FONTS: dict = {}
_TEXT: dict = {}  # (text, size, bold, anchor) -> (mask, dx, dy, advance)
_SEEN: set = set()
_LENGTHS: dict = {}
_GLYPHS: dict = {}


def _raster(s: str, size: int, bold: bool, anchor: str):
    """(L mask or None, dx, dy, advance) of ``s`` drawn at (0, 0) with ``anchor``."""
    key = (s, size, bold, anchor)
    g = _GLYPHS.get(key) if len(s) == 1 else None
    if g is not None:
        return g
    from PIL import Image, ImageDraw

    f = font(size, bold)
    adv = float(f.getlength(s))
    x0, y0, x1, y1 = f.getbbox(s, anchor=anchor)
    if x1 <= x0 or y1 <= y0:
        g = (None, 0, 0, adv)
    else:
        mask = Image.new("L", (x1 - x0, y1 - y0), 0)
        ImageDraw.Draw(mask).text((-x0, -y0), s, fill=255, font=f, anchor=anchor)
        g = (mask, x0, y0, adv)
    if len(s) == 1:
        _GLYPHS[key] = g
    return g


def font(size: int, bold: bool = False):
    key = (size, bold)
    f = _FONTS.get(key)
    if f is None:
        from PIL import ImageFont

        try:
            import matplotlib

            name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
            f = ImageFont.truetype(os.path.join(matplotlib.get_data_path(), "fonts", "ttf", name), size,
                                   layout_engine=ImageFont.Layout.BASIC)
        except Exception:  # noqa: BLE001 - any font problem: Pillow's own
            f = ImageFont.load_default(size)
        _FONTS[key] = f
    return f


# ------------------------------------------------------------------------- history
class Series:
    """A growing float array fed incrementally from an append-only history list."""

    def __init__(self, width: int) -> None:
        self.a = np.empty((256, width))
        self.n = 0
        self.src: list | None = None  # the list itself (an id could be reused after a reset)

    def sync(self, hist: list | None, row: Callable[[Any], list]) -> np.ndarray:
        hist = hist if hist is not None else []
        if hist is not self.src or len(hist) < self.n:  # a new episode's history
            self.src, self.n = hist, 0
        m = len(hist)
        if m > self.n:
            if m > len(self.a):
                a = np.empty((max(m, 2 * len(self.a)), self.a.shape[1]))
                a[: self.n] = self.a[: self.n]
                self.a = a
            self.a[self.n:m] = [row(h) for h in hist[self.n:m]]
            self.n = m
        return self.a[: self.n]


# -------------------------------------------------------------------------- canvas
class Canvas:
    """One frame: a Pillow image, its ImageDraw and the renderer's per-episode cache."""

    def __init__(self, size: tuple[int, int], cache: dict) -> None:
        from PIL import Image, ImageDraw

        self.image = Image.new("RGB", size, BG)
        self.draw = ImageDraw.Draw(self.image)
        self._core = self.image.im
        self.size = size
        self.cache = cache

    def series(self, key: str, hist, row, width: int) -> np.ndarray:
        s = self.cache.get(key)
        if s is None:
            s = self.cache[key] = Series(width)
        return s.sync(hist, row)

    def text(self, xy, s: str, size: int = 12, fill=BLACK, anchor: str = "la", bold: bool = False) -> None:
        """Text from caches: a string seen before is pasted from its rasterised mask; a new
        one (a changing readout) is composed from cached glyphs."""
        key = (s, size, bold, anchor)
        hit = _TEXT.get(key)
        x, y = int(round(xy[0])), int(round(xy[1]))
        if hit is None and key not in _SEEN:
            if len(_SEEN) > 20000:
                _SEEN.clear()
            _SEEN.add(key)
            # glyphs on the baseline: where the string's baseline-left origin is for this anchor
            f = font(size, bold)
            ba, bs = f.getbbox(s, anchor=anchor), f.getbbox(s, anchor="ls")
            cx, y = x + ba[0] - bs[0], y + ba[1] - bs[1]
            for ch in s:
                mask, x0, y0, adv = _raster(ch, size, bold, "ls")
                if mask is not None:
                    self._paste(fill, int(round(cx)) + x0, y + y0, mask)
                cx += adv
            return
        if hit is None:
            if len(_TEXT) > 4000:
                _TEXT.clear()
            hit = _TEXT[key] = _raster(s, size, bold, anchor)
        mask, x0, y0, _ = hit
        if mask is not None:
            self._paste(fill, x + x0, y + y0, mask)

    def _paste(self, fill, x: int, y: int, mask) -> None:
        w, h = mask.size
        W, H = self.size
        if x < 0 or y < 0 or x + w > W or y + h > H:  # clipped: Pillow's checked path
            self.image.paste(fill, (x, y), mask)
            return
        try:  # the core call (skips Image.paste's argument handling: ~10x cheaper)
            self._core.paste(fill, (x, y, x + w, y + h), mask.im)
        except Exception:  # noqa: BLE001 - another Pillow: the public call
            self.image.paste(fill, (x, y), mask)

    def textlength(self, s: str, size: int = 12, bold: bool = False) -> float:
        key = (s, size, bold)
        n = _LENGTHS.get(key)
        if n is None:
            n = _LENGTHS[key] = float(font(size, bold).getlength(s))
        return n

    def line(self, pts, fill=BLACK, width: int = 1) -> None:
        pts = np.asarray(pts, dtype=float)
        if len(pts) >= 2:
            self.draw.line(pts.ravel().tolist(), fill=fill, width=width, joint="curve" if width > 2 else None)

    def dashed(self, pts, fill=BLACK, width: int = 1, dash: float = 7.0, gap: float = 5.0) -> None:
        """A dashed polyline, drawn as one ``point`` call (a width x width brush every px of
        the dashes): ~20x cheaper than a ``line`` call per dash."""
        pts = np.asarray(pts, dtype=float)
        if len(pts) < 2:
            return
        seg = np.hypot(*np.diff(pts, axis=0).T)
        s = np.concatenate(([0.0], np.cumsum(seg)))
        if not s[-1] > 0:
            return
        a = np.arange(0.0, s[-1], 1.0)
        a = a[np.mod(a, dash + gap) < dash]
        xy = np.column_stack((np.interp(a, s, pts[:, 0]), np.interp(a, s, pts[:, 1])))
        xy = np.rint(xy - (width - 1) / 2.0)
        if width > 1:
            o = np.array([(i, j) for i in range(width) for j in range(width)], dtype=float)
            xy = (xy[:, None, :] + o[None, :, :]).reshape(-1, 2)
        self.draw.point(xy.ravel().tolist(), fill=fill)

    def polygon(self, pts, fill=None, outline=None, width: int = 1) -> None:
        self.draw.polygon(np.asarray(pts, dtype=float).ravel().tolist(), fill=fill, outline=outline, width=width)

    def title(self, env_id: str, scenario: str | None, t: float, legend: bool = True) -> None:
        w = self.size[0]
        self.draw.rectangle((0, 0, w, 26), fill=(245, 245, 245))
        self.draw.line((0, 26, w, 26), fill=LIGHT)
        self.text((8, 13), env_id, 14, anchor="lm", bold=True)
        if scenario:
            x = 8 + self.textlength(env_id, 14, True) + 10
            self.text((x, 13), scenario, 12, fill=GREY, anchor="lm")
        self.text((w - 8, 13), f"t = {t:6.2f} s", 14, anchor="rm", bold=True)

    def legend(self, x: float, y: float, items) -> None:
        """items: (label, color, dashed) drawn left to right from (x, y)."""
        for label, color, dashed in items:
            pts = [(x, y), (x + 22, y)]
            if dashed:
                self.dashed(pts, fill=color, width=2, dash=6, gap=3)
            else:
                self.line(pts, fill=color, width=2)
            self.text((x + 26, y), label, 11, anchor="lm")
            x += 26 + self.textlength(label, 11) + 12

    def to_array(self) -> np.ndarray:
        return np.array(self.image)


class Renderer:
    """Held by an env: ``frame(draw)`` runs ``draw(canvas)`` and returns the RGB frame.

    ``render_mode="rgb_array"`` returns it (uint8, (H, W, 3)); ``"human"`` shows it in a
    matplotlib window (one persistent image, updated in place) and returns None.
    """

    def __init__(self, render_mode: str, size: tuple[int, int] = FRAME_SIZE) -> None:
        self.render_mode = render_mode
        self.size = size
        self.cache: dict = {}
        self._fig: Any = None
        self._im: Any = None

    def frame(self, draw: Callable[[Canvas], None]) -> np.ndarray | None:
        c = Canvas(self.size, self.cache)
        draw(c)
        arr = c.to_array()
        if self.render_mode == "human":
            self._show(arr)
            return None
        return arr

    def _show(self, arr: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self._fig is None:
            w, h = self.size
            self._fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
            ax = self._fig.add_axes((0, 0, 1, 1))
            ax.set_axis_off()
            self._im = ax.imshow(arr)
        else:
            self._im.set_data(arr)
        plt.pause(1e-3)

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = self._im = None


# ---------------------------------------------------------------------- strip charts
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


# -------------------------------------------------------------------------- 3-D view
def euler_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body -> NED rotation R = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


class Camera:
    """Orthographic view of NED points: camera direction from the origin (azimuth from north
    towards east, elevation above the horizon, in deg), ``scale`` px/m, ``center`` px."""

    def __init__(self, azimuth: float, elevation: float, scale: float, center) -> None:
        a, e = math.radians(azimuth), math.radians(elevation)
        # toward the camera in NED (north, east, down)
        dvec = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), -math.sin(e)])
        up = np.array([0.0, 0.0, -1.0])
        fwd = -dvec
        right = np.cross(fwd, up)  # looking north with up = -down: right = N x (-D) = E
        right /= np.linalg.norm(right)
        sup = np.cross(right, fwd)
        self.M = np.vstack((right, sup, dvec))  # rows: screen right, screen up, depth toward camera
        self.scale = scale
        self.center = np.asarray(center, dtype=float)

    def project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) NED points -> (N, 2) px and (N,) depth (larger: nearer)."""
        q = p @ self.M.T
        xy = np.column_stack((self.center[0] + self.scale * q[:, 0], self.center[1] - self.scale * q[:, 1]))
        return xy, q[:, 2]


def _circle(cx: float, cy: float, r: float, n: int = 20, z: float = 0.0) -> np.ndarray:
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.column_stack((cx + r * np.cos(a), cy + r * np.sin(a), np.full(n, z)))


def _box(x0, x1, y0, y1, z=0.0) -> np.ndarray:
    return np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])


def _lighten(c, f: float = 0.55):
    return tuple(int(v + (255 - v) * f) for v in c)


def qtr_model() -> list:
    """The tilt-rotor in VTOL mode (body frame, x forward, y right, z down; m): filled parts
    (points, fill, outline[, drawn in the reference ghost])."""
    parts = [
        (_box(-0.75, 0.75, -0.07, 0.07), (80, 80, 80), BLACK),  # fuselage
        (np.array([[0.75, -0.07, 0], [0.95, 0.0, 0], [0.75, 0.07, 0]]), VERMILLION, BLACK),  # nose
        (_box(0.28, 0.46, -0.75, 0.75), _lighten(BLUE, 0.2), BLACK),  # front wing
        (_box(-0.58, -0.40, -0.75, 0.75), _lighten(BLUE, 0.2), BLACK),  # rear wing
        (np.array([[-0.75, 0, 0], [-0.62, 0, 0], [-0.72, 0, -0.3]]), (80, 80, 80), BLACK, False),  # fin (up = -z)
    ]
    for x in (0.37, -0.49):
        for y in (-0.78, 0.78):
            # nacelle (tilted up: VTOL mode) under its rotor disc
            parts.append((np.array([[x - 0.07, y, 0.05], [x + 0.07, y, 0.05], [x + 0.05, y, -0.12], [x - 0.05, y, -0.12]]),
                          (60, 60, 60), BLACK, False))
            parts.append((_circle(x, y, 0.3, 22, -0.12), _lighten(ORANGE, 0.55), ORANGE))  # rotor discs
    return parts


def hover_model(l: float = 0.1969) -> list:
    """The Quanser hover frame (body x to the front motor, y to the right motor; m)."""
    w = 0.018
    parts = [
        (_box(-l, l, -w, w), (70, 70, 70), BLACK),
        (_box(-w, w, -l, l), (70, 70, 70), BLACK),
    ]
    r = 0.115
    for (x, y), col in zip(((l, 0.0), (0.0, l), (-l, 0.0), (0.0, -l)), (VERMILLION, BLUE, BLUE, BLUE)):
        parts.append((_circle(x, y, r, 22, -0.03), _lighten(col, 0.6), col))  # shrouded props
    return parts


def draw_vehicle(c: Canvas, cam: Camera, parts, R: np.ndarray, R_ref: np.ndarray | None, offset=(0.0, 0.0, 0.0)) -> None:
    """Filled parts at attitude R (depth-sorted) and their outlines at R_ref, dashed."""
    off = np.asarray(offset, dtype=float)
    polys = []
    for pts, fill, outline, *_ in parts:
        xy, z = cam.project(pts @ R.T + off)
        polys.append((float(z.mean()), xy, fill, outline))
    polys.sort(key=lambda p: p[0])
    for _, xy, fill, outline in polys:
        c.polygon(xy, fill=fill, outline=outline, width=1)
    if R_ref is not None:
        for pts, _, _, *ghost in parts:
            if ghost and not ghost[0]:
                continue
            xy, _ = cam.project(pts @ R_ref.T + off)
            c.dashed(np.vstack((xy, xy[:1])), fill=BLACK, width=1, dash=5, gap=4)


def _axes_gizmo(c: Canvas, cam: Camera, origin_px, length: float = 28) -> None:
    """N, E, Up arrows of the world frame."""
    for v, name in ((np.array([1.0, 0, 0]), "N"), (np.array([0, 1.0, 0]), "E"), (np.array([0, 0, -1.0]), "Up")):
        q = cam.M @ v
        x1, y1 = origin_px[0] + length * q[0], origin_px[1] - length * q[1]
        c.draw.line((origin_px[0], origin_px[1], x1, y1), fill=GREY, width=1)
        c.text((x1 + 3 * q[0], y1 - 3 * q[1]), name, 10, fill=GREY, anchor="mm")


def _attitude_readout(c: Canvas, x: float, y: float, angles, refs, names) -> None:
    for j, (a, r, n) in enumerate(zip(angles, refs, names)):
        c.text((x, y + 16 * j), f"{n} {a * DEG:+6.2f}°", 12, fill=AXIS_COLORS[j % 3], anchor="lm", bold=True)
        c.text((x + 92, y + 16 * j), f"ref {r * DEG:+6.2f}°", 12, fill=BLACK, anchor="lm")


ATT_NAMES = ("roll φ", "pitch θ", "yaw ψ")


def draw_attitude(c: Canvas, kind: str, *, env_id: str, scenario: str | None, t: float, angles, refs, hist,
                  idx: tuple[int, ...], extra: str = "") -> None:
    """QTR (``kind="qtr"``) or hover (``"hover"``): the vehicle in 3-D at ``angles`` (roll,
    pitch, yaw; rad) with the reference attitude ``refs`` dashed, and the three angles in deg
    over time from ``hist`` (base-env history; ``idx``: the angles' state indices)."""
    w, h = c.size
    c.title(env_id, scenario, t)
    R = euler_zyx(*angles)
    R_ref = euler_zyx(*refs)
    if kind == "qtr":
        cam = Camera(azimuth=-150.0, elevation=28.0, scale=150.0, center=(195, 215))
        parts = qtr_model()
        draw_vehicle(c, cam, parts, R, R_ref)
    else:
        cam = Camera(azimuth=-150.0, elevation=28.0, scale=520.0, center=(200, 212))
        # the stand: a post from the pivot down to a base plate (world fixed)
        base = _circle(0.0, 0.0, 0.16, 24, 0.26)
        bxy, _ = cam.project(base)
        c.polygon(bxy, fill=(235, 235, 235), outline=GREY)
        pxy, _ = cam.project(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.26]]))
        c.line(pxy, fill=(110, 110, 110), width=6)
        draw_vehicle(c, cam, hover_model(), R, R_ref)
        c.draw.ellipse((pxy[0, 0] - 5, pxy[0, 1] - 5, pxy[0, 0] + 5, pxy[0, 1] + 5), fill=BLACK)  # 3-DOF pivot
    _axes_gizmo(c, cam, (34, h - 40))
    _attitude_readout(c, 12, 44, angles, refs, ("φ", "θ", "ψ"))
    if extra:
        c.text((12, 96), extra, 11, fill=GREY, anchor="lm")
    c.legend(70, h - 14, (("actual", BLUE, False), ("reference", BLACK, True)))
    attitude_charts(c, hist, idx, ATT_NAMES, t, (392, 34, w - 10, h - 8))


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


# ------------------------------------------------------------------------- cart-pole
def draw_cartpole(c: Canvas, *, env_id: str, scenario: str | None, t: float, theta: float, theta_d: float,
                  x_c: float, u: float, u_max: float, pole_length: float, hist) -> None:
    """Side view (the view follows the cart; ground ticks every 0.5 m show its motion), the
    pole and the reference pole (dashed), the force arrow, theta and theta_d in deg over time."""
    w, h = c.size
    d = c.draw
    c.title(env_id, scenario, t)
    scale = 150.0  # px/m
    cx, gy = 190.0, 300.0  # cart centre x, ground y (px)
    # ground and moving ticks
    d.rectangle((0, gy, 380, gy + 4), fill=(90, 90, 90))
    k0 = math.floor((x_c - 1.4) / 0.5)
    for k in range(k0, k0 + 7):
        xm = k * 0.5
        px = cx + (xm - x_c) * scale
        if 0 <= px <= 380:
            major = k % 2 == 0
            d.line((px, gy + 4, px, gy + (14 if major else 9)), fill=(90, 90, 90), width=1)
            if major:
                c.text((px, gy + 16), f"{xm:.0f} m", 10, fill=GREY, anchor="mt")
    # cart
    cw, ch = 0.6 * scale, 0.2 * scale
    top = gy - 10 - ch
    d.rectangle((cx - cw / 2, top, cx + cw / 2, gy - 10), fill=_lighten(BLUE, 0.25), outline=BLACK)
    for wx in (cx - cw / 3, cx + cw / 3):
        d.ellipse((wx - 8, gy - 18, wx + 8, gy - 2), fill=(60, 60, 60))
    piv = (cx, top)
    L = pole_length * scale
    ref_tip = (piv[0] - L * math.sin(theta_d), piv[1] - L * math.cos(theta_d))
    tip = (piv[0] - L * math.sin(theta), piv[1] - L * math.cos(theta))
    c.dashed([piv, ref_tip], fill=BLACK, width=2, dash=8, gap=5)
    d.line((piv, tip), fill=ORANGE, width=9)
    d.ellipse((tip[0] - 7, tip[1] - 7, tip[0] + 7, tip[1] + 7), fill=VERMILLION)
    d.ellipse((piv[0] - 5, piv[1] - 5, piv[0] + 5, piv[1] + 5), fill=BLACK)
    # force arrow
    if u_max > 0 and abs(u) > 1e-9:
        al = 70.0 * max(-1.0, min(1.0, u / u_max))
        ay = top + ch / 2
        x0 = cx + math.copysign(cw / 2 + 4, al)
        x1 = x0 + al
        d.line((x0, ay, x1, ay), fill=VERMILLION, width=4)
        s = math.copysign(1.0, al)
        d.polygon([(x1 + 8 * s, ay), (x1, ay - 6), (x1, ay + 6)], fill=VERMILLION)
    c.text((12, 44), f"θ   {theta * DEG:+7.2f}°", 13, fill=(160, 100, 0), anchor="lm", bold=True)
    c.text((12, 62), f"θ_d {theta_d * DEG:+7.2f}°", 13, anchor="lm")
    c.text((12, 80), f"x_c {x_c:+7.2f} m", 12, fill=GREY, anchor="lm")
    c.text((12, 96), f"u   {u:+7.1f} N", 12, fill=VERMILLION, anchor="lm")
    c.legend(30, h - 14, (("pole θ", ORANGE, False), ("reference θ_d", BLACK, True), ("force u", VERMILLION, False)))
    a = c.series("cp", hist, lambda e: [e[0], e[1][0], e[2][0], e[3][0]], 4)
    strip_chart(c, (392, 34, w - 10, 210), a[:, 0], [(a[:, 1] * DEG, ORANGE, False), (a[:, 2] * DEG, BLACK, True)], t,
                "pole angle θ", "deg", f"{theta * DEG:+.2f}° (ref {theta_d * DEG:+.2f}°)")
    strip_chart(c, (392, 236, w - 10, h - 20), a[:, 0], [(a[:, 3], VERMILLION, False)], t, "force u", "N", f"{u:+.1f} N",
                min_span=2.0)


# ------------------------------------------------------------------------------- USV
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


# --------------------------------------------------------------------- animations
def record(env, policy=None, seconds: float = 8.0, fps: float = 20.0, seed: int | None = 0,
           still_at: float | None = None):
    """Run ``env`` (render_mode "rgb_array") under ``policy.act`` for ``seconds`` of sim time
    and take a frame every ``k = round(1 / (fps dt))`` steps (and at reset): the frames
    play in real time at ``fps_out = 1 / (k dt)``. Returns ``(frames, fps_out, still)``,
    ``still`` the frame nearest ``still_at`` s (None: the last)."""
    base = env.unwrapped
    dt = float(getattr(base, "dt", None) or base.par.dt)
    k = max(1, round(1.0 / (fps * dt)))
    obs, _ = env.reset(seed=seed)
    if policy is not None and hasattr(policy, "reset"):
        policy.reset()
    frames = [env.render()]
    still = None
    n_steps = round(seconds / dt)
    for i in range(1, n_steps + 1):
        act = policy.act(obs) if policy is not None else np.zeros(env.action_space.shape)
        obs, _, term, trunc, _ = env.step(act)
        if i % k == 0 or term or trunc:
            frames.append(env.render())
            if still_at is not None and still is None and i * dt >= still_at - 1e-9:
                still = frames[-1]
        if term or trunc:
            break
    return frames, 1.0 / (k * dt), frames[-1] if still is None else still


def save_gif(frames, path, fps: float, colors: int = 64) -> None:
    """Frames as a looping GIF at ``fps`` (delay rounded to whole ms; browsers honour >= 20 ms)."""
    from PIL import Image

    imgs = [Image.fromarray(f) for f in frames]
    pal = imgs[len(imgs) // 2].quantize(colors=colors, method=Image.Quantize.MEDIANCUT)
    q = [im.quantize(palette=pal, dither=Image.Dither.NONE) for im in imgs]
    q[0].save(path, save_all=True, append_images=q[1:], duration=round(1000.0 / fps), loop=0, optimize=True,
              disposal=1)
