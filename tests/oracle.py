"""Independent references for the tests: gymnasium itself and a plain numpy MLP."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np


def numpy_mlp_actions(mlp, params, obs):
    """Actions of a textbook numpy MLP (matmul, np.tanh / maximum): params (n,), obs (B, 4)."""
    h = np.asarray(obs, dtype=np.float32).astype(np.float64)
    layers = mlp.unflatten(np.asarray(params)[None])
    for i, (w, b) in enumerate(layers):
        h = h @ w[0] + b[0]
        if i < len(layers) - 1:
            h = np.tanh(h) if mlp.activation == "tanh" else np.maximum(h, 0.0)
    return h.argmax(-1)


def gym_episode(mlp, params, gravity, pole_length, seed, episode="terminate",
                pole_length_mode="half", max_steps=500):
    """One CartPole-v1 episode in gymnasium: (return, [float64 states s_0..s_T]).

    The pole is set up as a user would on ``env.unwrapped``: ``length`` = l / 2 (half) or l
    (full), ``polemass_length`` recomputed, or not (the *_stale modes); ``max_steps`` is
    the TimeLimit of ``gym.make``."""
    env = gym.make("CartPole-v1", max_episode_steps=max_steps)
    obs, _ = env.reset(seed=int(seed))
    cp = env.unwrapped
    cp.gravity = gravity
    cp.length = 0.5 * pole_length if pole_length_mode.startswith("half") else pole_length
    if not pole_length_mode.endswith("_stale"):
        cp.polemass_length = cp.masspole * cp.length
    states, total = [cp.state.copy()], 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # stepping past termination (fixed_horizon)
        while True:
            action = int(numpy_mlp_actions(mlp, params, obs[None])[0])
            obs, reward, terminated, truncated, _ = env.step(action)
            states.append(cp.state.copy())
            total += reward
            if truncated or (terminated and episode == "terminate"):
                break
    env.close()
    return total, np.array(states)
