"""Atomic checkpoints of a training run (periodic and on SIGINT/SIGTERM), in formats that
cannot run code when read.

A run folder is untrusted input: nothing here unpickles. Every file is written to a
temporary name in the same folder, flushed and fsynced, then ``os.replace``-d over its final
name, so a crash in the middle of a write leaves the previous version readable. A checkpoint
is a folder ``checkpoints/step_<N>/`` with

* ``model.zip``: SB3 ``save`` (SB3's zip layout, loadable by SB3 users). The project reads
  only its ``*.pth`` members (weights, optimizer states, SAC's ``log_ent_coef``), each through
  ``torch.load(weights_only=True)`` with a size limit, into a model rebuilt from the run's
  recorded config; its pickled ``data`` member is never read;
* ``arrays.npz`` (``np.load(allow_pickle=False)``): SB3's ``_last_obs``,
  ``_last_episode_starts``, ``_last_original_obs``, the actions each training env has taken
  in its current episode (``actions_<i>``), VecNormalize's ``obs_rms``/``ret_rms``/``returns``;
* ``replay_buffer.npz`` for off-policy algorithms: the filled part of the buffer's arrays
  plus ``pos`` and ``full``, from which SB3's buffer is rebuilt;
* ``sde_noise.pth`` with gSDE only (``torch.load(weights_only=True)``): the exploration
  noise SB3 drew for the coming collection just before the checkpoint;
* ``state.json`` (written last): counters SB3 keeps in ``data`` (``num_timesteps``,
  ``_n_updates``, ``_episode_num``, ...), the RNG states (python ``random``, numpy's global
  generator, torch's CPU generator, the action space's generator), each env's replay record
  (seed-generator state before its episode's reset, reset seed/options), the vec env's
  pending reset seeds, the evaluation callback's state, wall time so far.

The checkpoint is taken at a rollout boundary (``_on_rollout_start``: after the previous
``train()``, the rollout buffer empty), so resuming from it continues the very same training:
each env is put back mid-episode by replaying its episode (see
:class:`EpisodeRecorder`), then the RNGs are restored. ``checkpoints/latest.json`` names the
newest complete checkpoint; it is replaced atomically after the folder is complete, so the
loader never sees a half-written checkpoint. The newest ``keep`` checkpoints are kept (``smc-train
--keep-checkpoints``, default 2; 0 keeps every one, the points of a learning curve: docs/curves.md).

The safe file formats live in :mod:`train.safe_io`, the signal handling in
:mod:`train.signals`; both are re-exported here.
"""

from __future__ import annotations

import io
import json
import random
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from train.safe_io import (  # noqa: F401 - re-exported (the run files' one safe I/O)
    MAX_MEMBER_BYTES,
    UnsafeRunFileError,
    _jsonable,
    _read_member,
    atomic_write,
    atomic_write_json,
    atomic_write_npz,
    atomic_write_path,
    atomic_write_text,
    load_weights,
    read_json,
    read_npz,
    read_zip_tensors,
    zip_num_timesteps,
)
from train.signals import GracefulExit, StopAtBoundary  # noqa: F401 - re-exported

CKPT_DIR = "checkpoints"
LATEST = "latest.json"
ARRAYS = "arrays.npz"
REPLAY_BUFFER = "replay_buffer.npz"
SDE = "sde_noise.pth"
# SB3 attributes (kept in the pickled ``data`` member) that continuing the training needs
COUNTERS = ("num_timesteps", "_n_updates", "_episode_num", "_current_progress_remaining", "_total_timesteps")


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


class rng_preserved:  # noqa: N801 - used as a context manager
    """``with rng_preserved(): ...`` leaves the global python/numpy/torch RNGs as they were
    (evaluations during training must not change what the training draws)."""

    def __enter__(self) -> rng_preserved:
        import torch

        self._s = (random.getstate(), np.random.get_state(), torch.get_rng_state())
        return self

    def __exit__(self, *exc: Any) -> None:
        import torch

        random.setstate(self._s[0])
        np.random.set_state(self._s[1])
        torch.set_rng_state(self._s[2])


