"""Do the results on disk equal the committed ones? File by file, and by how much if not.

    sigqd verify --profile paper     # exit 1 if a result file differs

git is the record: each result file is compared with its version in ``HEAD``.
Files git ignores (the SB3 zips) are not results; files git does not know are
listed as new. For a file that differs the report says how: arrays (.npz,
.npy) the largest absolute difference per array, tables (.csv) the cells that
differ, JSON the keys, other files their sizes. Where step 04 kept the committed RL-All
and trained it again (a fresh clone), the verdict adds its training check
(``analysis.retraining``): seeds solved as committed, scores within the pool's seed spread.
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sigqd_utils.plumbing.provenance import ROOT
from sigqd_utils.workflow.steps import CHECKOUT, PipelineError, Project

if TYPE_CHECKING:
    from sigqd_utils.analysis.retraining import Retraining

MAX_LISTED = 5  # differing cells or keys shown per file
RL_NOTE = ("RL-All is trained by PyTorch, whose float32 arithmetic differs between CPU kinds: "
           "where step 04 trained RL-All in place (its settings or code changed since it ran "
           "here, or --force) on another CPU kind than the committed run's, RL-All and the "
           "files made from it differ, while ME-Last and CVT-Sig (the exact engine) do not; a "
           "checkout that has not run step 04 keeps the committed pool and checks its "
           "retraining instead (docs/reproduce.md).")
TRAINED_BY_TORCH = ("rl_all", "return_grids", "table1", "stepping_stones", "randomised", "teams",
                    "single_agents", "robust_populations")


def _git(*args: str, binary: bool = False):
    out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, timeout=60)
    if out.returncode:
        raise OSError(out.stderr.decode(errors="replace").strip() or f"git {args[0]} failed")
    return out.stdout if binary else out.stdout.decode()


@dataclass
class Check:
    identical: list[str] = field(default_factory=list)
    differ: dict[str, str] = field(default_factory=dict)  # path: how
    new: list[str] = field(default_factory=list)  # not committed
    missing: list[str] = field(default_factory=list)  # committed, absent here
    error: str | None = None  # no git checkout, ...
    # RL-All trained again beside the committed pool (``analysis.retraining``), or None
    training: Retraining | None = None

    @property
    def reproduced(self) -> bool:
        files = not (self.error or self.differ or self.missing) and bool(self.identical)
        return files and (self.training is None or self.training.passed)

    def text(self) -> str:
        """What differs, a line each, then the verdict: its last line begins "reproduced"
        only when every result file is identical and RL-All's training (where it was trained
        again) is within tolerance."""
        if self.error:
            return f"not verified: {self.error}"
        n = len(self.identical) + len(self.differ) + len(self.missing)
        if n == 0:
            return ("not verified: no result file of this profile is committed (git ignores "
                    "or does not know them), so there is nothing to compare with")
        lines = [f"  {p}: {how}" for p, how in self.differ.items()]
        lines += [f"  {p}: committed, but missing here" for p in self.missing]
        if any(word in p for p in self.differ for word in TRAINED_BY_TORCH):
            lines.append(f"  note: {RL_NOTE}")
        if self.new:
            lines.append(f"  {len(self.new)} new files not in git: "
                         + ", ".join(self.new[:MAX_LISTED]) + " ..." * (len(self.new) > MAX_LISTED))
        if self.differ or self.missing:
            head = (f"{len(self.differ) + len(self.missing)} of {n} result files differ from "
                    f"the committed ones ({len(self.identical)} identical)")
        else:
            head = f"{n} of {n} result files identical to the committed ones"
        if self.training is not None:
            lines += self.training.lines()
            head += f"; {self.training.summary()}"
        return "\n".join([*lines, f"{'reproduced' if self.reproduced else 'not reproduced'}: "
                                  f"{head}"])

    def record(self) -> dict:
        return dict(reproduced=self.reproduced, identical=len(self.identical),
                    differ=self.differ, new=self.new, missing=self.missing, error=self.error,
                    training=None if self.training is None else self.training.record(),
                    text=self.text())


def check(files) -> Check:
    """Compare ``files`` (paths) with their committed versions in git's HEAD."""
    out = Check()
    files = [Path(f).resolve() for f in files]
    rel = [str(f.relative_to(ROOT)) for f in files if f.is_relative_to(ROOT)]
    try:
        # committed in HEAD (a file only staged is new: there is nothing to compare it with)
        tracked = set(_git("ls-tree", "-r", "-z", "--name-only", "HEAD", "--", *rel)
                      .split("\0")) - {""}
        ignored = _ignored(rel)
        changed = set(_git("diff", "--name-only", "-z", "HEAD", "--", *rel).split("\0")) - {""}
    except (OSError, subprocess.SubprocessError) as err:
        out.error = f"no git checkout to compare with ({err})"
        return out
    for path in rel:
        if path in ignored and path not in tracked:
            continue
        if path not in tracked:
            out.new.append(path)
        elif not (ROOT / path).exists():
            out.missing.append(path)
        elif path in changed:
            out.differ[path] = describe(path, _git("show", f"HEAD:{path}", binary=True),
                                        (ROOT / path).read_bytes())
        else:
            out.identical.append(path)
    return out


