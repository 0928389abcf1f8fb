"""Histograms of the checker's scores as PNG (matplotlib, Agg backend, no display)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

__all__ = ["score_histogram"]


def score_histogram(path: str | Path, values: list[float], *, title: str, threshold: float) -> Path:
    """Write a 0..1 histogram of ``values`` with the threshold as a red line; returns ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from trumans_vision.io import atomic_write_bytes

    fig = Figure(figsize=(3.0, 1.9), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], np.float64)
    bins = np.linspace(0.0, 1.0, 21)
    if len(v):
        below = v < threshold
        ax.hist([v[~below], v[below]], bins=bins, stacked=True, color=["#4c8bd6", "#d64c4c"],
                label=["ok", "flagged"])
    ax.axvline(threshold, color="#b00", linestyle="--", linewidth=1)
    ax.set_xlim(0, 1)
    ax.set_title(f"{title} (n={len(v)})", fontsize=9)
    ax.set_xlabel("score", fontsize=8)
    ax.set_ylabel("frames", fontsize=8)
    ax.tick_params(labelsize=7)
    fig.subplots_adjust(left=0.16, right=0.97, top=0.88, bottom=0.22)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return atomic_write_bytes(path, buf.getvalue())
