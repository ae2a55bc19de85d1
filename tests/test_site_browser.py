"""The leaderboard page in a real headless browser: Debian's Chromium driven by Playwright.

Skipped (with the reason) when the ``playwright`` package or a system Chromium
(``/usr/bin/chromium`` or ``$CHROMIUM``) is missing; the browser is never downloaded.
``SMC_SITE_SCREENSHOT=PATH`` also saves the full-page screenshot there (it is always saved
under the test's tmp dir).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from test_site import csv_entries, synthetic_leaderboard

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from site_screenshot import CHROMIUM_ARGS, chromium_path  # noqa: E402

try:
    from playwright import sync_api
except ImportError as exc:  # not installed, or broken
    pytest.skip(f"the playwright package is not importable ({exc}); pip install playwright (never "
                "`playwright install`: the system Chromium is used)", allow_module_level=True)
CHROMIUM = chromium_path()
if CHROMIUM is None:
    pytest.skip("no system Chromium (apt-get install chromium, or set $CHROMIUM)", allow_module_level=True)


@pytest.fixture(scope="module")
def site_dir(quick_leaderboard, tmp_path_factory) -> Path:
    from eval.site import write_site

    out = tmp_path_factory.mktemp("site") / "lb"
    shutil.copytree(quick_leaderboard, out)
    write_site(out)
    return out


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


class Loaded:
    def __init__(self, page, console, failed, requests):
        self.page, self.console, self.failed, self.requests = page, console, failed, requests


def open_page(browser, html: Path, width: int = 1280, height: int = 800) -> Loaded:
    ctx = browser.new_context(viewport={"width": width, "height": height})
    page = ctx.new_page()
    console, failed, requests = [], [], []
    page.on("console", lambda m: console.append((m.type, m.text)))
    page.on("pageerror", lambda e: console.append(("pageerror", str(e))))
    page.on("requestfailed", lambda r: failed.append((r.url, r.failure)))
    page.on("request", lambda r: requests.append(r.url))
    page.goto(html.resolve().as_uri())
    page.wait_for_load_state("load")
    return Loaded(page, console, failed, requests)


@pytest.fixture()
def loaded(browser, site_dir):
    L = open_page(browser, site_dir / "index.html")
    yield L
    L.page.context.close()


def test_loads_from_file_without_errors_or_requests(loaded, site_dir):
    errors = [c for c in loaded.console if c[0] in ("error", "pageerror", "warning")]
    assert not errors, errors
    assert not loaded.failed, loaded.failed
    page_url = (site_dir / "index.html").resolve().as_uri()
    assert loaded.requests == [page_url]  # nothing fetched: no CDN, no data file, no font
    assert loaded.page.evaluate("document.documentElement.classList.contains('js')")
    ids = loaded.page.eval_on_selector_all("[id]", "es => es.map(e => e.id)")
    assert len(ids) == len(set(ids)), sorted(i for i in ids if ids.count(i) > 1)[:5]


CELLS = """() => Array.from(document.querySelectorAll('table')).map(t => [t.id || t.className,
    t.tHead.rows[0].children.length, Array.from(t.tBodies).flatMap(b => Array.from(b.rows)).map(r => r.children.length)])"""


def _aligned(page) -> None:
    for tid, n, rows in page.evaluate(CELLS):
        assert rows and all(k == n for k in rows), (tid, n, rows)


def test_every_env_and_suite_table_has_every_entry(loaded, site_dir):
    _aligned(loaded.page)
    want = csv_entries(site_dir)
    assert want
    for (env_id, suite), entries in want.items():
        sel = f'section.suite[data-env="{env_id}"][data-suite="{suite}"] table.rank'
        assert loaded.page.locator(sel).count() == 1, sel
        got = loaded.page.eval_on_selector(sel, "t => Array.from(t.querySelectorAll('tbody tr:not([data-synthetic])'))"
                                                ".map(r => r.dataset.entry)")
        assert sorted(got) == sorted(entries), (env_id, suite)
        visible = loaded.page.eval_on_selector(sel, "t => Array.from(t.querySelectorAll('tbody tr:not([data-synthetic])')).filter("
                                               "r => r.offsetParent !== null).length")
        assert visible == len(entries)


def _column(page, table_sel: str, col: int) -> list[str]:
    return page.eval_on_selector(table_sel, f"t => Array.from(t.tBodies).map(b => b.rows[0].children[{col}]"
                                            ".getAttribute('data-v'))")


def _num(v: str) -> float:
    return float("inf") if v == "Infinity" else float(v)


def test_clicking_a_header_sorts_by_that_column(loaded):
    page = loaded.page
    table = "table.rank"  # the first ranking table
    heads = page.eval_on_selector(table, "t => Array.from(t.tHead.rows[0].children).map(h => h.textContent.trim())")
    col = next(i for i, h in enumerate(heads) if h.startswith("chattering"))
    before = _column(page, table, col)
    btn = page.locator(table).first.locator("thead th").nth(col).locator("button")
    btn.click()
    asc = [_num(v) for v in _column(page, table, col) if v]
    assert asc == sorted(asc) and len(asc) == len([v for v in before if v])
    assert page.locator(table).first.locator("thead th").nth(col).get_attribute("aria-sort") == "ascending"
    btn.click()
    desc = [_num(v) for v in _column(page, table, col) if v]
    assert desc == sorted(desc, reverse=True)
    # a text column: entry names alphabetically
    ecol = heads.index("entry")
    page.locator(table).first.locator("thead th").nth(ecol).locator("button").click()
    names = _column(page, table, ecol)
    assert names == sorted(names, key=lambda s: s.lower()) or names == sorted(names)
    # the rank column back: 1, 2, 3 ...
    page.locator(table).first.locator("thead th").nth(0).locator("button").click()
    ranks = [_num(v) for v in _column(page, table, 0) if v]
    assert ranks == sorted(ranks)


def test_kind_and_scenario_filters_hide_what_they_should(loaded):
    page = loaded.page
    n_smc = page.locator('table.rank tr[data-kind="smc"]').count()
    n_all = page.locator("table.rank tbody tr").count()
    assert 0 < n_smc < n_all
    page.locator('input.kind-filter[value="smc"]').uncheck()
    vis = page.eval_on_selector_all("table.rank tbody tr", "rs => rs.map(r => [r.dataset.kind, r.offsetParent !== null])")
    assert all(v == (k != "smc") for k, v in vis), vis
    lines = page.eval_on_selector_all('svg.plot .series[data-kind="smc"]',
                                      "es => es.map(e => getComputedStyle(e).display)")
    assert lines and all(d == "none" for d in lines)
    page.locator('input.kind-filter[value="smc"]').check()
    assert page.locator("table.rank tbody tr:visible").count() == n_all
    # the scenario menu of a suite with several scenarios shows only that scenario
    sec = page.locator("section.suite").filter(has=page.locator("select.scen-filter option:nth-child(3)")).first
    opts = sec.locator("select.scen-filter option").evaluate_all("os => os.map(o => o.value)")
    target = opts[1]
    sec.locator("select.scen-filter").select_option(target)
    shown = sec.locator("details.scen").evaluate_all("ds => ds.map(d => [d.dataset.scenario, d.offsetParent !== null])")
    assert all(v == (s == target) for s, v in shown), shown
    cols = sec.locator("table.rank thead th[data-scenario]").evaluate_all(
        "hs => hs.map(h => [h.dataset.scenario, h.offsetParent !== null])")
    assert cols and all(v == (s == target) for s, v in cols)
    sec.locator("select.scen-filter").select_option("")
    assert all(d.is_visible() for d in sec.locator("details.scen > summary").all())


def test_every_plot_renders_with_content(loaded, site_dir):
    page = loaded.page
    plots = page.locator("svg.plot")
    n = plots.count()
    lb = json.loads((site_dir / "leaderboard.json").read_text())
    assert n >= sum(1 for e in lb["envs"].values() if e["status"] == "ok") * 2  # errors and controls per env
    info = plots.evaluate_all("""ps => ps.map(p => {
        const r = p.getBoundingClientRect();
        const s = Array.from(p.querySelectorAll('.series'));
        const drawn = s.filter(e => (e.getAttribute('points') || e.getAttribute('d') || '').length > 10);
        return {w: r.width, h: r.height, series: drawn.length, labels: p.querySelectorAll('text.alabel').length,
                bbox: drawn.length ? drawn[0].getBBox().width : 0};
    })""")
    for i, d in enumerate(info):
        assert d["w"] > 100 and d["h"] > 50, (i, d)
        assert d["series"] >= 1 and d["bbox"] > 0, (i, d)
        assert d["labels"] == 2, (i, d)  # x and y axis labels (with units)


PANELS = """(ps) => ps.map(f => {
    const svg = f.querySelector('svg.plot'); const r = svg.getBoundingClientRect();
    const s = Array.from(svg.querySelectorAll('.series')).filter(e => (e.getAttribute('points') || '').length > 10);
    return {env: f.closest('section.suite').dataset.env, w: r.width, h: r.height, series: s.length,
            bbox: s.length ? Math.max(...s.map(e => e.getBBox().width + e.getBBox().height)) : 0,
            title: svg.textContent.slice(0, 80)};
})"""


def test_disturbance_and_usv_path_plots_render(loaded, site_dir):
    """The episodes' trajectory files (<out>/trajectories/<key>.npz of the --quick run) give
    disturbance panels on every env and the USV's paths in the plane (leader and followers)."""
    page = loaded.page
    dist = page.locator('figure.panel[data-group="disturbance"]').evaluate_all(PANELS)
    assert dist, "no disturbance panel"
    for d in dist:
        assert d["w"] > 100 and d["h"] > 50 and d["series"] >= 1 and d["bbox"] > 0, d
    lb = json.loads((site_dir / "leaderboard.json").read_text())
    ok = {e for e, v in lb["envs"].items() if v["status"] == "ok"}
    assert {d["env"] for d in dist} == ok  # every env records its disturbance
    paths = page.locator('figure.panel[data-group="paths"]').evaluate_all(PANELS)
    assert paths and all(p["env"] == "smc_gym/USVFormation-v0" for p in paths), paths
    for p in paths:  # the leader and two followers of at least one entry
        assert p["w"] > 100 and p["h"] > 50 and p["series"] >= 3 and p["bbox"] > 0, p
    assert page.locator("text=Not recorded in this results folder").count() == 0


