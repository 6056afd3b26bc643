"""The environment interface's cost: this engine against the one before it, in one run.

    python benchmarks/interface.py [--before 13ededb] [--repeats 5]

Issue 16 moved CartPole behind ``envs.base.Environment``: one generic episode loop
(``engine.episode``) that each environment's kernel inlines. This benchmark checks out
the commit before that change (``--before``, the flat package) into a temporary folder
under another package name, and times both engines alternately in this process on the
same batches: the robustness batch (48 agents x 400 cells x 10 rollouts, no paths) and the
training batch (30 agents x 3 rollouts, paths kept). Both must return the same returns
(checked first); the table gives steps per second, best of ``--repeats``, and the ratio.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sigqd_utils import MLP, Grid, rollout
from sigqd_utils.plumbing.provenance import ROOT, machine_kind


def old_package(rev: str, where: Path):
    """The flat package of ``rev`` importable as ``sigqd_old`` (its imports are relative)."""
    out = subprocess.run(["git", "archive", rev, "sigqd_utils"], cwd=ROOT, capture_output=True,
                         check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(where)], input=out, check=True)
    shutil.move(where / "sigqd_utils", where / "sigqd_old")
    sys.path.insert(0, str(where))
    return (importlib.import_module("sigqd_old.rollout"),
            importlib.import_module("sigqd_old.policy"),
            importlib.import_module("sigqd_old.robustness"))


def best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="13ededb", help="the commit before the interface")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        old_rollout, old_policy, old_robustness = old_package(args.before, Path(tmp))
        params = np.random.default_rng(0).normal(0, 0.3, (48, MLP().n_params))
        batches = {
            "robustness batch 48x400x10": (
                lambda: rollout(MLP(), params, Grid().physics(), rollouts=10),
                lambda: old_rollout.rollout(old_policy.MLP(), params,
                                            old_robustness.Grid().physics(), rollouts=10)),
            "training batch 30x3, paths": (
                lambda: rollout(MLP(), params[:30], rollouts=3, seed=1, keep_paths=True),
                lambda: old_rollout.rollout(old_policy.MLP(), params[:30], rollouts=3,
                                            seed=1, keep_paths=True)),
        }
        print(f"{machine_kind()}; this checkout against {args.before}, best of {args.repeats}")
        print(f"{'batch':30s} {'before Msteps/s':>16s} {'after Msteps/s':>15s} "
              f"{'after/before':>13s}")
        for name, (new, old) in batches.items():
            a, b = new(), old()  # compile, and check: the same returns, step for step
            assert np.array_equal(a.returns, b.returns) and np.array_equal(a.lengths, b.lengths)
            steps = a.lengths.sum()
            reps = args.repeats * (20 if "training" in name else 1)
            t_old, t_new = best(old, reps), best(new, reps)
            print(f"{name:30s} {steps / t_old / 1e6:16.2f} {steps / t_new / 1e6:15.2f} "
                  f"{t_old / t_new:13.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
