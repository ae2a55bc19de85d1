"""An SB3 :class:`~stable_baselines3.common.vec_env.VecEnv` over a Gymnasium ``VectorEnv``.

``SB3VecEnv(vector_env)`` lets SB3 algorithms (and ``VecNormalize`` / ``VecMonitor`` /
``VecFrameStack`` ...) train directly on a native batched env (or on any Gymnasium
``VectorEnv``), with the semantics of SB3's ``DummyVecEnv`` of the single envs:

* ``step`` returns ``(obs, rewards, dones, infos)``: ``obs`` an array of the single
  observation space's dtype, shape ``(N, *obs_shape)``; ``rewards`` float32 (as
  ``DummyVecEnv``'s buffer); ``dones = terminated | truncated``; ``infos`` a list of N dicts.
  Every ``infos[i]`` holds ``"TimeLimit.truncated" = truncated and not terminated``. On the
  step env i's episode ends, ``infos[i]`` is that episode's *last* info (Gymnasium's
  ``info["final_info"]``, unpacked for env i) plus ``"terminal_observation"`` (from
  ``info["final_obs"][i]``), and ``obs[i]`` is already the next episode's first observation;
  the reset info of that next episode goes to ``self.reset_infos[i]``.
* ``seed(s)`` (SB3's ``VecEnv.seed``) stores ``[s, s + 1, ...]``; the next ``reset()``
  seeds env i with ``s + i``; seeds and options (``set_options``) are used once, then
  forgotten, as in ``DummyVecEnv``. ``reset()`` returns the observations only; the reset
  infos are in ``self.reset_infos``. The vector env gets ``reset(seed=s)`` (Gymnasium's
  convention: env i is seeded ``s + i``) when the stored seeds are ``s, s + 1, ...``, the list
  of seeds otherwise, ``None`` when none is stored (each env continues its own stream). A
  Gymnasium vector env takes one ``options`` dict for all envs: per-env options that differ
  are refused with a ``ValueError``.
* ``render()`` is SB3's (tiles ``get_images()``; the frames are the sub-envs' for a
  ``SyncVectorEnv``, else ``vector_env.render()`` when it returns one frame per env).

This needs Gymnasium's ``AutoresetMode.SAME_STEP`` (``vector_env.metadata["autoreset_mode"]``):
the ended env is reset inside the step that ended it, and its last observation/info come in
``info["final_obs"]`` / ``info["final_info"]`` (with masks ``_final_obs`` / ``_final_info``).
``NEXT_STEP`` (Gymnasium's default, the reset happens at the next call with the action
ignored) and ``DISABLED`` are refused with a :class:`ValueError`: SB3 expects a real
transition at every step.

Vector infos (a dict of arrays with ``_key`` masks, nested dicts recursively) are unpacked
into one dict per env: key ``k`` is in ``infos[i]`` iff its mask ``info["_k"][i]`` is true;
a key without a mask (native batched envs often return plain ``(N, ...)`` arrays) is given
to every env, ``value[i]`` if it is an array with a leading axis N, else the value itself.
NumPy scalars become Python scalars (``.item()``), so an env's ``{"k": 3}`` is ``3`` again
after Gymnasium's batching, as in ``DummyVecEnv``; array entries are copied (the rows of an
``(N, ...)`` array are rows of one copy made for the step, so no env's array shares memory with
the vector env or another env's). The unpacking goes key by key over the batch (one
``.tolist()`` per ``(N,)`` array, one copy per ``(N, ...)`` array), not env by env. One exception to
"the top-level info of an ended env is its reset info": an ``"episode"`` entry there (vector
wrappers such as ``gymnasium.wrappers.vector.RecordEpisodeStatistics`` write the finished
episode's statistics at the top level even in SAME_STEP mode) goes to ``infos[i]``, where
SB3's logger looks for it, unless ``final_info`` has its own. Other end-of-episode data such
wrappers put at the top level ends up in ``reset_infos[i]``; prefer SB3's ``VecMonitor``.

Attribute access (``get_attr`` / ``set_attr`` / ``env_method`` / ``env_is_wrapped``):

* Over a ``SyncVectorEnv`` (possibly under vector wrappers) these act on its sub-envs exactly
  as ``DummyVecEnv`` does on its envs (``get_wrapper_attr`` for reads and methods, plain
  ``setattr`` on the sub-env object for writes, ``is_wrapped`` for wrapper checks).
  ``has_attr`` is true iff every sub-env has the attribute.
* Over an ``AsyncVectorEnv`` reads use its ``get_attr`` (a callable attribute is called, as
  there); ``set_attr`` writes the given indices (the others are written back with their current
  values; the workers use ``set_wrapper_attr``; a new attribute on a subset is refused);
  ``has_attr`` / ``get_attr`` check ``has_wrapper_attr`` in the workers first, so a missing
  attribute raises ``AttributeError`` here instead of shutting a worker down; ``env_method``
  with a subset of the envs is refused (``AsyncVectorEnv.call`` runs on every worker);
  ``env_is_wrapped`` only sees vector wrappers (the workers' single-env wrappers are not
  visible). ``step_async`` / ``step_wait`` use the workers asynchronously when the
  ``AsyncVectorEnv`` is not wrapped.
* Over a native batched ``VectorEnv`` (one object for the whole batch) the attribute is the
  vector env's own (looked up outer to inner through ``VectorWrapper`` layers, as
  ``get_wrapper_attr``), and ``get_attr`` returns that same object once per requested index.
  ``env_method`` calls the method *once* on the batch and returns its result once per
  requested index. ``set_attr`` sets it on the layer that defines it (else the outermost),
  and refuses a strict subset of the indices (one attribute cannot differ per env).
  ``env_is_wrapped(W)`` is true iff ``W`` is a ``VectorWrapper`` class in the chain (a
  batched env is never wrapped by a single-env ``gym.Wrapper``).

Only array observation/action spaces (``Box``, ``Discrete``, ``MultiDiscrete``,
``MultiBinary``) are supported; ``Dict`` / ``Tuple`` spaces are refused.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv, VectorEnv, VectorWrapper
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

__all__ = ["SB3VecEnv", "unpack_info", "unpack_infos"]

_ARRAY_SPACES = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)
_FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")

_SAME_STEP_HINT = (
    "SB3VecEnv needs a vector env in Gymnasium's SAME_STEP autoreset mode "
    "(metadata['autoreset_mode'] == AutoresetMode.SAME_STEP): build it with "
    "gymnasium.vector.SyncVectorEnv(env_fns, autoreset_mode=AutoresetMode.SAME_STEP) / "
    "AsyncVectorEnv(..., autoreset_mode=AutoresetMode.SAME_STEP), or "
    "gym.make_vec(id, num_envs, vectorization_mode='sync', "
    "vector_kwargs={'autoreset_mode': AutoresetMode.SAME_STEP}); a native vector env "
    "(vectorization_mode='vector_entry_point') must implement SAME_STEP itself: smc_gym's do, with "
    "gym.make_vec(id, num_envs, vectorization_mode='vector_entry_point', "
    "autoreset_mode=AutoresetMode.SAME_STEP)"
)


def _autoreset_mode(vector_env: VectorEnv) -> AutoresetMode | None:
    mode = (getattr(vector_env, "metadata", None) or {}).get("autoreset_mode")
    if mode is None or isinstance(mode, AutoresetMode):
        return mode
    try:
        return AutoresetMode(mode)
    except ValueError:
        return None


def _plain(value: Any) -> Any:
    """A per-env info value detached from the batch: NumPy scalars to Python, arrays copied."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        return value
    return copy.deepcopy(value)


