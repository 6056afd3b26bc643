"""Does it generalise? The paper's four claims on every environment, side by side (issue 17).

Each environment has its own profile (``ENVIRONMENT_PROFILES``: CartPole-v1's is ``paper``)
whose steps 02-07 make its populations, its robustness challenge and its seed study; this
module reads each study's ``seeds/claims.csv`` (the claims' ratios, 95% intervals and
verdicts) and ``seeds/summary.csv`` (each population's robustness score with its interval)
and puts them in one table. Robustness scores count returns above the environment's worst
(``robustness.summarize``); ``normalised`` divides them by the grid's cells times the
span of returns, so that 0 is the worst return in every cell and 1 the best, on every
environment. An environment whose profile has not run yet is listed as such.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.envs import environment
from sigqd_utils.evaluation.robustness import load_profiles
from sigqd_utils.evaluation.table import CLAIMS, markdown
from sigqd_utils.plumbing import layout

ENVIRONMENT_PROFILES = {"CartPole-v1": "paper", "Acrobot-v1": "acrobot",
                        "MountainCar-v0": "mountain_car", "Pendulum-v1": "pendulum"}
SHORT_CLAIMS = ("CVT-Sig / ME-Last robustness ≥ 1.5", "CVT-Sig / RL-All robustness in 0.9–1.1",
                "CVT-Sig has fewer solutions", "CVT-Sig has fewer contributors")
POPULATIONS = ("ME-Last", "CVT-Sig", "RL-All")


def has_study(profile_dir) -> bool:
    """Whether a profile's results hold every file of ``layout.GENERALISE_READS``."""
    return all((Path(profile_dir) / f).exists() for f in layout.GENERALISE_READS)


def study(profile_dir) -> tuple[pd.DataFrame, pd.DataFrame, tuple] | None:
    """A profile's (claims, summary, grid shape) from its seed study, or None if absent
    (or if any of ``layout.GENERALISE_READS`` is)."""
    if not has_study(profile_dir):
        return None
    files = [Path(profile_dir) / f for f in layout.GENERALISE_READS]
    _, grid = load_profiles(files[2])
    return pd.read_csv(files[0]), pd.read_csv(files[1]), grid.shape


def gather(folders: dict) -> pd.DataFrame:
    """{environment: its profile's results folder} -> one row per environment and claim:
    environment, profile, claim (short), ours, ci_low, ci_high, verdict, basis; an
    environment without results gets the verdict "not run"."""
    rows = []
    for env_id, folder in folders.items():
        profile = Path(folder).name
        found = study(folder)
        for i, short in enumerate(SHORT_CLAIMS):
            if found is None:
                rows.append((env_id, profile, short, np.nan, np.nan, np.nan, "not run", ""))
                continue
            c = found[0].iloc[i]
            if c["claim"] != CLAIMS[i].text:
                raise ValueError(f"{profile}: claim {i} is {c['claim']!r}, expected "
                                 f"{CLAIMS[i].text!r}: rerun its step 07")
            rows.append((env_id, profile, short, c["ours"], c["ci_low"], c["ci_high"],
                         c["verdict"], c["basis"]))
    return pd.DataFrame(rows, columns=["environment", "profile", "claim", "ours", "ci_low",
                                       "ci_high", "verdict", "basis"])


def normalised_robustness(folders: dict) -> pd.DataFrame:
    """{environment: results folder} -> per environment and population: the robustness
    score's estimate and 95% interval normalised to [0, 1] (the score / (cells x (best -
    worst return)))."""
    rows = []
    for env_id, folder in folders.items():
        found = study(folder)
        if found is None:
            continue
        _, summary, shape = found
        worst, best = environment(env_id).return_bounds
        scale = float(np.prod(shape)) * (best - worst)
        score = summary[summary["quantity"] == "robustness_score"].set_index("population")
        for pop in POPULATIONS:
            r = score.loc[pop]
            rows.append((env_id, pop, r["estimate"] / scale, r["ci_low"] / scale,
                         r["ci_high"] / scale, r["basis"]))
    return pd.DataFrame(rows, columns=["environment", "population", "normalised",
                                       "ci_low", "ci_high", "basis"])


FAILED = 0.05  # a cell every agent fails: its joint return within 5% of the span above the worst


def challenge_reach(folders: dict) -> pd.DataFrame:
    """{environment: results folder} -> per environment how hard its robustness challenge
    is, from its main run's profiles (every agent of every population, seed 0): the axes
    with their ranges and defaults, the share of cells where some agent solves (the
    joint return >= the environment's solved return) and the share where every agent
    fails (the joint return within ``FAILED`` of the span above the worst return); how
    many of RL-All's agents solved in training ("3 of 3")."""
    rows = []
    for env_id, folder in folders.items():
        if not has_study(folder):
            continue
        fits, grid = load_profiles(Path(folder) / layout.PROFILES)
        env = grid.env
        joint = np.max([np.max(f, axis=0) for f in fits.values()], axis=0)  # (n_0, n_1)
        worst, best = env.return_bounds
        axes = "; ".join(f"{a.symbol} ∈ [{grid.ranges[a.name][0]:g}, "
                         f"{grid.ranges[a.name][1]:g}] (default {a.default:g})"
                         for a in env.axes)
        agents = pd.read_csv(Path(folder) / layout.rl_agents())
        kept = agents[agents["kept"].astype(bool)]
        rows.append((env_id, axes, "×".join(map(str, grid.shape)),
                     float(np.mean(joint >= env.solved_return)),
                     float(np.mean(joint <= worst + FAILED * (best - worst))),
                     f"{int(kept['solved'].astype(bool).sum())} of {len(kept)}"))
    return pd.DataFrame(rows, columns=["environment", "axes", "cells", "solved_somewhere",
                                       "failed_by_all", "rl_solved"])


