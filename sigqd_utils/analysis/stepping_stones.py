"""Stepping stones (step 09; paper, section 6): do a population's agents make better
starting points for PPO than others? Teams of each QD population (its contributors, and as
many random agents) and of RL-All are fine-tuned agent by agent for a fixed budget
(``methods.ppo.train`` from their own weights), evaluated on the challenge grid, and their
joint robustness compared (``stepping_answers``); each team is saved as it finishes and
reused by a rerun (docs/design.md, "Robust populations").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.analysis import stats, teams
from sigqd_utils.analysis.robust_populations import (
    QD_KINDS,
    Settings,
    question,
    seed_ratio,
    versus_pool,
)
from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.core.rollout import rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.evaluation.robustness import evaluate_population, summarize
from sigqd_utils.methods import ppo
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.provenance import (
    plain,
    read_json,
    record_run,
    write_npz_compressed,
)

TEAMS = ("contributors", "random")  # the stepping stones' teams of a QD population
DEFAULT_EPISODES = 100  # episodes of default CartPole-v1 per agent: its own return


def team_members(pop: Population, grids, team: str, n: int, seed: int) -> np.ndarray:
    """The agents of a stepping-stone team: the contributors (Table 1's), or ``n`` agents
    drawn without replacement from the population (seeded by ``seed``)."""
    if team == "contributors":
        return summarize(grids)["contributing"][:n]
    rng = np.random.default_rng(np.random.SeedSequence([seed, 22]))
    return np.sort(rng.choice(len(pop), size=min(n, len(pop)), replace=False))


def stepping_jobs(runs: dict, rl_pop: Population, rl_grids, settings: Settings) -> dict:
    """{(seed, population, team): (source Population, member indices)} of every team to
    fine-tune: per stepping seed, each QD population's contributors and as many random
    agents; RL-All's PPO agents once (seed: RL-All's)."""
    jobs = {}
    for s in settings.stepping_seeds:
        for kind in QD_KINDS:
            pop, grids = runs[s][kind]
            n = len(summarize(grids)["contributing"])
            n = min(n, settings.team_limit or n)
            for team in TEAMS:
                jobs[(s, NAMES[kind], team)] = (pop, team_members(pop, grids, team, n, s))
    ppo_idx = np.flatnonzero(rl_pop.labels == "PPO")[:settings.team_limit or None]
    jobs[(int(rl_pop.meta.get("seed", 0)), "RL-All", "PPO")] = (rl_pop, ppo_idx)
    return jobs


def finetune_seed(seed: int, index: int) -> int:
    """PPO's seed for fine-tuning agent ``index`` of a team from study seed ``seed``."""
    return int(np.random.SeedSequence([seed, index, 22]).generate_state(1)[0] % 2**31)


def run_stepping(runs: dict, rl_pop: Population, rl_grids, settings: Settings, out_dir,
                 executor=None, progress: bool = True) -> pd.DataFrame:
    """Fine-tune every team of ``stepping_jobs`` (PPO per agent, on ``executor``), evaluate
    it, save each as ``<out_dir>/seed_<s>/<population>_<team>`` (Population and
    ``_profiles``) -> stepping.csv rows: seed, population, team, agents, timesteps,
    original (the team's joint robustness), finetuned, population_robustness."""
    out_dir = Path(out_dir)
    jobs = stepping_jobs(runs, rl_pop, rl_grids, settings)
    made = dict(finetune_timesteps=settings.finetune_timesteps, grid=settings.study.grid.record(),
                rollouts=settings.study.rollouts, robustness_seed=settings.study.seed)
    todo = {key: v for key, v in jobs.items()
            if not _saved(_team_path(out_dir, key), made, v[1])}
    pending = [(key, i) for key, (_, members) in todo.items() for i in members]
    bar = progress_bar(total=len(pending), desc="stepping stones (PPO fine-tuning)",
                       unit="agent", disable=not progress)
    results = {}
    args = [(settings.finetune_timesteps, finetune_seed(key[0], int(i)),
             jobs[key][0].params[i]) for key, i in pending]
    if executor is None:
        outs = (ppo.train(*a) for a in args)
    else:
        futures = [executor.submit(ppo.train, *a) for a in args]
        outs = (f.result() for f in futures)
    for (key, _), out in zip(pending, outs):
        results.setdefault(key, []).append(out)
        bar.update(1)
        if len(results[key]) == len(todo[key][1]):
            _save_team(out_dir, key, todo[key], results.pop(key), made, settings)
    bar.close()
    rows = []
    for key, (_, members) in jobs.items():
        seed, label, team = key
        saved, grids = _load_team(_team_path(out_dir, key))
        source_grids = rl_grids if label == "RL-All" else runs[seed][_kind(label)][1]
        rows.append(dict(seed=seed, population=label, team=team, agents=len(members),
                         timesteps_per_agent=int(np.max(saved.meta["timesteps"])),
                         original=teams.score(source_grids, members),
                         finetuned=float(grids.reshape(len(grids), -1).max(axis=0).sum()),
                         population_robustness=float(source_grids.max(axis=0).sum())))
    return pd.DataFrame(rows)


