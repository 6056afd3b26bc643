"""What a population's return grids cost on this machine, idle: any population file.

    python benchmarks/return_grids.py --profile acrobot \
        data/acrobot/cvt_sig_fit/seed_0/cvt_sig_fit.npz [FILE ...] [--rollouts 1]

Times ``robustness.evaluate`` of each population on the profile's challenge grid (the one
its ``return_grids.npz`` records) on every numba thread, with ``--rollouts`` episodes per
cell (1 for a quick rate: the cost is linear in them), and prints wall and CPU seconds and
the CPU seconds scaled to the profile's own rollouts per cell. The pipeline's jobs run one
numba thread each, two at a time, so their run records' seconds are CPU seconds of one
thread: set them beside the last column. Run records measured while the machine was
shared overstate the idle cost; this says by how much.

``--joint`` times instead, side by side in one run and with the profile's rollouts, the
joint return grid as the calibrated challenge makes it (``robustness.joint_return_grid``:
only the agents that can still be a cell's best play all their rollouts) against every
agent's return grids and their maximum, checks that the two are bit for bit equal and
prints the ratio; ``--calibrated`` uses the profile's calibrated grid (step 10's).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sigqd_utils.core.population import Population
from sigqd_utils.evaluation import calibration
from sigqd_utils.evaluation.robustness import (
    evaluate,
    evaluate_population,
    joint_return_grid,
    load_return_grids,
)
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT, machine_kind, read_json


def joint_against_full(files, grid, rollouts: int) -> None:
    """Each population's joint return grid, pruned and in full, timed in turn."""
    print(f"{'population':60s} {'agents':>6s} {'full s':>7s} {'joint s':>7s} {'ratio':>6s} same")
    for file in files:
        pop = Population.load(file)
        one = pop.subset(np.arange(1))  # compile both kernels before either is timed
        evaluate_population(one, grid, rollouts=1)
        joint_return_grid(one, grid, rollouts=1)
        t0 = time.perf_counter()
        full = evaluate_population(pop, grid, rollouts).max(axis=0)
        t1 = time.perf_counter()
        joint = joint_return_grid(pop, grid, rollouts)
        t2 = time.perf_counter()
        same = np.array_equal(full.view(np.int64), joint.view(np.int64))
        print(f"{file:60s} {len(pop):6d} {t1 - t0:7.1f} {t2 - t1:7.1f} "
              f"{(t1 - t0) / (t2 - t1):6.2f} {'bit for bit' if same else 'DIFFERENT'}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help="population files (.npz)")
    ap.add_argument("--profile", default="paper", help="whose challenge grid and rollouts")
    ap.add_argument("--rollouts", type=int, default=1, help="episodes per cell to time")
    ap.add_argument("--joint", action="store_true", help="joint return grid against the full")
    ap.add_argument("--calibrated", action="store_true", help="on step 10's calibrated grid")
    args = ap.parse_args(argv)
    data = ROOT / "data" / args.profile
    _, grid = load_return_grids(data / "return_grids.npz")
    if args.calibrated:
        grid = calibration.calibrated_grid(read_json(data / layout.CHALLENGE_RECORD))
    rollouts = json.loads((data / "return_grids.json").read_text())["rollouts"]
    if args.joint:
        print(f"{machine_kind()}; profile {args.profile}, {grid.shape[0]} x {grid.shape[1]} "
              f"cells{' (calibrated)' if args.calibrated else ''}, {rollouts} rollouts")
        return joint_against_full(args.files, grid, rollouts)
    print(f"{machine_kind()}; profile {args.profile}, {grid.shape[0]} x {grid.shape[1]} cells, "
          f"{args.rollouts} rollout(s) timed, scaled to {rollouts}")
    print(f"{'population':60s} {'agents':>6s} {'wall s':>7s} {'CPU s':>7s} "
          f"{f'CPU s x {rollouts}':>10s}")
    for file in args.files:
        pop = Population.load(file)
        evaluate(pop.mlp(), pop.params[:1], grid, rollouts=1)  # compile
        t0, c0 = time.perf_counter(), time.process_time()
        evaluate(pop.mlp(), pop.params, grid, rollouts=args.rollouts)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(f"{file:60s} {len(pop):6d} {wall:7.1f} {cpu:7.1f} "
              f"{cpu * rollouts / args.rollouts:10.0f}")


if __name__ == "__main__":
    main()
