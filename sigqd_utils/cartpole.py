"""CartPole-v1 dynamics, bit for bit as gymnasium's ``classic_control/cartpole.py``.

The state (x, x_dot, theta, theta_dot) is float64; the policy sees its float32
copy. Gravity and pole length vary per episode: ``pole_length`` is the full
length (gymnasium's ``length`` is half of it) and ``polemass_length`` follows.
Every expression below keeps gymnasium's order of operations, and the kernel is
compiled with fastmath off, so rounding is identical. ``math.cos``/``math.sin``
of theta are libm's, as gymnasium's; the engine calls them itself and passes
them to ``euler``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .checks import check_choice, check_int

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


@numba.njit(inline="always", fastmath=False, cache=True, error_model="numpy")
def euler(x, x_dot, theta, theta_dot, costheta, sintheta, action, gravity, length,
          polemass_length):
    """One Euler step of gymnasium's CartPole given cos/sin of theta -> the new
    (x, x_dot, theta, theta_dot), all float64; ``length`` is half the pole length,
    ``polemass_length = MASSPOLE * length``. No libm call: lanes of it vectorise."""
    force = FORCE_MAG if action == 1 else -FORCE_MAG
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS
    thetaacc = (gravity * sintheta - costheta * temp) / (
        length * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS))
    xacc = temp - polemass_length * thetaacc * costheta / TOTAL_MASS
    return (x + TAU * x_dot, x_dot + TAU * xacc, theta + TAU * theta_dot,
            theta_dot + TAU * thetaacc)


@numba.njit(inline="always", fastmath=False, cache=True, error_model="numpy")
def out_of_bounds(x, theta):
    """gymnasium's ``terminated``: the cart or the pole beyond its threshold."""
    return (x < -X_THRESHOLD or x > X_THRESHOLD
            or theta < -THETA_THRESHOLD or theta > THETA_THRESHOLD)


def episode_seeds(seed: int, shape: tuple[int, ...]) -> np.ndarray:
    """One gymnasium reset seed per episode, (shape) uint64, from the run's ``seed``."""
    seed = check_int("seed", seed, minimum=0)
    n = int(np.prod(shape, dtype=np.int64))
    return np.random.SeedSequence(int(seed)).generate_state(n, dtype=np.uint64).reshape(shape)


def initial_state(seed: int) -> np.ndarray:
    """The state (4,) float64 that gymnasium's ``env.reset(seed=seed)`` produces."""
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed))))
    return rng.uniform(INIT_LOW, INIT_HIGH, 4)


def initial_states(seeds: np.ndarray) -> np.ndarray:
    """``initial_state`` of every seed: (...) -> (..., 4) float64."""
    seeds = np.asarray(seeds)
    flat = [initial_state(int(s)) for s in seeds.ravel()]
    return np.array(flat, dtype=np.float64).reshape(*seeds.shape, 4)
