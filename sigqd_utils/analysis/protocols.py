"""Which protocol did the paper use? Its open choices as switches, swept and ranked (issue 11).

A *variant* is one setting of every switch the paper leaves open:

- robustness side (evaluated on the profile's committed populations, no retraining):
  ``pole_length_mode`` (``cartpole.POLE_LENGTH_MODES``) and ``rl_actions``
  ("deterministic" or "sampled", which changes RL-All only);
- training side (new QD runs at the profile's settings, one seed):
  ``population`` (the elitist "result" archive or the annealed "main" one: no new run, both
  are kept by steps 02 and 03) and overrides of ``qd.QDConfig`` (``max_steps``,
  ``sig_time``, ``sig_basepoint``; the ``episode`` and ``objective`` of the two paper
  return grids are the sweep's two bases).

Every variant gets its Table 1 and two distances to the paper: the mean relative
difference over its 13 published numbers (RL-All's 48 solutions are fixed by design),
and over the two robustness claims' ratios (CVT-Sig/ME-Last 1.74, CVT-Sig/RL-All 1.01).
Files under ``data/<profile>/protocols/``:

    return_grids/<population>-<source>-<mode>-<actions>.npz/.json   a population's return grids
    training/<variant>/<kind>.npz/.json ...                         a training variant's QD run
    variants.csv                                                    every variant, ranked
    ranking.md                                                      the ranked table (Markdown)

Each job's file is written atomically and is its done marker (its JSON holds the settings
it was made with): a killed sweep resumes, a finished job is never recomputed, a job made
with other settings is redone. Each computed job leaves its seconds in a run record beside
it (``runs/``, git-ignored; ``benchmarks/protocols.py`` sums them). Jobs run one after
another, each on both cores (numba).
"""

from __future__ import annotations

import itertools
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.core.rollout import ACTIONS, check_episode
from sigqd_utils.envs.cartpole import POLE_LENGTH_MODES
from sigqd_utils.evaluation.robustness import (
    Grid,
    Protocol,
    ReturnGridSettings,
    challenge_grid,
    evaluate_population,
    load_return_grids,
)
from sigqd_utils.evaluation.table import (
    CLAIMS,
    COLUMNS,
    PAPER,
    distance_to_paper,
    markdown,
    table1,
    write_csv,
)
from sigqd_utils.methods import cvt, qd
from sigqd_utils.plumbing import layout, lock
from sigqd_utils.plumbing.checks import check_choice, check_int
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.provenance import (
    made_here,
    record_run,
    write_json,
    write_npz_compressed,
    write_text,
)

FOLDER = layout.PROTOCOLS
ARCHIVES = qd.ARCHIVES
TRAINING_SWITCHES = ("max_steps", "sig_time", "sig_basepoint")
ROBUSTNESS_CLAIMS = tuple(c for c in CLAIMS if c.column == "robustness_score")


@dataclass(frozen=True)
class Variant:
    """One setting of the switches; ``training`` holds QDConfig overrides (sorted pairs)."""

    pole_length_mode: str = "half"
    rl_actions: str = "deterministic"
    population: str = "result"
    training: tuple = ()

    def __post_init__(self):
        _ = self.protocol  # one clear error for each robustness switch
        check_choice("population", self.population, ARCHIVES)
        training = tuple(sorted(dict(self.training).items()))
        for key, _ in training:
            check_choice("training switch", key, TRAINING_SWITCHES)
        object.__setattr__(self, "training", training)

    @classmethod
    def from_row(cls, row) -> "Variant":
        """The variant of a variants.csv row."""
        return cls(row["pole_length_mode"], row["rl_actions"], row["population"],
                   tuple(json.loads(row["training"]).items()))

    @property
    def name(self) -> str:
        parts = [self.pole_length_mode, self.rl_actions, self.population]
        parts += [f"{k}={v}" for k, v in self.training]
        return ",".join(str(p) for p in parts)

    @property
    def protocol(self) -> Protocol:
        return Protocol(self.pole_length_mode, self.rl_actions)

    @staticmethod
    def training_name(overrides) -> str:
        """A training variant's one name ("max_steps=1000,sig_time=none"): its folder under
        ``protocols/training/`` and, with the archive, its populations' source."""
        return ",".join(f"{k}={v}" for k, v in sorted(dict(overrides).items()))

    def record(self) -> dict:
        return dict(pole_length_mode=self.pole_length_mode, rl_actions=self.rl_actions,
                    population=self.population, training=dict(self.training))