def check_profile(profile: str, project: Project = CHECKOUT) -> Check:
    """``check`` of a profile's result files, with RL-All's training check
    (``analysis.retraining``) where step 04 kept the committed pool and trained it again."""
    from sigqd_utils.analysis import retraining
    out = check(project.result_files(profile))
    out.training = retraining.check(project.dirs_for(profile, project.load_profile(profile))[0])
    return out


def _ignored(paths: list[str]) -> set[str]:
    """The untracked paths git ignores."""
    if not paths:
        return set()
    res = subprocess.run(["git", "check-ignore", "-z", "--stdin"], cwd=ROOT,
                         input="\0".join(paths).encode(), capture_output=True, timeout=60)
    return set(res.stdout.decode().split("\0")) - {""}


def describe(path: str, old: bytes, new: bytes) -> str:
    """How the committed bytes ``old`` of ``path`` differ from ``new``, in one line."""
    try:
        if path.endswith((".npz", ".npy")):
            return _arrays(old, new, path.endswith(".npz"))
        if path.endswith(".csv"):
            return _table(old, new)
        if path.endswith(".json"):
            return _json(old, new)
        if path.endswith((".md", ".txt")):
            a, b = old.decode().splitlines(), new.decode().splitlines()
            n = sum(x != y for x, y in zip(a, b)) + abs(len(a) - len(b))
            return f"{n} of {max(len(a), len(b))} lines differ"
    except Exception as err:  # noqa: BLE001 (a file we cannot parse: say so, do not fail)
        return f"bytes differ ({len(old):,} -> {len(new):,} bytes; unreadable: {err})"
    return f"bytes differ ({len(old):,} -> {len(new):,} bytes)"


def _arrays(old: bytes, new: bytes, archive: bool) -> str:
    def load(b):
        z = np.load(io.BytesIO(b), allow_pickle=False)
        return {k: z[k] for k in z.files} if archive else {"array": z}
    a, b = load(old), load(new)
    parts = [f"arrays only in one: {sorted(set(a) ^ set(b))}"] if set(a) != set(b) else []
    for k in sorted(set(a) & set(b)):
        x, y = a[k], b[k]
        if x.shape != y.shape or x.dtype != y.dtype:
            parts.append(f"{k} {x.dtype}{x.shape} -> {y.dtype}{y.shape}")
        elif x.dtype.kind in "fiub":
            d = np.abs(x.astype(np.float64) - y.astype(np.float64))
            if np.any(d > 0) or np.any(np.isnan(x) != np.isnan(y)):
                parts.append(f"{k}: {int(np.sum(d > 0)):,} of {x.size:,} entries differ, "
                             f"largest |difference| {np.nanmax(d):.3g}")
        elif not np.array_equal(x, y):
            parts.append(f"{k}: {int(np.sum(x != y)):,} of {x.size:,} entries differ")
    return "; ".join(parts) or "same arrays, other bytes (metadata of the archive)"


def _table(old: bytes, new: bytes) -> str:
    import pandas as pd
    a, b = pd.read_csv(io.BytesIO(old)), pd.read_csv(io.BytesIO(new))
    if list(a.columns) != list(b.columns) or a.shape != b.shape:
        return (f"shape or columns differ: {a.shape} {list(a.columns)} -> {b.shape} "
                f"{list(b.columns)}")
    cells = [(i, c, a.at[i, c], b.at[i, c]) for c in a.columns for i in a.index
             if not (a.at[i, c] == b.at[i, c] or (pd.isna(a.at[i, c]) and pd.isna(b.at[i, c])))]
    shown = "; ".join(f"row {i} {c}: {x} -> {y}" for i, c, x, y in cells[:MAX_LISTED])
    return f"{len(cells)} of {a.size} cells differ: {shown}" + " ..." * (len(cells) > MAX_LISTED)


def _json(old: bytes, new: bytes) -> str:
    def flat(x, prefix=""):
        items = x.items() if isinstance(x, dict) else enumerate(x) if isinstance(x, list) else ()
        if not items:
            return {prefix.rstrip("."): x}
        return {k: v for key, val in items for k, v in flat(val, f"{prefix}{key}.").items()}
    a, b = flat(json.loads(old)), flat(json.loads(new))
    keys = sorted(k for k in set(a) | set(b) if a.get(k, "<absent>") != b.get(k, "<absent>"))
    shown = "; ".join(f"{k}: {a.get(k, '<absent>')} -> {b.get(k, '<absent>')}"
                      for k in keys[:MAX_LISTED])
    return f"{len(keys)} keys differ: {shown}" + " ..." * (len(keys) > MAX_LISTED)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sigqd verify", description=__doc__.split("\n")[0])
    ap.add_argument("--profile", default="quick", help=f"one of {', '.join(CHECKOUT.profiles())}")
    args = ap.parse_args(argv)
    try:
        result = check_profile(args.profile)
    except PipelineError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(result.text())
    return 0 if result.reproduced else 1


if __name__ == "__main__":
    sys.exit(main())
