"""Does it generalise? step 11's report in words and tables (``report``) and the verdict
at a glance (``glance``, the README's), from ``analysis.generalise``'s rows: the claims per
environment on both scores, the positive controls, the claims at equal team size, how hard
each challenge is and where it can tell populations apart.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from sigqd_utils.analysis.equal_standing import FIT_LABEL, KS
from sigqd_utils.analysis.generalise import (
    FAILED,
    POPULATIONS,
    SHORT_CLAIMS,
    SHORT_CONTROL,
    SHORT_FIT_CLAIMS,
    study,
    whole_populations,
)
from sigqd_utils.evaluation.table import markdown


def interval(v, lo, hi) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:.2f} [{lo:.2f}, {hi:.2f}]"


def discrimination_words(reach: pd.DataFrame) -> list[str]:
    """One sentence on where the challenge tells populations apart (``challenge_reach``)."""
    if reach is None or "discriminates" not in reach or reach["discriminates"].isna().all():
        return []
    by = {v: reach[reach["discriminates"] == v]["environment"].tolist()
          for v in ("yes", "reversed", "no", "no control")}
    parts = [f"the positive controls are more robust on {', '.join(by['yes'])}"] if by["yes"] \
        else []
    if by["reversed"]:
        parts.append(f"less robust on {', '.join(by['reversed'])} (the challenge resolves the "
                     f"difference, but the control does not control it)")
    if by["no"]:
        parts.append(f"not distinguishable on {', '.join(by['no'])}")
    if by["no control"]:
        parts.append(f"absent on {', '.join(by['no control'])}")
    lines = [f"Does the challenge discriminate (gap closed, step 10)? {'; '.join(parts)}. Where "
             f"it does not, that environment's verdicts are untested: they could not have "
             f"said yes."]
    if "calibrated_discriminates" in reach and reach["calibrated_discriminates"].notna().any():
        ran = reach[reach["calibrated_discriminates"].notna()]
        lines.append("On the calibrated grids (robustness-aware runs on their ranges as the "
                     "controls): " + "; ".join(f"{r.environment} {r.calibrated_discriminates}"
                                               for r in ran.itertuples()) + ".")
    return lines


def plain_words(table: pd.DataFrame, score: str = "paper", grid: str = "challenge") -> list[str]:
    """Sentences from the verdicts on ``score`` and ``grid``: where each claim holds, fails,
    is equivalent or undecided."""
    table = whole_populations(table)
    ran = table[(table["verdict"] != "not run") & (table["score"] == score)
                & (table["grid"] == grid)]
    envs = list(dict.fromkeys(table["environment"][table["verdict"] != "not run"]))
    missing = sorted(set(table["environment"]) - set(envs))
    lines = []
    first = ran[ran["claim"] == SHORT_CLAIMS[0]]
    above = first[first["ci_low"] > 1]["environment"].tolist()
    below = first[first["ci_high"] < 1]["environment"].tolist()
    lines.append(f"CVT-Sig is more robust than ME-Last (the ratio's interval above 1) on "
                 f"{len(above)} of {len(envs)} environments ({', '.join(above) or 'none'})"
                 + (f", less robust on {', '.join(below)}" if below else "") + ".")
    for short in dict.fromkeys(ran["claim"]):
        rows = ran[ran["claim"] == short]
        parts = [f"{v} on {', '.join(rows[rows['verdict'] == v]['environment'])}"
                 for v in ("supported", "equivalent", "contradicted", "inconclusive")
                 if (rows["verdict"] == v).any()]
        alike = rows[rows["equivalent"].astype(object).eq(True)
                     & (rows["verdict"] != "equivalent")]["environment"].tolist()
        lines.append(f"*{short}*: {'; '.join(parts)}"
                     + (f" (no difference, the 90% CI within the margin: {', '.join(alike)})"
                        if alike else "") + ".")
    if missing:
        lines.append(f"Not run yet: {', '.join(missing)} (their profiles' results are not "
                     f"in this checkout).")
    return lines


def _cell(r) -> str:
    if r["verdict"] == "not run":
        return "not run"
    alike = " (alike)" if r["equivalent"] is True and r["verdict"] != "equivalent" else ""
    return f"{interval(r['ours'], r['ci_low'], r['ci_high'])} **{r['verdict']}**{alike}"


def claims_table(table: pd.DataFrame, score: str, grid: str = "challenge") -> pd.DataFrame:
    """One score's claims on one grid as environment rows x claim columns of "ratio [CI]
    **verdict**"."""
    table = whole_populations(table)
    rows = table[(table["score"] == score) & (table["grid"] == grid)]
    wide = rows.assign(cell=[_cell(r) for _, r in rows.iterrows()]).pivot(
        index="environment", columns="claim", values="cell")
    envs = [e for e in dict.fromkeys(table["environment"]) if e in wide.index]
    return wide.loc[envs, list(dict.fromkeys(rows["claim"]))].fillna("")


