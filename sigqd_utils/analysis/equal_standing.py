"""Contestants of equal standing (docs/design.md, "Contestants of equal standing").

- **CVT-Sig-fit**: every seed of the study (the profile's own seed too) evolved on centroids
  fitted to the signatures of a warm-up (``methods.cvt_fit``), evaluated on the challenge grid,
  in ``data/<profile>/cvt_sig_fit/seed_<k>/``: ``study.run``'s jobs (resumable, each run's
  robustness in tasks of a few agents, on local processes or a Dask cluster).
- **Occupancy**: per seed, the centroids CVT-Sig and CVT-Sig-fit occupy and the share of
  their offspring that landed in an empty cell (an archive never empties a cell, so that
  share is the occupied cells over the offspring the run evaluated; CVT-Sig-fit's warm-up
  fills an archive of its own and is not counted there).
- **Equal team size**: the paper's claims with every population cut to its greedy team of
  k agents (``teams.greedy``), for each score the team that score ranks best (greedy on each
  cell's contribution to it); a population of fewer agents, or whose smaller team already
  reaches its joint return grid, counts whole. RL-All's team is chosen anew in each stratified
  resample of its agents.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.analysis import stats, study, teams
from sigqd_utils.core.population import Population
from sigqd_utils.envs import environment
from sigqd_utils.evaluation import calibration, table
from sigqd_utils.methods import cvt_fit
from sigqd_utils.plumbing import layout, parallel
from sigqd_utils.plumbing.provenance import read_json, write_text

FIT_LABEL = study.LABELS[study.FIT]  # "CVT-Sig-fit"
KS = (1, 5, 10)  # the team sizes of the equal-size claims


def run_cvt_fit(settings: study.StudySettings, seeds, data_dir, out_dir,
                workers: int | None = None, progress: bool = True) -> list[dict]:
    """CVT-Sig-fit's job of every seed not yet done (``settings.cvt_sig_fit`` holds its
    warm-up) in ``out_dir/cvt_sig_fit/``, on local processes -> the timings of those run."""
    if not settings.cvt_sig_fit:
        raise ValueError("cvt_sig_fit is empty: give its warm-up, e.g. {warm_up: 100}")
    with parallel.executor(workers=workers) as pool:
        return study.run(settings, seeds, Path(out_dir) / layout.CVT_FIT, data_dir, pool,
                         study.local_threads(None, workers), progress, kinds=(study.FIT,))


def cvt_fit_contestant(settings: study.StudySettings, seeds, data_dir, out_dir,
                       progress: bool = True) -> tuple[dict, pd.DataFrame]:
    """Step 10's CVT-Sig-fit: its runs (``run_cvt_fit``) and their cells beside CVT-Sig's
    (``occupancy``, written to ``layout.CVT_FIT_OCCUPANCY``) -> (its record: seeds, warm-up,
    mean occupied cells and new-cell share per population; the cells)."""
    run_cvt_fit(settings, seeds, data_dir, out_dir, progress=progress)
    cells = occupancy(settings, seeds, data_dir, out_dir)
    write_text(Path(out_dir) / layout.CVT_FIT_OCCUPANCY,
               cells.to_csv(index=False, float_format="%.6g"))
    means = cells.groupby("population")[["occupied", "new_cell_share"]].mean()
    record = dict(seeds=study.check_seeds(seeds), warm_up=settings.config(study.FIT, 0).warm_up,
                  occupied=means["occupied"].to_dict(),
                  new_cell_share=means["new_cell_share"].to_dict())
    return record, cells


def fit_return_grids(out_dir, seeds) -> list[np.ndarray] | None:
    """CVT-Sig-fit's return_grids [(P, n_0, n_1) per seed], or None where a seed has none."""
    paths = [study.return_grids_path(Path(out_dir) / layout.CVT_FIT, s, study.FIT).with_suffix(
        ".npz") for s in seeds]
    if not all(p.exists() for p in paths):
        return None
    found = []
    for p in paths:
        with np.load(p, allow_pickle=False) as z:
            found.append(z[layout.GRIDS_KEY])
    return found


