"""CVT-Sig against CVT-Sig-fit on each environment's profile, one seed: cells occupied and best
objective, in one run.

    python benchmarks/cvt_fit.py [--warm-up 100] [--profile paper acrobot ...]

For each profile: the committed CVT-Sig population of its seed 0 (uniform centroids, the
paper's) beside a run of the same settings and seed on centroids fitted to the signatures of
a warm-up of ``--warm-up`` generations of the paper's CVT-Sig (``methods.cvt_fit``), whose
environment steps the table adds to the run's. A probe for the question "does the uniform
CVT leave most cells unreachable?", not the seed study it asks for. Writes
``benchmarks/results/cvt_fit.json`` and ``.md``; the run's files go to a scratch folder.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from sigqd_utils.core.population import Population
from sigqd_utils.methods import cvt_fit, qd
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import machine_kind, read_run, write_text

RESULTS = Path(__file__).parent / "results"
PROFILES = ("paper", "acrobot", "mountain_car", "pendulum")


def probe(profile: str, warm_up: int, scratch: Path) -> dict:
    """One profile's CVT-Sig (committed) against CVT-Sig-fit (run here) -> a table row."""
    data = layout.profile_dir(profile)
    base = Population.load(data / "cvt_sig")
    config = qd.QDConfig.from_record(base.meta["parameters"], kind="cvt_sig_fit",
                                     warm_up=warm_up)
    uniform = np.load(data / layout.CENTROIDS)
    t0 = time.perf_counter()
    fitted, warm_steps, _ = cvt_fit.fit_centroids(config, uniform)
    fit_s = time.perf_counter() - t0
    pop = qd.run(config, scratch / profile, name="cvt_sig_fit", centroids=fitted,
                 progress=False, keep_main=False)
    run = read_run(scratch / profile, "cvt_sig_fit") or {}
    return dict(profile=profile, env=config.env, centroids=config.centroids,
                cvt_sig_cells=cvt_fit.occupied(base.descriptors, uniform),
                cvt_sig_fit_cells=cvt_fit.occupied(pop.descriptors, fitted),
                cvt_sig_best=float(base.objective.max()),
                cvt_sig_fit_best=float(pop.objective.max()),
                cvt_sig_fit_mean=float(pop.objective.mean()),
                cvt_sig_mean=float(base.objective.mean()),
                warm_up_generations=warm_up, warm_up_env_steps=warm_steps,
                run_env_steps=int(run.get("env_steps", 0)),
                fit_seconds=round(fit_s, 1), run_seconds=round(run.get("wall_seconds", 0), 1))


def markdown(rows: list[dict], cpu: str, warm_up: int) -> str:
    lines = ["| environment | CVT-Sig cells | CVT-Sig-fit cells | best objective (CVT-Sig / fit) | "
             "mean objective (CVT-Sig / fit) | warm-up steps | fit s + run s |",
             "|---|---:|---:|---|---|---:|---|"]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['cvt_sig_cells']} of {r['centroids']} | {r['cvt_sig_fit_cells']} "
            f"of {r['centroids']} | {r['cvt_sig_best']:.1f} / {r['cvt_sig_fit_best']:.1f} | "
            f"{r['cvt_sig_mean']:.1f} / {r['cvt_sig_fit_mean']:.1f} | "
            f"{r['warm_up_env_steps']:,} | {r['fit_seconds']} + {r['run_seconds']} |")
    return "\n".join(lines) + (
        f"\n\nSeed 0 of each profile, one run (an anecdote, not the seed study); CVT-Sig-fit's "
        f"centroids from a {warm_up}-generation warm-up; {cpu}, 2 cores "
        f"(`python benchmarks/cvt_fit.py --warm-up {warm_up}`).\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warm-up", type=int, default=100, help="warm-up generations")
    ap.add_argument("--profile", nargs="+", default=list(PROFILES))
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for profile in args.profile:
            rows.append(probe(profile, args.warm_up, Path(tmp)))
            print(json.dumps(rows[-1]), flush=True)
    cpu = machine_kind()
    write_text(RESULTS / "cvt_fit.json", json.dumps(dict(cpu=cpu, rows=rows), indent=1) + "\n")
    write_text(RESULTS / "cvt_fit.md", markdown(rows, cpu, args.warm_up))
    print(markdown(rows, cpu, args.warm_up))


if __name__ == "__main__":
    main()
