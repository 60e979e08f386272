"""Loss-curve PNG of a run and Table I's bar plot (matplotlib's Agg backend: no display
needed)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from gelloforce.learning.table_stats import TaskStatistics


def plot_loss_curve(history: Sequence[Mapping[str, float | None]], path: Path) -> Path:
    """Training (window mean) and validation loss against step, log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train = [(r["step"], r["loss"]) for r in history if r.get("loss") is not None]
    val = [(r["step"], r["val_loss"]) for r in history if r.get("val_loss") is not None]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    if train:
        ax.plot(*zip(*train, strict=True), label="train (L1 + beta KL)")
    if val:
        ax.plot(*zip(*val, strict=True), "o-", label="validation")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    if train or val:
        ax.set_yscale("log")
        ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_table1(
    statistics: Mapping[str, TaskStatistics], columns: Sequence[str], path: Path
) -> Path:
    """Success rate per task and column, the bar at the mean over training seeds and the
    error bar its 95 % interval (:func:`gelloforce.learning.table_stats.summarise_cell`;
    asymmetric: a Wilson interval is, and a t interval is clipped to 0-100 %)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks = list(statistics)
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    width = 0.8 / len(columns)
    for k, inputs in enumerate(columns):
        cells = [statistics[t]["cells"].get(inputs) for t in tasks]
        means = np.array([np.nan if c is None else 100 * c["mean_rate"] for c in cells])
        low = np.array([np.nan if c is None else 100 * c["ci_low"] for c in cells])
        high = np.array([np.nan if c is None else 100 * c["ci_high"] for c in cells])
        errors = np.vstack([means - low, high - means])
        x = np.arange(len(tasks)) + k * width
        ax.bar(x, means, width, yerr=errors, capsize=4, label=inputs)
    ax.set_xticks(np.arange(len(tasks)) + width * (len(columns) - 1) / 2, tasks)
    ax.set_ylabel("success rate (%), 95 % interval")
    ax.set_ylim(0, 100)
    ax.legend()
    ax.set_title("ACT success rate: position vs position+force")
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` to ``path`` by rename (a reader never sees half a PNG) and close it."""
    import matplotlib.pyplot as plt

    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
    return path
