"""Cost of the protocol sweep (issue 11), from its jobs' own run records.

    python benchmarks/protocols.py [--profile paper]

Every job of ``data/<profile>/protocols/`` records the seconds it took when it was
computed in this checkout (a cached rerun does not touch them): the return grids of one
population under one protocol (``return_grids/runs/<job>.json``), a training variant's QD
run (``training/<variant>/runs/<kind>.json``), a seed's return grids under the best
robustness-side variant (``seeds/seed_<k>/runs/<job>.json``). Summed per part of the
sweep into ``benchmarks/results/protocols_<profile>.md``.
"""

from __future__ import annotations

import argparse

from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT, RUNS, read_json, write_text
from sigqd_utils.workflow.steps import CHECKOUT


def part(job: str) -> str:
    """Which part of the sweep a return-grid job of ``return_grids/`` belongs to."""
    key, source, *_ = job.split("-")
    if source in ("result", "main_run"):
        return "robustness side (result archives and RL-All, 8 variants)"
    return "the main archives" if source == "main" else "training variants' return grids"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    profile = ap.parse_args().profile
    data_dir, _ = CHECKOUT.dirs_for(profile, CHECKOUT.load_profile(profile))
    out = data_dir / layout.PROTOCOLS
    sums: dict[str, list[float]] = {}
    cpu = ""
    for record in sorted((out / "return_grids" / RUNS).glob("*.json")):
        facts = read_json(record) or {}
        sums.setdefault(part(record.stem), []).append(facts.get("seconds", 0.0))
        cpu = facts.get("cpu", cpu)
    for record in sorted(out.glob(f"training/*/{RUNS}/*.json")):
        facts = read_json(record) or {}
        sums.setdefault("training variants' QD runs", []).append(facts.get("wall_seconds", 0))
    for record in sorted(out.glob(f"seeds/seed_*/{RUNS}/*.json")):
        facts = read_json(record) or {}
        sums.setdefault("seed study under the best variant (return_grids)", []).append(
            facts.get("seconds", 0.0))
    if not sums:
        raise SystemExit(f"no sweep job ran in this checkout ({out}): run step 08_protocols")
    lines = [f"| part of the {profile} sweep | jobs | seconds |", "|---|---:|---:|"]
    lines += [f"| {name} | {len(v)} | {sum(v):,.1f} |" for name, v in sums.items()]
    lines += [f"| all | {sum(len(v) for v in sums.values())} | "
              f"{sum(sum(v) for v in sums.values()):,.1f} |", "",
              f"From the jobs' run records in `data/{profile}/protocols/` "
              f"(`python benchmarks/protocols.py --profile {profile}`), {cpu}."]
    path = ROOT / "benchmarks" / "results" / f"protocols_{profile}.md"
    write_text(path, "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
