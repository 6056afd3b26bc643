"""Table 1: solutions, contributing solutions, QD score, robustness score, average reward.

Definitions as in docs/design.md ("Table 1"): solutions = agents in the population (elites of
the result archive, or the RL agents); QD score = pyribs' ``qd_score`` of the
result archive (RL-All: none); the rest from ``robustness.summarize``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.envs import DEFAULT, environment
from sigqd_utils.evaluation.robustness import summarize
from sigqd_utils.plumbing.provenance import atomic_write

COLUMNS = ("population", "number_of_solutions", "contributing_solutions", "qd_score",
           "robustness_score", "average_reward")
# the paper's Table 1 as published: the one source of its numbers in this project
PAPER = pd.DataFrame([
    ("ME-Last", 612, 34, 312486, 58655, 146.6),
    ("CVT-Sig", 127, 20, 122101, 102199, 255.5),
    ("RL-All", 48, 16, np.nan, 101459, 253.6),
], columns=COLUMNS).set_index("population")


def table1(populations: dict[str, Population], return_grids: dict[str, np.ndarray]) -> pd.DataFrame:
    """Table 1: one row per population.

    Args:
        populations: {key: Population} (keys "me_last", "cvt_sig", "rl_all" are shown by
            their labels).
        return_grids: {key: (P, n_0, n_1) return grids}, one per agent of that population.

    Returns:
        DataFrame indexed by population: solutions, contributors, QD score, robustness
        score, average reward.
    """
    rows = []
    for key, pop in populations.items():
        if key not in return_grids:
            raise ValueError(f"no return grids for population {key!r}")
        if return_grids[key].shape[0] != len(pop):
            raise ValueError(f"return grids of {key!r} cover {return_grids[key].shape[0]} agents, "
                             f"the population has {len(pop)}: rerun the robustness step")
        s = summarize(return_grids[key], pop.env)
        rows.append((NAMES.get(key, key), len(pop), len(s["contributing"]),
                     pop.meta.get("qd_score", np.nan), s["robustness_score"],
                     s["average_reward"]))
    return pd.DataFrame(rows, columns=COLUMNS).set_index("population")


def write_csv(table: pd.DataFrame, path) -> None:
    atomic_write(path, lambda tmp: table.reset_index().to_csv(tmp, index=False,
                                                             float_format="%.6g"))


def read_csv(path) -> pd.DataFrame:
    return pd.read_csv(path).set_index("population")


def side_by_side(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Columns grouped by quantity, one sub-column per table ({name: table1})."""
    joined = pd.concat(tables, axis=1).swaplevel(axis=1)
    return joined[[(c, name) for c in COLUMNS[1:] for name in tables]]


@dataclass(frozen=True)
class Claim:
    """A claim of the paper about Table 1: the ratio numerator / denominator of ``column``
    lies in [low, high]."""

    text: str
    numerator: str
    denominator: str
    column: str
    low: float = -np.inf
    high: float = np.inf

    def ratio(self, t: pd.DataFrame) -> float:
        return float(t.loc[self.numerator, self.column] / t.loc[self.denominator, self.column])

    def holds(self, value: float) -> bool:
        return bool(self.low <= value <= self.high)


CLAIMS = (
    Claim("CVT-Sig's robustness is almost double ME-Last's (ratio >= 1.5)",
          "CVT-Sig", "ME-Last", "robustness_score", low=1.5),
    Claim("CVT-Sig's robustness is on par with RL-All's (ratio within 0.9..1.1)",
          "CVT-Sig", "RL-All", "robustness_score", low=0.9, high=1.1),
    Claim("CVT-Sig has fewer solutions than ME-Last",
          "CVT-Sig", "ME-Last", "number_of_solutions", high=np.nextafter(1, 0)),
    Claim("CVT-Sig needs fewer contributing solutions than ME-Last",
          "CVT-Sig", "ME-Last", "contributing_solutions", high=np.nextafter(1, 0)),
)
VERDICTS = ("supported", "contradicted", "inconclusive")


def verdict(claim: Claim, ci: tuple[float, float]) -> str:
    """*supported*: the CI lies in the claim's region; *contradicted*: it excludes both the
    region and the paper's value (a claim of a population the paper did not run, such as
    CVT-Sig-fit, has none: the region alone); *inconclusive*: otherwise (or no CI: NaN). An
    end may be infinite (a ratio over resamples whose denominator is 0)."""
    lo, hi = ci
    if np.isnan(lo) or np.isnan(hi):
        return "inconclusive"
    if claim.low <= lo and hi <= claim.high:
        return "supported"
    paper = claim.ratio(PAPER) if claim.numerator in PAPER.index else np.nan
    if (hi < claim.low or lo > claim.high) and not lo <= paper <= hi:
        return "contradicted"
    return "inconclusive"


def claims(table: pd.DataFrame, intervals=None) -> pd.DataFrame:
    """The paper's claims about Table 1, with the paper's value and ours; with
    ``intervals`` (one (low, high) CI of our ratio per claim, in ``CLAIMS`` order) also
    the CI and its verdict."""
    rows = [(c.text, round(c.ratio(PAPER), 3), round(c.ratio(table), 3),
             c.holds(c.ratio(table))) for c in CLAIMS]
    out = pd.DataFrame(rows, columns=["claim", "paper", "ours", "reproduces"])
    if intervals is not None:
        intervals = list(intervals)
        if len(intervals) != len(CLAIMS):
            raise ValueError(f"intervals must give one (low, high) per claim ({len(CLAIMS)}), "
                             f"got {len(intervals)}")
        out["ci_low"] = [round(float(lo), 3) for lo, _ in intervals]
        out["ci_high"] = [round(float(hi), 3) for _, hi in intervals]
        out["verdict"] = [verdict(c, ci) for c, ci in zip(CLAIMS, intervals)]
    return out