# ------------------------------------------------------------------------- env replay
class EpisodeRecorder(gym.Wrapper):
    """Outermost wrapper of each training env: remembers how to replay its current episode.

    It keeps the seed-generator state before the episode's reset (``get_seed_state`` of the
    wrapped :class:`train.runner.SeedRange`), the reset's seed and options, and the actions
    taken since. :meth:`set_replay_state` puts a freshly built env back into that state by
    resetting the same way and re-stepping the actions: the envs are deterministic under
    ``reset(seed)``, so every plant, noise, scenario, base-controller, shaping-wrapper and
    Monitor state, and the seed generator, end bit for bit where they were. It sits below SB3's
    VecNormalize (called through ``env_method``), so replaying never touches its statistics.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._pre_seed_state: Any = None
        self._reset_kw: dict[str, Any] | None = None
        self._actions: list[np.ndarray] = []

    def _seed_state(self) -> Any:
        try:
            get = self.env.get_wrapper_attr("get_seed_state")
        except AttributeError:
            return None
        return get()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._pre_seed_state = self._seed_state()
        self._reset_kw = {"seed": None if seed is None else int(seed), "options": options}
        self._actions = []
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self._actions.append(np.array(action, copy=True))
        return self.env.step(action)

    def get_replay_state(self) -> dict[str, Any]:
        """JSON-able record of the current episode plus its actions (an array, for ``.npz``)."""
        shape = self.action_space.shape or ()
        acts = (np.stack(self._actions) if self._actions
                else np.zeros((0, *shape), dtype=self.action_space.dtype or np.float32))
        if self._reset_kw is None:  # never reset: only the seed generator matters
            return {"seed_state": self._seed_state(), "reset": None, "actions": acts}
        return {"seed_state": self._pre_seed_state, "reset": dict(self._reset_kw), "actions": acts}

    def set_replay_state(self, state: dict[str, Any]) -> int:
        """Replay the recorded episode (see the class docstring); returns the steps replayed."""
        if state.get("seed_state") is not None:
            self.env.get_wrapper_attr("set_seed_state")(state["seed_state"])
        if state.get("reset") is None:
            return 0
        self.reset(seed=state["reset"].get("seed"), options=state["reset"].get("options"))
        acts = np.asarray(state["actions"])
        for k, a in enumerate(acts):
            _, _, term, trunc, _ = self.step(a)
            if (term or trunc) and k != len(acts) - 1:
                raise RuntimeError(f"env replay diverged: the episode ended after {k + 1} of {len(acts)} recorded steps")
        return len(acts)


# ----------------------------------------------------------------------------- checkpoints
def _vecnormalize(env: Any) -> Any:
    from stable_baselines3.common.vec_env import VecNormalize

    while env is not None:
        if isinstance(env, VecNormalize):
            return env
        env = getattr(env, "venv", None)
    return None


def _base_vec_env(env: Any) -> Any:
    while getattr(env, "venv", None) is not None:
        env = env.venv
    return env


def vecnormalize_arrays(vn: Any) -> dict[str, np.ndarray]:
    """VecNormalize's running statistics and per-env discounted returns as plain arrays."""
    return {"obs_mean": vn.obs_rms.mean, "obs_var": vn.obs_rms.var, "obs_count": np.float64(vn.obs_rms.count),
            "ret_mean": np.asarray(vn.ret_rms.mean), "ret_var": np.asarray(vn.ret_rms.var),
            "ret_count": np.float64(vn.ret_rms.count), "returns": vn.returns,
            "clip_obs": np.float64(vn.clip_obs), "epsilon": np.float64(vn.epsilon)}


def set_vecnormalize_arrays(vn: Any, a: dict[str, np.ndarray], where: str) -> None:
    for k, ref in (("obs_mean", vn.obs_rms.mean), ("obs_var", vn.obs_rms.var), ("returns", vn.returns)):
        if k not in a or np.shape(a[k]) != np.shape(ref):
            raise UnsafeRunFileError(f"{where}: VecNormalize array {k!r} missing or of shape "
                                     f"{np.shape(a.get(k))}, expected {np.shape(ref)}")
    vn.obs_rms.mean = a["obs_mean"].astype(np.float64)
    vn.obs_rms.var = a["obs_var"].astype(np.float64)
    vn.obs_rms.count = float(a["obs_count"])
    vn.ret_rms.mean = a["ret_mean"].astype(np.float64)
    vn.ret_rms.var = a["ret_var"].astype(np.float64)
    vn.ret_rms.count = float(a["ret_count"])
    vn.returns = a["returns"].astype(np.float64)


