"""Figures: signatures (Figure 1), robustness heat maps (Figure 2), archives, QD curves.

Every ``save`` writes a PDF and a PNG of the same figure, atomically.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from sigqd_utils.core.signature import CHANNELS, level_slices
from sigqd_utils.plumbing.provenance import atomic_write


def save(fig, path) -> list[Path]:
    """Write ``path``.pdf and ``path``.png (path without suffix)."""
    path = Path(path)
    out = []
    for ext in ("pdf", "png"):
        target = path.with_suffix(f".{ext}")
        # no creation date in the PDF: the same run gives the same file
        meta = {"CreationDate": None} if ext == "pdf" else None
        atomic_write(target, lambda tmp, ext=ext, meta=meta: fig.savefig(
            tmp, format=ext, dpi=150, bbox_inches="tight", metadata=meta))
        out.append(target)
    return out


def augmented_path(ax, x: np.ndarray):
    """x (N, 5) time-augmented path: each channel against time."""
    for c in range(1, x.shape[1]):
        ax.plot(x[:, 0], x[:, c], label=f"{CHANNELS[c]} − {CHANNELS[c]}₀")
    ax.set_xlabel("t = k / T")
    ax.set_ylabel("s_k − s_0")
    ax.legend(fontsize=8, ncol=2)
    return ax


def signatures(sigs: dict, depth: int, title: str | None = None):
    """Figure 1: one row per agent ({name: (sig_dim,)}), coefficients by level, symlog."""
    fig, axes = plt.subplots(len(sigs), 1, figsize=(11, 2.3 * len(sigs)), sharex=True,
                             sharey=True, squeeze=False)
    slices = level_slices(depth)
    colors = plt.cm.viridis(np.linspace(0, 0.85, depth))
    for ax, (name, sig) in zip(axes[:, 0], sigs.items()):
        for n, sl in enumerate(slices):
            idx = np.arange(sl.start, sl.stop)
            ax.vlines(idx, 0, sig[sl], color=colors[n], lw=0.6,
                      label=f"level {n + 1}" if ax is axes[0, 0] else None)
        ax.axhline(0, color="k", lw=0.4)
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_ylabel(name)
        ax.set_xlim(-10, slices[-1].stop + 10)
    axes[0, 0].legend(loc="upper left", ncol=depth, fontsize=8)
    axes[-1, 0].set_xlabel(f"signature coefficient (levels 1..{depth}, {slices[-1].stop} in all)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def qd_curves(histories: dict, paper: dict | None = None):
    """Coverage, QD score and best objective per generation ({name: history dict})."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    for name, h in histories.items():
        for ax, key in zip(axes, ("num_elites", "qd_score", "objective_max")):
            ax.plot(h["generation"], h[key], label=name)
    for ax, title in zip(axes, ("elites in the result archive", "QD score", "best objective")):
        ax.set_title(title)
        ax.set_xlabel("generation")
    if paper:
        for ax, key in zip(axes[:2], ("num_elites", "qd_score")):
            if key in paper:
                ax.axhline(paper[key], color="gray", ls="--", lw=1, label="paper")
    axes[0].legend()
    fig.tight_layout()
    return fig


def descriptor_projection(descriptors: np.ndarray, objective: np.ndarray, title: str):
    """PCA of high-dimensional descriptors (P, k) onto 2 axes, coloured by objective."""
    centred = descriptors - descriptors.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    xy = centred @ vt[:2].T
    explained = s[:2] ** 2 / max((s ** 2).sum(), 1e-300)
    fig, ax = plt.subplots(figsize=(6, 4.8))
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=objective, cmap="magma", s=14, vmin=0)
    fig.colorbar(sc, ax=ax, label="objective")
    ax.set_xlabel(f"PC 1 ({explained[0]:.0%} of variance)")
    ax.set_ylabel(f"PC 2 ({explained[1]:.0%} of variance)")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def robustness_heatmap(profile: np.ndarray, grid, title: str, ax=None, default=None,
                       cbar: bool = True, ticks: bool = True):
    """Figure 2: a (n_0, n_1) return grid over the grid's two axes, the first down (CartPole:
    gravity), the second across (pole length), coloured over the environment's returns;
    a star at ``default`` (the environment as gymnasium makes it)."""
    import seaborn as sns
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 5.2))
    else:
        fig = ax.figure
    env, (lo, hi) = grid.env, grid.env.return_bounds
    first, second = env.axes
    default = (first.default, second.default) if default is None else default
    sns.heatmap(profile, ax=ax, vmin=lo, vmax=hi, cmap="viridis", square=False, cbar=cbar,
                xticklabels=[f"{v:g}" for v in grid.centres(1)] if ticks else False,
                yticklabels=[f"{v:g}" for v in grid.centres(0)] if ticks else False,
                cbar_kws={"label": "mean return"} if cbar else None)
    (r0, _), (r1, _) = (grid.ranges[a.name] for a in env.axes)
    ax.plot((default[1] - r1) / grid.cell_size(1), (default[0] - r0) / grid.cell_size(0),
            marker="*", color="red", ms=14 if ticks else 7, mec="white",
            label=f"{env.id} ({first.symbol} {default[0]:g}, {second.symbol} {default[1]:g})")
    if ticks:
        ax.legend(loc="lower right", fontsize=8)
        ax.set_xlabel(second.label)
        ax.set_ylabel(first.label)
    ax.set_title(title, fontsize=10 if ticks else 8)
    return fig


