"""The explorer: one profile's results, interactive (``notebooks/explore.ipynb``, ``make app``).

It only reads results (populations, return grids, QD histories), so it
opens in seconds on any profile that has them. ``analysis.results.Results`` holds them
and the computations a reader asks for (agents at a cell, one agent's rollout, its
expected signature and nearest CVT-Sig neighbours, the PCA of CVT-Sig's
descriptors); ``Explorer`` lays them out as ipywidgets around the matplotlib
figures of ``explorer_figures.ExplorerFigures`` (what each panel draws from the
state the widgets set), interactive canvases under ipympl (``%matplotlib widget``)
and still images elsewhere (every figure is redrawn on each change, so the
explorer also works, and is tested, without a browser).
"""

from __future__ import annotations

import time

import numpy as np

from sigqd_utils.analysis import teams
from sigqd_utils.analysis.results import (
    Results,
    available_profiles,
    profile_environment,
)
from sigqd_utils.engine.policy import HIDDEN
from sigqd_utils.envs import ENVIRONMENTS
from sigqd_utils.evaluation.robustness import Grid
from sigqd_utils.presentation import explorer_plots
from sigqd_utils.presentation.explorer_figures import ExplorerFigures
from sigqd_utils.presentation.explorer_plots import HEATMAP_AXES

TEAM_SHARE = 0.9  # the team shown first: the smallest with this share of the joint robustness


def shown(axis, value: float) -> str:
    """An axis value as a reader sees it, with the unit of the axis's label: "g = 7.5 m/s²"."""
    unit = axis.label.rsplit("(", 1)[1].rstrip(")") if axis.label.endswith(")") else ""
    return f"{axis.symbol} = {value:g}" + (f" {unit}" if unit else "")


def cell_position(grid: Grid, i: int, j: int) -> tuple[float, float]:
    """Where cell (i, j)'s centre lies in the heat map's figure, as fractions of its width
    and height from the top-left corner (gravity grows downwards, as in Figure 2)."""
    left, bottom, width, height = HEATMAP_AXES
    x = left + width * (j + 0.5) / grid.shape[1]
    y = 1 - (bottom + height * (1 - (i + 0.5) / grid.shape[0]))
    return x, y


