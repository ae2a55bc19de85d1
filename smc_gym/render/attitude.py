"""The QTR and hover frames: an orthographic 3-D view of the vehicle at its attitude with the
reference attitude as a dashed ghost, and the attitude strip charts (see :mod:`smc_gym.render`)."""

from __future__ import annotations

import math

import numpy as np

from smc_gym.render.canvas import (
    AXIS_COLORS,
    BLACK,
    BLUE,
    DEG,
    GREY,
    ORANGE,
    VERMILLION,
    Canvas,
    _lighten,
)
from smc_gym.render.charts import attitude_charts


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
