"""Does it generalise? The paper's four claims on every environment, side by side (issue 17).

Each environment has its own profile (``ENVIRONMENT_PROFILES``: CartPole-v1's is ``paper``)
whose steps 02-07 make its populations, its robustness challenge and its seed study; this
module reads each study's ``seeds/claims.csv`` (the claims' ratios, 95% intervals and
verdicts) and ``seeds/summary.csv`` (each population's robustness score with its interval)
and puts them in one table, the ``score`` column ``paper``. Where step 10 ran (issue 36),
its ``challenge/claims.csv`` adds the two robustness claims and the positive controls on
the gap-closed score (``score`` ``gap_closed``), the 90% intervals and the equivalence
reading on both scores, and its record says whether the challenge discriminates.
The paper's robustness scores count returns above the environment's worst
(``robustness.summarize``); ``normalised`` divides them by the grid's cells times the
span of returns, so that 0 is the worst return in every cell and 1 the best, on every
environment. An environment whose profile has not run yet is listed as such.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.analysis.discrimination import (
    CONTROL,
    is_control,
    is_rl_control,
    on_grid,
    read_grid,
)
from sigqd_utils.analysis.equal_standing import FIT_LABEL, KS, claim_for
from sigqd_utils.envs import environment
from sigqd_utils.evaluation.robustness import load_profiles
from sigqd_utils.evaluation.table import CLAIMS, markdown
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import read_json

ENVIRONMENT_PROFILES = {"CartPole-v1": "paper", "Acrobot-v1": "acrobot",
                        "MountainCar-v0": "mountain_car", "Pendulum-v1": "pendulum"}
SHORT_CLAIMS = ("CVT-Sig / ME-Last robustness ≥ 1.5", "CVT-Sig / RL-All robustness in 0.9–1.1",
                "CVT-Sig has fewer solutions", "CVT-Sig has fewer contributors")
# the two robustness claims of CVT-Sig-fit (issue 37), short
SHORT_FIT_CLAIMS = tuple(c.replace("CVT-Sig", FIT_LABEL, 1) for c in SHORT_CLAIMS[:2])
POPULATIONS = ("ME-Last", "CVT-Sig", "RL-All")
SHORT_CONTROL = "control: "  # how a positive control's short claim begins (``short_claim``)
# the RL positive control's, one column whatever its method (PPO-DR, SAC-DR, DQN-DR)
SHORT_RL_CONTROL = f"{SHORT_CONTROL}RL-DR / RL-All's same method robustness > 1"
# k: the team size of a claim at equal team size (empty: whole populations)
COLUMNS = ["environment", "profile", "score", "grid", "claim", "k", "ours", "ci_low",
           "ci_high", "ci90_low", "ci90_high", "verdict", "equivalent", "basis"]


def has_study(profile_dir) -> bool:
    """Whether a profile's results hold every file of ``layout.GENERALISE_STUDY``."""
    return all((Path(profile_dir) / f).exists() for f in layout.GENERALISE_STUDY)


def has_challenge(profile_dir) -> bool:
    """Whether a profile's step 10 ran: every file of ``layout.GENERALISE_CHALLENGE``."""
    return all((Path(profile_dir) / f).exists() for f in layout.GENERALISE_CHALLENGE)


def study(profile_dir) -> tuple[pd.DataFrame, pd.DataFrame, tuple] | None:
    """A profile's (claims, summary, grid shape) from its seed study, or None if absent
    (or if any of ``layout.GENERALISE_STUDY`` is)."""
    if not has_study(profile_dir):
        return None
    claims, summary, profiles, _ = (Path(profile_dir) / f for f in layout.GENERALISE_STUDY)
    _, grid = load_profiles(profiles)
    return pd.read_csv(claims), pd.read_csv(summary), grid.shape


def short_claim(text: str) -> str:
    """The table's short name of a claim of ``table.CLAIMS`` or of a positive control (an RL
    control's whatever its method: its basis names the pools)."""
    full = [c.text for c in CLAIMS] + [claim_for(c, FIT_LABEL).text for c in CLAIMS[:2]]
    short = [*SHORT_CLAIMS, *SHORT_FIT_CLAIMS]
    if text in full:
        return short[full.index(text)]
    return SHORT_RL_CONTROL if is_rl_control(text) else text.replace(CONTROL, SHORT_CONTROL)


