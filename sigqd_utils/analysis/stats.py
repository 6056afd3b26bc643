"""Statistics of the seed study: intervals, not point values, decide the paper's claims.

Following rliable's practice (Agarwal et al., 2021): percentile bootstrap
confidence intervals, and the probability of improvement. We use
``scipy.stats.bootstrap`` (method "percentile", already pinned) rather than
rliable itself: rliable brings arch and its own pins for what is, over one
task and ten seeds, this same percentile bootstrap.

- Over seeds (ME-Last, CVT-Sig): each seed is one independent QD run; a
  column's interval is the bootstrap CI of its mean over seeds. ME-Last and
  CVT-Sig of the same seed share the emitter's random stream and the
  evaluation starts (common random numbers), so their ratio is paired by seed.
- RL-All (48 agents, 12 per method, trained once): a stratified bootstrap
  resamples 12 agents per method with replacement (``rl_bootstrap``).
- A ratio involving RL-All pairs the b-th bootstrap mean of the seeds with the
  b-th stratified resample of RL-All.
- Verdicts (``table.verdict``): *supported* when the CI lies in the claim's
  region, *contradicted* when it excludes both the region and the paper's
  value, *inconclusive* otherwise. "Alike" is an equivalence test (``equivalent``):
  the 90% CI inside a stated margin (TOST at 5%), used by ``analysis.discrimination``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from sigqd_utils.envs import DEFAULT, environment
from sigqd_utils.evaluation import table
from sigqd_utils.evaluation.robustness import summarize

CONFIDENCE = 0.95
# "alike" (issue 36): two one-sided tests at 5% read as the 90% CI inside the margin
EQUIVALENCE_CONFIDENCE = 0.90
EQUIVALENCE_MARGIN = (0.9, 1.1)  # a ratio this close to 1 counts as no difference
RESAMPLES = 10_000  # bootstrap resamples over seeds
RL_RESAMPLES = 2_000  # stratified resamples of RL-All's agents
QUANTITIES = table.COLUMNS[1:]  # Table 1's numeric columns


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def mean_ci(x, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
            seed: int = 0) -> tuple:
    """Percentile-bootstrap CI of the mean of ``x`` along axis 0 ((n,) or (n, ...)).

    A constant sample gives that constant; fewer than two values give NaN.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] < 2:
        nan = np.full(x.shape[1:], np.nan)
        return (nan, nan) if nan.ndim else (np.nan, np.nan)
    res = sps.bootstrap((x,), np.mean, axis=0, confidence_level=confidence,
                        n_resamples=resamples, method="percentile", rng=_rng(seed))
    lo, hi = res.confidence_interval
    return _clip_constant(x, lo, hi)


def _clip_constant(x, lo, hi):
    """Where the sample is constant the interval is exactly that constant (no round-off)."""
    const = np.all(x == x[0], axis=0)
    lo, hi = np.where(const, x[0], lo), np.where(const, x[0], hi)
    return (float(lo), float(hi)) if np.ndim(lo) == 0 else (lo, hi)


