"""Figures of robust populations (notebook 09): team curves, single agents, descriptor
terms, and the answers of the stepping stones and the robustness-aware search."""

from __future__ import annotations

import textwrap

import matplotlib.pyplot as plt
import numpy as np

from sigqd_utils.analysis import stats
from sigqd_utils.presentation.study_plots import POPULATION_COLORS, _interval


def team_curves(teams_table, boot_rl=None):
    """Joint robustness of the greedy team of k, as a share of each seed's whole joint
    robustness (left) and in return units (right): mean over seeds with its 95% CI band
    (RL-All: its agents, band from the stratified bootstrap); crosses: the exact optimum
    for k <= 3 (mean over seeds)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    k_max = int(teams_table["k"].max())
    ks = np.arange(1, k_max + 1)
    for pop, color in POPULATION_COLORS.items():
        g = teams_table[teams_table.population == pop]
        if g.empty:
            continue
        greedy = []
        for _, s in g[g.method == "greedy"].groupby("seed"):
            v = s.sort_values("k")["robustness_score"].to_numpy()
            greedy.append(np.concatenate([v, np.full(k_max - len(v), v[-1])]))
        greedy = np.array(greedy)
        full = greedy[:, -1:]
        for ax, values in zip(axes, (greedy / full, greedy)):
            mean = values.mean(axis=0)
            ax.plot(ks, mean, "-o", ms=3, color=color, label=f"{pop} ({len(values)} seeds)"
                    if len(values) > 1 else f"{pop} (its agents; band: bootstrap)")
            if len(values) > 1:
                lo, hi = stats.mean_ci(values)
                ax.fill_between(ks, lo, hi, color=color, alpha=0.2, lw=0)
            elif pop == "RL-All" and boot_rl is not None and values is greedy:
                lo, hi = np.quantile(boot_rl, [0.025, 0.975], axis=0)
                ax.fill_between(ks, lo, hi, color=color, alpha=0.2, lw=0)
        ex = g[g.method == "exact"].groupby("k")["robustness_score"].mean()
        ex_share = (g[g.method == "exact"].merge(
            g[g.method == "greedy"].groupby("seed")["robustness_score"].max().rename("full"),
            on="seed").assign(share=lambda d: d.robustness_score / d.full)
            .groupby("k")["share"].mean())
        axes[0].plot(ex_share.index, ex_share.values, "x", color="k", ms=7,
                     label="exact optimum (k ≤ 3)" if pop == "ME-Last" else None)
        axes[1].plot(ex.index, ex.values, "x", color="k", ms=7)
    for share in (0.9, 0.99):
        axes[0].axhline(share, color="0.6", lw=0.6, ls="--")
    axes[0].set_ylabel("share of the population's joint robustness")
    axes[1].set_ylabel("joint robustness score")
    covered = teams_table[teams_table.method == "greedy"].groupby(["population", "seed"])["k"]
    for ax in axes:
        ax.set_xlabel("team size k (greedy)")
        ax.set_xlim(0.5, min(k_max, int(covered.max().quantile(0.9))) + 0.5)
        ax.grid(lw=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Teams: the joint robustness of the best k agents (greedy ≥ (1 − 1/e) of "
                 "the optimum)")
    fig.tight_layout()
    return fig


def single_agents(agents_table, correlations, seed: int):
    """Every agent's robustness score against its training objective, one panel per
    population (seed ``seed``), with Spearman's rho over seeds (mean, 95% CI)."""
    pops = [p for p in POPULATION_COLORS if p in set(agents_table.population)]
    fig, axes = plt.subplots(1, len(pops), figsize=(4.2 * len(pops), 3.8), sharey=True)
    for ax, pop in zip(np.atleast_1d(axes), pops):
        g = agents_table[(agents_table.population == pop) & (agents_table.seed == seed)]
        ax.scatter(g.objective, g.robustness_score, s=10, alpha=0.7,
                   color=POPULATION_COLORS[pop])
        row = correlations[correlations.population == pop]
        title = pop
        if len(row) and np.isfinite(row.iloc[0].rho):
            r = row.iloc[0]
            title += f": ρ = {r.rho:.2f} [{r.ci_low:.2f}, {r.ci_high:.2f}]"
        elif g.objective.nunique() == 1:
            title += f": every objective {g.objective.iloc[0]:g}, ρ undefined"
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("training objective (mean return, default CartPole)")
        ax.grid(lw=0.3)
    np.atleast_1d(axes)[0].set_ylabel("the agent's own robustness score")
    fig.suptitle(f"Single agents (seed {seed}): does the training objective predict "
                 f"robustness? (ρ: Spearman, mean over seeds, 95% CI)")
    fig.tight_layout()
    return fig