_RB_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def replay_buffer_arrays(rb: Any) -> dict[str, np.ndarray]:
    n = rb.buffer_size if rb.full else rb.pos
    out = {k: getattr(rb, k)[:n] for k in _RB_ARRAYS if getattr(rb, k, None) is not None}
    out.update(pos=np.int64(rb.pos), full=np.bool_(rb.full))
    return out


def set_replay_buffer_arrays(rb: Any, a: dict[str, np.ndarray], where: str) -> None:
    """Fill SB3's freshly built replay buffer ``rb`` from the arrays (never unpickled)."""
    try:
        pos, full = int(a["pos"]), bool(a["full"])
    except KeyError as exc:
        raise UnsafeRunFileError(f"{where}: no {exc} entry") from exc
    n = rb.buffer_size if full else pos
    if not 0 <= pos < rb.buffer_size + (0 if full else 1):
        raise UnsafeRunFileError(f"{where}: pos {pos} outside the buffer (size {rb.buffer_size})")
    for k in _RB_ARRAYS:
        dst = getattr(rb, k, None)
        if dst is None:
            continue
        src = a.get(k)
        if src is None or src.shape != (n, *dst.shape[1:]):
            raise UnsafeRunFileError(f"{where}: array {k!r} missing or of shape {None if src is None else src.shape}, "
                                     f"expected {(n, *dst.shape[1:])}")
        dst[:n] = src.astype(dst.dtype, copy=False)
    rb.pos, rb.full = pos, full


def _noise_state(noise: Any) -> list[dict[str, Any]] | None:
    if noise is None:
        return None
    ns = getattr(noise, "noises", None) or [noise]
    return [{"noise_prev": np.asarray(n.noise_prev).tolist()} if hasattr(n, "noise_prev") else {} for n in ns]


def restore_action_noise(model: Any, state: list[dict[str, Any]] | None) -> None:
    """Action-noise state (Ornstein-Uhlenbeck's ``noise_prev``), after SB3's ``_setup_learn``
    (which calls ``action_noise.reset()``): call it from ``on_training_start``."""
    noise = getattr(model, "action_noise", None)
    if noise is None or not state:
        return
    ns = getattr(noise, "noises", None) or [noise]
    for n, s in zip(ns, state):
        if "noise_prev" in s and hasattr(n, "noise_prev"):
            n.noise_prev = np.asarray(s["noise_prev"], dtype=np.float64)


def _sde_dist(model: Any) -> Any:
    target = getattr(model, "actor", None) or model.policy  # SAC's actor, PPO's policy
    return target, getattr(target, "action_dist", None)


