"""Cost of a seed study, per seed and per part, from the jobs' own records.

    python benchmarks/study.py [--profile paper] [--rerun SEED [SEED ...]]

``--rerun SEED ...``: compute those study seeds' jobs again, as step 07 does (two local
processes, one numba thread each), into the git-ignored ``data/scratch/study_rerun/``,
print their wall time and whether their populations and return grids equal the committed
ones: the cost of those seeds with this checkout, without touching the study
(``--rerun $(seq 1 9)``: the whole study's extra seeds, as step 07 would run them).

Reads the jobs' run records, ``data/<profile>/seeds/seed_<k>/runs/<kind>_return_grids.json``
(the seconds each job spent in this checkout: k-means centroids, evolution split
into engine rollouts, descriptors (CVT-Sig: the signatures) and pyribs,
return grids). The
jobs ran two at a time on the local pool, one numba thread each, so the
seconds of a seed are the sum of its two jobs and the study's wall time is
about half the sum over all jobs.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time

import numpy as np

from sigqd_utils.analysis import study
from sigqd_utils.plumbing import layout, parallel
from sigqd_utils.plumbing.provenance import ROOT
from sigqd_utils.workflow import pipeline
from sigqd_utils.workflow.steps import CHECKOUT

PARTS = ("centroids", "evolution_rollouts", "evolution_descriptors", "evolution_pyribs",
         "robustness")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--rerun", type=int, nargs="+", metavar="SEED",
                    help="compute these study seeds' jobs again in a scratch folder")
    args = ap.parse_args()
    profile = args.profile
    cfg = CHECKOUT.load_profile(profile)
    data_dir, figures_dir = CHECKOUT.dirs_for(profile, cfg)
    p = pipeline.Pipeline().step_parameters(cfg, "07_seeds", profile, data_dir, figures_dir)
    settings = study.StudySettings.from_parameters(p)
    if args.rerun is not None:
        return rerun(settings, args.rerun, data_dir)
    t = study.timings(settings, p["seeds"], data_dir / layout.SEEDS)
    if t.empty:
        raise SystemExit(f"no seed-study job ran in this checkout ({data_dir / layout.SEEDS}): "
                         f"run step 07")
    t["evolution_other"] = t["evolution"] - t[["evolution_rollouts", "evolution_descriptors",
                                               "evolution_pyribs"]].sum(axis=1)
    t["total"] = t["centroids"] + t["evolution"] + t["robustness"]
    cols = ["agents", *PARTS, "evolution_other", "total"]
    per_pop = t.groupby("population", sort=False)[cols].mean()
    print(f"profile {profile} ({p['episode']}): {t['seed'].nunique()} extra seeds, "
          f"mean CPU seconds per job (one numba thread each)")
    print(per_pop.round(1).to_string())
    per_seed = t.groupby("seed")["total"].sum()
    print(f"per seed (both populations): mean {per_seed.mean():.0f} CPU s, "
          f"min {per_seed.min():.0f}, max {per_seed.max():.0f}")
    total = t["total"].sum()
    print(f"all jobs: {total:.0f} s of one core each, about {total / 2 / 60:.1f} min of wall "
          f"time on 2 local processes (the wall time of the run that computed them is in "
          f"its log; a rerun of step 07 skips them)")
    print(json.dumps({"shares_of_job_time": (t[list(PARTS)].sum() / t["total"].sum())
                      .round(3).to_dict()}))


def rerun(settings: study.StudySettings, seeds: list[int], data_dir) -> None:
    """Those seeds' jobs again (two processes, one thread each) -> wall time, and a
    comparison of every population and return grid with the committed study's."""
    if settings.seed in seeds:
        raise SystemExit(f"--rerun takes extra seeds of the study, not its main seed "
                         f"{settings.seed}")
    study_dir, scratch = data_dir / layout.SEEDS, ROOT / "data" / layout.SCRATCH / "study_rerun"
    for seed in seeds:
        if not all(study.return_grids_path(study_dir, seed, k).with_suffix(".npz").exists()
                   for k in study.KINDS):
            raise SystemExit(f"seed {seed} has no finished jobs in "
                             f"{study.seed_dir(study_dir, seed)}: pick seeds of the committed "
                             f"study")
    shutil.rmtree(scratch, ignore_errors=True)
    t0 = time.perf_counter()
    with parallel.executor(workers=2) as pool:
        ran = study.run(settings, seeds, scratch, data_dir, executor=pool,
                        threads=study.local_threads(None, 2))
    wall = time.perf_counter() - t0
    for r in sorted(ran, key=lambda r: (r["seed"], r["kind"])):
        total = r["centroids"] + r["evolution"] + r["robustness"]
        print(f"seed {r['seed']} {r['kind']}: {total:.0f} s (centroids {r['centroids']:.0f}, "
              f"evolution {r['evolution']:.0f}, robustness {r['robustness']:.0f}; one thread)")
    print(f"seeds {', '.join(map(str, seeds))}: {len(ran)} jobs in {wall:.0f} s "
          f"({wall / 60:.1f} min) of wall time on 2 processes")
    same = compared = 0
    for seed in seeds:
        for kind in study.KINDS:
            for name, key in ((kind, "params"), (layout.job_return_grids(kind), layout.GRIDS_KEY)):
                mine, theirs = (np.load(study.seed_dir(d, seed) / f"{name}.npz")[key]
                                for d in (scratch, study_dir))
                compared += 1
                if np.array_equal(mine, theirs):
                    same += 1
                else:
                    print(f"  seed {seed} {name}.npz {key}: DIFFERS from the committed "
                          f"{study.seed_dir(study_dir, seed).relative_to(ROOT)}")
    print(f"identical to the committed study: {same} of {compared} arrays "
          f"(populations and return grids)")


if __name__ == "__main__":
    main()
