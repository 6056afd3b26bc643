"""CartPole-v1, bit for bit as gymnasium's ``classic_control/cartpole.py``: the first
environment (``CARTPOLE``, an ``envs.base.Environment``).

The state (x, x_dot, theta, theta_dot) is float64; the policy sees its float32
copy. The robustness challenge varies gravity and pole length per cell:
``pole_length`` is the full length (gymnasium's ``length`` is half of it) and
``polemass_length`` follows (``pole_attributes``, with the pole-length modes of
issue 11). Every expression below keeps gymnasium's order of operations, and the
kernel is compiled with fastmath off, so rounding is identical. ``math.cos`` and
``math.sin`` of theta are libm's, as gymnasium's; ``step`` calls them and passes them
to ``euler``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sigqd_utils.engine.episode import JIT, best_in_cell, discrete_action, float32_copy, run_episode
from sigqd_utils.envs.base import (  # noqa: F401
    Axis,
    Descriptor,
    Environment,
    episode_seeds,
    reset_uniform,
)
from sigqd_utils.plumbing.checks import check_choice

GRAVITY = 9.8
MASSCART = 1.0
MASSPOLE = 0.1
TOTAL_MASS = MASSPOLE + MASSCART
POLE_LENGTH = 1.0  # full length; gymnasium's ``length`` = 0.5
FORCE_MAG = 10.0
TAU = 0.02
THETA_THRESHOLD = 12 * 2 * math.pi / 360
X_THRESHOLD = 2.4
MAX_STEPS = 500  # CartPole-v1's TimeLimit
INIT_LOW, INIT_HIGH = -0.05, 0.05

# How a pole length l (full length, m) becomes gymnasium's attributes, as a user would set
# them on ``env.unwrapped``: ``length`` = l / 2 ("half", gymnasium's meaning of ``length``) or
# l ("full"), with ``polemass_length`` recomputed as masspole * length, or left at its
# default 0.05 ("_stale": what assigning ``env.unwrapped.length`` alone does).
POLE_LENGTH_MODES = ("half", "full", "half_stale", "full_stale")


def pole_attributes(pole_length, mode: str = "half") -> tuple[np.ndarray, np.ndarray]:
    """Full pole lengths (E,) in m -> gymnasium's (length, polemass_length), each (E,),
    under ``mode`` (one of POLE_LENGTH_MODES)."""
    check_choice("pole_length_mode", mode, POLE_LENGTH_MODES)
    pole_length = np.asarray(pole_length, dtype=np.float64)
    length = 0.5 * pole_length if mode.startswith("half") else pole_length.copy()
    if mode.endswith("_stale"):
        return length, np.full_like(length, MASSPOLE * (0.5 * POLE_LENGTH))
    return length, MASSPOLE * length


@numba.njit(inline="always", **JIT)
def euler(x, x_dot, theta, theta_dot, costheta, sintheta, action, gravity, length,
          polemass_length):
    """One Euler step of gymnasium's CartPole given cos/sin of theta -> the new
    (x, x_dot, theta, theta_dot), all float64; ``length`` and ``polemass_length`` are
    gymnasium's attributes (half the pole and MASSPOLE * length by default)."""
    force = FORCE_MAG if action == 1 else -FORCE_MAG
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS
    thetaacc = (gravity * sintheta - costheta * temp) / (
        length * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS))
    xacc = temp - polemass_length * thetaacc * costheta / TOTAL_MASS
    return (x + TAU * x_dot, x_dot + TAU * xacc, theta + TAU * theta_dot,
            theta_dot + TAU * thetaacc)


@numba.njit(inline="always", **JIT)
def out_of_bounds(x, theta):
    """gymnasium's ``terminated``: the cart or the pole beyond its threshold."""
    return (x < -X_THRESHOLD or x > X_THRESHOLD
            or theta < -THETA_THRESHOLD or theta > THETA_THRESHOLD)