def _alike(r) -> str:
    """" (alike)" where a row's 90% CI lies inside the equivalence margin but its verdict is
    another."""
    return " (alike)" if r.equivalent is True and r.verdict != "equivalent" else ""


def _fit_and_single(table: pd.DataFrame, env: str) -> pd.DataFrame:
    """The glance's extra rows of ``env`` on the paper's score: CVT-Sig-fit / ME-Last whole,
    then CVT-Sig and CVT-Sig-fit / ME-Last between their best single agents (k = 1)."""
    if "k" not in table:
        return table.iloc[:0]
    rows = table[(table["environment"] == env) & (table["score"] == "paper")
                 & (table["grid"] == "challenge") & (table["verdict"] != "not run")]
    whole = rows[rows["k"].isna() & (rows["claim"] == SHORT_FIT_CLAIMS[0])]
    single = rows[(rows["k"] == 1) & rows["claim"].isin([SHORT_CLAIMS[0], SHORT_FIT_CLAIMS[0]])]
    return pd.concat([whole, single])


def equal_size_table(table: pd.DataFrame, score: str) -> pd.DataFrame:
    """The robustness claims of CVT-Sig and CVT-Sig-fit on ``score`` (challenge grid), whole
    and at each team size: rows (environment, claim) x columns "whole", "k = 1", ..."""
    claims = [*SHORT_CLAIMS[:2], *SHORT_FIT_CLAIMS]
    rows = table[(table["score"] == score) & (table["grid"] == "challenge")
                 & table["claim"].isin(claims) & (table["verdict"] != "not run")]
    if "k" not in rows or rows["k"].isna().all():
        return pd.DataFrame()
    size = ["whole" if pd.isna(k) else f"k = {k}" for k in rows["k"]]
    wide = rows.assign(size=size, cell=[_cell(r) for _, r in rows.iterrows()]).pivot(
        index=["environment", "claim"], columns="size", values="cell")
    order = [(e, c) for e in dict.fromkeys(rows["environment"]) for c in claims
             if (e, c) in wide.index]
    return wide.loc[order, [c for c in ["whole", *(f"k = {k}" for k in KS)]
                            if c in wide.columns]].fillna("")


def _wide_scores(scores: pd.DataFrame, value: str) -> pd.DataFrame:
    cells = scores.assign(cell=[interval(v, lo, hi) for v, lo, hi in zip(
        scores[value], scores["ci_low"], scores["ci_high"])])
    wide = cells.pivot(index="environment", columns="population", values="cell")
    shown = [p for p in (*POPULATIONS[:2], FIT_LABEL, *POPULATIONS[2:]) if p in wide.columns]
    return wide.loc[list(dict.fromkeys(scores["environment"])), shown].fillna("not run")


def _calibrated_lines(table: pd.DataFrame) -> list[str]:
    """The calibrated challenge's section (gap closed), or nothing where none ran."""
    cal_rows = table[table["grid"] == "calibrated"]
    if not len(cal_rows):
        return []
    controls = cal_rows[cal_rows["claim"].astype(str).str.startswith(SHORT_CONTROL)]
    seeds = ", ".join(f"{env} {basis.split(' paired')[0]}" for env, basis in
                      controls.groupby("environment", sort=False)["basis"].first().items())
    return ["## The calibrated challenge, gap closed", "",
            f"Each environment's populations (seeds: {seeds}) on its calibrated grid, "
            "against robustness-aware runs of the same seeds drawing their physics from "
            "that grid's ranges (the positive controls); gap closed up to the best "
            "return known there.", "",
            *[f"- {s}" for s in plain_words(table, "gap_closed", "calibrated")], "",
            markdown(claims_table(table, "gap_closed", "calibrated")
                     .rename_axis("environment")), ""]


