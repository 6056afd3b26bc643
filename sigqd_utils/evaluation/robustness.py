"""Return grids and scores (paper, section 4; docs/design.md, "Robustness").

An agent's return grid is its mean return on every cell of a grid of
modified environments, gravity x pole length (full length). A population's
joint return grid is the cell-wise best over its agents; the robustness score is
its sum over cells and the average reward its mean.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sigqd_utils.core.population import Population
from sigqd_utils.core.rollout import (
    ACTIONS,
    Physics,
    best_returns,
    check_actions,
    check_episode,
    rollout,
)
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import DEFAULT, ENVIRONMENTS, Environment, environment
from sigqd_utils.envs.cartpole import MAX_STEPS
from sigqd_utils.plumbing.checks import check_choice, check_int
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.provenance import plain, read_json, record_run, write_json, write_npz


class Grid:
    """Cell centres of a regular grid over an environment's two challenge axes.
    ``grid.gravity`` is a range, ``grid.centres("gravity")`` its cell centres.

    Args:
        shape: (cells along axis 0, along axis 1).
        env: the environment (None: CartPole-v1).
        **ranges: (low, high) per axis name (CartPole: ``gravity`` in m/s^2, ``pole_length``
            in m, the full length; default the paper's [0, 100] x [0, 10]).
    """

    def __init__(self, shape=(20, 20), env: str | Environment | None = None, **ranges):
        self.env = environment(env)
        unknown = sorted(set(ranges) - set(self.env.axis_names))
        if unknown:
            raise ValueError(f"{self.env.id}'s grid has the axes "
                             f"{' and '.join(self.env.axis_names)}, not {unknown[0]!r}")
        try:
            given, shape = shape, tuple(int(n) for n in shape if int(n) == n)
        except (TypeError, ValueError, OverflowError):
            given, shape = shape, ()
        if len(shape) != 2 or min(shape) < 1 or isinstance(given, (str, dict)):
            raise ValueError(f"grid shape must be two integers >= 1, got {given!r}")
        self.shape = shape
        self.ranges = {}
        for axis in self.env.axes:
            given = ranges.get(axis.name, axis.range)
            try:
                if isinstance(given, (str, dict)):
                    raise TypeError
                lo, hi = (float(v) for v in given)
            except (TypeError, ValueError):
                raise ValueError(f"grid {axis.name} range must be two numbers [low, high], "
                                 f"got {given!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"grid {axis.name} range must be finite with low < high, got "
                                 f"{(lo, hi)}")
            self.ranges[axis.name] = (lo, hi)

    def __getattr__(self, name):
        ranges = self.__dict__.get("ranges", {})
        if name in ranges:
            return ranges[name]
        if name.endswith("_centres") and name[:-len("_centres")] in ranges:
            return self.centres(name[:-len("_centres")])
        raise AttributeError(f"Grid has no attribute {name!r}")

    def __eq__(self, other) -> bool:
        return isinstance(other, Grid) and self.record() == other.record() and \
            self.env.id == other.env.id

    def __hash__(self) -> int:
        return hash((self.env.id, self.shape, tuple(self.ranges.items())))

    def __repr__(self) -> str:
        axes = ", ".join(f"{k}={v}" for k, v in self.ranges.items())
        return f"Grid({axes}, shape={self.shape}, env={self.env.id!r})"

    def cell_size(self, axis: str | int) -> float:
        """The width of a cell along ``axis`` (a name or 0 / 1), in the axis's unit."""
        name = self.env.axis_names[axis] if isinstance(axis, int) else axis
        lo, hi = self.ranges[name]
        return (hi - lo) / self.shape[self.env.axis_names.index(name)]

    def centres(self, axis: str | int) -> np.ndarray:
        """The cell centres along ``axis`` (a name or 0 / 1)."""
        name = self.env.axis_names[axis] if isinstance(axis, int) else axis
        lo, hi = self.ranges[name]
        n = self.shape[self.env.axis_names.index(name)]
        return lo + (np.arange(n) + 0.5) * (hi - lo) / n

    def record(self) -> dict:
        """The grid as JSON keeps it."""
        return dict({k: list(v) for k, v in self.ranges.items()}, shape=list(self.shape))

    def arrays(self) -> dict:
        """The grid as arrays saved beside return grids (``load_return_grids`` reads them back)."""
        return dict({f"grid_{k}": np.array(v) for k, v in self.ranges.items()},
                    grid_shape=np.array(self.shape))

    @classmethod
    def from_arrays(cls, arrays) -> "Grid":
        """Inverse of ``arrays``: the environment is the one whose axes the arrays name."""
        names = {k[len("grid_"):] for k in arrays if k.startswith("grid_") and k != "grid_shape"}
        env = next((e for e in ENVIRONMENTS.values() if set(e.axis_names) == names), None)
        if env is None:
            raise ValueError(f"no environment has the grid axes {sorted(names)}")
        return cls(tuple(arrays["grid_shape"]), env,
                   **{k: tuple(arrays[f"grid_{k}"]) for k in names})

    def physics(self, **options) -> Physics:
        """All cells, axis-0-major: cell (i, j) is entry i * shape[1] + j; ``options`` are
        the environment's (CartPole: ``pole_length_mode``)."""
        a, b = np.meshgrid(self.centres(0), self.centres(1), indexing="ij")
        first, second = self.env.axis_names
        return Physics(env=self.env, **{first: a.ravel(), second: b.ravel()}, **options)


@dataclass(frozen=True)
class Protocol:
    """How the robustness rollouts are run (the protocol sweep's switches; defaults ours).

    Args:
        pole_length_mode: what a cell's pole length sets (``cartpole.POLE_LENGTH_MODES``).
        rl_actions: "deterministic" or "sampled" (RL-All's PPO, A2C and TRPO agents draw
            their actions; ARS never).
        max_steps: the episodes' TimeLimit.
    """

    pole_length_mode: str = "half"
    rl_actions: str = "deterministic"
    max_steps: int = MAX_STEPS

    def __post_init__(self):
        Physics([1.0], [1.0], pole_length_mode=self.pole_length_mode)
        check_choice("rl_actions", self.rl_actions, ACTIONS)
        object.__setattr__(self, "max_steps", check_int("max_steps", self.max_steps))

    def record(self) -> dict:
        return asdict(self)

    def options(self, env: Environment) -> dict:
        """The environment options this protocol sets: CartPole's pole mode, none elsewhere."""
        return {k: v for k, v in dict(pole_length_mode=self.pole_length_mode).items()
                if k in env.options}

    @classmethod
    def of(cls, env: str | Environment | None) -> "Protocol":
        """Today's protocol for an environment: its own horizon as the TimeLimit."""
        return cls(max_steps=environment(env).horizon)

    def actions(self, label: str) -> str:
        """The actions of an agent labelled ``label`` (its method, for RL-All)."""
        from sigqd_utils.methods.baselines import SAMPLING
        return self.rl_actions if label in SAMPLING else "deterministic"


def evaluate(mlp: MLP, params, grid: Grid, rollouts: int = 10, seed: int = 0,
             episode: str = "terminate", batch: int | None = None,
             progress: bool = False, desc: str = "return grids",
             protocol: Protocol | None = None, actions: str = "deterministic") -> np.ndarray:
    """Mean return of every agent on every cell of ``grid`` (their return grids).

    Every agent meets the same seeded starts, so ``batch`` only sets how often the progress
    bar moves.

    Args:
        mlp: the agents' network (one activation for all).
        params: (P, mlp.n_params) parameters, one row per agent.
        grid: the challenge's cells.
        rollouts: episodes per agent and cell.
        seed: the seed of the episodes' starts.
        episode: "terminate" or "fixed_horizon".
        batch: agents per engine call (default all).
        progress: show a progress bar named ``desc``.
        desc: the progress bar's name.
        protocol: the physics' pole attributes and the horizon (default ``Protocol.of`` the
            grid's environment).
        actions: "deterministic" (argmax) or "sampled" (softmax, seeded per episode).

    Returns:
        (P, *grid.shape) float64 mean returns.
    """
    check_episode(episode)
    check_actions(actions)
    protocol, physics = _grid_physics(grid, protocol)
    params = np.asarray(params)
    if params.ndim == 2 and params.shape[0] == 0:
        raise ValueError("the population is empty: return grids need at least one agent")
    params = mlp.check_params(params)
    n = params.shape[0]
    step = n if batch is None else max(1, int(batch))
    grids = np.empty((n, len(physics)))
    with progress_bar(total=n, desc=desc, unit="agent", disable=not progress) as bar:
        for lo in range(0, n, step):
            out = rollout(mlp, params[lo:lo + step], physics, rollouts=rollouts, seed=seed,
                          episode=episode, max_steps=protocol.max_steps, actions=actions)
            grids[lo:lo + step] = out.returns.mean(axis=2)
            bar.update(out.returns.shape[0])
    return grids.reshape(n, *grid.shape)


CARTPOLE_RANGES = {"gravity_range": (0.0, 100.0), "pole_length_range": (0.0, 10.0)}  # paper's


def challenge_grid(shape=(20, 20), env: str | Environment | None = None,
                   gravity_range=CARTPOLE_RANGES["gravity_range"],
                   pole_length_range=CARTPOLE_RANGES["pole_length_range"]) -> Grid:
    """Step 05's grid: CartPole's over the ranges the paper's names give (its defaults);
    any other environment's over its own axes' ranges (``envs``), so CartPole's ranges
    other than their defaults are an error there, not ignored."""
    env = environment(env)
    if env.id != DEFAULT:
        given = {"gravity_range": gravity_range, "pole_length_range": pole_length_range}
        changed = [k for k, v in given.items()
                   if tuple(map(float, v)) != CARTPOLE_RANGES[k]]
        if changed:
            raise ValueError(f"{', '.join(changed)} set CartPole's axes; {env.id}'s grid "
                             f"has its own axes and ranges ({', '.join(env.axis_names)}, "
                             f"sigqd_utils.envs): leave them out")
        return Grid(shape=shape, env=env)
    return Grid(gravity=gravity_range, pole_length=pole_length_range, shape=shape)


def evaluate_population(pop: Population, grid: Grid, rollouts: int = 10, seed: int = 0,
                        episode: str = "terminate", progress: bool = False,
                        protocol: Protocol | None = None) -> np.ndarray:
    """``evaluate`` of a Population that may mix activations and ways of acting.

    One engine call per activation and actions group (RL-All's ARS agents use ReLU and act
    greedily; the protocol says whether PPO, A2C and TRPO sample).

    Args:
        pop: the agents, in the environment they were made for (``pop.env``).
        grid: the challenge's cells (its environment must be the population's).
        rollouts: episodes per agent and cell.
        seed: the seed of the episodes' starts, shared by every agent.
        episode: "terminate" (gymnasium's episodes) or "fixed_horizon".
        progress: show a progress bar.
        protocol: the rollouts' switches (default: ``Protocol.of`` the grid's environment).

    Returns:
        (P, *grid.shape) float64: each agent's mean return in every cell.
    """
    grids = np.empty((len(pop), *grid.shape))
    protocol = protocol or Protocol.of(grid.env)
    for mlp, idx, act in _engine_groups(pop, protocol):
        grids[idx] = evaluate(mlp, pop.params[idx], grid, rollouts, seed, episode,
                            batch=16 if progress else None, progress=progress,
                            desc=f"{pop.meta.get('kind', 'return grids')} ({mlp.activation})",
                            protocol=protocol, actions=act)
    return grids


def joint_return_grid(pop: Population, grid: Grid, rollouts: int = 10, seed: int = 0,
                      episode: str = "terminate", protocol: Protocol | None = None) -> np.ndarray:
    """The population's joint return grid, (*grid.shape) float64: every cell's best mean
    return over its agents, bit for bit ``evaluate_population(...).max(axis=0)`` (arguments
    as there), without the rollouts of agents that can no longer be a cell's best
    (``core.rollout.best_returns``): for callers that keep only the joint."""
    check_episode(episode)
    protocol, physics = _grid_physics(grid, protocol)
    best = [best_returns(mlp, pop.params[idx], physics, rollouts, seed, episode,
                         protocol.max_steps, act)
            for mlp, idx, act in _engine_groups(pop, protocol)]
    return np.max(best, axis=0).reshape(grid.shape)


def _grid_physics(grid: Grid, protocol: Protocol | None) -> tuple[Protocol, Physics]:
    """The protocol (default ``Protocol.of`` the grid's environment) and the grid's cells
    under it, or one clear error where ``grid`` is not a Grid."""
    if not isinstance(grid, Grid):
        raise ValueError(f"grid must be a sigqd_utils.Grid, got {type(grid).__name__}")
    protocol = protocol or Protocol.of(grid.env)
    return protocol, grid.physics(**protocol.options(grid.env))


def _engine_groups(pop: Population, protocol: Protocol):
    """One engine call's agents at a time: (MLP, their indices, their actions) per activation
    and way of acting (RL-All's ARS agents use ReLU and act greedily; the protocol says
    whether PPO, A2C and TRPO sample)."""
    if len(pop) == 0:
        raise ValueError("the population is empty: return grids need at least one agent")
    actions = np.array([protocol.actions(label) for label in pop.labels])
    for mlp, group in pop.groups():
        for act in sorted(set(actions[group].tolist())):
            yield mlp, group[actions[group] == act], act


@dataclass(frozen=True)
class ReturnGridSettings:
    """What a set of return grids is made with: the grid, rollouts per cell, the
    starts' seed, the episode mode and the protocol. ``record`` is what a return grids' JSON
    holds (with the extra keys a caller adds); ``made`` is the one check of "were the
    return grids at this path made with these settings"."""

    grid: Grid
    rollouts: int = 10
    seed: int = 0
    episode: str = "terminate"
    protocol: Protocol = Protocol()

    @classmethod
    def of(cls, record: dict, grid: Grid) -> "ReturnGridSettings":
        """The settings a return grids' JSON records (missing keys: the defaults)."""
        return cls(grid, int(record.get("rollouts", 10)), int(record.get("seed", 0)),
                   record.get("episode", "terminate"), Protocol(**record.get("protocol", {})))

    def record(self, **extra) -> dict:
        return plain(dict(seed=self.seed, episode=self.episode, rollouts=self.rollouts,
                          protocol=self.protocol.record(), grid=self.grid.record(), **extra))

    def made(self, path, **extra) -> bool:
        """Whether the return grids at ``path`` (.npz, and its .json written last) were made with
        these settings and ``extra`` (each a key of the JSON)."""
        path = Path(path)
        saved = read_json(path.with_suffix(".json"))
        return (saved is not None and path.with_suffix(".npz").exists()
                and all(saved.get(k) == v for k, v in self.record(**extra).items()))


def evaluate_and_save(populations: dict, grid: Grid, out_path, rollouts: int = 10,
                     seed: int = 0, episode: str = "terminate", progress: bool = True,
                     reuse: bool = False, protocol: Protocol | None = None) -> dict:
    """Return grids of every population ({key: Population}) -> {key: (P, n_g, n_l)}, saved at
    ``out_path`` (.npz/.json, the protocol in its metadata) with the seconds per population
    in its run record. ``reuse``: load the saved return grids if made with these settings."""
    out_path = Path(out_path)
    settings = ReturnGridSettings(grid, rollouts, seed, episode, protocol or Protocol.of(grid.env))
    if reuse and settings.made(out_path, populations=sorted(populations)):
        return load_return_grids(out_path)[0]
    return_grids, seconds = {}, {}
    for key, pop in populations.items():
        t0 = time.perf_counter()
        return_grids[key] = evaluate_population(pop, grid, rollouts=rollouts, seed=seed,
                                        episode=episode, progress=progress,
                                        protocol=settings.protocol)
        seconds[key] = time.perf_counter() - t0
    save_return_grids(out_path, return_grids, grid, settings.record())
    record_run(out_path.parent, out_path.name, seconds=seconds)
    return return_grids


def contributing(grids: np.ndarray) -> np.ndarray:
    """Indices of a smallest-by-greedy set of agents whose cell-wise max is the joint return grid.

    Repeatedly takes the agent attaining the joint maximum in most uncovered
    cells (the lowest index on ties) until every cell is covered.
    """
    flat = grids.reshape(grids.shape[0], -1)
    best = flat == flat.max(axis=0)
    uncovered = np.ones(flat.shape[1], dtype=bool)
    chosen = []
    while uncovered.any():
        gains = (best & uncovered).sum(axis=1)
        agent = int(np.argmax(gains))
        chosen.append(agent)
        uncovered &= ~best[agent]
    return np.array(chosen, dtype=np.int64)


def robustness_scores(grids, env: str | Environment | None = None) -> np.ndarray:
    """grids (P, n_g, n_l) -> (P,) each profile's robustness score: its sum over cells of the
    returns above the environment's worst (CartPole's 0: the plain sum)."""
    grids = np.asarray(grids, dtype=np.float64)
    worst = environment(env).return_bounds[0]
    return (grids - worst).reshape(len(grids), -1).sum(axis=1)


def summarize(grids, env: str | Environment | None = None) -> dict:
    """Table 1's numbers of one population from its return grids.

    The robustness score is the joint return grid's sum of returns above the environment's
    worst return (``Environment.return_bounds``; CartPole's is 0: the paper's plain sum),
    so that it is positive and its ratios say "how much more" where returns are negative
    (``analysis.generalise`` normalises it to [0, 1] across environments).

    Args:
        grids: (P, n_0, n_1) mean returns, one return grid per agent.
        env: their environment (None: CartPole-v1).

    Returns:
        dict: ``joint`` (n_0, n_1) the cell-wise best, ``robustness_score`` (float),
        ``average_reward`` (the joint return grid's mean), ``contributing`` (the agents best
        in some cell, indices).
    """
    grids = np.asarray(grids, dtype=np.float64)
    if grids.ndim != 3 or grids.shape[0] == 0 or grids.shape[1] * grids.shape[2] == 0:
        raise ValueError(f"grids must have shape (P >= 1, n_g >= 1, n_l >= 1), got {grids.shape}")
    joint = grids.max(axis=0)
    worst = environment(env).return_bounds[0]
    return {"joint": joint, "robustness_score": float((joint - worst).sum()),
            "average_reward": float(joint.mean()), "contributing": contributing(grids)}


def save_return_grids(path, return_grids: dict, grid: Grid, meta: dict) -> None:
    """``path``.npz ({name: (P, n_g, n_l)} plus the grid) and ``path``.json (meta), atomically."""
    path = Path(path)
    write_npz(path.with_suffix(".npz"), **return_grids, **grid.arrays())
    write_json(path.with_suffix(".json"), dict(meta, populations=sorted(return_grids),
                                               grid=grid.record()))


def load_return_grids(path) -> tuple[dict, Grid]:
    """Read return grids written by ``save_return_grids``; never runs code from the file.

    Args:
        path: the .npz (its suffix may be left off).

    Returns:
        ({name: (P, n_0, n_1) mean returns}, the Grid they are on).
    """
    path = Path(path).with_suffix(".npz")
    if not path.exists():
        raise ValueError(f"return grids {path} are missing: run 05_robustness first")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    grid = Grid.from_arrays(arrays)
    return_grids = {k: v for k, v in arrays.items() if not k.startswith("grid_")}
    return return_grids, grid

