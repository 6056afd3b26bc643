"""Reference policies of the robustness challenge, run in gymnasium itself.

Two kinds, per environment (``FLOORS``, ``REFERENCES``; docs/design.md, "A challenge
that can tell populations apart"):

- the **floor**: what an agent gets for doing nothing: zero torque or no push where the
  environment has such an action (Acrobot, MountainCar, Pendulum), else a uniformly random
  action each step (CartPole, whose two actions both push);
- a **reference controller**: a hand-written policy that knows the default physics only
  (the same gains in every cell, as an agent has the same weights): CartPole's
  bang-bang LQR (the default physics' gain), energy pumping on MountainCar and Acrobot (the force or
  the torque along the velocity it acts on: the largest power into the system), and
  Pendulum's energy-pumping swing-up with a PD catch near the top.

``policy_return_grid`` rolls a policy out on every cell of a ``robustness.Grid`` in gymnasium's
own environments, each set up for its cell by ``Environment.cell_attributes`` as
``Environment.oracle`` sets them, from the engine's reset seeds (episode (e, r) of cell e
starts from ``reset(seed=episode_seeds(seed, (cells, rollouts))[e, r])``): the agents'
return grids and these meet the same starts. Slower than the engine (gymnasium steps in
Python) and exact by construction.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache, partial

import gymnasium as gym
import numpy as np

from sigqd_utils.envs import cartpole, pendulum
from sigqd_utils.envs.base import episode_seeds
from sigqd_utils.evaluation.generic import episode_returns
from sigqd_utils.evaluation.robustness import Grid, Protocol
from sigqd_utils.plumbing.checks import check_int
from sigqd_utils.plumbing.progress import bar as progress_bar

F32 = np.float32


@dataclass(frozen=True)
class Policy:
    """A batch policy: ``act(obs (N, obs_dim) float32, rng) -> actions`` ((N,) int for a
    discrete environment, (N, 1) float32 for Pendulum); ``rng`` is a numpy Generator, drawn
    from only by a random policy."""

    name: str  # a key of the challenge's npz ("floor", "lqr")
    description: str  # for tables and figures
    act: Callable


def _random(n_actions: int):
    return lambda obs, rng: rng.integers(0, n_actions, size=len(obs))


def _constant(action: int):
    return lambda obs, rng: np.full(len(obs), action, dtype=np.int64)


def _zero_torque(obs, rng):
    return np.zeros((len(obs), 1), dtype=F32)


CARTPOLE_LQR_WEIGHTS = (np.diag([1.0, 1.0, 10.0, 1.0]), 1.0)  # Q on (x, ẋ, θ, θ̇), R on u


@lru_cache(maxsize=1)
def cartpole_lqr_gain() -> np.ndarray:
    """The LQR gain K (4,) of default CartPole-v1 linearised about upright (gymnasium's
    equations: θ̈ = (g θ − u/M) / d, d = l (4/3 − m/M), ẍ = u/M − m l θ̈ / M, with l its
    half length, M the total mass), for ``CARTPOLE_LQR_WEIGHTS``: u = −K s."""
    from scipy.linalg import solve_continuous_are
    m, mass, g, half = cartpole.MASSPOLE, cartpole.TOTAL_MASS, cartpole.GRAVITY, \
        cartpole.POLE_LENGTH / 2
    d = half * (4.0 / 3.0 - m / mass)
    a, b = np.zeros((4, 4)), np.zeros((4, 1))
    a[0, 1] = a[2, 3] = 1.0
    a[3, 2], b[3, 0] = g / d, -1.0 / (mass * d)
    a[1, 2], b[1, 0] = -m * half * a[3, 2] / mass, 1.0 / mass - m * half * b[3, 0] / mass
    q, r = CARTPOLE_LQR_WEIGHTS
    p = solve_continuous_are(a, b, q, np.array([[r]]))
    return (b.T @ p / r)[0]


def cartpole_lqr(obs, rng):
    """Bang-bang LQR: push right (action 1) when −K s > 0, K the default physics' gain
    (``cartpole_lqr_gain``; obs s: x, ẋ, θ, θ̇)."""
    return (np.asarray(obs, dtype=np.float64) @ -cartpole_lqr_gain() > 0).astype(np.int64)


# at rest (|v| below MOUNTAIN_CAR_REST) the car first pushes left right of MOUNTAIN_CAR_TURN,
# right left of it: chosen on 200 default episodes (reset seeds 1000-1199, not the grid's),
# mean return -105.6 against -120.0 for pushing along v from the start
MOUNTAIN_CAR_REST = 1e-3
MOUNTAIN_CAR_TURN = -0.48


def mountain_car_pump(obs, rng):
    """Push along the velocity (obs: x, v): action 2 (right) for v > 0, 0 (left) for v < 0;
    at rest, left when x > MOUNTAIN_CAR_TURN, else right."""
    x, v = np.asarray(obs, dtype=np.float64).T
    along = np.where(v > 0, 2, 0)
    start = np.where(x > MOUNTAIN_CAR_TURN, 0, 2)
    return np.where(np.abs(v) < MOUNTAIN_CAR_REST, start, along).astype(np.int64)


def acrobot_pump(obs, rng):
    """Torque +1 (action 2) when the second joint turns forward (θ̇2 > 0), else -1
    (action 0): positive power τ θ̇2 into the pendulum (obs: cos/sin θ1, θ2, θ̇1, θ̇2)."""
    return np.where(np.asarray(obs)[:, 5] > 0, 2, 0).astype(np.int64)


PENDULUM_CATCH = 0.85  # cos θ above which the PD catch holds the pendulum up
PENDULUM_GAINS = (10.0, 2.0)  # the catch's proportional and derivative gains
PENDULUM_STIFFNESS = 1.5 * pendulum.GRAVITY / pendulum.LENGTH  # 3 g / (2 l), the default's


def pendulum_swing_up(obs, rng):
    """Pump energy (the full torque along θ̇) until the default pendulum's energy
    ½ θ̇² + 3g/(2l) (cos θ − 1) (θ̈ = 3g/(2l) sin θ + 3/(ml²) u, so it is conserved without
    torque and 0 at rest upright) reaches 0, damp it beyond; near the top (cos θ >
    PENDULUM_CATCH) a PD catch -(10 θ + 2 θ̇); clipped to ±2 (obs: cos θ, sin θ, θ̇)."""
    c, s, w = np.asarray(obs, dtype=np.float64).T
    theta = np.arctan2(s, c)
    energy = 0.5 * w * w + PENDULUM_STIFFNESS * (c - 1.0)
    top = pendulum.MAX_TORQUE
    pump = np.where(energy < 0, top * np.where(w >= 0, 1.0, -1.0), -0.5 * w)
    kp, kd = PENDULUM_GAINS
    u = np.where(c > PENDULUM_CATCH, -(kp * theta + kd * w), pump)
    return np.clip(u, -top, top).astype(F32)[:, None]


FLOORS = {
    "CartPole-v1": Policy("floor", "uniformly random action", _random(2)),
    "Acrobot-v1": Policy("floor", "zero torque (action 1)", _constant(1)),
    "MountainCar-v0": Policy("floor", "no push (action 1)", _constant(1)),
    "Pendulum-v1": Policy("floor", "zero torque", _zero_torque),
}
REFERENCES = {
    "CartPole-v1": (Policy("lqr", "bang-bang LQR of the default physics", cartpole_lqr),),
    "Acrobot-v1": (Policy("pump", "energy pumping (torque along θ̇2)", acrobot_pump),),
    "MountainCar-v0": (Policy("pump", "energy pumping (push along v)", mountain_car_pump),),
    "Pendulum-v1": (Policy("swing_up", "energy swing-up + PD catch", pendulum_swing_up),),
}


def floor_policy(env_id: str) -> Policy:
    """The environment's do-nothing (or random) policy, or one ValueError."""
    if env_id not in FLOORS:
        raise ValueError(f"no floor policy for {env_id}; environments: {', '.join(FLOORS)}")
    return FLOORS[env_id]


