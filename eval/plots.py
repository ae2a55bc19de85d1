"""Leaderboard figures (matplotlib, Agg), written atomically to ``<out>/plots/``.

Per env: ``<plant>_responses.png``, the responses of every entry on the protocol's plot
scenario (first paper seed): each tracked angle / position (or formation-error component)
against its reference, then each control channel; ``<plant>_metrics.png``, bar charts of the
suite scores and of the main metrics on the plot scenario (log scale where they span decades).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from smc_gym import atomic


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _figure_of(key: str):
    """A figure maker ``make(env, data, plt)`` as ``maker(env)``: None when ``env[key]`` is
    missing or empty (nothing to draw), else the figure of ``data = env[key]``."""

    def wrap(make):
        @functools.wraps(make)
        def maker(env: dict):
            plt = _plt()
            data = env.get(key) or {}
            return make(env, data, plt) if data else None

        return maker

    return wrap


@_figure_of("traces")
def responses_figure(env: dict, traces: dict, plt):
    first = next(iter(traces.values()))
    names = first["names"]
    n_y = len(names)
    n_u = len(np.asarray(first["u"]).reshape(len(first["u"]), -1)[0]) if first["u"] else 0
    rows = n_y + n_u
    fig, axes = plt.subplots(rows, 1, figsize=(9, 1.8 * rows + 0.8), sharex=True, squeeze=False)
    axes = axes[:, 0]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    units = env["units"]
    eu = env["units"].get("rms_ss", "")
    cu = units.get("peak_u", "")
    for j, (entry, tr) in enumerate(sorted(traces.items())):
        col = colors[j % len(colors)]
        t, y, r = np.asarray(tr["t"]), np.asarray(tr["y"]), np.asarray(tr["r"])
        tu, u = np.asarray(tr["tu"]), np.asarray(tr["u"])
        for c in range(min(n_y, y.shape[1] if y.ndim > 1 else 0)):
            axes[c].plot(t, y[:, c], color=col, lw=1.0, label=entry)
            if j == 0:
                axes[c].plot(t, r[:, c], "k--", lw=0.9, label="reference")
        if u.size:
            u = u.reshape(u.shape[0], -1)
            for c in range(min(n_u, u.shape[1])):
                axes[n_y + c].plot(tu, u[:, c], color=col, lw=0.7)
    ylabels = first.get("ylabels") or [f"{nm} [{eu}]" for nm in names]
    ulabels = first.get("ulabels") or [f"u{c + 1} [{cu}]" for c in range(n_u)]
    for c in range(n_y):
        axes[c].set_ylabel(ylabels[c], fontsize=8)
    for c in range(n_u):
        axes[n_y + c].set_ylabel(ulabels[c], fontsize=8)
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1].set_xlabel("t [s]")
    sc = first.get("scenario", "")
    fig.suptitle(f"{env['env_id']}: responses on {sc} (seed {first.get('seed', '')})", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))
    return fig


@_figure_of("suites")
def metrics_figure(env: dict, suites: dict, plt):
    entries = env["entries"]
    panels = [(f"score {s} ({env['primary_unit']})", {r["entry"]: r["score"] for r in d["ranking"]}) for s, d in suites.items()]
    paper = suites.get("paper")
    if paper:
        scen = next((s for s in paper["scenarios"] if env.get("traces") and any(
            tr.get("scenario") == s for tr in env["traces"].values())), next(iter(paper["scenarios"]), None))
        if scen:
            sc = paper["scenarios"][scen]["entries"]
            for m in ("ci", "energy", "peak_u", "rms_ss"):
                panels.append((f"{m} on {scen} ({env['units'].get(m, '')})",
                               {e: sc[e]["stats"][m]["mean"] for e in entries if e in sc}))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.0 * len(panels) + 1, 3.6), squeeze=False)
    for ax, (title, vals) in zip(axes[0], panels):
        names = [e for e in entries if vals.get(e) is not None and np.isfinite(vals[e])]
        v = np.array([vals[e] for e in names], dtype=np.float64)
        ax.bar(range(len(names)), v, color="tab:blue")
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=60, ha="right", fontsize=7)
        ax.set_title(title, fontsize=8)
        pos = v[v > 0]
        if pos.size >= 2 and pos.max() / pos.min() > 100:
            ax.set_yscale("log")
        failed = [e for e in entries if e not in names]
        if failed:
            ax.text(0.02, 0.98, "no value: " + ", ".join(failed), transform=ax.transAxes, fontsize=6, va="top")
    fig.suptitle(f"{env['env_id']}: lower is better", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    return fig


def _save(fig, path: Path) -> None:
    plt = _plt()
    try:
        atomic.write_with(path, lambda tmp: fig.savefig(tmp, dpi=90, format="png", metadata={"Software": None}))
    finally:
        plt.close(fig)


def write_plots(out: str | Path, envs: dict) -> list[Path]:
    out = Path(out) / "plots"
    written = []
    for env in envs.values():
        if env["status"] != "ok":
            continue
        for kind, maker in (("responses", responses_figure), ("metrics", metrics_figure)):
            fig = maker(env)
            if fig is not None:
                p = out / f"{env['plant']}_{kind}.png"
                _save(fig, p)
                written.append(p)
    return written
