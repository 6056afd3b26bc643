"""Robust populations: the paper's section-6 questions, answered per profile.

Four parts, each over seeds, each answer a verdict from intervals (``verdict``):

- **teams** (every study seed): each population's best team of k agents
  (``analysis.teams``: greedy, and exact for k <= 3), the agents needed for 90% and 99%
  of its joint robustness, and CVT-Sig's team of k against RL-All's, per k.
- **single agents** (every study seed): the most robust agent of each population
  against RL-All's, whether the training objective predicts an agent's robustness, and
  which descriptor terms go with it (``analysis.agents``).
- **stepping stones** (``stepping_seeds``): the contributors of ME-Last and CVT-Sig, as
  many randomly chosen agents of each, and RL-All's PPO agents, each fine-tuned by PPO
  from its own weights for ``finetune_timesteps`` (``methods.ppo``), then evaluated.
- **robustness-aware search** (``randomised_seeds``; ``analysis.robustness_aware``): ME-Last
  and CVT-Sig whose objective is the mean return on physics drawn from the grid's ranges
  (``QDConfig.randomise``), at the profile's generations and again stopped at the
  environment steps of a PPO pool trained with the same randomisation (``ppo_agents`` x
  ``ppo_timesteps``, which PPO rounds up to whole rollouts of 2048 steps).

Every job's result is saved as it finishes (populations and their return grids, atomically)
with what it was made from; a rerun skips what is done, so an interrupted run resumes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.analysis import agents, stats, study, teams
from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.evaluation.robustness import summarize
from sigqd_utils.evaluation.table import write_csv
from sigqd_utils.plumbing.checks import check_int

QD_KINDS = study.KINDS  # ("me_last", "cvt_sig")
REGION = (1.0, np.inf)  # a ratio question's claim: "A beats B" (A / B > 1)


@dataclass(frozen=True)
class Settings:
    """Step 09's settings: the seed study's (``study``), its seeds, and the parts' own."""

    study: study.StudySettings
    seeds: tuple[int, ...]
    stepping_seeds: tuple[int, ...]
    finetune_timesteps: int = 10_240
    team_limit: int | None = None  # at most this many agents per stepping-stone team
    randomised_seeds: tuple[int, ...] = (0,)
    ppo_agents: int = 4
    ppo_timesteps: int = 100_000
    rl_resamples: int = stats.RL_RESAMPLES

    def __post_init__(self):
        for name in ("seeds", "stepping_seeds", "randomised_seeds"):
            object.__setattr__(self, name, tuple(study.check_seeds(getattr(self, name))))
            if not set(getattr(self, name)) <= set(self.seeds) and name != "seeds":
                raise ValueError(f"{name} must be among the seed study's seeds {self.seeds}")
        for name in ("finetune_timesteps", "ppo_agents", "ppo_timesteps", "rl_resamples"):
            check_int(name, getattr(self, name))
        if self.team_limit is not None:
            check_int("team_limit", self.team_limit)

    @classmethod
    def from_parameters(cls, params: dict) -> "Settings":
        """The settings of step 09's parameters (as the pipeline injects them)."""
        s = study.StudySettings.from_parameters(params)
        step, rand = params.get("stepping", {}), params.get("randomised", {})
        given = dict(finetune_timesteps=step.get("timesteps"), team_limit=step.get("team_limit"),
                     ppo_agents=rand.get("ppo_agents"), ppo_timesteps=rand.get("ppo_timesteps"),
                     rl_resamples=params.get("rl_resamples"))
        # what the parameters leave out takes the dataclass's default (one source for it)
        return cls(s, params["seeds"], step.get("seeds", [s.seed]),
                   randomised_seeds=rand.get("seeds", [s.seed]),
                   **{k: v for k, v in given.items() if v is not None})

    @property
    def ranges(self) -> tuple:
        """The grid's ranges, one (low, high) per axis: where randomised physics are drawn."""
        return tuple(self.study.grid.ranges[a] for a in self.study.grid.env.axis_names)


def verdict(ci, region=REGION) -> str:
    """*supported*: the CI lies in ``region``; *contradicted*: it lies wholly outside;
    *inconclusive*: it reaches both (or there is no CI)."""
    lo, hi = ci
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "inconclusive"
    if region[0] < lo and hi <= region[1]:
        return "supported"
    if hi <= region[0] or lo > region[1]:
        return "contradicted"
    return "inconclusive"


def question(text: str, estimate: float, ci, basis: str) -> dict:
    """One row of a part's answers: the question, our ratio, its CI, basis and verdict."""
    return dict(question=text, estimate=float(estimate), ci_low=float(ci[0]),
                ci_high=float(ci[1]), basis=basis, verdict=verdict(ci))


