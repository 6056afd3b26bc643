"""Batched rollouts: P agents x E physics cells x R episodes in one numba call.

Every episode is gymnasium's CartPole-v1 (see ``cartpole.py``) driven by an
agent of ``policy.MLP``. Episodes run in parallel on all cores; an episode that
terminates early costs nothing more.

``episode="terminate"`` stops at termination or after 500 steps, as
CartPole-v1. ``episode="fixed_horizon"`` always steps 500 times, with the
rewards gymnasium gives when ``terminated`` is ignored: 1 for each step whose
state is in bounds and for the first out-of-bounds step, 0 for later ones.

Episode (e, r) starts from ``cartpole.initial_state(seeds[e, r])`` with
``seeds = cartpole.episode_seeds(seed, (E, R))``, the state gymnasium's
``reset(seed=seeds[e, r])`` gives; all agents share them, so an agent's
returns do not depend on which population it is evaluated with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from . import cartpole
from .checks import check_choice, check_int
from .policy import MLP, forward_16x16, forward_into

EPISODES = ("terminate", "fixed_horizon")


ACTIONS = ("deterministic", "sampled")


@dataclass(frozen=True)
class Physics:
    """E environment cells: gravity (E,) in m/s^2 and full pole length (E,) in m, made
    gymnasium's attributes by ``pole_length_mode`` (``cartpole.POLE_LENGTH_MODES``)."""

    gravity: np.ndarray
    pole_length: np.ndarray
    pole_length_mode: str = "half"

    def __post_init__(self):
        g = np.atleast_1d(np.asarray(self.gravity, dtype=np.float64))
        length = np.atleast_1d(np.asarray(self.pole_length, dtype=np.float64))
        if g.ndim != 1 or length.shape != g.shape or g.size == 0:
            raise ValueError(
                f"gravity and pole_length must be 1-D arrays of one equal, non-zero size, "
                f"got shapes {g.shape} and {length.shape}")
        if not (np.isfinite(g).all() and (g >= 0).all()):
            raise ValueError("gravity must be finite and >= 0")
        if not (np.isfinite(length).all() and (length > 0).all()):
            raise ValueError("pole_length must be finite and > 0 (it is the full pole length)")
        object.__setattr__(self, "gravity", g)
        object.__setattr__(self, "pole_length", length)
        cartpole.pole_attributes(length[:1], self.pole_length_mode)  # one clear error

    def attributes(self) -> tuple[np.ndarray, np.ndarray]:
        """gymnasium's (length, polemass_length) per cell, each (E,)."""
        return cartpole.pole_attributes(self.pole_length, self.pole_length_mode)

    @classmethod
    def default(cls) -> "Physics":
        """gymnasium's CartPole-v1: g = 9.8, pole length 1.0 (one cell)."""
        return cls(gravity=[cartpole.GRAVITY], pole_length=[cartpole.POLE_LENGTH])

    def __len__(self) -> int:
        return self.gravity.size


@dataclass(frozen=True)
class Rollouts:
    """Results of ``rollout``: returns, lengths (P, E, R); paths (P, E, R, 501, 4)."""

    returns: np.ndarray
    lengths: np.ndarray
    paths: np.ndarray | None
    seeds: np.ndarray | None  # (E, R) gymnasium reset seeds, None if states were given
    initial_states: np.ndarray  # (1 or P, E, R, 4)


