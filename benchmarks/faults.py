"""Kill -9 at random moments of each long step; the rerun must give the same files.

    python benchmarks/faults.py [--kills 3] [--seed 0] [--steps qd,cvt,robustness,study,sweep,rl]

Each step runs on the quick profile's settings (the committed ``data/quick`` populations as
its inputs) in a fresh process writing to a temporary folder: twice uninterrupted (the
second, with numba's cache warm, is the reference and is timed), then ``--kills`` times
killed with SIGKILL at a moment drawn uniformly from 10-90% of the reference's work
(its time after the imports: the child says when it is ready),
and rerun to the end in a new process. A trial
counts as *reproduced* when every file the reference wrote is there, byte for byte, and
nothing else (run records and lock files aside: they hold times and pids). Writes
benchmarks/results/faults.json and faults.md (the README's table in *Trust and failure*);
``--steps`` reruns some steps and keeps the other steps' rows.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sigqd_utils.plumbing.provenance import ROOT, file_hash, machine_kind, write_json, write_text

QUICK = ROOT / "data" / "quick"
# each step: what the child process runs (argv[1] is its output folder)
STEPS = {
    "qd": ("ME-Last, 300 generations (02)", """
from sigqd_utils.methods import qd
READY()
qd.run(qd.QDConfig(kind="me_last", generations=300, checkpoint_every=25), OUT, progress=False)
"""),
    "cvt": ("CVT-Sig, 300 generations (03)", """
import numpy as np
from sigqd_utils.methods import qd
c = np.load(QUICK / "cvt_centroids.npy")
READY()
qd.run(qd.QDConfig(kind="cvt_sig", generations=300, checkpoint_every=25, cvt_samples=20000),
       OUT, centroids=c, progress=False)
"""),
    "robustness": ("return grids of the three populations (05)", """
from sigqd_utils import Grid, Population
from sigqd_utils.evaluation import robustness
pops = {k: Population.load(QUICK / k) for k in ("me_last", "cvt_sig", "rl_all")}
READY()
robustness.evaluate_and_save(pops, Grid(), OUT / "return_grids", progress=False)
"""),
    "study": ("seed study, seeds 1 and 2 (07)", """
from sigqd_utils.analysis import study
s = study.StudySettings(me_last=dict(generations=300, checkpoint_every=100),
                        cvt_sig=dict(generations=300, checkpoint_every=100, cvt_samples=20000))
READY()
study.run(s, [1, 2], OUT / "seeds", QUICK, progress=False)
"""),
    "sweep": ("protocol sweep, with one training variant (08)", """
from sigqd_utils import Grid
from sigqd_utils.analysis import protocols
s = protocols.SweepSettings(grid=Grid(), training=({"sig_time": "none"},), combine=False)
READY()
protocols.Sweep(s, QUICK, OUT, progress=False).run()
"""),
    "rl": ("RL-All, one agent per method (04)", """
from sigqd_utils.methods import baselines
READY()
baselines.train_and_save(1, baselines.TrainConfig(timestep_cap=30000), OUT, workers=2,
                         require_solved=False)
"""),
}
IGNORED = ("runs", "lock", "rl_all_models")  # run records, locks, SB3 zips: not results


def results(folder: Path) -> dict[str, str]:
    """{relative path: hash} of the result files under ``folder``."""
    return {str(f.relative_to(folder)): file_hash(f) for f in sorted(folder.rglob("*"))
            if f.is_file() and not any(p in IGNORED for p in f.relative_to(folder).parts)}


def child(step: str, out: Path) -> tuple[subprocess.Popen, float]:
    """The step in a new process, and the seconds it took to import what it needs (it
    prints "ready" then, so that kills land in the work, not in the imports)."""
    code = (f"from pathlib import Path\nQUICK = Path({str(QUICK)!r})\nOUT = Path({str(out)!r})"
            f"\ndef READY():\n    print('ready', flush=True)\n")
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", code + STEPS[step][1]],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != "ready":
        raise SystemExit(f"{step} failed before its work:\n{proc.communicate()[1]}")
    return proc, time.perf_counter() - t0


def descendants(pid: int) -> list[int]:
    """The pids of every process below ``pid`` (children, theirs, ...), from /proc."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        kids = parents.get(todo.pop(), [])
        found += kids
        todo += kids
    return found


