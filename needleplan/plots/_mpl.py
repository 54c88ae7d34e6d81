"""Lazy matplotlib access shared by the plot modules."""

from __future__ import annotations

from typing import Any


def new_axes(ax: Any = None, nrows: int = 1, ncols: int = 1, **fig_kw: Any) -> tuple[Any, Any]:
    """Return ``(figure, axes)``: the figure of ``ax`` when given, else a new headless figure.

    A new figure uses ``matplotlib.figure.Figure`` directly (no pyplot, no global state), so
    it is safe in threads and never opens a window.
    """
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(**fig_kw)
    axes = fig.subplots(nrows, ncols)
    return fig, axes


def save_figure(fig: Any, path: str) -> None:
    """Save a figure as PNG atomically (temporary file, then rename)."""
    from needleplan.io import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
