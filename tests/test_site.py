"""The leaderboard web page (eval.site) and the trajectory files (eval.trajectories), without a
browser (tests/test_site_browser.py drives the page in Chromium).

``quick_leaderboard`` is the session-scoped fixture of tests/conftest.py: the folder of the
session's one ``smc-eval leaderboard --quick`` run (shared with tests/test_leaderboard.py and
tests/test_site_browser.py); ``SMC_TEST_QUICK_LEADERBOARD=DIR`` reuses an existing results
folder instead (copied, so nothing is written into it).
"""

from __future__ import annotations

import copy
import csv
import json
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from eval import site, trajectories

ROOT = Path(__file__).resolve().parents[1]


def csv_entries(out: Path) -> dict[tuple[str, str], list[str]]:
    """(env_id, suite) -> the entries of leaderboard.csv's score rows, in rank order."""
    res: dict[tuple[str, str], list[str]] = {}
    with open(out / "leaderboard.csv", newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row["scenario"] == "*" and row["metric"] == "score":
                res.setdefault((row["env_id"], row["suite"]), []).append(row["entry"])
    return res


class _Tables(HTMLParser):
    """Ranking tables of a page: (data-env, data-suite of the section) -> data-entry of rows."""

    def __init__(self) -> None:
        super().__init__()
        self.section: dict | None = None
        self.in_rank = False
        self.tables: dict[tuple[str, str], list[str]] = {}
        self.srcs: list[str] = []
        self.hrefs: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section" and "suite" in (a.get("class") or "").split():
            self.section = a
        elif tag == "table" and "rank" in (a.get("class") or "").split() and self.section:
            self.in_rank = True
            self.tables[(self.section["data-env"], self.section["data-suite"])] = []
        elif tag == "tr" and self.in_rank and "data-entry" in a and not a.get("data-synthetic"):
            self.tables[(self.section["data-env"], self.section["data-suite"])].append(a["data-entry"])
        for k in ("src",):
            if k in a:
                self.srcs.append(a[k])
        if tag == "a" and "href" in a:
            self.hrefs.append(a["href"])

    def handle_endtag(self, tag):
        if tag == "table":
            self.in_rank = False


def parse(page: str) -> _Tables:
    p = _Tables()
    p.feed(page)
    return p


# ------------------------------------------------------------------------- trajectories
def test_trajectory_roundtrip_decimates_and_loads_without_pickle(tmp_path):
    n = 5001
    t = np.linspace(0.0, 10.0, n)
    e = np.stack([np.sin(t), np.exp(-t)], axis=1)
    u = np.cos(t[:-1])[:, None]  # K actions for K+1 instants
    d = 0.1 * np.ones((n, 1))
    xy = np.stack([np.stack([t, np.sin(t)], 1), np.stack([t, np.sin(t) - 1], 1)], axis=1)
    tr = trajectories.make(t, e, u, d, error_labels=["theta [rad]", "x [m]"], control_labels=["u [N]"],
                           disturbance_labels=["d [N]"], terminated=True, xy=xy, xy_labels=["leader", "follower 1"],
                           meta={"env_id": "smc_gym/USVFormation-v0", "entry": "usv/residual#0", "seed": 3})
    assert tr.t.size == trajectories.POINTS and tr.t[0] == 0.0 and tr.t[-1] == 10.0
    assert tr.control.shape == (trajectories.POINTS, 1) and tr.control[-1, 0] == pytest.approx(np.cos(t[-2]))
    key = "ab" * 32
    p = trajectories.save_for_task(tmp_path, key, tr)
    assert p == tmp_path / "trajectories" / f"{key}.npz"
    with np.load(p, allow_pickle=False) as z:  # plain arrays only
        assert {"t", "error", "control", "disturbance", "meta", "xy", "xy_labels"} <= set(z.files)
    back = trajectories.load_for_task(tmp_path, key)
    np.testing.assert_array_equal(back.t, tr.t)
    np.testing.assert_array_equal(back.error, tr.error)
    np.testing.assert_array_equal(back.xy, tr.xy)
    assert back.error_labels == ["theta [rad]", "x [m]"] and back.control_labels == ["u [N]"]
    assert back.terminated is True and back.meta["entry"] == "usv/residual#0" and back.xy_labels[0] == "leader"
    assert back.xy_ref is None
    assert trajectories.load_for_task(tmp_path, "cd" * 32) is None
    # short episodes are kept whole; no disturbance is a (N, 0) array
    short = trajectories.make(t[:50], e[:50], u[:49])
    assert short.t.size == 50 and short.disturbance.shape == (50, 0)
    trajectories.save(tmp_path / "s.npz", short)
    assert trajectories.load(tmp_path / "s.npz").disturbance.shape == (50, 0)


def test_trajectory_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError):
        trajectories.path_for(tmp_path, "../x")
    with pytest.raises(ValueError):
        trajectories.path_for(tmp_path, "cartpole/residual#0")
    with pytest.raises(ValueError):
        trajectories.make(np.arange(10.0), np.zeros((7, 1)), np.zeros((9, 1)))
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="not a trajectory"):
        trajectories.load(tmp_path / "other.npz")
    idx = trajectories.decimation_index(1000, 10)
    assert idx[0] == 0 and idx[-1] == 999 and idx.size == 10 and np.all(np.diff(idx) > 0)


