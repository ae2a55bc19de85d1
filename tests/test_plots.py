"""The leaderboard's PNG figures (:mod:`eval.plots`) on a small synthetic leaderboard (no
episodes run): shape, log error axes, chattering controls apart, falls marked, units on
every axis, no overlapping text in the metrics chart."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from eval import plots  # noqa: E402

UNIT = re.compile(r"\[[^\]]+\]|\([^)]+\)")
ENTRIES = ["qtr/smooth", "qtr/chatter", "qtr/fell", "qtr/broken"]
METRICS = ("ci", "energy", "peak_u", "rms_ss")


def _trace(t: np.ndarray, e_decay: float, u: np.ndarray, seed: int = 0) -> dict:
    e0 = 10.0 * np.exp(-e_decay * t)  # spans decades: log axis
    e1 = 1.0 + 0.5 * np.sin(3 * t)  # within one decade: linear axis
    y = np.stack([e0, e1], axis=1)
    return {"scenario": "qtr_step", "seed": seed, "t": t.tolist(), "y": y.tolist(), "r": np.zeros_like(y).tolist(),
            "tu": t[:-1].tolist(), "u": u.tolist(), "ylabels": ["phi [deg]", "theta [deg]"],
            "ulabels": ["L [N m]", "M [N m]"], "names": ["phi", "theta"]}


def _record(ci: float, success: float, n_ok: int = 1, value: float | None = 1.0) -> dict:
    stats = {m: {"mean": (ci if m == "ci" else value) if n_ok else None, "n": n_ok} for m in METRICS}
    return {"n_episodes": 1, "n_ok": n_ok, "n_errors": 1 - n_ok, "n_success": int(success) if n_ok else 0,
            "stats": stats, "episodes": [{"seed": 0, "status": "ok" if n_ok else "error",
                                          "metrics": {"ci": ci, "success": success} if n_ok else {}}]}


@pytest.fixture(scope="module")
def env() -> dict:
    t = np.linspace(0.0, 2.0, 401)
    smooth = np.stack([np.cos(t[:-1]), np.sin(t[:-1])], axis=1)
    chatter = 5.0 * np.sign(np.sin(400 * t[:-1]))[:, None] * np.ones((1, 2))
    tf = t[t <= 0.6]  # the fallen episode stops early
    traces = {
        "qtr/smooth": _trace(t, 4.0, smooth),
        "qtr/chatter": _trace(t, 3.0, chatter),
        "qtr/fell": _trace(tf, -2.0, np.stack([tf[:-1], -tf[:-1]], axis=1)),
    }
    entries = {"qtr/smooth": _record(10.0, 1.0, value=0.5), "qtr/chatter": _record(2000.0, 1.0, value=3000.0),
               "qtr/fell": _record(12.0, 0.0, value=2.0), "qtr/broken": _record(11.0, 0.0, n_ok=0, value=None)}

    def ranking(scores: dict) -> list[dict]:
        rows = []
        for k, (e, s) in enumerate(scores.items()):
            n_err = int(e == "qtr/broken")
            rows.append({"entry": e, "score": s, "n_episodes": 1, "n_errors": n_err,
                         "n_success": 0 if e in ("qtr/fell", "qtr/broken") else 1,
                         **({"rank": k + 1} if not n_err else {})})
        return rows

    scores = {"qtr/smooth": 0.8, "qtr/chatter": 1.5, "qtr/fell": 900.0, "qtr/broken": None}
    return {
        "env_id": "smc_gym/QTRAttitude-v0", "plant": "qtr", "status": "ok", "primary": "ise",
        "primary_unit": "deg^2 s", "entries": list(ENTRIES),
        "units": {"ci": "N m/s", "energy": "(N m)^2 s", "peak_u": "N m", "rms_ss": "deg"},
        "suites": {
            "paper": {"ranking": ranking(scores), "scenarios": {"qtr_step": {"seeds": [0], "entries": entries}}},
            "heldout": {"ranking": ranking({**scores, "qtr/smooth": float("nan")}), "scenarios": {}},
        },
        "traces": traces,
    }


@pytest.fixture(scope="module")
def responses(env):
    fig = plots.responses_figure(env)
    yield fig
    plots.plt().close(fig)


@pytest.fixture(scope="module")
def metrics(env):
    fig = plots.metrics_figure(env)
    fig.canvas.draw()
    yield fig
    plots.plt().close(fig)


def _panels(fig) -> list:
    return [ax for ax in fig.axes if ax.get_visible() and ax.axison]


def _by_title(fig, text: str) -> list:
    return [ax for ax in _panels(fig) if text in ax.get_title()]


def test_pngs_written_with_sane_aspect(env, tmp_path):
    from PIL import Image

    written = plots.write_plots(tmp_path, {env["env_id"]: env})
    assert sorted(p.name for p in written) == ["qtr_metrics.png", "qtr_responses.png"]
    for p in written:
        w, h = Image.open(p).size
        assert max(w / h, h / w) <= 3.0, (p.name, w, h)
        assert min(w, h) >= 400, (p.name, w, h)  # big enough for 9 pt text at 100 dpi


def test_errors_are_plotted_log_where_they_span_decades(responses):
    (phi,) = _by_title(responses, "error phi")
    (theta,) = _by_title(responses, "error theta")
    assert phi.get_yscale() == "log" and "|e|" in phi.get_ylabel()
    assert theta.get_yscale() == "linear" and "y − r" in theta.get_ylabel()
    # errors, not states over references: no reference line, every plotted y is e = y - r
    line = next(ln for ln in theta.get_lines() if ln.get_label() == "qtr/smooth")
    t = np.linspace(0.0, 2.0, 401)
    np.testing.assert_allclose(line.get_ydata(), 1.0 + 0.5 * np.sin(3 * t))


def test_chattering_controls_have_their_own_panels(responses):
    chat = _by_title(responses, "chattering")
    others = _by_title(responses, "others")
    assert len(chat) == 2 and len(others) == 2
    for ax in chat:
        assert {ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")} == {"qtr/chatter"}
    for ax in others:
        labels = {ln.get_label() for ln in ax.get_lines()}
        assert "qtr/chatter" not in labels and {"qtr/smooth", "qtr/fell"} <= labels


def test_fallen_entry_is_marked(responses):
    panels = [ax for ax in _panels(responses) if "chattering" not in ax.get_title()]
    assert len(panels) == 4  # 2 errors, 2 controls of the other entries
    for ax in panels:
        marks = [a for a in ax.get_lines() if a.get_gid() == "fall:qtr/fell"]
        assert len(marks) == 1 and marks[0].get_marker() == "X"
        assert float(marks[0].get_xdata()[0]) <= 0.6 + 1e-9
    others = [a for ax in _panels(responses) for a in ax.get_lines() if (a.get_gid() or "").startswith("fall:")]
    assert {a.get_gid() for a in others} == {"fall:qtr/fell"}
    legend = next(ax for ax in responses.axes if ax.get_gid() == "legend").get_legend()
    texts = [t.get_text() for t in legend.get_texts()]
    assert any(t.startswith("qtr/fell (fell at t = 0.6 s)") for t in texts), texts


@pytest.mark.parametrize("which", ["responses", "metrics"])
def test_every_axis_has_a_label_with_unit(which, request):
    fig = request.getfixturevalue(which)
    panels = _panels(fig)
    assert panels
    for ax in panels:
        assert UNIT.search(ax.get_xlabel()), (ax.get_title(), ax.get_xlabel())
        if which == "responses":
            assert UNIT.search(ax.get_ylabel()), (ax.get_title(), ax.get_ylabel())
    if which == "metrics":  # the category axis, named once per row (shared)
        firsts = [ax for ax in panels if ax.get_subplotspec().is_first_col()]
        assert firsts and all(ax.get_ylabel() for ax in firsts)


def _texts(fig) -> list:
    """Every drawn text of ``fig`` (tick labels outside the view are listed by matplotlib, not drawn)."""
    out = [t for t in fig.texts if t.get_visible() and t.get_text()]
    for ax in _panels(fig):
        out += [ax.title, ax.xaxis.label, ax.yaxis.label, ax.xaxis.get_offset_text(), ax.yaxis.get_offset_text()]
        out += list(ax.texts)
        for axis, labels in ((ax.xaxis, ax.get_xticklabels()), (ax.yaxis, ax.get_yticklabels())):
            lo, hi = sorted(axis.get_view_interval())
            k = 0 if axis is ax.xaxis else 1
            out += [t for t in labels if lo * (1 - 1e-9) - 1e-12 <= t.get_position()[k] <= hi * (1 + 1e-9) + 1e-12]
    for leg in list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]:
        out += list(leg.get_texts())
    return list({id(t): t for t in out if t.get_visible() and t.get_text().strip()}.values())


def test_metrics_text_never_overlaps(metrics):
    r = metrics.canvas.get_renderer()
    texts = _texts(metrics)
    assert len(texts) > 30
    boxes = [(t.get_text(), t.get_window_extent(r)) for t in texts]
    for (a, ba), (b, bb) in itertools.combinations(boxes, 2):
        assert not ba.overlaps(bb), f"{a!r} overlaps {b!r}"
    # value labels stay inside their own panel; font sizes legible
    for ax in _panels(metrics):
        box = ax.get_window_extent(r)
        for t in ax.texts:
            tb = t.get_window_extent(r)
            assert box.x0 <= tb.x0 and tb.x1 <= box.x1, (ax.get_title(), t.get_text())
    assert min(t.get_fontsize() for t in texts) >= 9.0


def test_metrics_label_missing_values_and_falls(metrics):
    panels = _panels(metrics)
    assert len(panels) == 6  # 2 suite scores + 4 metrics of the plot scenario
    assert panels[0].get_title().startswith("score, paper")
    for ax in panels:
        labels = [t.get_text() for t in ax.texts]
        assert sum(t.startswith("no value") for t in labels) >= 1, (ax.get_title(), labels)
    heldout = _by_title(metrics, "heldout")[0]
    assert "no value (NaN)" in [t.get_text() for t in heldout.texts]
    paper = panels[0]
    assert any("fell 1/1" in t.get_text() and t.get_text().startswith("#3") for t in paper.texts)
    assert any(p.get_gid() == "fell:qtr/fell" and p.get_hatch() for p in paper.patches)
    ci = _by_title(metrics, "chattering index")[0]
    assert ci.get_xscale() == "log"  # 10 .. 2000: more than two decades
    # entries in the paper ranking's order, best at the top
    assert [t.get_text() for t in panels[0].get_yticklabels()] == ENTRIES


def test_nothing_to_draw_gives_no_figure(env):
    assert plots.responses_figure({**env, "traces": {}}) is None
    assert plots.metrics_figure({**env, "suites": {}}) is None


def test_png_rules_are_the_pages(env):
    """One copy of the plotting rules (eval.plot_rules) serves the page and the PNGs."""
    from eval import plot_rules as R
    from eval import site_plots, site_tables
    from eval.site_traces import _trace_from_cache

    assert site_plots._use_log is R.use_log and site_plots._chattering is R.chattering
    assert site_tables._split_label is R.split_label
    names = ["a/x", "a/x#0", "a/x#1", "b/y", "c/z#2", "b/y#0"] + [f"p{i}/q" for i in range(9)]
    assert site_plots._style({"entries": names}) == R.styles(names)
    assert R.styles(names)["a/x#1"][0] == R.styles(names)["a/x"][0] != R.styles(names)["b/y"][0]
    assert [R.split_label(lab) for lab in ["phi [deg]", "u", "z [m|rad] "]] == [("phi", "deg"), ("u", ""), ("z", "m|rad")]
    assert R.use_log([np.geomspace(1e-4, 1, 30)]) and not R.use_log([np.arange(5.0)]) and not R.use_log([np.ones(20)])
    traces = {e: _trace_from_cache(tr, e, tr["seed"]) for e, tr in env["traces"].items()}
    sc = env["suites"]["paper"]["scenarios"]["qtr_step"]
    assert R.chattering(traces, sc) == {"qtr/chatter"}
    no_ci = {"entries": {}}  # from the traces' total variation per second instead
    assert R.chattering(traces, no_ci) == {"qtr/chatter"}