@dataclass(frozen=True)
class SweepSettings:
    """The profile's robustness settings (as step 05's) and the training variants to run:
    ``training`` is a list of QDConfig overrides, each one variant (e.g. [{"max_steps":
    1000}, {"sig_time": "none"}]); ``combine`` also runs the combination of the training
    overrides that each brought the paper closer."""

    seed: int = 0
    episode: str = "terminate"
    rollouts: int = 10
    grid: Grid = field(default_factory=Grid)
    training: tuple = ()
    combine: bool = True

    def __post_init__(self):
        if not all(isinstance(t, dict) or isinstance(t, tuple) for t in self.training):
            raise ValueError(f"training must be a list of mappings of QDConfig overrides, "
                             f"e.g. [{{max_steps: 1000}}], got {self.training!r}")
        object.__setattr__(self, "training", tuple(Variant(training=tuple(dict(t).items()))
                                                   .training for t in self.training))

    def return_grid_settings(self, protocol: Protocol) -> ReturnGridSettings:
        """The sweep's robustness settings under ``protocol``."""
        return ReturnGridSettings(self.grid, self.rollouts, self.seed, self.episode, protocol)

    @classmethod
    def from_parameters(cls, params: dict) -> "SweepSettings":
        """The settings of step 08's parameters (as the pipeline injects them)."""
        from sigqd_utils.analysis.study import robustness_settings
        r = robustness_settings(params["robustness"])
        grid = challenge_grid(r["grid_shape"], None, r["gravity_range"], r["pole_length_range"])
        training = params.get("training") or ()
        if not isinstance(training, (list, tuple)):
            raise ValueError(f"training must be a list of mappings of QDConfig overrides, "
                             f"e.g. [{{max_steps: 1000}}], got {training!r}")
        return cls(seed=check_int("seed", params["seed"], minimum=0),
                   episode=check_episode(params["episode"]),
                   rollouts=check_int("rollouts", r["rollouts"]), grid=grid,
                   training=tuple(training), combine=bool(params.get("combine", True)))


def robustness_variants() -> list[Variant]:
    """Every pole_length_mode x rl_actions, on the result archives."""
    return [Variant(m, a) for m, a in itertools.product(POLE_LENGTH_MODES, ACTIONS)]


def claims_distance(table: pd.DataFrame) -> float:
    """Mean |ours - paper| / paper over the two robustness claims' ratios."""
    return float(np.mean([abs(c.ratio(table) - c.ratio(PAPER)) / c.ratio(PAPER)
                          for c in ROBUSTNESS_CLAIMS]))


def table_of(row) -> pd.DataFrame:
    """A variants.csv row's Table 1 (populations x COLUMNS)."""
    return pd.DataFrame([[row[f"{p}:{c}"] for c in COLUMNS[1:]] for p in PAPER.index],
                        index=PAPER.index, columns=list(COLUMNS[1:]))


