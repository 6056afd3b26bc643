"""One profile's results as a reader explores them (the explorer's data, ``presentation.explore``
its widgets): the populations and their return grids on the challenge grid, the QD
histories and settings, and what a reader asks of them (agents at a cell, one agent's episode,
its descriptors as either archive sees it, nearest CVT-Sig neighbours, the PCA of CVT-Sig's
descriptors, greedy teams). Reads files only; computes on demand and keeps what it computed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sigqd_utils.analysis import equal_standing, study, teams
from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.core.rollout import Physics, rollout
from sigqd_utils.envs.base import episode_seeds
from sigqd_utils.evaluation.robustness import (
    Grid,
    ReturnGridSettings,
    evaluate_population,
    load_return_grids,
    robustness_scores,
)
from sigqd_utils.methods import qd
from sigqd_utils.methods.qd import QDConfig, load_history
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import read_json

NEIGHBOURS = 3
FIT = study.FIT  # step 10's CVT-Sig-fit, shown where it ran
LABELS = {**NAMES, **qd.ARCHIVE_KINDS}  # key -> the label a reader sees


def profile_environment(profile: str) -> str:
    """The gymnasium id a profile's results are in (from its return grids' grid)."""
    return load_return_grids(layout.profile_dir(profile) / layout.RETURN_GRIDS)[1].env.id


def available_profiles() -> list[str]:
    """Profiles of this checkout that have return grids to explore."""
    root = layout.profile_dir("x").parent
    return sorted(p.name for p in root.iterdir()
                  if (p / layout.pair(layout.RETURN_GRIDS)[0]).exists())


@dataclass
class Results:
    """One profile's results: populations {key: Population}, their return grids
    {key: (P, n_g, n_l)} on ``grid``, the return grids' settings (seed, rollouts, episode),
    the QD runs' histories {key: {column: (G,)}} and settings."""

    profile: str
    populations: dict
    return_grids: dict
    grid: Grid
    settings: dict
    histories: dict = field(default_factory=dict)
    configs: dict = field(default_factory=dict)
    own: set = field(default_factory=set)  # keys of agents loaded by the reader
    _computed: dict = field(default_factory=dict, repr=False)  # (what, key, k) -> array

    @classmethod
    def load(cls, profile: str = "paper", folder=None) -> "Results":
        folder = Path(folder) if folder is not None else layout.profile_dir(profile)
        if not (folder / layout.pair(layout.RETURN_GRIDS)[0]).exists():
            have = ", ".join(available_profiles()) or "none"
            raise ValueError(f"profile {profile!r} has no results in {folder}: run "
                             f"`make reproduce PROFILE={profile}` (profiles with results: {have})")
        return_grids, grid = load_return_grids(folder / layout.RETURN_GRIDS)
        settings = read_json(folder / layout.pair(layout.RETURN_GRIDS)[1]) or {}
        pops = {k: Population.load(folder / k) for k in NAMES if k in return_grids}
        return_grids = {k: return_grids[k] for k in pops}
        seed = ReturnGridSettings.of(settings, grid).seed
        fitted = study.seed_dir(folder / layout.CVT_FIT, seed)
        found = equal_standing.fit_return_grids(folder, [seed])  # step 10's, where it ran
        if found is not None:
            pops[FIT], return_grids[FIT] = Population.load(fitted / FIT), found[0]
        histories, configs = {}, {}
        for key in (*qd.KINDS, FIT):
            where = fitted if key == FIT else folder
            if (where / layout.history(key)).exists():
                histories[key] = load_history(where / layout.history(key))
            if key in pops:
                configs[key] = QDConfig.from_record(pops[key].meta.get("parameters", {}))
        return cls(profile, pops, return_grids, grid, settings, histories, configs)

    @property
    def return_grid_settings(self) -> ReturnGridSettings:
        """What the profile's return grids were made with (its JSON): rollouts,
        seed, episode mode, protocol."""
        return ReturnGridSettings.of(self.settings, self.grid)

    # -- robustness --------------------------------------------------------------------
    def joint(self, key: str) -> np.ndarray:
        """The population's joint return grid (n_g, n_l): the cell-wise best agent."""
        return self.return_grids[key].max(axis=0)

    def scores(self, key: str) -> np.ndarray:
        """Each agent's robustness score (P,): its return grid's sum over cells of the returns
        above the environment's worst (CartPole's 0)."""
        return robustness_scores(self.return_grids[key], self.grid.env)

    def agents_at(self, key: str, i: int, j: int) -> np.ndarray:
        """Agents reaching the joint maximum at cell (i, j), best robustness score first."""
        grids = self.return_grids[key]
        idx = np.flatnonzero(grids[:, i, j] == grids[:, i, j].max())
        return idx[np.argsort(-self.scores(key)[idx], kind="stable")]

    def cell(self, first: float, second: float) -> tuple[int, int] | None:
        """The grid cell (i, j) holding the axes' values (CartPole: gravity, pole length),
        or None outside the grid."""
        (a0, _), (b0, _) = (getattr(self.grid, n) for n in self.grid.env.axis_names)
        (ng, nl) = self.grid.shape
        i = int((first - a0) // self.grid.cell_size(0))
        j = int((second - b0) // self.grid.cell_size(1))
        return (i, j) if 0 <= i < ng and 0 <= j < nl else None

    def physics(self, i: int, j: int) -> tuple[float, float]:
        """The two axes' values at the centre of cell (i, j) (CartPole: gravity, full pole
        length)."""
        first, second = self.grid.env.axis_names
        return (float(self.grid.centres(first)[i]), float(self.grid.centres(second)[j]))

    def worst(self) -> float:
        """The environment's worst return: team searches count returns above it."""
        return float(self.grid.env.return_bounds[0])

    # -- one agent -----------------------------------------------------------------------
    def agent(self, key: str, k: int):
        """(MLP, params (n_params,)) of agent k of population ``key``."""
        pop = self.populations[key]
        for mlp, idx in pop.groups():
            if k in idx:
                return mlp, pop.params[k]
        raise ValueError(f"{key} has no agent {k} (it has {len(pop)})")

    def episode(self, key: str, k: int, cell: tuple[int, int] | None) -> dict:
        """Agent k's first episode of the profile at ``cell`` (None: the
        environment's default physics from the profile's first start): states (T + 1, S),
        return, the axes' values {name: value}."""
        mlp, params = self.agent(key, k)
        s = self.return_grid_settings
        protocol = s.protocol
        env = self.grid.env
        if cell is None:
            values, index = tuple(a.default for a in env.axes), 0
        else:
            values, index = self.physics(*cell), cell[0] * self.grid.shape[1] + cell[1]
        seeds = episode_seeds(s.seed, (self.grid.shape[0] * self.grid.shape[1], s.rollouts))
        start = env.initial_states(seeds[index, :1])[None]
        values = dict(zip(env.axis_names, values))
        out = rollout(mlp, params[None],
                      Physics(env=env, **{n: [v] for n, v in values.items()},
                              **protocol.options(env)),
                      rollouts=1, keep_paths=True, episode=s.episode, initial_states=start,
                      max_steps=protocol.max_steps)
        steps = int(out.lengths[0, 0, 0])
        return dict(states=out.paths[0, 0, 0, :steps + 1], ret=float(out.returns[0, 0, 0]),
                    values=values, steps=steps, episode=s.episode)

    def descriptor(self, kind: str, key: str, k: int) -> np.ndarray:
        """Agent k of population ``key`` described as archive ``kind`` ("me_last": the mean
        final state's two coordinates; "cvt_sig": the expected depth-3 signature): archived
        for that archive's own agents, else computed by ``qd.descriptors`` with that run's
        recorded settings (its evaluations, protocol and signature path) from the agent's own
        episodes at the default physics."""
        if key == kind:
            return self.populations[key].descriptors[k]
        if (kind, key, k) not in self._computed:
            config = self.configs.get(kind, QDConfig(kind=kind, env=self.grid.env.id))
            mlp, params = self.agent(key, k)
            out = rollout(mlp, params[None], Physics.default(config.environment),
                          rollouts=config.evaluations, keep_paths=True, seed=config.seed,
                          episode=config.episode, max_steps=config.max_steps)
            self._computed[kind, key, k] = qd.descriptors(config, out)[0]
        return self._computed[kind, key, k]

    def signature(self, key: str, k: int) -> np.ndarray:
        """Agent k's expected depth-3 signature (CartPole: 155), as CVT-Sig describes it."""
        return self.descriptor("cvt_sig", key, k)

    def last_state(self, key: str, k: int) -> np.ndarray:
        """Agent k's ME-Last descriptor (CartPole: mean final x_T, θ_T)."""
        return self.descriptor("me_last", key, k)

    def neighbours(self, sig: np.ndarray, exclude: int | None = None) -> np.ndarray:
        """The NEIGHBOURS CVT-Sig agents whose descriptors are nearest ``sig`` (Euclidean)."""
        d = np.linalg.norm(self.populations["cvt_sig"].descriptors - sig, axis=1)
        if exclude is not None:
            d[exclude] = np.inf
        return np.argsort(d, kind="stable")[:NEIGHBOURS]

    def projection(self):
        """CVT-Sig's descriptors in 2-D: (xy (P, 2), fitted sklearn PCA)."""
        from sklearn.decomposition import PCA
        pca = PCA(n_components=2).fit(self.populations["cvt_sig"].descriptors)
        return pca.transform(self.populations["cvt_sig"].descriptors), pca

    def me_last_grid(self, values) -> np.ndarray:
        """ME-Last's result archive as ``values`` (P,) (objective, robustness score) per
        (x_T, theta_T) cell: (dims), NaN where the archive is empty."""
        grid = np.full(self.configs["me_last"].grid_dims, np.nan)
        cells = self.me_last_cells(self.populations["me_last"].descriptors)
        grid[cells[:, 0], cells[:, 1]] = values
        return grid

    def me_last_cells(self, points) -> np.ndarray:
        """(N, 2) (x_T, theta_T) -> (N, 2) cell indices of ME-Last's grid (pyribs' rule)."""
        config = self.configs["me_last"]
        lo = np.array([r[0] for r in config.grid_ranges])
        hi = np.array([r[1] for r in config.grid_ranges])
        dims = np.array(config.grid_dims)
        idx = np.floor((np.atleast_2d(points) - lo) / (hi - lo) * dims).astype(int)
        return np.clip(idx, 0, dims - 1)

    # -- your own agent ------------------------------------------------------------------
    def add_population(self, pop: Population) -> str:
        """Evaluate a reader's agent (a population of one, e.g. ``challenge.load_agent``'s) on
        this profile's grid and settings, and add it -> its key."""
        s = self.return_grid_settings
        grids = evaluate_population(pop, self.grid, rollouts=s.rollouts, seed=s.seed,
                                  episode=s.episode, protocol=s.protocol)
        key = f"own: {pop.labels[0]}"
        self.populations[key], self.return_grids[key] = pop, grids
        self.own.add(key)
        return key

    def label(self, key: str) -> str:
        return LABELS.get(key, key)

    # -- teams ---------------------------------------------------------------------------
    def team_order(self, key: str) -> np.ndarray:
        """The greedy team order of population ``key`` (``analysis.teams.greedy``): the team
        of k is its first k agents; it ends where the team covers the joint return grid."""
        return self._greedy(key)[0]

    def team_scores(self, key: str) -> np.ndarray:
        """The greedy teams' joint robustness scores, k = 1, 2, ..."""
        return self._greedy(key)[1]

    def _greedy(self, key: str):
        if ("team", key, 0) not in self._computed:
            self._computed["team", key, 0] = teams.greedy(self.return_grids[key] - self.worst())
        return self._computed["team", key, 0]

    def team(self, key: str, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(members (k,), joint return grid (n_g, n_l)) of the greedy team of ``k`` agents."""
        order = self.team_order(key)
        members = order[:max(1, min(int(k), len(order)))]
        return members, self.return_grids[key][members].max(axis=0) - self.worst()
