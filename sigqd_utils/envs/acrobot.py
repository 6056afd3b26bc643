"""Acrobot-v1, bit for bit as gymnasium's ``classic_control/acrobot.py`` (``ACROBOT``, an
``envs.base.Environment``).

The state (θ1, θ2, θ̇1, θ̇2) is float64 after the first step; ``reset`` draws it in
float64 and keeps its float32 copy, so the first observation's cosines and sines are
numpy's *float32* ones (numpy's own SIMD code, which differs from a correctly rounded
cosine in about 1 of 1,000 inputs): ``initial_work`` computes that observation with
numpy and hands it to the kernel with the state. A step is one RK4 step of 0.2 s of
``_dsdt`` ("book" dynamics, no torque noise) over the state and the torque, the
derivatives combined as numpy does element by element, then the angles wrapped to
[-π, π] and the velocities bounded. Every ``x**2`` of gymnasium is numpy's (or
Python's) power, libm's ``pow``, which differs from ``x * x`` in about 1 of 1,000
inputs: the kernel squares with ``engine.libm.square``, pow's answer bit for bit.
float64 ``cos``/``sin`` are libm's in numpy 2.4 (pinned), as numba's.

The robustness challenge scales both links: ``link_length`` sets ``LINK_LENGTH_1`` and
``_2`` and puts the centres of mass (``LINK_COM_POS_1``, ``_2``) at their middles;
``link_mass`` sets ``LINK_MASS_1`` and ``_2``. The moments of inertia stay gymnasium's
1.0 (it does not derive them from mass and length).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sigqd_utils.engine.episode import JIT, best_in_cell, discrete_action, run_episode
from sigqd_utils.engine.libm import square
from sigqd_utils.envs.base import Axis, Descriptor, Environment, reset_uniform

DT = 0.2
LINK_LENGTH = 1.0
LINK_MASS = 1.0
LINK_COM_POS = 0.5
LINK_MOI = 1.0
GRAVITY = 9.8
PI = math.pi  # numpy's pi, the same double
MAX_VEL_1 = 4 * PI
MAX_VEL_2 = 9 * PI
TORQUES = (-1.0, 0.0, 1.0)
MAX_STEPS = 500  # Acrobot-v1's TimeLimit
INIT_LOW, INIT_HIGH = -0.1, 0.1

# gymnasium's attributes a cell sets on env.unwrapped, in the kernel's order
ATTRIBUTES = ("LINK_LENGTH_1", "LINK_LENGTH_2", "LINK_COM_POS_1", "LINK_COM_POS_2",
              "LINK_MASS_1", "LINK_MASS_2")
STATE_LABELS = ("θ1", "θ2", "θ̇1", "θ̇2")
STATE_DIM = len(STATE_LABELS)
N_ACTIONS = 3  # the MLP's outputs
OBS_DIM = 6
FIRST = STATE_DIM  # work[FIRST] = 1 until the first observation is read
TRIG = FIRST + 1 + OBS_DIM  # after a step: cos θ1, sin θ1, cos θ2, sin θ2 of the state
CONSTANTS = TRIG + 4  # after a step: the cell's products in _dsdt (cell_constants)
N_CONSTANTS = 10
STEPPED = CONSTANTS + N_CONSTANTS  # work[STEPPED] = 1 once a step has filled TRIG, CONSTANTS
WORK_DIM = STEPPED + 1  # the state, the flag, reset's observation, the step's scratch


@numba.njit(inline="always", **JIT)
def cell_constants(cell, out):
    """The products of ``_dsdt`` that only the cell sets, each rounded as gymnasium's
    left-to-right expression rounds it (``x**2`` as ``square``): computed once an episode
    into out[:N_CONSTANTS], the same values as every step's."""
    l1, lc1, lc2, m1, m2 = cell[0], cell[2], cell[3], cell[4], cell[5]
    sq_l1, sq_lc1, sq_lc2 = square(l1), square(lc1), square(lc2)
    out[0] = m1 * sq_lc1  # d1 = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos θ2) + I1 + I2
    out[1] = sq_l1 + sq_lc2
    out[2] = 2 * l1 * lc2
    out[3] = sq_lc2  # d2 = m2 (lc2² + l1 lc2 cos θ2) + I2
    out[4] = l1 * lc2
    out[5] = m2 * lc2 * GRAVITY  # φ2's factor
    out[6] = m2 * l1 * lc2  # φ1's first term (negated: exact) and θ̈2's
    out[7] = 2 * m2 * l1 * lc2  # φ1's second term
    out[8] = (m1 * lc1 + m2 * l1) * GRAVITY  # φ1's third term
    out[9] = m2 * sq_lc2 + LINK_MOI  # θ̈2's denominator, before - d2² / d1


