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
from sigqd_utils.analysis.equal_standing import FIT_LABEL, claim_for
from sigqd_utils.envs import environment
from sigqd_utils.evaluation.robustness import load_return_grids
from sigqd_utils.evaluation.table import CLAIMS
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
    claims, summary, grids_path, _ = (Path(profile_dir) / f for f in layout.GENERALISE_STUDY)
    _, grid = load_return_grids(grids_path)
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
    is, from its main run's return grids (every agent of every population, seed 0): the axes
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
        return_grids, grid = load_return_grids(Path(folder) / layout.RETURN_GRIDS)
        env = grid.env
        joint = np.max([np.max(f, axis=0) for f in return_grids.values()], axis=0)  # (n_0, n_1)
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