def alive(pid: int) -> bool:
    try:
        return "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()
    except OSError:
        return False


def survivors(family: list[int], seconds: float = 10.0) -> list[int]:
    """The processes of ``family`` still alive ``seconds`` after a kill."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(alive(p) for p in family):
        time.sleep(0.2)
    return [p for p in family if alive(p)]


def finish(step: str, out: Path) -> tuple[float, float]:
    """Run the step to its end -> (its seconds of work, its seconds in all)."""
    t0 = time.perf_counter()
    proc, ready = child(step, out)
    _, err = proc.communicate()
    if proc.returncode:
        raise SystemExit(f"{step} failed:\n{err}")
    total = time.perf_counter() - t0
    return total - ready, total


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", default=",".join(STEPS))
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for step in args.steps.split(","):
            finish(step, Path(tmp) / f"{step}_warm")  # compiles and caches numba's kernels
            ref_dir = Path(tmp) / f"{step}_reference"
            work, seconds = finish(step, ref_dir)  # a kill lands within the work
            reference = results(ref_dir)
            assert results(Path(tmp) / f"{step}_warm") == reference  # deterministic
            trials = []
            for k in range(args.kills):
                out = Path(tmp) / f"{step}_kill{k}"
                at = float(rng.uniform(0.1, 0.9) * work)
                proc, _ = child(step, out)
                try:
                    proc.wait(timeout=at)
                    killed = False  # it finished before the kill
                except subprocess.TimeoutExpired:
                    family = descendants(proc.pid)  # its pool workers, if any
                    proc.send_signal(signal.SIGKILL)
                    proc.wait()
                    killed = True
                    left_alive = survivors(family)
                    for pid in left_alive:  # reported below; not left to run on
                        os.kill(pid, signal.SIGKILL)
                left = sorted(str(f.relative_to(out)) for f in out.rglob("*") if f.is_file()) \
                    if out.exists() else []
                rerun = finish(step, out)[1]
                same = results(out) == reference
                trials.append(dict(kill_after_s=round(at, 2), killed=killed,
                                   files_after_kill=len(left), rerun_s=round(rerun, 1),
                                   reproduced=same,
                                   alive_after_10s=len(left_alive) if killed else 0))
                print(f"{step:10s} killed {at:6.1f} s into {work:.1f} s of work: {len(left)} files "
                      f"left, {trials[-1]['alive_after_10s']} processes alive 10 s later; "
                      f"rerun {rerun:.1f} s; reproduced: {same}", flush=True)
                shutil.rmtree(out)
            rows.append(dict(step=step, what=STEPS[step][0], reference_s=round(seconds, 1),
                             work_s=round(work, 1),
                             files=len(reference), trials=trials))
    path = ROOT / "benchmarks" / "results" / "faults.json"
    if path.exists():  # steps not run now keep their rows (--steps runs some of them again)
        ran = {r["step"] for r in rows}
        kept = [r for r in json.loads(path.read_text())["rows"] if r["step"] not in ran]
        rows = sorted(kept + rows, key=lambda r: list(STEPS).index(r["step"]))
    write_json(path, dict(cpu=machine_kind(), seed=args.seed, rows=rows))
    lines = ["# Kill -9 at random moments", "",
             f"`python benchmarks/faults.py --kills {args.kills}` on {machine_kind()}.", "",
             "| step | uninterrupted (s) | of it work (s) | result files | killed "
             "| files left by the kills | reproduced after rerun |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        n_killed = sum(t["killed"] for t in r["trials"])
        n_same = sum(t["reproduced"] for t in r["trials"])
        left = ", ".join(str(t["files_after_kill"]) for t in r["trials"])
        lines.append(f"| {r['what']} | {r['reference_s']} | {r['work_s']} | {r['files']} | "
                     f"{n_killed} of {len(r['trials'])} | {left} | "
                     f"{n_same} of {len(r['trials'])} |")
    write_text(ROOT / "benchmarks" / "results" / "faults.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if all(t["reproduced"] for r in rows for t in r["trials"]) else 1


if __name__ == "__main__":
    sys.exit(main())
