"""Pictures of results (PNG, matplotlib's Agg backend: no screen needed)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _panel_axes(n: int, width: float, height: float):
    """(plt, fig, axes) for ``n`` panels, up to three a row, each ``width`` × ``height`` inches,
    the grid's unused axes hidden (matplotlib's Agg backend: no screen needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    return plt, fig, axes


def _save(plt, fig, path: str | Path, title: str) -> Path:
    """Title ``fig``, lay it out, write it to ``path`` (its folder made) and close it."""
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def confusion_grid(path: str | Path, panels: list[tuple[str, list[str], np.ndarray]],
                   title: str = "") -> Path:
    """One heatmap per (title, column labels, confusion counts rows=true, cols=decided),
    normalised per row, with the counts written in the cells. The rows are the first
    ``conf.shape[0]`` labels; extra columns (e.g. "not detected") come last."""
    plt, fig, axes = _panel_axes(len(panels), 4.2, 3.8)
    for ax, (name, labels, conf) in zip(axes.ravel(), panels):
        conf = np.asarray(conf, float)
        frac = conf / np.maximum(conf.sum(1, keepdims=True), 1)
        ax.imshow(frac, vmin=0, vmax=1, cmap="Blues")
        nr, nc = conf.shape
        ax.set_xticks(range(nc), labels[:nc], rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(nr), labels[:nr], fontsize=8)
        ax.set_xlabel("decided", fontsize=8)
        ax.set_ylabel("true", fontsize=8)
        overall = np.trace(conf[:, :nr]) / max(conf.sum(), 1)
        tested = conf.sum(1) > 0
        per_class = np.diag(conf[:, :nr])[tested] / conf.sum(1)[tested]
        mean = per_class.mean() if tested.any() else 0.0
        # the tables' figure is the mean over the classes; overall is over the executions
        ax.set_title(f"{name}\nmean over classes {mean:.2f}, overall {overall:.2f}",
                     fontsize=9)
        for i in range(nr):
            for j in range(nc):
                ax.text(j, i, f"{int(conf[i, j])}", ha="center", va="center", fontsize=8,
                        color="white" if frac[i, j] > 0.5 else "black")
    return _save(plt, fig, path, title)


def table_layouts(path: str | Path, panels: list[tuple[str, dict[str, np.ndarray]]],
                  table: np.ndarray, title: str = "") -> Path:
    """One top view per (title, object name → (K, 2) footprint corners [m, W]) on the table
    top ``table`` ((4, ≥2) corners [m, W]): the subject stands at the bottom (x = 0), the far
    edge at the top, the left hand's side (+y) on the left."""
    plt, fig, axes = _panel_axes(len(panels), 4.4, 3.9)
    t = np.asarray(table, float)[:, :2]
    for ax, (name, feet) in zip(axes.ravel(), panels):
        ax.fill(t[:, 1], t[:, 0], color="0.9", zorder=0)
        for i, (obj, f) in enumerate(feet.items()):
            ax.fill(f[:, 1], f[:, 0], alpha=0.6, color=f"C{i % 10}", zorder=1)
            c = f.mean(0)
            ax.text(c[1], c[0], obj, fontsize=6, ha="center", va="center", zorder=2)
        ax.plot(0.0, 0.0, "k^", ms=8)          # the subject, at W's origin
        ax.set_aspect("equal")
        ax.invert_xaxis()                       # +y (the left hand's side) on the left
        ax.set_xlabel("y [m]", fontsize=8)
        ax.set_ylabel("x [m]", fontsize=8)
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    return _save(plt, fig, path, title)
