"""Issue #6's acceptance on a training run folder, before shipping it.

    python scripts/check_acceptance.py RUN_DIR --plant qtr [--model best_model.zip] [--workers 2]

Exports ``RUN_DIR/MODEL`` (with the VecNormalize statistics saved with it) to a temporary
folder, exactly as :func:`train.export.export_policy` ships it, and scores it against its base
SMC over the whole acceptance grid (:data:`eval.acceptance.ACCEPTANCE_SETTINGS`) on the held-out
seed of the shipped evaluation, with the leaderboard's metrics: one row per setting, ratio of
the primary metric and of the chattering index, and whether it passes (<= 0.9 and <= 1.2).
"""

from __future__ import annotations

import argparse
import functools
import json
import tempfile
import time
from pathlib import Path

import smc_gym  # noqa: F401 - registers the ids
from agents.learned import ResidualPolicy
from eval.acceptance import ACCEPTANCE_SETTINGS, SHIPPED_EVAL_SEEDS, grid_eval
from train.export import export_policy


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--plant", required=True, choices=sorted(ACCEPTANCE_SETTINGS))
    ap.add_argument("--model", default="best_model.zip", help="model file inside the run folder")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--scenarios", nargs="*", help="only these paper scenarios of the grid (default: all)")
    args = ap.parse_args(argv)
    run = Path(args.run_dir)
    base = json.loads((run / "run.json").read_text())["spec"]["base"]
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        dest = export_policy(run, Path(tmp) / f"{args.plant}_residual", model_file=args.model, plant=args.plant)
        factory = functools.partial(ResidualPolicy, folder=str(dest))
        settings = [st for st in ACCEPTANCE_SETTINGS[args.plant] if not args.scenarios or st["scenario"] in args.scenarios]
        rows = grid_eval(args.plant, [factory, base], seeds=list(SHIPPED_EVAL_SEEDS), settings=settings,
                         workers=args.workers)
    res = [r for r in rows if r["policy"] is factory]
    bas = [r for r in rows if r["policy"] == base]
    print(f"## {run} ({args.model}) against {base}, seed {SHIPPED_EVAL_SEEDS}")
    print("| setting | base | residual | ratio | CI ratio | pass |\n| --- | ---: | ---: | ---: | ---: | --- |")
    n_pass, ratios = 0, []
    for r, b in zip(res, bas):
        pr, cr = r["primary"] / b["primary"], r["ci"] / b["ci"]
        ok = pr <= 0.9 and cr <= 1.2
        n_pass += ok
        ratios.append(pr)
        desc = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r["setting"].items())
        print(f"| {desc} | {b['primary']:.5g} | {r['primary']:.5g} | {pr:.3f} | {cr:.3f} | {'yes' if ok else 'no'} |")
    print(f"\n{n_pass}/{len(res)} pass; primary ratio {min(ratios):.3f}-{max(ratios):.3f}; {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