def distance_to_paper(table: pd.DataFrame) -> float:
    """The distance of a Table 1 to the paper's: the mean |ours - paper| / paper over the
    paper's 13 published numbers (every number but RL-All's solutions, 48 by design)."""
    cols = list(COLUMNS[1:])
    ours, paper = table.loc[PAPER.index, cols].astype(float), PAPER[cols].astype(float)
    rel = ((ours - paper).abs() / paper).to_numpy()
    rel[list(PAPER.index).index("RL-All"), cols.index("number_of_solutions")] = np.nan
    return float(np.nanmean(rel))


SHORT = {"number_of_solutions": "solutions", "contributing_solutions": "contributing",
         "qd_score": "QD score", "robustness_score": "robustness", "average_reward": "avg reward"}


def markdown(table: pd.DataFrame) -> str:
    """A GitHub table of ``table`` (any columns), numbers rounded for reading."""
    t = table.reset_index()
    head = "| " + " | ".join(" ".join(SHORT.get(x, str(x)) for x in c) if isinstance(c, tuple)
                             else SHORT.get(c, str(c)) for c in t.columns) + " |"
    rule = "|" + "---|" * len(t.columns)

    def cell(v):
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "no"
        if isinstance(v, (float, np.floating)):
            return number(v)
        return f"{v:,}" if isinstance(v, (int, np.integer)) else str(v)
    return "\n".join([head, rule] + ["| " + " | ".join(cell(v) for v in row) + " |"
                                     for row in t.itertuples(index=False)])


def number(v: float, whole: bool = False) -> str:
    """A number for reading: 2 decimals below 10, 1 below 1000, none above ("n/a" if not
    finite); ``whole``: whole numbers without decimals."""
    if not np.isfinite(v):
        return "n/a"
    if whole and float(v).is_integer():
        return f"{v:,.0f}"
    return f"{v:.2f}" if abs(v) < 10 else f"{v:,.1f}" if abs(v) < 1000 else f"{v:,.0f}"


def paper_qd(kind: str, env: str | None = None) -> dict | None:
    """The paper's number of elites and QD score of ``kind`` ("me_last" or "cvt_sig"),
    under the names of a QD history ({"num_elites": ..., "qd_score": ...}); None on an
    environment other than CartPole-v1 (the paper's only one)."""
    if environment(env).id != DEFAULT:
        return None
    row = PAPER.loc[NAMES[kind]]
    return {"num_elites": int(row["number_of_solutions"]), "qd_score": float(row["qd_score"])}


def paper_comparison(pop: Population, kind: str) -> str:
    """A small text table of this population's numbers next to the paper's Table 1 (its
    CartPole-v1 numbers; "n/a" on the other environments)."""
    env = environment(pop.env)
    paper = paper_qd(kind, env) or {"num_elites": "n/a", "qd_score": "n/a"}
    n, qd_score = len(pop), pop.meta["qd_score"]
    solved, best = env.solved_return, env.return_bounds[1]

    def per_elite(score, count):
        return "n/a" if isinstance(score, str) else round(score / max(count, 1), 1)
    rows = [("number of solutions (elites)", paper["num_elites"], n),
            (f"elites with objective >= {solved:g}", "n/a", int(np.sum(pop.objective >= solved))),
            ("QD score", paper["qd_score"] if isinstance(paper["qd_score"], str)
             else round(paper["qd_score"]), round(qd_score)),
            (f"QD score / elite (a mean return is at most {best:g})",
             per_elite(paper["qd_score"], paper["num_elites"]), per_elite(qd_score, n))]
    lines = [f"{'':50s} {'paper':>10s} {'ours':>10s}"]
    lines += [f"{name:50s} {p!s:>10s} {o!s:>10s}" for name, p, o in rows]
    return "\n".join(lines)


def episode_mode(profile_dir) -> str:
    """The episode mode ("terminate" or "fixed_horizon") a profile's results were made with
    (from its ME-Last run)."""
    return Population.load(f"{profile_dir}/me_last").meta["parameters"]["episode"]


def report(tables: dict[str, pd.DataFrame], title: str, published: bool = True) -> str:
    """Markdown: the tables beside the published one, the paper's claims checked on each,
    and a paragraph on which claims reproduce and which table comes closest to the
    paper ({name: table1}, e.g. {"terminate": ..., "fixed_horizon": ...}).
    ``published=False`` (an environment the paper did not run): no published column and
    no distance to it; the claims are checked all the same."""
    shown = {"published": PAPER, **tables} if published else tables
    lines = [f"# {title}", "", markdown(side_by_side(shown)), ""]
    verdicts, distance = {}, {}
    for name, t in tables.items():
        c = claims(t)
        verdicts[name] = c
        if published:
            distance[name] = distance_to_paper(t)
        lines += [f"## The paper's claims, {name}", "", markdown(c.set_index("claim")), ""]
    closest = f"; closest: {min(distance, key=distance.get)}" if len(distance) > 1 else ""
    parts = []
    for name, c in verdicts.items():
        held = [f"{i + 1}" for i, ok in enumerate(c["reproduces"]) if ok]
        parts.append(f"{name}: {len(held)} of {len(c)} claims reproduce"
                     + (f" (claim{'s' * (len(held) > 1)} {', '.join(held)})" if held else ""))
    distances = ("Distance to the paper (mean relative difference over its 13 published "
                 "numbers): " + ", ".join(f"{n} {d:.0%}" for n, d in distance.items())
                 + f"{closest}.") if published else ""
    lines += ["## Summary", "", "; ".join(parts) + ". " + distances, ""]
    return "\n".join(lines)
