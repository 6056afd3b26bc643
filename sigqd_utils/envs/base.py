"""The environment interface: everything environment-specific, in one object.

An ``Environment`` holds what the rest of the package needs to know of a gymnasium
environment: its sizes and labels, horizon and returns, its exact kernel (a numba
function stepping E x R episodes of P agents), initial states from reset seeds, the
robustness challenge's two axes and how a cell's axis values become attributes set
on ``env.unwrapped``, ME-Last's final-state descriptor, and a sketch of a state for
drawing. One module per environment builds one (``envs/cartpole.py``); ``envs``
lists them by gymnasium id.

The kernel's contract (``engine.episode.run_episode`` runs one episode of it):
a cell is a row of ``cells`` (E, len(attributes)) float64, the attributes'
values in ``attributes`` order; ``act(y, n_out, sampled, stream, t)`` turns the
agent's outputs into gymnasium's action (``episode.discrete_action`` for discrete
actions); ``step(state, action, cell) -> terminated`` updates the float64 state in
place as gymnasium's ``step`` does; ``observe(state, obs)`` writes the observation
the agent sees; ``reward(state, terminated, done_before)`` is gymnasium's reward for
that step (from the state ``step`` left, whose entries past the state's own may hold
what the reward needs, such as Pendulum's cost).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sigqd_utils.engine.resets import uniform_starts
from sigqd_utils.plumbing.checks import check_choice, check_int


def episode_seeds(seed: int, shape: tuple[int, ...]) -> np.ndarray:
    """One gymnasium reset seed per episode, (shape) uint64, from the run's ``seed``."""
    seed = check_int("seed", seed, minimum=0)
    n = int(np.prod(shape, dtype=np.int64))
    return np.random.SeedSequence(int(seed)).generate_state(n, dtype=np.uint64).reshape(shape)


def reset_uniform(seeds, low, high) -> np.ndarray:
    """``Generator(PCG64(SeedSequence(s))).uniform(low, high)`` for every reset seed, the
    draw of gymnasium's classic-control ``reset(seed=s)``: seeds (...) non-negative
    integers, low and high (k,) -> (..., k) float64, bit for bit numpy's (computed by
    ``engine.resets``, without a Generator per seed)."""
    seeds = np.asarray(seeds)
    if seeds.dtype.kind not in "iu" or (seeds.size and seeds.dtype.kind == "i"
                                        and seeds.min() < 0):
        raise ValueError(f"reset seeds must be non-negative integers, got {seeds.dtype} "
                         f"{seeds.ravel()[:3].tolist()}...")
    low, high = (np.atleast_1d(np.asarray(b, dtype=np.float64)) for b in (low, high))
    flat = uniform_starts(np.ascontiguousarray(seeds.astype(np.uint64).ravel()), low, high)
    return flat.reshape(*seeds.shape, len(low))


@dataclass(frozen=True)
class Axis:
    """One axis of the robustness challenge: a physical quantity, its default value
    and the challenge's range over it (cell centres lie inside)."""

    name: str  # the keyword of Physics and Grid ("gravity")
    label: str  # for figures ("gravity g (m/s²)")
    symbol: str  # for short labels ("g")
    default: float
    range: tuple[float, float]
    minimum: float = 0.0  # values below are refused
    strict: bool = False  # whether the minimum itself is refused too


@dataclass(frozen=True)
class Descriptor:
    """ME-Last's final-state descriptor: state indices, their archive bounds, labels, and
    which of them are angles to wrap into [-π, π) first (Pendulum's θ is unbounded)."""

    indices: tuple[int, ...]
    ranges: tuple[tuple[float, float], ...]
    labels: tuple[str, ...]
    wrapped: tuple[bool, ...] = ()  # default: none

    def of(self, states: np.ndarray) -> np.ndarray:
        """States (..., S) -> descriptors (..., len(indices)) float64."""
        out = np.asarray(states, dtype=np.float64)[..., list(self.indices)]
        for i, wrap in enumerate(self.wrapped):
            if wrap:
                out[..., i] = (out[..., i] + np.pi) % (2 * np.pi) - np.pi
        return out


