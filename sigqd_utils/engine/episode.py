"""One episode of one agent, the loop every environment's kernel runs (hand-written:
no library steps an MLP agent through a gymnasium environment inside numba, per
episode and in parallel, bit for bit as gymnasium).

An environment's kernel (``envs/<env>.py``) is a ``numba.prange`` over the
P x E x R episodes calling ``run_episode`` with its own ``step``, ``observe``,
``reward`` and ``act`` (see ``envs.base``); numba inlines them, so the loop is compiled
once per environment, cached, and does what a hand-written loop would. Episode ``k`` is agent
``k // (E * R)``, cell ``(k // R) % E``, rollout ``k % R``.

``fixed_horizon`` steps ``max_steps`` times whatever happens, adding the rewards
gymnasium gives when ``terminated`` is ignored; otherwise the episode ends at
termination or after ``max_steps`` steps (the TimeLimit). ``sample`` draws each
action from the softmax of the outputs with the episode's uniform stream
(``streams[e, r]``), as SB3's ``predict(deterministic=False)`` does for PPO, A2C and
TRPO; otherwise the action is the argmax (the first maximum; a NaN counts as one):
``discrete_action``, the ``act`` of discrete environments. A continuous environment
brings its own (Pendulum: its torque from the output).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from sigqd_utils.engine.libm import JIT
from sigqd_utils.engine.policy import forward_16x16, forward_into


@numba.njit(inline="always", cache=True)
def uniform(stream, t):
    """A uniform float in [0, 1) for step t of an episode's stream: splitmix64's output
    function on stream + (t + 1) * golden gamma, the top 53 bits."""
    z = stream + np.uint64(t + 1) * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return np.float64(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(inline="always", cache=True, error_model="numpy")
def sample(logits, n_out, best, u):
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


@numba.njit(inline="always", **JIT)
def argmax(y, n_out):
    """np.argmax of y[:n_out]: the first maximum, a NaN counts as the maximum."""
    action = 0
    for j in range(1, n_out):
        if y[j] > y[action] or (np.isnan(y[j]) and not np.isnan(y[action])):
            action = j
    return action


@numba.njit(inline="always", **JIT)
def float32_copy(state, obs, n):
    """obs[:n] = the float32 copy of state[:n] (held as float64): CartPole's and
    MountainCar's observation."""
    for i in range(n):
        obs[i] = np.float64(np.float32(state[i]))


@numba.njit(inline="always", **JIT)
def discrete_action(y, n_out, sampled, stream, t):
    """The action of outputs y[:n_out]: their argmax, or with ``sampled`` a draw from their
    softmax with the episode's ``stream`` at step t."""
    action = argmax(y, n_out)
    if sampled:
        action = sample(y, n_out, action, uniform(stream, t))
    return action


class Agents(NamedTuple):
    """The batch's MLPs: ``params`` (P, n_params) float64 (``policy.MLP``'s layout),
    ``sizes`` (L,) int64 layer widths, ``relu`` (bool: ReLU hidden units, else tanh)."""

    params: np.ndarray
    sizes: np.ndarray
    relu: bool


class Episodes(NamedTuple):
    """Where the episodes start: ``cells`` (E, n_attributes) float64 (a row per cell, the
    environment's attributes), ``init`` (1 or P, E, R, n) float64 (``Environment.starts``:
    shared by every agent, or one per agent), ``streams`` (E, R) uint64 (sampled actions'
    uniform streams; a (1, 1) placeholder otherwise)."""

    cells: np.ndarray
    init: np.ndarray
    streams: np.ndarray


class Rules(NamedTuple):
    """How an episode runs: ``fixed_horizon`` (step ``max_steps`` times whatever happens),
    ``max_steps`` (the TimeLimit), ``keep_paths`` (write the states), ``sampled`` (draw each
    action from the outputs' softmax)."""

    fixed_horizon: bool
    max_steps: int
    keep_paths: bool
    sampled: bool


class Outputs(NamedTuple):
    """What the episodes write: ``returns`` (P, E, R) float64, ``lengths`` (P, E, R) int64,
    ``paths`` (P, E, R, max_steps + 1, n_state) float64 with ``keep_paths`` (else a
    (1, 1, 1, 1, n_state) placeholder)."""

    returns: np.ndarray
    lengths: np.ndarray
    paths: np.ndarray


