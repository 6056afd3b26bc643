"""Step 10's table: the claims of every environment's seed study, side by side."""

import numpy as np
import pandas as pd
import pytest

from sigqd_utils.analysis import generalise, generalise_report
from sigqd_utils.evaluation.table import CLAIMS
from sigqd_utils.plumbing import layout


def fake_study(folder, ratios, verdicts, score=1000.0, shape=(4, 5), returns=None):
    """A profile folder with a seed study's claims and summary and a profiles grid."""
    from sigqd_utils.evaluation.robustness import Grid, save_return_grids
    (folder / layout.SEEDS).mkdir(parents=True)
    pd.DataFrame({"claim": [c.text for c in CLAIMS], "paper": 1.0, "ours": ratios,
                  "reproduces": False, "basis": "10 paired seeds",
                  "ci_low": np.asarray(ratios) * 0.9, "ci_high": np.asarray(ratios) * 1.1,
                  "verdict": verdicts}).to_csv(folder / layout.SEEDS / "claims.csv", index=False)
    rows = [(p, "robustness_score", score, 1.0, score * 0.9, score * 1.1, "10 seeds", 0)
            for p in generalise.POPULATIONS]
    pd.DataFrame(rows, columns=["population", "quantity", "estimate", "sd", "ci_low",
                                "ci_high", "basis", "paper"]).to_csv(
        folder / layout.SEEDS / "summary.csv", index=False)
    grid = Grid(shape=shape)
    returns = np.zeros((1, *shape)) if returns is None else returns
    save_return_grids(folder / layout.RETURN_GRIDS, {"me_last": returns}, grid, {})
    pd.DataFrame({"method": ["PPO", "PPO", "A2C"], "seed": [0, 1, 0], "solved": [True, False, True],
                  "kept": [True, False, True]}).to_csv(folder / layout.rl_agents(), index=False)


def test_table_plain_words_and_normalised_scores(tmp_path):
    fake_study(tmp_path / "a", [1.3, 0.7, 0.9, 1.2],
               ["inconclusive", "contradicted", "supported", "contradicted"])
    fake_study(tmp_path / "b", [0.8, 1.0, 0.5, 0.6],
               ["contradicted", "supported", "supported", "supported"])
    folders = {"CartPole-v1": tmp_path / "a", "Acrobot-v1": tmp_path / "b",
               "Pendulum-v1": tmp_path / "absent"}
    table = generalise.gather(folders)
    assert len(table) == 12 and table["profile"].tolist()[:1] == ["a"]
    assert (table[table["environment"] == "Pendulum-v1"]["verdict"] == "not run").all()
    words = generalise_report.plain_words(table)
    assert words[0].startswith("CVT-Sig is more robust than ME-Last (the ratio's interval "
                               "above 1) on 1 of 2 environments (CartPole-v1), less robust "
                               "on Acrobot-v1")
    assert any("Not run yet: Pendulum-v1" in w for w in words)
    norm = generalise.normalised_robustness(folders).set_index(["environment", "population"])
    # 1000 above the worst return over 20 cells: CartPole's span 500 -> 0.1, Acrobot's 500
    assert np.isclose(norm.loc[("CartPole-v1", "CVT-Sig"), "normalised"], 1000 / (20 * 500))
    text = generalise_report.report(table, norm.reset_index(), "T")
    assert "| Acrobot-v1 |" in text and "not run" in text and "normalised" in text


def test_a_study_with_other_claims_is_refused(tmp_path):
    fake_study(tmp_path / "a", [1, 1, 1, 1], ["supported"] * 4)
    path = tmp_path / "a" / layout.SEEDS / "claims.csv"
    claims = pd.read_csv(path)
    claims.loc[0, "claim"] = "something else"
    claims.to_csv(path, index=False)
    with pytest.raises(ValueError, match="rerun its step 07"):
        generalise.gather({"CartPole-v1": tmp_path / "a"})


