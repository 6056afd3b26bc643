"""PPO beyond RL-All: fine-tuning an agent from its own weights, and training
under randomised physics.

*Stepping stones* (paper, section 6): an agent of any population (an MLP 4 -> 16 -> 16
-> 2, tanh) becomes the actor of an SB3 PPO model (``mlp_extractor.policy_net`` and
``action_net`` take its weights; the value head is PPO's own fresh one) and PPO trains
it for a fixed budget of timesteps on CartPole-v1. *Domain randomisation*: PPO from
scratch on CartPole-v1 whose physics are drawn anew at every reset, each challenge axis
uniform on a range (``envs.randomised.RandomisedPhysics``), as the robustness-aware QD
runs draw theirs (``qd.QDConfig.randomise``). Both use SB3's PPO defaults with
``net_arch=[16, 16]``, as RL-All does, one torch thread per agent, and return the
deterministic actor exported to the engine's flat layout (``baselines.export_actor``).
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from sigqd_utils.engine.policy import HIDDEN, MLP
from sigqd_utils.envs import randomised
from sigqd_utils.methods.baselines import ENV_ID, export_actor
from sigqd_utils.plumbing.checks import check_int


def make_env(randomise=(), seed: int = 0) -> gym.Env:
    """CartPole-v1 as gymnasium makes it, or (``randomise``: one (low, high) per axis)
    wrapped in ``envs.randomised.RandomisedPhysics``."""
    return randomised.make_env(ENV_ID, randomise, seed)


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
