"""Does RL-All's training reproduce? The pool trained again against the committed one.

PyTorch's float32 kernels differ between CPU kinds, so RL-All trained on another kind of
CPU than the committed run's ends with other weights, while everything the engine
computes is exact on any CPU. So a checkout that has not run step 04 (a fresh clone)
keeps the committed pool for every step after it, which then reproduce bit for bit, and
trains the pool again into ``data/<profile>/runs/retrained/``
(``baselines.train_and_save(verify=True)``). ``check`` compares the two as training runs
are compared in the field, with the pool's own seed spread as the yardstick:

- **seeds**: every (method, seed) solves, or fails, as committed;
- **scores**: the retrained pool's robustness score (Table 1's: the joint return grid's sum
  above the worst return), the whole pool's and each method's, against the committed
  one's, by a permutation test: the two pools' agents of each method are pooled and split
  at random into two pools of the same sizes (``SPLITS`` times, seeded); the retraining
  is within tolerance when its difference is not larger than a share ``ALPHA`` of the
  splits give (Bonferroni over the pool and its methods). A method with too few agents
  for the test to reject at that level is marked so (``can_fail``).

The retrained agents are evaluated exactly as the committed ones were (the settings in
``return_grids.json``). Identical weights pass without a test.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import comb, prod
from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.core.population import Population
from sigqd_utils.evaluation.robustness import (
    ReturnGridSettings,
    evaluate_population,
    load_return_grids,
    robustness_scores,
)
from sigqd_utils.methods import rl_files
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import read_json

ALPHA = 0.05  # the permutation test's level, shared by the pool and its methods
SPLITS = 2_000  # random splits of the pooled agents per test
NOT_RECORDED = "a CPU kind not recorded (trained before the kind was)"


@dataclass
class Retraining:
    """The verdict's training check (``check``).

    Attributes:
        committed_cpu, retrained_cpu: the CPU kinds that trained each pool.
        identical: the retrained weights equal the committed ones bit for bit.
        seeds: one line per (method, seed) that solved or failed otherwise than committed.
        scores: a row per pool (``RL-All``, then each method): committed and retrained
            robustness score, their relative difference, the permutation p-value, the level
            it is held to, ``can_fail`` and ``within``.
        problem: why the check could not be made (e.g. no committed return grids), or None.
    """

    committed_cpu: str
    retrained_cpu: str
    identical: bool = False
    seeds: list[str] = field(default_factory=list)
    scores: pd.DataFrame | None = None
    problem: str | None = None

    @property
    def passed(self) -> bool:
        return self.problem is None and (self.identical or (
            not self.seeds and self.scores is not None and bool(self.scores["within"].all())))

    def summary(self) -> str:
        """One clause for the verdict's last line."""
        kinds = f"retrained on {self.retrained_cpu}, committed from {self.committed_cpu}"
        if self.identical:
            return f"RL-All's training reproduced bit for bit ({kinds})"
        if self.passed:
            return f"RL-All's training reproduced within tolerance ({kinds})"
        return f"RL-All's training not reproduced ({kinds})"

    def lines(self) -> list[str]:
        """What the check found, a line each (before the verdict's last line)."""
        out = [f"RL-All's training: the committed pool is kept for the steps after 04 and "
               f"trained again in {layout.RETRAINED}/"]
        if self.problem:
            return out + [f"  not checked: {self.problem}"]
        if self.identical:
            return out + ["  the retrained weights equal the committed ones bit for bit"]
        out += [f"  {s}" for s in self.seeds] or ["  every seed solves or fails as committed"]
        for r in () if self.scores is None else self.scores.itertuples():
            out.append(f"  {r.pool}: robustness score {r.retrained:,.1f} retrained, "
                       f"{r.committed:,.1f} committed ({r.difference:+.1%}); p = {r.p:.3f} "
                       f"(within at p >= {r.level:.3f})"
                       + ("" if r.can_fail else ": too few agents for the test to reject"))
        return out

    def record(self) -> dict:
        return dict(passed=self.passed, identical=self.identical, seeds=self.seeds,
                    committed_cpu=self.committed_cpu, retrained_cpu=self.retrained_cpu,
                    problem=self.problem, text=self.summary(),
                    scores=None if self.scores is None else self.scores.to_dict("records"))


