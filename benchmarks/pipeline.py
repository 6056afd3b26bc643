"""Where a profile's wall time goes: every step, and inside the long ones, from the run records.

    python benchmarks/pipeline.py [--profile paper]

Reads this checkout's run records (``data/<profile>/runs/``, git-ignored: they
exist after ``make reproduce`` here) and writes what BENCHMARKS.md and the
README quote into ``benchmarks/results/pipeline_<profile>.json`` and ``.md``
(committed), with the machine and revision they were measured on.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import pandas as pd

from sigqd_utils.core.population import NAMES
from sigqd_utils.evaluation import table
from sigqd_utils.methods import rl_files
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT, RUNS, read_json, read_run, write_json, write_text
from sigqd_utils.workflow.steps import CHECKOUT

RESULTS = ROOT / "benchmarks" / "results"


def collect(profile: str) -> dict:
    cfg = CHECKOUT.load_profile(profile)
    data_dir, _ = CHECKOUT.dirs_for(profile, cfg)
    stamps = {s.name: read_json(data_dir / layout.step_record(s.name))
              for s in CHECKOUT.profile_steps(cfg)}  # the steps the profile runs
    missing = [name for name, stamp in stamps.items() if stamp is None]
    if missing:
        raise SystemExit(f"profile {profile}: no run records of {missing} in this checkout: "
                         f"run `make reproduce PROFILE={profile}` first")
    steps = {name: round(stamp["seconds"], 1) for name, stamp in stamps.items()}
    first = next(iter(stamps.values()))
    out = dict(profile=profile, steps=steps, total=round(sum(steps.values()), 1),
               reused={n: bool(s.get("reused")) for n, s in stamps.items()},
               cpu=first["cpu"], git_revision=first["git_revision"],
               env=cfg.get("common", {}).get("env", "CartPole-v1"))
    out["seed_jobs_run"] = seed_jobs_run(data_dir, stamps["07_seeds"])
    for kind in ("me_last", "cvt_sig"):
        run = read_run(data_dir, kind) or {}
        out[kind] = dict(wall_seconds=round(run.get("wall_seconds", float("nan")), 1),
                         **{k: round(v, 1) for k, v in run.get("seconds_split", {}).items()})
    robustness = read_run(data_dir, layout.RETURN_GRIDS) or {}
    out["robustness_seconds"] = {NAMES[k]: round(v, 1)
                                 for k, v in robustness.get("seconds", {}).items()}
    rl = read_run(data_dir, layout.RL)
    if rl is not None and rl.get("wall_seconds") is not None:
        t = rl_files.timings(data_dir)
        per = t.groupby("method", sort=False)[["train_seconds", "check_seconds"]].sum()
        out["rl_all"] = dict(wall_seconds=round(rl["wall_seconds"], 1), seeds_trained=len(t),
                             cpu_seconds={m: dict(train=round(r.train_seconds, 1),
                                                  check=round(r.check_seconds, 2))
                                          for m, r in per.iterrows()})
    return out


def seed_jobs_run(data_dir, stamp: dict) -> int:
    """How many seed-study jobs step 07 computed in its last run (the others were done)."""
    start = time.mktime(time.strptime(stamp["finished"], "%Y-%m-%d %H:%M:%S")) - stamp["seconds"]
    records = (data_dir / layout.SEEDS).glob(f"seed_*/{RUNS}/*_return_grids.json")
    return sum(time.mktime(time.strptime(json.loads(r.read_text())["finished"],
                                         "%Y-%m-%d %H:%M:%S")) >= start - 1 for r in records)


def markdown(facts: dict) -> str:
    steps = pd.DataFrame([facts["steps"]], index=[facts["profile"]]).assign(
        all=facts["total"]).rename_axis("population")
    lines = [f"# Wall time of profile {facts['profile']}", "",
             f"Seconds per step as the pipeline measured them (kernel start included) on "
             f"{facts['cpu']}, revision {facts['git_revision'][:12]}; step 07 computed "
             f"{facts['seed_jobs_run']} seed-study jobs.", "",
             table.markdown(steps.rename_axis("profile")), ""]
    qd = pd.DataFrame({NAMES[k]: facts[k] for k in ("me_last", "cvt_sig")}).T
    lines += ["## QD runs: wall seconds and their split", "",
              table.markdown(qd.rename_axis("population")), ""]
    lines += ["## Return grids, seconds per population", "",
              table.markdown(pd.DataFrame([facts["robustness_seconds"]], index=["seconds"])
                             .rename_axis("")), ""]
    if "rl_all" in facts:
        rl = facts["rl_all"]
        per = pd.DataFrame(rl["cpu_seconds"]).T.rename(columns={
            "train": "training CPU s", "check": "solve-check CPU s"})
        lines += ["## RL-All", "", f"{rl['seeds_trained']} seeds trained in "
                  f"{rl['wall_seconds']:,.0f} s wall; CPU seconds per method over every "
                  f"trained seed:", "", table.markdown(per.rename_axis("method")), ""]
    return "\n".join(lines)


def steps_table() -> str:
    """Seconds per step of every profile measured so far (``pipeline_<profile>.json``)."""
    rows = {}
    for path in sorted(RESULTS.glob("pipeline_*.json")):
        facts = json.loads(path.read_text())
        rows[facts["profile"]] = {"environment": facts.get("env", "CartPole-v1"),
                                  **{k[:2]: v for k, v in facts["steps"].items()},
                                  "all": facts["total"],
                                  "seed jobs computed": facts["seed_jobs_run"],
                                  "CPU": facts["cpu"]}
    order = [p for p in CHECKOUT.profiles() if p in rows]
    frame = pd.DataFrame([rows[p] for p in order], index=order).rename_axis("profile")
    steps = sorted(c for c in frame.columns if c[:2].isdigit())  # a step a profile skips: n/a
    frame = frame[["environment", *steps, "all", "seed jobs computed", "CPU"]]
    return ("# Seconds per step\n\n" + table.markdown(frame) + "\n\nWall clock of each step "
            "(kernel start included) as the pipeline measured it, from the run records of "
            "the last full run of each profile (`python benchmarks/pipeline.py --profile "
            "<profile>`). Step 07 computes only the seed-study jobs not done before (the "
            "column says how many it computed); the others are read.\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    args = ap.parse_args(argv)
    facts = collect(args.profile)
    write_json(RESULTS / f"pipeline_{args.profile}.json", facts)
    text = markdown(facts)
    write_text(RESULTS / f"pipeline_{args.profile}.md", text)
    write_text(RESULTS / "pipeline_steps.md", steps_table())
    print(text)
    print(json.dumps(facts["steps"]), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