@dataclass(frozen=True)
class Environment:
    """A gymnasium environment as the package runs it (see the module docstring).

    Attributes:
        id: the gymnasium id ("CartPole-v1").
        obs_dim, n_actions: the observation's size; discrete actions (continuous: outputs).
        horizon: the TimeLimit; dt: seconds per step.
        return_bounds: (worst, best) return of one episode; solved_return: solved at or
            above it.
        axes: the challenge's two axes (name, symbol, label, default).
        kernel: the exact batched numba episode kernel ``core.rollout`` calls, as
            ``kernel(Agents, Episodes, Rules, Outputs)`` (``engine.episode``).
        initial_states: reset seeds (...) uint64 -> float64 states (..., state_dim), as
            gymnasium's ``reset(seed=...)``.
    """

    id: str  # gymnasium id, "CartPole-v1"
    obs_dim: int
    n_actions: int  # discrete actions (the agents' MLP has one output per action)
    state_labels: tuple[str, ...]  # the float64 state's entries, for paths and signatures
    state_units: tuple[str, ...]  # their units, for figures
    dt: float  # seconds per step
    horizon: int  # the TimeLimit
    return_bounds: tuple[float, float]  # worst and best return of one episode (colour scales)
    solved_return: float  # an episode with this return (or more) is solved
    axes: tuple[Axis, Axis]
    attributes: tuple[str, ...]  # the env.unwrapped attributes a cell sets, kernel order
    descriptor: Descriptor
    probe_scale: tuple[float, ...]  # spread of random observations that probe a policy
    kernel: Callable  # the batched numba kernel (core.rollout calls it)
    initial_states: Callable  # reset seeds (...) uint64 -> states (..., state_dim)
    cell_attributes: Callable  # (axis values {name: (E,)}, options) -> {attribute: (E,)}
    sketch: Callable  # (state, axis values of one cell) -> [(xs, ys), ...] polylines
    view: tuple  # the sketch's (x range, x positions marked: where an episode ends)
    options: dict = field(default_factory=dict)  # name -> (choices, default)
    continuous: bool = False  # one continuous action (the MLP's n_actions outputs give it)
    work_dim: int | None = None  # the kernel's working array (default: the state's size)
    initial_work: Callable | None = None  # states (..., S) -> kernel starts (..., work_dim)
    # CVT-Sig's path channels from the states (..., N, S) -> (..., N, C) float64, and their
    # labels; default: the state itself (CartPole's, the paper's)
    path: Callable | None = None
    path_labels: tuple[str, ...] | None = None
    # joint return grids without the episodes of agents that cannot be a cell's best:
    # ``best_kernel(Agents, Episodes, Rules, Outputs, kept, order, most_reward)``
    # (``engine.episode.best_in_cell``) and the most reward one step can give (>= 0);
    # None: every episode runs (``core.rollout.best_returns``)
    best_kernel: Callable | None = None
    most_reward: float | None = None

    @property
    def state_dim(self) -> int:
        return len(self.state_labels)

    @property
    def path_channels(self) -> tuple[str, ...]:
        """The labels of the path's channels (before the time channel is added)."""
        return self.path_labels or self.state_labels

    def path_of(self, states: np.ndarray) -> np.ndarray:
        """States (..., N, S) float64 -> the path's channels (..., N, C) float64."""
        return states if self.path is None else np.asarray(self.path(states), dtype=np.float64)

    @property
    def work_size(self) -> int:
        """The size of the kernel's working array: the state and the environment's scratch."""
        return self.work_dim or self.state_dim

    def starts(self, states: np.ndarray) -> np.ndarray:
        """States (..., state_dim) -> the kernel's starts (..., work_size) float64."""
        states = np.asarray(states, dtype=np.float64)
        return states if self.initial_work is None else self.initial_work(states)

    @property
    def axis_names(self) -> tuple[str, str]:
        return tuple(a.name for a in self.axes)

    def axis(self, name: str) -> Axis:
        check_choice(f"{self.id} axis", name, self.axis_names)
        return self.axes[self.axis_names.index(name)]

    def check_options(self, **options) -> dict:
        """The options with their defaults filled in; one error for an unknown name or
        value."""
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise ValueError(f"{self.id} has no option {unknown[0]!r}; its options: "
                             f"{', '.join(self.options) or 'none'}")
        out = {}
        for name, (choices, default) in self.options.items():
            out[name] = check_choice(name, options.get(name, default), choices)
        return out

    def check_values(self, values: dict) -> dict:
        """Each axis's values as a 1-D float64 array, all of one size; one error naming
        the axis otherwise."""
        names = self.axis_names
        missing = [n for n in names if n not in values]
        if missing or set(values) - set(names):
            raise ValueError(f"{self.id} cells need exactly the axes {' and '.join(names)}, "
                             f"got {', '.join(sorted(values)) or 'none'}")
        arrays = {n: np.atleast_1d(np.asarray(values[n], dtype=np.float64)) for n in names}
        shapes = [a.shape for a in arrays.values()]
        if any(len(s) != 1 for s in shapes) or len(set(shapes)) != 1 or shapes[0][0] == 0:
            raise ValueError(f"{' and '.join(names)} must be 1-D arrays of one equal, non-zero "
                             f"size, got shapes {' and '.join(map(str, shapes))}")
        for axis in self.axes:
            a = arrays[axis.name]
            bad = ~np.isfinite(a) | (a <= axis.minimum if axis.strict else a < axis.minimum)
            if bad.any():
                sign = ">" if axis.strict else ">="
                raise ValueError(f"{axis.name} must be finite and {sign} {axis.minimum:g}, "
                                 f"got {a[bad][0]!r}")
        return arrays

    def oracle(self, values: dict, max_steps: int | None = None, **options):
        """gymnasium's environment set up for one cell (each axis a number) as a user
        would: ``gym.make(id)``, then the cell's attributes set on ``env.unwrapped``."""
        import gymnasium as gym
        one = {k: [float(v)] for k, v in values.items()}
        attrs = self.cell_attributes(self.check_values(one), self.check_options(**options))
        env = gym.make(self.id, max_episode_steps=max_steps or self.horizon)
        for name, value in attrs.items():
            setattr(env.unwrapped, name, float(value[0]))
        return env

    def probe_observations(self, n: int, seed: int = 0) -> np.ndarray:
        """(n, obs_dim) float32 observations spread over and beyond the usual ones, to
        compare a policy with its export."""
        scale = np.asarray(self.probe_scale)
        return (np.random.default_rng(seed).uniform(-1, 1, (n, self.obs_dim)) * scale).astype(
            np.float32)
