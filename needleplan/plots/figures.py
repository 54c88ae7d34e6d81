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


def png_bytes(fig: Any) -> bytes:
    """Render a figure to PNG bytes in memory (nothing is written)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    return buf.getvalue()


def save_figure(fig: Any, path: str) -> None:
    """Save a figure as PNG atomically: rendered in memory, written to a temporary file
    beside ``path``, then renamed onto it."""
    write_png(png_bytes(fig), path)


def write_png(data: bytes, path: str) -> None:
    """Write rendered PNG bytes atomically."""
    from needleplan.io import atomic_write_bytes

    atomic_write_bytes(path, data)