# gymnasium's attributes a cell sets on env.unwrapped, in the kernel's order
ATTRIBUTES = ("gravity", "length", "polemass_length")
STATE_LABELS = ("x", "ẋ", "θ", "θ̇")
STATE_DIM = len(STATE_LABELS)
N_ACTIONS = 2  # the MLP's outputs


@numba.njit(inline="always", **JIT)
def step(state, action, cell):
    """gymnasium's ``step`` on the float64 state (4,), in place; cell = ATTRIBUTES'
    values. Returns ``terminated``."""
    x, x_dot, theta, theta_dot = euler(
        state[0], state[1], state[2], state[3], math.cos(state[2]), math.sin(state[2]),
        action, cell[0], cell[1], cell[2])
    state[0], state[1], state[2], state[3] = x, x_dot, theta, theta_dot
    return out_of_bounds(x, theta)


@numba.njit(inline="always", **JIT)
def observe(state, obs):
    """The observation: the state's float32 copy (held as float64)."""
    float32_copy(state, obs, STATE_DIM)


@numba.njit(inline="always", **JIT)
def reward(state, terminated, done_before):
    """1 for every step in bounds and for the first out of bounds, 0 after it (gymnasium's
    ``steps_beyond_terminated``)."""
    return 1.0 if not terminated or not done_before else 0.0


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


def initial_state(seed: int) -> np.ndarray:
    """The state (4,) float64 that gymnasium's ``env.reset(seed=seed)`` produces:
    ``Generator(PCG64(SeedSequence(seed))).uniform(-0.05, 0.05, 4)``."""
    return initial_states(np.asarray([seed]))[0]


def initial_states(seeds: np.ndarray) -> np.ndarray:
    """``initial_state`` of every seed: (...) -> (..., 4) float64."""
    return reset_uniform(seeds, np.full(4, INIT_LOW), np.full(4, INIT_HIGH))


def cell_attributes(values: dict, options: dict) -> dict:
    """Gravity and full pole length per cell -> gymnasium's attributes (ATTRIBUTES)."""
    length, polemass_length = pole_attributes(values["pole_length"], options["pole_length_mode"])
    return dict(gravity=values["gravity"], length=length, polemass_length=polemass_length)


def sketch(state, values: dict) -> list[tuple[list[float], list[float]]]:
    """The cart (a box at x) and the pole (from the cart's top, at angle theta, of the
    cell's full length) as polylines in metres."""
    x, theta, length = float(state[0]), float(state[2]), float(values["pole_length"])
    cart = ([x - 0.25, x + 0.25, x + 0.25, x - 0.25, x - 0.25], [-0.1, -0.1, 0.05, 0.05, -0.1])
    pole = ([x, x + length * math.sin(theta)], [0.05, 0.05 + length * math.cos(theta)])
    return [cart, pole]


CARTPOLE = Environment(
    id="CartPole-v1", obs_dim=4, n_actions=N_ACTIONS, state_labels=STATE_LABELS,
    state_units=("m", "m/s", "rad", "rad/s"), dt=TAU,
    horizon=MAX_STEPS, return_bounds=(0, MAX_STEPS), solved_return=float(MAX_STEPS),
    axes=(Axis("gravity", "gravity g (m/s²)", "g", GRAVITY, (0.0, 100.0)),
          Axis("pole_length", "pole length l (m)", "l", POLE_LENGTH, (0.0, 10.0), strict=True)),
    attributes=ATTRIBUTES,
    descriptor=Descriptor(indices=(0, 2), ranges=((-2 * X_THRESHOLD, 2 * X_THRESHOLD),
                                                  (-0.42, 0.42)), labels=("x_T", "θ_T")),
    probe_scale=(3.0, 3.0, 0.3, 3.0), kernel=kernel, initial_states=initial_states,
    cell_attributes=cell_attributes, sketch=sketch,
    view=((-2 * X_THRESHOLD, 2 * X_THRESHOLD), (-X_THRESHOLD, X_THRESHOLD)),
    options={"pole_length_mode": (POLE_LENGTH_MODES, "half")},
    best_kernel=best_kernel, most_reward=1.0)
