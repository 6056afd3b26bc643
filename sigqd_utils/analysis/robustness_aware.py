"""Robustness-aware search (step 09's last part; step 10's positive controls): ME-Last and
CVT-Sig whose objective is the mean return on physics drawn uniformly from a grid's ranges
(``QDConfig.randomise``), at the profile's generations and again stopped at the environment
steps of a PPO pool trained with the same randomisation (PPO-DR), and on every environment
an RL-All method's pool trained so (``rl_dr_pool``: SAC-DR, DQN-DR, ...), each with its
return grids, saved as it finishes and reused by a rerun in the same checkout (docs/design.md,
"Robust populations"); the RL pools are kept as saved, like RL-All.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.analysis import stats, study
from sigqd_utils.analysis.robust_populations import (
    QD_KINDS,
    Settings,
    question,
    seed_ratio,
    versus_pool,
)
from sigqd_utils.analysis.stepping_stones import default_returns
from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.evaluation.robustness import (
    Grid,
    evaluate_population,
    joint_return_grid,
    summarize,
)
from sigqd_utils.methods import baselines, cvt, ppo, qd
from sigqd_utils.plumbing import layout, parallel
from sigqd_utils.plumbing.checks import check_int
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.provenance import (
    made_here,
    plain,
    read_json,
    record_run,
    write_json,
    write_npz_compressed,
)


def randomised_config(settings: study.StudySettings, kind: str, seed: int,
                      max_env_steps: int = 0, grid: Grid | None = None) -> qd.QDConfig:
    """The robustness-aware ``QDConfig`` of ``kind`` and study seed ``seed``: the study's
    settings with physics drawn from the ranges of ``grid`` (default: the study's), stopped
    after ``max_env_steps`` environment steps (0: the profile's generations)."""
    base = settings.config(kind, seed)
    grid = grid or settings.grid
    ranges = tuple(grid.ranges[a] for a in grid.env.axis_names)
    return qd.QDConfig(**dict(asdict(base), randomise=ranges, max_env_steps=max_env_steps))


def randomised_population(settings: study.StudySettings, kind: str, seed: int, data_dir,
                          folder, max_env_steps: int = 0, grid: Grid | None = None
                          ) -> Population:
    """One robustness-aware run of ``kind`` and seed ``seed`` (physics from ``grid``'s ranges,
    default the study's; CVT-Sig on that seed's own centroids, from ``data_dir`` or its
    seed study), saved in ``folder`` as ``<kind>_dr`` (``_equal_steps`` when stopped at
    ``max_env_steps``) and reused when made."""
    data_dir = Path(data_dir)
    config = randomised_config(settings, kind, seed, max_env_steps, grid)
    centroids = None
    if kind == "cvt_sig":
        centroids = cvt.cvt_centroids(config, study.seed_folder(settings, seed, data_dir)
                                     / layout.CENTROIDS, progress=False)
    return qd.run(config, Path(folder), name=randomised_name(kind, max_env_steps),
                  centroids=centroids, progress=False, reuse=True, keep_main=False)


def randomised_name(kind: str, max_env_steps: int = 0) -> str:
    """The file name (no suffix) of a robustness-aware run of ``kind``."""
    return f"{kind}_dr" + ("_equal_steps" if max_env_steps else "")


def randomised_run(settings: study.StudySettings, kind: str, seed: int, data_dir, folder,
                   max_env_steps: int = 0, threads: int | None = None):
    """``randomised_population`` on the study's ranges and its return grids on the
    study's grid, saved beside it -> (Population, (P, n_g, n_l) return grids). ``threads``:
    numba's."""
    study.set_threads(threads)
    pop = randomised_population(settings, kind, seed, data_dir, folder, max_env_steps)
    path = Path(folder) / layout.job_return_grids(randomised_name(kind, max_env_steps))
    return pop, cached_return_grids(pop, path, settings)


RANDOMISED = {False: "{label}-DR", True: "{label}-DR (PPO's steps)"}


def run_randomised(runs: dict, rl_pop: Population, rl_grids, settings: Settings, data_dir,
                   out_dir, executor=None, progress: bool = True) -> pd.DataFrame:
    """The robustness-aware runs of every ``randomised_seeds`` seed and the PPO-DR pool,
    with return grids and CartPole-v1's own return -> randomised.csv rows: seed, population,
    agents, env_steps, robustness_score, contributing, default_return_mean,
    default_return_best."""
    out_dir, data_dir = Path(out_dir), Path(data_dir)
    rows = []
    s = settings.study
    jobs = [(seed, kind, eq) for seed in settings.randomised_seeds for kind in QD_KINDS
            for eq in (False, True)]
    bar = progress_bar(total=len(jobs) + 1, desc="robustness-aware search", unit="run",
                       disable=not progress)
    pool = ppo_pool(settings, out_dir / "ppo_dr", executor)
    pool_steps = int(sum(pool.meta["timesteps"]))  # PPO rounds up to whole rollouts
    pool_grids = cached_return_grids(pool, out_dir / layout.PPO_DR, s)
    rows.append(_row(s.seed, "PPO-DR", pool, pool_grids, pool_steps))
    bar.update(1)
    for seed, kind, eq in jobs:
        pop, grids = randomised_run(s, kind, seed, data_dir, out_dir / f"seed_{seed}",
                                  pool_steps if eq else 0)
        rows.append(_row(seed, RANDOMISED[eq].format(label=NAMES[kind]), pop, grids,
                         pop.meta.get("env_steps")))
        base_pop, base_grids = runs[seed][kind]
        if not eq:
            rows.append(_row(seed, NAMES[kind], base_pop, base_grids, None))
        bar.update(1)
    ppo_idx = np.flatnonzero(rl_pop.labels == "PPO")
    rl_steps = sum(a["timesteps"] for a in rl_pop.meta.get("agents", [])
                   if a["method"] == "PPO" and a["seed"] in rl_pop.meta["seeds"]["PPO"])
    rows.append(_row(s.seed, "RL-All's PPO", rl_pop.subset(ppo_idx), rl_grids[ppo_idx], rl_steps))
    bar.close()
    return pd.DataFrame(rows)


def ppo_pool(settings: Settings, path: Path, executor=None) -> Population:
    """``ppo_agents`` PPO agents trained from scratch with randomised physics, saved at
    ``path`` (reused when made with these settings)."""
    made = plain(dict(agents=settings.ppo_agents, timesteps=settings.ppo_timesteps,
                      randomise=settings.ranges))
    pop = Population.saved(path, made=made)
    if pop is not None:
        return pop
    args = [(settings.ppo_timesteps, i, None, settings.ranges) for i in range(settings.ppo_agents)]
    outs = [ppo.train(*a) for a in args] if executor is None else \
        [f.result() for f in [executor.submit(ppo.train, *a) for a in args]]
    params = np.stack([o["params"] for o in outs])
    pop = Population(params, [o["activation"] for o in outs], np.full(len(outs), "PPO-DR"),
                     default_returns(params), np.empty((len(outs), 0)),
                     meta=dict(kind="ppo_dr", made=made, timesteps=[o["timesteps"] for o in outs]))
    pop.save(path)
    record_run(path.parent, path.name, seconds=[o["seconds"] for o in outs])
    return pop


def load_pool_return_grids(out_dir) -> np.ndarray:
    """The PPO-DR pool's return grids (P, n_g, n_l) saved by ``run_randomised``."""
    with np.load(Path(out_dir) / f"{layout.PPO_DR}.npz", allow_pickle=False) as z:
        return z[layout.GRIDS_KEY]


def cached_return_grids(pop: Population, path: Path, settings: study.StudySettings,
                    grid: Grid | None = None, joint: bool = False) -> np.ndarray:
    """The return grids of ``pop`` on ``grid`` (default: the study's) at ``path``
    (.npz), computed unless this checkout saved them for this pop (``made_here``) -> (P,
    n_0, n_1), or with ``joint`` only their maximum over agents (n_0, n_1), which is all
    that is saved then; the seconds in its run record."""
    grid = grid or settings.grid
    marker = dict(agents=len(pop), params_sum=float(pop.params.sum()),
                  grid=grid.record(), rollouts=settings.rollouts)
    key = layout.JOINT_KEY if joint else layout.GRIDS_KEY
    saved = read_json(path.with_suffix(".json"))
    if made_here(path.parent, path.name) and saved == plain(marker) and path.with_suffix(
            ".npz").exists():
        with np.load(path.with_suffix(".npz"), allow_pickle=False) as z:
            if key in z.files:
                return z[key]
    t0 = time.perf_counter()
    if joint:  # only the best agent's returns are kept: the others need not all run
        grids = joint_return_grid(pop, grid, settings.rollouts, seed=settings.seed,
                                  episode=settings.episode)
    else:
        grids = evaluate_population(pop, grid, settings.rollouts,
                                  seed=settings.seed, episode=settings.episode)
    write_npz_compressed(path.with_suffix(".npz"), **{key: grids})
    write_json(path.with_suffix(".json"), marker)
    record_run(path.parent, path.name, seconds=time.perf_counter() - t0)
    return grids


def _row(seed, label, pop: Population, grids, env_steps) -> dict:
    own = np.concatenate([default_returns(pop.params[g], mlp.activation)
                          for mlp, g in pop.groups()])  # in group order: only mean and max
    s = summarize(grids)
    return dict(seed=seed, population=label, agents=len(pop),
                env_steps=np.nan if env_steps is None else int(env_steps),
                robustness_score=s["robustness_score"], contributing=len(s["contributing"]),
                default_return_mean=float(own.mean()), default_return_best=float(own.max()))


def randomised_answers(rows: pd.DataFrame, settings: Settings, pool_grids) -> pd.DataFrame:
    """The robustness-aware search's questions: DR against plain QD (paired seeds), the
    cost in CartPole-v1's return, DR QD against PPO-DR (bootstrap over PPO-DR's agents)."""
    answers = []
    pool_boot = pool_bootstrap(pool_grids, settings.rl_resamples, settings.study.seed)
    for label in ("CVT-Sig", "ME-Last"):
        dr = rows[rows.population == f"{label}-DR"].sort_values("seed")
        base = rows[rows.population == label].sort_values("seed")
        eq = rows[rows.population == f"{label}-DR (PPO's steps)"].sort_values("seed")
        n = f"{len(dr)} paired seeds"
        est, ci = seed_ratio(dr.robustness_score, base.robustness_score)
        answers.append(question(f"{label}-DR is more robust than {label}", est, ci, n))
        est, ci = seed_ratio(dr.default_return_mean, base.default_return_mean)
        answers.append(question(f"{label}-DR's agents return more on CartPole-v1 than "
                                f"{label}'s (mean over agents)", est, ci, n))
        for rows_, text in ((dr, f"{label}-DR (all generations)"),
                            (eq, f"{label}-DR at PPO-DR's environment steps")):
            pool = float(pool_grids.max(axis=0).sum())
            answers.append(question(f"{text} is more robust than PPO-DR",
                                    rows_.robustness_score.mean() / pool,
                                    versus_pool(rows_.robustness_score, pool_boot,
                                                settings.study.seed),
                                    f"{len(rows_)} seeds x {len(pool_boot)} resamples of "
                                    f"PPO-DR's {len(pool_grids)} agents"))
    return pd.DataFrame(answers)


RL_DR = "{method}-DR"  # an RL pool trained with randomised physics (PPO-DR, SAC-DR, ...)
RL_DR_KEYS = ("method", "agents", "timesteps")


def check_rl_dr(rl_dr, env) -> dict:
    """Step 10's ``rl_dr`` parameter: {} (none), or {method: one of the environment's RL-All
    methods, agents: >= 1, timesteps: >= 1}, else one ValueError naming what to fix."""
    if rl_dr in ({}, None):
        return {}
    if not isinstance(rl_dr, dict) or set(rl_dr) != set(RL_DR_KEYS):
        raise ValueError(f"rl_dr must be {{}} or a mapping of {', '.join(RL_DR_KEYS)}, "
                         f"got {rl_dr!r}")
    return dict(method=baselines.check_method(rl_dr["method"], env),
                agents=check_int("rl_dr agents", rl_dr["agents"]),
                timesteps=check_int("rl_dr timesteps", rl_dr["timesteps"]))


def rl_dr_pool(settings: study.StudySettings, rl_dr: dict, data_dir, folder,
               workers: int | None = None, progress: bool = True
               ) -> tuple[Population, np.ndarray]:
    """An RL positive control (step 10, where step 09's PPO-DR did not run): ``rl_dr``'s
    ``agents`` agents of RL-All's ``method`` (its zoo hyperparameters and network widths),
    seeds 0, 1, ..., each trained for ``timesteps`` on physics drawn anew at every reset
    from the study grid's ranges (``baselines.TrainConfig.randomise``), saved in ``folder``
    as ``<method>_dr`` with its return grids on the study's grid (each agent kept as it
    finishes; reused when made) -> (Population labelled ``<method>-DR``, (P, n_0, n_1))."""
    rl_dr = check_rl_dr(rl_dr, settings.env)
    grid, folder = settings.grid, Path(folder)
    hidden = Population.load(Path(data_dir) / layout.RL).hidden
    config = baselines.TrainConfig(
        timestep_cap=rl_dr["timesteps"], chunk_timesteps=rl_dr["timesteps"], hidden=hidden,
        randomise=tuple(grid.ranges[a] for a in grid.env.axis_names))
    name = f"{rl_dr['method'].lower().replace('-', '_')}_dr"
    made = baselines.parameters(rl_dr["agents"], config, (rl_dr["method"],), False)
    pop = Population.saved(folder / name, parameters=made)
    if pop is None:
        with parallel.executor(workers=workers) as pool:
            pop, _ = baselines.train_population(
                rl_dr["agents"], config, (rl_dr["method"],), require_solved=False,
                executor=pool, progress=progress, env=settings.env,
                finished=folder / layout.rl_finished(name),
                desc=RL_DR.format(method=rl_dr["method"]))
        pop.labels = np.full(len(pop), RL_DR.format(method=rl_dr["method"]))
        pop.meta["kind"] = "rl_dr"
        pop.save(folder / name)
    return pop, cached_return_grids(pop, folder / f"{name}_return_grids", settings)


def pool_bootstrap(grids, resamples: int, seed: int = 0) -> np.ndarray:
    """Joint robustness of a pool's agents resampled with replacement -> (resamples,)."""
    return stats.rl_bootstrap(grids, np.zeros(len(grids), dtype=int), resamples,
                              seed)["robustness_score"].to_numpy()