def seed_ratio(x, y, confidence: float = stats.CONFIDENCE) -> tuple:
    """mean(x) / mean(y) of seeds paired by index, with its paired-bootstrap CI."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return float(x.mean() / y.mean()), stats.paired_ci(x, y, stats.ratio_of_means, confidence)


def versus_pool(x, pool_samples, seed: int = 0) -> tuple:
    """mean over seeds of ``x`` / a pool's value: the b-th bootstrap mean of the seeds over
    the pool's b-th resample (``pool_samples`` (B,)) -> percentile CI."""
    pool_samples = np.asarray(pool_samples, dtype=np.float64)
    means = stats.bootstrap_means(x, len(pool_samples), seed) if len(x) > 1 else \
        np.full(len(pool_samples), float(np.mean(x)))
    return stats.percentile_ci(means / pool_samples)


# ---- teams -------------------------------------------------------------------------------

def team_table(runs: dict, rl_pop: Population, rl_grids) -> pd.DataFrame:
    """teams.csv: per population and seed, k = 1 .. max(contributing, greedy's covering
    team) -> columns population, seed, k, robustness_score, method, team.
    ``runs``: {seed: {kind: (Population, return grids)}} of the study's seeds."""
    frames = []
    rl_seed = int(rl_pop.meta.get("seed", 0))
    for seed, label, grids in [(s, NAMES[k], f) for s, r in runs.items()
                             for k, (_, f) in r.items()] + [(rl_seed, "RL-All", rl_grids)]:
        order, _ = teams.greedy(grids)
        k_max = max(len(summarize(grids)["contributing"]), len(order))
        frames.append(teams.curve(grids, k_max).assign(population=label, seed=seed))
    out = pd.concat(frames, ignore_index=True)
    return out[["population", "seed", "k", "robustness_score", "method", "team"]]


def greedy_gap(table: pd.DataFrame) -> pd.DataFrame:
    """How far greedy is from the exact optimum, per population over its (seed, k <= 3)
    cases: cases, how many greedy solves exactly, the worst greedy / optimum."""
    wide = table.pivot_table(index=["population", "seed", "k"], columns="method",
                             values="robustness_score").dropna()
    share = (wide["greedy"] / wide["exact"]).groupby(level="population", sort=False)
    return pd.DataFrame(dict(cases=share.size(), greedy_optimal=share.apply(
        lambda r: int((r >= 1 - 1e-12).sum())), worst_share=share.min()))


def greedy_matrix(table: pd.DataFrame, population: str, k_max: int) -> np.ndarray:
    """(n_seeds, k_max) greedy scores of ``population`` (a covering team's score carried
    on to larger k)."""
    rows = []
    for _, g in table[(table.population == population) & (table.method == "greedy")].groupby(
            "seed"):
        s = g.sort_values("k")["robustness_score"].to_numpy()
        rows.append(np.concatenate([s[:k_max], np.full(max(0, k_max - len(s)), s[-1])]))
    return np.array(rows)


@dataclass
class TeamAnswers:
    """Step 09's teams: the agents each population needs per share of its joint robustness,
    CVT-Sig's team of k against RL-All's and ME-Last's per k with CIs (``versus``), the
    questions' rows, the k where CVT-Sig beats or loses to RL-All (``extent``: beats, loses)
    and RL-All's bootstrap of greedy team scores (``boot``: (resamples, k))."""

    needed: pd.DataFrame
    versus: pd.DataFrame
    answers: pd.DataFrame
    extent: dict
    boot: np.ndarray

    def save(self, folder) -> None:
        """``needed.csv`` and ``versus.csv`` in ``folder`` (``layout.TEAMS``)."""
        write_csv(self.needed.set_index("population"), Path(folder) / "needed.csv")
        write_csv(self.versus.set_index("k"), Path(folder) / "versus.csv")