# --------------------------------------------------------------------- page from data
def _stats(vals):
    a = np.asarray(vals, dtype=float)
    std = float(a.std()) if np.all(np.isfinite(a)) else 0.0
    return {"mean": float(a.mean()), "std": std, "min": float(a.min()), "max": float(a.max()), "n": int(a.size)}


def synthetic_leaderboard() -> dict:
    """A small leaderboard.json: a cart-pole env with an SMC baseline, a learned entry with
    three seed entries ``cartpole/residual#k`` and a user checkpoint; 4 episodes per scenario."""
    entries = ["cartpole/tsmc", "cartpole/residual#0", "cartpole/residual#1", "cartpole/residual#2", "my ckpt#best"]
    metrics = ["iae", "ci", "energy", "settling_time", "success"]
    scen = {}
    rng = np.random.default_rng(0)
    for s in ("cartpole_paper_case1", "cartpole_paper_case2"):
        ents = {}
        for i, e in enumerate(entries):
            eps = []
            for k in range(4):
                m = {"iae": 0.1 * (i + 1) + 0.01 * rng.random(), "ci": 10.0 * (i + 1), "energy": 5.0,
                     "settling_time": "inf" if e == "cartpole/tsmc" else 1.0 + k, "success": 0.0 if (e == "my ckpt#best" and k == 0) else 1.0}
                eps.append({"seed": 200000 + k, "status": "ok", "error": "", "metrics": m})
            st = {m_: _stats([float(ep["metrics"][m_]) for ep in eps]) for m_ in metrics}
            ents[e] = {"n_episodes": 4, "n_ok": 4, "n_errors": 0, "n_success": int(sum(ep["metrics"]["success"] for ep in eps)),
                       "error": "", "stats": st, "episodes": eps}
        scen[s] = {"version": "1", "seeds": [200000, 200001, 200002, 200003], "stochastic": True, "entries": ents}
    ranking = []
    for i, e in enumerate(entries):
        per = {s: scen[s]["entries"][e]["stats"]["iae"]["mean"] for s in scen}
        n_s = sum(scen[s]["entries"][e]["n_success"] for s in scen)
        ranking.append({"entry": e, "score": float(np.mean(list(per.values()))), "n_episodes": 8, "n_errors": 0,
                        "n_success": n_s, "success_rate": n_s / 8, "error": "", "per_scenario": per,
                        "rank": i + 1, "tie": False, "status": "ok"})
    env = {"env_id": "smc_gym/CartPole-v0", "plant": "cartpole", "title": "Inverted pendulum on a cart (test)",
           "status": "ok", "primary": "iae", "primary_definition": "IAE", "primary_unit": "rad s",
           "units": {"iae": "rad s", "ci": "N/s", "energy": "N^2 s", "settling_time": "s", "success": "-"},
           "metrics": metrics, "entries": entries,
           "suites": {"paper": {"suite_version": "cartpole-paper-v1", "missing_scenarios": [], "scenarios": scen,
                                "ranking": ranking}}}
    return {"protocol": {"commit": "0123456789abcdef", "package_version": "0.1.0", "date": "2026-01-01 00:00:00 UTC",
                         "suite": "paper", "quick": False, "episodes_arg": 4, "n_episodes": 40,
                         "seeds": {"paper": "200000 + i", "heldout": "100000 + i", "training_seed_range": [0, 999]}},
            "envs": {"smc_gym/CartPole-v0": env}}


