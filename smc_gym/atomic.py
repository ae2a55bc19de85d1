"""Atomic file writes: a temp file in the same directory, fsync, then ``os.replace``.

A reader (or a run killed at any instant) sees either the old file or the complete new one,
never a truncated mix: ``os.replace`` is atomic on POSIX when source and target are on the
same file system, which a temp file in the target's own directory guarantees. Used by the
leaderboard (result files, episode cache, plots) and by training (checkpoints, run folders).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # not supported on every platform / file system
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO]:
    """Open a temp file next to ``path`` for writing; on a clean exit fsync and rename it over ``path``.

    On an exception the temp file is removed and ``path`` is left untouched.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        kw: dict[str, Any] = {} if "b" in mode else {"encoding": encoding, "newline": ""}
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; these are ordinary shareable files
        replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def replace(tmp: str | os.PathLike, target: str | os.PathLike) -> None:
    """``os.replace(tmp, target)`` then fsync the directory (the rename itself is durable)."""
    os.replace(tmp, target)
    _fsync_dir(Path(target).parent)


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Canonical JSON (sorted keys, 1-space indent, strict: no NaN/inf) written atomically."""
    write_text(path, json.dumps(obj, sort_keys=True, indent=1, allow_nan=False) + "\n")


def jsonable(v: Any) -> Any:
    """``json.dumps`` default for run files: NumPy arrays and scalars to Python, paths to str."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def write_run_json(path: str | os.PathLike, obj: Any) -> None:
    """JSON in the layout of smc-train's run files (2-space indent, sorted keys; NumPy values
    and paths converted by :func:`jsonable`) written atomically."""
    write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=jsonable) + "\n")


def write_with(path: str | os.PathLike, writer: Callable[[str], None]) -> None:
    """Atomic write through a function that only accepts a file name (e.g. ``savefig``).

    ``writer(tmp_name)`` writes the temp file (same directory, same suffix as ``path``).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    # the temp name ends with the target's suffix: savefig infers the format from it and SB3's
    # save would append ".zip" to a name without it
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent)
    os.close(fd)
    try:
        writer(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
