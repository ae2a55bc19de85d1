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



class ProgressDisplay:
    """The progress bar of ``smc-train`` (tqdm, on stderr), shown from the start of a segment.

    Its total is the run's requested total timesteps (agent steps); the count shown never
    exceeds it (PPO collects whole rollouts of ``n_steps * n_envs`` steps, so ``learn`` may end
    a little past the total: the bar then reads total/total). Before ``learn`` it names the
    phase being run (``phase("warm start")``); during ``learn`` it shows the training
    throughput (``fps``: see :class:`LearnClock`). ``enabled=False`` shows nothing."""

    def __init__(self, total: int, initial: int, enabled: bool = True) -> None:
        self.total = int(total)
        self.shown = min(int(initial), self.total)
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self.shown, unit="step", dynamic_ncols=True,
                            desc="smc-train",
                            bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}{postfix}]")

    def phase(self, name: str) -> None:
        if self.bar is not None:
            self.bar.set_description(f"smc-train: {name}")
            self.bar.refresh()

    def update(self, num_timesteps: int, fps: float | None = None) -> None:
        n = min(int(num_timesteps), self.total)
        if self.bar is not None:
            if n > self.shown:
                self.bar.update(n - self.shown)
            if fps is not None:
                self.bar.set_postfix_str(f"{fps:,.0f} fps", refresh=False)
        self.shown = max(self.shown, n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class LearnClock:
    """The training throughput of a segment: ``fps`` = agent steps taken by ``learn`` / the
    seconds of ``learn`` spent outside the periodic evaluations (rollouts, updates,
    checkpoints and callbacks count; the warm start, model build and final evaluation are not
    part of ``learn``). ``timed(evaluator)`` wraps an evaluator so that its seconds are kept
    apart."""

    def __init__(self) -> None:
        self.t_start: float | None = None
        self.t_stop: float | None = None
        self.steps_start = 0
        self.eval_s = 0.0

    def start(self, num_timesteps: int) -> None:
        import time

        self.t_start, self.t_stop, self.steps_start = time.perf_counter(), None, int(num_timesteps)

    def stop(self) -> None:
        """``learn`` returned: :meth:`seconds` stays what it is now."""
        import time

        if self.t_start is not None and self.t_stop is None:
            self.t_stop = time.perf_counter()

    def seconds(self) -> float:
        import time

        if self.t_start is None:
            return 0.0
        end = time.perf_counter() if self.t_stop is None else self.t_stop
        return max(end - self.t_start - self.eval_s, 0.0)

    def fps(self, num_timesteps: int) -> float | None:
        s = self.seconds()
        return None if self.t_start is None or s <= 0 else (int(num_timesteps) - self.steps_start) / s

    def timed(self, evaluator: Callable[[Any], dict]) -> Callable[[Any], dict]:
        import time

        def run(model: Any) -> dict:
            t = time.perf_counter()
            try:
                return evaluator(model)
            finally:
                self.eval_s += time.perf_counter() - t

        return run


def make_progress_callback(display: ProgressDisplay, clock: LearnClock, every_s: float = 0.5):
    """SB3 callback: starts ``clock`` with ``learn`` and updates ``display`` (count and fps)."""
    import time

    from stable_baselines3.common.callbacks import BaseCallback

    class _Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self._next = 0.0

        def _on_training_start(self) -> None:
            if clock.t_start is None:  # the runner starts it just before learn()
                clock.start(self.num_timesteps)
            display.phase("training")

        def _on_step(self) -> bool:
            now = time.perf_counter()
            if now >= self._next:
                self._next = now + every_s
                display.update(self.num_timesteps, clock.fps(self.num_timesteps))
            return True

        def _on_rollout_end(self) -> None:
            display.update(self.num_timesteps, clock.fps(self.num_timesteps))

        def _on_training_end(self) -> None:
            display.update(self.num_timesteps, clock.fps(self.num_timesteps))

    return _Progress()
