"""The explorer's drawings, each of the form ``draw(fig, data, ...)`` -> the artists it moves
later (as ``ribs.visualize.grid_archive_heatmap(archive, ax=None, ...)``): the explorer
(``presentation.explore``) wires them to its widgets; notebooks can call them on any figure.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sigqd_utils.evaluation.robustness import Grid

# where the heat map's axes sit in its figure (left, bottom, width, height), fixed so that a
# browser test can click a cell: see ``explore.cell_position``
HEATMAP_AXES = (0.13, 0.12, 0.62, 0.78)
COLOURBAR_AXES = (0.8, 0.12, 0.035, 0.78)
SCATTER_AXES = (0.16, 0.12, 0.6, 0.78)
HISTORY_COLUMNS = (("coverage", "coverage"), ("qd_score", "QD score"),
                   ("objective_max", "best objective"), ("objective_mean", "mean objective"))


def joint_heatmap(fig, grid: Grid, values, title: str):
    """A joint return grid (n_0, n_1) of mean returns on ``grid`` as a heat map filling ``fig``
    (axes at HEATMAP_AXES, the first axis downwards as in Figure 2, the default physics a
    red star) -> its axes."""
    fig.clear()
    ax = fig.add_axes(HEATMAP_AXES)
    env = grid.env
    (g0, g1), (l0, l1) = (grid.ranges[a] for a in env.axis_names)
    lo, hi = env.return_bounds
    im = ax.imshow(values, extent=(l0, l1, g1, g0), aspect="auto",
                   cmap="viridis", vmin=lo, vmax=hi, interpolation="nearest")
    fig.colorbar(im, cax=fig.add_axes(COLOURBAR_AXES), label="mean return")
    ax.plot(env.axes[1].default, env.axes[0].default, marker="*", color="red", ms=12,
            mec="white")
    ax.set_xlabel(env.axes[1].label)
    ax.set_ylabel(env.axes[0].label)
    ax.set_title(title, fontsize=10)
    return ax


def return_grid_tiles(fig, grid: Grid, n: int):
    """``n`` small heat maps of single agents' return grids side by side, empty until filled
    -> (their images, a red box per image for the chosen cell)."""
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.72, wspace=0.25)
    lo, hi = grid.env.return_bounds
    images, boxes = [], []
    for ax in fig.subplots(1, n, squeeze=False)[0]:
        ax.set_xticks([])
        ax.set_yticks([])
        images.append(ax.imshow(np.zeros(grid.shape), cmap="viridis", vmin=lo, vmax=hi,
                                aspect="auto", interpolation="nearest"))
        boxes.append(ax.add_patch(plt.Rectangle((0, 0), 1, 1, fill=False, ec="red", lw=1.5)))
    return images, boxes


def rollout_artists(fig, env):
    """An episode's view: the environment's sketch of a state (CartPole: cart, then pole)
    and one trace per state variable with a cursor -> (sketch axes, sketch lines, frame
    text, traces, cursors), moved on every agent and frame."""
    ax = fig.add_axes((0.04, 0.15, 0.3, 0.75))
    (x0, x1), ends = env.view
    ax.set_xlim(x0, x1)
    ax.axhline(0, color="k", lw=1)
    for edge in ends:
        ax.axvline(edge, color="gray", ls=":", lw=1)
    ax.set_yticks([])
    ax.set_xlabel("x (m); dotted: where the episode ends")
    parts = env.sketch(np.zeros(env.state_dim), {a.name: a.default for a in env.axes})
    sketch = [ax.plot(*part, color=f"C{n}", lw=3 if n else 2)[0]
              for n, part in enumerate(parts)]
    frame = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top")
    traces, cursors = [], []
    for c, name in enumerate(f"{s} ({u})" for s, u in zip(env.state_labels, env.state_units)):
        trace_ax = fig.add_axes((0.42 + (c % 2) * 0.29, 0.57 - (c // 2) * 0.45, 0.25, 0.33))
        traces.append(trace_ax.plot([0], [0], lw=1)[0])
        trace_ax.set_title(name, fontsize=8)
        trace_ax.tick_params(labelsize=7)
        cursors.append(trace_ax.axvline(0, color="red", lw=1))
    return ax, sketch, frame, traces, cursors


def _marker(ax):
    return ax.plot([], [], marker="o", ms=12, mfc="none", mec="cyan", mew=2)[0]


def projection(fig, xy, explained, values, colour: str):
    """CVT-Sig's descriptors in their first two principal components (xy (P, 2), the
    components' ``explained`` variance ratios), coloured by ``values`` (P,) named ``colour``
    -> (axes, the marker that circles a chosen agent)."""
    ax = fig.add_axes(SCATTER_AXES)
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=values, cmap="magma", s=12, vmin=0)
    fig.colorbar(sc, cax=fig.add_axes(COLOURBAR_AXES), label=colour)
    ax.set_xlabel(f"PC 1 ({explained[0]:.0%} of variance)")
    ax.set_ylabel(f"PC 2 ({explained[1]:.0%} of variance)")
    ax.set_title(f"CVT-Sig's {len(xy)} descriptors, PCA ({explained.sum():.0%} explained)",
                 fontsize=9)
    return ax, _marker(ax)


def me_last_archive(fig, cells, ranges, labels, elites: int, colour: str):
    """ME-Last's archive as a grid of ``cells`` (dims) values named ``colour`` (NaN: empty)
    over its descriptor ``ranges`` ((x0, x1), (y0, y1)) with axis ``labels`` -> (axes, the
    marker that circles a chosen agent)."""
    (x0, x1), (t0, t1) = ranges
    ax = fig.add_axes(SCATTER_AXES)
    im = ax.imshow(np.asarray(cells).T, origin="lower", extent=(x0, x1, t0, t1),
                   aspect="auto", cmap="magma", vmin=0, interpolation="nearest")
    fig.colorbar(im, cax=fig.add_axes(COLOURBAR_AXES), label=colour)
    ax.set_xlabel(f"ME-Last's {labels[0]}")
    ax.set_ylabel(f"ME-Last's {labels[1]}")
    ax.set_title(f"ME-Last's archive ({elites} elites)", fontsize=9)
    return ax, _marker(ax)


def histories(fig, runs: dict, generation: int) -> list:
    """QD histories {label: {column: (G,)}} as four panels (coverage, QD score, best and
    mean objective) filling ``fig``, with a red line at ``generation`` -> those lines."""
    fig.clear()
    axes = fig.subplots(1, len(HISTORY_COLUMNS))
    lines = []
    for ax, (column, title) in zip(axes, HISTORY_COLUMNS):
        for label, h in runs.items():
            ax.plot(h["generation"], h[column], label=label, lw=1)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("generation", fontsize=8)
        ax.tick_params(labelsize=7)
        lines.append(ax.axvline(generation, color="red", lw=1))
    if runs:
        axes[0].legend(fontsize=7)
    fig.tight_layout()
    return lines