def test_every_animation_loads(loaded, site_dir):
    """One animation per evaluated env (<out>/animations/<plant>.gif of the --quick run), in
    the env's section, embedded (a data URI: nothing fetched), decoded by the browser."""
    page = loaded.page
    page.evaluate("() => Promise.all(Array.from(document.images).map(i => i.decode().catch(() => null)))")
    info = page.locator("figure.anim img").evaluate_all("""is => is.map(i => ({
        env: i.closest('section.env').dataset.env, w: i.naturalWidth, h: i.naturalHeight, complete: i.complete,
        src: i.getAttribute('src').slice(0, 22), alt: i.alt,
        caption: i.closest('figure').querySelector('figcaption').textContent}))""")
    lb = json.loads((site_dir / "leaderboard.json").read_text())
    ok = {e for e, v in lb["envs"].items() if v["status"] == "ok"}
    assert sorted(d["env"] for d in info) == sorted(ok), info
    meta = json.loads((site_dir / "animations" / "animations.json").read_text())
    for d in info:
        assert d["complete"] and d["w"] > 0 and d["h"] > 0, d
        assert d["src"] == "data:image/gif;base64,", d
        m = meta[d["env"]]
        for word in (d["env"], m["scenario"], m["entry"]):
            assert word in d["alt"], (word, d)
        assert m["scenario"] in d["caption"] and m["entry"] in d["caption"], d