def save_checkpoint(model: Any, run_dir: str | Path, extra: dict[str, Any] | None = None, keep: int = 2,
                    at_rollout_start: bool = False) -> Path:
    """Save ``checkpoints/step_<N>`` (see the module docstring); call it at a rollout boundary:
    from ``_on_rollout_start`` (``at_rollout_start``: gSDE's exploration noise of the coming
    collection is already drawn, and kept) or outside ``learn``. ``keep``: how many of the newest
    checkpoints stay (0: all)."""
    root = Path(run_dir) / CKPT_DIR
    step = int(model.num_timesteps)
    d = root / f"step_{step:012d}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "state.json").unlink(missing_ok=True)  # the folder is incomplete until state.json is back
    atomic_write_path(d / "model.zip", model.save)
    files = ["model.zip", ARRAYS]
    arrays: dict[str, np.ndarray] = {}
    env = model.get_env()
    envs = seed_states = None
    if env is not None:
        try:
            envs = env.env_method("get_replay_state")
        except Exception:  # noqa: BLE001 - a vec env without env_method (SuperSuit): episodes restart
            envs = None
            try:
                seed_states = env.env_method("get_seed_state")
            except Exception:  # noqa: BLE001
                seed_states = None
    if envs is not None:
        for i, r in enumerate(envs):
            arrays[f"actions_{i}"] = r.pop("actions")
        if model._last_obs is not None:
            arrays["last_obs"] = model._last_obs
            arrays["last_episode_starts"] = model._last_episode_starts
            if model._last_original_obs is not None:
                arrays["last_original_obs"] = model._last_original_obs
    vn = _vecnormalize(env)
    if vn is not None:
        arrays.update({"vn_" + k: v for k, v in vecnormalize_arrays(vn).items()})
    atomic_write_npz(d / ARRAYS, arrays)
    if getattr(model, "replay_buffer", None) is not None:
        atomic_write_npz(d / REPLAY_BUFFER, replay_buffer_arrays(model.replay_buffer))
        files.append(REPLAY_BUFFER)
    sde_pending = False
    if getattr(model, "use_sde", False) and at_rollout_start:
        import torch

        _, dist = _sde_dist(model)
        mats = {k: getattr(dist, k).detach().clone() for k in ("exploration_mat", "exploration_matrices")
                if getattr(dist, k, None) is not None}
        if mats:
            atomic_write(d / SDE, lambda f: torch.save(mats, f))
            files.append(SDE)
            sde_pending = True
    space_rng = getattr(model.action_space, "_np_random", None)
    base = _base_vec_env(env) if env is not None else None
    state = {
        "format": 2,
        "num_timesteps": step,
        "counters": {k: getattr(model, k) for k in COUNTERS if hasattr(model, k)},
        "files": files,
        "rng": rng_state(),
        "action_space_rng": None if space_rng is None else space_rng.bit_generator.state,
        "envs": envs,
        "seed_states": seed_states,
        "pending_seeds": list(getattr(base, "_seeds", None) or []) or None,
        "action_noise": _noise_state(getattr(model, "action_noise", None)),
        "has_last_obs": model._last_obs is not None,
        "sde_pending": sde_pending,
    }
    state.update(extra or {})
    atomic_write_json(d / "state.json", state)
    atomic_write_json(root / LATEST, {"dir": d.name, "num_timesteps": step})
    if keep > 0:  # prune all but the newest `keep` complete checkpoints (0: keep every one)
        olds = sorted(p for p in root.glob("step_*") if p.is_dir() and p.name != d.name)
        for p in olds[: max(0, len(olds) - (keep - 1))]:
            shutil.rmtree(p, ignore_errors=True)
    return d


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest complete checkpoint folder of a run, or None."""
    root = Path(run_dir) / CKPT_DIR
    try:
        latest = json.loads((root / LATEST).read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        latest = None
    if isinstance(latest, dict) and isinstance(latest.get("dir"), str) and "/" not in latest["dir"] \
            and latest["dir"] not in ("", ".", ".."):
        d = root / latest["dir"]
        if (d / "state.json").exists():
            return d
    # fall back on the newest folder whose state.json (written last) exists
    done = sorted(p for p in root.glob("step_*") if (p / "state.json").exists())
    return done[-1] if done else None


def load_checkpoint(model: Any, ckpt: str | Path, env: Any) -> dict[str, Any]:
    """Restore a checkpoint folder INTO ``model`` (built from the run's config on ``env``, a
    VecEnv built like the original, VecNormalize included): weights, counters, observation
    statistics, replay buffer, every env's mid-episode state, SB3's last observation, the
    RNGs. Reads only JSON, ``.npz`` (no pickles) and the zip's ``.pth`` members
    (``weights_only``). Returns the checkpoint's ``state.json``."""
    ckpt = Path(ckpt)
    state = read_json(ckpt / "state.json")
    if not isinstance(state, dict) or state.get("format") != 2:
        raise UnsafeRunFileError(
            f"{ckpt / 'state.json'}: not a checkpoint of this smc-train version (older checkpoints held "
            f"pickles, which are never read); start the run afresh")
    load_weights(model, ckpt / "model.zip")
    for k, v in (state.get("counters") or {}).items():
        if k in COUNTERS and isinstance(v, (int, float)) and not isinstance(v, bool):
            setattr(model, k, type(getattr(model, k, v))(v))
    apath = ckpt / ARRAYS
    arrays = read_npz(apath)
    vn = _vecnormalize(env)
    if vn is not None:
        set_vecnormalize_arrays(vn, {k[3:]: v for k, v in arrays.items() if k.startswith("vn_")}, str(apath))
    if getattr(model, "replay_buffer", None) is not None:
        rpath = ckpt / REPLAY_BUFFER
        if not rpath.exists():
            raise UnsafeRunFileError(f"{rpath}: missing (an off-policy checkpoint keeps its replay buffer)")
        set_replay_buffer_arrays(model.replay_buffer, read_npz(rpath), str(rpath))
    base = _base_vec_env(env)
    if hasattr(base, "_seeds"):  # the seeds SB3 would pass at the next reset (a fresh model sets its own)
        pend = state.get("pending_seeds")
        base._seeds = [None if s is None else int(s) for s in pend] if pend else [None] * base.num_envs
    model._last_obs = None  # SB3 resets the envs at learn() unless their states come back below
    envs = state.get("envs")
    if envs is not None:
        if len(envs) != env.num_envs:
            raise UnsafeRunFileError(f"{ckpt / 'state.json'}: {len(envs)} env states for {env.num_envs} envs")
        for i, s in enumerate(envs):
            acts = arrays.get(f"actions_{i}")
            if acts is None:
                raise UnsafeRunFileError(f"{apath}: no actions_{i}")
            env.env_method("set_replay_state", dict(s, actions=acts), indices=[i])
        if state.get("has_last_obs"):
            try:
                model._last_obs = arrays["last_obs"]
                model._last_episode_starts = arrays["last_episode_starts"].astype(bool)
            except KeyError as exc:
                raise UnsafeRunFileError(f"{apath}: no {exc}") from exc
            if "last_original_obs" in arrays:
                model._last_original_obs = arrays["last_original_obs"]
    elif state.get("seed_states"):
        try:
            for i, s in enumerate(state["seed_states"]):
                env.env_method("set_seed_state", s, indices=[i])
        except Exception:  # noqa: BLE001 - a vec env without env_method (SuperSuit): seeds restart
            pass
    if state.get("sde_pending"):
        _restore_sde_once(model, ckpt / SDE)
    if state.get("action_space_rng") is not None:
        model.action_space.np_random.bit_generator.state = state["action_space_rng"]
    set_rng_state(state["rng"])
    return state