def _column(value: Any, rows: list[int], whole: bool, num_envs: int) -> list[Any]:
    """Envs ``rows``' values of one vector info entry (not a dict): row ``i`` of an array with
    leading axis ``num_envs`` (NumPy scalars as Python scalars, arrays copied), any other value
    copied per env; the same values as ``_plain(value[i])`` / ``_plain(value)`` env by env.
    ``whole``: ``rows`` is every env in order."""
    if not (isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == num_envs):
        return [_plain(value) for _ in rows]
    if value.dtype == object:  # arbitrary Python objects (final_obs-like): each detached
        return [_plain(value[i]) for i in rows]
    if value.ndim == 1:
        items = value.tolist()  # the Python scalars .item() gives, in one call
        return items if whole else [items[i] for i in rows]
    return list(value.copy() if whole else value[rows])  # rows of one fresh copy


def unpack_infos(
    info: dict[str, Any], num_envs: int, rows: list[int] | None = None
) -> list[dict[str, Any]]:
    """Envs ``rows``' dicts (default: all, in order) out of a Gymnasium vector info.

    The vector info is a dict of arrays with ``_key`` masks: ``k`` is in env i's dict iff
    ``info["_k"][i]`` (no mask: always); nested dicts recurse; an array value with leading
    axis ``num_envs`` gives its row i, any other value is the same for every env (copied per
    env). The masks themselves are not copied. Exactly ``[unpack_info(info, i, num_envs) for
    i in rows]``, computed key by key over the batch.
    """
    whole = rows is None or list(rows) == list(range(num_envs))
    rows = list(range(num_envs)) if rows is None else [int(i) for i in rows]
    keys: list[Any] = []
    cols: list[tuple[list[int] | None, list[Any]]] = []  # (positions in rows or None: all, values)
    for key, value in info.items():
        if isinstance(key, str) and key.startswith("_") and key[1:] in info:
            continue  # the mask of info[key[1:]]
        mask = info.get(f"_{key}") if isinstance(key, str) else None
        at = None
        if mask is not None:
            m = np.asarray(mask)
            m = m if whole else m[rows]
            if not (m.dtype == np.bool_ and m.all()):
                flags = m.tolist()
                if not all(flags):
                    at = [p for p, f in enumerate(flags) if f]
                    if not at:
                        continue
        sub, sub_whole = (rows, whole) if at is None else ([rows[p] for p in at], False)
        if isinstance(value, dict):
            cols.append((at, unpack_infos(value, num_envs, sub)))
        else:
            cols.append((at, _column(value, sub, sub_whole, num_envs)))
        keys.append(key)
    if not keys:
        return [{} for _ in rows]
    if all(at is None for at, _ in cols):  # every key for every env: one dict per env at once
        return [dict(zip(keys, values)) for values in zip(*(col for _, col in cols))]
    out: list[dict[str, Any]] = [{} for _ in rows]
    for key, (at, col) in zip(keys, cols):
        for p, v in zip(range(len(rows)) if at is None else at, col):
            out[p][key] = v
    return out


