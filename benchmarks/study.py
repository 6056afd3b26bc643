"""Cost of a seed study, per seed and per part, from the jobs' own records.

    python benchmarks/study.py [--profile paper]

Reads the jobs' run records, ``data/<profile>/seeds/seed_<k>/runs/<kind>_profiles.json``
(the seconds each job spent in this checkout: k-means centroids, evolution split
into engine rollouts, descriptors (CVT-Sig: the signatures) and pyribs,
robustness profiles). The
jobs ran two at a time on the local pool, one numba thread each, so the
seconds of a seed are the sum of its two jobs and the study's wall time is
about half the sum over all jobs.
"""

from __future__ import annotations

import argparse
import json

from sigqd_utils.analysis import study
from sigqd_utils.plumbing import layout
from sigqd_utils.workflow import pipeline
from sigqd_utils.workflow.steps import CHECKOUT

PARTS = ("centroids", "evolution_rollouts", "evolution_descriptors", "evolution_pyribs",
         "robustness")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    profile = ap.parse_args().profile
    cfg = CHECKOUT.load_profile(profile)
    data_dir, figures_dir = CHECKOUT.dirs_for(profile, cfg)
    p = pipeline.Pipeline().step_parameters(cfg, "07_seeds", profile, data_dir, figures_dir)
    settings = study.StudySettings.from_parameters(p)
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


if __name__ == "__main__":
    main()
