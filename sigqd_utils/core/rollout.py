"""Batched rollouts: P agents x E physics cells x R episodes in one numba call.

Every episode is the environment's own (``envs``; CartPole-v1 by default) driven by
an agent of ``engine.policy.MLP``, stepped by the environment's exact kernel
(``engine.episode``). Episodes run in parallel on all cores; an episode that
terminates early costs nothing more.

``episode="terminate"`` stops at termination or after the horizon (500 steps for
CartPole-v1). ``episode="fixed_horizon"`` always steps that often, with the
rewards gymnasium gives when ``terminated`` is ignored (CartPole: 1 for each step
whose state is in bounds and for the first out-of-bounds step, 0 for later ones).

Episode (e, r) starts from ``env.initial_states(seeds[e, r])`` with
``seeds = envs.base.episode_seeds(seed, (E, R))``, the state gymnasium's
``reset(seed=seeds[e, r])`` gives; all agents share them, so an agent's
returns do not depend on which population it is evaluated with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sigqd_utils.engine.episode import Agents, Episodes, Outputs, Rules
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import Environment, environment
from sigqd_utils.envs.base import episode_seeds
from sigqd_utils.plumbing.checks import check_choice, check_int

EPISODES = ("terminate", "fixed_horizon")
ACTIONS = ("deterministic", "sampled")


class Physics:
    """E cells of an environment: the value of each challenge axis per cell and its options;
    read them back as attributes (``physics.gravity``).

    Args:
        *args: axis values, then options, in order (CartPole: gravity, pole length).
        env: the environment (None: CartPole-v1).
        **kwargs: the same by name (CartPole: ``gravity`` (E,) in m/s^2, ``pole_length``
            (E,) in m, ``pole_length_mode`` one of ``cartpole.POLE_LENGTH_MODES``).
    """

    def __init__(self, *args, env: str | Environment | None = None, **kwargs):
        self.env = environment(env)
        names = (*self.env.axis_names, *self.env.options)
        if len(args) > len(names):
            raise ValueError(f"Physics of {self.env.id} takes at most {len(names)} values "
                             f"({', '.join(names)}), got {len(args)}")
        for name, value in zip(names, args):
            if name in kwargs:
                raise ValueError(f"Physics got {name} twice")
            kwargs[name] = value
        self.options = self.env.check_options(
            **{k: v for k, v in kwargs.items() if k not in self.env.axis_names})
        self.values = self.env.check_values(
            {k: v for k, v in kwargs.items() if k in self.env.axis_names})

    def __getattr__(self, name):
        for where in ("values", "options"):
            found = self.__dict__.get(where, {})
            if name in found:
                return found[name]
        raise AttributeError(f"Physics has no attribute {name!r}")

    def attributes(self) -> dict:
        """gymnasium's attributes per cell, each (E,): what a user sets on ``env.unwrapped``."""
        return self.env.cell_attributes(self.values, self.options)

    def cells(self) -> np.ndarray:
        """The kernel's cells (E, len(env.attributes)) float64: the attributes' values in
        the kernel's order (computed once)."""
        if "_cells" not in self.__dict__:
            attrs = self.attributes()
            self.__dict__["_cells"] = np.ascontiguousarray(
                np.stack([attrs[a] for a in self.env.attributes], axis=1))
        return self.__dict__["_cells"]

    @classmethod
    def default(cls, env: str | Environment | None = None) -> "Physics":
        """The environment as gymnasium makes it (CartPole-v1: g = 9.8, pole 1.0 m), one cell
        (made once per environment: training calls it every generation)."""
        env = environment(env)
        if env.id not in _DEFAULTS:
            _DEFAULTS[env.id] = cls(env=env, **{a.name: [a.default] for a in env.axes})
        return _DEFAULTS[env.id]

    def __len__(self) -> int:
        return next(iter(self.values.values())).size

    def __repr__(self) -> str:
        return (f"Physics({self.env.id}, {len(self)} cells, "
                f"{', '.join(f'{k}={v}' for k, v in self.options.items())})")


_DEFAULTS: dict[str, Physics] = {}


