"""The environments' ``rgb_array`` frames: one off-screen matplotlib figure per environment,
drawn with the Agg canvas and read back as pixels. Matplotlib loads only when a frame is drawn."""

from __future__ import annotations

import numpy as np

__all__ = ["FrameCanvas"]


class FrameCanvas:
    """A figure of ``size`` inches at ``dpi``, made at the first frame and reused for the next:
    `axes` clears it and gives fresh axes to draw on, `pixels` the drawn frame.

    Parameters
    ----------
    size : (float, float)
        Width and height of the figure, inches.
    dpi : int
        Pixels per inch.
    """

    def __init__(self, size, dpi: int):
        self.size, self.dpi = tuple(size), dpi
        self._figure = None

    def axes(self, rect):
        """The cleared figure's one axes at ``rect`` (left, bottom, width, height; figure
        fractions)."""
        if self._figure is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self._figure = Figure(figsize=self.size, dpi=self.dpi)
            FigureCanvasAgg(self._figure)
        self._figure.clear()
        return self._figure.add_axes(rect)

    def pixels(self) -> np.ndarray:
        """The figure drawn, as an (H, W, 3) uint8 array."""
        self._figure.canvas.draw()
        return np.asarray(self._figure.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        """Drop the figure (the next frame makes a new one)."""
        self._figure = None