class Sweep:
    """The sweep of one profile's results folder ``data_dir`` (its populations, main
    archives and return grids, as steps 02-05 leave them), written to
    ``out_dir``/protocols (default: ``data_dir``)."""

    def __init__(self, settings: SweepSettings, data_dir, out_dir=None, progress: bool = True):
        self.settings = settings
        self.data_dir = Path(data_dir)
        self.out = Path(out_dir if out_dir is not None else data_dir) / FOLDER
        self.progress = progress
        for key in NAMES:
            if not (self.data_dir / layout.pair(key)[0]).exists():
                raise ValueError(f"{self.data_dir / key}.npz is missing: the sweep evaluates "
                                 f"the profile's populations (run steps 02-05 first)")

    # -- populations ---------------------------------------------------------------------
    def population(self, key: str, variant: Variant) -> tuple[Population, str]:
        """The population ``key`` of ``variant`` and a name for its source."""
        if key == "rl_all":
            return Population.load(self.data_dir / key), "main_run"
        if variant.training:
            return self.train(key, dict(variant.training), variant.population), \
                f"{Variant.training_name(variant.training)}+{variant.population}"
        path = self.data_dir / (key if variant.population == "result"
                                else layout.main_archive(key))
        if not path.with_suffix(".npz").exists():
            raise ValueError(f"{path}.npz is missing: rerun steps 02 and 03, which keep the "
                             f"main archive since issue 11")
        return Population.load(path), variant.population

    def config(self, key: str, overrides: dict) -> qd.QDConfig:
        """The profile's QD settings of ``key`` (from its population's metadata) with the
        training overrides; a switch that does not touch ``key``'s run is dropped."""
        params = Population.load(self.data_dir / key).meta["parameters"]
        if key == "me_last":
            overrides = {k: v for k, v in overrides.items() if not k.startswith("sig_")}
        return qd.QDConfig.from_record(params, **overrides)

    def train(self, key: str, overrides: dict, archive: str) -> Population:
        """A training variant's QD run (resumable; skipped when done with these settings)."""
        config = self.config(key, overrides)
        relevant = {k: v for k, v in overrides.items()
                    if getattr(qd.QDConfig(), k) != v and getattr(config, k) == v}
        if not relevant:  # nothing changes this population's run: the main run's
            return Population.load(self.data_dir / (key if archive == "result"
                                                    else layout.main_archive(key)))
        folder = self.out / "training" / Variant.training_name(relevant)
        done = Population.saved(folder / key, parameters=config.record()) \
            if made_here(folder, key) else None
        if done is None:
            centroids = (cvt.cvt_centroids(config, folder / layout.CENTROIDS,
                                          progress=self.progress)
                         if key == "cvt_sig" else None)
            qd.run(config, folder, name=key, centroids=centroids, progress=self.progress)
        return Population.load(folder / (key if archive == "result"
                                         else layout.main_archive(key)))

    # -- return grids ------------------------------------------------------------------------
    def return_grids(self, key: str, variant: Variant) -> tuple[Population, np.ndarray]:
        """The population ``key`` of ``variant`` and its return grids under the variant's
        protocol: the step-05 return grids for today's protocol, else a cached job."""
        s = self.settings
        pop, source = self.population(key, variant)
        protocol = variant.protocol if key == "rl_all" else Protocol(variant.pole_length_mode)
        if protocol == Protocol() and source in ("main_run", "result"):
            step05 = self.data_dir / layout.RETURN_GRIDS
            if s.return_grid_settings(protocol).made(step05):
                return_grids, _ = load_return_grids(step05)
                if return_grids[key].shape[0] == len(pop):
                    return pop, return_grids[key]
        path = self.out / layout.RETURN_GRIDS / (f"{key}-{source}-{protocol.pole_length_mode}-"
                                        f"{protocol.rl_actions}")
        return pop, self.cached_return_grids(pop, path, protocol, key, source)

    def cached_return_grids(self, pop: Population, path: Path, protocol: Protocol, key: str,
                        source: str = "") -> np.ndarray:
        """One job: ``pop``'s return grids under ``protocol`` at ``path`` (.npz, then .json),
        loaded when made with these settings, else computed and saved."""
        s = self.settings
        job = dict(source=source, agents=len(pop), parameters=pop.meta.get("parameters"),
                   populations=[key])
        if made_here(path.parent, path.name) and s.return_grid_settings(protocol).made(
                path, **job):  # the JSON is written last
            return load_return_grids(path)[0][key]
        t0 = time.perf_counter()
        grids = evaluate_population(pop, s.grid, rollouts=s.rollouts, seed=s.seed,
                                  episode=s.episode, protocol=protocol)
        # as robustness.save_return_grids writes them, compressed (many cells are 500 or 0)
        write_npz_compressed(path.with_suffix(".npz"), **{key: grids}, **s.grid.arrays())
        write_json(path.with_suffix(".json"), s.return_grid_settings(protocol).record(**job))
        record_run(path.parent, path.name, seconds=time.perf_counter() - t0, agents=len(pop))
        return grids

    def variant_row(self, variant: Variant) -> dict:
        """A variant's Table 1 (its 15 numbers) and distances -> one row of variants.csv."""
        pops, return_grids = {}, {}
        for key in NAMES:
            pops[key], return_grids[key] = self.return_grids(key, variant)
        t = table1(pops, return_grids)
        row = dict(variant=variant.name, **variant.record())
        row["training"] = json.dumps(row["training"], sort_keys=True)
        for pop_name in t.index:
            for col in COLUMNS[1:]:
                row[f"{pop_name}:{col}"] = float(t.loc[pop_name, col])
        row["distance"] = distance_to_paper(t)
        row["claims_distance"] = claims_distance(t)
        for c in ROBUSTNESS_CLAIMS:
            row[f"ratio:{c.numerator}/{c.denominator}"] = c.ratio(t)
        return row

    # -- the sweep -----------------------------------------------------------------------
    def run(self) -> pd.DataFrame:
        """Every robustness-side variant, then each training variant (and the archive
        switch) under today's and the best robustness-side protocol, then the combination
        the single factors point to; ranked by distance -> variants.csv, ranking.md. Holds
        the profile's lock (``plumbing.lock``)."""
        with lock.holding(layout.lock_folder(self.out), "protocol sweep"):
            return self._run()

    def _run(self) -> pd.DataFrame:
        rows, seen = [], set()

        def add(variants, desc):
            for v in progress_bar(variants, desc=desc, unit="variant",
                                  disable=not self.progress):
                if v.name not in seen:
                    seen.add(v.name)
                    rows.append(self.variant_row(v))

        add(robustness_variants(), "robustness side")
        table = pd.DataFrame(rows)
        best = table.sort_values("distance", kind="stable").iloc[0]
        protocols = [Variant(), Variant(best["pole_length_mode"], best["rl_actions"])]
        singles = [v for p in protocols for v in (
            Variant(p.pole_length_mode, p.rl_actions, "main"),
            *(Variant(p.pole_length_mode, p.rl_actions, training=t)
              for t in self.settings.training))]
        add(singles, "training side")
        if self.settings.combine:
            add(self.combination(pd.DataFrame(rows), protocols[1]), "combination")
        return self.write(pd.DataFrame(rows))

    def combination(self, table: pd.DataFrame, protocol: Variant) -> list[Variant]:
        """The training factors (archive, overrides) that each made the paper closer under
        ``protocol``, together -- when there are at least two of them."""
        def dist(v):
            return float(table.loc[table["variant"] == v.name, "distance"].iloc[0])
        base = dist(Variant(protocol.pole_length_mode, protocol.rl_actions))
        helps = []
        if dist(Variant(protocol.pole_length_mode, protocol.rl_actions, "main")) < base:
            helps.append(("population", "main"))
        for t in self.settings.training:
            if dist(Variant(protocol.pole_length_mode, protocol.rl_actions, training=t)) < base:
                helps += [("training", t)]
        if len(helps) < 2:
            return []
        training = tuple(kv for kind, t in helps if kind == "training" for kv in t)
        if len(dict(training)) < len(training):  # two values of one switch: not combinable
            return []
        archive = "main" if ("population", "main") in helps else "result"
        return [Variant(protocol.pole_length_mode, protocol.rl_actions, archive, training)]

    def write(self, table: pd.DataFrame) -> pd.DataFrame:
        table = table.sort_values(["distance", "variant"], kind="stable").reset_index(drop=True)
        table.insert(1, "rank", np.arange(1, len(table) + 1))  # rows named by variant
        self.out.mkdir(parents=True, exist_ok=True)
        write_text(self.out / "variants.csv", table.to_csv(index=False, float_format="%.6g"))
        write_text(self.out / "ranking.md", ranking_markdown(table))
        return table


