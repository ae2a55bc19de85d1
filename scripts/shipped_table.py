"""The README's table of the shipped learned policies against their base SMC, from the recorded evaluations.

    python scripts/shipped_table.py

Reads ``agents/trained/<plant>_{residual,rl}/eval.json`` (written by
:func:`eval.acceptance.record_shipped_eval`, reproduced by tests/test_shipped_policies.py) and
``run.json``, and prints, per env: the base SMC, the residual and the pure-RL policy with the
grid means of the primary metric and of the chattering index on the seed they share, the
acceptance count of the residual (primary <= 0.9 x base and CI <= 1.2 x base on every row),
training steps and wall time (the warm start's expert steps and time included).
"""

from __future__ import annotations

import json

import numpy as np

from agents.learned import TRAINED_DIR

PLANTS = ("cartpole", "qtr", "hover", "usv")
LABELS = {"cartpole": "cart-pole (IAE, rad s)", "qtr": "QTR (ISE, deg^2 s)", "hover": "hover (MQE, deg^2)",
          "usv": "USV (IAE_z, m s)"}


def _load(plant: str, kind: str):
    d = TRAINED_DIR / f"{plant}_{kind}"
    if not (d / "eval.json").exists():
        return None, None
    return json.loads((d / "eval.json").read_text()), json.loads((d / "run.json").read_text())


def _key(r):
    return json.dumps(r["setting"], sort_keys=True), r["seed"]


def main() -> int:
    print("| env | policy | training steps (PPO + expert; shipped model at) | wall time | mean primary | mean CI | primary ratio | CI ratio | rows passing |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for plant in PLANTS:
        rec, run = _load(plant, "residual")
        if rec is None:
            continue
        base = rec["base"]
        brows = {_key(r): r for r in rec["rows"] if r["policy"] == base}
        seed = rec["seeds"][0]
        shared = [k for k in brows if k[1] == seed]
        print(f"| {LABELS[plant]} | `{base}` (base SMC) | - | - | "
              f"{np.mean([brows[k]['primary'] for k in shared]):.4g} | {np.mean([brows[k]['ci'] for k in shared]):.4g} | 1 | 1 | - |")
        for kind in ("residual", "rl"):
            r2, m2 = (rec, run) if kind == "residual" else _load(plant, kind)
            if r2 is None:
                continue
            rows = {_key(r): r for r in r2["rows"] if r["policy"] == f"{plant}/{kind}"}
            pr = np.array([rows[k]["primary"] / brows[k]["primary"] for k in rows if k in brows])
            cr = np.array([rows[k]["ci"] / brows[k]["ci"] for k in rows if k in brows])
            ok = int(np.sum((pr <= 0.9) & (cr <= 1.2)))
            ws = m2.get("warm_start") or {}
            steps = f"{m2['timesteps'] / 1e3:.0f} k" + (f" + {ws['env_steps'] / 1e3:.0f} k" if ws else "")
            pj = TRAINED_DIR / f"{plant}_{kind}" / "policy.json"
            sel = json.loads(pj.read_text()).get("model_timesteps") if pj.exists() else None
            if sel is not None:
                steps += f" (model at {sel / 1e3:.0f} k)"
            print(f"| | `{plant}/{kind}` | {steps} | {m2['wall_time_s'] / 60:.1f} min | "
                  f"{np.mean([rows[k]['primary'] for k in shared if k in rows]):.4g} | "
                  f"{np.mean([rows[k]['ci'] for k in shared if k in rows]):.4g} | "
                  f"{pr.min():.3g}-{pr.max():.3g} | {cr.min():.3g}-{cr.max():.3g} | {ok} / {len(pr)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
