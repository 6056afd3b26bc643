"""Statistics on constructed data whose answer is known; claim verdicts."""

import numpy as np
import pandas as pd
import pytest

from sigqd_utils.analysis import stats
from sigqd_utils.evaluation import table


def test_ci_of_a_constant_sample_is_that_constant():
    assert stats.mean_ci(np.full(10, 3.25)) == (3.25, 3.25)
    lo, hi = stats.mean_ci(np.full((10, 4), 7.0))
    assert (lo == 7).all() and (hi == 7).all()
    lo, hi = stats.paired_ci(np.full(8, 2.0), np.full(8, 4.0), stats.ratio_of_means)
    assert lo == pytest.approx(0.5) and hi == pytest.approx(0.5)


def test_fewer_than_two_values_have_no_interval():
    assert all(np.isnan(stats.mean_ci([1.0])))


def test_95_percent_ci_covers_the_true_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    trials, covered = 300, 0
    for t in range(trials):
        lo, hi = stats.mean_ci(rng.normal(5.0, 2.0, 30), resamples=2000, seed=t)
        covered += lo <= 5.0 <= hi
    assert 0.89 <= covered / trials <= 0.99, covered / trials


def test_probability_of_improvement():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    assert stats.probability_of_improvement(x, x) == 0.5
    assert stats.probability_of_improvement(x + 10, x) == 1.0
    assert stats.probability_of_improvement(x, x + 10) == 0.0
    lo, hi = stats.probability_of_improvement_ci(x + 10, x)
    assert lo == hi == 1.0


def test_rl_bootstrap_resamples_within_each_method():
    # method A balances every cell (return 1), method B none: a stratified resample always
    # holds 3 A agents, so the joint return grid is always 1; an unstratified one would miss
    # all A agents in about 1.6% of the resamples.
    grids = np.concatenate([np.ones((3, 2, 3)), np.zeros((3, 2, 3))])
    boot = stats.rl_bootstrap(grids, np.array(["A"] * 3 + ["B"] * 3), resamples=2000)
    assert len(boot) == 2000
    assert (boot["robustness_score"] == 6).all() and (boot["average_reward"] == 1).all()
    assert (boot["contributing_solutions"] == 1).all()


def test_rl_bootstrap_spread_and_bounds():
    rng = np.random.default_rng(1)
    grids = rng.uniform(0, 500, (8, 4, 4))
    labels = np.array(["PPO", "A2C"] * 4)
    boot = stats.rl_bootstrap(grids, labels, resamples=500)
    full = grids.max(axis=0).sum()
    assert (boot["robustness_score"] <= full + 1e-9).all()  # a resample is a subset
    assert boot["robustness_score"].std() > 0
    with pytest.raises(ValueError, match="one label per agent"):
        stats.rl_bootstrap(grids, labels[:3])


CLAIM1 = table.CLAIMS[0]  # CVT-Sig / ME-Last robustness >= 1.5, paper 1.74


@pytest.mark.parametrize("ci, expected", [
    ((1.6, 1.9), "supported"),
    ((1.1, 1.4), "contradicted"),
    ((1.4, 1.8), "inconclusive"),
    ((1.1, 1.8), "inconclusive"),
    ((np.nan, np.nan), "inconclusive"),
])
def test_verdicts(ci, expected):
    assert table.verdict(CLAIM1, ci) == expected


def test_on_par_claim_contradicted_only_when_the_ci_leaves_the_band():
    par = table.CLAIMS[1]  # 0.9..1.1, paper 1.01
    assert table.verdict(par, (0.92, 1.05)) == "supported"
    assert table.verdict(par, (0.6, 0.8)) == "contradicted"
    assert table.verdict(par, (0.8, 0.95)) == "inconclusive"
    assert table.verdict(par, (1.29, np.inf)) == "contradicted"  # RL-All resamples scoring 0


def test_a_ratio_over_resamples_that_score_zero_has_an_infinite_end():
    """RL-All agents that all fail in a resample score 0: CVT-Sig / RL-All is inf there."""
    samples = np.concatenate([np.linspace(1.2, 1.4, 90), np.full(10, np.inf)])
    lo, hi = stats.percentile_ci(samples)
    assert 1.2 <= lo < 1.25 and hi == np.inf
    assert stats.percentile_ci(np.linspace(0, 1, 101)) == pytest.approx((0.025, 0.975))


def constructed(me_robust, cvt_robust, n_me=600, n_cvt=150):
    rows = []
    for s, (a, b) in enumerate(zip(me_robust, cvt_robust)):
        rows.append((s, "ME-Last", n_me, 30, 3e5, a, a / 400))
        rows.append((s, "CVT-Sig", n_cvt, 20, 1e5, b, b / 400))
    return pd.DataFrame(rows, columns=["seed", *table.COLUMNS])


def test_claims_from_constructed_seeds():
    rng = np.random.default_rng(2)
    seeds = constructed(rng.normal(60_000, 2_000, 10), rng.normal(120_000, 3_000, 10))
    rl_point = pd.Series(dict(number_of_solutions=48, contributing_solutions=16,
                              qd_score=np.nan, robustness_score=120_000.0,
                              average_reward=300.0))
    rl_boot = pd.DataFrame(dict(robustness_score=rng.normal(120_000, 1_000, 2000),
                                average_reward=300.0, contributing_solutions=16))
    c = stats.claims(seeds, rl_point, rl_boot).set_index("claim")
    verdicts = c["verdict"].tolist()
    assert verdicts[0] == "supported"  # ratio about 2
    assert verdicts[1] == "supported"  # ratio about 1
    assert verdicts[2] == "supported"  # 150 / 600 solutions
    assert verdicts[3] == "supported"  # 20 / 30 contributing
    assert c["ci_low"].iloc[0] < c["ours"].iloc[0] < c["ci_high"].iloc[0]
    s = stats.summary(seeds, rl_point, rl_boot)
    row = s[(s.population == "CVT-Sig") & (s.quantity == "number_of_solutions")].iloc[0]
    assert row["estimate"] == 150 and row["ci_low"] == row["ci_high"] == 150
    assert row["basis"] == "10 seeds" and row["paper"] == 127
    ratios = stats.per_seed_ratios(seeds)
    assert ratios.shape == (10, 3)
    text = stats.report(s, c.reset_index(), dict(p=1.0, ci=(1.0, 1.0), basis="10 x 10"), "t")
    assert "**supported**" in text and "| CVT-Sig |" in text
    assert "150 (127)" in text  # beside the paper's value
    elsewhere = stats.summary(seeds, rl_point, rl_boot, published=False)
    assert elsewhere["paper"].isna().all()  # another environment: nothing to compare with
    text = stats.report(elsewhere, c.reset_index(), dict(p=1.0, ci=(1.0, 1.0), basis="10 x 10"),
                        "t")
    assert "the paper ran CartPole only" in text and "| 150 |" in text and "(127)" not in text


def test_cell_difference_marks_only_cells_that_differ():
    rng = np.random.default_rng(3)
    a = rng.normal(0, 1, (10, 2, 2))
    b = a.copy()
    b[:, 0, 0] -= 100  # one cell where a is clearly better
    mean, lo, hi = stats.cell_difference(a, b)
    assert mean[0, 0] == pytest.approx(100) and lo[0, 0] > 0
    assert (mean[1:] == 0).all() and (lo[1:] == 0).all()  # identical cells: exactly 0
