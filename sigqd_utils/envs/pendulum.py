"""Pendulum-v1, bit for bit as gymnasium's ``classic_control/pendulum.py`` (``PENDULUM``,
an ``envs.base.Environment``): the first environment with a continuous action.

The state (θ, θ̇) is float64; the agent sees (cos θ, sin θ, θ̇) in float32 and gives a
float32 torque in [-2, 2]. The agents' MLP has one output y; its torque is SB3's for a
squashed actor (SAC, TD3, TQC): ``low + 0.5 * (tanh(y) + 1) * (high - low)`` in float32.
numpy 2 keeps a Python float times a float32 in float32 (NEP 50), so gymnasium computes
``3.0 / (m * l**2) * u`` and ``0.001 * u**2`` in float32 and the rest in float64, with
``**2`` as libm's ``pow`` (``powf`` for the float32 one): the kernel does the same, with
``engine.libm.square`` (pow's answer bit for bit) and libm's ``powf`` through its alias
``powf32`` (a name LLVM does not rewrite).
That holds for cells whose ``g``, ``m``, ``l`` are Python floats, as ``Environment.oracle``
sets them (a numpy float64 attribute would make those products float64).

The robustness challenge varies the pendulum's mass ``m`` and length ``l``; the step's
cost, -reward, is kept in the kernel's work array for ``reward``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types

from sigqd_utils.engine.episode import JIT, best_in_cell, run_episode
from sigqd_utils.engine.libm import square
from sigqd_utils.envs.base import Axis, Descriptor, Environment, reset_uniform

MAX_SPEED = 8.0
MAX_TORQUE = 2.0
DT = 0.05
GRAVITY = 10.0
MASS = 1.0
LENGTH = 1.0
MAX_STEPS = 200  # Pendulum-v1's TimeLimit
INIT_HIGH = (math.pi, 1.0)  # reset: uniform on [-π, π) x [-1, 1)
PI = math.pi
WORST_COST = PI ** 2 + 0.1 * MAX_SPEED ** 2 + 0.001 * MAX_TORQUE ** 2  # per step

ATTRIBUTES = ("g", "m", "l")  # set on env.unwrapped, in the kernel's order
STATE_LABELS = ("θ", "θ̇")
STATE_DIM = len(STATE_LABELS)
N_ACTIONS = 1  # the MLP's outputs
OBS_DIM = 3
COST = STATE_DIM  # work[COST]: the last step's cost
WORK_DIM = STATE_DIM + 1

_powf = types.ExternalFunction("powf32", types.float32(types.float32, types.float32))
F32 = np.float32


@numba.njit(inline="always", **JIT)
def torque(y, n_out, sampled, stream, t):
    """SB3's squashed actor: the float32 torque low + 0.5 * (tanh(y0) + 1) * (high - low)."""
    scaled = F32(math.tanh(y[0]))
    low, high = F32(-MAX_TORQUE), F32(MAX_TORQUE)
    return low + F32(0.5) * (scaled + F32(1.0)) * (high - low)


@numba.njit(inline="always", **JIT)
def step(state, u, cell):
    """gymnasium's ``step`` on the float64 state, in place, with the float32 torque u;
    the cost goes to state[COST]. Never terminates."""
    th, thdot = state[0], state[1]
    g, m, length = cell[0], cell[1], cell[2]
    u = min(max(u, F32(-MAX_TORQUE)), F32(MAX_TORQUE))
    normalized = ((th + PI) % (2 * PI)) - PI
    state[COST] = square(normalized) + 0.1 * square(thdot) + np.float64(
        F32(0.001) * _powf(u, F32(2.0)))
    torque_term = np.float64(F32(3.0 / (m * square(length))) * u)
    newthdot = thdot + (3 * g / (2 * length) * math.sin(th) + torque_term) * DT
    newthdot = min(max(newthdot, -MAX_SPEED), MAX_SPEED)
    state[0] = th + newthdot * DT
    state[1] = newthdot
    return False


