"""Does RL-All depend on the CPU's instruction set? One machine, PyTorch's kernels forced.

    python benchmarks/rl_cpu.py [--timesteps 20000] [--methods PPO,A2C,TRPO,ARS]

RL-All trained on an AMD EPYC (Zen 4) differs in every agent from RL-All trained on an
Intel Xeon (AVX-512). PyTorch dispatches its CPU kernels by the instruction set it finds
(``ATEN_CPU_CAPABILITY`` forces one: default, avx2, avx512) and MKL may pick code paths
by CPU (``MKL_CBWR=COMPATIBLE`` asks for reproducible results across CPUs). This trains
each method's seed-0 agent for ``--timesteps`` (``baselines.train_agent``, as step 04 does)
in a fresh process under every combination, and compares the exported weights: identical,
or the largest difference. A setting under which the three capabilities agree is the one
that could make RL-All the same on any CPU kind. Writes benchmarks/results/rl_cpu.json,
with each setting's weights' sha256: the same command on another CPU kind says whether any
setting gives the same agents there.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import os
import subprocess
import sys

import numpy as np

from sigqd_utils.plumbing.provenance import ROOT, machine_kind, write_json

CAPABILITIES = ("default", "avx2", "avx512")
CBWR = (None, "COMPATIBLE")
TRAIN = """
import sys, numpy as np, torch
from sigqd_utils.methods import baselines
method, steps, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
r = baselines.train_agent(method, 0, baselines.TrainConfig(timestep_cap=steps,
                                                           chunk_timesteps=steps))
np.save(out, r["params"])
print(torch.backends.cpu.get_cpu_capability())
"""


def train(method: str, steps: int, capability: str, cbwr: str | None, out: str) -> str:
    env = dict(os.environ, ATEN_CPU_CAPABILITY=capability, OMP_NUM_THREADS="1")
    env.pop("MKL_CBWR", None)
    if cbwr:
        env["MKL_CBWR"] = cbwr
    done = subprocess.run([sys.executable, "-c", TRAIN, method, str(steps), out], env=env,
                          capture_output=True, text=True, check=True)
    return done.stdout.strip().splitlines()[-1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=20_000)
    ap.add_argument("--methods", default="PPO,A2C,TRPO,ARS")
    args = ap.parse_args(argv)
    out_dir = ROOT / "build" / "rl_cpu"
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for method in args.methods.split(","):
        params = {}
        for cap, cbwr in itertools.product(CAPABILITIES, CBWR):
            path = str(out_dir / f"{method}_{cap}_{cbwr}.npy")
            used = train(method, args.timesteps, cap, cbwr, path)
            params[(cap, cbwr)] = np.load(path)
            print(f"{method:5s} ATEN_CPU_CAPABILITY={cap:8s} MKL_CBWR={cbwr or '-':10s} "
                  f"(torch used {used})", flush=True)
        for cbwr in CBWR:  # under one MKL setting, do the three capabilities agree?
            same = [np.array_equal(params[(a, cbwr)], params[(b, cbwr)])
                    for a, b in itertools.combinations(CAPABILITIES, 2)]
            print(f"  MKL_CBWR={cbwr or '-':10s} default=avx2 {same[0]}, default=avx512 "
                  f"{same[1]}, avx2=avx512 {same[2]}", flush=True)
            rows.append(dict(method=method, mkl_cbwr=cbwr or "", all_capabilities_agree=all(
                same), pairs=dict(zip(["default=avx2", "default=avx512", "avx2=avx512"],
                                      same))))
        ref = params[("default", None)]
        for (cap, cbwr), p in params.items():
            diff = float(np.abs(p - ref).max())
            rows.append(dict(method=method, capability=cap, mkl_cbwr=cbwr or "",
                             weights_sha256=hashlib.sha256(p.tobytes()).hexdigest(),
                             identical_to_default=bool(np.array_equal(p, ref)),
                             weights_differing=int((p != ref).sum()), n_weights=int(p.size),
                             max_abs_difference=diff))
            print(f"  {cap:8s} {cbwr or '-':10s} identical to default/-: "
                  f"{np.array_equal(p, ref)} ({int((p != ref).sum())} of {p.size} weights "
                  f"differ, max {diff:.3g})", flush=True)
    write_json(ROOT / "benchmarks" / "results" / "rl_cpu.json",
               dict(cpu=machine_kind(), timesteps=args.timesteps, rows=rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
