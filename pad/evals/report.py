"""Confusion matrices in the dissertation's layout (rows: test type; columns: decision type and a
"not detected" column; last column: accuracy), as markdown and as PNG heatmaps."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pad.core.hmm import NOT_DETECTED  # noqa: F401  (the one spelling of the column)


def confusion(truth: list[int], decided: list[int], n: int) -> np.ndarray:
    """(n, n + 1) counts; a decision of −1 goes to the last ("not detected") column."""
    c = np.zeros((n, n + 1), int)
    for t, d in zip(truth, decided):
        c[t, d if d >= 0 else n] += 1
    return c


def summary(conf: np.ndarray, classes: tuple[str, ...]) -> dict:
    """Per-class and mean accuracy (mean over the classes that were tested) of a confusion."""
    conf = np.asarray(conf)
    rows = conf.sum(1)
    acc = np.where(rows > 0, np.diag(conf[:, :len(classes)]) / np.maximum(rows, 1), np.nan)
    tested = rows > 0
    return {"classes": list(classes), "confusion": conf.tolist(),
            "accuracy": {c: (None if np.isnan(a) else round(float(a), 3))
                         for c, a in zip(classes, acc)},
            "mean_accuracy": round(float(np.nanmean(acc[tested])), 3) if tested.any() else None,
            "n": int(conf.sum())}


def hard_classes(levels: dict[str, dict], group: tuple[str, ...]) -> dict:
    """The dissertation's hard classes at every level (Tables 3.3-3.5, 4.5-4.7): each class's
    accuracy and the group's, pooled over its executions (an execution decided as another class
    of the group, or not detected, is wrong). The issue's bar is the low level's ≤ 0.75."""
    out = {}
    for name, t in levels.items():
        idx = [t["classes"].index(c) for c in group]
        conf = np.asarray(t["confusion"])[idx]
        n = int(conf.sum())
        out[name] = {"group": round(float(conf[np.arange(len(idx)), idx].sum() / n), 3)
                     if n else None,
                     "per_class": {c: t["accuracy"][c] for c in group}, "n": n}
    return out


def hard_markdown(hard: dict) -> str:
    """:func:`hard_classes` as one markdown table, a row per level."""
    classes = list(next(iter(hard.values()))["per_class"])
    head = ["level", *classes, "group"]
    lines = ["**the hard classes per level** (the low level's bar: ≤ 0.75)", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, h in hard.items():
        cells = ["-" if h["per_class"][c] is None else f"{h['per_class'][c]:.2f}" for c in classes]
        lines.append("| " + " | ".join([name, *cells, "-" if h["group"] is None
                                        else f"**{h['group']:.2f}**"]) + " |")
    return "\n".join(lines)


def markdown(table: dict, title: str) -> str:
    classes = table["classes"]
    conf = np.asarray(table["confusion"], float)
    rows = conf.sum(1, keepdims=True)
    frac = np.where(rows > 0, conf / np.maximum(rows, 1), 0.0)
    head = ["test type \\ decision", *classes, NOT_DETECTED, "accuracy"]
    lines = [f"**{title}** (n = {table['n']}, mean accuracy {table['mean_accuracy']})", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, c in enumerate(classes):
        cells = [("**%.2f**" if j == i else "%.2f") % v if v > 0 else "-"
                 for j, v in enumerate(frac[i])]
        acc = table["accuracy"][c]
        lines.append("| " + " | ".join([c, *cells, "-" if acc is None else f"**{acc:.2f}**"])
                     + " |")
    return "\n".join(lines)


def heatmap(table: dict, title: str, path: Path) -> Path:
    from pad.plots import confusion_grid

    conf = np.asarray(table["confusion"], float)
    confusion_grid(path, [(title, table["classes"] + [NOT_DETECTED], conf)])
    return path


def _pyplot():
    """matplotlib's pyplot on the Agg backend (no screen needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> Path:
    """Lay out, write (making the folder) and close a figure; its path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def subject_bars(per_subject: dict[str, dict[str, float]], title: str, path: Path) -> Path:
    """Per-subject accuracy of each level, as grouped bars (Figs. 3.14, 4.17)."""
    plt = _pyplot()
    subjects = list(per_subject)
    levels = list(next(iter(per_subject.values()))) if subjects else []
    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(subjects), 3.2), dpi=110)
    w = 0.8 / max(len(levels), 1)
    for k, lev in enumerate(levels):
        ax.bar(np.arange(len(subjects)) + k * w - 0.4 + w / 2,
               [per_subject[s][lev] or 0 for s in subjects], w, label=lev)
    ax.set_xticks(np.arange(len(subjects)), [f"subject {s}" for s in subjects])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("accuracy")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def level_histogram(levels: dict[str, list[float]], bar: float, title: str, path: Path) -> Path:
    """How a level varies from one seed's test set to the next: one histogram per named list
    of per-seed accuracies, with the acceptance bar drawn."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.2, 3.2), dpi=110)
    lo = min(min(v) for v in levels.values())
    bins = np.linspace(min(lo, bar) - 0.005, 1.0 + 1e-9, 30)
    for name, v in levels.items():
        ax.hist(v, bins=bins, alpha=0.55, label=f"{name} (mean {np.mean(v):.3f})")
    ax.axvline(bar, color="k", ls="--", lw=1, label=f"bar {bar}")
    ax.set_xlabel("mean accuracy over the classes")
    ax.set_ylabel("seeds")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)
