"""Cost of a seed study, per seed and per part, from the jobs' own records.

    python benchmarks/study.py [--profile paper]

Reads ``data/<profile>/seeds/seed_<k>/<kind>_profiles.json`` (the seconds each
job spent: k-means centroids, evolution split into engine rollouts,
descriptors (CVT-Sig: the signatures) and pyribs, robustness profiles) and the
wall time of step 07 from the pipeline's stamp. Jobs ran two at a time on the
local pool, one numba thread each, so the CPU seconds of a seed are the sum
of its two jobs and the wall time is about half the sum over seeds.
"""

from __future__ import annotations

import argparse
import json

from sigqd_utils import pipeline, study

PARTS = ("centroids", "evolution_rollouts", "evolution_descriptors", "evolution_pyribs",
         "robustness")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    profile = ap.parse_args().profile
    cfg = pipeline.load_profile(profile)
    data_dir, figures_dir = pipeline.dirs_for(profile, cfg)
    p = pipeline.step_parameters(cfg, "07_seeds", profile, data_dir, figures_dir)
    settings = study.StudySettings(seed=p["seed"], episode=p["episode"],
                                   objective=p["objective"], me_last=p["me_last"],
                                   cvt_sig=p["cvt_sig"], **p["robustness"])
    t = study.timings(settings, p["seeds"], data_dir / "seeds")
    if t.empty:
        raise SystemExit(f"no finished seed-study jobs in {data_dir / 'seeds'}: run step 07")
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
    stamp = pipeline.read_stamp(data_dir / "stamps" / "07_seeds.json")
    if stamp:
        print(f"step 07 wall time: {stamp['seconds']:.0f} s "
              f"({stamp['seconds'] / 60:.1f} min) for {t['seed'].nunique()} seeds; sum of "
              f"the jobs' seconds {t['total'].sum():.0f}")
    print(json.dumps({"shares_of_job_time": (t[list(PARTS)].sum() / t["total"].sum())
                      .round(3).to_dict()}))


if __name__ == "__main__":
    main()
