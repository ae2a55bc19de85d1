"""Safe run-folder files: atomic writes (temp file, fsync, rename) and readers that never
run code (plain JSON, ``.npz`` with ``allow_pickle=False``, the ``*.pth`` members of an SB3
zip through ``torch.load(weights_only=True)`` with a size limit). A run folder is untrusted
input: a file not in the expected format is refused (:class:`UnsafeRunFileError`).
Re-exported by :mod:`train.checkpoint`."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from smc_gym import atomic
from smc_gym.atomic import jsonable as _jsonable  # noqa: F401 - re-exported by train.checkpoint
from smc_gym.errors import ConfigError

MAX_MEMBER_BYTES = 256 * 1024 * 1024


class UnsafeRunFileError(ConfigError):
    """A run-folder file that is not in the expected safe format (never executed, refused)."""


# ---------------------------------------------------------------------------- atomic files
def atomic_write(path: str | Path, write: Callable[[Any], None], mode: str = "wb") -> Path:
    """Write ``path`` atomically: ``write(fileobj)`` into a temp file next to it, then rename."""
    with atomic.atomic_open(path, mode) as f:
        write(f)
    return Path(path)


def atomic_write_path(path: str | Path, write: Callable[[str], None]) -> Path:
    """Like :func:`atomic_write` for writers that take a file NAME (SB3 ``save``): the temp
    name keeps the suffix so SB3 adds none."""
    atomic.write_with(path, write)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write(path, lambda f: f.write(text), mode="w")


def atomic_write_json(path: str | Path, data: Any) -> Path:
    atomic.write_run_json(path, data)
    return Path(path)


def atomic_write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    """``np.savez`` of plain numeric arrays, atomically (read back with :func:`read_npz`)."""
    return atomic_write(path, lambda f: np.savez(f, **{k: np.asarray(v) for k, v in arrays.items()}))


# --------------------------------------------------------------------------- safe reading
def read_json(path: str | Path) -> Any:
    """Plain JSON (parsing JSON runs no code); a file that is not JSON is refused, naming it."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UnsafeRunFileError(f"{path}: not plain JSON ({type(exc).__name__}: {exc}); refused") from exc


def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` read with ``allow_pickle=False``: numeric/bool arrays only;
    a pickle, an object array or anything else is refused with an error naming the file."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise ValueError("a single .npy array, not an .npz archive")
            out = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise
    except Exception as exc:  # noqa: BLE001 - np.load refuses pickles / object arrays with ValueError
        raise UnsafeRunFileError(f"{path}: not a plain .npz of numeric arrays "
                                 f"({type(exc).__name__}: {str(exc)[:200]}); refused, nothing was executed") from exc
    for k, v in out.items():
        if v.dtype.kind not in "biuf":
            raise UnsafeRunFileError(f"{path}: array {k!r} has dtype {v.dtype}, not a numeric dtype; refused")
    return out


def _read_member(zf: zipfile.ZipFile, name: str, path: Path, limit: int = MAX_MEMBER_BYTES) -> bytes:
    """One zip member, in memory, refused past ``limit`` bytes (declared AND decompressed)."""
    info = zf.getinfo(name)
    if info.file_size > limit:
        raise UnsafeRunFileError(f"{path}: member {name!r} is {info.file_size} bytes (limit {limit}); refused")
    with zf.open(info) as fh:
        raw = fh.read(limit + 1)
    if len(raw) > limit:
        raise UnsafeRunFileError(f"{path}: member {name!r} exceeds {limit} bytes; refused")
    return raw


def read_zip_tensors(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``*.pth`` members of an SB3 zip, each through ``torch.load(weights_only=True)``
    (size-limited in-memory reads); the pickled ``data`` member is never read. Returns
    (state dicts by object name, pytorch variables)."""
    import torch

    path = Path(path)
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise UnsafeRunFileError(f"{path}: not an SB3 zip ({exc}); refused") from exc
    params: dict[str, Any] = {}
    variables: dict[str, Any] = {}
    with zf:
        names = zf.namelist()
        if len(names) > 100:
            raise UnsafeRunFileError(f"{path}: {len(names)} zip members (an SB3 zip has < 10); refused")
        for name in names:
            if not name.endswith(".pth"):
                continue
            raw = _read_member(zf, name, path)
            try:
                obj = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
            except Exception as exc:  # noqa: BLE001 - the restricted unpickler refuses code
                msg = str(exc).splitlines()[0][:200] if str(exc) else ""
                raise UnsafeRunFileError(
                    f"{path}: member {name!r} refused by torch.load(weights_only=True) "
                    f"({type(exc).__name__}: {msg}); nothing was executed"
                ) from exc
            if not isinstance(obj, dict):
                raise UnsafeRunFileError(f"{path}: member {name!r} is a {type(obj).__name__}, not a state dict")
            if name == "pytorch_variables.pth":
                variables = obj
            else:
                params[name[: -len(".pth")]] = obj
    if "policy" not in params:
        raise UnsafeRunFileError(f"{path}: no 'policy.pth' member (not an SB3 model zip)")
    return params, variables


def zip_num_timesteps(path: str | Path) -> int | None:
    """``num_timesteps`` of an SB3 zip, read as plain JSON from its ``data`` member (every
    other field ignored, nothing unpickled); None if absent."""
    try:
        with zipfile.ZipFile(path) as zf:
            raw = _read_member(zf, "data", Path(path), 16 * 1024 * 1024)
        v = json.loads(raw.decode("utf-8")).get("num_timesteps")
    except (KeyError, zipfile.BadZipFile, OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
        return None
    return int(v) if isinstance(v, int) and not isinstance(v, bool) else None


def load_weights(model: Any, path: str | Path) -> None:
    """Put the weights, optimizer states and torch variables (SAC's ``log_ent_coef``) of the SB3
    zip ``path`` into ``model`` (built from the run's config), without unpickling ``data``."""
    import torch
    from stable_baselines3.common.save_util import recursive_setattr

    params, variables = read_zip_tensors(path)
    names, var_names = model._get_torch_save_params()
    if set(params) != set(names):
        raise UnsafeRunFileError(f"{path}: members {sorted(params)} do not match the model's {sorted(names)} "
                                 f"(not a checkpoint of this run's algorithm/config)")
    try:
        model.set_parameters(params, exact_match=True, device=model.device)
    except (RuntimeError, ValueError, KeyError) as exc:
        raise UnsafeRunFileError(f"{path}: weights do not fit the model rebuilt from the run's config: "
                                 f"{str(exc).splitlines()[0][:300]}") from exc
    for name in var_names:
        t = variables.get(name)
        if t is None:
            continue
        if not isinstance(t, torch.Tensor):
            raise UnsafeRunFileError(f"{path}: pytorch variable {name!r} is not a tensor")
        recursive_setattr(model, f"{name}.data", t.data)