@numba.njit(inline="always", cache=True)
def _uniform(stream, t):
    """A uniform float in [0, 1) for step t of an episode's stream: splitmix64's output
    function on stream + (t + 1) * golden gamma, the top 53 bits."""
    z = stream + np.uint64(t + 1) * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return np.float64(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(inline="always", cache=True, error_model="numpy")
def _sample(logits, n_out, best, u):
    """An action drawn from softmax(logits) with the uniform u (the categorical
    distribution of SB3's discrete policies); ``best`` (the argmax) for NaN logits."""
    top = logits[best]
    total = 0.0
    for j in range(n_out):
        total += math.exp(logits[j] - top)
    if not total > 0.0 or np.isnan(total):
        return best
    target = u * total
    acc = 0.0
    for j in range(n_out):
        acc += math.exp(logits[j] - top)
        if target < acc:
            return j
    return n_out - 1


# error_model="numpy": no zero-division check before each division (none can be zero
# here), which would stop the loops over hidden units from vectorising.
@numba.njit(parallel=True, fastmath=False, cache=True, error_model="numpy")
def _rollout_kernel(params, sizes, relu, gravity, gym_length, polemass, init, fixed_horizon,
                    max_steps, keep_paths, sample, sample_seeds, returns, lengths, paths):
    n_agents, n_cells, n_rollouts = returns.shape
    shared_init = init.shape[0] == 1
    width = sizes.max()
    n_out = sizes[-1]
    per_agent = n_cells * n_rollouts
    is_16x16 = sizes.shape[0] == 4 and sizes[0] == 4 and sizes[1] == 16 and sizes[2] == 16 \
        and sizes[3] == 2
    for k in numba.prange(n_agents * per_agent):
        p = k // per_agent
        e = (k % per_agent) // n_rollouts
        r = k % n_rollouts
        ip = 0 if shared_init else p
        state = np.empty(4)
        obs = np.empty(4)
        buf_a = np.empty(width)
        buf_b = np.empty(width)
        for i in range(4):
            state[i] = init[ip, e, r, i]
        length = gym_length[e]  # gymnasium's ``length``: half the pole, or all of it
        polemass_length = polemass[e]
        g = gravity[e]
        agent = params[p]
        if keep_paths:
            for i in range(4):
                paths[p, e, r, 0, i] = state[i]
        total = 0.0
        fallen = False
        t = 0
        while t < max_steps:
            for i in range(4):
                obs[i] = np.float64(np.float32(state[i]))
            if is_16x16:
                y = forward_16x16(agent, relu, obs, buf_a, buf_b)
            else:
                y = forward_into(agent, sizes, relu, obs, buf_a, buf_b)
            action = 0  # np.argmax: first maximum, a NaN counts as the maximum
            for j in range(1, n_out):
                if y[j] > y[action] or (np.isnan(y[j]) and not np.isnan(y[action])):
                    action = j
            if sample:  # sample_seeds is a (1, 1) placeholder otherwise: not read
                action = _sample(y, n_out, action, _uniform(sample_seeds[e, r], t))
            x, x_dot, theta, theta_dot = cartpole.euler(
                state[0], state[1], state[2], state[3], math.cos(state[2]), math.sin(state[2]),
                action, g, length, polemass_length)
            state[0], state[1], state[2], state[3] = x, x_dot, theta, theta_dot
            out_of_bounds = cartpole.out_of_bounds(x, theta)
            t += 1
            if keep_paths:
                for i in range(4):
                    paths[p, e, r, t, i] = state[i]
            if not out_of_bounds:
                total += 1.0
            elif not fallen:
                fallen = True
                total += 1.0
            if out_of_bounds and not fixed_horizon:
                break
        returns[p, e, r] = total
        lengths[p, e, r] = t
        if keep_paths:
            for s in range(t + 1, max_steps + 1):
                for i in range(4):
                    paths[p, e, r, s, i] = state[i]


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


def rollout(mlp: MLP, params, physics: Physics | None = None, rollouts: int = 10, seed: int = 0,
            keep_paths: bool = False, episode: str = "terminate",
            initial_states=None, max_steps: int = cartpole.MAX_STEPS,
            actions: str = "deterministic") -> Rollouts:
    """Roll out every agent on every physics cell ``rollouts`` times.

    params (P, n_params); physics with E cells (default: CartPole-v1);
    initial_states, if given, (P, E, R, 4) or (E, R, 4) float64 replaces the
    seeded ones; ``max_steps`` is the TimeLimit (CartPole-v1's 500).
    ``actions="sampled"`` draws each action from the softmax of the MLP's outputs
    (SB3's ``predict(deterministic=False)`` for PPO, A2C, TRPO), from a stream seeded
    per episode by ``action_streams(seed, (E, R))`` and shared by all agents.
    Returns ``Rollouts`` with returns and lengths (P, E, R) and, with
    ``keep_paths``, the float64 states s_0..s_T padded with s_T to (P, E, R,
    max_steps + 1, 4).
    """
    if not isinstance(mlp, MLP):
        raise ValueError(f"mlp must be a sigqd_utils.policy.MLP, got {type(mlp).__name__}")
    params = mlp.check_params(params)
    physics = Physics.default() if physics is None else physics
    if not isinstance(physics, Physics):
        raise ValueError(f"physics must be a Physics, got {type(physics).__name__}")
    check_episode(episode)
    check_actions(actions)
    check_int("rollouts", rollouts)
    steps = check_int("max_steps", max_steps)
    n_agents, n_cells = params.shape[0], len(physics)
    seeds = None
    if initial_states is None:
        seeds = cartpole.episode_seeds(seed, (n_cells, rollouts))
        init = cartpole.initial_states(seeds)[None]
    else:
        init = np.asarray(initial_states, dtype=np.float64)
        if init.ndim == 3:
            init = init[None]
        if init.ndim != 4 or init.shape[0] not in (1, n_agents) or init.shape[1:] != (
                n_cells, rollouts, 4):
            raise ValueError(
                f"initial_states must have shape (P={n_agents}, E={n_cells}, R={rollouts}, 4) "
                f"or (E, R, 4), got {np.shape(initial_states)}")
        if not np.isfinite(init).all():
            raise ValueError("initial_states contain NaN or infinite values")
    init = np.ascontiguousarray(init)
    shape = (n_agents, n_cells, rollouts)
    returns = np.empty(shape)
    lengths = np.empty(shape, dtype=np.int64)
    paths = np.empty(shape + (steps + 1, 4)) if keep_paths else np.empty((1, 1, 1, 1, 4))
    length, polemass = physics.attributes()
    sampled = actions == "sampled"
    streams = action_streams(seed, (n_cells, rollouts)) if sampled else np.zeros(
        (1, 1), dtype=np.uint64)
    _rollout_kernel(params, np.array(mlp.sizes, dtype=np.int64), mlp.activation == "relu",
                    physics.gravity, length, polemass, init, episode == "fixed_horizon",
                    steps, keep_paths, sampled, streams, returns, lengths, paths)
    return Rollouts(returns=returns, lengths=lengths, paths=paths if keep_paths else None,
                    seeds=seeds, initial_states=init)
