"""RL-All: where the training time goes, per method, and the solve check's cost.

    python benchmarks/rl.py [--profile paper]

Reads ``data/<profile>/rl_all_agents.csv`` (written by notebook 04) and the run
record ``data/<profile>/runs/rl_all.json`` (the training seconds of this
checkout's run) for the split per method, then times one solve check (100
episodes of a kept agent) with the engine, side by side with SB3's
``evaluate_policy`` on a gymnasium env, the check a researcher would write
first. The output also goes to ``benchmarks/results/rl_<profile>.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time

import gymnasium as gym
import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy

from sigqd_utils.methods import baselines, rl_files
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT, read_run, write_text


def main(args):
    data = ROOT / "data" / args.profile
    agents = rl_files.load_agents(data / layout.rl_agents())
    timings = rl_files.timings(data)
    record = read_run(data, layout.RL)
    if timings is None or record.get("wall_seconds") is None:
        raise SystemExit(f"no RL-All run record in {data / 'runs'}: train it here first "
                         f"(make reproduce PROFILE={args.profile})")
    agents = agents.merge(timings, on=["method", "seed"])
    print(f"{'method':6s} {'seeds':>5s} {'failed':>6s} {'timesteps':>10s} {'train CPU s':>11s} "
          f"{'check CPU s':>11s} {'checks':>7s}")
    for m, g in agents.groupby("method", sort=False):
        print(f"{m:6s} {len(g):5d} {int((~g['solved']).sum()):6d} "
              f"{int(g['timesteps'].median()):10,d} {g['train_seconds'].sum():11.1f} "
              f"{g['check_seconds'].sum():11.2f} "
              f"{g['check_seconds'].sum() / g['train_seconds'].sum():7.2%}")
    train, check = agents["train_seconds"].sum(), agents["check_seconds"].sum()
    wall = record["wall_seconds"]
    print(f"{'all':6s} {len(agents):5d} {int((~agents['solved']).sum()):6d} {'':10s} "
          f"{train:11.1f} {check:11.2f} {check / train:7.2%}")
    print("(timesteps: median over every trained seed, failed ones included)")
    print(f"wall {wall:.0f} s ({wall / 60:.1f} min) for {train + check:.0f} CPU s: "
          f"{(train + check) / wall:.2f} cores busy on average")

    kept = agents[agents["kept"] & (agents["method"] == "PPO")].iloc[0]
    path = data / layout.rl_model("PPO", kept["seed"])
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
    print(f"engine (baselines.solve_check)             {t_ours:8.4f}   {t_sb3 / t_ours:5.0f}  "
          f"(mean return {ours.mean():.1f})")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    args = ap.parse_args()
    with contextlib.redirect_stdout(io.StringIO()) as out:
        main(args)
    print(out.getvalue(), end="")
    write_text(ROOT / "benchmarks" / "results" / f"rl_{args.profile}.md",
               f"# benchmarks/rl.py --profile {args.profile}\n\n```\n{out.getvalue()}```\n")
