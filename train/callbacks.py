"""SB3 callbacks of a run: the wall-time limit and the periodic evaluation that keeps
``evaluations.json`` and ``best_model.zip`` (its state travels in checkpoints)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from smc_gym.errors import ConfigError
from train import checkpoint as ck
from train.artifacts import BEST_VECNORMALIZE, save_vecnormalize
from train.evaluation import SELECT_BY, Evaluator, selection_score


def make_wall_limit_callback(limit_s: float | None, elapsed: Callable[[], float]):
    """SB3 callback ending training (as done, not interrupted) once the run's wall time, over
    all its segments, exceeds ``limit_s`` (run key ``max_wall_time_s``; None: no limit)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _WallLimit(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.hit = False

        def _on_step(self) -> bool:
            if limit_s is not None and elapsed() > float(limit_s):
                self.hit = True
                return False
            return True

    return _WallLimit()



def make_eval_callback(run_dir: Path, evaluator: Evaluator, every: int, stopper: ck.GracefulExit,
                       select_by: str = "return", restore: dict[str, Any] | None = None,
                       save_best: Callable[[Any], None] | None = None):
    """Periodic evaluation (at rollout ends, every ``every`` timesteps) and ``best_model.zip``.

    ``restore`` is the callback's state saved in the checkpoint resumed from (``get_state``:
    evaluations done, best score, step of the last evaluation): the history in
    evaluations.json is cut back to the checkpoint's and the schedule continues as if never
    interrupted. Without it (a new run) the history starts empty."""
    from stable_baselines3.common.callbacks import BaseCallback

    if select_by not in SELECT_BY:  # fail before training, not at the first evaluation
        raise ConfigError(f"select_by must be one of {list(SELECT_BY)}, got {select_by!r}")

    class _Eval(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last = 0
            self.history: list[dict[str, Any]] = []
            self.best = -np.inf
            self.restored = restore is not None
            if restore is not None:
                path = run_dir / "evaluations.json"
                hist = ck.read_json(path) if path.exists() else []
                if not isinstance(hist, list):
                    raise ck.UnsafeRunFileError(f"{path}: not a JSON list of evaluations")
                self.history = hist[: int(restore.get("n_evals", 0))]
                self.best = -np.inf if restore.get("best") is None else float(restore["best"])
                self.last = int(restore.get("last", 0))

        def get_state(self) -> dict[str, Any]:
            return {"n_evals": len(self.history), "best": None if not np.isfinite(self.best) else float(self.best),
                    "last": int(self.last)}

        def _on_training_start(self) -> None:
            if not self.restored:
                self.last = self.num_timesteps
            if every and self.num_timesteps == 0 and not self.history:
                # the starting point (e.g. a warm start) is a candidate for best_model too
                self._evaluate()

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            # also after a signal: the stop comes at the next rollout start, and a resumed
            # run must find this evaluation done, as an uninterrupted one would
            if not every or self.num_timesteps - self.last < every:
                return
            self.last = self.num_timesteps
            self._evaluate()

        def _evaluate(self) -> None:
            res = evaluator(self.model)
            rec = {k: v for k, v in res.items() if k != "episodes"}
            rec["timesteps"] = int(self.num_timesteps)
            self.history.append(rec)
            ck.atomic_write_json(run_dir / "evaluations.json", self.history)
            self.logger.record("eval/mean_return", rec["return"])
            self.logger.record("eval/mean_iae", rec["iae"])
            self.logger.record("eval/mean_ci", rec["ci"])
            score = selection_score(rec, select_by)
            if score > self.best:
                self.best = score
                # the observation statistics the best model was evaluated (and trained) with,
                # in its .npz and its sidecar: written first, so a best_model.zip never pairs
                # with older statistics
                if save_best is not None:
                    save_best(self.model)
                else:
                    save_vecnormalize(self.model, run_dir / BEST_VECNORMALIZE)
                    ck.atomic_write_path(run_dir / "best_model.zip", self.model.save)

    return _Eval()

