"""Steps per second of CartPole rollouts: naive loop, gymnasium vector env, this engine.

    python benchmarks/engine.py [--seconds 3]

Prints one table; every figure is measured in this run and given as a ratio
to (a), the loop a researcher writes first (one gymnasium env, numpy MLP, one
step at a time). Batches: training (30 agents x 3 rollouts, paths kept) and
robustness (48 agents x 400 cells x 10 rollouts, no paths); the training batch without
paths shows what writing the (90, 501, 4) path array costs.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numba
import numpy as np

from sigqd_utils.core.rollout import Physics, rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.evaluation.robustness import Grid


def numpy_policy(mlp: MLP, params: np.ndarray):
    """A plain numpy forward pass (matmul + np.tanh), as a researcher writes it."""
    layers = [(w.astype(np.float64), b.astype(np.float64)) for w, b in mlp.unflatten(params)]

    def act(obs):  # obs (P, B, 4) -> (P, B)
        h = obs.astype(np.float64)
        for i, (w, b) in enumerate(layers):
            h = h @ w + b[:, None, :]
            if i < len(layers) - 1:
                h = np.tanh(h)
        return h.argmax(-1)
    return act


def naive_loop(mlp, params, seconds):
    act = numpy_policy(mlp, params[:1])
    env = gym.make("CartPole-v1")
    steps, t0, seed = 0, time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        obs, _ = env.reset(seed=seed)
        seed += 1
        done = False
        while not done:
            obs, _, term, trunc, _ = env.step(int(act(obs[None, None])[0, 0]))
            done = term or trunc
            steps += 1
    return steps / (time.perf_counter() - t0)


def vector_env(mlp, params, seconds, n_envs=64):
    """gymnasium's SyncVectorEnv (autoreset), one agent per env, batched numpy MLP."""
    act = numpy_policy(mlp, params[:n_envs])
    envs = gym.make_vec("CartPole-v1", num_envs=n_envs, vectorization_mode="sync")
    obs, _ = envs.reset(seed=0)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        obs, *_ = envs.step(act(obs[:, None, :])[:, 0])
        steps += n_envs
    return steps / (time.perf_counter() - t0)


def engine(mlp, params, physics, rollouts, keep_paths, threads, seconds, episode="terminate"):
    numba.set_num_threads(threads)
    rollout(mlp, params[:1], physics, rollouts=1, keep_paths=keep_paths,
            episode=episode)  # compile
    steps, t0, seed = 0, time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        out = rollout(mlp, params, physics, rollouts=rollouts, seed=seed, keep_paths=keep_paths,
                      episode=episode)
        steps += int(out.lengths.sum())
        seed += 1
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return steps / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    args = ap.parse_args()
    mlp = MLP()
    rng = np.random.default_rng(0)
    # Agents that mostly balance (long episodes), like trained ones: small random weights.
    params = rng.normal(0.0, 0.5, (64, mlp.n_params))
    grid = Grid()
    cores = numba.config.NUMBA_NUM_THREADS
    rows = [("(a) naive loop: gymnasium env + numpy MLP", naive_loop(mlp, params, args.seconds)),
            ("(b) gymnasium SyncVectorEnv x64 + batched numpy MLP",
             vector_env(mlp, params, args.seconds))]
    for name, physics, p, r, paths in [
            ("training batch 30x3, paths", Physics.default(), 30, 3, True),
            ("training batch 30x3, no paths", Physics.default(), 30, 3, False),
            ("robustness batch 48x400x10", grid.physics(), 48, 10, False)]:
        for threads in (1, cores):
            rows.append((f"(c) engine, {name}, {threads} core{'s' * (threads > 1)}",
                         engine(mlp, params[:p], physics, r, paths, threads, args.seconds)))
    base = rows[0][1]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numba {numba.__version__}, numpy {np.__version__}, gymnasium {gym.__version__}")
    print(f"{'what':64s} {'steps/s':>12s} {'x (a)':>8s}")
    for name, rate in rows:
        print(f"{name:64s} {rate:12,.0f} {rate / base:8.1f}")


if __name__ == "__main__":
    main()
