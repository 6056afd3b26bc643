"""Step 10's report (``challenge/summary.md``): the challenge's policies and grids, whether it
discriminates, every population's two scores, CVT-Sig-fit's cells and every claim, from what
``discrimination.challenge`` returns (or ``load_challenge`` reads back)."""

from __future__ import annotations

import pandas as pd

from sigqd_utils.analysis import stats
from sigqd_utils.analysis.discrimination import SCORES
from sigqd_utils.envs import environment
from sigqd_utils.evaluation import table


def _ranges(grid_record: dict, env) -> str:
    env = environment(env)
    return "; ".join(f"{a.symbol} ∈ [{grid_record[a.name][0]:.4g}, {grid_record[a.name][1]:.4g}]"
                     for a in env.axes)


def _grid_row(name: str, g: dict, env) -> str:
    return (f"| {name} | {_ranges(g, env)} | {g['deciding']} of {g['cells']} | "
            f"{g['dead_share']:.0%} | {g['free_share']:.0%} | {g['solved_share']:.0%} |")


def _score_lines(scores: pd.DataFrame) -> list[str]:
    """The scores table: per grid and population, both scores with their 95% CIs."""
    fmt = {"paper": lambda v: table.number(v, whole=True), "gap_closed": lambda v: f"{v:.3f}"}
    lines = ["## Scores", "", "| grid | population | paper's robustness score | gap closed | "
             "basis |", "|---|---|---|---|---|"]
    for (grid, pop), rows in scores.groupby(["grid", "population"], sort=False):
        cells = []
        for score in SCORES:
            r = rows[rows["score"] == score].iloc[0]
            cells.append(f"{fmt[score](r['estimate'])} [{fmt[score](r['ci_low'])}, "
                         f"{fmt[score](r['ci_high'])}]")
        lines.append(f"| {grid} | {pop} | {' | '.join(cells)} | {r['basis']} |")
    return lines


def _occupancy_lines(cells: pd.DataFrame, warm_up: int) -> list[str]:
    """CVT-Sig-fit's cells beside CVT-Sig's, mean over seeds (lowest–highest)."""
    lines = ["", "## CVT-Sig-fit's cells beside CVT-Sig's", "",
             f"Centroids occupied and the share of offspring that landed in an empty cell, "
             f"mean over {cells['seed'].nunique()} seeds (lowest–highest); CVT-Sig-fit's "
             f"centroids come from a warm-up of {warm_up} generations, whose environment "
             f"steps it is charged.", "",
             "| population | centroids occupied | offspring in a new cell | "
             "warm-up environment steps |", "|---|---|---|---|"]
    for pop, rows in cells.groupby("population", sort=False):
        occ, new = rows["occupied"], rows["new_cell_share"]
        lines.append(f"| {pop} | {occ.mean():.0f} of {rows['centroids'].iloc[0]} "
                     f"({occ.min()}–{occ.max()}) | {new.mean():.2%} ({new.min():.2%}–"
                     f"{new.max():.2%}) | {rows['warm_up_env_steps'].mean():,.0f} |")
    return lines


def report(result: dict, title: str) -> str:
    """Markdown of ``challenge``'s result: the policies, both grids' numbers, whether the
    challenge discriminates, every population's two scores and the claims."""
    rec, env = result["record"], result["record"]["env"]
    lines = [f"# {title}", "",
             f"- Floor: {rec['policies']['floor']}; reference controllers: "
             + ", ".join(v for k, v in rec["policies"].items() if k != "floor")
             + " (the default physics' gains in every cell).",
             f"- Discriminates (a positive control's 95% CI on gap closed above 1): "
             f"**{rec['discriminates']}**"
             + (f" ({', '.join(rec['controls'])})." if rec["controls"] else
                " (no positive control has run on this profile: its verdicts are untested)."),
             f"- Calibration rule: the largest rectangle of the search grid (each axis 0 to "
             f"{rec['rule']['search_factor']:g}× its default, "
             f"{'×'.join(map(str, rec['search']['shape']))} cells, {rec['search_rollouts']} "
             f"rollouts) holding the default with at most {rec['rule']['dead_max']:.0%} dead "
             f"and {rec['rule']['free_max']:.0%} free cells: on the search grid the targets "
             f"are {'met' if rec['targets_met'] else 'missed'}, on the calibrated grid "
             f"{'met' if rec['calibrated_grid']['targets_met'] else 'missed'} (its default "
             f"cell solved by a reference: "
             f"{'yes' if rec['calibrated_grid']['default_solved'] else 'no'}).", "",
             "| grid | ranges | deciding cells | dead (every reference at the floor) | "
             "free (the floor solves) | a reference solves |", "|---|---|---|---|---|---|",
             _grid_row("challenge (step 05)", rec["challenge_grid"], env),
             _grid_row("calibrated", rec["calibrated_grid"], env), "",
             "Deciding cells: the ceiling (every agent of every population and seed, and the "
             "references) clears the floor by more than "
             f"{rec['rule']['deciding']:.0%} of the return span; on the calibrated grid, the "
             "references' ceiling.", ""]
    cal = rec.get("calibrated_challenge")
    if cal:
        lines += [f"- The calibrated challenge (the populations of seeds "
                  f"{', '.join(map(str, cal['seeds']))} evaluated on the calibrated grid, against "
                  f"robustness-aware runs of the same seeds drawing their physics from its "
                  f"ranges): {cal['deciding']} of {cal['cells']} cells decide (the ceiling over "
                  f"these and the references); discriminates: **{cal['discriminates']}**.", ""]
    lines += _score_lines(result["scores"])
    if result.get("occupancy") is not None:
        lines += _occupancy_lines(result["occupancy"], rec["cvt_sig_fit"]["warm_up"])
    lines += ["", "## Claims on both scores", "",
              "95% CI for the verdict; 90% CI for equivalence (TOST: inside "
              f"{stats.EQUIVALENCE_MARGIN[0]:g}–{stats.EQUIVALENCE_MARGIN[1]:g}); k: every "
              "population cut to its greedy team of k agents (empty: whole populations).", "",
              "| grid, score | claim | k | ours | 95% CI | 90% CI | verdict | equivalent |",
              "|---|---|---|---|---|---|---|---|"]
    for r in result["claims"].itertuples():
        k = "" if pd.isna(r.k) else int(r.k)
        lines.append(f"| {r.grid}, {r.score} | {r.claim} | {k} | {r.ours:.3f} | "
                     f"[{r.ci_low:.3f}, {r.ci_high:.3f}] | [{r.ci90_low:.3f}, "
                     f"{r.ci90_high:.3f}] | **{r.verdict}** | {'yes' if r.equivalent else 'no'} |")
    return "\n".join(lines + [""])
