"""Matplotlib rendering shared by every env: one figure per env, drawn by the env's ``_draw(fig)``."""

from __future__ import annotations

from typing import Any

import numpy as np


class MatplotlibRenderer:
    """Holds an env's figure; ``render(draw)`` returns an RGB array or shows the window.

    ``render_mode`` "rgb_array" uses the Agg backend (no display needed); "human" shows the
    figure and returns None.
    """

    def __init__(self, render_mode: str, figsize: tuple[float, float] = (6.4, 4.0), dpi: int = 80) -> None:
        self.render_mode = render_mode
        self.figsize, self.dpi = figsize, dpi
        self._fig: Any = None

    def render(self, draw) -> np.ndarray | None:
        import matplotlib

        if self.render_mode == "rgb_array":
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        if self._fig is None:
            self._fig = plt.figure(figsize=self.figsize, dpi=self.dpi)
        fig = self._fig
        fig.clf()
        draw(fig)
        fig.canvas.draw()
        if self.render_mode == "human":
            plt.pause(1e-3)
            return None
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
