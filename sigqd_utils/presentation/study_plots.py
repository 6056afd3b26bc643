"""Figures of the seed study (notebook 07): per-seed strips, the claims' forest plot,
mean joint robustness and the per-cell CVT-Sig - ME-Last difference.

(They sit beside ``plots`` rather than in it: every pipeline step that draws imports
``plots``, so an edit there would mark RL-All's training as stale.)
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from sigqd_utils.evaluation import table
from sigqd_utils.presentation import plots

POPULATION_COLORS = {"ME-Last": "C0", "CVT-Sig": "C1", "RL-All": "C2"}


def seed_strips(seed_table, summary):
    """One panel per Table 1 column: a dot per seed, the estimate with its 95% CI (black),
    the paper's value (red diamond). RL-All: its 48 agents' value and bootstrap CI."""
    quantities = list(table.COLUMNS[1:])
    fig, axes = plt.subplots(1, len(quantities), figsize=(3.1 * len(quantities), 3.6))
    pops = list(POPULATION_COLORS)
    for ax, q in zip(axes, quantities):
        for i, pop in enumerate(pops):
            seeds = seed_table.loc[seed_table["population"] == pop, q].to_numpy(float)
            if len(seeds):
                jitter = np.linspace(-0.18, 0.18, len(seeds)) if len(seeds) > 1 else [0.0]
                ax.scatter(i + np.asarray(jitter), seeds, s=14, color=POPULATION_COLORS[pop],
                           alpha=0.8, zorder=2, label="one seed" if i == 0 else None)
            row = summary[(summary["population"] == pop) & (summary["quantity"] == q)].iloc[0]
            if np.isfinite(row["estimate"]):  # the CI need not hold the estimate (RL-All)
                _interval(ax, i + 0.32, row["estimate"], row["ci_low"], row["ci_high"],
                          vertical=True, label="estimate, 95% CI" if i == 0 else None)
            if np.isfinite(row["paper"]):
                ax.scatter(i + 0.32, row["paper"], marker="D", s=30, color="red", zorder=4,
                           label="paper" if i == 0 else None)
        ax.set_xticks(range(len(pops)), pops)
        ax.set_xlim(-0.5, len(pops) - 0.3)
        ax.set_title(table.SHORT[q])
        ax.grid(axis="y", lw=0.3)
    axes[0].legend(fontsize=7, loc="best")
    n = seed_table["seed"].nunique()
    fig.suptitle(f"Table 1 over {n} seeds (ME-Last, CVT-Sig) and RL-All's stratified bootstrap")
    fig.tight_layout()
    return fig


def _interval(ax, at, estimate, low, high, vertical: bool, label=None):
    """An estimate (dot) and its interval (line with caps) at position ``at``; unlike
    ``errorbar`` it draws intervals that do not contain the estimate; an infinite end runs
    off the axes, without a cap."""
    if not (np.isnan(low) or np.isnan(high)):
        line, cap = (ax.vlines, ax.hlines) if vertical else (ax.hlines, ax.vlines)
        line(at, *np.clip([low, high], -1e30, 1e30), color="k", lw=1.5, zorder=3)
        ends = [v for v in (low, high) if np.isfinite(v)]
        cap(ends, at - 0.08, at + 0.08, color="k", lw=1.5, zorder=3)
    xy = (at, estimate) if vertical else (estimate, at)
    ax.plot(*xy, "o", color="k", ms=5, zorder=4, label=label)


def _ratio_axis(ax, values, margin: float, ticks, include=()) -> tuple[float, float]:
    """A log x axis for ratios: from the finite ``values`` and ``include`` (an infinite
    interval end runs off the axes), widened by the factor ``margin``, labelled at those of
    ``ticks`` inside it -> its (low, high)."""
    values = np.concatenate([np.asarray(values, float).ravel(), include])
    values = values[np.isfinite(values)]
    lo, hi = float(values.min()) / margin, float(values.max()) * margin
    ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    inside = [t for t in ticks if lo <= t <= hi]
    ax.set_xticks(inside, [f"{t:g}" for t in inside])
    ax.xaxis.set_minor_formatter(plt.NullFormatter())
    ax.set_xlabel("ratio (log scale)")
    return lo, hi


def claims_forest(claims, per_seed=None):
    """Each claim's ratio: estimate and 95% CI (black), the claim's region (green), the
    paper's ratio (red diamond), per-seed ratios (grey dots), the verdict on the right."""
    fig, ax = plt.subplots(figsize=(10, 0.75 * len(claims) + 1.3))
    lo_all, hi_all = _ratio_axis(ax, claims[["ci_low", "ci_high", "paper"]].to_numpy(float),
                                 1.4, (0.1, 0.2, 0.3, 0.5, 0.7, 1, 1.5, 2, 3, 5))
    for y, (c, row) in enumerate(zip(table.CLAIMS, claims.itertuples())):
        y = len(claims) - 1 - y
        ax.fill_betweenx([y - 0.3, y + 0.3], max(c.low, lo_all), min(c.high, hi_all),
                         color="tab:green", alpha=0.15, lw=0,
                         label="the claim's region" if y == len(claims) - 1 else None)
        if per_seed is not None and c.text in per_seed:
            r = per_seed[c.text].to_numpy(float)
            ax.scatter(r, np.full(len(r), y - 0.18), s=9, color="0.5", zorder=2,
                       label="one seed" if y == len(claims) - 1 else None)
        _interval(ax, y, row.ours, row.ci_low, row.ci_high, vertical=False,
                  label="ours, 95% CI" if y == len(claims) - 1 else None)
        ax.scatter(row.paper, y, marker="D", color="red", zorder=4,
                   label="paper" if y == len(claims) - 1 else None)
        ax.text(1.01, y, row.verdict, transform=ax.get_yaxis_transform(), va="center",
                fontsize=9, weight="bold")
    ax.axvline(1, color="k", lw=0.5, ls=":")
    ax.set_yticks(range(len(claims)), [c.text for c in table.CLAIMS][::-1], fontsize=8)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0, -0.25), ncol=4)
    ax.set_title("The paper's claims: ratios of the means, 95% bootstrap CIs")
    fig.tight_layout()
    return fig


