"""The raster primitives of the envs' frames: colours, fonts, :class:`Canvas` (Pillow image
with cached text, dashed lines, title bar, legend), :class:`Renderer` (one per env), the
``render_fps`` metadata, the env render/close mixin, and :func:`record` / :func:`save_gif`.
See :mod:`smc_gym.render`."""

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


def _lighten(c, f: float = 0.55):
    return tuple(int(v + (255 - v) * f) for v in c)



class RenderedEnv:
    """``render()`` and ``close()`` of an env drawn by a :class:`Renderer`: the env sets
    ``render_mode``, ``env_id`` and ``_renderer = None`` and draws its frame in ``_draw(canvas)``
    (from its state, reference and history; drawing changes nothing)."""

    def render(self):
        """The current frame (``render_mode="rgb_array"``: uint8 (400, 640, 3)), drawn by
        :mod:`smc_gym.render` (the env's ``_draw``); it changes nothing.
        ``metadata["render_fps"]`` = 1 / dt: a video of one frame per step is real time."""
        if self.render_mode is None:
            import gymnasium as gym

            gym.logger.warn(f"{self.env_id}: render() called without render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.render_mode)
        return self._renderer.frame(self._draw)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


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
