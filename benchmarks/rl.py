"""RL-All: where the training time goes, per method, and the solve check's cost.

    python benchmarks/rl.py [--profile paper]

Reads ``data/<profile>/rl_all_agents.csv`` (written by notebook 04) for the
split per method, then times one solve check (100 episodes of a kept agent)
with the engine, side by side with SB3's ``evaluate_policy`` on a gymnasium
env, the check a researcher would write first.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy

from sigqd_utils import baselines
from sigqd_utils.provenance import ROOT


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    args = ap.parse_args()
    data = ROOT / "data" / args.profile
    agents = baselines.load_agents(data / "rl_all_agents.csv")
    meta = json.loads((data / "rl_all.json").read_text())
    print(f"{'method':6s} {'seeds':>5s} {'failed':>6s} {'timesteps':>10s} {'train CPU s':>11s} "
          f"{'check CPU s':>11s} {'checks':>7s}")
    for m, g in agents.groupby("method", sort=False):
        print(f"{m:6s} {len(g):5d} {int((~g['solved']).sum()):6d} "
              f"{int(g['timesteps'].median()):10,d} {g['train_seconds'].sum():11.1f} "
              f"{g['check_seconds'].sum():11.2f} "
              f"{g['check_seconds'].sum() / g['train_seconds'].sum():7.2%}")
    train, check = agents["train_seconds"].sum(), agents["check_seconds"].sum()
    wall = meta["wall_seconds"]
    print(f"{'all':6s} {len(agents):5d} {int((~agents['solved']).sum()):6d} {'':10s} "
          f"{train:11.1f} {check:11.2f} {check / train:7.2%}")
    print(f"wall {wall:.0f} s ({wall / 60:.1f} min) for {train + check:.0f} CPU s: "
          f"{(train + check) / wall:.2f} cores busy on average")

    kept = agents[agents["kept"] & (agents["method"] == "PPO")].iloc[0]
    path = data / "rl_all_models" / f"PPO_seed{kept['seed']}.zip"
    model = baselines.algorithm("PPO").load(path, device="cpu")
    params, activation = baselines.export_actor(model)
    baselines.solve_check(params, activation, 1, 0)  # compile
    t0 = time.perf_counter()
    ours = baselines.solve_check(params, activation, 100, 1)
    t_ours = time.perf_counter() - t0
    env = gym.make("CartPole-v1")
    env.reset(seed=1)
    t0 = time.perf_counter()
    theirs, _ = evaluate_policy(model, env, n_eval_episodes=100, deterministic=True,
                                return_episode_rewards=True)
    t_sb3 = time.perf_counter() - t0
    print(f"\nsolve check, PPO seed {kept['seed']}, 100 episodes   seconds   x SB3")
    print(f"SB3 evaluate_policy on gymnasium          {t_sb3:9.3f}   {1:5.0f}  "
          f"(mean return {np.mean(theirs):.1f})")
    print(f"engine (sigqd_utils.baselines.solve_check) {t_ours:8.4f}   {t_sb3 / t_ours:5.0f}  "
          f"(mean return {ours.mean():.1f})")


if __name__ == "__main__":
    main()
