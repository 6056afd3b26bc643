"""PPO beyond RL-All: fine-tuning an agent from its own weights, and training
under randomised physics.

*Stepping stones* (paper, section 6): an agent of any population (an MLP 4 -> 16 -> 16
-> 2, tanh) becomes the actor of an SB3 PPO model (``mlp_extractor.policy_net`` and
``action_net`` take its weights; the value head is PPO's own fresh one) and PPO trains
it for a fixed budget of timesteps on CartPole-v1. *Domain randomisation*: PPO from
scratch on CartPole-v1 whose physics are drawn anew at every reset, each challenge axis
uniform on a range (``RandomisedPhysics``), as the robustness-aware QD runs draw theirs
(``qd.QDConfig.randomise``). Both use SB3's PPO defaults with ``net_arch=[16, 16]``, as
RL-All does, one torch thread per agent, and return the deterministic actor exported
to the engine's flat layout (``baselines.export_actor``).
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from sigqd_utils.engine.policy import HIDDEN, MLP
from sigqd_utils.envs import environment
from sigqd_utils.methods.baselines import ENV_ID, export_actor
from sigqd_utils.plumbing.checks import check_int, check_ranges


def make_env(randomise=(), seed: int = 0) -> gym.Env:
    """CartPole-v1 as gymnasium makes it, or (``randomise``: one (low, high) per axis)
    wrapped in ``RandomisedPhysics``."""
    env = gym.make(ENV_ID)
    return RandomisedPhysics(env, randomise, seed) if randomise else env


class RandomisedPhysics(gym.Wrapper):
    """A gymnasium wrapper that draws a new cell at every ``reset``: each challenge axis
    uniform on its range (CartPole: gravity in m/s^2, full pole length in m), set on
    ``env.unwrapped`` as the robustness grid sets a cell (``Environment.cell_attributes``,
    the default pole mode). Its draws come from its own generator seeded by ``seed``."""

    def __init__(self, env, ranges, seed: int = 0):
        super().__init__(env)
        self.spec_env = environment()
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


def ppo_model(seed: int, randomise=()):
    """A fresh SB3 PPO (defaults, 16x16 networks, CPU, silent) on ``make_env(randomise)``."""
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", make_env(randomise, seed), seed=int(seed), device="cpu",
               verbose=0, policy_kwargs=dict(net_arch=list(HIDDEN)))


def import_actor(model, params) -> None:
    """Set ``model``'s actor to the tanh MLP ``params`` (n_params,) of the engine's flat
    layout (the inverse of ``baselines.export_actor``); the value head is left as it is."""
    import torch

    params = MLP(hidden=HIDDEN).check_params(np.asarray(params, dtype=np.float64)[None])[0]
    linears = [m for m in (*model.policy.mlp_extractor.policy_net, model.policy.action_net)
               if isinstance(m, torch.nn.Linear)]
    off = 0
    with torch.no_grad():
        for layer in linears:
            n_in, n_out = layer.in_features, layer.out_features
            w = params[off:off + n_in * n_out].reshape(n_in, n_out)
            b = params[off + n_in * n_out:off + n_in * n_out + n_out]
            layer.weight.copy_(torch.as_tensor(w.T, dtype=layer.weight.dtype))
            layer.bias.copy_(torch.as_tensor(b, dtype=layer.bias.dtype))
            off += n_in * n_out + n_out


def train(timesteps: int, seed: int, params=None, randomise=()) -> dict:
    """PPO for ``timesteps`` from ``params`` (an agent's weights; None: PPO's own fresh
    actor) on ``make_env(randomise)`` -> {params (n_params,), activation, timesteps,
    seconds}. One torch thread: local pools run one agent per core."""
    import torch

    torch.set_num_threads(1)
    timesteps = check_int("timesteps", timesteps)
    t0 = time.perf_counter()
    model = ppo_model(seed, randomise)
    if params is not None:
        import_actor(model, params)
    model.learn(total_timesteps=timesteps)
    out, activation = export_actor(model)
    return dict(params=out, activation=activation, timesteps=int(model.num_timesteps),
                seconds=time.perf_counter() - t0)
