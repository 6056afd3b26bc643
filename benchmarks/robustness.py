"""Return grids of a profile's three populations: time, steps/s, naive estimate.

    python benchmarks/robustness.py [--profile paper] [--naive-seconds 5]

Times ``robustness.evaluate_population`` on every population of
``data/<profile>/`` (20 x 20 cells, 10 rollouts, the profile's protocol) on
one core and on all cores, counts the steps it took, and sets beside it the
time the naive loop (one gymnasium env, numpy MLP) would take for the same
steps at the rate measured in this run.
"""

from __future__ import annotations

import argparse
import json
import time

import numba
import numpy as np
from engine import naive_loop

from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.core.rollout import rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.evaluation.robustness import Grid, evaluate_population
from sigqd_utils.plumbing.provenance import ROOT


def steps_of(pop, grid, episode):
    """Steps the return grids take: every episode's length (fixed_horizon: 500 each)."""
    total = 0
    for mlp, idx in pop.groups():
        out = rollout(mlp, pop.params[idx], grid.physics(), rollouts=10, seed=0,
                      episode=episode)
        total += int(out.lengths.sum())
    return total


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--naive-seconds", type=float, default=5.0)
    args = ap.parse_args()
    data = ROOT / "data" / args.profile
    episode = json.loads((data / "return_grids.json").read_text())["episode"]
    grid = Grid()
    pops = {k: Population.load(data / k) for k in NAMES}
    naive = naive_loop(MLP(), pops["me_last"].params, args.naive_seconds)
    cores = numba.config.NUMBA_NUM_THREADS
    evaluate_population(pops["rl_all"], grid, 1, 0, episode)  # compile both activations
    print(f"profile {args.profile} (episode={episode}); naive loop {naive:,.0f} steps/s")
    print(f"{'population':10s} {'agents':>6s} {'steps':>13s} {'1 core s':>9s} "
          f"{f'{cores} cores s':>9s} {'steps/s':>11s} {'naive s (est.)':>15s} {'x naive':>8s}")
    totals = np.zeros(4)
    for key, pop in pops.items():
        steps = steps_of(pop, grid, episode)
        times = []
        for threads in (1, cores):
            numba.set_num_threads(threads)
            t0 = time.perf_counter()
            evaluate_population(pop, grid, 10, 0, episode)
            times.append(time.perf_counter() - t0)
        numba.set_num_threads(cores)
        totals += (steps, *times, steps / naive)
        print(f"{NAMES[key]:10s} {len(pop):6d} {steps:13,d} {times[0]:9.1f} {times[1]:9.1f} "
              f"{steps / times[1]:11,.0f} {steps / naive:15,.0f} {steps / naive / times[1]:8.0f}")
    print(f"{'all':10s} {sum(map(len, pops.values())):6d} {int(totals[0]):13,d} "
          f"{totals[1]:9.1f} {totals[2]:9.1f} {totals[0] / totals[2]:11,.0f} "
          f"{totals[3]:15,.0f} {totals[3] / totals[2]:8.0f}")


if __name__ == "__main__":
    main()
