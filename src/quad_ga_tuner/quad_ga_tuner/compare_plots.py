"""The comparison campaign's figures: error boxes per controller pair, and the flown paths
of every pair overlaid on each reference (matplotlib, Agg)."""
from __future__ import annotations

import math

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _positive(v) -> bool:
    """A value a log axis can show."""
    return isinstance(v, (int, float)) and math.isfinite(v) and v > 0


def plot_errors(path, results: dict, meta: dict) -> None:
    """One panel per (trajectory, condition): the max position error after the transient
    of every finished seed, a box per pair (log scale, mm)."""
    plt = _plt()
    cells = [(t, c) for t in meta["trajectories"] for c in meta["conditions"]]
    cols = min(len(cells), 2)
    rows = math.ceil(len(cells) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 3.6 * rows), squeeze=False)
    for ax, (traj, cond) in zip(axes.flat, cells):
        data, labels = [], []
        for pair in meta["pairs"]:
            v = [1e3 * r["max_error"] for k, r in results.items()
                 if k.startswith(f"{pair}/{traj}/{cond}/") and r["outcome"] == "finished"
                 and _positive(r.get("max_error"))]
            data.append(v)
            labels.append(pair)
        if any(data):
            ax.boxplot([v or [np.nan] for v in data], showfliers=True)
            ax.set_yscale("log")
        else:
            ax.text(0.5, 0.5, "no finished episode", ha="center", va="center",
                    transform=ax.transAxes)
        ax.set_xticks(range(1, len(labels) + 1), labels)
        ax.set_title(f"{traj}, {cond}")
        ax.set_ylabel("max |error| after the transient (mm)")
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(cells):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_paths(path, tables: dict, meta: dict) -> None:
    """x-y of each pair's flight on each trajectory (first condition, first seed) over the
    reference."""
    from quad_bringup.metrics import IDX
    plt = _plt()
    trajs = meta["trajectories"]
    fig, axes = plt.subplots(1, len(trajs), figsize=(5.0 * len(trajs), 4.6), squeeze=False)
    for ax, traj in zip(axes.flat, trajs):
        ref_drawn = False
        for pair in meta["pairs"]:
            tab = tables.get((pair, traj))
            if tab is None or len(tab) < 2:
                continue
            if not ref_drawn:
                ax.plot(tab[:, IDX["x_ref"]], tab[:, IDX["y_ref"]], "k--", lw=1.0,
                        label="reference")
                ref_drawn = True
            ax.plot(tab[:, IDX["x"]], tab[:, IDX["y"]], lw=1.0, label=pair)
        ax.set_title(f"{traj} ({meta['conditions'][0]}, seed {meta['first_seed']})")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.axis("equal")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