def ranking_markdown(table: pd.DataFrame) -> str:
    """The ranked variants: switches, distances, the claims' ratios, robustness scores."""
    ratio_cols = [c for c in table.columns if c.startswith("ratio:")]
    cols = ["rank", "pole_length_mode", "rl_actions", "population", "training", "distance",
            "claims_distance", *ratio_cols,
            *(f"{p}:robustness_score" for p in PAPER.index),
            *(f"{p}:number_of_solutions" for p in ("ME-Last", "CVT-Sig"))]
    t = table[cols].copy()
    t["training"] = [", ".join(f"{k}={v}" for k, v in json.loads(x).items()) or "-"
                     for x in t["training"]]
    t = t.rename(columns={c: c.replace(":robustness_score", " robustness")
                          .replace(":number_of_solutions", " solutions")
                          .replace("ratio:", "ratio ") for c in t.columns})
    paper = {"rank": "paper", "distance": 0.0, "claims_distance": 0.0,
             **{c.replace("ratio:", "ratio "): r.ratio(PAPER)
                for c, r in zip(ratio_cols, ROBUSTNESS_CLAIMS)},
             **{f"{p} robustness": PAPER.loc[p, "robustness_score"] for p in PAPER.index},
             **{f"{p} solutions": PAPER.loc[p, "number_of_solutions"]
                for p in ("ME-Last", "CVT-Sig")}}
    t = pd.concat([pd.DataFrame([paper]), t], ignore_index=True).fillna("")
    return markdown(t.set_index("rank")) + "\n"