def descriptor_terms(terms, shown: int = 12):
    """Spearman's rho of each descriptor term with the agents' robustness (mean over
    seeds, 95% CI): ME-Last's final states, CVT-Sig's ``shown`` terms of largest |rho|."""
    pops = list(dict.fromkeys(terms.population))
    heights = [min(shown, (terms.population == p).sum()) for p in pops]
    fig, axes = plt.subplots(1, len(pops), figsize=(11, 0.32 * max(heights) + 1.8),
                             gridspec_kw=dict(width_ratios=heights))
    for ax, pop in zip(np.atleast_1d(axes), pops):
        g = terms[terms.population == pop]
        g = g.reindex(g.rho.abs().sort_values(ascending=False).index).head(shown)[::-1]
        for y, r in enumerate(g.itertuples()):
            _interval(ax, y, r.rho, r.ci_low, r.ci_high, vertical=False)
        ax.set_yticks(range(len(g)), g.term)
        ax.axvline(0, color="0.5", lw=0.8)
        ax.set_xlim(-1, 1)
        ax.set_xlabel("Spearman ρ with the agent's robustness")
        ax.set_title(f"{pop}: {len(g)} of {(terms.population == pop).sum()} terms")
        ax.grid(axis="x", lw=0.3)
    fig.suptitle("Which descriptor terms go with robustness (mean over seeds, 95% CI)")
    fig.tight_layout()
    return fig


def answers_forest(answers, title: str, reference: float = 1.0):
    """Each question's ratio with its 95% CI, the verdict on the right; the line at
    ``reference`` (1: "A beats B")."""
    fig, ax = plt.subplots(figsize=(11, 0.8 * len(answers) + 1.4))
    for y, r in enumerate(answers.itertuples()):
        y = len(answers) - 1 - y
        _interval(ax, y, r.estimate, r.ci_low, r.ci_high, vertical=False)
        ax.annotate(r.verdict, (1.01, y), xycoords=("axes fraction", "data"), va="center",
                    fontsize=8)
    ax.axvline(reference, color="tab:red", lw=0.8)
    ax.set_yticks(range(len(answers)), [textwrap.fill(q, 46) for q in answers.question[::-1]],
                  fontsize=8)
    ax.set_xlabel("ratio (estimate, 95% CI)")
    ax.set_title(title)
    ax.grid(axis="x", lw=0.3)
    fig.tight_layout()
    return fig


def randomised_bars(rows):
    """Joint robustness (left) and mean CartPole-v1 return of the agents (right) of the
    plain, robustness-aware and PPO populations: mean over seeds, dots per seed."""
    pops = list(dict.fromkeys(rows.population))
    fig, axes = plt.subplots(1, 2, figsize=(12, 0.45 * len(pops) + 1.6), sharey=True)
    for ax, col, label in zip(axes, ("robustness_score", "default_return_mean"),
                              ("joint robustness score", "mean return on CartPole-v1")):
        for y, pop in enumerate(pops[::-1]):
            v = rows[rows.population == pop][col].to_numpy(float)
            ax.barh(y, v.mean(), color="0.8")
            ax.scatter(v, np.full(len(v), y), s=12, color="k", zorder=3)
        ax.set_xlabel(label)
        ax.grid(axis="x", lw=0.3)
    steps = rows.groupby("population", sort=False)["env_steps"].mean()
    axes[0].set_yticks(range(len(pops)), [
        f"{p}\n({steps[p]:.2g} steps)".replace("e+0", "e") if np.isfinite(steps[p]) else p
        for p in pops[::-1]], fontsize=8)
    fig.suptitle("Robustness-aware search: domain randomisation inside QD and for PPO")
    fig.tight_layout()
    return fig
