"""Atomic checkpoints of a training run, periodic and on SIGINT/SIGTERM.

Every file is written to a temporary name in the same folder, flushed and fsynced, then
``os.replace``-d over its final name, so a crash in the middle of a write leaves the previous
version readable. A checkpoint is a folder ``checkpoints/step_<N>/`` with

* ``model.zip`` (SB3 ``save``: weights, optimizer state, ``num_timesteps``, schedules);
* ``replay_buffer.pkl`` for off-policy algorithms (SB3 ``save_replay_buffer``);
* ``vecnormalize.pkl`` when observations/rewards are normalised;
* ``state.json`` (written last): step counter, the RNG states SB3 leaves out (python
  ``random``, numpy's global generator, torch's CPU generator), the per-env episode-seed
  generators, wall time so far.

``checkpoints/latest.json`` names the newest complete checkpoint; it is replaced atomically
after the folder is complete, so the loader never sees a half-written checkpoint. The two
newest checkpoints are kept.
"""

from __future__ import annotations

import json
import random
import shutil
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from smc_gym import atomic

CKPT_DIR = "checkpoints"
LATEST = "latest.json"


# ---------------------------------------------------------------------------- atomic files
def atomic_write(path: str | Path, write: Callable[[Any], None], mode: str = "wb") -> Path:
    """Write ``path`` atomically: ``write(fileobj)`` into a temp file next to it, then rename."""
    with atomic.atomic_open(path, mode) as f:
        write(f)
    return Path(path)


def atomic_write_path(path: str | Path, write: Callable[[str], None]) -> Path:
    """Like :func:`atomic_write` for writers that take a file NAME (SB3 ``save``,
    ``save_replay_buffer``): the temp name keeps the suffix so SB3 adds none."""
    atomic.write_with(path, write)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write(path, lambda f: f.write(text), mode="w")


def atomic_write_json(path: str | Path, data: Any) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, default=_jsonable) + "\n")


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


# ------------------------------------------------------------------------------ RNG states
def rng_state() -> dict[str, Any]:
    """Global RNG states (python, numpy legacy, torch CPU) as JSON-able data."""
    import torch

    py = random.getstate()
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "python": [py[0], list(py[1]), py[2]],
        "numpy": [name, keys.tolist(), int(pos), int(has_gauss), float(cached)],
        "torch": torch.get_rng_state().tolist(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    import torch

    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    torch.set_rng_state(torch.tensor(state["torch"], dtype=torch.uint8))


# ----------------------------------------------------------------------------- checkpoints
def _vecnormalize(env: Any) -> Any:
    from stable_baselines3.common.vec_env import VecNormalize

    while env is not None:
        if isinstance(env, VecNormalize):
            return env
        env = getattr(env, "venv", None)
    return None


def save_checkpoint(model: Any, run_dir: str | Path, extra: dict[str, Any] | None = None, keep: int = 2) -> Path:
    """Save model (+ replay buffer, VecNormalize stats, RNG states) as ``checkpoints/step_<N>``."""
    root = Path(run_dir) / CKPT_DIR
    step = int(model.num_timesteps)
    d = root / f"step_{step:012d}"
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_path(d / "model.zip", model.save)
    files = ["model.zip"]
    if hasattr(model, "replay_buffer") and getattr(model, "replay_buffer", None) is not None:
        atomic_write_path(d / "replay_buffer.pkl", model.save_replay_buffer)
        files.append("replay_buffer.pkl")
    vn = _vecnormalize(model.get_env())
    if vn is not None:
        import pickle

        atomic_write(d / "vecnormalize.pkl", lambda f: pickle.dump(vn, f))
        files.append("vecnormalize.pkl")
    env = model.get_env()
    seed_states = None
    if env is not None:
        try:
            seed_states = env.env_method("get_seed_state")
        except Exception:  # noqa: BLE001 - a vec env without env_method (SuperSuit): seeds restart
            seed_states = None
    state = {"num_timesteps": step, "files": files, "rng": rng_state(), "seed_states": seed_states}
    state.update(extra or {})
    atomic_write_json(d / "state.json", state)
    atomic_write_json(root / LATEST, {"dir": d.name, "num_timesteps": step})
    # prune all but the newest `keep` complete checkpoints
    olds = sorted(p for p in root.glob("step_*") if p.is_dir() and p.name != d.name)
    for p in olds[: max(0, len(olds) - (keep - 1))]:
        shutil.rmtree(p, ignore_errors=True)
    return d


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest complete checkpoint folder of a run, or None."""
    root = Path(run_dir) / CKPT_DIR
    try:
        latest = json.loads((root / LATEST).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        latest = None
    if latest is not None:
        d = root / latest["dir"]
        if (d / "state.json").exists():
            return d
    # fall back on the newest folder whose state.json (written last) exists
    done = sorted(p for p in root.glob("step_*") if (p / "state.json").exists())
    return done[-1] if done else None


def load_checkpoint(algo_cls: Any, ckpt: str | Path, env: Any, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """Load a checkpoint folder onto ``env`` (a VecEnv built like the original); restore RNGs.

    If the run used VecNormalize, ``env`` must be the VecNormalize wrapper: its statistics are
    replaced by the saved ones.
    """
    ckpt = Path(ckpt)
    state = json.loads((ckpt / "state.json").read_text())
    vn = _vecnormalize(env)
    if vn is not None and (ckpt / "vecnormalize.pkl").exists():
        import pickle

        with open(ckpt / "vecnormalize.pkl", "rb") as f:  # our own file, written by save_checkpoint
            saved = pickle.load(f)
        vn.obs_rms, vn.ret_rms = saved.obs_rms, saved.ret_rms
        vn.clip_obs, vn.clip_reward, vn.gamma, vn.epsilon = saved.clip_obs, saved.clip_reward, saved.gamma, saved.epsilon
    model = algo_cls.load(ckpt / "model.zip", env=env, device=device)
    if (ckpt / "replay_buffer.pkl").exists():
        model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    set_rng_state(state["rng"])
    if state.get("seed_states"):
        try:
            for i, s in enumerate(state["seed_states"]):
                env.env_method("set_seed_state", s, indices=[i])
        except Exception:  # noqa: BLE001 - a vec env without env_method (SuperSuit): seeds restart
            pass
    return model, state


# ---------------------------------------------------------------------------------- signals
class GracefulExit:
    """Turn the first SIGINT/SIGTERM into a flag (training stops at the next step, a checkpoint
    is saved, the process exits with 128 + signal number); a second one exits at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    def install(self) -> GracefulExit:
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handler)
        return self

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum or 0)


def make_callbacks(run_dir: Path, every: int, stopper: GracefulExit, extra: Callable[[], dict] | None = None):
    """SB3 callback: periodic checkpoint (at rollout ends, every ``every`` timesteps) and stop on signal."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _Checkpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last_saved = 0

        def _on_training_start(self) -> None:
            self.last_saved = self.num_timesteps

        def _on_step(self) -> bool:
            return not stopper.requested

        def _on_rollout_end(self) -> None:
            if every and every > 0 and self.num_timesteps - self.last_saved >= every and not stopper.requested:
                save_checkpoint(self.model, run_dir, extra() if extra else None)
                self.last_saved = self.num_timesteps

    return _Checkpoint()
