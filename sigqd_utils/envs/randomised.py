"""Domain randomisation for training in gymnasium: every ``reset`` draws a new cell.

``RandomisedPhysics`` wraps any environment of ``envs.ENVIRONMENTS``: each of its
challenge axes is drawn uniformly on a range and set on ``env.unwrapped`` as the robustness
grid sets a cell (``Environment.cell_attributes``, the default options), as the
robustness-aware QD runs draw theirs (``qd.QDConfig.randomise``). PPO-DR on CartPole-v1
(``methods.ppo``) and the RL-DR pools of step 10 (``baselines.TrainConfig.randomise``)
train on it.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from sigqd_utils.envs import environment
from sigqd_utils.plumbing.checks import check_int, check_ranges


def make_env(env_id: str | None = None, randomise=(), seed: int = 0) -> gym.Env:
    """The environment as gymnasium makes it (default CartPole-v1), or (``randomise``: one
    (low, high) per axis, in the axes' units) wrapped in ``RandomisedPhysics``."""
    env = gym.make(environment(env_id).id)
    return RandomisedPhysics(env, randomise, seed) if randomise else env


class RandomisedPhysics(gym.Wrapper):
    """A gymnasium wrapper that draws a new cell at every ``reset``: each challenge axis
    uniform on its range (CartPole: gravity in m/s^2, full pole length in m), set on
    ``env.unwrapped`` as the robustness grid sets a cell. Its draws come from its own
    generator seeded by ``seed``; the episode's start is the wrapped reset's own."""

    def __init__(self, env: gym.Env, ranges, seed: int = 0):
        super().__init__(env)
        self.spec_env = environment(env.spec.id)
        self.ranges = check_ranges("randomise", tuple(tuple(r) for r in ranges),
                                   len(self.spec_env.axes))
        self.draws = np.random.default_rng(np.random.SeedSequence(check_int(
            "seed", seed, minimum=0), spawn_key=(3,)))

    def reset(self, **kwargs):
        values = {axis.name: [self.draws.uniform(lo, hi)]
                  for axis, (lo, hi) in zip(self.spec_env.axes, self.ranges)}
        attrs = self.spec_env.cell_attributes(self.spec_env.check_values(values),
                                              self.spec_env.check_options())
        for name, value in attrs.items():
            setattr(self.env.unwrapped, name, float(value[0]))
        return self.env.reset(**kwargs)