def _equal_size_lines(table: pd.DataFrame) -> list[str]:
    """The claims at equal team size, a section per score where they were made."""
    lines = []
    for score, name in (("gap_closed", "gap closed"), ("paper", "the paper's score")):
        sizes = equal_size_table(table, score)
        if len(sizes):
            lines += [f"## At equal team size, {name}", "",
                      "Every population cut to its greedy team of k agents per seed (the team "
                      "this score ranks best; a population of k agents or fewer counts whole), "
                      "RL-All's chosen anew in each stratified resample; CVT-Sig-fit: CVT-Sig "
                      "on centroids fitted to its warm-up's signatures (step 10).", "",
                      markdown(sizes.reset_index().set_index("environment")), ""]
    return lines


def report(table: pd.DataFrame, normalised: pd.DataFrame, title: str,
           reach: pd.DataFrame | None = None, gap: pd.DataFrame | None = None) -> str:
    """Markdown: plain words first, then the claims per environment on the paper's score
    and on gap closed, both scores per population and (``challenge_reach``) how hard each
    challenge is."""
    claims = claims_table(table, "paper")
    basis = table[table["score"] == "paper"].groupby("environment", sort=False)["basis"].first()
    claims["seeds"] = [b.split(" paired")[0] if isinstance(b, str) else ""
                       for b in basis.loc[claims.index]]
    lines = [f"# {title}", "", *[f"- {s}" for s in plain_words(table)],
             *[f"- {s}" for s in discrimination_words(reach)], ""]
    gap_rows = table[table["score"] == "gap_closed"]
    if len(gap_rows):
        lines += ["On the gap-closed score (step 10: the share of ceiling − floor a population "
                  "covers over the cells that decide):", "",
                  *[f"- {s}" for s in plain_words(table, "gap_closed")], ""]
    lines += ["## The paper's claims per environment, the paper's score", "",
              "Each cell: our ratio [95% CI] and its verdict (the CIs as in step 07: over "
              "seeds for ME-Last and CVT-Sig, by stratified bootstrap for RL-All); "
              "*equivalent*: the 90% CI inside the claim's region (TOST), *(alike)*: the "
              "90% CI inside 0.9–1.1, no difference.", "",
              markdown(claims.rename_axis("environment")), ""]
    if len(gap_rows):
        lines += ["## The robustness claims and the positive controls on gap closed", "",
                  "The same reading on step 10's gap-closed score; the positive controls "
                  "(robustness-aware ME-Last-DR and CVT-Sig-DR against the plain runs, paired "
                  "seeds; an RL pool trained on the same randomisation against RL-All's agents "
                  "of its method, as many drawn from each as the smaller pool has: the basis "
                  "column of generalise.csv names them) must come out above 1 for the "
                  "challenge to discriminate.", "",
                  markdown(claims_table(table, "gap_closed").rename_axis("environment")), ""]
    if len(normalised):
        lines += ["## Robustness scores normalised to [0, 1]", "",
                  "The paper's score: the joint return grid's mean return, 0 at the environment's "
                  "worst return and 1 at its best, comparable across environments.", "",
                  markdown(_wide_scores(normalised, "normalised").rename_axis("environment")),
                  ""]
    if gap is not None and len(gap):
        lines += ["## Gap closed", "",
                  "Step 10's score: 0 is the floor (doing nothing) in every deciding cell, 1 "
                  "the best return known there.", "",
                  markdown(_wide_scores(gap, "estimate").rename_axis("environment")), ""]
    lines += _calibrated_lines(table) + _equal_size_lines(table)
    if reach is not None and len(reach):
        lines += reach_tables(reach)
    return "\n".join(lines)


def _shares(reach: pd.DataFrame, *columns) -> dict:
    return {k: [f"{v:.0%}" if isinstance(v, float) and np.isfinite(v) else
                ("" if not isinstance(v, str) else v) for v in reach[k]] for k in columns}