def team_answers(table: pd.DataFrame, rl_pop: Population, rl_grids,
                 settings: Settings) -> TeamAnswers:
    """The teams' answers (``TeamAnswers``) from ``team_table``'s rows."""
    k_max = int(table["k"].max())
    greedy = {p: greedy_matrix(table, p, k_max) for p in ("ME-Last", "CVT-Sig", "RL-All")}
    boot = teams.rl_bootstrap(rl_grids, rl_pop.labels, k_max, settings.rl_resamples,
                              seed=settings.study.seed)
    needed = []
    for p, g in greedy.items():
        for share in teams.SHARES:
            n = np.array([teams.needed(row, row[-1], share) for row in g], dtype=np.float64)
            if p == "RL-All":
                ci = stats.percentile_ci([teams.needed(b, b[-1], share) for b in boot])
                basis = f"{len(boot)} stratified resamples"
            else:
                ci, basis = stats.mean_ci(n), f"{len(n)} seeds"
            needed.append(dict(population=p, share=share, agents=float(n.mean()),
                               ci_low=ci[0], ci_high=ci[1], basis=basis))
    versus = []
    for k in range(1, k_max + 1):
        cvt, me = greedy["CVT-Sig"][:, k - 1], greedy["ME-Last"][:, k - 1]
        rl = float(greedy["RL-All"][0, k - 1])
        vs_rl = versus_pool(cvt, boot[:, k - 1], settings.study.seed)
        est_me, vs_me = seed_ratio(cvt, me)
        versus.append(dict(k=k, cvt_sig=cvt.mean(), me_last=me.mean(), rl_all=rl,
                           cvt_sig_over_rl_all=cvt.mean() / rl, ci_low=vs_rl[0],
                           ci_high=vs_rl[1], verdict=verdict(vs_rl),
                           cvt_sig_over_me_last=est_me, me_ci_low=vs_me[0],
                           me_ci_high=vs_me[1], me_verdict=verdict(vs_me)))
    versus = pd.DataFrame(versus)
    beats = versus[versus.verdict == "supported"]["k"].tolist()
    loses = versus[versus.verdict == "contradicted"]["k"].tolist()
    answers = [question(f"A team of {k} CVT-Sig agents is more robust than a team of {k} "
                        f"RL-All agents", r.cvt_sig_over_rl_all, (r.ci_low, r.ci_high),
                        f"{len(greedy['CVT-Sig'])} seeds x {len(boot)} RL-All resamples")
               for k, r in zip(versus.k, versus.itertuples()) if k in (1, 2, 3, 5, 10)]
    return TeamAnswers(pd.DataFrame(needed), versus, pd.DataFrame(answers),
                       dict(beats=beats, loses=loses), boot)


# ---- single agents -----------------------------------------------------------------------

def agent_table(runs: dict, rl_pop: Population, rl_grids) -> pd.DataFrame:
    """agents.csv: every agent of every seed's populations and RL-All -> population, seed,
    agent, objective, robustness_score."""
    frames = []
    items = [(s, NAMES[k], p, f) for s, r in runs.items() for k, (p, f) in r.items()]
    for seed, label, pop, grids in items + [(int(rl_pop.meta.get("seed", 0)), "RL-All", rl_pop,
                                           rl_grids)]:
        frames.append(pd.DataFrame(dict(population=label, seed=seed, agent=np.arange(len(pop)),
                                        objective=pop.objective,
                                        robustness_score=agents.robustness_scores(grids))))
    return pd.concat(frames, ignore_index=True)


@dataclass
class SingleAnswers:
    """Step 09's single agents: every agent's objective and robustness (``agents``), the most
    robust agent per population against RL-All's best (``best``), Spearman's rho of objective
    and robustness (``correlations``) and of every descriptor term (``terms``), each a mean
    over seeds with its CI, and the questions' rows."""

    agents: pd.DataFrame
    best: pd.DataFrame
    correlations: pd.DataFrame
    terms: pd.DataFrame
    answers: pd.DataFrame

    def save(self, folder) -> None:
        """``agents.csv``, ``best.csv``, ``correlations.csv``, ``terms.csv`` in ``folder``."""
        for name in ("agents", "best", "correlations", "terms"):
            write_csv(getattr(self, name).set_index("population"), Path(folder) / f"{name}.csv")


