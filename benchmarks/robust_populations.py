"""Where step 09's time goes, from its jobs' run records.

    python benchmarks/robust_populations.py [--profile paper]

Reads the run records its jobs left (``data/<profile>/stepping_stones/seed_<k>/runs/``,
``randomised/seed_<k>/runs/``, ``randomised/runs/ppo_dr.json``; git-ignored: they exist
where the step ran) and writes ``benchmarks/results/robust_populations_<profile>.md``:
seconds per part and seed (PPO: one core per agent, two agents at a time on this
machine's pool; QD runs: wall seconds on both cores), with the environment steps of the
robustness-aware runs.
"""

from __future__ import annotations

import argparse
import json

import pandas as pd

from sigqd_utils.evaluation import table
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT, RUNS, write_text

RESULTS = ROOT / "benchmarks" / "results"


def collect(profile: str) -> pd.DataFrame:
    data = layout.profile_dir(profile)
    rows = []
    for record in sorted((data / layout.STEPPING_STONES).glob(f"seed_*/{RUNS}/*.json")):
        seconds = json.loads(record.read_text())["seconds"]
        rows.append(dict(part="stepping stones (PPO, per agent)", seed=record.parts[-3],
                         job=record.stem, agents=len(seconds), seconds=sum(seconds),
                         env_steps=float("nan")))
    for record in sorted((data / layout.RANDOMISED).glob(f"seed_*/{RUNS}/*.json")):
        facts = json.loads(record.read_text())
        rows.append(dict(part="robustness-aware QD", seed=record.parts[-3], job=record.stem,
                         agents=float("nan"), seconds=facts["wall_seconds"],
                         env_steps=facts.get("env_steps", float("nan"))))
    pool = data / layout.RANDOMISED / RUNS / "ppo_dr.json"
    if pool.exists():
        seconds = json.loads(pool.read_text())["seconds"]
        rows.append(dict(part="PPO-DR (per agent)", seed="-", job="ppo_dr", agents=len(seconds),
                         seconds=sum(seconds), env_steps=float("nan")))
    if not rows:
        raise SystemExit(f"profile {profile}: no run records of step 09 in this checkout")
    return pd.DataFrame(rows)


def markdown(profile: str, jobs: pd.DataFrame) -> str:
    parts = jobs.groupby("part", sort=False).agg(jobs=("job", "size"),
                                                 seeds=("seed", "nunique"),
                                                 seconds=("seconds", "sum"))
    parts["seconds per seed"] = parts["seconds"] / parts["seeds"]
    return "\n".join([f"# Step 09's jobs, profile {profile}", "",
                      table.markdown(parts.rename_axis("part")), "",
                      "Seconds from the jobs' run records: PPO agents are one torch thread "
                      "each, two at a time on this machine's pool (the step's wall time is "
                      "about half their sum); the QD runs' wall time on both cores.", ""])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    args = ap.parse_args(argv)
    text = markdown(args.profile, collect(args.profile))
    write_text(RESULTS / f"robust_populations_{args.profile}.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
