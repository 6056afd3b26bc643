"""Robustness profiles and scores (paper, section 4; DESIGN.md, Table 1).

An agent's robustness profile is its mean return on every cell of a grid of
modified environments, gravity x pole length (full length). A population's
joint profile is the cell-wise best over its agents; the robustness score is
its sum over cells and the average reward its mean.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .cartpole import MAX_STEPS
from .checks import check_choice, check_int
from .policy import MLP
from .population import Population
from .progress import bar as progress_bar
from .provenance import read_json, record_run, write_json, write_npz
from .rollout import ACTIONS, Physics, check_actions, check_episode, rollout


@dataclass(frozen=True)
class Grid:
    """Cell centres of a regular grid over gravity (m/s^2) x full pole length (m)."""

    gravity: tuple[float, float] = (0.0, 100.0)
    pole_length: tuple[float, float] = (0.0, 10.0)
    shape: tuple[int, int] = (20, 20)

    def __post_init__(self):
        shape = tuple(int(n) for n in self.shape)
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"grid shape must be two integers >= 1, got {self.shape}")
        for name in ("gravity", "pole_length"):
            try:
                lo, hi = (float(v) for v in getattr(self, name))
            except (TypeError, ValueError):
                raise ValueError(f"grid {name} range must be two numbers [low, high], got "
                                 f"{getattr(self, name)!r}") from None
            if not lo < hi:
                raise ValueError(f"grid {name} range must have low < high, got {(lo, hi)}")
            object.__setattr__(self, name, (lo, hi))
        object.__setattr__(self, "shape", shape)

    @property
    def gravity_centres(self) -> np.ndarray:
        lo, hi = self.gravity
        return lo + (np.arange(self.shape[0]) + 0.5) * (hi - lo) / self.shape[0]

    @property
    def pole_length_centres(self) -> np.ndarray:
        lo, hi = self.pole_length
        return lo + (np.arange(self.shape[1]) + 0.5) * (hi - lo) / self.shape[1]

    def record(self) -> dict:
        """The grid as JSON keeps it."""
        return dict(gravity=list(self.gravity), pole_length=list(self.pole_length),
                    shape=list(self.shape))

    def arrays(self) -> dict:
        """The grid as arrays saved beside profiles (``load_profiles`` reads them back)."""
        return dict(grid_gravity=np.array(self.gravity),
                    grid_pole_length=np.array(self.pole_length),
                    grid_shape=np.array(self.shape))

    def physics(self, pole_length_mode: str = "half") -> Physics:
        """All cells, gravity-major: cell (i, j) is entry i * shape[1] + j."""
        g, length = np.meshgrid(self.gravity_centres, self.pole_length_centres, indexing="ij")
        return Physics(gravity=g.ravel(), pole_length=length.ravel(),
                       pole_length_mode=pole_length_mode)


@dataclass(frozen=True)
class Protocol:
    """How the robustness rollouts are run (issue 11's switches; the defaults are today's):
    ``pole_length_mode`` (``cartpole.POLE_LENGTH_MODES``), ``rl_actions`` ("deterministic"
    or "sampled": RL-All's PPO, A2C and TRPO agents draw their actions, ARS never),
    ``max_steps`` (the episodes' TimeLimit)."""

    pole_length_mode: str = "half"
    rl_actions: str = "deterministic"
    max_steps: int = MAX_STEPS

    def __post_init__(self):
        Physics([1.0], [1.0], pole_length_mode=self.pole_length_mode)
        check_choice("rl_actions", self.rl_actions, ACTIONS)
        object.__setattr__(self, "max_steps", check_int("max_steps", self.max_steps))

    def record(self) -> dict:
        return asdict(self)

    def actions(self, label: str) -> str:
        """The actions of an agent labelled ``label`` (its method, for RL-All)."""
        from .baselines import SAMPLING
        return self.rl_actions if label in SAMPLING else "deterministic"


def profiles(mlp: MLP, params, grid: Grid, rollouts: int = 10, seed: int = 0,
             episode: str = "terminate", batch: int | None = None,
             progress: bool = False, desc: str = "profiles",
             protocol: Protocol = Protocol(), actions: str = "deterministic") -> np.ndarray:
    """Mean return of every agent on every cell: params (P, n_params) -> (P, *grid.shape).

    Every agent meets the same seeded starts, so ``batch`` (agents per engine
    call, default all) only sets how often the progress bar moves. ``protocol`` sets
    the physics' pole attributes and the horizon; ``actions`` these agents' actions.
    """
    check_episode(episode)
    check_actions(actions)
    if not isinstance(grid, Grid):
        raise ValueError(f"grid must be a sigqd_utils.robustness.Grid, got {type(grid).__name__}")
    params = np.asarray(params)
    if params.ndim == 2 and params.shape[0] == 0:
        raise ValueError("the population is empty: profiles need at least one agent")
    params = mlp.check_params(params)
    physics, n = grid.physics(protocol.pole_length_mode), params.shape[0]
    step = n if batch is None else max(1, int(batch))
    fit = np.empty((n, len(physics)))
    with progress_bar(total=n, desc=desc, unit="agent", disable=not progress) as bar:
        for lo in range(0, n, step):
            out = rollout(mlp, params[lo:lo + step], physics, rollouts=rollouts, seed=seed,
                          episode=episode, max_steps=protocol.max_steps, actions=actions)
            fit[lo:lo + step] = out.returns.mean(axis=2)
            bar.update(out.returns.shape[0])
    return fit.reshape(n, *grid.shape)


def population_profiles(pop: Population, grid: Grid, rollouts: int = 10, seed: int = 0,
                        episode: str = "terminate", progress: bool = False,
                        protocol: Protocol = Protocol()) -> np.ndarray:
    """``profiles`` of a Population that may mix activations and ways of acting: one engine
    call per activation and actions group (RL-All's ARS agents use ReLU and act greedily)
    -> (P, *grid.shape)."""
    if len(pop) == 0:
        raise ValueError("the population is empty: profiles need at least one agent")
    fit = np.empty((len(pop), *grid.shape))
    actions = np.array([protocol.actions(label) for label in pop.labels])
    for mlp, group in pop.groups():
        for act in sorted(set(actions[group].tolist())):
            idx = group[actions[group] == act]
            fit[idx] = profiles(mlp, pop.params[idx], grid, rollouts, seed, episode,
                                batch=16 if progress else None, progress=progress,
                                desc=f"{pop.meta.get('kind', 'profiles')} ({mlp.activation})",
                                protocol=protocol, actions=act)
    return fit


def evaluate(populations: dict, grid: Grid, out_path, rollouts: int = 10, seed: int = 0,
             episode: str = "terminate", progress: bool = True,
             reuse: bool = False, protocol: Protocol = Protocol()) -> dict:
    """Profiles of every population ({key: Population}) -> {key: (P, n_g, n_l)}, saved at
    ``out_path`` (.npz/.json, the protocol in its metadata) with the seconds per population
    in its run record. ``reuse``: load the saved profiles if made with these settings."""
    out_path = Path(out_path)
    meta = dict(seed=seed, episode=episode, rollouts=rollouts, protocol=protocol.record())
    saved = read_json(out_path.with_suffix(".json")) if reuse else None
    if saved == dict(meta, populations=sorted(populations), grid=grid.record()):
        return load_profiles(out_path)[0]
    fits, seconds = {}, {}
    for key, pop in populations.items():
        t0 = time.perf_counter()
        fits[key] = population_profiles(pop, grid, rollouts=rollouts, seed=seed,
                                        episode=episode, progress=progress, protocol=protocol)
        seconds[key] = time.perf_counter() - t0
    save_profiles(out_path, fits, grid, meta)
    record_run(out_path.parent, out_path.name, seconds=seconds)
    return fits


def contributing(fit: np.ndarray) -> np.ndarray:
    """Indices of a smallest-by-greedy set of agents whose cell-wise max is the joint profile.

    Repeatedly takes the agent attaining the joint maximum in most uncovered
    cells (the lowest index on ties) until every cell is covered.
    """
    flat = fit.reshape(fit.shape[0], -1)
    best = flat == flat.max(axis=0)
    uncovered = np.ones(flat.shape[1], dtype=bool)
    chosen = []
    while uncovered.any():
        gains = (best & uncovered).sum(axis=1)
        agent = int(np.argmax(gains))
        chosen.append(agent)
        uncovered &= ~best[agent]
    return np.array(chosen, dtype=np.int64)


def summarize(fit) -> dict:
    """fit (P, n_g, n_l) -> joint profile, robustness score, average reward, contributors."""
    fit = np.asarray(fit, dtype=np.float64)
    if fit.ndim != 3 or fit.shape[0] == 0 or fit.shape[1] * fit.shape[2] == 0:
        raise ValueError(f"fit must have shape (P >= 1, n_g >= 1, n_l >= 1), got {fit.shape}")
    joint = fit.max(axis=0)
    return {"joint": joint, "robustness_score": float(joint.sum()),
            "average_reward": float(joint.mean()), "contributing": contributing(fit)}


def save_profiles(path, fits: dict, grid: Grid, meta: dict) -> None:
    """``path``.npz ({name: (P, n_g, n_l)} plus the grid) and ``path``.json (meta), atomically."""
    path = Path(path)
    write_npz(path.with_suffix(".npz"), **fits, **grid.arrays())
    write_json(path.with_suffix(".json"), dict(meta, populations=sorted(fits),
                                               grid=grid.record()))


def load_profiles(path) -> tuple[dict, Grid]:
    """Inverse of ``save_profiles``: ({name: (P, n_g, n_l)}, Grid)."""
    path = Path(path).with_suffix(".npz")
    if not path.exists():
        raise ValueError(f"robustness profiles {path} are missing: run 05_robustness first")
    with np.load(path, allow_pickle=False) as z:
        grid = Grid(tuple(z["grid_gravity"]), tuple(z["grid_pole_length"]),
                    tuple(z["grid_shape"]))
        fits = {k: z[k] for k in z.files if not k.startswith("grid_")}
    return fits, grid


if __name__ == "__main__":  # your own agent's challenge: sigqd_utils.challenge, kept apart
    import importlib  # from this module so that step 05 does not depend on drawing code
    import sys
    sys.exit(importlib.import_module("sigqd_utils.challenge").main())
