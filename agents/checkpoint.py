"""Safe reading of Stable-Baselines3 checkpoints (``.zip``) and their sidecars: reading never
runs code and never takes unbounded memory.

SB3's own ``load`` unpickles ``data``'s ``:serialized:`` fields (cloudpickle) and the
``.pth`` files, so a crafted zip runs arbitrary code when loaded. Here:

* the file must be a regular file of at most :data:`MAX_FILE_BYTES` (64 MiB; checked on its
  size before reading, and the read stops past the limit), with at most
  :data:`MAX_ZIP_ENTRIES` members; it is read once, in memory; nothing is extracted to disk;
* only ``policy.pth`` is decompressed, at most :data:`MAX_WEIGHTS_BYTES` (64 MiB) of it: the
  declared size is checked AND the decompression stops past the limit (declared sizes can
  lie); ``data`` is not read at all unless asked for (``read_data=True``; then at most
  :data:`MAX_DATA_BYTES`, parsed as JSON nested at most :data:`MAX_JSON_DEPTH` deep, every
  ``:serialized:`` field dropped unread);
* ``policy.pth`` goes through ``torch.load(..., weights_only=True)`` (torch's restricted
  unpickler: tensors and plain containers only, no imports, no calls); anything it refuses,
  or any value that is not a tensor, is refused.

Every refusal is an :class:`UnsafeCheckpointError` (a ``ValueError``) naming the file, and the
limit when one is exceeded. The network itself is rebuilt by :mod:`agents.sb3_net`; the
policy acting on the plain env is :mod:`agents.runs`.

What the weights cannot say comes from the command line (``NAME=PATH:ENV_ID``) or a
plain-JSON sidecar ``<zip>.json`` (at most :data:`MAX_SIDECAR_BYTES`; unknown keys are
refused, every value is type-checked by :func:`check_sidecar`; ``null`` means the default):

=================== ===========================================================================
env_id              the id the model was trained on; a ``...Residual-v0`` id implies the
                    residual wrapper with that id's base, scale and agent period
residual            true/false: the model outputs a residual in [-1, 1] (``ResidualSMC``)
base                base controller of the residual (registry name, e.g. "cartpole/ftsmc_sta")
base_kwargs         gains of the base controller (JSON object)
scale               residual scale per action entry (physical unit): a number or a list
agent_period        control steps per agent decision (action held in between): integer >= 1
base_action_in_obs  true/false: the residual agent saw u_base / action_high appended to its
                    observation
algo                "PPO", "A2C", "SAC" or "TD3" (default: inferred from the tensor names)
net_arch            SB3 ``net_arch``: a list of layer sizes or {"pi": [...], "vf"/"qf": [...]}
                    (default: inferred from the tensor shapes)
activation_fn       a name of :data:`agents.sb3_net.ACTIVATIONS` ("tanh", "relu", "elu",
                    "leaky_relu", "gelu"; default: the algorithm's default)
obs_mean, obs_var   VecNormalize statistics as lists of numbers (both or neither), with
                    clip_obs (> 0, default 10) and epsilon (>= 0, default 1e-8)
obs_indices         entries of the agent observation the model sees (smc-train ``obs_indices``):
                    a list of integers
rescale_action      true/false. Pure RL: true, the model acts in [-1, 1], mapped to the env's
                    Box (smc-train's default ``RescaleAction``); false: it acts in the Box itself
=================== ===========================================================================

A model saved by ``smc-train`` for a pure-RL id therefore needs ``"rescale_action": true``
in its sidecar (the SB3 zip itself does not say it in plain data).
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import os
import re
import stat
import zipfile
from dataclasses import asdict, dataclass, field
from typing import Any

from agents.sb3_net import ACTIVATIONS, ALGOS, UnsafeCheckpointError

MiB = 1024 * 1024
MAX_FILE_BYTES = 64 * MiB  # the whole checkpoint file
MAX_ZIP_ENTRIES = 1000  # members of the zip (an SB3 zip has ~5)
MAX_WEIGHTS_BYTES = 64 * MiB  # policy.pth, decompressed
MAX_DATA_BYTES = 4 * MiB  # SB3's ``data`` JSON, decompressed (only read on request)
MAX_SIDECAR_BYTES = 1 * MiB  # the plain-JSON sidecar
MAX_JSON_DEPTH = 64  # nesting of any JSON parsed here
SIDECAR_KEYS = {
    "env_id", "residual", "base", "base_kwargs", "scale", "agent_period", "base_action_in_obs", "algo",
    "net_arch", "activation_fn", "obs_mean", "obs_var", "clip_obs", "epsilon", "obs_indices", "rescale_action",
}

__all__ = [
    "ALGOS", "MAX_DATA_BYTES", "MAX_FILE_BYTES", "MAX_JSON_DEPTH", "MAX_SIDECAR_BYTES", "MAX_WEIGHTS_BYTES",
    "MAX_ZIP_ENTRIES", "SIDECAR_KEYS", "CheckpointSpec", "UnsafeCheckpointError", "check_sidecar", "file_sha256",
    "load_json", "read_checkpoint", "read_sidecar", "resolve_spec",
]


# ------------------------------------------------------------------------------ bounded reads
def _read_file(path: str, limit: int, what: str) -> bytes:
    """A regular file's bytes, refused (before reading) when larger than ``limit``."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise FileNotFoundError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from exc
    if not stat.S_ISREG(st.st_mode):
        raise UnsafeCheckpointError(f"{path}: the {what} must be a regular file")
    if st.st_size > limit:
        raise UnsafeCheckpointError(f"{path}: the {what} is {st.st_size} bytes, over the limit of {limit} bytes")
    with open(path, "rb") as fh:
        raw = fh.read(st.st_size)
        if fh.read(1):  # it grew since the stat: refused rather than read on
            raise UnsafeCheckpointError(f"{path}: the {what} grew while being read (limit {limit} bytes)")
    return raw


