"""Signature cost per CVT-Sig generation, and the split of a QD generation.

    python benchmarks/signature.py [--generations 200]

(1) iisignature's own batch throughput on 501-point depth-3 paths vs
sigqd_utils.core.signature on a real training batch (30 agents x 3 rollouts, trimmed
to the longest episode); (2) per environment, the same batch's signatures by the
kernel and by iisignature (the same bits, checked), per path and as a ratio; (3) for
ME-Last and CVT-Sig, the time per generation in rollouts, signatures and pyribs
(ask + tell), measured on a short run; (4) where pysiglib is installed (``make peers``'
venv: ``.venv-peers/bin/python benchmarks/signature.py``), the peers' descriptor batch
by the kernel and by pysiglib on one and two threads, in turn in this process, round after
round: a call takes 1-3 ms, which moves by up to 2x from one process to the next, so the
comparison is paired here rather than across the peers' processes.
"""

from __future__ import annotations

import argparse
import time

import iisignature
import numpy as np

from sigqd_utils.core.rollout import Physics, rollout
from sigqd_utils.core.signature import augment, signature
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import ENVIRONMENTS, environment
from sigqd_utils.methods import cvt, qd


def per_call(fn, repeat=20):
    fn()
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat


def by_environment(env_id: str, rng) -> tuple[float, float, float]:
    """One CVT-Sig generation's batch on ``env_id`` (30 random agents x 3 rollouts):
    (kernel us, iisignature us per path, mean episode length); the two outputs equal."""
    env = environment(env_id)
    mlp = MLP(n_inputs=env.obs_dim, n_outputs=env.n_actions)
    out = rollout(mlp, rng.normal(0, 0.3, (30, mlp.n_params)), Physics.default(env),
                  rollouts=3, keep_paths=True)
    paths, lengths = out.paths[:, 0], out.lengths[:, 0]
    ours, theirs = (signature(paths, lengths, 3, env=env, backend=b)
                    for b in ("sigqd", "iisignature"))
    assert np.array_equal(ours, theirs), env_id
    n = lengths.size
    return (per_call(lambda: signature(paths, lengths, 3, env=env)) / n * 1e6,
            per_call(lambda: signature(paths, lengths, 3, env=env, backend="iisignature"))
            / n * 1e6, float(lengths.mean()))


def generation_split(kind, generations):
    config = qd.QDConfig(kind=kind, generations=generations, cvt_samples=20000)
    centroids = cvt.cvt_centroids(config, progress=False) if kind == "cvt_sig" else None
    sched = qd.make_scheduler(config, centroids)
    mlp = MLP()
    t = dict(rollouts=0.0, signatures=0.0, pyribs=0.0)
    for g in range(generations):
        t0 = time.perf_counter()
        sols = sched.ask()
        t1 = time.perf_counter()
        out = rollout(mlp, sols, rollouts=3, seed=qd.generation_seed(0, g), keep_paths=True)
        t2 = time.perf_counter()
        meas = qd.descriptors(config, out)
        t3 = time.perf_counter()
        sched.tell(out.returns[:, 0].mean(1), meas)
        t4 = time.perf_counter()
        if g >= 5:  # skip compilation
            t["pyribs"] += (t1 - t0) + (t4 - t3)
            t["rollouts"] += t2 - t1
            t["signatures"] += t3 - t2
    n = generations - 5
    return {k: v / n * 1e3 for k, v in t.items()}


def against_pysiglib(rounds: int = 5, calls: int = 101) -> dict | None:
    """The peers' descriptor batch (``peers.descriptor_inputs``: 90 committed CVT-Sig
    rollouts, 501 points, 5 channels) by the kernel and by pysiglib (1 and 2 threads), one
    after another in each round: {name: [median ms of ``calls`` calls, per round]}; None
    without pysiglib."""
    try:
        import pysiglib
    except ImportError:
        return None
    from peers import descriptor_inputs
    paths, lengths, x = descriptor_inputs()
    calls_of = {"kernel": lambda: signature(paths, lengths, 3),
                "pysiglib, 1 thread": lambda: pysiglib.sig(x, 3, n_jobs=1),
                "pysiglib, 2 threads": lambda: pysiglib.sig(x, 3, n_jobs=2)}
    medians = {name: [] for name in calls_of}
    for fn in calls_of.values():
        fn()
    for _ in range(rounds):
        for name, fn in calls_of.items():
            clocks = []
            for _ in range(calls):
                t0 = time.perf_counter()
                fn()
                clocks.append(time.perf_counter() - t0)
            medians[name].append(float(np.median(clocks)) * 1e3)
    return medians


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=200)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(0, 0.01, (90, 501, 5)), axis=1)
    base = per_call(lambda: iisignature.sig(x, 3)) / 90
    mlp = MLP()
    params = rng.normal(0, 0.3, (30, mlp.n_params))
    out = rollout(mlp, params, rollouts=3, keep_paths=True)
    ours = per_call(lambda: signature(out.paths[:, 0], out.lengths[:, 0], 3)) / 90
    full = per_call(lambda: iisignature.sig(augment(out.paths[:, 0], out.lengths[:, 0]), 3)) / 90
    print(f"{'signature, depth 3, per path':60s} {'us':>8s}")
    print(f"{'iisignature.sig on 501-point paths (batch of 90)':60s} {base * 1e6:8.1f}")
    print(f"{'augment + iisignature on the padded 501 points':60s} {full * 1e6:8.1f}")
    print(f"{'sigqd signature(), trimmed to the longest episode':60s} {ours * 1e6:8.1f}"
          f"   (episodes of mean length {out.lengths.mean():.0f})")
    print()
    print(f"{'one CVT-Sig generation, us per path':28s} {'kernel':>8s} {'iisignature':>12s} "
          f"{'ratio':>6s}  episodes")
    for env_id in ENVIRONMENTS:
        k, ii, mean = by_environment(env_id, rng)
        print(f"{env_id:28s} {k:8.1f} {ii:12.1f} {ii / k:5.1f}x  mean length {mean:.0f}")
    print()
    print(f"{'QD generation (30 offspring x 3 rollouts), ms':40s} {'rollouts':>9s} "
          f"{'signatures':>10s} {'pyribs':>8s} {'total':>8s}")
    for kind in ("me_last", "cvt_sig"):
        t = generation_split(kind, args.generations)
        print(f"{kind + f' (first {args.generations} gens)':40s} {t['rollouts']:9.2f} "
              f"{t['signatures']:10.2f} {t['pyribs']:8.2f} {sum(t.values()):8.2f}")
    print()
    medians = against_pysiglib()
    if medians is None:
        print("pysiglib is not installed here: .venv-peers/bin/python benchmarks/signature.py "
              "compares it")
        return
    kernel = np.array(medians["kernel"])
    print(f"{'descriptor batch (peers), median ms per round':44s} {'rounds':>30s}  "
          f"{'over the kernel':>16s}")
    for name, ms in medians.items():
        ratio = np.array(ms) / kernel
        print(f"{name:44s} {' '.join(f'{m:5.2f}' for m in ms):>30s}  "
              f"{ratio.min():6.2f}-{ratio.max():.2f}x")


if __name__ == "__main__":
    main()