def single_answers(table: pd.DataFrame, runs: dict, rl_pop: Population, rl_grids,
                   settings: Settings) -> SingleAnswers:
    """The single agents' answers (``SingleAnswers``) from ``agent_table``'s rows."""
    rl_scores = agents.robustness_scores(rl_grids)
    boot_best = rl_best_bootstrap(rl_scores, rl_pop.labels, settings.rl_resamples,
                                  settings.study.seed)
    best, corr, answers = [], [], []
    for label in ("ME-Last", "CVT-Sig"):
        g = table[table.population == label]
        tops = g.groupby("seed")["robustness_score"].max().to_numpy()
        ci = stats.mean_ci(tops)
        best.append(dict(population=label, best_agent=tops.mean(), ci_low=ci[0], ci_high=ci[1],
                         basis=f"{len(tops)} seeds"))
        ratio = versus_pool(tops, boot_best, settings.study.seed)
        answers.append(question(f"{label}'s most robust agent is more robust than RL-All's",
                                tops.mean() / rl_scores.max(), ratio,
                                f"{len(tops)} seeds x {len(boot_best)} RL-All resamples"))
        rhos = np.array([agents.spearman(s.objective, s.robustness_score)
                         for _, s in g.groupby("seed")])
        ci = stats.mean_ci(rhos[np.isfinite(rhos)])
        corr.append(dict(population=label, rho=np.nanmean(rhos), ci_low=ci[0], ci_high=ci[1],
                         basis=f"{np.isfinite(rhos).sum()} seeds"))
        answers.append(dict(question(f"{label}: training objective and robustness go together "
                                     f"(Spearman rho > 0)", np.nanmean(rhos), ci,
                                     f"{np.isfinite(rhos).sum()} seeds"),
                            verdict=verdict(ci, (0.0, 1.0))))
    lo, hi = stats.percentile_ci(boot_best)
    best.append(dict(population="RL-All", best_agent=rl_scores.max(), ci_low=lo, ci_high=hi,
                     basis=f"{len(boot_best)} stratified resamples"))
    terms = []
    for kind in QD_KINDS:
        names = None
        rhos = []
        for r in runs.values():
            pop, grids = r[kind]
            names = names or agents.term_names(kind, pop.meta.get("parameters", {}))
            rhos.append(agents.term_rhos(pop.descriptors, agents.robustness_scores(grids)))
        rhos = np.array(rhos)
        lo, hi = stats.mean_ci(rhos) if len(rhos) > 1 else (rhos[0], rhos[0])
        terms.append(pd.DataFrame(dict(population=NAMES[kind], term=names,
                                       rho=np.nanmean(rhos, axis=0), ci_low=lo, ci_high=hi)))
    terms = pd.concat(terms, ignore_index=True)
    terms["clear"] = (terms.ci_low > 0) | (terms.ci_high < 0)
    terms = terms.assign(size=terms.rho.abs()).sort_values(  # per population, largest |rho|
        ["population", "size"], ascending=[False, False], na_position="last", kind="stable")
    terms = terms.drop(columns="size").reset_index(drop=True)
    return SingleAnswers(table, pd.DataFrame(best), pd.DataFrame(corr), terms,
                         pd.DataFrame(answers))


def rl_best_bootstrap(scores, labels, resamples: int, seed: int = 0) -> np.ndarray:
    """RL-All's most robust agent over stratified resamples of its agents -> (resamples,)."""
    return np.array([scores[idx].max()
                     for idx in stats.stratified_resamples(labels, resamples, seed)])


# ---- the report ---------------------------------------------------------------------------

def answers_markdown(title: str, answers: pd.DataFrame) -> list[str]:
    lines = [f"## {title}", "", "| question | ours | 95% CI | basis | verdict |",
             "|---|---|---|---|---|"]
    lines += [f"| {r.question} | {r.estimate:.2f} | [{r.ci_low:.2f}, {r.ci_high:.2f}] | "
              f"{r.basis} | **{r.verdict}** |" for r in answers.itertuples()]
    return lines + [""]


@dataclass
class Answers:
    """Every part's tables and questions (the notebook fills them part by part)."""

    parts: dict = field(default_factory=dict)  # title -> answers DataFrame

    def table(self) -> pd.DataFrame:
        """Every question in one table: part, question, estimate, CI, basis, verdict."""
        return pd.concat([a.assign(part=name) for name, a in self.parts.items()],
                         ignore_index=True)[["part", "question", "estimate", "ci_low",
                                             "ci_high", "basis", "verdict"]]

    def markdown(self, title: str, plain_words: list[str]) -> str:
        lines = [f"# {title}", "", "In plain words:", ""] + [f"- {p}" for p in plain_words]
        lines += ["", "Verdicts: **supported** when the 95% CI of the ratio (or of rho) lies "
                  "above 1 (above 0), **contradicted** when it lies wholly below, "
                  "**inconclusive** when it reaches both.", ""]
        for name, answers in self.parts.items():
            lines += answers_markdown(name, answers)
        return "\n".join(lines)


def plain_words(answers: Answers, needed: pd.DataFrame, extent: dict,
                settings: Settings) -> list[str]:
    """The report's opening sentences: the agents each population needs, where CVT-Sig's
    teams beat or lose to RL-All's, then every question's verdict in one line."""
    need = needed.set_index(["population", "share"])
    words = ["Agents needed for 90% / 99% of the joint robustness (greedy teams): " + "; ".join(
        f"{p} {need.loc[(p, 0.9), 'agents']:.1f} / {need.loc[(p, 0.99), 'agents']:.1f}"
        for p in ("ME-Last", "CVT-Sig", "RL-All")) + "."]
    def ks(v):
        return ", ".join(map(str, v)) if v else "no k"
    words.append(f"A team of k CVT-Sig agents is more robust than one of k RL-All agents "
                 f"(CI above 1) for {ks(extent['beats'])}, less robust (CI below 1) for "
                 f"{ks(extent['loses'])}.")
    for part, rows in answers.parts.items():
        for r in rows.itertuples():
            words.append(f"{part}: *{r.question}*: **{r.verdict}** ({r.estimate:.2f} "
                         f"[{r.ci_low:.2f}, {r.ci_high:.2f}], {r.basis}).")
    return words