class Explorer(ExplorerFigures):
    """Widgets around ``Results``: pick a profile and population; click the heat map, the
    PCA or ME-Last's grid to pick agents; watch a rollout; slide through the QD history.

    ``select_cell``, ``select_agent``, ``set_frame``, ``set_generation`` and ``add_agent``
    are what the clicks and sliders call; ``timings`` keeps the seconds of each."""

    def __init__(self, profile: str = "paper", folder=None):
        import ipywidgets as w
        self.w = w
        self.results = Results.load(profile, folder)
        self.key = "cvt_sig" if "cvt_sig" in self.results.populations else next(
            iter(self.results.populations))
        self.cell: tuple[int, int] | None = None
        self.agent: tuple[str, int] | None = None
        self.timings: dict[str, float] = {}
        self._episode = None
        self._build()
        self.select_population(self.key)
        self._draw_history()

    # -- layout --------------------------------------------------------------------------
    def _view(self, fig):
        """The figure as a widget: ipympl's canvas itself, else an Output showing it."""
        if isinstance(fig.canvas, self.w.DOMWidget):
            return fig.canvas
        out = self.w.Output()
        self._static.append((out, fig))
        return out

    def _build(self):
        w = self.w
        self._static = []
        profiles = available_profiles() or [self.results.profile]
        if self.results.profile not in profiles:
            profiles.append(self.results.profile)
        # each profile's environment: the environment menu picks among those with results,
        # the profile menu among that environment's profiles
        self._envs = {p: self.results.grid.env.id if p == self.results.profile
                      else profile_environment(p) for p in profiles}
        env_id = self.results.grid.env.id
        order = list(ENVIRONMENTS)  # CartPole-v1 first, then as envs registers them
        self.env_menu = w.Dropdown(options=sorted(set(self._envs.values()), key=order.index),
                                   value=env_id, description="environment").add_class(
            "sigqd-env")
        self.profile_menu = w.Dropdown(options=self._profiles_of(env_id),
                                       value=self.results.profile, description="profile")
        self.population_menu = w.Dropdown(description="population")
        self.status = w.HTML().add_class("sigqd-status")
        self.agent_list = w.Select(rows=8, layout=w.Layout(width="420px")).add_class(
            "sigqd-agents")
        self.cell_label = w.HTML().add_class("sigqd-cell")
        self.agent_label = w.HTML().add_class("sigqd-agent")
        self._build_figures()
        self._build_controls()
        self._wire()
        self._build_return_grids()
        self._build_rollout()
        self._build_signature()

    def _build_controls(self):
        w = self.w
        self.team_size = w.Dropdown(description="team size k").add_class("sigqd-team-size")
        self.team_label = w.HTML().add_class("sigqd-team-text")
        self.colour_menu = w.Dropdown(options=[("objective", "objective"),
                                               ("robustness score", "robustness")],
                                      description="colour by")
        self.frame = w.IntSlider(min=0, max=1, description="step", continuous_update=True)
        self.play = w.Play(min=0, max=1, interval=40, description="play")
        w.jslink((self.play, "value"), (self.frame, "value"))
        gens = max((len(h["generation"]) for h in self.results.histories.values()), default=1)
        self.generation = w.IntSlider(min=1, max=gens, value=gens, description="generation",
                                      continuous_update=False, layout=w.Layout(width="600px"))
        self.history_label = w.HTML().add_class("sigqd-history")
        self.own_path = w.Text(placeholder="path to an SB3 .zip or a parameter .npy / .npz",
                               description="agent file", layout=w.Layout(width="520px"))
        self.own_button = w.Button(description="evaluate it", button_style="primary")
        self.own_label = w.HTML().add_class("sigqd-own")

    def _wire(self):
        """Each control to what it calls; the figures' clicks to theirs."""
        self._quiet = False  # set while the code itself moves a widget, so observers wait
        self.profile_menu.observe(lambda c: self._chosen(self.set_profile, c["new"]),
                                  names="value")
        self.env_menu.observe(lambda c: self._chosen(self.set_environment, c["new"]),
                              names="value")
        self.population_menu.observe(lambda c: self._chosen(self.select_population, c["new"]),
                                     names="value")
        self.agent_list.observe(lambda c: self._chosen(
            lambda k: self.select_agent(self.key, k), c["new"]), names="value")
        self.frame.observe(lambda c: self.set_frame(c["new"]), names="value")
        self.generation.observe(lambda c: self.set_generation(c["new"]), names="value")
        self.colour_menu.observe(lambda c: self._draw_descriptors(), names="value")
        self.team_size.observe(lambda c: self._chosen(self.set_team, c["new"]), names="value")
        self.own_button.on_click(lambda _: self.add_agent(self.own_path.value.strip()))
        self.heat_fig.canvas.mpl_connect("button_press_event", self._on_heat_click)
        self.pca_fig.canvas.mpl_connect("button_press_event", self._on_pca_click)
        self.grid_fig.canvas.mpl_connect("button_press_event", self._on_grid_click)

    def robustness_panel(self):
        w = self.w
        return w.VBox([w.HBox([self.env_menu, self.profile_menu, self.population_menu]),
                       self.status,
                       w.HBox([self._view(self.heat_fig),
                               w.VBox([self.cell_label, self.agent_list])]),
                       self._view(self.cells_fig)])

    def team_panel(self):
        w = self.w
        return w.VBox([self.team_size, w.HBox([self._view(self.team_fig), self.team_label])])

    def agent_panel(self):
        w = self.w
        return w.VBox([self.agent_label, w.HBox([self.play, self.frame]),
                       self._view(self.rollout_fig), self._view(self.signature_fig)])

    def descriptor_panel(self):
        w = self.w
        return w.VBox([self.colour_menu, w.HBox([self._view(self.pca_fig),
                                                 self._view(self.grid_fig)])])

    def history_panel(self):
        w = self.w
        return w.VBox([self.generation, self.history_label, self._view(self.history_fig)])

    def own_agent_panel(self):
        w = self.w
        return w.VBox([w.HBox([self.own_path, self.own_button]), self.own_label])

    def app(self):
        """Every panel in one page (``make app``)."""
        w = self.w
        titles = ["Robustness: click a cell", "Teams: the best k agents", "The selected agent",
                  "Descriptors: click an agent", "QD history", "Your own agent"]
        panels = [self.robustness_panel(), self.team_panel(), self.agent_panel(),
                  self.descriptor_panel(), self.history_panel(), self.own_agent_panel()]
        return w.VBox([x for t, p in zip(titles, panels) for x in (w.HTML(f"<h3>{t}</h3>"), p)])

    def _redraw(self, *figs):
        for fig in figs:
            fig.canvas.draw_idle()
        for out, fig in self._static:
            if fig in figs:
                from IPython.display import display
                out.clear_output(wait=True)
                with out:
                    display(fig)

    def _timed(self, name, t0):
        self.timings[name] = time.perf_counter() - t0

    # -- actions -------------------------------------------------------------------------
    def _profiles_of(self, env_id: str) -> list[str]:
        return [p for p, e in self._envs.items() if e == env_id]

    def set_environment(self, env_id: str):
        """Show the first profile with results in ``env_id`` (a gymnasium id)."""
        profiles = self._profiles_of(env_id)
        if not profiles:
            raise ValueError(f"no profile of this checkout has results in {env_id}")
        self._set(self.profile_menu, options=profiles, value=profiles[0])
        self.set_profile(profiles[0])

    def set_profile(self, profile: str):
        t0 = time.perf_counter()
        before = self.results.grid.env
        self.results = Results.load(profile)
        self.cell = self.agent = None
        self._episode = None
        self.cells_fig.clear()
        self._build_return_grids()  # the new profile's grid
        if self.results.grid.env is not before:  # another environment: its own drawing
            self.rollout_fig.clear()
            self._build_rollout()
            self._set(self.env_menu, value=self.results.grid.env.id)
        del self._marks  # the descriptor plots are redrawn for the new results
        self.key = "cvt_sig" if "cvt_sig" in self.results.populations else next(
            iter(self.results.populations))
        gens = max((len(h["generation"]) for h in self.results.histories.values()), default=1)
        self._set(self.generation, max=gens, value=gens)
        self.select_population(self.key)
        self._draw_history()
        self._timed("profile", t0)

    def _chosen(self, action, value):
        """A widget's new value, from the reader: act on it (not when the code set it)."""
        if not self._quiet and value is not None:
            action(value)

    def _set(self, widget, **values):
        """Set a widget's traits without its observers acting."""
        self._quiet = True
        try:
            for name, value in values.items():
                setattr(widget, name, value)
        finally:
            self._quiet = False

    def select_population(self, key: str, agent: int | None = None):
        """Show population ``key``: its joint heat map, the agents at the selected cell (the
        best cell at first), and select ``agent`` (default: the cell's best agent)."""
        t0 = time.perf_counter()
        r = self.results
        if key not in r.populations:
            raise ValueError(f"no population {key!r}; have {', '.join(r.populations)}")
        self.key = key
        self._set(self.population_menu, options=[(r.label(k), k) for k in r.populations],
                  value=key)
        joint = r.joint(key)
        self.status.value = (f"<b>{r.label(key)}</b> of profile <b>{r.profile}</b>: "
                             f"{len(r.populations[key])} agents, robustness score "
                             f"{(joint - r.worst()).sum():,.0f}, average reward "
                             f"{joint.mean():.1f} "
                             f"({r.settings.get('rollouts')} episodes per cell, "
                             f"{r.settings.get('episode')}, seed {r.settings.get('seed')})")
        self._draw_heatmap()
        k = teams.needed(r.team_scores(key), (joint - r.worst()).sum(), TEAM_SHARE)  # first
        self._set(self.team_size, options=list(range(1, len(r.team_order(key)) + 1)), value=k)
        self.set_team(k)
        if not hasattr(self, "_marks"):
            self._draw_descriptors()
        best = tuple(int(v) for v in np.unravel_index(np.argmax(joint), joint.shape))
        self.select_cell(*(self.cell or best), agent=agent)
        self._timed("population", t0)

    def select_cell(self, i: int, j: int, agent: int | None = None):
        """List the agents reaching the joint maximum at cell (i, j), draw their own return grids,
        and select ``agent`` (default: the best of them)."""
        t0 = time.perf_counter()
        r = self.results
        self.cell = (int(i), int(j))
        agents = r.agents_at(self.key, i, j)
        at = ", ".join(shown(a, v) for a, v in zip(r.grid.env.axes, r.physics(i, j)))
        best = r.return_grids[self.key][agents[0], i, j]
        self.cell_label.value = (f"cell {at}: <b>{len(agents)}</b> "
                                 f"agent(s) reach the best mean return {best:.1f}")
        scores, labels = r.scores(self.key), r.populations[self.key].labels
        agent = int(agents[0]) if agent is None else int(agent)
        self._set(self.agent_list,
                  options=[(f"{labels[k]} #{k}: robustness {scores[k]:,.0f}", int(k))
                           for k in agents],
                  value=agent if agent in agents else None)
        self._draw_cell_marker()
        self._draw_return_grids(agents)
        self.select_agent(self.key, agent)
        self._timed("cell", t0)

    def select_agent(self, key: str, k: int):
        """Roll agent k of ``key`` out in the selected cell's physics, draw its states, its
        expected signature with its nearest CVT-Sig neighbours', and highlight it."""
        t0 = time.perf_counter()
        r = self.results
        self.agent = (key, int(k))
        ep = r.episode(key, k, self.cell)
        self._episode = ep
        score = r.scores(key)[k]
        label = r.populations[key].labels[k]
        env = r.grid.env
        at = ", ".join(shown(env.axis(n), v) for n, v in ep["values"].items())
        self.agent_label.value = (
            f"<b>{label} #{k}</b> of {r.label(key)} (robustness {score:,.0f}) at {at}: "
            f"return {ep['ret']:.0f} in {ep['steps']} steps ({ep['episode']}; the cell's "
            f"first episode)")
        self._set(self.play, max=max(ep["steps"], 1))
        self._set(self.frame, max=max(ep["steps"], 1))
        self._draw_rollout(ep)
        self._draw_signature(key, k)
        self._highlight()
        self._timed("agent", t0)

    def set_team(self, k: int):
        """Draw the joint return grid of population's greedy team of ``k`` agents and say how much
        of the population's joint robustness it holds."""
        t0 = time.perf_counter()
        r = self.results
        members, joint = r.team(self.key, k)  # returns above the worst
        whole = (r.joint(self.key) - r.worst()).sum()
        explorer_plots.joint_heatmap(self.team_fig, r.grid, joint,
                                     f"{r.label(self.key)}: team of {len(members)}")
        labels = r.populations[self.key].labels
        self.team_label.value = (
            f"the greedy team of <b>{len(members)}</b> {r.label(self.key)} agents: robustness "
            f"<b>{joint.sum():,.0f}</b>, {joint.sum() / whole:.1%} of the population's "
            f"{whole:,.0f} ({len(r.team_order(self.key))} agents cover it all)<br>members: "
            + ", ".join(f"{labels[m]} #{m}" for m in members))
        self._redraw(self.team_fig)
        self._timed("team", t0)

    def set_frame(self, t: int):
        """Move the cart-pole drawing and the traces' cursor to step t of the rollout."""
        if self._episode is None:
            return
        ep, t = self._episode, min(int(t), self._episode["steps"])
        env = self.results.grid.env
        parts = env.sketch(ep["states"][t], ep["values"])
        for line, (xs, ys) in zip(self._sketch, parts):
            line.set_data(xs, ys)
        for line in self._cursors:
            line.set_xdata([t, t])
        self._frame_text.set_text(f"step {t}")
        self._redraw(self.rollout_fig)

    def set_generation(self, g: int):
        """Show the QD runs' coverage, QD score and objectives at generation g."""
        t0 = time.perf_counter()
        parts = []
        for key, h in self.results.histories.items():
            row = min(int(g), len(h["generation"])) - 1
            parts.append(f"<b>{self.results.label(key)}</b> at generation "
                         f"{int(h['generation'][row])}:"
                         f" coverage {h['coverage'][row]:.3f} ({int(h['num_elites'][row])} elites),"
                         f" QD score {h['qd_score'][row]:,.0f}, best {h['objective_max'][row]:.1f},"
                         f" mean {h['objective_mean'][row]:.1f}")
        self.history_label.value = "<br>".join(parts) or "no QD history in this profile"
        for line in getattr(self, "_generation_lines", []):
            line.set_xdata([g, g])
        self._redraw(self.history_fig)
        self._timed("generation", t0)

    def add_agent(self, source, activation: str = "tanh", hidden=HIDDEN) -> str | None:
        """Profile your own agent (an SB3 zip or a parameter file) and select it."""
        t0 = time.perf_counter()
        try:
            from sigqd_utils.presentation.challenge import load_agent
            key = self.results.add_population(load_agent(source, activation, hidden))
        except ValueError as err:
            self.own_label.value = f"<span style='color:#b00'>error: {err}</span>"
            return None
        self.own_label.value = (f"{key}: robustness score {self.results.scores(key)[0]:,.0f}; "
                                f"{self._rank(key)}")
        self.select_population(key)
        self._timed("own agent", t0)
        return key

    def _rank(self, key: str) -> str:
        score = self.results.scores(key)[0]
        parts = [f"rank {int((self.results.scores(k) > score).sum()) + 1} of "
                 f"{len(self.results.populations[k]) + 1} among {self.results.label(k)}"
                 for k in self.results.populations if k not in self.results.own]
        return ", ".join(parts)

    # -- clicks --------------------------------------------------------------------------
    def _on_heat_click(self, event):
        if event.inaxes is getattr(self, "_heat_ax", None) and event.xdata is not None:
            cell = self.results.cell(event.ydata, event.xdata)
            if cell is not None:
                self.select_cell(*cell)

    def _on_pca_click(self, event):
        if event.inaxes is getattr(self, "_pca_ax", None) and event.xdata is not None:
            xy = self._pca_xy  # nearest in the plot's proportions: axes scaled by their range
            span = np.ptp(xy, axis=0) + 1e-12
            k = int(np.argmin((((xy - [event.xdata, event.ydata]) / span) ** 2).sum(axis=1)))
            self.select_population("cvt_sig", agent=k)

    def _on_grid_click(self, event):
        if event.inaxes is getattr(self, "_grid_ax", None) and event.xdata is not None:
            r = self.results
            cells = r.me_last_cells(r.populations["me_last"].descriptors)
            hit = np.flatnonzero((cells == r.me_last_cells([event.xdata, event.ydata])).all(1))
            if hit.size:
                self.select_population("me_last", agent=int(hit[0]))