@numba.njit(inline="always", **JIT)
def dsdt(theta1, theta2, dtheta1, dtheta2, a, m2, c, cos2, sin2):
    """gymnasium's ``_dsdt`` ("book") at one point -> (θ̇1, θ̇2, θ̈1, θ̈2); m2 the second
    link's mass, c the cell's constants (``cell_constants``), cos2 and sin2 libm's cos θ2
    and sin θ2 (computed once where the step has them)."""
    i1 = i2 = LINK_MOI
    d1 = c[0] + m2 * (c[1] + c[2] * cos2) + i1 + i2
    d2 = m2 * (c[3] + c[4] * cos2) + i2
    phi2 = c[5] * math.cos(theta1 + theta2 - PI / 2.0)
    phi1 = (-c[6] * square(dtheta2) * sin2 - c[7] * dtheta2 * dtheta1 * sin2
            + c[8] * math.cos(theta1 - PI / 2) + phi2)
    ddtheta2 = (a + d2 / d1 * phi1 - c[6] * square(dtheta1) * sin2
                - phi2) / (c[9] - square(d2) / d1)
    ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
    return dtheta1, dtheta2, ddtheta1, ddtheta2


@numba.njit(inline="always", **JIT)
def wrap(x, m, big):
    """gymnasium's ``wrap``: x moved by 2π until m <= x <= big."""
    diff = big - m
    while x > big:
        x = x - diff
    while x < m:
        x = x + diff
    return x


@numba.njit(inline="always", **JIT)
def _at(y0, y1, y2, y3, a, m2, c):
    """dsdt at a point whose cos θ2 and sin θ2 are still to be computed."""
    return dsdt(y0, y1, y2, y3, a, m2, c, math.cos(y1), math.sin(y1))


@numba.njit(inline="always", **JIT)
def step(state, action, cell):
    """gymnasium's ``step`` on the float64 state, in place: one RK4 step of DT, angles
    wrapped, velocities bounded. Returns ``terminated``. The cell's constants and the new
    state's cosines and sines are kept in ``state``'s scratch (CONSTANTS, TRIG): every
    derivative, the next step's first and ``observe`` reuse them, the same values."""
    a = TORQUES[action]
    dt = DT - 0
    dt2 = dt / 2.0
    y0, y1, y2, y3 = state[0], state[1], state[2], state[3]
    c = state[CONSTANTS:CONSTANTS + N_CONSTANTS]
    if state[STEPPED] == 0.0:
        cell_constants(cell, c)
        state[TRIG + 2] = math.cos(y1)
        state[TRIG + 3] = math.sin(y1)
    m2 = cell[5]
    k10, k11, k12, k13 = dsdt(y0, y1, y2, y3, a, m2, c,  # the torque's derivative is 0:
                              state[TRIG + 2], state[TRIG + 3])  # a stays a
    k20, k21, k22, k23 = _at(y0 + dt2 * k10, y1 + dt2 * k11, y2 + dt2 * k12, y3 + dt2 * k13,
                             a, m2, c)
    k30, k31, k32, k33 = _at(y0 + dt2 * k20, y1 + dt2 * k21, y2 + dt2 * k22, y3 + dt2 * k23,
                             a, m2, c)
    k40, k41, k42, k43 = _at(y0 + dt * k30, y1 + dt * k31, y2 + dt * k32, y3 + dt * k33,
                             a, m2, c)
    h = dt / 6.0
    n0 = y0 + h * (k10 + 2 * k20 + 2 * k30 + k40)
    n1 = y1 + h * (k11 + 2 * k21 + 2 * k31 + k41)
    n2 = y2 + h * (k12 + 2 * k22 + 2 * k32 + k42)
    n3 = y3 + h * (k13 + 2 * k23 + 2 * k33 + k43)
    state[0] = wrap(n0, -PI, PI)
    state[1] = wrap(n1, -PI, PI)
    state[2] = min(max(n2, -MAX_VEL_1), MAX_VEL_1)
    state[3] = min(max(n3, -MAX_VEL_2), MAX_VEL_2)
    state[TRIG] = math.cos(state[0])
    state[TRIG + 1] = math.sin(state[0])
    state[TRIG + 2] = math.cos(state[1])
    state[TRIG + 3] = math.sin(state[1])
    state[STEPPED] = 1.0
    return -state[TRIG] - math.cos(state[1] + state[0]) > 1.0


@numba.njit(inline="always", **JIT)
def observe(state, obs):
    """(cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2) as float32 (held as float64): the step's
    cosines and sines; the first observation is reset's, computed by numpy in float32
    (``initial_work``)."""
    if state[FIRST] != 0.0:
        for i in range(OBS_DIM):
            obs[i] = state[FIRST + 1 + i]
        state[FIRST] = 0.0
        return
    for i in range(4):
        obs[i] = np.float64(np.float32(state[TRIG + i]))
    obs[4] = np.float64(np.float32(state[2]))
    obs[5] = np.float64(np.float32(state[3]))


@numba.njit(inline="always", **JIT)
def reward(state, terminated, done_before):
    """-1 for every step that does not reach the goal height, 0 for one that does."""
    return 0.0 if terminated else -1.0