def _write_cache(out: Path, key: str, lb: dict, entry: str, scen: str, seed: int, metrics: dict, n: int = 50,
                 suite_version: str = "cartpole-paper-v1") -> None:
    t = np.linspace(0, 3, n)
    tr = {"t": t.tolist(), "y": np.exp(-t)[:, None].tolist(), "r": np.zeros((n, 1)).tolist(), "tu": t[:-1].tolist(),
          "u": np.sin(40 * t[:-1])[:, None].tolist(), "ylabels": ["theta [rad]"], "ulabels": ["u [N]"], "names": ["theta"]}
    task = {"env_id": "smc_gym/CartPole-v0", "suite": "paper", "suite_version": suite_version, "scenario": scen,
            "entry": entry, "seed": seed, "record": True}
    (out / "cache").mkdir(parents=True, exist_ok=True)
    (out / "cache" / f"{key}.json").write_text(json.dumps({"key": key, "task": task, "status": "ok", "metrics": metrics,
                                                           "trace": tr}))


def test_page_from_synthetic_data_groups_seeds_kinds_ci_and_traces(tmp_path):
    lb = synthetic_leaderboard()
    out = tmp_path / "res"
    out.mkdir()
    (out / "leaderboard.json").write_text(json.dumps(lb))
    (out / "leaderboard.csv").write_text("env_id\n")
    env = lb["envs"]["smc_gym/CartPole-v0"]
    sc = env["suites"]["paper"]["scenarios"]["cartpole_paper_case2"]
    for i, e in enumerate(["cartpole/tsmc", "cartpole/residual#0"]):
        _write_cache(out, f"{i:064x}", lb, e, "cartpole_paper_case2", 200000, sc["entries"][e]["episodes"][0]["metrics"])
    # stale: other metrics (other code) -> never plotted
    stale = dict(sc["entries"]["cartpole/residual#1"]["episodes"][0]["metrics"], iae=123.0)
    _write_cache(out, "f" * 64, lb, "cartpole/residual#1", "cartpole_paper_case2", 200000, stale)
    # a trajectory file with disturbance and x-y paths beats the cache trace of its task
    t = np.linspace(0, 3, 200)
    z = trajectories.make(t, np.exp(-t)[:, None], np.cos(t)[:, None], 0.2 * np.sin(t)[:, None],
                          error_labels=["theta [rad]"], control_labels=["u [N]"], disturbance_labels=["d [N]"],
                          xy=np.stack([np.stack([t, t], 1), np.stack([t, t - 1], 1)], 1), xy_labels=["leader", "follower 1"])
    trajectories.save_for_task(out, f"{1:064x}", z)

    traces = site.collect_traces(out, lb)
    got = traces[("smc_gym/CartPole-v0", "paper", "cartpole_paper_case2")]
    assert set(got) == {"cartpole/tsmc", "cartpole/residual#0"}
    assert got["cartpole/residual#0"].source == "npz" and got["cartpole/tsmc"].source == "cache"

    p = site.write_site(out)
    assert p == out / "index.html"
    page = p.read_text(encoding="utf-8")
    tables = parse(page).tables
    rows = tables[("smc_gym/CartPole-v0", "paper")]
    # the group row (synthesised over the seed rows) and every seed row, in the page as loaded
    assert rows == ["cartpole/tsmc", "cartpole/residual#0", "cartpole/residual#1", "cartpole/residual#2", "my ckpt#best"]
    assert 'data-entry="cartpole/residual" data-synthetic="1"' in page
    assert 'class="child"' in page and "3 seeds, mean" in page
    assert 'data-kind="user" data-entry="my ckpt#best"' in page
    assert page.count('data-kind="residual"') >= 4 and 'data-kind="smc" data-entry="cartpole/tsmc"' in page
    assert "95% CI" in page and 'class="ci">±' in page  # 4 episodes: confidence intervals shown
    assert "∞" in page  # an infinite settling time
    assert "paths in the plane" in page and "disturbance d" in page  # from the trajectory file
    # self-contained: no external resources, no network
    ps = parse(page)
    assert not ps.srcs
    assert all(not h.startswith(("http:", "https:", "//")) for h in ps.hrefs)
    assert "<link" not in page and "@import" not in page and "url(http" not in page
    assert all(h.startswith("#") or "#" not in h for h in ps.hrefs)  # a '#' in a file link is escaped
    assert oct(p.stat().st_mode & 0o777) == "0o644"