def paired_ci(x, y, statistic, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
              seed: int = 0) -> tuple:
    """Percentile CI of ``statistic(x, y, axis)`` resampling the pairs (x_i, y_i) together."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.shape[0] < 2:
        return np.nan, np.nan
    res = sps.bootstrap((x, y), statistic, paired=True, axis=0, confidence_level=confidence,
                        n_resamples=resamples, method="percentile", rng=_rng(seed))
    lo, hi = res.confidence_interval
    return (float(lo), float(hi)) if np.ndim(lo) == 0 else (lo, hi)


def ratio_of_means(x, y, axis=-1):
    return np.mean(x, axis=axis) / np.mean(y, axis=axis)


def probability_of_improvement(x, y) -> float:
    """P(X > Y) over all pairs of runs, ties counting one half (rliable's definition)."""
    x, y = np.asarray(x, dtype=np.float64)[:, None], np.asarray(y, dtype=np.float64)[None, :]
    return float(np.mean((x > y) + 0.5 * (x == y)))


def probability_of_improvement_ci(x, y, confidence: float = CONFIDENCE,
                                  resamples: int = RESAMPLES, seed: int = 0) -> tuple:
    """Percentile CI of ``probability_of_improvement``, resampling x and y independently."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if min(len(x), len(y)) < 2:
        return np.nan, np.nan

    def poi(a, b, axis=-1):
        a, b = np.moveaxis(a, axis, -1), np.moveaxis(b, axis, -1)
        gt = a[..., :, None] > b[..., None, :]
        eq = a[..., :, None] == b[..., None, :]
        return (gt + 0.5 * eq).mean(axis=(-2, -1))

    res = sps.bootstrap((x, y), poi, paired=False, confidence_level=confidence,
                        n_resamples=resamples, method="percentile", rng=_rng(seed))
    lo, hi = res.confidence_interval
    return float(lo), float(hi)


def equivalent(ci90, margin=EQUIVALENCE_MARGIN) -> bool:
    """Whether a ratio's 90% CI lies inside ``margin``: both one-sided tests (TOST) reject
    a difference beyond the margin at 5%."""
    lo, hi = ci90
    return bool(np.isfinite(lo) and np.isfinite(hi) and margin[0] <= lo and hi <= margin[1])


def bootstrap_means(x, resamples: int, seed: int = 0) -> np.ndarray:
    """(resamples,) means of ``x`` resampled with replacement (seeds -> their mean)."""
    x = np.asarray(x, dtype=np.float64)
    idx = _rng(seed).integers(0, len(x), size=(resamples, len(x)))
    return x[idx].mean(axis=1)


def stratified_resamples(labels, resamples: int, seed: int = 0):
    """Yield ``resamples`` index arrays, each every label's agents drawn with replacement
    (as many as it has), labels in order of first appearance: RL-All's stratified
    bootstrap, shared by every statistic computed over it."""
    labels = np.asarray(labels)
    groups = [np.flatnonzero(labels == m) for m in dict.fromkeys(labels.tolist())]
    rng = _rng(seed)
    for _ in range(resamples):
        yield np.concatenate([rng.choice(g, size=len(g), replace=True) for g in groups])


def rl_bootstrap(grids, labels, resamples: int = RL_RESAMPLES, seed: int = 0,
                 env: str | None = None) -> pd.DataFrame:
    """Stratified bootstrap of RL-All: resample each method's agents with replacement
    (as many as it has), recompute the joint return grid -> one row per resample with
    robustness_score, average_reward, contributing_solutions (duplicates count once).

    A resample of 12 holds 1 - (11/12)^12, about 65%, distinct agents, and a joint
    maximum can only lose by that: the distribution lies at or below the full set's
    value, so RL-All's interval is conservative (low), which favours CVT-Sig.
    """
    grids, labels = np.asarray(grids), np.asarray(labels)
    if resamples < 1 or grids.shape[0] != labels.shape[0]:
        raise ValueError(f"rl_bootstrap needs resamples >= 1 and one label per agent, got "
                         f"{resamples} resamples, {grids.shape[0]} agents, "
                         f"{labels.shape[0]} labels")
    rows = []
    for idx in stratified_resamples(labels, resamples, seed):
        s = summarize(grids[idx], env)
        rows.append((s["robustness_score"], s["average_reward"],
                     len(np.unique(idx[s["contributing"]]))))
    return pd.DataFrame(rows, columns=["robustness_score", "average_reward",
                                       "contributing_solutions"])


def percentile_ci(samples, confidence: float = CONFIDENCE) -> tuple:
    """The percentile interval of bootstrap ``samples``. Infinite samples (a ratio over a
    resample whose denominator is 0) are kept as such: the interval's end is then inf,
    read off the samples themselves (interpolating between two infs would give NaN)."""
    a = (1 - confidence) / 2
    x = np.asarray(samples, dtype=np.float64)
    method = "linear" if np.isfinite(x).all() else "inverted_cdf"
    lo, hi = np.quantile(x, [a, 1 - a], method=method)
    return float(lo), float(hi)


def summary(seed_table: pd.DataFrame, rl_point: pd.Series, rl_boot: pd.DataFrame,
            confidence: float = CONFIDENCE, published: bool = True) -> pd.DataFrame:
    """Mean, sd and CI of every Table 1 column per population, beside the paper's value.

    seed_table: ``study.seed_table`` rows (ME-Last, CVT-Sig per seed); rl_point: RL-All's
    Table 1 row; rl_boot: ``rl_bootstrap``. RL-All's estimate is its agents' value, its sd
    and CI those of the stratified bootstrap. ``published=False`` (an environment the
    paper did not run): the paper column is NaN.
    """
    def paper(pop, q):
        return table.PAPER.loc[pop, q] if published else np.nan
    rows = []
    for pop, g in seed_table.groupby("population", sort=False):
        for q in QUANTITIES:
            x = g[q].to_numpy(dtype=np.float64)
            lo, hi = mean_ci(x, confidence)
            rows.append((pop, q, x.mean(), x.std(ddof=1) if len(x) > 1 else np.nan, lo, hi,
                         f"{len(x)} seeds", paper(pop, q)))
    n_agents = int(rl_point["number_of_solutions"])
    for q in QUANTITIES:
        if q in rl_boot:
            lo, hi = percentile_ci(rl_boot[q], confidence)
            sd, basis = float(rl_boot[q].std(ddof=1)), \
                f"{len(rl_boot)} stratified resamples of {n_agents} agents"
        else:
            lo = hi = rl_point[q]
            sd, basis = 0.0 if np.isfinite(rl_point[q]) else np.nan, "fixed"
        rows.append(("RL-All", q, float(rl_point[q]), sd, lo, hi, basis, paper("RL-All", q)))
    return pd.DataFrame(rows, columns=["population", "quantity", "estimate", "sd", "ci_low",
                                       "ci_high", "basis", "paper"])


def mean_table(seed_table: pd.DataFrame, rl_point: pd.Series) -> pd.DataFrame:
    """Table 1 of the estimates: the seed means of ME-Last and CVT-Sig, RL-All's own row."""
    means = seed_table.groupby("population", sort=False)[list(QUANTITIES)].mean()
    return pd.concat([means, rl_point[list(QUANTITIES)].to_frame("RL-All").T.astype(float)])


def claims(seed_table: pd.DataFrame, rl_point: pd.Series, rl_boot: pd.DataFrame,
           confidence: float = CONFIDENCE) -> pd.DataFrame:
    """``table.claims`` of the seed means, with each ratio's CI and verdict.

    Ratios are of means. Between ME-Last and CVT-Sig the seeds are resampled in
    pairs; against RL-All the b-th bootstrap mean of the seeds is divided by RL-All's
    b-th stratified resample. The per-seed ratios are in ``per_seed_ratios``.
    """
    by = {p: g.sort_values("seed") for p, g in seed_table.groupby("population")}
    intervals, bases = [], []
    for c in table.CLAIMS:
        if "RL-All" in (c.numerator, c.denominator):
            seeds_pop = c.numerator if c.denominator == "RL-All" else c.denominator
            means = bootstrap_means(by[seeds_pop][c.column], len(rl_boot))
            rl = rl_boot[c.column].to_numpy(dtype=np.float64)
            with np.errstate(divide="ignore"):  # a resample of agents that all fail: inf
                ratio = means / rl if c.denominator == "RL-All" else rl / means
            intervals.append(percentile_ci(ratio, confidence))
            bases.append(f"{len(by[seeds_pop])} seeds x {len(rl_boot)} RL-All resamples")
        else:
            x, y = by[c.numerator][c.column], by[c.denominator][c.column]
            intervals.append(paired_ci(x, y, ratio_of_means, confidence))
            bases.append(f"{len(x)} paired seeds")
    out = table.claims(mean_table(seed_table, rl_point), intervals)
    out.insert(out.columns.get_loc("ci_low"), "basis", bases)
    return out


def per_seed_ratios(seed_table: pd.DataFrame) -> pd.DataFrame:
    """CVT-Sig / ME-Last per seed for every claim between them (columns: claim texts)."""
    wide = seed_table.pivot(index="seed", columns="population")
    return pd.DataFrame({c.text: wide[(c.column, c.numerator)] / wide[(c.column, c.denominator)]
                         for c in table.CLAIMS if "RL-All" not in (c.numerator, c.denominator)})


def cell_difference(a, b, confidence: float = CONFIDENCE, resamples: int = RESAMPLES):
    """Per-cell mean difference of joint return grids a - b ((n_seeds, n_g, n_l) each, paired
    by seed) -> (mean, ci_low, ci_high), each (n_g, n_l)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    d = a - b
    lo, hi = mean_ci(d.reshape(len(d), -1), confidence, resamples)
    return d.mean(axis=0), np.reshape(lo, d.shape[1:]), np.reshape(hi, d.shape[1:])


@dataclass(frozen=True)
class Judgement:
    """A seed study's answer: RL-All's point value and stratified bootstrap, the summary of
    every column with its CI, the claims with theirs and their verdicts, and the
    probability that CVT-Sig is more robust than ME-Last (with its CI)."""

    rl_point: pd.Series
    rl_boot: pd.DataFrame
    summary: pd.DataFrame
    claims: pd.DataFrame
    improvement: dict


def judge(seed_table: pd.DataFrame, rl_pop, rl_grids, resamples: int = RL_RESAMPLES,
          seed: int = 0) -> Judgement:
    """The verdicts of a seed study: ``seed_table`` (Table 1 of ME-Last and CVT-Sig per
    seed), RL-All's population and return grids (P, n_g, n_l), bootstrapped ``resamples``
    times from ``seed``."""
    rl_point = table.table1({"rl_all": rl_pop}, {"rl_all": rl_grids}).loc["RL-All"]
    rl_boot = rl_bootstrap(rl_grids, rl_pop.labels, resamples, seed=seed, env=rl_pop.env)
    robust = {p: g.sort_values("seed")["robustness_score"].to_numpy()
              for p, g in seed_table.groupby("population")}
    improvement = dict(p=probability_of_improvement(robust["CVT-Sig"], robust["ME-Last"]),
                       ci=probability_of_improvement_ci(robust["CVT-Sig"], robust["ME-Last"]),
                       basis=f"{len(robust['CVT-Sig'])} x {len(robust['ME-Last'])} seed pairs")
    published = environment(rl_pop.env).id == DEFAULT  # the paper ran CartPole only
    return Judgement(rl_point, rl_boot, summary(seed_table, rl_point, rl_boot,
                                                published=published),
                     claims(seed_table, rl_point, rl_boot), improvement)


def report(summary_table: pd.DataFrame, claims_table: pd.DataFrame, improvement: dict,
           title: str) -> str:
    """Markdown: Table 1 as estimate [95% CI] (paper) per population, the claims with
    their CIs and verdicts, the probability of improvement ({"p", "ci", "basis"})."""
    published = bool(summary_table["paper"].notna().any())
    lines = [f"# {title}", "", "Each cell: estimate [95% CI]"
             + (" (paper)" if published else " (the paper ran CartPole only)")
             + ". ME-Last and CVT-Sig: "
             "the mean over seeds, CI by bootstrap over seeds; RL-All: its trained agents, CI by "
             "stratified bootstrap over them (a resample holds fewer distinct agents, and a "
             "joint maximum can only lose by that: RL-All's interval lies at or below its "
             "value).", ""]
    cols = list(QUANTITIES)
    lines += ["| population | " + " | ".join(table.SHORT[c] for c in cols) + " | basis |",
              "|" + "---|" * (len(cols) + 2)]
    for pop, g in summary_table.groupby("population", sort=False):
        g = g.set_index("quantity")
        cells = []
        for c in cols:
            r = g.loc[c]
            n = {k: table.number(r[k], whole=True)
                 for k in ("ci_low", "ci_high", "estimate", "paper")}
            ci = "" if r["ci_low"] == r["ci_high"] or not np.isfinite(r["ci_low"]) else \
                f" [{n['ci_low']}, {n['ci_high']}]"
            cells.append(f"{n['estimate']}{ci}" + (f" ({n['paper']})" if published else ""))
        basis = ", ".join(dict.fromkeys(b for b in g["basis"] if b != "fixed"))
        lines.append(f"| {pop} | " + " | ".join(cells) + f" | {basis} |")
    lines += ["", "## The paper's claims", "",
              "| claim | paper | ours | 95% CI | basis | verdict |", "|---|---|---|---|---|---|"]
    for r in claims_table.itertuples():
        lines.append(f"| {r.claim} | {r.paper:.2f} | {r.ours:.2f} | [{r.ci_low:.2f}, "
                     f"{r.ci_high:.2f}] | {r.basis} | **{r.verdict}** |")
    p, (lo, hi) = improvement["p"], improvement["ci"]
    lines += ["", f"Probability of improvement, P(CVT-Sig's robustness score > ME-Last's): "
              f"**{p:.2f}** [95% CI {lo:.2f}, {hi:.2f}] ({improvement['basis']}).", "",
              "In plain words:", ""]
    lines += [f"- {plain_words(c, r)}" for c, r in zip(table.CLAIMS, claims_table.itertuples())]
    return "\n".join(lines + [""])


def plain_words(claim: table.Claim, row) -> str:
    """One sentence on a claim's verdict (row: a ``claims`` row with ours, CI, verdict)."""
    region = (f"≥ {claim.low:g}" if np.isinf(claim.high) else
              "< 1" if np.isinf(claim.low) else f"{claim.low:g}–{claim.high:g}")
    ci = f"{row.ours:.2f} [95% CI {row.ci_low:.2f}, {row.ci_high:.2f}]"
    paper_in = row.ci_low <= row.paper <= row.ci_high
    why = {"supported": f"the whole interval lies in the claim's region ({region})",
           "contradicted": f"the whole interval lies outside the claim's region ({region}) "
                           f"and excludes the paper's {row.paper:.2f}",
           "inconclusive": f"the interval reaches both in and out of the claim's region "
                           f"({region})" + (f" and holds the paper's {row.paper:.2f}"
                                            if paper_in else "")}
    return (f"*{claim.text}*: **{row.verdict}**. Our ratio is {ci} "
            f"(paper {row.paper:.2f}); {why[row.verdict]}.")
