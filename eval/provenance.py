"""Versions of the software a result was produced with (recorded in a run's ``run.json`` and
in a shipped policy's ``eval.json``)."""

from __future__ import annotations

import platform


def versions() -> dict[str, str]:
    import gymnasium as gym
    import numpy as np
    import stable_baselines3
    import torch

    import smc_gym

    return {"smc_gym": smc_gym.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gym.__version__, "numpy": np.__version__,
            "python": platform.python_version()}