def _pixels(png: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(png) as im:
        return np.asarray(im.convert("RGB"), dtype=np.float64)


def test_full_page_screenshot_is_not_blank(loaded, tmp_path):
    png = tmp_path / "leaderboard_full.png"
    loaded.page.screenshot(path=str(png), full_page=True)
    px = _pixels(png)
    assert px.shape[0] > 2000 and px.shape[1] == 1280
    assert px.std() > 20.0  # not one colour
    assert len(np.unique(px.reshape(-1, 3)[::97], axis=0)) > 50  # text, tables, coloured plot lines
    dest = os.environ.get("SMC_SITE_SCREENSHOT")
    if dest:
        Path(dest).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(png, dest)


def test_readable_at_phone_width(browser, site_dir, tmp_path):
    L = open_page(browser, site_dir / "index.html", width=390, height=844)
    try:
        page = L.page
        over = page.evaluate("document.documentElement.scrollWidth - document.documentElement.clientWidth")
        assert over <= 1, f"the page scrolls sideways by {over}px at 390px (tables scroll in their own box)"
        w = page.eval_on_selector("svg.plot", "p => p.getBoundingClientRect().width")
        assert 300 <= w <= 390
        size = page.evaluate("parseFloat(getComputedStyle(document.body).fontSize)")
        assert size >= 13
        png = tmp_path / "phone.png"
        page.screenshot(path=str(png))
        assert _pixels(png).std() > 20.0
    finally:
        L.page.context.close()


def test_seed_rows_stay_under_their_group_when_sorted_and_collapse(browser, tmp_path):
    from eval.site import write_site

    out = tmp_path / "syn"
    out.mkdir()
    (out / "leaderboard.json").write_text(json.dumps(synthetic_leaderboard()))
    L = open_page(browser, write_site(out))
    try:
        page = L.page
        assert not [c for c in L.console if c[0] in ("error", "pageerror")]
        _aligned(page)  # the group row synthesised over the seed rows has every column
        table = page.locator("table.rank").first

        def order():
            return table.evaluate("t => Array.from(t.querySelectorAll('tbody tr')).map(r => r.dataset.entry)")

        heads = table.evaluate("t => Array.from(t.tHead.rows[0].children).map(h => h.textContent.trim())")
        for col in (heads.index("entry"), next(i for i, h in enumerate(heads) if h.startswith("score"))):
            for _ in range(2):  # ascending, then descending
                table.locator("thead th").nth(col).locator("button").click()
                rows = order()
                g = rows.index("cartpole/residual")
                assert sorted(rows[g + 1: g + 4]) == ["cartpole/residual#0", "cartpole/residual#1", "cartpole/residual#2"]
        assert page.locator('table.rank tr.child[data-entry="cartpole/residual#1"]').first.is_visible()
        table.locator("tbody.grp button.toggle").first.click()
        assert not page.locator('table.rank tr.child[data-entry="cartpole/residual#1"]').first.is_visible()
        assert page.locator('table.rank tr.group[data-entry="cartpole/residual"]').first.is_visible()
        page.locator('input.kind-filter[value="user"]').uncheck()
        assert not page.locator('table.rank tr[data-entry="my ckpt#best"]').first.is_visible()
        assert page.locator('table.rank tr[data-entry="cartpole/tsmc"]').first.is_visible()
    finally:
        L.page.context.close()
