"""Signals of a training run: the first SIGINT/SIGTERM becomes a flag (a checkpoint at the
next rollout boundary, then exit 128 + signal), a second one exits at once.
Re-exported by :mod:`train.checkpoint`."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any


class GracefulExit:
    """Turn the first SIGINT/SIGTERM into a flag (training stops at the next rollout boundary,
    a checkpoint is saved there, the process exits with 128 + signal number); a second one
    exits at once."""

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


class StopAtBoundary(Exception):
    """Raised by the checkpoint callback at a rollout boundary after a signal (checkpoint saved)."""

    def __init__(self, checkpoint: Path) -> None:
        super().__init__(str(checkpoint))
        self.checkpoint = checkpoint