def whole_populations(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of whole populations (``gather``'s without a team size k)."""
    return table[table["k"].isna()] if "k" in table else table


def gather(folders: dict) -> pd.DataFrame:
    """{environment: its profile's results folder} -> rows (``COLUMNS``): per environment
    the four claims on the paper's score (step 07's verdicts; an "on par" claim *equivalent*
    where step 10's 90% CI lies in its region), then step 10's rows on gap closed and the
    positive controls on both scores, CVT-Sig-fit's claims on both, and every claim at
    equal team size (``k``); an environment without results: "not run"."""
    rows = []
    for env_id, folder in folders.items():
        profile = Path(folder).name
        found = study(folder)
        both = (read_grid(Path(folder) / layout.CHALLENGE_CLAIMS, None)
                if found is not None and has_challenge(folder) else None)
        challenge = None if both is None else on_grid(both)
        teams = None if challenge is None or "k" not in challenge else challenge[
            challenge["k"].notna()]
        challenge = None if challenge is None else whole_populations(challenge)
        for i, short in enumerate(SHORT_CLAIMS):
            if found is None:
                rows.append(dict(environment=env_id, profile=profile, score="paper",
                                 grid="challenge", claim=short, verdict="not run"))
                continue
            c = found[0].iloc[i]
            if c["claim"] != CLAIMS[i].text:
                raise ValueError(f"{profile}: claim {i} is {c['claim']!r}, expected "
                                 f"{CLAIMS[i].text!r}: rerun its step 07")
            row = dict(environment=env_id, profile=profile, score="paper", grid="challenge",
                       claim=short,
                       ours=c["ours"], ci_low=c["ci_low"], ci_high=c["ci_high"],
                       verdict=c["verdict"], basis=c["basis"])
            same = None if challenge is None else challenge[
                (challenge["score"] == "paper") & (challenge["claim"] == CLAIMS[i].text)]
            if same is not None and len(same):
                row.update(ci90_low=same["ci90_low"].iloc[0], ci90_high=same["ci90_high"].iloc[0],
                           equivalent=bool(same["equivalent"].iloc[0]))
                if same["verdict"].iloc[0] == "equivalent":
                    row["verdict"] = "equivalent"
            rows.append(row)
        if challenge is None:
            continue
        calibrated = whole_populations(on_grid(both, "calibrated"))
        fit = challenge["claim"].str.startswith(FIT_LABEL)
        extra = pd.concat([challenge[((challenge["score"] == "gap_closed") & ~fit)
                                     | is_control(challenge)],
                           calibrated[calibrated["score"] == "gap_closed"], challenge[fit],
                           teams])
        for c in extra.itertuples():
            k = getattr(c, "k", np.nan)
            rows.append(dict(environment=env_id, profile=profile, score=c.score, grid=c.grid,
                             claim=short_claim(c.claim), k=None if pd.isna(k) else int(k),
                             ours=c.ours, ci_low=c.ci_low,
                             ci_high=c.ci_high, ci90_low=c.ci90_low, ci90_high=c.ci90_high,
                             verdict=c.verdict, equivalent=bool(c.equivalent), basis=c.basis))
    out = pd.DataFrame(rows, columns=COLUMNS)
    out["k"] = out["k"].astype("Int64")
    return out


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
    many of RL-All's agents solved in training ("3 of 3"); where step 10 ran, its deciding
    cells, whether the challenge discriminates, its headroom (the largest CVT-Sig / ME-Last
    ratio gap closed allows: 1 over ME-Last's gap closed), and the calibrated grid's
    ranges with the shares of its cells every reference leaves at the floor (dead) and the
    floor solves (free)."""
    rows = []
    for env_id, folder in folders.items():
        if not has_study(folder):
            continue
        fits, grid = load_profiles(Path(folder) / layout.PROFILES)
        env = grid.env
        joint = np.max([np.max(f, axis=0) for f in fits.values()], axis=0)  # (n_0, n_1)
        worst, best = env.return_bounds
        agents = pd.read_csv(Path(folder) / layout.rl_agents())
        kept = agents[agents["kept"].astype(bool)]
        row = dict(environment=env_id, axes=axes_text(env, grid.ranges),
                   cells="×".join(map(str, grid.shape)),
                   solved_somewhere=float(np.mean(joint >= env.solved_return)),
                   failed_by_all=float(np.mean(joint <= worst + FAILED * (best - worst))),
                   rl_solved=f"{int(kept['solved'].astype(bool).sum())} of {len(kept)}")
        record = read_json(Path(folder) / layout.CHALLENGE_RECORD) if has_challenge(folder) \
            else None
        if record is not None:
            scores = read_grid(Path(folder) / layout.CHALLENGE_SCORES, None)
            row["headroom"] = headroom(on_grid(scores))
            cal = record["calibrated_grid"]
            contest = record.get("calibrated_challenge", {})
            row.update(deciding=f"{record['challenge_grid']['deciding']} of "
                                f"{record['challenge_grid']['cells']}",
                       discriminates=record["discriminates"],
                       calibrated=axes_text(env, cal), calibrated_dead=cal["dead_share"],
                       calibrated_free=cal["free_share"],
                       calibrated_deciding=f"{contest['deciding']} of {contest['cells']}"
                       if contest else None,
                       calibrated_discriminates=contest.get("discriminates"),
                       calibrated_headroom=headroom(on_grid(scores, "calibrated"))
                       if contest else np.nan)
        rows.append(row)
    return pd.DataFrame(rows, columns=REACH_COLUMNS)


def headroom(scores: pd.DataFrame) -> float:
    """The largest CVT-Sig / ME-Last ratio gap closed allows, from one grid's rows of step
    10's scores: 1 over ME-Last's gap closed (gap closed's ceiling is 1)."""
    gap = scores[scores["score"] == "gap_closed"].set_index("population")["estimate"]
    return 1.0 / float(gap["ME-Last"])


REACH_COLUMNS = ["environment", "axes", "cells", "solved_somewhere", "failed_by_all",
                 "rl_solved", "deciding", "discriminates", "headroom", "calibrated",
                 "calibrated_dead", "calibrated_free", "calibrated_deciding",
                 "calibrated_discriminates", "calibrated_headroom"]


def axes_text(env, ranges: dict) -> str:
    """"g ∈ [0, 100] (default 9.8); l ∈ [0, 10] (default 1)" of ``ranges`` by axis name."""
    return "; ".join(f"{a.symbol} ∈ [{ranges[a.name][0]:.3g}, {ranges[a.name][1]:.3g}] "
                     f"(default {a.default:g})" for a in env.axes)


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


def gap_closed_scores(folders: dict, grid: str = "challenge") -> pd.DataFrame:
    """{environment: results folder} -> step 10's gap closed on ``grid`` per environment and
    population (estimate, 95% CI, basis), where it ran."""
    rows = []
    for env_id, folder in folders.items():
        if has_study(folder) and has_challenge(folder):
            s = read_grid(Path(folder) / layout.CHALLENGE_SCORES, grid)
            rows.append(s[s["score"] == "gap_closed"].assign(environment=env_id))
    columns = ["environment", "population", "estimate", "ci_low", "ci_high", "basis"]
    return pd.concat(rows, ignore_index=True)[columns] if rows else pd.DataFrame(columns=columns)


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
                  "of its method, each resampled over its agents: the basis column of "
                  "generalise.csv names them) must come out above 1 for the challenge to "
                  "discriminate.", "",
                  markdown(claims_table(table, "gap_closed").rename_axis("environment")), ""]
    if len(normalised):
        lines += ["## Robustness scores normalised to [0, 1]", "",
                  "The paper's score: the joint profile's mean return, 0 at the environment's "
                  "worst return and 1 at its best, comparable across environments.", "",
                  markdown(_wide_scores(normalised, "normalised").rename_axis("environment")),
                  ""]
    if gap is not None and len(gap):
        lines += ["## Gap closed", "",
                  "Step 10's score: 0 is the floor (doing nothing) in every deciding cell, 1 "
                  "the best return known there.", "",
                  markdown(_wide_scores(gap, "estimate").rename_axis("environment")), ""]
    cal_rows = table[table["grid"] == "calibrated"]
    if len(cal_rows):
        controls = cal_rows[cal_rows["claim"].astype(str).str.startswith(SHORT_CONTROL)]
        seeds = ", ".join(f"{env} {basis.split(' paired')[0]}" for env, basis in
                          controls.groupby("environment", sort=False)["basis"].first().items())
        lines += ["## The calibrated challenge, gap closed", "",
                  f"Each environment's populations (seeds: {seeds}) on its calibrated grid, "
                  "against robustness-aware runs of the same seeds drawing their physics from "
                  "that grid's ranges (the positive controls); gap closed up to the best "
                  "return known there.", "",
                  *[f"- {s}" for s in plain_words(table, "gap_closed", "calibrated")], "",
                  markdown(claims_table(table, "gap_closed", "calibrated")
                           .rename_axis("environment")), ""]
    for score, name in (("gap_closed", "gap closed"), ("paper", "the paper's score")):
        sizes = equal_size_table(table, score)
        if len(sizes):
            lines += [f"## At equal team size, {name}", "",
                      "Every population cut to its greedy team of k agents per seed (the team "
                      "this score ranks best; a population of k agents or fewer counts whole), "
                      "RL-All's chosen anew in each stratified resample; CVT-Sig-fit: CVT-Sig "
                      "on centroids fitted to its warm-up's signatures (step 10).", "",
                      markdown(sizes.reset_index().set_index("environment")), ""]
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