def contributor_return_grids(grids: np.ndarray, agents, grid, title: str, labels=None,
                             cols: int = 8):
    """Small multiples: the return grids ``grids`` (P, n_g, n_l) of ``agents``, as Figure 2."""
    agents = list(agents)
    rows = -(-len(agents) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(1.6 * cols, 1.5 * rows + 0.6), squeeze=False)
    for ax in axes.flat[len(agents):]:
        ax.axis("off")
    # seaborn's heatmap draws the whole figure after each panel (to check its tick labels
    # for overlaps): hidden panels cost nothing there (163 panels: 380 s -> seconds)
    for ax in axes.flat:
        ax.set_visible(False)
    for ax, i in zip(axes.flat, agents):
        name = f"#{i}" if labels is None else f"{labels[i]} #{i}"
        robustness_heatmap(grids[i], grid, f"{name}: {grids[i].sum():,.0f}", ax=ax, cbar=False,
                           ticks=False)
    for ax in axes.flat:
        ax.set_visible(True)
    (first, second), (lo, hi) = grid.env.axes, grid.env.return_bounds
    fig.suptitle(f"{title}: the {len(agents)} contributing agents "
                 f"({first.name.replace('_', ' ')} down, {second.name.replace('_', ' ')} "
                 f"across, {lo:g}..{hi:g}; title: robustness score)", fontsize=10)
    fig.tight_layout()
    return fig


def rl_training(agents):
    """Timesteps to solve and validation solved fraction per method (one dot per seed;
    x: unsolved at the cap). Training times are in the run record, not here: a figure
    of the results must come out the same on every run."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
    methods = list(dict.fromkeys(agents["method"]))
    for ax, col, label, log in zip(axes, ("timesteps", "validation_solved"),
                                   ("timesteps trained", "solved fraction of 1000 fresh episodes"),
                                   (True, False)):
        for i, m in enumerate(methods):
            g = agents[agents["method"] == m]
            jitter = np.linspace(-0.15, 0.15, len(g)) if len(g) > 1 else np.zeros(1)
            ok = g["solved"].to_numpy(bool)
            ax.scatter(i + jitter[ok], g[col][ok], s=18, color=f"C{i}", label="solved" * (i == 0))
            ax.scatter(i + jitter[~ok], g[col][~ok], s=30, color="k", marker="x",
                       label="unsolved (cap)" * (i == 0))
        ax.set_xticks(range(len(methods)), methods)
        ax.set_ylabel(label)
        if log:
            ax.set_yscale("log")
    axes[0].legend(fontsize=8)
    fig.suptitle("RL-All: training until the deterministic actor solves CartPole-v1")
    fig.tight_layout()
    return fig


def grid_archive(pop, dims, ranges, vmax: float, title: str):
    """ME-Last's result archive as pyribs draws it: objective per (x_T, θ_T) cell, 0..vmax."""
    from ribs.archives import GridArchive
    from ribs.visualize import grid_archive_heatmap
    archive = GridArchive(solution_dim=pop.params.shape[1], dims=dims, ranges=ranges)
    archive.add(pop.params, pop.objective, pop.descriptors)
    fig, ax = plt.subplots(figsize=(6.5, 5))
    grid_archive_heatmap(archive, ax=ax, vmin=0, vmax=vmax)
    ax.set_xlabel("last cart position x_T")
    ax.set_ylabel("last pole angle θ_T (rad)")
    ax.set_title(title)
    return fig


def protocols(table, paper, shown: int = 6):
    """Issue 11's sweep: each of the ``shown`` best variants' (and today's) Table 1 numbers
    over the paper's, on a log scale; 1 is the paper. ``table``: protocols' variants.csv
    rows; ``paper``: table.PAPER."""
    cols = [("number_of_solutions", "solutions"), ("contributing_solutions", "contributing"),
            ("qd_score", "QD score"), ("robustness_score", "robustness")]
    keys = [(p, c, f"{p}\n{label}") for c, label in cols for p in paper.index
            if np.isfinite(paper.loc[p, c]) and not (p == "RL-All" and c == cols[0][0])]
    rows = table.head(shown)
    today = table[table["variant"] == "half,deterministic,result"]
    if not today.empty and today.index[0] not in rows.index:
        import pandas as pd
        rows = pd.concat([rows, today])
    fig, ax = plt.subplots(figsize=(12, 4.6))
    x = np.arange(len(keys))
    for n, (_, row) in enumerate(rows.iterrows()):
        y = [row[f"{p}:{c}"] / paper.loc[p, c] for p, c, _ in keys]
        ax.plot(x + (n - len(rows) / 2) * 0.05, y, marker="o", ls="none", ms=6,
                label=f"#{row['rank']} {row['variant']} (distance {row['distance']:.2f})")
    ax.axhline(1, color="k", lw=1)
    ax.set_yscale("log")
    ax.set_xticks(x, [k for *_, k in keys], fontsize=8)
    ax.set_ylabel("ours / paper (log scale; 1 = the paper)")
    ax.set_title("Which protocol did the paper use? Table 1 of each variant over the paper's")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    return fig