def test_challenge_reach_counts_cells_solved_somewhere_and_failed_by_all(tmp_path):
    returns = np.zeros((2, 4, 5))  # CartPole: worst 0, solved 500
    returns[0, 0] = 500.0  # one agent solves the first row of 5 cells
    returns[1, 1, :2] = 400.0  # another is good, not solved, in 2 cells
    returns[1, 2, 0] = 20.0  # 4% of the span above the worst: a failed cell still
    fake_study(tmp_path / "a", [1, 1, 1, 1], ["supported"] * 4, returns=returns)
    reach = generalise.challenge_reach({"CartPole-v1": tmp_path / "a",
                                        "Acrobot-v1": tmp_path / "absent"})
    assert reach["environment"].tolist() == ["CartPole-v1"]  # an absent study: no row
    r = reach.iloc[0]
    assert r["solved_somewhere"] == 5 / 20 and r["failed_by_all"] == 13 / 20
    assert r["axes"] == "g ∈ [0, 100] (default 9.8); l ∈ [0, 10] (default 1)"
    assert r["rl_solved"] == "2 of 2"  # the kept agents only
    text = generalise_report.report(generalise.gather({"CartPole-v1": tmp_path / "a"}),
                             generalise.normalised_robustness({"CartPole-v1": tmp_path / "a"}),
                             "T", reach)
    assert "How hard is each challenge?" in text and "| 25% | 65% | 2 of 2 |" in text


def test_the_forest_draws_an_interval_with_an_infinite_end(tmp_path):
    """MountainCar's CVT-Sig / RL-All: RL-All resamples scoring 0 make the ratio's upper end
    inf; the forest draws it to the axes' edge (one capped end), not nothing."""
    import matplotlib
    matplotlib.use("Agg")
    from sigqd_utils.presentation import study_plots
    rows = [("CartPole-v1", "paper", "paper", s, 1.2, 1.1, 1.3, "supported", "")
            for s in generalise.SHORT_CLAIMS]
    rows += [("MountainCar-v0", "mountain_car", "paper", s, 1.31, 1.29, np.inf,
              "contradicted", "") for s in generalise.SHORT_CLAIMS]
    claims = pd.DataFrame(rows, columns=["environment", "profile", "score", "claim", "ours",
                                         "ci_low", "ci_high", "verdict", "basis"])
    fig = study_plots.generalise_forest(claims)
    ax = fig.axes[1]
    spans = [seg for c in ax.collections for seg in c.get_segments()
             if len(seg) == 2 and seg[0][1] == seg[1][1] == 0]  # horizontal, MountainCar's row
    assert any(seg[0][0] == 1.29 and seg[1][0] > ax.get_xlim()[1] for seg in spans)