def unpack_info(info: dict[str, Any], index: int, num_envs: int) -> dict[str, Any]:
    """Env ``index``'s dict out of a Gymnasium vector info (see :func:`unpack_infos`)."""
    return unpack_infos(info, num_envs, [index])[0]


def _layers(vector_env: VectorEnv) -> list[VectorEnv]:
    """The vector env and every env under its ``VectorWrapper`` layers, outermost first."""
    chain = [vector_env]
    while isinstance(chain[-1], VectorWrapper):
        chain.append(chain[-1].env)
    return chain


class SB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` view of a Gymnasium ``VectorEnv`` in ``SAME_STEP`` autoreset mode.

    See the module docstring for the exact contract. ``vector_env`` is kept as
    ``self.vector_env``; closing this env closes it.
    """

    def __init__(self, vector_env: VectorEnv) -> None:
        if not isinstance(vector_env, VectorEnv):
            raise TypeError(
                f"SB3VecEnv wraps a gymnasium.vector.VectorEnv, got {type(vector_env).__name__}"
            )
        mode = _autoreset_mode(vector_env)
        if mode != AutoresetMode.SAME_STEP:
            shown = "missing (Gymnasium then assumes NEXT_STEP)" if mode is None else repr(mode)
            raise ValueError(
                f"{vector_env!r}: metadata['autoreset_mode'] is {shown}. {_SAME_STEP_HINT}."
            )
        obs_space, act_space = vector_env.single_observation_space, vector_env.single_action_space
        for what, space in (("observation", obs_space), ("action", act_space)):
            if not isinstance(space, _ARRAY_SPACES):
                raise ValueError(
                    f"SB3VecEnv supports Box/Discrete/MultiDiscrete/MultiBinary {what} spaces, "
                    f"got single_{what}_space={space} (Dict/Tuple spaces are not supported)"
                )
        self.vector_env = vector_env
        base = vector_env.unwrapped
        self._sync: SyncVectorEnv | None = base if isinstance(base, SyncVectorEnv) else None
        self._async: AsyncVectorEnv | None = base if isinstance(base, AsyncVectorEnv) else None
        self._obs_dtype = obs_space.dtype
        self._obs_shape = (int(vector_env.num_envs), *obs_space.shape)
        self._actions: np.ndarray | None = None
        self._stepping_async = False
        super().__init__(int(vector_env.num_envs), obs_space, act_space)
        self.metadata = vector_env.metadata  # as DummyVecEnv: the env's own metadata

    # ------------------------------------------------------------------ reset / step
    def _obs(self, obs: Any) -> np.ndarray:
        out = np.array(obs, dtype=self._obs_dtype)  # a copy, cast as DummyVecEnv's buffer
        if out.shape != self._obs_shape:
            raise ValueError(
                f"{self.vector_env!r} returned observations of shape {out.shape}, expected {self._obs_shape}"
            )
        return out

    def _reset_kwargs(self) -> dict[str, Any]:
        N = self.num_envs
        seeds = list(self._seeds)
        if all(s is None for s in seeds):
            seed: Any = None
        elif all(s is not None for s in seeds) and all(
            int(s) == int(seeds[0]) + i for i, s in enumerate(seeds)
        ):
            seed = int(seeds[0])  # Gymnasium's int seed: env i gets seed + i
        else:
            seed = [None if s is None else int(s) for s in seeds]
        opts = self._options
        if all(not o for o in opts):
            options = None
        elif all(o == opts[0] for o in opts[1:]):
            options = copy.deepcopy(opts[0])
        else:
            raise ValueError(
                f"SB3VecEnv: a Gymnasium VectorEnv takes one options dict for all {N} envs; "
                f"set_options gave different options per env: {opts}"
            )
        return {"seed": seed, "options": options}

    def reset(self) -> VecEnvObs:
        obs, info = self.vector_env.reset(**self._reset_kwargs())
        self._stepping_async = False
        self.reset_infos = unpack_infos(info, self.num_envs)
        # seeds and options are only used once (as DummyVecEnv)
        self._reset_seeds()
        self._reset_options()
        return self._obs(obs)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        shape = (self.num_envs, *self.action_space.shape)
        if actions.shape != shape and actions.size == int(np.prod(shape)):
            actions = actions.reshape(shape)
        self._actions = actions
        if self._async is not None and self.vector_env is self._async:
            self._async.step_async(actions)
            self._stepping_async = True

    def step_wait(self) -> VecEnvStepReturn:
        if self._stepping_async:
            self._stepping_async = False
            obs, rew, term, trunc, info = self._async.step_wait()  # type: ignore[union-attr]
        else:
            if self._actions is None:
                raise RuntimeError("SB3VecEnv.step_wait() called without step_async(actions)")
            obs, rew, term, trunc, info = self.vector_env.step(self._actions)
        self._actions = None
        N = self.num_envs
        term = np.asarray(term, dtype=bool).reshape(N)
        trunc = np.asarray(trunc, dtype=bool).reshape(N)
        dones = term | trunc
        top = {k: v for k, v in info.items() if k not in _FINAL_KEYS}
        infos = unpack_infos(top, N)
        if dones.any():
            self._end_episodes(infos, info, term, trunc, np.flatnonzero(dones).tolist())
        for env_info, done in zip(infos, dones.tolist()):
            if not done:
                env_info["TimeLimit.truncated"] = False
        rewards = np.asarray(rew).reshape(N).astype(np.float32)  # DummyVecEnv's float32 buffer
        return self._obs(obs), rewards, dones, infos

    def _end_episodes(self, infos: list, info: dict, term: np.ndarray, trunc: np.ndarray, ended: list[int]) -> None:
        """``infos[i]`` for the envs ``ended`` that ended at this step: their final info (+
        ``"episode"``, ``"TimeLimit.truncated"``, ``"terminal_observation"``); their unpacked
        top-level info (the next episode's reset info) goes to ``self.reset_infos[i]``."""
        N = self.num_envs
        final_obs, final_obs_mask = info.get("final_obs"), info.get("_final_obs")
        final_info, final_info_mask = info.get("final_info", {}), info.get("_final_info")
        for i in ended:
            if final_obs is None or (final_obs_mask is not None and not final_obs_mask[i]):
                raise RuntimeError(
                    f"{self.vector_env!r}: env {i} ended but info has no final_obs for it "
                    "(not SAME_STEP autoreset semantics)"
                )
        with_final = [i for i in ended if final_info_mask is None or bool(final_info_mask[i])]
        finals = dict(zip(with_final, unpack_infos(final_info, N, with_final)))
        for i in ended:
            now = infos[i]
            env_info = finals.get(i, {})
            if "episode" in now and "episode" not in env_info:
                # episode statistics (gymnasium's vector RecordEpisodeStatistics) describe
                # the episode that ended, not the new one: SB3 reads them in infos[i]
                env_info["episode"] = now.pop("episode")
            env_info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            env_info["terminal_observation"] = _plain(final_obs[i])
            self.reset_infos[i] = now
            infos[i] = env_info

    def close(self) -> None:
        self.vector_env.close()

    # ------------------------------------------------------------------------ render
    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(
                f"The render mode is {self.render_mode}, but this method assumes it is `rgb_array` to obtain images.",
                stacklevel=2,
            )
            return [None for _ in range(self.num_envs)]
        if self._sync is not None:
            return [env.render() for env in self._sync.envs]
        frames = self.vector_env.render()
        if isinstance(frames, (list, tuple)) and len(frames) == self.num_envs:
            return list(frames)
        raise NotImplementedError(
            f"{self.vector_env!r}.render() did not return one frame per env; SB3VecEnv cannot tile it"
        )

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return super().render(mode=mode)

    # ------------------------------------------------------------ attribute access
    def _native_layer(self, name: str) -> VectorEnv | None:
        for layer in _layers(self.vector_env):
            if hasattr(layer, name):
                return layer
        return None

    def _native_get(self, name: str) -> Any:
        layer = self._native_layer(name)
        if layer is None:
            raise AttributeError(f"{self.vector_env!r} has no attribute {name!r}")
        return getattr(layer, name)

    def _async_has(self, name: str) -> list[bool]:
        # asked first: an AttributeError inside an AsyncVectorEnv worker shuts the worker down
        return [bool(h) for h in self._async.call("has_wrapper_attr", name)]  # type: ignore[union-attr]

    def has_attr(self, attr_name: str) -> bool:
        """True if every env has ``attr_name`` (never raises inside AsyncVectorEnv workers)."""
        if self._sync is not None:
            return all(env.has_wrapper_attr(attr_name) for env in self._sync.envs)
        if self._async is not None:
            return all(self._async_has(attr_name))
        return self._native_layer(attr_name) is not None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Per env: the sub-env's attribute (Sync/Async), or the batched env's own attribute."""
        idx = list(self._get_indices(indices))
        if self._sync is not None:
            return [self._sync.envs[i].get_wrapper_attr(attr_name) for i in idx]
        if self._async is not None:
            if not all(self._async_has(attr_name)):
                raise AttributeError(f"not every env of {self.vector_env!r} has {attr_name!r}")
            values = self._async.get_attr(attr_name)
            return [values[i] for i in idx]
        value = self._native_get(attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        idx = list(self._get_indices(indices))
        if self._sync is not None:
            for i in idx:
                setattr(self._sync.envs[i], attr_name, value)
            return
        if self._async is not None:
            current: list[Any] = [None] * self.num_envs
            if len(set(idx)) < self.num_envs:
                if not all(self._async_has(attr_name)):
                    raise ValueError(
                        f"SB3VecEnv.set_attr({attr_name!r}, indices={indices}) over an AsyncVectorEnv: "
                        "a new attribute can only be set for all envs (AsyncVectorEnv.set_attr writes every worker)"
                    )
                current = list(self._async.get_attr(attr_name))
            for i in idx:
                current[i] = value
            self._async.set_attr(attr_name, current)
            return
        if set(idx) != set(range(self.num_envs)):
            raise ValueError(
                f"SB3VecEnv.set_attr({attr_name!r}, indices={indices}): {self.vector_env!r} is one batched env; "
                "its attributes are shared by all envs and can only be set for all indices"
            )
        layer = self._native_layer(attr_name) or self.vector_env
        setattr(layer, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        idx = list(self._get_indices(indices))
        if self._sync is not None:
            return [
                self._sync.envs[i].get_wrapper_attr(method_name)(*method_args, **method_kwargs)
                for i in idx
            ]
        if self._async is not None:
            if sorted(idx) != list(range(self.num_envs)):
                raise NotImplementedError(
                    "SB3VecEnv.env_method over an AsyncVectorEnv runs on every worker; a subset of indices is not supported"
                )
            results = self._async.call(method_name, *method_args, **method_kwargs)
            return [results[i] for i in idx]
        result = self._native_get(method_name)(
            *method_args, **method_kwargs
        )  # once, for the whole batch
        return [result for _ in idx]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        idx = list(self._get_indices(indices))
        vector_wrapped = any(isinstance(layer, wrapper_class) for layer in _layers(self.vector_env))
        if self._sync is not None and not vector_wrapped:
            from stable_baselines3.common import env_util

            return [env_util.is_wrapped(self._sync.envs[i], wrapper_class) for i in idx]
        return [vector_wrapped for _ in idx]

    def __repr__(self) -> str:
        return f"SB3VecEnv({self.vector_env!r})"