def file_sha256(path: str | os.PathLike, limit: int = MAX_FILE_BYTES) -> str:
    """sha256 of a checkpoint file (refused over ``limit`` bytes, before hashing)."""
    p = os.fspath(path)
    if os.path.getsize(p) > limit:
        raise UnsafeCheckpointError(f"{p}: the checkpoint is {os.path.getsize(p)} bytes, over the limit of {limit} bytes")
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


_JSON_SPECIAL = re.compile(rb'[\[\]{}"\\]')


def json_depth_ok(raw: bytes, max_depth: int) -> bool:
    """True if the JSON text nests arrays/objects at most ``max_depth`` deep (strings skipped);
    one linear pass over the bracket, quote and backslash characters only."""
    depth, in_str, skip = 0, False, -1
    for m in _JSON_SPECIAL.finditer(raw):
        p = m.start()
        if p == skip:
            continue
        c = raw[p]
        if in_str:
            if c == 0x5C:  # backslash: the next character is escaped
                skip = p + 1
            elif c == 0x22:
                in_str = False
        elif c == 0x22:
            in_str = True
        elif c in (0x5B, 0x7B):
            depth += 1
            if depth > max_depth:
                return False
        elif c in (0x5D, 0x7D):
            depth -= 1
    return True


def load_json(raw: bytes, where: str, max_bytes: int, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Parse JSON bytes with a size and a nesting limit (:class:`UnsafeCheckpointError` past
    them, ``ValueError`` for text that is not JSON)."""
    if len(raw) > max_bytes:
        raise UnsafeCheckpointError(f"{where}: {len(raw)} bytes of JSON, over the limit of {max_bytes} bytes")
    if not json_depth_ok(raw, max_depth):
        raise UnsafeCheckpointError(f"{where}: JSON nested deeper than the limit of {max_depth} levels")
    try:
        return json.loads(raw.decode("utf-8"))
    except RecursionError as exc:  # not reached after the depth check; kept as a guard
        raise UnsafeCheckpointError(f"{where}: JSON nested deeper than the limit of {max_depth} levels") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{where}: not plain JSON: {exc}") from exc


def _open_zip(raw: bytes, path: str) -> zipfile.ZipFile:
    fh = io.BytesIO(raw)
    try:  # the member count and directory size, from the end record, before ZipFile parses it
        end = zipfile._EndRecData(fh)  # the function ZipFile itself uses (handles zip64)
    except Exception:  # noqa: BLE001 - a private helper: if it changes, ZipFile still checks
        end = ()
    if end and (end[zipfile._ECD_ENTRIES_TOTAL] > MAX_ZIP_ENTRIES or end[zipfile._ECD_SIZE] > MAX_ZIP_ENTRIES * 1024):
        raise UnsafeCheckpointError(
            f"{path}: the zip declares {end[zipfile._ECD_ENTRIES_TOTAL]} members ({end[zipfile._ECD_SIZE]} bytes of "
            f"directory), over the limit of {MAX_ZIP_ENTRIES} members")
    try:
        zf = zipfile.ZipFile(fh)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as exc:
        raise UnsafeCheckpointError(f"{path}: not an SB3 checkpoint (not a zip file): {exc}") from exc
    if len(zf.infolist()) > MAX_ZIP_ENTRIES:
        raise UnsafeCheckpointError(f"{path}: the zip has {len(zf.infolist())} members, over the limit of {MAX_ZIP_ENTRIES}")
    return zf


def _read_member(zf: zipfile.ZipFile, name: str, path: str, limit: int) -> bytes | None:
    """One member's bytes, at most ``limit`` of them whatever the zip declares."""
    try:
        info = zf.getinfo(name)
    except KeyError:
        return None
    if info.file_size > limit:
        raise UnsafeCheckpointError(f"{path}: member {name!r} declares {info.file_size} bytes, over the limit of {limit} bytes")
    # zipfile stops at the declared size (then fails the CRC): read against the limit instead,
    # so that a member holding more than it declares is named as such (the margin keeps
    # zipfile's read-ahead from reaching the probe size, where it would check the CRC of a
    # truncated stream)
    probe = copy.copy(info)
    probe.file_size = limit + (1 << 20)
    try:
        with zf.open(probe) as fh:
            data = fh.read(limit + 1)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, RuntimeError, NotImplementedError) as exc:
        raise UnsafeCheckpointError(f"{path}: member {name!r} is corrupt: {type(exc).__name__}: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - zlib.error, lzma/bz2 errors: a corrupt stream
        raise UnsafeCheckpointError(f"{path}: member {name!r} is corrupt: {type(exc).__name__}: {exc}") from exc
    if len(data) > limit:
        raise UnsafeCheckpointError(f"{path}: member {name!r} decompresses to more than the limit of {limit} bytes "
                                    f"(it declares {info.file_size})")
    if len(data) != info.file_size:
        raise UnsafeCheckpointError(f"{path}: member {name!r} holds {len(data)} bytes but declares {info.file_size}")
    return data


def _plain(obj: Any) -> Any:
    """Drop every ``:serialized:`` field (cloudpickle) from parsed JSON (depth already bounded)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items() if k != ":serialized:" and not (
            isinstance(v, dict) and ":serialized:" in v)}
    if isinstance(obj, list):
        return [_plain(v) for v in obj]
    return obj


def read_checkpoint(path: str | os.PathLike, expected_sha256: str | None = None, read_data: bool = False) -> dict:
    """Read the weights of an SB3 zip without running code, within the size limits above.

    Returns ``{"state_dict": {name: tensor}, "data": dict, "sha256": str}``: ``data`` is the
    plain part of SB3's ``data`` member when ``read_data`` (else ``{}``, never parsed); raises
    :class:`UnsafeCheckpointError` for anything that is not plain tensors or exceeds a limit.
    """
    import torch

    path = os.fspath(path)
    raw = _read_file(path, MAX_FILE_BYTES, "checkpoint")
    sha = hashlib.sha256(raw).hexdigest()
    if expected_sha256 is not None and sha != expected_sha256:
        raise UnsafeCheckpointError(f"{path}: file changed since the run started (sha256 {sha[:12]} != {expected_sha256[:12]})")
    with _open_zip(raw, path) as zf:
        pth = _read_member(zf, "policy.pth", path, MAX_WEIGHTS_BYTES)
        if pth is None:
            raise UnsafeCheckpointError(f"{path}: no 'policy.pth' in the zip (members: {zf.namelist()[:10]})")
        data_raw = _read_member(zf, "data", path, MAX_DATA_BYTES) if read_data else None
    del raw
    try:
        sd = torch.load(io.BytesIO(pth), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch's restricted unpickler refuses code
        first = (str(exc).splitlines() or [""])[0]
        raise UnsafeCheckpointError(
            f"{path}: policy.pth refused by torch.load(weights_only=True): it holds more than "
            f"tensors ({type(exc).__name__}: {first[:200]})"
        ) from exc
    if not isinstance(sd, dict) or not sd:
        raise UnsafeCheckpointError(f"{path}: policy.pth must be a non-empty dict of tensors, got {type(sd).__name__}")
    for k, v in sd.items():
        if not isinstance(k, str) or not isinstance(v, torch.Tensor):
            raise UnsafeCheckpointError(f"{path}: policy.pth entry {k!r} is a {type(v).__name__}, not a tensor")
    data: dict = {}
    if data_raw is not None:
        try:
            parsed = load_json(data_raw, f"{path}: member 'data'", MAX_DATA_BYTES)
        except UnsafeCheckpointError:
            raise
        except ValueError:
            parsed = {}  # not JSON: ignored (never unpickled)
        if isinstance(parsed, dict):
            data = _plain(parsed)
    return {"state_dict": dict(sd), "data": data, "sha256": sha}


# ------------------------------------------------------------------------------- the sidecar
def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _layers_ok(v: Any) -> bool:
    return isinstance(v, list) and all(_int(n) and n >= 1 for n in v)


def _num_list(v: Any, lo: float | None = None) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(_num(x) and (lo is None or x >= lo) for x in v)


_SIDECAR_TYPES: dict[str, tuple[Any, str]] = {
    "env_id": (lambda v: isinstance(v, str) and v != "", "a non-empty string (a registered env id)"),
    "residual": (lambda v: isinstance(v, bool), "true or false (a JSON boolean)"),
    "base": (lambda v: isinstance(v, str) and "/" in v, 'a policy name string such as "cartpole/ftsmc_sta"'),
    "base_kwargs": (lambda v: isinstance(v, dict), "a JSON object of the base controller's gains"),
    "scale": (lambda v: (_num(v) and v >= 0) or _num_list(v, 0.0), "a number >= 0 or a non-empty list of numbers >= 0"),
    "agent_period": (lambda v: _int(v) and v >= 1, "an integer >= 1"),
    "base_action_in_obs": (lambda v: isinstance(v, bool), "true or false (a JSON boolean)"),
    "algo": (lambda v: isinstance(v, str) and v.upper() in ALGOS, f"one of {list(ALGOS)}"),
    "net_arch": (lambda v: (_layers_ok(v) and len(v) > 0) or (
        isinstance(v, dict) and v and set(v) <= {"pi", "vf", "qf"} and all(_layers_ok(x) for x in v.values())),
        'a list of layer sizes (integers >= 1) or an object {"pi": [...], "vf": [...]} / {"pi": [...], "qf": [...]}'),
    "activation_fn": (lambda v: isinstance(v, str) and v.lower() in ACTIVATIONS, f"one of {sorted(ACTIVATIONS)}"),
    "obs_mean": (lambda v: _num_list(v), "a non-empty list of finite numbers"),
    "obs_var": (lambda v: _num_list(v, 0.0), "a non-empty list of finite numbers >= 0"),
    "clip_obs": (lambda v: _num(v) and v > 0, "a number > 0"),
    "epsilon": (lambda v: _num(v) and v >= 0, "a number >= 0"),
    "obs_indices": (lambda v: isinstance(v, list) and len(v) > 0 and all(_int(i) for i in v),
                    "a non-empty list of integers"),
    "rescale_action": (lambda v: isinstance(v, bool), "true or false (a JSON boolean)"),
}


def _show(v: Any) -> str:
    s = json.dumps(v) if not isinstance(v, (set, tuple)) else repr(v)
    kind = {bool: "boolean", int: "integer", float: "number", str: "string", list: "list", dict: "object"}.get(type(v), type(v).__name__)
    return f"{kind} {s[:80]}{'...' if len(s) > 80 else ''}"


def check_sidecar(d: Any, where: str) -> dict:
    """Check a sidecar's keys and value types (``null`` = the default); returns it unchanged.
    Raises ``ValueError`` naming ``where`` (the file), the key and the expected type."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: sidecar must be a JSON object, got {type(d).__name__}")
    unknown = sorted(set(d) - SIDECAR_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown sidecar keys {unknown}; allowed: {sorted(SIDECAR_KEYS)}")
    for key, v in d.items():
        ok, expected = _SIDECAR_TYPES[key]
        if v is not None and not ok(v):
            raise ValueError(f"{where}: sidecar key {key!r} must be {expected}, got {_show(v)}")
    mean, var = d.get("obs_mean"), d.get("obs_var")
    if (mean is None) != (var is None):
        raise ValueError(f"{where}: sidecar keys 'obs_mean' and 'obs_var' go together (give both or neither)")
    if mean is not None and len(mean) != len(var):
        raise ValueError(f"{where}: sidecar keys 'obs_mean' ({len(mean)} entries) and 'obs_var' ({len(var)}) differ in length")
    return d


def sidecar_path(zip_path: str | os.PathLike) -> str | None:
    """The sidecar of a zip: ``<zip>.json``, else ``<zip minus .zip>.json``; None if neither exists."""
    p = os.fspath(zip_path)
    for cand in (p + ".json", os.path.splitext(p)[0] + ".json"):
        if os.path.isfile(cand):
            return cand
    return None


def read_sidecar(zip_path: str | os.PathLike) -> tuple[dict, str]:
    """The checked plain-JSON sidecar of a zip and its sha256 (``({}, '')`` if none)."""
    cand = sidecar_path(zip_path)
    if cand is None:
        return {}, ""
    raw = _read_file(cand, MAX_SIDECAR_BYTES, "sidecar")
    try:
        d = load_json(raw, cand, MAX_SIDECAR_BYTES)
    except UnsafeCheckpointError:
        raise
    except ValueError as exc:
        raise ValueError(f"{cand}: sidecar must be plain JSON: {exc}") from exc
    return check_sidecar(d, cand), hashlib.sha256(raw).hexdigest()


# ---------------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class CheckpointSpec:
    """How a checkpoint acts in its env (from the command line and the sidecar)."""

    env_id: str  # the base (non-residual) env the entry is evaluated on
    trained_env_id: str  # the id given (may be a residual id)
    residual: bool = False
    base: str | None = None
    base_kwargs: dict = field(default_factory=dict)
    scale: tuple[float, ...] | None = None
    agent_period: int = 1
    base_action_in_obs: bool = True
    algo: str | None = None
    net_arch: Any = None
    activation_fn: str | None = None
    obs_mean: tuple[float, ...] | None = None
    obs_var: tuple[float, ...] | None = None
    clip_obs: float = 10.0
    epsilon: float = 1e-8
    obs_indices: tuple[int, ...] | None = None
    rescale_action: bool = False

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> CheckpointSpec:
        return cls(**d)


def resolve_spec(env_id: str | None, sidecar: dict, where: str, sidecar_file: str | None = None) -> CheckpointSpec:
    """Combine the command-line env id, the (checked) sidecar and the registered residual ids."""
    from smc_gym.registration import ENVS, RESIDUAL_ENVS

    sidecar = {k: v for k, v in check_sidecar(sidecar, sidecar_file or where).items() if v is not None}
    given = env_id or sidecar.get("env_id")
    if not given:
        hint = (f"the sidecar {sidecar_file} has no 'env_id'" if sidecar_file else "no sidecar <zip>.json was found")
        raise ValueError(
            f"{where}: cannot tell which env the checkpoint is for ({hint}); give NAME=PATH:ENV_ID "
            f"(e.g. :smc_gym/CartPoleResidual-v0) or an 'env_id' in the sidecar <zip>.json"
        )
    kw: dict[str, Any] = {}
    if given in RESIDUAL_ENVS:
        base_id, base, scale, period = RESIDUAL_ENVS[given]
        kw.update(env_id=base_id, residual=True, base=base, scale=tuple(scale), agent_period=period)
    elif given in ENVS:
        kw.update(env_id=given, residual=False)
    else:
        raise ValueError(f"{where}: unknown env id {given!r}; valid: {sorted(ENVS) + sorted(RESIDUAL_ENVS)}")
    for k in ("residual", "base", "base_kwargs", "agent_period", "base_action_in_obs", "net_arch",
              "activation_fn", "rescale_action"):
        if k in sidecar:
            kw[k] = sidecar[k]
    if "algo" in sidecar:
        kw["algo"] = sidecar["algo"].upper()
    for k in ("clip_obs", "epsilon"):
        if k in sidecar:
            kw[k] = float(sidecar[k])
    for k in ("scale", "obs_mean", "obs_var"):
        if k in sidecar:
            v = sidecar[k]
            kw[k] = tuple(float(x) for x in (v if isinstance(v, list) else [v]))
    if "obs_indices" in sidecar:
        kw["obs_indices"] = tuple(int(i) for i in sidecar["obs_indices"])
    if kw.get("residual") and not kw.get("base"):
        raise ValueError(f"{where}: a residual checkpoint needs a 'base' controller name in the sidecar")
    return CheckpointSpec(trained_env_id=given, **kw)
