"""A resumed leaderboard does not render the same animation again: a GIF whose job (env,
scenario, seed, candidate entries, quick) and code identity are those recorded with it is kept;
any change renders it again."""

from __future__ import annotations

from pathlib import Path

from eval import animations

ENVS = {"smc_gym/CartPole-v0": {"status": "ok", "plant": "cartpole", "suites": {"paper": {
    "scenarios": {"cartpole_paper_case1": {"seeds": [200000]}},
    "ranking": [{"entry": "cartpole/tsmc", "rank": 1}, {"entry": "cartpole/gftsmc", "rank": 2}]}}}}


def _fake_render(calls):
    def render_one(env_id, plant, scenario, seed, entry, path: Path, quick):
        calls.append((env_id, entry))
        path.write_bytes(b"GIF89a-fake")
        return {"env_id": env_id, "plant": plant, "scenario": scenario, "seed": seed, "entry": entry,
                "file": path.name, "render_s": 0.0}
    return render_one


def test_same_job_and_code_is_kept_anything_else_renders_again(tmp_path, monkeypatch):
    calls: list = []
    monkeypatch.setattr(animations, "render_one", _fake_render(calls))
    code = {"version": "0", "commit": "abc", "tree": ""}
    m1 = animations.write_animations(tmp_path, quick=True, envs=ENVS, code=code)
    assert len(calls) == 1 and m1["smc_gym/CartPole-v0"]["job_key"]
    m2 = animations.write_animations(tmp_path, quick=True, envs=ENVS, code=code)
    assert len(calls) == 1 and m2 == m1  # kept: nothing rendered, the same metadata
    animations.write_animations(tmp_path, quick=True, envs=ENVS, code={**code, "commit": "def"})
    assert len(calls) == 2  # other code
    animations.write_animations(tmp_path, quick=False, envs=ENVS, code={**code, "commit": "def"})
    assert len(calls) == 3  # another job (not --quick)
    animations.write_animations(tmp_path, quick=False, envs=ENVS)
    assert len(calls) == 4  # no code identity (python -m eval.animations): always rendered
    (tmp_path / "animations" / "cartpole.gif").unlink()
    animations.write_animations(tmp_path, quick=False, envs=ENVS, code=code)
    animations.write_animations(tmp_path, quick=False, envs=ENVS, code=code)
    assert len(calls) == 5  # a missing GIF is rendered, then kept
