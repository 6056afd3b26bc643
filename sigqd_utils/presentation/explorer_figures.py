"""The explorer's figures: what each panel draws from the explorer's state.

``ExplorerFigures`` makes the figures once (``_build_figures`` and the artists that are
moved rather than redrawn) and redraws a panel from the state the widgets set: the joint
heat map and its cell box, the agents' own return grids at a cell, one agent's rollout, its
expected signature beside its nearest CVT-Sig neighbours, the descriptor plots and the
QD history. The drawing itself is ``explorer_plots``' functions; ``explore.Explorer`` (its
subclass) holds the widgets and the state (``results``, ``key``, ``cell``, ``agent``, the
menus and sliders) and calls these when a control changes.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sigqd_utils.analysis.results import NEIGHBOURS
from sigqd_utils.envs import DEFAULT
from sigqd_utils.presentation import explorer_plots

SHOWN_PROFILES = 8  # agents at a cell whose own profiles are drawn


def _figure(name: str, width: float, height: float):
    """A figure that is not displayed on creation (the layout places it); under ipympl its
    canvas widget carries the CSS class ``sigqd-<name>`` (for browser tests)."""
    with plt.ioff():
        fig = plt.figure(figsize=(width, height))
    canvas = fig.canvas
    if hasattr(canvas, "add_class"):
        canvas.add_class(f"sigqd-{name}")
    for attr, value in (("header_visible", False), ("toolbar_visible", False),
                        ("resizable", False), ("footer_visible", False)):
        if hasattr(canvas, attr):
            setattr(canvas, attr, value)
    return fig



class ExplorerFigures:
    """The explorer's figures and how each is drawn from its state (see the module)."""

    def _build_figures(self):
        self.heat_fig = _figure("heatmap", 5.2, 4.2)
        self.team_fig = _figure("team", 5.2, 4.2)
        self.cells_fig = _figure("cells", 10, 2.4)
        self.rollout_fig = _figure("rollout", 10, 3.4)
        self.signature_fig = _figure("signature", 10, 2.8)
        self.pca_fig = _figure("pca", 5.2, 4.2)
        self.grid_fig = _figure("grid", 5.2, 4.2)
        self.history_fig = _figure("history", 10, 3.2)

    def _draw_heatmap(self):
        r = self.results
        ax = self._heat_ax = explorer_plots.joint_heatmap(self.heat_fig, r.grid, r.joint(self.key),
                                                       f"{r.label(self.key)}: joint return grid")
        self._cell_box = ax.add_patch(plt.Rectangle((0, 0), 0, 0, fill=False, ec="red", lw=2))
        self._draw_cell_marker()

    def _draw_cell_marker(self):
        if self.cell is None or not hasattr(self, "_cell_box"):
            return
        r, (i, j) = self.results, self.cell
        (g0, _), (l0, _) = (r.grid.ranges[a] for a in r.grid.env.axis_names)
        dg, dl = r.grid.cell_size(0), r.grid.cell_size(1)
        self._cell_box.set_bounds(l0 + j * dl, g0 + i * dg, dl, dg)
        self._redraw(self.heat_fig)

    def _build_return_grids(self):
        """SHOWN_PROFILES small heat maps, made once; each cell choice refills them."""
        self._cell_images, self._cell_boxes = explorer_plots.return_grid_tiles(
            self.cells_fig, self.results.grid, SHOWN_PROFILES)

    def _draw_return_grids(self, agents):
        r, fig = self.results, self.cells_fig
        shown = agents[:SHOWN_PROFILES]
        for n, (image, box) in enumerate(zip(self._cell_images, self._cell_boxes)):
            image.axes.set_visible(n < len(shown))
            if n < len(shown):
                k = shown[n]
                image.set_data(r.return_grids[self.key][k])
                box.set_xy((self.cell[1] - 0.5, self.cell[0] - 0.5))
                image.axes.set_title(f"#{k}\n{r.scores(self.key)[k]:,.0f}", fontsize=7)
        fig.suptitle(f"own return grids of {len(shown)} of the {len(agents)} agents at the cell, "
                     f"best first (title: agent, robustness score)", fontsize=9)
        self._redraw(fig)

    def _build_rollout(self):
        """The rollout figure's artists, made once and moved on every agent and frame."""
        (self._pole_ax, self._sketch, self._frame_text, self._traces,
         self._cursors) = explorer_plots.rollout_artists(self.rollout_fig, self.results.grid.env)

    def _draw_rollout(self, ep):
        lines = self.results.grid.env.sketch(ep["states"][0], ep["values"])
        top = 0.05 + 1.1 * max(float(np.max(np.abs(ys))) for _, ys in lines)
        self._pole_ax.set_ylim(-top * 0.3 if self.results.grid.env.id == DEFAULT
                               else -top, top)
        steps = np.arange(ep["steps"] + 1)
        for c, line in enumerate(self._traces):
            line.set_data(steps, ep["states"][:, c])
            line.axes.relim()
            line.axes.autoscale_view()
        self._set(self.frame, value=0)
        self.set_frame(0)

    def _build_signature(self):
        fig = self.signature_fig
        ax = self._sig_ax = fig.add_axes((0.07, 0.18, 0.9, 0.7))
        self._sig_lines = [ax.plot([], [], lw=0.8, alpha=0.8)[0] for _ in range(NEIGHBOURS)]
        self._sig_lines.append(ax.plot([], [], color="k", lw=1.4)[0])
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_title("expected signature and its nearest CVT-Sig neighbours (symlog)",
                     fontsize=9)

    def _draw_signature(self, key, k):
        r, ax = self.results, self._sig_ax
        if "cvt_sig" not in r.populations:
            ax.set_title("no CVT-Sig population here: no signature neighbours", fontsize=9)
            return self._redraw(self.signature_fig)
        sig = r.signature(key, k)
        near = r.neighbours(sig, exclude=k if key == "cvt_sig" else None)
        descs = r.populations["cvt_sig"].descriptors
        index = np.arange(sig.size)
        for line, n in zip(self._sig_lines, near):
            line.set_data(index, descs[n])
            line.set_label(f"CVT-Sig #{n} (distance {np.linalg.norm(descs[n] - sig):.3g})")
        self._sig_lines[-1].set_data(index, sig)
        self._sig_lines[-1].set_label(f"{r.label(key)} #{k}")
        ax.set_xlabel(f"signature coefficient (depth 3, {sig.size} in all)", fontsize=8)
        ax.relim()
        ax.autoscale_view()
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        self._redraw(self.signature_fig)

    def _draw_descriptors(self):
        """CVT-Sig's PCA and ME-Last's grid, coloured as chosen; then the highlight."""
        r = self.results
        colour = self.colour_menu.value
        for fig in (self.pca_fig, self.grid_fig):
            fig.clear()
        self._marks = {}
        if "cvt_sig" in r.populations:
            if getattr(self, "_pca_of", None) is not r:
                self._pca_xy, self._pca = r.projection()
                self._pca_of = r
            xy, ev = self._pca_xy, self._pca.explained_variance_ratio_
            c = r.populations["cvt_sig"].objective if colour == "objective" else r.scores(
                "cvt_sig")
            self._pca_ax, self._marks["pca"] = explorer_plots.projection(
                self.pca_fig, xy, ev, c, colour)
        if "me_last" in r.populations:
            pop, (x0, x1), (t0, t1) = (r.populations["me_last"],
                                       *r.configs["me_last"].grid_ranges)
            values = pop.objective if colour == "objective" else r.scores("me_last")
            self._grid_ax, self._marks["grid"] = explorer_plots.me_last_archive(
                self.grid_fig, r.me_last_grid(values), ((x0, x1), (t0, t1)),
                r.grid.env.descriptor.labels, len(pop), colour)
        self._highlight()

    def _highlight(self):
        """Circle the selected agent in both descriptor plots (its descriptors computed as
        the archives' when it is not in them)."""
        r = self.results
        if self.agent is not None:
            key, k = self.agent
            if "pca" in self._marks:
                p = self._pca_xy[k] if key == "cvt_sig" else self._pca.transform(
                    r.signature(key, k)[None])[0]
                self._marks["pca"].set_data([p[0]], [p[1]])
            if "grid" in self._marks:
                x, theta = r.last_state(key, k)
                self._marks["grid"].set_data([x], [theta])
        self._redraw(self.pca_fig, self.grid_fig)

    def _draw_history(self):
        r, fig = self.results, self.history_fig
        self._generation_lines = explorer_plots.histories(
            fig, {r.label(k): h for k, h in r.histories.items()}, self.generation.value)
        self.set_generation(self.generation.value)
