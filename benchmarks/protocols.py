"""Cost of the protocol sweep (issue 11), from its own run records.

    python benchmarks/protocols.py [--profile paper]

Reads ``data/<profile>/protocols/runs/sweep.json`` (the seconds of each phase of the last
sweep in this checkout: the robustness side, the training side, the combination; a
phase whose jobs were done before costs only their reading) and the run record of each
training variant's QD run (``protocols/training/<variant>/runs/<kind>.json``), and writes
``benchmarks/results/protocols_<profile>.md``.
"""

from __future__ import annotations

import argparse

from sigqd_utils import layout, pipeline
from sigqd_utils.provenance import ROOT, read_run, write_text


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    profile = ap.parse_args().profile
    data_dir, _ = pipeline.dirs_for(profile, pipeline.load_profile(profile))
    out = data_dir / layout.PROTOCOLS
    sweep = read_run(out, "sweep")
    if sweep is None:
        raise SystemExit(f"no sweep ran in this checkout ({out}): run step 08_protocols")
    lines = [f"| phase of the {profile} sweep | seconds |", "|---|---:|"]
    lines += [f"| {phase} | {s:,.1f} |" for phase, s in sweep["seconds"].items()]
    lines += [f"| all ({sweep['variants']} variants) | {sum(sweep['seconds'].values()):,.1f} |"]
    runs = sorted(p for p in (out / "training").glob("*") if p.is_dir())
    if runs:
        lines += ["", "| training variant | population | QD run, wall s |", "|---|---|---:|"]
        for folder in runs:
            for kind in ("me_last", "cvt_sig"):
                record = read_run(folder, kind)
                if record:
                    lines.append(f"| {folder.name} | {kind} | {record['wall_seconds']:,.1f} |")
    lines += ["", f"From the run records of `data/{profile}/protocols/` "
              f"(`python benchmarks/protocols.py --profile {profile}`), {sweep.get('cpu', '')}."]
    path = ROOT / "benchmarks" / "results" / f"protocols_{profile}.md"
    write_text(path, "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