@numba.njit(inline="always", **JIT)
def run_episode(step, observe, reward, act, n_state, n_obs, n_out_env, n_work, k,
                agents, episodes, rules, out):
    """Episode ``k`` of the batch (``Agents``, ``Episodes``, ``Rules``): writes ``out``'s
    returns[p, e, r], lengths[p, e, r] and, with ``keep_paths``, paths[p, e, r] (the states
    s_0..s_T, padded with s_T). ``n_state`` and ``n_obs``, the sizes of the state and the
    observation, are constants of the environment, so that the compiler knows them (a fifth
    faster with paths), and so is ``n_out_env``, the MLP's outputs (the 16-16 forward pass
    unrolls with both); ``n_work`` >= n_state is the size of the array ``step`` works on (its
    entries past n_state are the environment's scratch, e.g. the step's cost for
    ``reward``)."""
    params, sizes, relu = agents
    cells, init, streams = episodes
    fixed_horizon, max_steps, keep_paths, sampled = rules
    returns, lengths, paths = out
    n_agents, n_cells, n_rollouts = returns.shape
    per_agent = n_cells * n_rollouts
    p = k // per_agent
    e = (k % per_agent) // n_rollouts
    r = k % n_rollouts
    ip = 0 if init.shape[0] == 1 else p  # starts shared by all agents, or one per agent
    width = sizes.max()
    n_out = sizes[-1]
    is_16x16 = sizes.shape[0] == 4 and sizes[0] == n_obs and sizes[1] == 16 and sizes[2] == 16 \
        and sizes[3] == n_out_env
    state = np.zeros(n_work)
    obs = np.empty(n_obs)
    buf_a = np.empty(width)
    buf_b = np.empty(width)
    for i in range(init.shape[3]):  # the state and, past it, the environment's own start
        state[i] = init[ip, e, r, i]
    cell = cells[e]
    agent = params[p]
    if keep_paths:
        for i in range(n_state):
            paths[p, e, r, 0, i] = state[i]
    total = 0.0
    done = False
    t = 0
    while t < max_steps:
        observe(state, obs)
        if is_16x16:
            y = forward_16x16(agent, relu, obs, buf_a, buf_b, n_obs, n_out_env)
        else:
            y = forward_into(agent, sizes, relu, obs, buf_a, buf_b)
        # streams is a (1, 1) placeholder unless sampled: not read then
        action = act(y, n_out, sampled, streams[e, r] if sampled else streams[0, 0], t)
        terminated = step(state, action, cell)
        t += 1
        if keep_paths:
            for i in range(n_state):
                paths[p, e, r, t, i] = state[i]
        total += reward(state, terminated, done)
        done = done or terminated
        if terminated and not fixed_horizon:
            break
    returns[p, e, r] = total
    lengths[p, e, r] = t
    if keep_paths:
        for s in range(t + 1, max_steps + 1):
            for i in range(n_state):
                paths[p, e, r, s, i] = state[i]


@numba.njit(inline="always", **JIT)
def best_in_cell(step, observe, reward, act, n_state, n_obs, n_out_env, n_work, e, most,
                 agents, episodes, rules, out, kept):
    """Cell ``e``'s episodes of the agents that can still be its best (a joint return grid
    needs only the best mean return): every agent's first rollout, then the agents from the
    best first return down, each stopped once the upper bound of its mean, (its returns so
    far + ``most`` reward a step for every step of its rollouts to come) / R, falls below
    the best mean of an agent done (with a 1e-9 relative margin for rounding). ``kept[p, e]``
    says agent p ran all R rollouts; their returns are those ``run_episode`` gives, so their
    mean is bit for bit the full batch's, and an agent stopped cannot be the best (a sum of
    rewards below the bound stays below it; ``most`` is the most one step can earn)."""
    returns = out.returns
    n_agents, n_cells, n_rollouts = returns.shape
    first = np.empty(n_agents)
    order = np.arange(n_agents)
    best, total, horizon = -np.inf, 0.0, rules.max_steps
    ranked = False  # every agent's first rollout done, the agents in order of its return
    i = r = 0  # the next episode: rollout r of agent order[i]
    while i < n_agents:  # one loop, so that run_episode is compiled once
        p = order[i]
        if ranked:
            if r == 0:  # its first return is known
                total, r = returns[p, e, 0], 1
            bound = (total + (n_rollouts - r) * horizon * most) / n_rollouts
            if r == n_rollouts or bound + 1e-9 * (abs(bound) + abs(best)) < best:
                if r == n_rollouts:  # never stopped (a NaN bound never compares below)
                    kept[p, e] = True
                    best = max(best, total / n_rollouts)
                i, r = i + 1, 0
                continue
        run_episode(step, observe, reward, act, n_state, n_obs, n_out_env, n_work,
                    (p * n_cells + e) * n_rollouts + r, agents, episodes, rules, out)
        if ranked:
            total, r = total + returns[p, e, r], r + 1
        else:
            first[p] = -returns[p, e, 0]
            i += 1
            if i == n_agents:
                order, ranked, i = np.argsort(first), True, 0
