"""matplotlib figures: robots, workspaces, planned motions and insertions.

Every plot function draws on a given ``ax``/``fig`` or on a new headless figure, returns the
figure and never calls ``show()``; matplotlib is imported inside the functions (lazily).
:func:`save_figure` writes a figure as PNG atomically.
"""

from __future__ import annotations

from .figures import save_figure

__all__ = ["save_figure"]