def interval(v, lo, hi) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:.2f} [{lo:.2f}, {hi:.2f}]"


def plain_words(table: pd.DataFrame) -> list[str]:
    """Sentences from the verdicts: where each claim holds, fails, or is undecided."""
    ran = table[table["verdict"] != "not run"]
    envs = list(dict.fromkeys(ran["environment"]))
    missing = sorted(set(table["environment"]) - set(envs))
    lines = []
    first = ran[ran["claim"] == SHORT_CLAIMS[0]]
    above = first[first["ci_low"] > 1]["environment"].tolist()
    below = first[first["ci_high"] < 1]["environment"].tolist()
    lines.append(f"CVT-Sig is more robust than ME-Last (the ratio's interval above 1) on "
                 f"{len(above)} of {len(envs)} environments ({', '.join(above) or 'none'})"
                 + (f", less robust on {', '.join(below)}" if below else "") + ".")
    for short in SHORT_CLAIMS:
        rows = ran[ran["claim"] == short]
        parts = [f"{v} on {', '.join(rows[rows['verdict'] == v]['environment'])}"
                 for v in ("supported", "contradicted", "inconclusive")
                 if (rows["verdict"] == v).any()]
        lines.append(f"*{short}*: {'; '.join(parts)}.")
    if missing:
        lines.append(f"Not run yet: {', '.join(missing)} (their profiles' results are not "
                     f"in this checkout).")
    return lines


def report(table: pd.DataFrame, normalised: pd.DataFrame, title: str,
           reach: pd.DataFrame | None = None) -> str:
    """Markdown: plain words first, then the claims per environment, the normalised
    robustness scores and (``challenge_reach``) how hard each challenge is."""
    wide = table.assign(cell=[
        ("not run" if v == "not run" else f"{interval(o, lo, hi)} **{v}**")
        for o, lo, hi, v in zip(table["ours"], table["ci_low"], table["ci_high"],
                                table["verdict"])])
    claims = wide.pivot(index="environment", columns="claim", values="cell")
    claims = claims.loc[list(dict.fromkeys(table["environment"])), list(SHORT_CLAIMS)]
    basis = table.groupby("environment", sort=False)["basis"].first()
    claims["seeds"] = [b.split(" paired")[0] if b else "" for b in basis.loc[claims.index]]
    lines = [f"# {title}", "", *[f"- {s}" for s in plain_words(table)], "",
             "## The paper's claims per environment", "",
             "Each cell: our ratio [95% CI] and its verdict (the CIs as in step 07: over "
             "seeds for ME-Last and CVT-Sig, by stratified bootstrap for RL-All).", "",
             markdown(claims.rename_axis("environment")), ""]
    if len(normalised):
        n = normalised.assign(cell=[interval(v, lo, hi) for v, lo, hi in zip(
            normalised["normalised"], normalised["ci_low"], normalised["ci_high"])])
        wide_n = n.pivot(index="environment", columns="population", values="cell")
        wide_n = wide_n.loc[list(dict.fromkeys(normalised["environment"])), list(POPULATIONS)]
        lines += ["## Robustness scores normalised to [0, 1]", "",
                  "The joint profile's mean return, 0 at the environment's worst return and "
                  "1 at its best, comparable across environments.", "",
                  markdown(wide_n.rename_axis("environment")), ""]
    if reach is not None and len(reach):
        shown = reach.assign(solved_somewhere=[f"{v:.0%}" for v in reach["solved_somewhere"]],
                             failed_by_all=[f"{v:.0%}" for v in reach["failed_by_all"]])
        lines += ["## How hard is each challenge?", "",
                  "The grid's axes and their ranges (each includes the default); the share "
                  "of its cells where some agent of the three populations solves (its "
                  "return reaches the environment's solved return), and where every agent "
                  f"fails (within {FAILED:.0%} of the return span above the worst): the "
                  "challenge reaches from where agents solve to where all of them fail; "
                  "and how many of RL-All's agents solved the default environment in "
                  "training (the paper's RL-All: all of them).", "",
                  markdown(shown.set_index("environment").rename(columns={
                      "solved_somewhere": "cells some agent solves",
                      "failed_by_all": "cells every agent fails",
                      "rl_solved": "RL-All agents solved"})), ""]
    return "\n".join(lines)