def check(data_dir, splits: int = SPLITS, seed: int = 0) -> Retraining | None:
    """The training check of the profile at ``data_dir``, or None when step 04 kept no
    committed pool there (it trained RL-All itself, or has not run)."""
    data_dir = Path(data_dir)
    retrained_dir = rl_files.trained_folder(data_dir)
    if retrained_dir == data_dir:
        return None
    committed, retrained = (Population.load(d / layout.RL) for d in (data_dir, retrained_dir))
    out = Retraining(cpu_kind(data_dir / layout.rl_agents()),
                     cpu_kind(retrained_dir / layout.rl_agents()))
    out.identical = (committed.params.shape == retrained.params.shape
                     and np.array_equal(committed.params, retrained.params)
                     and np.array_equal(committed.labels, retrained.labels))
    if out.identical:
        return out
    out.seeds = seed_differences(committed.meta, retrained.meta)
    path = data_dir / layout.RETURN_GRIDS
    record = read_json(path.with_suffix(".json"))
    if record is None or not path.with_suffix(".npz").exists():
        out.problem = f"{path}.npz is missing: run 05_robustness"
        return out
    return_grids, grid = load_return_grids(path)
    settings = ReturnGridSettings.of(record, grid)
    grids = evaluate_population(retrained, grid, settings.rollouts, settings.seed,
                              settings.episode, protocol=settings.protocol)
    out.scores = score_tests(return_grids[layout.RL], committed.labels, grids, retrained.labels,
                             grid.env, splits, seed)
    return out


def cpu_kind(agents_csv) -> str:
    """The CPU kinds in an agents table's ``cpu`` column, or ``NOT_RECORDED``."""
    agents = rl_files.load_agents(agents_csv)
    kinds = sorted(set(agents["cpu"].dropna())) if "cpu" in agents else []
    return " and ".join(kinds) or NOT_RECORDED


def seed_differences(committed: dict, retrained: dict) -> list[str]:
    """Each (method, seed) tried by both pools that solved in one and failed in the other,
    and each method whose kept seeds differ (from the pools' ``seeds`` and
    ``failed_seeds`` metadata)."""
    out = []
    for method, kept in committed["seeds"].items():
        failed = set(committed["failed_seeds"].get(method, []))
        kept_r = retrained["seeds"].get(method, [])
        failed_r = set(retrained["failed_seeds"].get(method, []))
        for s in sorted((set(kept) | failed) & (set(kept_r) | failed_r)):
            if (s in failed) != (s in failed_r):
                was, now = ("failed", "solved") if s in failed else ("solved", "failed")
                out.append(f"{method} seed {s}: {now} here, {was} as committed")
        if list(kept) != list(kept_r):
            out.append(f"{method}: kept seeds {list(kept_r)} here, {list(kept)} as committed")
    return out


def score_tests(committed_grids, committed_labels, retrained_grids, retrained_labels, env,
                splits: int = SPLITS, seed: int = 0) -> pd.DataFrame:
    """The permutation test of the whole pool (stratified by method) and of each method:
    return_grids (P, n_0, n_1) and their labels -> one row per pool (see the module docstring)."""
    grids = np.concatenate([committed_grids, retrained_grids])
    labels = np.concatenate([np.asarray(committed_labels), np.asarray(retrained_labels)])
    side = np.r_[np.zeros(len(committed_grids), bool), np.ones(len(retrained_grids), bool)]
    methods = list(dict.fromkeys(labels.tolist()))
    level = ALPHA / (1 + len(methods))
    rows = []
    for pool, mask in [("RL-All", np.ones(len(grids), bool))] + [
            (m, labels == m) for m in methods]:
        rows.append(dict(pool=pool, level=level, **permutation_test(
            grids[mask], labels[mask], side[mask], env, splits, seed, level)))
    return pd.DataFrame(rows)


def permutation_test(grids, labels, side, env, splits: int, seed: int, level: float) -> dict:
    """Robustness score of the agents with ``side`` False (committed) against those with
    it True (retrained), and the share of random within-label splits of the same sizes
    whose scores differ at least as much -> committed, retrained, difference (relative),
    p, can_fail, within."""
    grids = np.asarray(grids, dtype=np.float64)

    def score(rows):  # the joint return grid's robustness score, Table 1's
        return float(robustness_scores(grids[rows].max(axis=0, keepdims=True), env)[0])

    committed, retrained = score(~side), score(side)
    observed = abs(retrained - committed)
    rng = np.random.default_rng(seed)
    groups = [np.flatnonzero(labels == m) for m in dict.fromkeys(labels.tolist())]
    hits = 0
    for _ in range(splits):
        s = side.copy()
        for g in groups:
            s[g] = rng.permutation(s[g])
        hits += abs(score(s) - score(~s)) >= observed * (1 - 1e-12)
    p = (1 + hits) / (1 + splits)
    distinct = prod(comb(len(g), int(side[g].sum())) for g in groups)
    return dict(committed=committed, retrained=retrained,
                difference=(retrained - committed) / committed if committed else 0.0,
                p=p, can_fail=bool(2 / distinct < level), within=bool(p >= level))
