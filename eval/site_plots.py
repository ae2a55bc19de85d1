"""The page's trajectory plots per scenario (:mod:`eval.site`): error, control, disturbance and the USV paths, as inline SVG."""

from __future__ import annotations

import numpy as np

from eval import site_svg as S
from eval.plot_rules import chattering, styles, use_log
from eval.site_common import (
    LINE_POINTS,
    _e,
)
from eval.site_tables import (
    _split_label,
)
from eval.site_traces import (
    Trace,
)


# -------------------------------------------------------------------------------- plots
def _style(env: dict) -> dict[str, tuple[str, str]]:
    """entry -> (colour, dash) for the env's entries (:func:`eval.plot_rules.styles`)."""
    return styles(env.get("entries", []))


def _thin(x: np.ndarray, y: np.ndarray, n: int = LINE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    if x.size <= n:
        return x, y
    idx = np.unique(np.round(np.linspace(0, x.size - 1, n)).astype(int))
    return x[idx], y[idx]


_use_log = use_log
_chattering = chattering


def scenario_plots(env: dict, suite: str, scen: str, sc: dict, traces: dict[str, Trace], kinds: dict[str, str],
                   order: list[str], uid: str) -> str:
    style = _style(env)
    ents = [e for e in order if e in traces] + [e for e in traces if e not in order]
    chat = _chattering(traces, sc)
    first = traces[ents[0]]
    panels: list[str] = []
    n_e = first.e.shape[1]
    plant = env.get("plant", "")
    t_end = max(float(tr.t[-1]) for tr in traces.values() if tr.t.size)

    def early(tr: Trace) -> bool:
        return tr.ended_early or (tr.t.size > 0 and float(tr.t[-1]) < t_end - 1e-9 - 0.02 * t_end)

    def series(e: str, x, y, band: bool = False, mark: bool = False) -> S.Series:
        col, dash = style.get(e, (S.PALETTE[0], ""))
        xx, yy = (np.asarray(x), np.asarray(y)) if band else _thin(np.asarray(x), np.asarray(y))
        return S.Series(label=e, x=xx, y=yy, color=col, dash=dash, band=band, kind=kinds.get(e, "user"), entry=e,
                        marker_end=mark and early(traces[e]))

    for c in range(n_e):
        lab = first.e_labels[c] if c < len(first.e_labels) else f"e{c + 1}"
        name, unit = _split_label(lab)
        arrs = [traces[e].e[:, c] for e in ents if traces[e].e.shape[1] > c]
        log = _use_log(arrs)
        ser = []
        for e in ents:
            tr = traces[e]
            if tr.e.shape[1] <= c:
                continue
            y = np.abs(tr.e[:, c]) if log else tr.e[:, c]
            ser.append(series(e, tr.t, y, mark=True))
        is_err = plant == "usv" or name.startswith("z")
        ttl = f"error {name}" if not is_err else f"formation error {name}"
        ylab = (f"|e| [{unit}]" if log else f"e [{unit}]") if unit else ("|e|" if log else "e")
        panels.append(("error", S.render(S.Panel(title=ttl, xlabel="time t [s]", ylabel=ylab, series=ser, log=log,
                                                 note="log scale" if log else ("" if is_err else "e = y − r")),
                                           uid=f"{uid}e{c}")))
    n_u = first.u.shape[1] if first.u.ndim == 2 else 0
    for c in range(n_u):
        lab = first.u_labels[c] if c < len(first.u_labels) else f"u{c + 1}"
        name, unit = _split_label(lab)
        ser = []
        for e in ents:
            tr = traces[e]
            if tr.u.ndim != 2 or tr.u.shape[1] <= c or tr.tu.size != tr.u.shape[0]:
                continue
            ser.append(series(e, tr.tu, tr.u[:, c], band=e in chat, mark=True))
        note = "bands: min–max of chattering controllers" if any(s.band for s in ser) else ""
        panels.append(("control", S.render(S.Panel(title=f"control {name}", xlabel="time t [s]",
                                                   ylabel=f"{name} [{unit}]" if unit else name, series=ser, note=note),
                                           uid=f"{uid}u{c}")))
    with_d = [e for e in ents if traces[e].d is not None and traces[e].d.size]
    if with_d:
        tr0 = traces[with_d[0]]
        for c in range(tr0.d.shape[1]):
            lab = tr0.d_labels[c] if c < len(tr0.d_labels) else f"d{c + 1}"
            name, unit = _split_label(lab)
            ser = [series(e, traces[e].t, traces[e].d[:, c]) for e in with_d if traces[e].d.shape[1] > c]
            panels.append(("disturbance", S.render(S.Panel(title=f"disturbance {name}", xlabel="time t [s]",
                                                           ylabel=f"{name} [{unit}]" if unit else name, series=ser),
                                                   uid=f"{uid}d{c}")))
    with_xy = [e for e in ents if traces[e].xy is not None]
    if with_xy:
        ser = []
        for e in with_xy:
            tr = traces[e]
            col, dash = style.get(e, (S.PALETTE[0], ""))
            labels = tr.xy_labels or [f"vessel {i}" for i in range(tr.xy.shape[1])]
            for v in range(tr.xy.shape[1]):
                is_leader = labels[v].lower().startswith("leader")
                if is_leader and e != with_xy[0]:
                    continue  # the leader's path is the same for every entry
                x, y = _thin(tr.xy[:, v, 0], tr.xy[:, v, 1])
                ser.append(S.Series(label=f"{labels[v]}" + ("" if is_leader else f" ({e})"), x=x, y=y,
                                    color="#000000" if is_leader else col, dash="" if is_leader else dash,
                                    width=2.4 if is_leader else 1.4, kind="" if is_leader else kinds.get(e, "user"),
                                    entry="" if is_leader else e, marker_end=(not is_leader) and early(tr)))
        panels.append(("paths", S.render(S.Panel(title="paths in the plane (leader: thick black)", xlabel="x [m]",
                                                 ylabel="y [m]", series=ser, equal_aspect=True, width=460, height=340),
                                         uid=f"{uid}xy")))
    legend = []
    for e in ents:
        col, dash = style.get(e, (S.PALETTE[0], ""))
        tr = traces[e]
        if e in chat:
            sw = f'<rect x="1" y="3" width="26" height="8" fill="{col}" fill-opacity="0.25" stroke="{col}"/>'
        else:
            d = f' stroke-dasharray="{dash}"' if dash else ""
            sw = f'<line x1="1" y1="7" x2="27" y2="7" stroke="{col}" stroke-width="2.2"{d}/>'
        fell = f' <span class="fell">✕ ended at t = {float(tr.t[-1]):.3g} s</span>' if early(tr) else ""
        band = ' <span class="muted">(chattering: band)</span>' if e in chat else ""
        legend.append(f'<li data-kind="{kinds.get(e, "user")}" data-entry="{_e(e)}"><svg width="28" height="14" '
                      f'aria-hidden="true">{sw}</svg><code>{_e(e)}</code>{band}{fell}</li>')
    seeds = sorted({tr.seed for tr in traces.values()})
    src = sorted({tr.source for tr in traces.values()})
    grp_order = {"paths": 0, "error": 1, "control": 2, "disturbance": 3}
    panels.sort(key=lambda gp: grp_order[gp[0]])
    groups_html = ['<div class="plots">' + "".join(f'<figure class="panel" data-group="{g}">{p}</figure>'
                                                   for g, p in panels) + "</div>"]
    missing = []
    if not with_d:
        missing.append("disturbance")
    if plant == "usv" and not with_xy:
        missing.append("paths in the plane")
    miss = (f'<p class="muted small">Not recorded in this results folder: {", ".join(missing)} (needs '
            f'<code>trajectories/&lt;task key&gt;.npz</code>).</p>') if missing else ""
    return (f'<div class="traj"><h4>Trajectories on <code>{_e(scen)}</code> <span class="muted">(seed '
            f'{_e(", ".join(map(str, seeds)))}, from {_e(" and ".join(src))})</span></h4>'
            f'<ul class="legend">{"".join(legend)}</ul>{"".join(groups_html)}{miss}</div>')