def test_chattering_entries_are_bands_and_falls_are_marked(tmp_path):
    lb = synthetic_leaderboard()
    env = lb["envs"]["smc_gym/CartPole-v0"]
    sc = env["suites"]["paper"]["scenarios"]["cartpole_paper_case2"]
    sc["entries"]["cartpole/tsmc"]["episodes"][0]["metrics"]["ci"] = 1e4  # >> 5 x the median
    sc["entries"]["my ckpt#best"]["episodes"][0]["metrics"]["success"] = 0.0
    out = tmp_path / "res"
    out.mkdir()
    (out / "leaderboard.json").write_text(json.dumps(lb))
    for i, e in enumerate(["cartpole/tsmc", "cartpole/residual#0", "my ckpt#best"]):
        _write_cache(out, f"{i:064x}", lb, e, "cartpole_paper_case2", 200000, sc["entries"][e]["episodes"][0]["metrics"],
                     n=30 if e == "my ckpt#best" else 50)
    page = site.write_site(out).read_text(encoding="utf-8")
    assert 'class="band series" data-entry="cartpole/tsmc"' in page
    assert 'class="line series" data-entry="cartpole/residual#0"' in page
    assert 'class="fall series" data-entry="my ckpt#best"' in page and "ended at t" in page


def test_entry_kinds_and_links():
    reg = {"cartpole/tsmc", "cartpole/residual", "cartpole/rl"}
    assert site.entry_kind("cartpole/tsmc", "cartpole", reg) == "smc"
    assert site.entry_kind("cartpole/residual#3", "cartpole", reg) == "residual"
    assert site.entry_kind("cartpole/rl#0", "cartpole", reg) == "rl"
    assert site.entry_kind("mine", "cartpole", reg) == "user"
    assert site.entry_kind("cartpole/mine", "cartpole", reg) == "user"
    assert site.entry_kind("cartpole/other_smc", "cartpole", None) == "smc"
    assert site.href("trajectories/cartpole/residual#0.npz") == "trajectories/cartpole/residual%230.npz"
    assert site.href("a b?.png") == "a%20b%3F.png"
    assert site.slug("row", "cartpole/residual#0") != site.slug("row", "cartpole/residual-0")
    assert "#" not in site.slug("row", "cartpole/residual#0")
    m, ci, n = site.stat_ci({"mean": 1.0, "std": 0.5, "n": 5})
    assert m == 1.0 and n == 5 and ci == pytest.approx(2.776 * 0.5 / 2.0)
    assert site.stat_ci({"mean": 1.0, "std": 0.0, "n": 1})[1] is None
    assert site.stat_ci({"mean": 1.0, "n": 5, "ci95": 0.25})[1] == 0.25


def test_missing_results_folder_is_an_error(tmp_path, capsys):
    with pytest.raises(FileNotFoundError):
        site.write_site(tmp_path)
    assert site.main(["--out", str(tmp_path)]) == 2
    assert "no leaderboard" in capsys.readouterr().err