@numba.njit(inline="always", **JIT)
def observe(state, obs):
    """(cos θ, sin θ, θ̇) as float32 (held as float64)."""
    obs[0] = np.float64(np.float32(math.cos(state[0])))
    obs[1] = np.float64(np.float32(math.sin(state[0])))
    obs[2] = np.float64(np.float32(state[1]))


@numba.njit(inline="always", **JIT)
def reward(state, terminated, done_before):
    """-cost of the step just taken."""
    return -state[COST]


@numba.njit(parallel=True, **JIT)
def kernel(agents, episodes, rules, out):
    """Every episode of the batch (``engine.episode.run_episode``), in parallel."""
    for k in numba.prange(out.returns.size):
        run_episode(step, observe, reward, torque,
                    STATE_DIM, OBS_DIM, N_ACTIONS, WORK_DIM, k, agents, episodes, rules, out)


@numba.njit(parallel=True, **JIT)
def best_kernel(agents, episodes, rules, out, kept, order, most):
    """The episodes a joint return grid needs (``engine.episode.best_in_cell``), the cells
    in ``order``, in parallel."""
    for i in numba.prange(order.shape[0]):
        best_in_cell(step, observe, reward, torque, STATE_DIM, OBS_DIM, N_ACTIONS, WORK_DIM,
                     order[i], most, agents, episodes, rules, out, kept)


def initial_states(seeds: np.ndarray) -> np.ndarray:
    """The states gymnasium's ``reset(seed=s)`` produces, (...) -> (..., 2) float64."""
    high = np.array(INIT_HIGH)
    return reset_uniform(seeds, -high, high)


def cell_attributes(values: dict, options: dict) -> dict:
    """Mass and length per cell -> gymnasium's attributes (ATTRIBUTES; g stays 10)."""
    return dict(g=np.full_like(values["mass"], GRAVITY), m=values["mass"], l=values["length"])


def sketch(state, values: dict) -> list[tuple[list[float], list[float]]]:
    """The rod from the pivot (θ = 0 upright), of the cell's length, in m."""
    length, th = float(values["length"]), float(state[0])
    return [([0.0, length * math.sin(th)], [0.0, length * math.cos(th)])]


def path(states: np.ndarray) -> np.ndarray:
    """CVT-Sig's path: the observation (cos θ, sin θ, θ̇) in float64, θ̇ divided by its
    bound 8 so every channel lies in [-1, 1]: (..., N, 2) -> (..., N, 3)."""
    theta, speed = np.moveaxis(states, -1, 0)
    return np.stack([np.cos(theta), np.sin(theta), speed / MAX_SPEED], axis=-1)


PENDULUM = Environment(
    id="Pendulum-v1", obs_dim=OBS_DIM, n_actions=N_ACTIONS, state_labels=STATE_LABELS,
    state_units=("rad", "rad/s"), dt=DT,
    horizon=MAX_STEPS, return_bounds=(-MAX_STEPS * WORST_COST, 0), solved_return=-200.0,
    axes=(Axis("mass", "mass m (kg)", "m", MASS, (0.0, 4.0), strict=True),
          Axis("length", "length l (m)", "l", LENGTH, (0.0, 4.0), strict=True)),
    attributes=ATTRIBUTES,
    descriptor=Descriptor(indices=(0, 1), ranges=((-PI, PI), (-MAX_SPEED, MAX_SPEED)),
                          labels=("θ_T", "θ̇_T"), wrapped=(True, False)),
    probe_scale=(1.0, 1.0, MAX_SPEED), kernel=kernel, initial_states=initial_states,
    cell_attributes=cell_attributes, sketch=sketch, view=((-2.0, 2.0), ()),
    work_dim=WORK_DIM, continuous=True, path=path,
    path_labels=("cos θ", "sin θ", "θ̇/8"),
    best_kernel=best_kernel, most_reward=0.0)