def _restore_sde_once(model: Any, path: Path) -> None:
    """gSDE: the checkpoint was taken after the coming collection's exploration noise was
    drawn (SB3 draws it just before ``on_rollout_start``); the resumed ``learn`` would draw it
    again, from the RNG state saved after that draw. So its first ``reset_noise`` puts the
    saved noise back instead of drawing."""
    import torch

    try:
        raw = path.read_bytes()
        if len(raw) > MAX_MEMBER_BYTES:
            raise UnsafeRunFileError(f"{path}: {len(raw)} bytes (limit {MAX_MEMBER_BYTES}); refused")
        mats = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except FileNotFoundError as exc:
        raise UnsafeRunFileError(f"{path}: missing (the checkpoint says it holds gSDE noise)") from exc
    except UnsafeRunFileError:
        raise
    except Exception as exc:  # noqa: BLE001 - the restricted unpickler refuses code
        raise UnsafeRunFileError(f"{path}: refused by torch.load(weights_only=True) ({type(exc).__name__})") from exc
    if not isinstance(mats, dict) or not all(isinstance(v, torch.Tensor) for v in mats.values()):
        raise UnsafeRunFileError(f"{path}: not a dict of tensors")
    target, dist = _sde_dist(model)

    def reset_noise_once(*args: Any, **kwargs: Any) -> None:
        del target.reset_noise  # back to the class's method
        for k in ("exploration_mat", "exploration_matrices"):
            if k in mats:
                setattr(dist, k, mats[k])

    target.reset_noise = reset_noise_once




def make_callbacks(run_dir: Path, every: int, stopper: GracefulExit, extra: Callable[[], dict] | None = None,
                   on_training_start: Callable[[Any], None] | None = None, keep: int = 2):
    """SB3 callback: a checkpoint at the start of a collection (after the previous ``train()``),
    every ``every`` timesteps, and on a signal (then :class:`StopAtBoundary` ends ``learn``);
    the newest ``keep`` checkpoints stay (0: all)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _Checkpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last_saved = 0

        def _on_training_start(self) -> None:
            self.last_saved = self.num_timesteps
            if on_training_start is not None:
                on_training_start(self.model)

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            if stopper.requested:
                raise StopAtBoundary(save_checkpoint(self.model, run_dir, extra() if extra else None, keep=keep,
                                                     at_rollout_start=True))
            if every and every > 0 and self.num_timesteps - self.last_saved >= every:
                save_checkpoint(self.model, run_dir, extra() if extra else None, keep=keep, at_rollout_start=True)
                self.last_saved = self.num_timesteps

    return _Checkpoint()