# ---------------------------------------------------------------- page from a quick run
def test_quick_page_has_every_env_suite_and_entry(quick_leaderboard, tmp_path):
    out = tmp_path / "lb"
    shutil.copytree(quick_leaderboard, out)
    proc = subprocess.run([sys.executable, "-m", "eval.site", "--out", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    page = (out / "index.html").read_text(encoding="utf-8")
    tables = parse(page).tables
    want = csv_entries(out)
    assert want and set(tables) == set(want)
    for k, entries in want.items():
        assert sorted(tables[k]) == sorted(entries), k
    lb = json.loads((out / "leaderboard.json").read_text())
    traces = site.collect_traces(out, lb)
    for env_id, env in lb["envs"].items():  # every env has its recorded episodes plotted
        if env["status"] == "ok":
            assert any(k[0] == env_id and v for k, v in traces.items()), env_id
    assert page.count('<svg class="plot"') >= 4
    assert "http://" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "")
    # other code's traces are not plotted: change every cached metric, no trace is accepted
    lb2 = copy.deepcopy(lb)
    for env in lb2["envs"].values():
        for s in env.get("suites", {}).values():
            for sc in s["scenarios"].values():
                for v in sc["entries"].values():
                    for ep in v["episodes"]:
                        ep["metrics"] = {k: (x * 1.5 if isinstance(x, float) and x else x) for k, x in ep["metrics"].items()}
    assert not any(site.collect_traces(out, lb2).values())


def test_smc_eval_site_rebuilds_the_same_page(quick_leaderboard, tmp_path, capsys):
    """``smc-eval leaderboard`` wrote index.html; ``smc-eval site --out DIR`` rebuilds it, byte
    for byte, from the results folder alone (no episode runs: the cache is not touched)."""
    from eval import cli

    out = tmp_path / "lb"
    shutil.copytree(quick_leaderboard, out)
    first = (out / "index.html").read_bytes()
    cache = {f.name: f.stat().st_mtime_ns for f in (out / "cache").iterdir()}
    (out / "index.html").unlink()
    assert cli.main(["site", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out / "index.html")
    assert (out / "index.html").read_bytes() == first
    assert {f.name: f.stat().st_mtime_ns for f in (out / "cache").iterdir()} == cache
    # every trajectory file of the run is referenced (with its sha256) by its cache entry
    entries = [json.loads(f.read_text()) for f in (out / "cache").glob("*.json")]
    refs = {d["trajectory"]["file"] for d in entries if d["status"] == "ok"}
    assert refs == {f"trajectories/{p.name}" for p in (out / "trajectories").glob("*.npz")}


def test_smc_eval_site_without_a_leaderboard_exits_2(tmp_path, capsys):
    from eval import cli

    assert cli.main(["site", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no leaderboard" in err and "leaderboard.json" in err
    (tmp_path / "leaderboard.json").write_text("{not json")
    assert cli.main(["site", "--out", str(tmp_path)]) == 2
    assert "cannot be read" in capsys.readouterr().err
    assert not (tmp_path / "index.html").exists()


def test_quick_trajectories_have_the_documented_keys(quick_leaderboard):
    """One npz per episode of the quick run, with t, error, control, disturbance, labels,
    terminated, meta; the USV's also the paths (leader first) and the followers' slots."""
    lb = json.loads((quick_leaderboard / "leaderboard.json").read_text())
    n = sum(len(v["episodes"]) for e in lb["envs"].values() for s in e.get("suites", {}).values()
            for sc in s["scenarios"].values() for v in sc["entries"].values())
    files = sorted((quick_leaderboard / "trajectories").glob("*.npz"))
    assert len(files) == n
    seen = set()
    for f in files:
        with np.load(f, allow_pickle=False) as z:
            keys = set(z.files)
            meta = json.loads(str(z["meta"]))
            assert meta["key"] == f.stem and meta["env_id"] in lb["envs"]
            assert {"t", "error", "control", "disturbance", "error_labels", "control_labels", "disturbance_labels",
                    "terminated", "meta"} <= keys
            N = z["t"].size
            assert 2 <= N <= trajectories.POINTS and z["error"].shape[0] == z["control"].shape[0] == N
            assert z["disturbance"].shape[0] == N and z["disturbance"].shape[1] == z["disturbance_labels"].size > 0
            if meta["env_id"] == "smc_gym/USVFormation-v0":
                assert z["xy"].shape == (N, 3, 2) and z["xy_ref"].shape == (N, 3, 2)
                assert z["xy_labels"].tolist() == ["leader", "follower 1", "follower 2"]
            else:
                assert "xy" not in keys
        seen.add(meta["env_id"])
    assert seen == {e for e, v in lb["envs"].items() if v["status"] == "ok"}


def test_quick_animations_one_per_env_small_and_kept_by_smc_eval_site(quick_leaderboard, tmp_path):
    """<out>/animations/<plant>.gif per evaluated env: the paper suite's first scenario and seed
    under its best-ranked (non-user) entry, small in --quick; ``smc-eval site`` embeds the
    existing files without re-rendering them, and builds the page without them too."""
    from PIL import Image

    from eval import cli
    from eval.protocol import PROTOCOLS
    from eval.site_common import _registered, entry_kind

    out = tmp_path / "lb"
    shutil.copytree(quick_leaderboard, out)
    lb = json.loads((out / "leaderboard.json").read_text())
    meta = json.loads((out / "animations" / "animations.json").read_text())
    ok = {e: v for e, v in lb["envs"].items() if v["status"] == "ok"}
    assert set(meta) == set(ok)
    for env_id, m in meta.items():
        paper = ok[env_id]["suites"]["paper"]
        first = next(x for x in PROTOCOLS[env_id].paper if x in paper["scenarios"])
        assert m["scenario"] == first and m["seed"] == paper["scenarios"][first]["seeds"][0] == 200000
        ranked = [r for r in paper["ranking"] if r["rank"] is not None
                  and entry_kind(r["entry"], ok[env_id]["plant"], _registered()) != "user"]
        best = min(ranked, key=lambda r: (r["rank"], "#" in r["entry"], r["entry"]))
        assert m["entry"] == best["entry"] or m["fallbacks"], (m, best)
        gif = out / "animations" / m["file"]
        assert gif.name == f"{ok[env_id]['plant']}.gif" and 0 < gif.stat().st_size < 400_000, m
        with Image.open(gif) as im:
            assert im.format == "GIF" and im.size == (m["width"], m["height"]) and im.n_frames == m["frames"] > 10
    page = (out / "index.html").read_text(encoding="utf-8")
    assert page.count('<figure class="anim"><img src="data:image/gif;base64,') == len(meta)
    stamps = {f.name: f.stat().st_mtime_ns for f in (out / "animations").iterdir()}
    (out / "index.html").unlink()
    assert cli.main(["site", "--out", str(out)]) == 0
    assert (out / "index.html").read_text(encoding="utf-8") == page  # same page, animations not re-rendered
    assert {f.name: f.stat().st_mtime_ns for f in (out / "animations").iterdir()} == stamps
    shutil.rmtree(out / "animations")
    assert cli.main(["site", "--out", str(out)]) == 0
    assert '<figure class="anim">' not in (out / "index.html").read_text(encoding="utf-8")
    assert "animation" not in (out / "leaderboard.csv").read_text()


def test_score_cell_shows_the_bootstrap_interval_as_it_is():
    """A bootstrap interval is not symmetric about the mean: the cell shows [lo, hi], not ±."""
    from eval.site_tables import _cell

    html = _cell(1.0, interval=(0.5, 2.0))
    assert "[0.5, 2]" in html and "±" not in html and "bootstrap confidence interval [0.5, 2]" in html
    assert "±" in _cell(1.0, 0.25, 4) and "[" not in _cell(1.0, 0.25, 4).split(">", 1)[1]
