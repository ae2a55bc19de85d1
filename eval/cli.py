"""Thin CLI: ``smc-eval leaderboard [options]`` parses a dataclass of arguments and calls
:func:`eval.leaderboard.run_leaderboard`, then prints the ranking tables (rich);
``smc-eval site --out DIR`` rebuilds ``DIR/index.html`` (:func:`eval.site.write_site`) from an
existing results folder without running any episode; ``smc-eval curves --runs RUN_DIR ...``
scores every checkpoint of smc-train runs into learning curves (:func:`eval.curves.main`, its own
flags: ``smc-eval curves --help``; docs/curves.md)."""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
from dataclasses import dataclass, field

from smc_gym._cli import field_docs as _field_docs


@dataclass
class LeaderboardArgs:
    envs: list[str] = field(default_factory=list)
    """Env ids or plant names to evaluate (default: every env that can be made)."""
    episodes: int | None = None
    """Episodes (seeds) per stochastic scenario, an integer in [1, 1000]; deterministic scenarios
    always run once (default: each protocol's own count; 1 with --quick)."""
    suite: str = "all"
    """Which scenarios: "paper" (the paper scenarios, docs/envs.md#scenarios), "heldout"
    (randomised, held-out seeds 100000+i) or "all"."""
    policy: list[str] = field(default_factory=list)
    """User checkpoints NAME=PATH[:ENV_ID], one or more (SB3 zip, loaded without running code;
    ENV_ID may be a ...Residual-v0 id; more settings from a plain-JSON sidecar <zip>.json)."""
    out: str = "results/leaderboard"
    """Output directory (leaderboard.md/.csv/.json, index.html, plots/, cache/, trajectories/)."""
    quick: bool = False
    """Smoke run: every env and entry, one seed per scenario, shortened horizons (< 1 min)."""
    workers: int | None = None
    """Worker processes, >= 1 (default: the number of CPUs); the numbers do not depend on it."""
    resume: bool = False
    """Reuse episodes already in <out>/cache and compute only what is missing (an entry that is
    damaged, edited, older or holds impossible numbers is recomputed, with a warning)."""
    no_plots: bool = False
    """Skip the PNG figures."""
    backend: str = "local"
    """Where episodes run: "local" (a process pool on this machine) or "ray" (Ray tasks: on the
    cluster of --address, else a local Ray with --workers CPUs; needs the ray extra). The csv is
    the same either way."""
    address: str | None = None
    """Ray cluster to use with --backend ray, e.g. 10.0.0.1:6379 (default: RAY_ADDRESS if set,
    else a local Ray started for the run)."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="smc-eval", description="smc-gym evaluation")
    sub = p.add_subparsers(dest="command", required=True)
    lb = sub.add_parser("leaderboard", help="evaluate every entry on every env and write the leaderboard")
    docs = _field_docs(LeaderboardArgs)
    for f in dataclasses.fields(LeaderboardArgs):
        flag = "--" + f.name.replace("_", "-")
        h = docs.get(f.name, "")
        if f.type in ("bool", bool):
            lb.add_argument(flag, action="store_true", help=h)
        elif f.name in ("envs",):
            lb.add_argument(flag, nargs="+", default=[], help=h)
        elif f.name == "policy":
            lb.add_argument(flag, action="extend", nargs="+", default=[], metavar="NAME=PATH[:ENV_ID]", help=h)
        elif f.name in ("episodes", "workers"):
            lb.add_argument(flag, type=int, default=None, help=h)
        elif f.name == "suite":
            lb.add_argument(flag, choices=("paper", "heldout", "all"), default=f.default, help=h)
        elif f.name == "backend":
            lb.add_argument(flag, choices=("local", "ray"), default=f.default, help=h)
        elif f.name == "address":
            lb.add_argument(flag, default=None, metavar="ADDR", help=h)
        else:
            lb.add_argument(flag, default=f.default, help=h + f" (default: {f.default})")
    st = sub.add_parser("site", help="rebuild index.html (the leaderboard as a web page) of an existing results "
                        "folder, without running episodes")
    st.add_argument("--out", default="results/leaderboard", help="results folder written by `smc-eval leaderboard` "
                    "(default: results/leaderboard)")
    # parsed by eval.curves itself (main dispatches before this parser): listed here for --help
    sub.add_parser("curves", add_help=False, help="learning curves: score every checkpoint of smc-train runs on "
                   "held-out seeds (smc-eval curves --help)")
    return p


def print_tables(result, console=None) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from eval.report import _md, short_names

    con = console or Console(width=None if sys.stdout.isatty() else 160)
    for env_id, e in result.envs.items():
        if e["status"] != "ok":
            con.print(f"[yellow]{env_id}: {e['status']}[/yellow]")
            continue
        for suite, s in e["suites"].items():
            title = f"{env_id} - {suite} ({s['suite_version']}) - score = {e['primary']} [{e['primary_unit']}], lower is better"
            tab = Table(title=escape(title))
            for c in ("rank", "entry", "score") + tuple(short_names(list(s["scenarios"]))) + ("success", "status"):
                tab.add_column(escape(c), overflow="fold")
            for r in s["ranking"]:
                rk = "-" if r["rank"] is None else (f"{r['rank']}=" if r["tie"] else str(r["rank"]))
                tab.add_row(rk, escape(r["entry"]), _md(r["score"]), *[_md(r["per_scenario"].get(n)) for n in s["scenarios"]],
                            f"{r['n_success']}/{r['n_episodes']}", escape(r["status"][:160]))
            con.print(tab)
    h = result.header
    con.print(f"{result.n_tasks} episodes ({result.n_cached} from cache) in {h['wall_time_s']:.1f} s; "
              f"files in {result.out}/ (leaderboard.md, .csv, .json, index.html, plots/, animations/)")
    tm = h.get("timing")
    if tm:
        con.print(f"time split: episodes {tm['episodes_s']:.1f} s, reports and plots {tm['reports_s']:.1f} s, "
                  f"animations +{tm['animations_s']:.1f} s (rendered in {tm.get('animations_render_s', 0.0):.1f} s alongside the "
                  f"reports), page {tm['page_s']:.1f} s")


def _sigterm(signum, frame):  # a terminated run exits like Ctrl-C: old results stay intact
    raise KeyboardInterrupt


def site_main(out: str) -> int:
    """``smc-eval site --out DIR``: 0 and the page's path, or 2 when DIR holds no (readable)
    leaderboard.json."""
    import json

    from eval.site import write_site

    try:
        page = write_site(out)
    except FileNotFoundError as exc:
        print(f"smc-eval: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, AttributeError) as exc:
        print(f"smc-eval: error: {out}/leaderboard.json cannot be read as a leaderboard "
              f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})", file=sys.stderr)
        return 2
    print(page)
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["curves"]:  # smc-eval curves --runs RUN_DIR ... (eval.curves' own flags)
        from eval.curves import main as curves_main

        return curves_main(argv[1:], prog="smc-eval curves")
    ns = build_parser().parse_args(argv)
    if ns.command == "site":
        return site_main(ns.out)
    args = LeaderboardArgs(**{f.name: getattr(ns, f.name) for f in dataclasses.fields(LeaderboardArgs)})
    from eval.leaderboard import LeaderboardConfig, LeaderboardError, run_leaderboard

    cfg = LeaderboardConfig(envs=args.envs or None, episodes=args.episodes, suite=args.suite, policies=args.policy,
                            out=args.out, quick=args.quick, workers=args.workers, resume=args.resume,
                            plots=not args.no_plots, backend=args.backend, address=args.address)
    signal.signal(signal.SIGTERM, _sigterm)
    try:
        result = run_leaderboard(cfg, progress=True)
    except KeyboardInterrupt:
        print("interrupted: previous result files left intact; rerun with --resume", file=sys.stderr)
        return 130
    except LeaderboardError as exc:  # refused before any episode, or scored nothing: old results kept
        print(f"smc-eval: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return exc.exit_code
    except (ValueError, FileNotFoundError) as exc:
        print(f"smc-eval: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print_tables(result)
    return 0