@dataclass(frozen=True)
class Rollouts:
    """What ``rollout`` returns.

    Attributes:
        returns: (P, E, R) float64 episode returns.
        lengths: (P, E, R) int steps per episode.
        paths: (P, E, R, T + 1, S) float64 states padded with each episode's last, or None.
        seeds: the episodes' reset seeds (E, R) uint64, or None when starts were given.
        initial_states: the starts, (P, E, R, S) or (E, R, S) float64.
    """

    returns: np.ndarray
    lengths: np.ndarray
    paths: np.ndarray | None
    seeds: np.ndarray | None  # (E, R) gymnasium reset seeds, None if states were given
    initial_states: np.ndarray  # (1 or P, E, R, S)


def check_episode(episode: str) -> str:
    return check_choice("episode", episode, EPISODES)


def action_streams(seed: int, shape: tuple[int, ...]) -> np.ndarray:
    """One uint64 stream seed per episode for sampled actions: a SeedSequence child of
    the run's ``seed`` (spawn key 1), independent of the episodes' reset seeds."""
    seed = check_int("seed", seed, minimum=0)
    n = int(np.prod(shape, dtype=np.int64))
    return np.random.SeedSequence(seed, spawn_key=(1,)).generate_state(
        n, dtype=np.uint64).reshape(shape)


def check_actions(actions: str) -> str:
    return check_choice("actions", actions, ACTIONS)


def starting_states(env, initial_states, seed: int, shape: tuple) -> tuple:
    """The episodes' starts for ``shape`` (P agents, E cells, R rollouts) -> (the reset
    seeds (E, R) or None, the float64 states (1 or P, E, R, S)): gymnasium's seeded states,
    or ``initial_states`` (P, E, R, S) or (E, R, S) checked (one ValueError)."""
    n_agents, n_cells, rollouts = shape
    if initial_states is None:
        seeds = episode_seeds(seed, (n_cells, rollouts))
        return seeds, env.initial_states(seeds)[None]
    init = np.asarray(initial_states, dtype=np.float64)
    if init.ndim == 3:
        init = init[None]
    s = env.state_dim
    if init.ndim != 4 or init.shape[0] not in (1, n_agents) or init.shape[1:] != (
            n_cells, rollouts, s):
        raise ValueError(
            f"initial_states must have shape (P={n_agents}, E={n_cells}, R={rollouts}, {s}) "
            f"or (E, R, {s}), got {np.shape(initial_states)}")
    if not np.isfinite(init).all():
        raise ValueError("initial_states contain NaN or infinite values")
    return None, init


def rollout(mlp: MLP, params, physics: Physics | None = None, rollouts: int = 10, seed: int = 0,
            keep_paths: bool = False, episode: str = "terminate",
            initial_states=None, max_steps: int | None = None,
            actions: str = "deterministic") -> Rollouts:
    """Roll out every agent on every physics cell ``rollouts`` times, bit for bit gymnasium.

    Args:
        mlp: the agents' network.
        params: (P, mlp.n_params) parameters.
        physics: E cells of an environment (default: CartPole-v1 as gymnasium makes it).
        rollouts: R episodes per agent and cell.
        seed: the seed of the episodes' starts (gymnasium's ``reset(seed=...)`` states).
        keep_paths: also return every state.
        episode: "terminate" (gymnasium's episodes) or "fixed_horizon".
        initial_states: (P, E, R, S) or (E, R, S) float64 starts instead of the seeded ones.
        max_steps: the TimeLimit (default the environment's horizon, CartPole-v1's 500).
        actions: "deterministic" (argmax) or "sampled": each action drawn from the softmax
            of the outputs (SB3's ``predict(deterministic=False)`` for PPO, A2C, TRPO), from
            a stream seeded per episode by ``action_streams(seed, (E, R))``.

    Returns:
        Rollouts: returns and lengths (P, E, R); with ``keep_paths`` the float64 states
        s_0..s_T padded with s_T to (P, E, R, max_steps + 1, S).
    """
    env, batch, init, seeds = _batch(mlp, params, physics, rollouts, seed, keep_paths, episode,
                                     initial_states, max_steps, actions)
    env.kernel(*batch)
    returns, lengths, paths = batch[3]
    return Rollouts(returns=returns, lengths=lengths, paths=paths if keep_paths else None,
                    seeds=seeds, initial_states=init)


