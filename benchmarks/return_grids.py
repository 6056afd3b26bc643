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
"""

from __future__ import annotations

import argparse
import json
import time

from sigqd_utils.core.population import Population
from sigqd_utils.evaluation.robustness import evaluate, load_return_grids
from sigqd_utils.plumbing.provenance import ROOT, machine_kind


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help="population files (.npz)")
    ap.add_argument("--profile", default="paper", help="whose challenge grid and rollouts")
    ap.add_argument("--rollouts", type=int, default=1, help="episodes per cell to time")
    args = ap.parse_args(argv)
    data = ROOT / "data" / args.profile
    _, grid = load_return_grids(data / "return_grids.npz")
    rollouts = json.loads((data / "return_grids.json").read_text())["rollouts"]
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