def robustness_maps(mean_joints: dict, rl_joint, difference, grid, n_seeds: int):
    """Mean joint return grid over seeds per population ({name: (n_g, n_l)}), RL-All's joint
    return grid (n_g, n_l), and the per-cell mean difference CVT-Sig - ME-Last
    (``stats.cell_difference``) with a dot where its 95% CI excludes 0."""
    import seaborn as sns
    maps = {f"{name}: mean joint return grid over {n_seeds} seeds": m
            for name, m in mean_joints.items()}
    maps["RL-All: joint return grid (trained once)"] = rl_joint
    fig, axes = plt.subplots(1, len(maps) + 1, figsize=(5.2 * (len(maps) + 1), 4.6))
    for ax, (title, joint) in zip(axes, maps.items()):
        plots.robustness_heatmap(joint, grid, f"{title}\n(score {joint.sum():,.0f})", ax=ax,
                                 cbar=ax is axes[-2])
    mean, lo, hi = difference
    ax = axes[-1]
    lim = max(float(np.abs(mean).max()), 1.0)
    sns.heatmap(mean, ax=ax, cmap="RdBu", center=0, vmin=-lim, vmax=lim,
                xticklabels=[f"{v:g}" for v in grid.centres(1)],
                yticklabels=[f"{v:g}" for v in grid.centres(0)],
                cbar_kws={"label": "mean return difference"})
    sig = (lo > 0) | (hi < 0)
    ii, jj = np.nonzero(sig)
    ax.scatter(jj + 0.5, ii + 0.5, s=6, color="k", label="95% CI excludes 0")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_xlabel(grid.env.axes[1].label)
    ax.set_ylabel(grid.env.axes[0].label)
    ax.set_title(f"CVT-Sig − ME-Last per cell ({n_seeds} paired seeds): of {sig.size} cells\n"
                 f"CVT-Sig better in {int((lo > 0).sum())}, worse in {int((hi < 0).sum())}")
    fig.tight_layout()
    return fig


# a claims row's series: its score on step 05's grid, or gap closed on the calibrated grid
SCORE_COLORS = {"paper": "k", "gap_closed": "C3", "gap_closed@calibrated": "C0"}
SCORE_LABELS = {"paper": "paper's score", "gap_closed": "gap closed",
                "gap_closed@calibrated": "gap closed, calibrated grid"}


def _series(r) -> str:
    return r["score"] if r.get("grid", "challenge") == "challenge" else f"{r['score']}@{r['grid']}"


def _interval_coloured(ax, at, r, color, label):
    if r["verdict"] == "not run" or not np.isfinite(r["ours"]):
        return
    lo, hi = np.clip([r["ci_low"], r["ci_high"]], 1e-30, 1e30)
    ax.hlines(at, lo, hi, color=color, lw=1.5, zorder=3)
    ax.vlines([v for v in (r["ci_low"], r["ci_high"]) if np.isfinite(v)], at - 0.08, at + 0.08,
              color=color, lw=1.5, zorder=3)
    ax.plot(r["ours"], at, "o", color=color, ms=5, zorder=4, label=label)


