"""The cart-pole frame (see :mod:`smc_gym.render`)."""

from __future__ import annotations

import math

from smc_gym.render.canvas import BLACK, BLUE, DEG, GREY, ORANGE, VERMILLION, Canvas, _lighten
from smc_gym.render.charts import strip_chart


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