@numba.njit(parallel=True, **JIT)
def kernel(agents, episodes, rules, out):
    """Every episode of the batch (``engine.episode.run_episode``), in parallel."""
    for k in numba.prange(out.returns.size):
        run_episode(step, observe, reward, discrete_action,
                    STATE_DIM, OBS_DIM, N_ACTIONS, WORK_DIM, k, agents, episodes, rules, out)


@numba.njit(parallel=True, **JIT)
def best_kernel(agents, episodes, rules, out, kept, order, most):
    """The episodes a joint return grid needs (``engine.episode.best_in_cell``), the cells
    in ``order``, in parallel."""
    for i in numba.prange(order.shape[0]):
        best_in_cell(step, observe, reward, discrete_action, STATE_DIM, OBS_DIM, N_ACTIONS,
                     WORK_DIM, order[i], most, agents, episodes, rules, out, kept)


def initial_states(seeds: np.ndarray) -> np.ndarray:
    """The states gymnasium's ``reset(seed=s)`` produces (uniform on [-0.1, 0.1)^4, kept
    as float32) per seed, as float64: (...) -> (..., 4)."""
    states = reset_uniform(seeds, np.full(4, INIT_LOW), np.full(4, INIT_HIGH))
    return states.astype(np.float32).astype(np.float64)


def initial_work(states: np.ndarray) -> np.ndarray:
    """States (..., 4) -> the kernel's start (..., WORK_DIM): the state, the first-step flag,
    reset's observation (numpy's float32 cos and sin of the float32 angles), the step's
    scratch empty."""
    s = np.asarray(states, dtype=np.float64).astype(np.float32)
    obs = np.stack([np.cos(s[..., 0]), np.sin(s[..., 0]), np.cos(s[..., 1]), np.sin(s[..., 1]),
                    s[..., 2], s[..., 3]], axis=-1).astype(np.float64)
    return np.concatenate([np.asarray(states, dtype=np.float64),
                           np.ones((*s.shape[:-1], 1)), obs,
                           np.zeros((*s.shape[:-1], WORK_DIM - TRIG))], axis=-1)


def path(states: np.ndarray) -> np.ndarray:
    """CVT-Sig's path: the observation (cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2) in float64,
    each entry divided by its bound (the velocities' 4π and 9π), so every channel lies in
    [-1, 1]: (..., N, 4) -> (..., N, 6)."""
    t1, t2, d1, d2 = np.moveaxis(states, -1, 0)
    return np.stack([np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2), d1 / MAX_VEL_1,
                     d2 / MAX_VEL_2], axis=-1)


def cell_attributes(values: dict, options: dict) -> dict:
    """Link length and mass per cell -> gymnasium's attributes (ATTRIBUTES): both links
    that long and heavy, their centres of mass at their middles."""
    length, mass = values["link_length"], values["link_mass"]
    return dict(LINK_LENGTH_1=length, LINK_LENGTH_2=length.copy(), LINK_COM_POS_1=0.5 * length,
                LINK_COM_POS_2=0.5 * length, LINK_MASS_1=mass, LINK_MASS_2=mass.copy())


def sketch(state, values: dict) -> list[tuple[list[float], list[float]]]:
    """The two links from the pivot (gymnasium's drawing: θ from straight down), in m."""
    length = float(values["link_length"])
    t1, t2 = float(state[0]), float(state[1])
    p1 = (length * math.sin(t1), -length * math.cos(t1))
    p2 = (p1[0] + length * math.sin(t1 + t2), p1[1] - length * math.cos(t1 + t2))
    return [([0.0, p1[0], p2[0]], [0.0, p1[1], p2[1]]), ([-2.2 * length, 2.2 * length],
                                                         [length, length])]


ACROBOT = Environment(
    id="Acrobot-v1", obs_dim=OBS_DIM, n_actions=N_ACTIONS, state_labels=STATE_LABELS,
    state_units=("rad", "rad", "rad/s", "rad/s"), dt=DT,
    horizon=MAX_STEPS, return_bounds=(-MAX_STEPS, 0), solved_return=-100.0,
    axes=(Axis("link_length", "link length (m)", "l", LINK_LENGTH, (0.0, 3.0), strict=True),
          Axis("link_mass", "link mass (kg)", "m", LINK_MASS, (0.0, 5.0), strict=True)),
    attributes=ATTRIBUTES,
    descriptor=Descriptor(indices=(0, 1), ranges=((-PI, PI), (-PI, PI)),
                          labels=("θ1_T", "θ2_T")),
    probe_scale=(1.0, 1.0, 1.0, 1.0, MAX_VEL_1, MAX_VEL_2), kernel=kernel,
    initial_states=initial_states, cell_attributes=cell_attributes, sketch=sketch,
    view=((-2.2, 2.2), ()), work_dim=WORK_DIM, initial_work=initial_work, path=path,
    path_labels=("cos θ1", "sin θ1", "cos θ2", "sin θ2", "θ̇1/4π", "θ̇2/9π"),
    best_kernel=best_kernel, most_reward=0.0)
