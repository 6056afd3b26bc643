"""Steps per second of each environment's engine against the naive loop, in one run.

    python benchmarks/classic_envs.py [--seconds 3] [--env Acrobot-v1 ...] [--engine-only N]

For every environment: (a) the loop a researcher writes first (one gymnasium env, a
numpy MLP, one step at a time, the action as the environment takes it) and (b) the
engine on a robustness-sized batch (48 agents x 100 cells of the challenge's grid x 10
rollouts, no paths, both cores), as steps per second and the ratio b / a. Writes
``benchmarks/results/classic_envs.md`` (BENCHMARKS.md embeds it).

``--engine-only N``: the engine alone on N such batches, the same work every run (the
first batch's seed 0), printed and not written: one side of a paired A/B of two
checkouts (``farm-bench --vs``, the other side with ``PYTHONPATH`` on the other checkout).
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np

from sigqd_utils.core.rollout import rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import ENVIRONMENTS, environment
from sigqd_utils.evaluation.robustness import Grid
from sigqd_utils.plumbing.provenance import machine_kind, write_text

RESULTS = Path(__file__).parent / "results"


def numpy_policy(mlp: MLP, params: np.ndarray, continuous: bool):
    """A plain numpy forward pass (matmul + np.tanh) of one agent -> its action."""
    layers = [(w[0], b[0]) for w, b in mlp.unflatten(params[None])]

    def act(obs):
        h = np.asarray(obs, dtype=np.float64)
        for i, (w, b) in enumerate(layers):
            h = h @ w + b
            if i < len(layers) - 1:
                h = np.tanh(h)
        if continuous:
            return np.array([2.0 * math.tanh(h[0])], dtype=np.float32)
        return int(h.argmax())
    return act


def naive_loop(env, mlp, params, seconds: float) -> float:
    act = numpy_policy(mlp, params[0], env.continuous)
    g = gym.make(env.id)
    steps, t0, seed = 0, time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        obs, _ = g.reset(seed=seed)
        seed += 1
        done = False
        while not done:
            obs, _, term, trunc, _ = g.step(act(obs))
            done = term or trunc
            steps += 1
    return steps / (time.perf_counter() - t0)


def engine(env, mlp, params, seconds: float, batches: int | None = None) -> float:
    """Steps per second of the engine on robustness batches, for ``seconds`` or, given
    ``batches``, on exactly that many (batch b seeded b: the same work every run)."""
    physics = Grid((10, 10), env).physics()
    rollout(mlp, params[:1], physics, rollouts=1)  # compile (or load the cache)
    steps, batch, t0 = 0, 0, time.perf_counter()
    while (batch < batches) if batches else (time.perf_counter() - t0 < seconds):
        seed = batch if batches else steps
        steps += int(rollout(mlp, params, physics, rollouts=10, seed=seed).lengths.sum())
        batch += 1
    return steps / (time.perf_counter() - t0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--env", action="append", help="gymnasium ids (default: all)")
    ap.add_argument("--engine-only", type=int, metavar="N",
                    help="time only the engine on N fixed batches; write nothing")
    args = ap.parse_args(argv)
    if args.engine_only is not None and args.engine_only < 1:
        ap.error(f"--engine-only takes a number of batches >= 1, got {args.engine_only}")
    rows = ["| environment | naive loop (steps/s) | engine (steps/s) | engine / naive |",
            "|---|---|---|---|"]
    for env_id in args.env or list(ENVIRONMENTS):
        env = environment(env_id)
        mlp = MLP(n_inputs=env.obs_dim, n_outputs=env.n_actions)
        params = np.random.default_rng(0).normal(0, 0.5, (48, mlp.n_params))
        if args.engine_only:
            rate = engine(env, mlp, params, args.seconds, batches=args.engine_only)
            print(f"{env_id}: engine {rate:,.0f} steps/s ({args.engine_only} batches, "
                  f"{numba.get_num_threads()} numba threads)", flush=True)
            continue
        naive = naive_loop(env, mlp, params, args.seconds)
        ours = engine(env, mlp, params, args.seconds)
        rows.append(f"| {env_id} | {naive:,.0f} | {ours:,.0f} | {ours / naive:,.0f}× |")
        print(rows[-1], flush=True)
    if args.engine_only:
        return
    text = "\n".join(rows + ["", f"{machine_kind()}, {numba.get_num_threads()} numba threads, "
                             f"Python {platform.python_version()}; `python "
                             f"benchmarks/classic_envs.py --seconds {args.seconds:g}`; "
                             f"random agents (N(0, 0.5) weights), robustness batch 48 agents x "
                             f"100 cells x 10 rollouts."]) + "\n"
    if not args.env:
        write_text(RESULTS / "classic_envs.md", text)
    print(text)


if __name__ == "__main__":
    main()
