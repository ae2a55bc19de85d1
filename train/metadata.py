"""Run metadata: git commit, package versions, host, times, the default run folder, and the
safe reader of a run folder's ``run.json``/``config.yml``."""

from __future__ import annotations

import datetime as _dt
import subprocess
from pathlib import Path
from typing import Any

from eval.provenance import versions  # noqa: F401 - the one list of versions (run.json, eval.json)
from smc_gym.errors import ConfigError
from train import checkpoint as ck


def git_info() -> dict[str, Any]:
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, None
    return {"commit": commit or None, "dirty": dirty}



def tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def default_run_dir(env_id: str, algo: str, seed: int, root: str = "runs") -> Path:
    slug = env_id.replace("smc_gym/", "").replace("/", "_")
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{slug}-{algo}-s{seed}-{stamp}"



def read_run(run_dir: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    from smc_gym.yamlio import load_yaml_file  # the one safe reader: no aliases, no tags, bounded

    if not (run_dir / "config.yml").is_file():
        raise ConfigError(f"{run_dir} is not a run folder (no run.json/config.yml)")
    try:
        meta = ck.read_json(run_dir / "run.json")
    except FileNotFoundError as exc:
        raise ConfigError(f"{run_dir} is not a run folder (no run.json/config.yml)") from exc
    try:
        cfg = load_yaml_file(run_dir / "config.yml")
    except ConfigError as exc:
        raise ck.UnsafeRunFileError(f"{run_dir / 'config.yml'}: not plain YAML: {exc}") from exc
    if not isinstance(meta, dict) or not isinstance(cfg, dict) or not isinstance(meta.get("spec"), dict):
        raise ck.UnsafeRunFileError(f"{run_dir}: run.json/config.yml are not smc-train's mappings")
    return meta, cfg

