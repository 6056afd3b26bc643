"""MountainCar-v0, bit for bit as gymnasium's ``classic_control/mountain_car.py``
(``MOUNTAIN_CAR``, an ``envs.base.Environment``).

The state (position, velocity) is float64; the agent sees its float32 copy. Each step
``velocity += (action - 1) * force + cos(3 * position) * (-gravity)`` with ``math.cos``
(libm's, as gymnasium's), then both are clipped and a car at the left wall stops; the
episode terminates at position >= 0.5 (with velocity >= goal_velocity, 0); every step
costs -1. The robustness challenge varies the engine's ``force`` and ``gravity``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sigqd_utils.engine.episode import JIT, best_in_cell, discrete_action, float32_copy, run_episode
from sigqd_utils.envs.base import Axis, Descriptor, Environment, reset_uniform

MIN_POSITION, MAX_POSITION = -1.2, 0.6
MAX_SPEED = 0.07
GOAL_POSITION = 0.5
GOAL_VELOCITY = 0.0
FORCE = 0.001
GRAVITY = 0.0025
MAX_STEPS = 200  # MountainCar-v0's TimeLimit
INIT_LOW, INIT_HIGH = -0.6, -0.4

ATTRIBUTES = ("force", "gravity")  # set on env.unwrapped, in the kernel's order
STATE_LABELS = ("x", "ẋ")
STATE_DIM = len(STATE_LABELS)
N_ACTIONS = 3  # the MLP's outputs


@numba.njit(inline="always", **JIT)
def step(state, action, cell):
    """gymnasium's ``step`` on the float64 state (2,), in place; cell = (force, gravity).
    Returns ``terminated``."""
    position, velocity = state[0], state[1]
    velocity = velocity + ((action - 1) * cell[0] + math.cos(3 * position) * (-cell[1]))
    velocity = min(max(velocity, -MAX_SPEED), MAX_SPEED)  # np.clip of a scalar
    position = position + velocity
    position = min(max(position, MIN_POSITION), MAX_POSITION)
    if position == MIN_POSITION and velocity < 0:
        velocity = 0.0
    state[0], state[1] = position, velocity
    return position >= GOAL_POSITION and velocity >= GOAL_VELOCITY


@numba.njit(inline="always", **JIT)
def observe(state, obs):
    """The observation: the state's float32 copy (held as float64)."""
    float32_copy(state, obs, STATE_DIM)


@numba.njit(inline="always", **JIT)
def reward(state, terminated, done_before):
    """-1 for every step, the goal's included (gymnasium's)."""
    return -1.0


@numba.njit(parallel=True, **JIT)
def kernel(agents, episodes, rules, out):
    """Every episode of the batch (``engine.episode.run_episode``), in parallel."""
    for k in numba.prange(out.returns.size):
        run_episode(step, observe, reward, discrete_action,
                    STATE_DIM, STATE_DIM, N_ACTIONS, STATE_DIM, k, agents, episodes, rules, out)


@numba.njit(parallel=True, **JIT)
def best_kernel(agents, episodes, rules, out, kept, order, most):
    """The episodes a joint return grid needs (``engine.episode.best_in_cell``), the cells
    in ``order``, in parallel."""
    for i in numba.prange(order.shape[0]):
        best_in_cell(step, observe, reward, discrete_action, STATE_DIM, STATE_DIM, N_ACTIONS,
                     STATE_DIM, order[i], most, agents, episodes, rules, out, kept)


def initial_states(seeds: np.ndarray) -> np.ndarray:
    """The states gymnasium's ``reset(seed=s)`` produces: (position uniform on
    [-0.6, -0.4), velocity 0) per seed, (...) -> (..., 2) float64."""
    position = reset_uniform(seeds, INIT_LOW, INIT_HIGH)
    return np.concatenate([position, np.zeros_like(position)], axis=-1)


def cell_attributes(values: dict, options: dict) -> dict:
    """The engine's force and gravity per cell -> gymnasium's attributes (the same names)."""
    return dict(force=values["force"], gravity=values["gravity"])


def height(xs):
    """The track's height at positions xs (gymnasium's ``_height``)."""
    return np.sin(3 * np.asarray(xs)) * 0.45 + 0.55


def sketch(state, values: dict) -> list[tuple[list[float], list[float]]]:
    """The track and the car (a small box on it at the position) as polylines."""
    xs = np.linspace(MIN_POSITION, MAX_POSITION, 60)
    x = float(state[0])
    y = float(height(x))
    car = ([x - 0.05, x + 0.05, x + 0.05, x - 0.05, x - 0.05],
           [y, y, y + 0.06, y + 0.06, y])
    return [(xs.tolist(), height(xs).tolist()), car]


def path(states: np.ndarray) -> np.ndarray:
    """CVT-Sig's path: the observation (x, ẋ) divided by its bounds' largest magnitudes
    (1.2 and 0.07), so both channels lie in [-1, 1]: (..., N, 2) -> (..., N, 2)."""
    return states / np.array([-MIN_POSITION, MAX_SPEED])


MOUNTAIN_CAR = Environment(
    id="MountainCar-v0", obs_dim=2, n_actions=N_ACTIONS, state_labels=STATE_LABELS,
    state_units=("", "per step"), dt=1.0,
    horizon=MAX_STEPS, return_bounds=(-MAX_STEPS, 0), solved_return=-110.0,
    axes=(Axis("force", "engine force", "F", FORCE, (0.0, 0.003)),
          Axis("gravity", "gravity", "g", GRAVITY, (0.0, 0.0075))),
    attributes=ATTRIBUTES,
    descriptor=Descriptor(indices=(0, 1), ranges=((MIN_POSITION, MAX_POSITION),
                                                  (-MAX_SPEED, MAX_SPEED)),
                          labels=("x_T", "ẋ_T")),
    probe_scale=(1.2, 0.07), kernel=kernel, initial_states=initial_states,
    cell_attributes=cell_attributes, sketch=sketch,
    view=((MIN_POSITION, MAX_POSITION), (GOAL_POSITION,)), path=path,
    path_labels=("x/1.2", "ẋ/0.07"),
    best_kernel=best_kernel, most_reward=0.0)