def reference_policies(env_id: str) -> tuple[Policy, ...]:
    """The environment's reference controllers, or one ValueError."""
    if env_id not in REFERENCES:
        raise ValueError(f"no reference controllers for {env_id}; environments: "
                         f"{', '.join(REFERENCES)}")
    return REFERENCES[env_id]


def grid_attributes(grid: Grid, protocol: Protocol | None = None) -> list[dict]:
    """Every cell's env.unwrapped attributes, axis-0-major (as ``Grid.physics``), as
    ``Environment.oracle`` sets them: [{attribute: float}, ...]."""
    protocol = protocol or Protocol.of(grid.env)
    physics = grid.physics(**protocol.options(grid.env))
    attrs = physics.attributes()
    return [{k: float(v[e]) for k, v in attrs.items()} for e in range(len(physics))]


def policy_return_grid(policy: Policy, grid: Grid, rollouts: int = 10, seed: int = 0,
                   protocol: Protocol | None = None, progress: bool = False) -> np.ndarray:
    """Mean return of ``policy`` on every cell of ``grid`` in gymnasium -> (n_0, n_1).
    Episodes start from the engine's reset seeds for (cells, rollouts) and ``seed``; a
    random policy draws from ``Generator(PCG64(SeedSequence([seed, 1])))``."""
    if not isinstance(policy, Policy):
        raise ValueError(f"policy must be a references.Policy, got {type(policy).__name__}")
    rollouts = check_int("rollouts", rollouts)
    protocol = protocol or Protocol.of(grid.env)
    attributes = grid_attributes(grid, protocol)
    seeds = episode_seeds(seed, (len(attributes), rollouts))
    rng = np.random.default_rng([int(seed), 1])
    make = partial(gym.make, grid.env.id, max_episode_steps=protocol.max_steps)
    with progress_bar(total=seeds.size, desc=f"{grid.env.id} {policy.name}", unit="episode",
                      disable=not progress) as bar:
        returns = episode_returns(lambda obs: policy.act(obs, rng), make, attributes, seeds,
                                  bar=bar)
    return returns.mean(axis=1).reshape(grid.shape)


def named_return_grid(env_id: str, name: str, grid: Grid, rollouts: int = 10, seed: int = 0,
                  protocol: Protocol | None = None) -> np.ndarray:
    """``policy_return_grid`` of the floor or reference ``name`` of ``env_id`` -> (n_0, n_1):
    what a worker process runs (a Policy's ``act`` is a closure, which does not pickle)."""
    for policy in (floor_policy(env_id), *reference_policies(env_id)):
        if policy.name == name:
            return policy_return_grid(policy, grid, rollouts, seed, protocol)
    raise ValueError(f"{env_id} has no floor or reference called {name!r}")
