"""The README gallery: one still and one short real-time animation per env.

Each env runs its default scenario under the paper baseline (``agents.make_policy``), seed 0,
``render_mode="rgb_array"``; a frame is taken every k steps (``smc_gym.render.record``) so the
GIF plays in real time (fps x k x dt = 1). Writes ``docs/img/<plant>.png`` (the still) and
``docs/img/<plant>.gif`` (Pillow's GIF writer, a shared 64-colour palette).

    python scripts/make_gallery.py [--out docs/img] [--only cartpole qtr hover usv]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402
from PIL import Image  # noqa: E402

import agents  # noqa: E402
import smc_gym  # noqa: E402,F401 - registers the ids
from smc_gym import render  # noqa: E402

# plant: (env id, baseline, sim seconds of the GIF, GIF fps, time of the still in s)
GALLERY = {
    "cartpole": ("smc_gym/CartPole-v0", "cartpole/ftsmc_sta", 6.0, 25.0, 0.4),
    "qtr": ("smc_gym/QTRAttitude-v0", "qtr/lfntsm_eso", 10.0, 20.0, 3.0),
    "hover": ("smc_gym/QuanserHover3DOF-v0", "hover/mstw", 10.0, 20.0, 6.0),
    "usv": ("smc_gym/USVFormation-v0", "usv/asofntsmc", 20.0, 10.0, 8.0),
}


def make(plant: str, out: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    env_id, policy_name, seconds, fps, still_at = GALLERY[plant]
    env = gym.make(env_id, render_mode="rgb_array")
    policy = agents.make_policy(policy_name, env)
    frames, fps_out, still = render.record(env, policy, seconds=seconds, fps=fps, seed=0, still_at=still_at)
    env.close()
    png, gif = out / f"{plant}.png", out / f"{plant}.gif"
    Image.fromarray(still).save(png, optimize=True)
    render.save_gif(frames, gif, fps_out)
    return png, gif


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "docs" / "img")
    ap.add_argument("--only", nargs="*", choices=sorted(GALLERY), default=sorted(GALLERY))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for plant in args.only:
        t0 = time.perf_counter()
        png, gif = make(plant, args.out)
        print(f"{plant:9s} {png.name} {png.stat().st_size / 1024:6.0f} KB  {gif.name} {gif.stat().st_size / 1024:6.0f} KB"
              f"  ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