def test_gap_closed_rows_join_the_table_where_step_10_ran(tmp_path):
    """A profile with step 10's files: the paper-score rows take its 90% CIs and its
    equivalence reading of the "on par" claim; its gap-closed rows and controls follow."""
    from sigqd_utils.plumbing.provenance import write_json
    fake_study(tmp_path / "a", [1.0, 1.0, 0.9, 1.2],
               ["contradicted", "supported", "supported", "contradicted"])
    (tmp_path / "a" / layout.CHALLENGE).mkdir()
    texts = [CLAIMS[0].text, CLAIMS[1].text, "positive control: ME-Last-DR / ME-Last "
             "robustness > 1"]
    rows = [(score, grid, t, 1.0, 0.95, 1.05, 0.96, 1.04, "10 paired seeds", v, True)
            for score, grid in (("paper", "challenge"), ("gap_closed", "challenge"),
                                ("paper", "calibrated"), ("gap_closed", "calibrated"))
            for t, v in zip(texts, ("contradicted", "equivalent", "supported"))]
    pd.DataFrame(rows, columns=["score", "grid", "claim", "ours", "ci_low", "ci_high",
                                "ci90_low", "ci90_high", "basis", "verdict", "equivalent"]
                 ).to_csv(tmp_path / "a" / layout.CHALLENGE_CLAIMS, index=False)
    pd.DataFrame([("gap_closed", g, p, v, v - 0.1, v + 0.1, "10 seeds")
                  for g, v in (("challenge", 0.5), ("calibrated", 0.7))
                  for p in generalise.POPULATIONS],
                 columns=["score", "grid", "population", "estimate", "ci_low", "ci_high",
                          "basis"]).to_csv(tmp_path / "a" / layout.CHALLENGE_SCORES, index=False)
    write_json(tmp_path / "a" / layout.CHALLENGE_RECORD, dict(
        discriminates="yes", challenge_grid=dict(deciding=17, cells=20),
        calibrated_grid=dict(gravity=[0, 50], pole_length=[0, 5], dead_share=0.05,
                             free_share=0.0),
        calibrated_challenge=dict(seeds=[0, 1], deciding=15, cells=20, discriminates="no")))
    folders = {"CartPole-v1": tmp_path / "a"}
    table = generalise.gather(folders)
    paper = table[table["score"] == "paper"].set_index("claim")
    assert paper.loc[generalise.SHORT_CLAIMS[1], "verdict"] == "equivalent"  # was supported
    assert paper.loc[generalise.SHORT_CLAIMS[0], "equivalent"] == True  # noqa: E712
    assert np.isnan(paper.loc[generalise.SHORT_CLAIMS[2], "ci90_low"])  # not a score claim
    gap = table[table["score"] == "gap_closed"]
    controls = [*generalise.SHORT_CLAIMS[:2], "control: ME-Last-DR / ME-Last robustness > 1"]
    assert gap["claim"].tolist() == controls * 2  # on step 05's grid, then the calibrated
    assert gap["grid"].tolist() == ["challenge"] * 3 + ["calibrated"] * 3
    reach = generalise.challenge_reach(folders)
    assert reach.iloc[0]["deciding"] == "17 of 20" and reach.iloc[0]["discriminates"] == "yes"
    assert reach.iloc[0]["headroom"] == 2.0  # ME-Last closes half the gap: at most twice it
    assert reach.iloc[0]["calibrated_deciding"] == "15 of 20"
    assert reach.iloc[0]["calibrated_discriminates"] == "no"
    assert np.isclose(reach.iloc[0]["calibrated_headroom"], 1 / 0.7)  # ME-Last's 0.7 there
    text = generalise_report.report(table, generalise.normalised_robustness(folders), "T", reach,
                             generalise.gap_closed_scores(folders))
    assert "on gap closed" in text and "## Gap closed" in text and "0.50 [0.40, 0.60]" in text
    assert "g ∈ [0, 50] (default 9.8)" in text and "≤ 2.00" in text
    assert "## The calibrated challenge, gap closed" in text
    assert "On the calibrated grids" in text and "CartPole-v1 no" in text
    # every table of the report at most eight columns wide (a row: nine bars)
    assert max(line.count("|") for line in text.splitlines() if line.startswith("|")) <= 9


def test_the_claims_forest_takes_an_infinite_end():
    import matplotlib
    matplotlib.use("Agg")
    from sigqd_utils.presentation import study_plots
    claims = pd.DataFrame({"claim": [c.text for c in CLAIMS], "paper": [1.74, 1.01, 0.21, 0.59],
                           "ours": [0.95, 1.31, 0.05, 0.28], "ci_low": [0.92, 1.29, 0.05, 0.25],
                           "ci_high": [0.97, np.inf, 0.06, 0.31],
                           "verdict": ["contradicted", "contradicted", "supported",
                                       "supported"]})
    lo, hi = study_plots.claims_forest(claims).axes[0].get_xlim()
    assert np.isfinite([lo, hi]).all() and lo < 0.05 and hi > 1.74


def test_plain_words_say_where_the_challenge_discriminates():
    reach = pd.DataFrame({"environment": ["A", "B", "C"], "discriminates": ["yes", "reversed",
                                                                             "no control"]})
    words = generalise_report.discrimination_words(reach)[0]
    assert "more robust on A" in words and "less robust on B" in words and "absent on C" in words