def occupancy(settings: study.StudySettings, seeds, data_dir, out_dir) -> pd.DataFrame:
    """Per seed, CVT-Sig's and CVT-Sig-fit's cells -> rows: seed, population, centroids,
    occupied, occupied_share, offspring, new_cell_share, warm_up_env_steps (CVT-Sig-fit's
    warm-up, charged to it; CVT-Sig 0), run_env_steps (CVT-Sig-fit's run)."""
    rows = []
    folder = Path(out_dir) / layout.CVT_FIT
    for s in study.check_seeds(seeds):
        plain = study.seed_folder(settings, s, data_dir)
        fit_dir = study.seed_dir(folder, s)
        with np.load(fit_dir / layout.FIT_CENTROIDS, allow_pickle=False) as z:
            fitted = z["centroids"]
        steps = (read_json(study.return_grids_path(folder, s, study.FIT).with_suffix(".json"))
                 or {}).get("env_steps", {})
        for kind, centroids, warm, run in (
                ("cvt_sig", np.load(plain / layout.CENTROIDS, allow_pickle=False), 0, np.nan),
                (study.FIT, fitted, steps.get("warm_up", np.nan), steps.get("run", np.nan))):
            pop = Population.load((plain if kind == "cvt_sig" else fit_dir) / kind)
            config = settings.config(kind, s)
            cells = cvt_fit.occupied(pop.descriptors, centroids)
            offspring = config.generations * config.batch_size
            rows.append(dict(seed=s, population=study.LABELS[kind], centroids=len(centroids),
                             occupied=cells, occupied_share=cells / len(centroids),
                             offspring=offspring, new_cell_share=cells / offspring,
                             warm_up_env_steps=warm, run_env_steps=run))
    return pd.DataFrame(rows)


def cell_values(score: str, floor, ceiling, env):
    """Return grids (..., n_0, n_1) -> each cell's contribution to ``score`` (>= 0, same shape):
    the paper's, the return above the worst; gap closed's, the return above the floor in the
    deciding cells (0 elsewhere)."""
    if score == "paper":
        worst = environment(env).return_bounds[0]
        return lambda grids: np.asarray(grids, dtype=np.float64) - worst
    return lambda grids: calibration.closed_cells(grids, floor, ceiling, env)


def team_joints(grids: np.ndarray, values: np.ndarray, ks) -> list[np.ndarray]:
    """The joint return grids (n_0, n_1) of the greedy teams of each k of ``ks`` agents of
    the return grids ``grids`` (P, n_0, n_1), chosen on their cell ``values`` (P, n_0, n_1) by one
    greedy search to the largest k (the team of k is its first k agents; fewer when they
    already cover the population's joint return grid, all of them when P <= k)."""
    order, _ = teams.greedy(values, max(ks))
    return [grids[order[:k]].max(axis=0) for k in ks]


def rl_team_scores(grids, labels, ks, values_of, score_of, resamples: int = stats.RL_RESAMPLES,
                   seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """RL-All's greedy teams of each k of ``ks`` scored -> ((len(ks),) their scores,
    (len(ks), resamples) the same in each stratified resample of its agents, the team
    chosen anew, repeats counted once)."""
    values = values_of(grids)
    boot = []
    for idx in stats.stratified_resamples(labels, resamples, seed):
        unique = np.unique(idx)
        boot.append([score_of(j) for j in team_joints(grids[unique], values[unique], ks)])
    points = [float(score_of(j)) for j in team_joints(grids, values, ks)]
    return np.asarray(points), np.asarray(boot, dtype=np.float64).T


def claim_for(claim: table.Claim, name: str) -> table.Claim:
    """One of the paper's claims about CVT-Sig, made of population ``name`` instead."""
    if name == claim.numerator:
        return claim
    return replace(claim, text=claim.text.replace(claim.numerator, name, 1), numerator=name)


def equal_size_claims(return_grids: dict, rl_grids, rl_labels, values_of, score_of, claims_of,
                      ks=KS, resamples: int = stats.RL_RESAMPLES) -> pd.DataFrame:
    """The paper's claims at team size k for each of ``ks``: ``claims_of(per-seed scores
    {population: (S,)}, RL-All's (score, bootstrap))`` (``discrimination.paper_claims``) on
    each population's greedy team of k per seed, from their per-seed return grids {population:
    [(P, n_0, n_1)]}, a score's ``values_of`` (``cell_values``) and ``score_of`` (joint
    return grids -> scores) -> its rows with a column ``k``."""
    seeds = {name: np.array([[score_of(j) for j in team_joints(f, values_of(f), ks)]
                             for f in per_seed]) for name, per_seed in return_grids.items()}
    points, boots = rl_team_scores(rl_grids, rl_labels, ks, values_of, score_of, resamples)
    frames = [pd.DataFrame(claims_of({name: x[:, i] for name, x in seeds.items()},
                                     (float(points[i]), boots[i]))).assign(k=k)
              for i, k in enumerate(ks)]
    return pd.concat(frames, ignore_index=True)