def reach_tables(reach: pd.DataFrame) -> list[str]:
    """Markdown lines of ``challenge_reach``: how hard each challenge grid is, and its
    calibrated grid (two tables of at most eight columns)."""
    shown = reach.assign(**_shares(reach, "solved_somewhere", "failed_by_all", "calibrated_dead",
                                   "calibrated_free"),
                         **{k: [f"≤ {v:.2f}" if np.isfinite(v) else ""
                                for v in reach[k].astype(float)]
                            for k in ("headroom", "calibrated_headroom")})
    shown = shown.astype(object).where(shown.notna(), "").set_index("environment")
    hard = shown[["axes", "solved_somewhere", "failed_by_all", "rl_solved", "deciding",
                  "discriminates", "headroom"]].rename(columns={
                      "solved_somewhere": "cells some agent solves",
                      "failed_by_all": "cells every agent fails",
                      "rl_solved": "RL-All agents solved", "deciding": "deciding cells"})
    calibrated = shown[["calibrated", "calibrated_dead", "calibrated_free", "calibrated_deciding",
                        "calibrated_discriminates", "calibrated_headroom"]].rename(columns={
                            "calibrated": "calibrated grid", "calibrated_dead": "dead",
                            "calibrated_free": "free", "calibrated_deciding": "deciding cells",
                            "calibrated_discriminates": "discriminates",
                            "calibrated_headroom": "headroom"})
    return ["## How hard is each challenge?", "",
            f"The grid's axes and their ranges (each includes the default; "
            f"{' or '.join(dict.fromkeys(reach['cells']))} cells); the "
            "share of its cells where some agent of the three populations solves (its return "
            "reaches the environment's solved return), and where every agent fails (within "
            f"{FAILED:.0%} of the return span above the worst); how many of RL-All's agents "
            "solved the default environment in training; step 10's deciding cells, whether a "
            "positive control tells populations apart, and the headroom: the largest CVT-Sig "
            "/ ME-Last ratio gap closed allows (ME-Last already covers 1 / headroom of the "
            "gap: a claim of \"almost double\" needs a headroom of at least 1.5).", "",
            markdown(hard), "",
            "The calibrated grid (chosen from the floor and the references alone) with its "
            "dead cells (every reference at the floor) and free cells (the floor solves), and "
            "the calibrated challenge run on it: its deciding cells, whether its positive "
            "controls tell populations apart, and its headroom.", "", markdown(calibrated), ""]


def glance(folders: dict, table: pd.DataFrame, reach: pd.DataFrame | None = None) -> str:
    """The verdict at a glance (the README's, Markdown): the paper's four claims on the first
    environment (CartPole-v1), each with the published ratio, ours with its 95% CI and the
    verdict, then CVT-Sig-fit's robustness claim and both best agents' (k = 1); then one line
    per other environment: its two robustness claims, CVT-Sig-fit's, and whether its
    challenge discriminates."""
    every, table = table, whole_populations(table)  # every: with the team-size rows
    first, *others = list(folders)
    found = study(folders[first])
    if found is None:
        return f"{first}: not run yet (`make reproduce`).\n"
    published = found[0]["paper"].tolist()
    rows = table[(table["environment"] == first) & (table["score"] == "paper")
                 & (table["claim"].isin(SHORT_CLAIMS))]
    lines = [f"| claim ({first}) | paper | ours [95% CI] | verdict |", "|---|---|---|---|"]
    for r, paper in zip(rows.itertuples(), published):
        lines.append(f"| {r.claim} | {paper:.2f} | {interval(r.ours, r.ci_low, r.ci_high)} | "
                     f"**{r.verdict}** |")
    for r in _fit_and_single(every, first).itertuples():
        size = "" if pd.isna(r.k) else ", best agent against best agent (k = 1)"
        lines.append(f"| {r.claim}{size} | — | {interval(r.ours, r.ci_low, r.ci_high)} | "
                     f"**{r.verdict}**{_alike(r)} |")
    lines.append("")
    says = {} if reach is None else reach.set_index("environment").to_dict("index")
    for env in others:
        rows = table[(table["environment"] == env) & (table["score"] == "paper")
                     & (table["claim"].isin(SHORT_CLAIMS[:2]))]
        if (rows["verdict"] == "not run").all():
            lines.append(f"- {env}: not run yet.")
            continue
        parts = [f"{r.claim}: {interval(r.ours, r.ci_low, r.ci_high)} {r.verdict}{_alike(r)}"
                 for r in rows.itertuples()]
        fit = _fit_and_single(every, env)
        parts += [f"{r.claim}: {interval(r.ours, r.ci_low, r.ci_high)} {r.verdict}{_alike(r)}"
                  for r in fit[fit["k"].isna()].itertuples()]  # the best agents: the docs
        said = says.get(env, {})
        if isinstance(said.get("discriminates"), str):
            parts.append(f"the challenge discriminates: {said['discriminates']}"
                         + (f" (calibrated grid: {said['calibrated_discriminates']})"
                            if isinstance(said.get("calibrated_discriminates"), str) else ""))
        lines.append(f"- {env}: " + "; ".join(parts) + ".")
    return "\n".join(lines) + "\n"