def best_returns(mlp: MLP, params, physics: Physics | None = None, rollouts: int = 10,
                 seed: int = 0, episode: str = "terminate", max_steps: int | None = None,
                 actions: str = "deterministic") -> np.ndarray:
    """Every cell's best mean return over the agents, (E,) float64: bit for bit
    ``rollout(...).returns.mean(axis=2).max(axis=0)`` (arguments as ``rollout``'s), without
    the rollouts of agents that can no longer be a cell's best where the environment bounds
    a step's reward (``Environment.most_reward``; ``engine.episode.best_in_cell``)."""
    return best_and_kept(mlp, params, physics, rollouts, seed, episode, max_steps, actions)[0]


def best_and_kept(mlp, params, physics=None, rollouts=10, seed=0, episode="terminate",
                  max_steps=None, actions="deterministic") -> tuple[np.ndarray, np.ndarray]:
    """``best_returns`` and which agents ran all their rollouts in each cell, (P, E) bool
    (every one where the environment has no ``best_kernel``)."""
    env, batch, _, _ = _batch(mlp, params, physics, rollouts, seed, False, episode, None,
                                 max_steps, actions)
    out = batch[3]
    if env.best_kernel is None or env.most_reward is None:
        env.kernel(*batch)
        kept = np.ones(out.returns.shape[:2], dtype=np.bool_)
    else:
        kept = np.zeros(out.returns.shape[:2], dtype=np.bool_)
        # the cells in a fixed shuffled order, so that each thread gets easy and hard ones
        order = np.random.default_rng(0).permutation(out.returns.shape[1])
        env.best_kernel(*batch, kept, order, float(env.most_reward))
    means = np.where(kept, out.returns.mean(axis=2), -np.inf)
    return means.max(axis=0), kept


def _batch(mlp, params, physics, rollouts, seed, keep_paths, episode, initial_states,
           max_steps, actions):
    """``rollout``'s checks and its kernel's arguments -> (env, (Agents, Episodes, Rules,
    Outputs), starting states, their seeds)."""
    if not isinstance(mlp, MLP):
        raise ValueError(f"mlp must be a sigqd_utils.MLP, got {type(mlp).__name__}")
    params = mlp.check_params(params)
    physics = Physics.default() if physics is None else physics
    if not isinstance(physics, Physics):
        raise ValueError(f"physics must be a Physics, got {type(physics).__name__}")
    env = physics.env
    if mlp.sizes[0] != env.obs_dim or mlp.sizes[-1] != env.n_actions:
        raise ValueError(f"{env.id} needs an MLP {env.obs_dim} -> ... -> {env.n_actions}, "
                         f"got MLP{mlp.sizes}")
    check_episode(episode)
    check_actions(actions)
    if actions == "sampled" and env.continuous:
        raise ValueError(f"{env.id}'s action is continuous: only deterministic actions")
    check_int("rollouts", rollouts)
    steps = check_int("max_steps", env.horizon if max_steps is None else max_steps)
    n_agents, n_cells = params.shape[0], len(physics)
    seeds, init = starting_states(env, initial_states, seed, (n_agents, n_cells, rollouts))
    starts = np.ascontiguousarray(env.starts(init))
    shape = (n_agents, n_cells, rollouts)
    returns = np.zeros(shape)  # zeros: best_returns reads the rows it skipped
    lengths = np.empty(shape, dtype=np.int64)
    n_state = env.state_dim
    paths = np.empty(shape + (steps + 1, n_state)) if keep_paths else np.empty(
        (1, 1, 1, 1, n_state))
    sampled = actions == "sampled"
    streams = action_streams(seed, (n_cells, rollouts)) if sampled else np.zeros(
        (1, 1), dtype=np.uint64)
    batch = (Agents(params, np.array(mlp.sizes, dtype=np.int64), mlp.activation == "relu"),
             Episodes(physics.cells(), starts, streams),
             Rules(episode == "fixed_horizon", steps, keep_paths, sampled),
             Outputs(returns, lengths, paths))
    return env, batch, init, seeds
