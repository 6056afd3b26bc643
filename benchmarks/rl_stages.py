"""Where does RL-All's training part between CPU kinds? A fingerprint after every stage.

    python benchmarks/rl_stages.py [--method PPO] [--timesteps 10000] [--settings default,...]

Trains ``--method``'s seed-0 CartPole agent as step 04 does (``baselines.make_model``, one
torch thread, ``learn`` for ``--timesteps``) in a fresh process per setting, and records
the sha256 (first 12 hex digits) of what each stage produced:

- ``init``: the policy's parameters as SB3 built them (orthogonal initialisation, a QR
  decomposition);
- ``reset``: the vector env's first observations (the rollout buffer's first row);
- ``rollout``: the first rollout buffer (observations, actions, rewards, values, log-probs,
  advantages, returns);
- ``gradient``: the gradients of the first minibatch (``loss.backward``, before clipping);
- ``step``: the parameters after the first optimizer step;
- ``train``: the parameters after the first ``train()`` (every epoch of the first rollout);
- ``final``: the exported actor after ``--timesteps``, hashed as ``rl_cpu.py`` hashes it
  (float64 bytes), so it compares with the Intel Xeon's weights committed there.

A setting is a set of environment variables (``SETTINGS``: ATen's capability, MKL's
conditional numerical reproducibility and instruction sets, numpy's SIMD dispatch, oneDNN's
ISA, glibc's hardware capabilities). Results go into
``benchmarks/results/rl_stages.json`` under this CPU's model name, beside the other kinds'
(the machine kind changes between sessions, so the comparison builds up); the table printed
puts every recorded kind side by side and names, per setting, the first stage where two
kinds part.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from sigqd_utils.plumbing.provenance import ROOT, machine_kind, read_json, write_json

STAGES = ("init", "reset", "rollout", "gradient", "step", "train", "final")
SETTINGS = {
    "default": {},
    "aten_default": {"ATEN_CPU_CAPABILITY": "default"},
    "aten_default_mkl_compatible": {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"},
    "mkl_avx2": {"MKL_ENABLE_INSTRUCTIONS": "AVX2", "MKL_CBWR": "AVX2"},
    "numpy_baseline": {"NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX "
                                                   "AVX512_CNL AVX512_ICL AVX512_SPR"},
    "onednn_avx2": {"ONEDNN_MAX_CPU_ISA": "AVX2"},
    "all_avx2": {"ATEN_CPU_CAPABILITY": "avx2", "MKL_ENABLE_INSTRUCTIONS": "AVX2",
                 "MKL_CBWR": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2",
                 "NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX "
                                             "AVX512_CNL AVX512_ICL AVX512_SPR",
                 "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX512F,-AVX512DQ,-AVX512BW,-AVX512VL"},
}
PROBE = """
import hashlib, json, sys
import numpy as np, torch
from sigqd_utils.methods import baselines

method, steps = sys.argv[1], int(sys.argv[2])
out = {}

def digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        a = a.detach().cpu().numpy() if isinstance(a, torch.Tensor) else np.asarray(a)
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:12]

def params(model):
    return [p for p in model.policy.parameters()]

torch.set_num_threads(1)
model = baselines.make_model(method, 0)
out["init"] = digest(*params(model))
train, optimizer = model.train, model.policy.optimizer
step = optimizer.step

def first_step(*args, **kwargs):
    if "gradient" not in out:
        out["gradient"] = digest(*[p.grad for p in params(model) if p.grad is not None])
        result = step(*args, **kwargs)
        out["step"] = digest(*params(model))
        return result
    return step(*args, **kwargs)

def first_train():
    if "rollout" not in out:
        b = model.rollout_buffer
        out["reset"] = digest(b.observations[0])  # the env's first reset
        out["rollout"] = digest(b.observations, b.actions, b.rewards, b.values, b.log_probs,
                                b.advantages, b.returns)
        train()
        out["train"] = digest(*params(model))
        return
    train()

optimizer.step, model.train = first_step, first_train
model.learn(total_timesteps=steps)
weights, _ = baselines.export_actor(model)
out["final"] = hashlib.sha256(np.asarray(weights).tobytes()).hexdigest()[:12]
out["torch_capability"] = torch.backends.cpu.get_cpu_capability()
print(json.dumps(out))
"""


def probe(method: str, steps: int, setting: dict) -> dict:
    """One training in a fresh process under ``setting`` -> its stages' fingerprints."""
    env = {k: v for k, v in os.environ.items() if k not in set().union(*SETTINGS.values())}
    env.update(setting, OMP_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-c", PROBE, method, str(steps)], env=env,
                          capture_output=True, text=True)
    if done.returncode:
        return dict(error=done.stderr.strip().splitlines()[-1])
    return json.loads(done.stdout.strip().splitlines()[-1])


def first_difference(a: dict, b: dict) -> str:
    """The first stage at which two fingerprint records part ("none" if they agree)."""
    return next((s for s in STAGES if a.get(s) != b.get(s)), "none")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="PPO")
    ap.add_argument("--timesteps", type=int, default=10_000)
    ap.add_argument("--settings", default=",".join(SETTINGS))
    args = ap.parse_args(argv)
    path = ROOT / "benchmarks" / "results" / "rl_stages.json"
    record = read_json(path) or {}
    kind = machine_kind()
    key = f"{args.method}/{args.timesteps}"
    mine = record.setdefault(kind, {}).setdefault(key, {})
    for name in args.settings.split(","):
        mine[name] = dict(env=SETTINGS[name], **probe(args.method, args.timesteps,
                                                      SETTINGS[name]))
        print(f"{name:28s} " + " ".join(f"{s}={mine[name].get(s, '-')}" for s in STAGES)
              + f" (torch: {mine[name].get('torch_capability', mine[name].get('error'))})",
              flush=True)
    write_json(path, record)
    kinds = [k for k in record if key in record[k]]
    print(f"\n{key}: first stage where another kind parts from {kind}")
    for other in kinds:
        if other == kind:
            continue
        for name, fp in mine.items():
            theirs = record[other][key].get(name)
            if theirs is not None:
                print(f"  {other} / {name}: {first_difference(fp, theirs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