def seed_study(sweep: Sweep, variant: Variant, seeds, study_dir,
               resamples: int = 2000) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The claims of the paper under ``variant`` (a robustness-side one: the result
    archives, no training override) with the seed study's populations: every seed's
    ME-Last and CVT-Sig evaluated under the variant's protocol (cached jobs under
    ``protocols/seeds/seed_<k>/``), RL-All stratified-bootstrapped -> (the seed table,
    ``stats.claims``: the ratios' CIs and verdicts)."""
    from sigqd_utils.analysis import stats, study
    if variant.training or variant.population != "result":
        raise ValueError(f"the seed study has result archives of today's training only: "
                         f"variant {variant.name} needs new QD runs for every seed")
    s = sweep.settings
    rows = []
    for seed in progress_bar(study.check_seeds(seeds), desc="seeds under the variant",
                             unit="seed", disable=not sweep.progress):
        pops, return_grids = {}, {}
        for kind in study.KINDS:
            if seed == s.seed:  # the main run: the sweep's own job
                pops[kind], return_grids[kind] = sweep.return_grids(kind, variant)
                continue
            folder = study.seed_dir(study_dir, seed)
            if not (folder / layout.pair(kind)[0]).exists():
                raise ValueError(f"{folder / kind}.npz is missing: run the seed study "
                                 f"(step 07) first")
            pops[kind] = Population.load(folder / kind)
            return_grids[kind] = sweep.cached_return_grids(
                pops[kind], sweep.out / "seeds" / f"seed_{seed}" / f"{kind}-"
                f"{variant.pole_length_mode}", Protocol(variant.pole_length_mode), kind)
        rows.append(table1(pops, return_grids).reset_index().assign(seed=seed))
    seed_rows = pd.concat(rows, ignore_index=True)
    rl_pop, rl_grids = sweep.return_grids("rl_all", variant)
    claims = stats.judge(seed_rows, rl_pop, rl_grids, resamples, seed=s.seed).claims
    out = sweep.out / "seeds"
    write_csv(seed_rows.set_index("seed"), out / layout.SEED_TABLE)
    write_text(out / "claims.csv", claims.to_csv(index=False, float_format="%.6g"))
    write_text(out / "claims.md", f"Under {variant.name}, {len(rows)} seeds:\n\n"
               + markdown(claims.set_index("claim")) + "\n")
    return seed_rows, claims


def best_robustness_side(table: pd.DataFrame) -> Variant:
    """The best-ranked variant that needs no new training (result archives, no overrides)."""
    rows = table[(table["population"] == "result") & (table["training"] == "{}")]
    return Variant.from_row(rows.sort_values("rank").iloc[0])