def generalise_forest(claims, reach=None):
    """The two robustness claims' ratios on every environment (``generalise.gather``), on
    the paper's score (black) and on gap closed (red, where step 10 ran): one panel per
    claim, two rows per environment, estimate and 95% CI, the claim's region (green) and
    the verdicts on the right; ``reach`` (``generalise.challenge_reach``) labels each
    environment with its deciding cells and whether its challenge discriminates."""
    from sigqd_utils.analysis.generalise import SHORT_CLAIMS, whole_populations
    claims = whole_populations(claims)
    envs = list(dict.fromkeys(claims["environment"]))
    series = [_series(r) for _, r in claims.iterrows()]
    scores = [s for s in SCORE_COLORS if s in series]
    fig, axes = plt.subplots(1, 2, figsize=(12, 0.45 * len(envs) * len(scores) + 1.8),
                             sharey=True)
    rows_of = {(r["environment"], _series(r), r["claim"]): r for _, r in claims.iterrows()}
    positions = {(e, s): (len(envs) - 1 - i) * (len(scores) + 0.6) + (len(scores) - 1 - j)
                 for i, e in enumerate(envs) for j, s in enumerate(scores)}
    for ax, short, claim in zip(axes, SHORT_CLAIMS[:2], table.CLAIMS):
        shown = [rows_of[k] for k in ((e, s, short) for e in envs for s in scores) if k in rows_of]
        lo, hi = _ratio_axis(ax, [[r["ci_low"], r["ci_high"]] for r in shown], 1.3,
                             (0.3, 0.5, 0.7, 0.9, 1, 1.1, 1.5, 2, 3), include=(0.8, 1.6))
        ax.axvspan(max(claim.low, lo), min(claim.high, hi), color="tab:green", alpha=0.15,
                   lw=0, label="the claim's region")
        labelled = set()
        for (env, score), at in positions.items():
            r = rows_of.get((env, score, short))
            if r is None:
                continue
            label = SCORE_LABELS[score] + ", 95% CI" if score not in labelled else None
            labelled.add(score)
            _interval_coloured(ax, at, r, SCORE_COLORS[score], label)
            ax.text(1.01, at, r["verdict"], transform=ax.get_yaxis_transform(), va="center",
                    fontsize=7, weight="bold", color=SCORE_COLORS[score])
        ax.axvline(1, color="k", lw=0.5, ls=":")
        ax.set_title(short, fontsize=9)
    names = {e: e for e in envs}
    if reach is not None and "deciding" in reach:
        for r in reach.itertuples():
            if isinstance(r.deciding, str):
                calibrated = getattr(r, "calibrated_discriminates", None)
                names[r.environment] = (
                    f"{r.environment}\n{r.deciding} cells decide; discriminates: "
                    f"{r.discriminates}" + (f"\n(calibrated grid: {calibrated})"
                                            if isinstance(calibrated, str) else ""))
    centres = [np.mean([positions[(e, s)] for s in scores]) for e in envs]
    axes[0].set_yticks(centres, [names[e] for e in envs], fontsize=7)
    axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(0, -0.25), ncol=3)
    fig.suptitle("Does it generalise? CVT-Sig's robustness against ME-Last's and RL-All's, "
                 "on both scores")
    fig.tight_layout()
    return fig


def challenge_maps(arrays: dict, grid, search, on_search: dict, record: dict):
    """Step 10's figure: the floor, the ceiling and the deciding cells on the profile's
    challenge grid, and the search grid the calibration chose in (the best reference's
    return, dead cells hatched, the chosen rectangle outlined)."""
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.4))
    plots.robustness_heatmap(arrays["floor"], grid, "floor: " + record["policies"]["floor"],
                             ax=axes[0], ticks=False)
    plots.robustness_heatmap(arrays["ceiling"], grid, "ceiling: best return known",
                             ax=axes[1], ticks=False)
    import seaborn as sns
    room = np.where(arrays["deciding"], arrays["ceiling"] - arrays["floor"], np.nan)
    n = int(arrays["deciding"].sum())
    sns.heatmap(room, ax=axes[2], vmin=0, vmax=float(np.ptp(grid.env.return_bounds)),
                cmap="magma", xticklabels=False, yticklabels=False,
                cbar_kws={"label": "ceiling − floor (return; blank: decides nothing)"})
    axes[2].set_title(f"room to decide: {n} of {arrays['deciding'].size} cells", fontsize=8)
    best = np.max([v for k, v in on_search.items() if k != "floor"], axis=0)
    plots.robustness_heatmap(best, search, "search grid: best reference (x: dead)",
                             ax=axes[3], ticks=False)
    dead = best - on_search["floor"] <= record["rule"]["deciding"] * np.ptp(
        grid.env.return_bounds)
    ys, xs = np.nonzero(dead)
    axes[3].scatter(xs + 0.5, ys + 0.5, marker="x", color="white", s=12, lw=0.8)
    i0, i1, j0, j1 = record["rectangle"]
    axes[3].add_patch(plt.Rectangle((j0, i0), j1 - j0 + 1, i1 - i0 + 1, fill=False,
                                    ec="red", lw=2, label="calibrated grid"))
    first, second = grid.env.axes
    for ax, g in zip(axes, (grid, grid, grid, search)):
        ax.set_xlabel(f"{second.label} [{g.ranges[second.name][0]:g}, "
                      f"{g.ranges[second.name][1]:g}]", fontsize=8)
        ax.set_ylabel(f"{first.label} [{g.ranges[first.name][0]:g}, "
                      f"{g.ranges[first.name][1]:g}]", fontsize=8)
    axes[3].legend(loc="lower right", fontsize=7)
    fig.suptitle(f"{grid.env.id}: what the challenge leaves agents to decide "
                 f"(discriminates: {record['discriminates']})")
    fig.tight_layout()
    return fig