def _kind(label: str) -> str:
    return {v: k for k, v in NAMES.items()}[label]


def _team_path(out_dir, key) -> Path:
    seed, label, team = key
    return Path(out_dir) / f"seed_{seed}" / f"{_kind(label)}_{team.lower()}"


def _saved(path: Path, made: dict, members) -> bool:
    meta = read_json(path.with_suffix(".json")) or {}
    return meta.get("made") == plain(made) and meta.get("members") == [int(i) for i in members] \
        and Path(f"{path}_return_grids.npz").exists()


def _save_team(out_dir, key, job, outs, made, settings: Settings) -> None:
    pop, members = job
    path = _team_path(out_dir, key)
    params = np.stack([o["params"] for o in outs])
    tuned = Population(params=params, activation=[o["activation"] for o in outs],
                       labels=np.full(len(outs), f"{key[1]}+PPO"),
                       objective=default_returns(params),
                       descriptors=np.empty((len(outs), 0)),
                       meta=dict(kind="finetuned", source=key[1], team=key[2], seed=key[0],
                                 members=[int(i) for i in members], made=plain(made),
                                 timesteps=[o["timesteps"] for o in outs]))
    record_run(path.parent, path.name, seconds=[o["seconds"] for o in outs])
    grids = evaluate_population(tuned, settings.study.grid, settings.study.rollouts,
                              seed=settings.study.seed, episode=settings.study.episode)
    write_npz_compressed(Path(f"{path}_return_grids.npz"), **{layout.GRIDS_KEY: grids})
    tuned.save(path)  # its .json last: the done marker


def _load_team(path: Path):
    with np.load(f"{path}_return_grids.npz", allow_pickle=False) as z:
        return Population.load(path), z[layout.GRIDS_KEY]


def default_returns(params, activation: str = "tanh", episodes: int = DEFAULT_EPISODES,
                    seed: int = 0) -> np.ndarray:
    """(P,) each agent's mean return on CartPole-v1 as gymnasium makes it."""
    return rollout(MLP(activation=activation), params, rollouts=episodes,
                   seed=seed).returns[:, 0].mean(axis=1)


def stepping_answers(rows: pd.DataFrame, rl_pop: Population, rl_grids,
                     settings: Settings) -> pd.DataFrame:
    """The stepping stones' questions, each a ratio of joint robustness with its CI."""
    boot = stats.rl_bootstrap(rl_grids, rl_pop.labels, settings.rl_resamples,
                              seed=settings.study.seed)["robustness_score"].to_numpy()
    answers = []
    for label in ("CVT-Sig", "ME-Last"):
        c = rows[(rows.population == label) & (rows.team == "contributors")].sort_values("seed")
        r = rows[(rows.population == label) & (rows.team == "random")].sort_values("seed")
        n = f"{len(c)} paired seeds"
        est, ci = seed_ratio(c.finetuned, c.population_robustness)
        answers.append(question(f"{label}'s contributors fine-tuned by PPO are more robust "
                                f"than {label} itself (diversity alone)", est, ci, n))
        rl = float(rl_grids.max(axis=0).sum())
        answers.append(question(f"{label}'s contributors fine-tuned by PPO are more robust "
                                f"than RL-All (gradients alone)", c.finetuned.mean() / rl,
                                versus_pool(c.finetuned, boot, settings.study.seed),
                                f"{len(c)} seeds x {len(boot)} RL-All resamples"))
        est, ci = seed_ratio(c.finetuned, r.finetuned)
        answers.append(question(f"{label}'s contributors make better stepping stones than as "
                                f"many random {label} agents", est, ci, n))
    return pd.DataFrame(answers)
