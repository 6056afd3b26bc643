"""The robustness challenge on any gymnasium environment, on gymnasium's own vector env.

    out = generic.evaluate(generic.mlp_policy(mlp, params, env_id), "LunarLander-v3",
                           {"gravity": (-12.0, -1.0), "wind_power": (0.0, 20.0)})

A user names an environment id and two attributes of ``env.unwrapped`` with their
ranges; every cell of the grid over them is rolled out ``rollouts`` times in a
``gymnasium.vector.SyncVectorEnv`` whose sub-environments get the cell's attributes set
as Python floats (as a user sets them) and the episodes' reset seeds
(``envs.base.episode_seeds``, the engine's). Slower than the engine (gymnasium steps
every environment in Python) and exact by construction: it is gymnasium. On the engine's
environments it gives the engine's return grids (tested). An attribute that ``reset``
recomputes, or that the dynamics do not read, changes nothing: that is the user's to
check (CartPole's ``length`` leaves ``polemass_length`` as it was).
"""

from __future__ import annotations

from functools import partial

import gymnasium as gym
import numpy as np

from sigqd_utils.engine.policy import MLP, squashed
from sigqd_utils.envs.base import episode_seeds
from sigqd_utils.plumbing.checks import check_int, check_ranges
from sigqd_utils.plumbing.progress import bar as progress_bar


def spaces_of(env_id: str) -> tuple[int, int, tuple | None]:
    """(observation size, outputs of the agent's MLP, the action bounds or None for
    discrete actions) of a registered gymnasium environment, or one ValueError."""
    try:
        env = gym.make(env_id)
    except gym.error.Error as err:
        raise ValueError(f"gymnasium has no environment {env_id!r} ({err})") from None
    obs, act = env.observation_space, env.action_space
    env.close()
    if not isinstance(obs, gym.spaces.Box) or len(obs.shape) != 1:
        raise ValueError(f"{env_id}: the agents are MLPs over a flat Box observation, got {obs}")
    if isinstance(act, gym.spaces.Discrete):
        return obs.shape[0], int(act.n), None
    if isinstance(act, gym.spaces.Box) and len(act.shape) == 1:
        return obs.shape[0], act.shape[0], (act.low, act.high)
    raise ValueError(f"{env_id}: actions must be Discrete or a flat Box, got {act}")


def mlp_policy(mlp: MLP, params, env_id: str):
    """The engine's MLP agent as a batch policy: observations (N, obs) -> actions (N,) (the
    argmax) or (N, act_dim) float32 (SB3's squashed actor: low + 0.5 (tanh y + 1)(high - low))."""
    n_obs, n_out, bounds = spaces_of(env_id)
    if mlp.sizes[0] != n_obs or mlp.sizes[-1] != n_out:
        raise ValueError(f"{env_id} needs an MLP {n_obs} -> ... -> {n_out}, got MLP{mlp.sizes}")
    params = mlp.check_params(np.asarray(params, dtype=np.float64).reshape(1, -1))

    def act(obs):
        y = mlp.forward(params, np.asarray(obs, dtype=np.float32)[None])[0]
        return y.argmax(axis=-1) if bounds is None else squashed(y, *bounds)
    return act


def cells(axes: dict, shape) -> tuple[np.ndarray, list[np.ndarray]]:
    """The grid's cells (n_0 * n_1, 2), axis-0-major, and each axis's centres."""
    centres = [lo + (np.arange(n) + 0.5) * (hi - lo) / n
               for (lo, hi), n in zip(axes.values(), shape)]
    a, b = np.meshgrid(*centres, indexing="ij")
    return np.stack([a.ravel(), b.ravel()], axis=1), centres


def evaluate(policy, env_id: str, axes: dict, shape=(20, 20), rollouts: int = 10,
             seed: int = 0, max_steps: int | None = None, batch: int = 512,
             progress: bool = False) -> dict:
    """Mean return of ``policy`` on every cell -> dict(return_grid (n_0, n_1), centres,
    attribute_names, attribute_values (n_cells, 2), reset_seeds (n_cells, rollouts)).
    ``axes``: {attribute of env.unwrapped: (low, high)}, two of them; ``batch``: episodes
    per vector env."""
    if not isinstance(axes, dict) or len(axes) != 2:
        raise ValueError(f"axes must map two attributes of env.unwrapped to (low, high), "
                         f"got {axes!r}")
    names = list(axes)
    check_ranges("axes", tuple(tuple(v) for v in axes.values()), 2)
    shape = tuple(check_int("grid shape", n) for n in shape)
    rollouts = check_int("rollouts", rollouts)
    probe = gym.make(env_id).unwrapped
    missing = [n for n in names if not hasattr(probe, n)]
    if missing:
        raise ValueError(f"{env_id}'s env.unwrapped has no attribute {missing[0]!r}")
    grid, centres = cells(axes, shape)
    seeds = episode_seeds(seed, (len(grid), rollouts))
    attributes = [dict(zip(names, map(float, cell))) for cell in grid]
    with progress_bar(total=grid.shape[0] * rollouts, desc=f"{env_id} (gymnasium)",
                      unit="episode", disable=not progress) as bar:
        returns = episode_returns(policy, partial(gym.make, env_id, max_episode_steps=max_steps),
                                  attributes, seeds, batch, bar)
    return dict(return_grid=returns.mean(axis=1).reshape(shape), centres=centres,
                attribute_names=np.array(names), attribute_values=grid, reset_seeds=seeds)


def episode_returns(policy, make, attributes: list[dict], seeds: np.ndarray, batch: int = 512,
                    bar=None) -> np.ndarray:
    """Returns of ``policy`` in gymnasium, cell by cell: ``attributes[e]`` (set on
    ``env.unwrapped`` as Python floats) and reset seeds ``seeds[e, r]`` -> (cells, rollouts)
    float64. ``make`` builds one environment; ``batch`` episodes share a SyncVectorEnv;
    ``bar`` (a progress bar) moves by the episodes done."""
    seeds = np.asarray(seeds)
    episodes = [(e, r) for e in range(seeds.shape[0]) for r in range(seeds.shape[1])]
    returns = np.zeros(len(episodes))
    for lo in range(0, len(episodes), batch):
        chunk = episodes[lo:lo + batch]
        envs = gym.vector.SyncVectorEnv([make] * len(chunk),
                                        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP)
        for i, (e, _) in enumerate(chunk):
            for name, value in attributes[e].items():
                setattr(envs.envs[i].unwrapped, name, float(value))
        obs, _ = envs.reset(seed=[int(seeds[e, r]) for e, r in chunk])
        done = np.zeros(len(chunk), dtype=bool)
        total = np.zeros(len(chunk))
        while not done.all():
            obs, reward, terminated, truncated, _ = envs.step(policy(obs))
            total += np.where(done, 0.0, reward)
            done |= terminated | truncated
        envs.close()
        returns[lo:lo + len(chunk)] = total
        if bar is not None:
            bar.update(len(chunk))
    return returns.reshape(seeds.shape)
