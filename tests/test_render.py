"""The rgb_array frames (smc_gym.render): shape, content, cost, no effect on the trajectory, and
``metadata["render_fps"]`` = 1 / dt (one frame per step plays in real time)."""

from __future__ import annotations

import hashlib
import statistics
import time

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401 - registers the ids
from smc_gym import render
from smc_gym.envs import usv_formation_v0

# env id: (baseline, steps between frames)
ENVS = {
    "smc_gym/CartPole-v0": ("cartpole/ftsmc_sta", 4),
    "smc_gym/QTRAttitude-v0": ("qtr/lfntsm_eso", 40),
    "smc_gym/QuanserHover3DOF-v0": ("hover/mstw", 40),
    "smc_gym/USVFormation-v0": ("usv/asofntsmc", 4),
}


def _run(env_id, steps, render_every, render_mode="rgb_array"):
    """(observations after each of ``steps`` steps, the frames taken every ``render_every``
    steps, their render CPU times in s) under the env's baseline."""
    policy_name, _ = ENVS[env_id]
    env = gym.make(env_id, render_mode=render_mode)
    policy = agents.make_policy(policy_name, env)
    obs, _ = env.reset(seed=3)
    policy.reset()
    out, frames, times = [obs], [], []
    for i in range(steps):
        obs, *_ = env.step(policy.act(obs))
        out.append(obs)
        if render_mode is not None and (i + 1) % render_every == 0:
            t0 = time.process_time()
            frames.append(env.render())
            times.append(time.process_time() - t0)
    env.close()
    return np.array(out), frames, times


@pytest.mark.parametrize("env_id", sorted(ENVS))
def test_frames_are_images_with_content_and_cheap(env_id):
    _, every = ENVS[env_id]
    _, frames, times = _run(env_id, 50 * every, every)
    w, h = render.FRAME_SIZE
    for f in (frames[0], frames[-1]):
        assert f.shape == (h, w, 3) and f.dtype == np.uint8
        assert f.std() > 20  # not blank
        assert len(np.unique(f.reshape(-1, 3), axis=0)) > 8  # drawn in several colours
    assert not np.array_equal(frames[0], frames[-1])  # the picture moves
    med = statistics.median(times[5:])
    print(f"{env_id}: median render CPU time {1e3 * med:.2f} ms")
    assert med < 0.060  # ~2-8 ms here; generous for noisy CI machines


@pytest.mark.parametrize("env_id", sorted(ENVS))
def test_render_does_not_change_the_trajectory(env_id):
    steps = 140
    plain, _, _ = _run(env_id, steps, 1, render_mode=None)
    for every in (1, 7):  # a frame after every step, and at an odd spacing
        rendered, frames, _ = _run(env_id, steps, every)
        np.testing.assert_array_equal(rendered, plain)
        assert len(frames) == steps // every


@pytest.mark.parametrize("env_id", sorted(ENVS))
def test_render_fps_is_real_time_for_one_frame_per_step(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    dt = env.unwrapped.dt if hasattr(env.unwrapped, "dt") else env.unwrapped.par.dt
    assert env.metadata["render_fps"] * dt == pytest.approx(1.0, rel=1e-12)
    assert type(env.unwrapped).metadata["render_fps"] == env.metadata["render_fps"]  # default dt
    env.close()


def test_render_fps_follows_a_non_default_dt():
    assert gym.make("smc_gym/CartPole-v0", dt=0.02).metadata["render_fps"] == 50
    assert gym.make("smc_gym/QTRAttitude-v0", dt=0.002).metadata["render_fps"] == 500
    assert usv_formation_v0.parallel_env(dt=0.05).metadata["render_fps"] == 20
    assert usv_formation_v0.parallel_env().metadata["render_fps"] == 100
    assert render.fps_of(0.001) == 1000 and isinstance(render.fps_of(0.001), int)
    assert render.fps_of(0.003) == pytest.approx(1 / 0.003)


def test_parallel_usv_frame_and_recorded_gif_is_real_time(tmp_path):
    par = usv_formation_v0.parallel_env(render_mode="rgb_array")
    par.reset(seed=0)
    for _ in range(3):
        par.step({a: np.zeros(3) for a in par.agents})
    f = par.render()
    assert f.shape == (render.FRAME_SIZE[1], render.FRAME_SIZE[0], 3) and f.std() > 20
    par.close()

    env = gym.make("smc_gym/CartPole-v0", render_mode="rgb_array")
    frames, fps, still = render.record(env, agents.make_policy("cartpole/ftsmc_sta", env), seconds=0.4, fps=25)
    assert fps * 4 * env.unwrapped.dt == pytest.approx(1.0)  # a frame every 4 steps of 10 ms at 25 fps
    assert len(frames) == 11 and still is frames[-1]
    path = tmp_path / "a.gif"
    render.save_gif(frames, path, fps)
    from PIL import Image

    with Image.open(path) as im:
        assert im.n_frames == len(frames) and im.info["duration"] == 40


def test_no_render_mode_warns_and_returns_none():
    env = gym.make("smc_gym/QTRAttitude-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


def test_history_cache_starts_over_after_reset():
    """The charts' incremental history follows a reset (nothing of the last episode is kept)."""
    env = gym.make("smc_gym/QTRAttitude-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(300):
        env.step(np.full(3, 5.0))
    env.render()
    env.reset(seed=1)
    for _ in range(400):
        env.step(np.zeros(3))
    env.render()
    series = env.unwrapped._renderer.cache["att"]
    hist = env.unwrapped._history
    assert series.n == len(hist) == 401
    expect = np.array([[h[0], h[1][0], h[1][2], h[1][4], *h[2]] for h in hist])
    np.testing.assert_array_equal(series.a[: series.n], expect)


# sha256 of the last of 10 frames (every ENVS[...][1] steps, seed 3) per env, recorded with the
# single-module smc_gym/render.py before it became the smc_gym.render package: the split changed
# no pixel. Pinned to the Pillow and matplotlib (its DejaVu fonts) they were drawn with.
FRAME_DIGESTS = {
    "smc_gym/CartPole-v0": "4c11c37ae2754ac6723e9c28342145a949294ab70ebfd6ad25284a94361e78cb",
    "smc_gym/QTRAttitude-v0": "0689683ffe198670c473f4e1874ad0f76e86d796cad75d999434c4544e0edd0f",
    "smc_gym/QuanserHover3DOF-v0": "0f1285bae4d0bb075e9af2c6d0bc0cb81c4e69dcc7f99b5147bf9deabd298d67",
    "smc_gym/USVFormation-v0": "e919bec52f02fcf0b4bef75c59b9745021ce30983339177939a7ab28dae76690",
}
DIGEST_VERSIONS = ("13.0.0", "3.11.2")  # PIL.__version__, matplotlib.__version__


@pytest.mark.parametrize("env_id", sorted(ENVS))
def test_frame_pixels_unchanged(env_id):
    import matplotlib
    import PIL

    if (PIL.__version__, matplotlib.__version__) != DIGEST_VERSIONS:
        pytest.skip(f"frame digests recorded with Pillow/matplotlib {DIGEST_VERSIONS}")
    from smc_gym.render import canvas

    for cache in (canvas._FONTS, canvas._TEXT, canvas._SEEN, canvas._LENGTHS, canvas._GLYPHS):
        cache.clear()  # text is drawn the way a fresh process draws it (glyphs, then cached masks)
    _, every = ENVS[env_id]
    _, frames, _ = _run(env_id, 10 * every, every)
    assert hashlib.sha256(frames[-1].tobytes()).hexdigest() == FRAME_DIGESTS[env_id]
