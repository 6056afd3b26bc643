"""RL-All's training check (``analysis.retraining``), step 04's verify mode and the verdict
with it: a retraining within the pool's seed spread passes, one outside fails, a differing
downstream file fails whatever the training says."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from sigqd_utils.analysis import retraining
from sigqd_utils.core.population import Population
from sigqd_utils.engine.policy import MLP
from sigqd_utils.evaluation.robustness import challenge_grid, evaluate_and_save
from sigqd_utils.methods import baselines
from sigqd_utils.plumbing import layout
from sigqd_utils.workflow import verify

METHODS = ("PPO", "A2C")


def return_grids(rng, n, level, spread=20.0, cells=(4, 5)):
    """n return grids around ``level`` (CartPole returns in [0, 500])."""
    return np.clip(rng.normal(level, spread, (n, *cells)), 0, 500)


@pytest.mark.parametrize("per_method", [6, 8])
def test_a_retraining_like_the_committed_pool_passes_one_much_worse_fails(per_method):
    rng = np.random.default_rng(1)
    labels = np.repeat(METHODS, per_method)
    committed = return_grids(rng, len(labels), 250)
    alike = retraining.score_tests(committed, labels, return_grids(rng, len(labels), 250), labels,
                                   "CartPole-v1", splits=500)
    worse = retraining.score_tests(committed, labels, return_grids(rng, len(labels), 120), labels,
                                   "CartPole-v1", splits=500)
    assert list(alike["pool"]) == ["RL-All", *METHODS]
    assert alike["within"].all() and alike["can_fail"].all()
    assert not worse["within"].any()  # the positive control: the test can say no
    assert (worse["difference"] < -0.3).all()
    assert np.allclose(worse["level"], retraining.ALPHA / 3)  # Bonferroni over 3 tests


def test_a_method_of_two_agents_cannot_fail_and_says_so():
    """The quick profile's pool: 4 methods of 2 agents. Each method's 6 splits cannot reach
    the Bonferroni level; the pool's 6^4 can, and do for a much worse retraining."""
    rng = np.random.default_rng(2)
    labels = np.repeat(("PPO", "A2C", "TRPO", "ARS"), 2)
    good, bad = return_grids(rng, 8, 250), return_grids(rng, 8, 50)
    out = retraining.score_tests(good, labels, bad, labels,
                                 "CartPole-v1", splits=2000)
    per_method = out[out["pool"] != "RL-All"]
    assert not per_method["can_fail"].any() and per_method["within"].all()
    assert out.iloc[0]["can_fail"] and not out.iloc[0]["within"]


def test_seeds_that_solve_otherwise_than_committed_are_listed():
    committed = dict(seeds={"PPO": [0, 2]}, failed_seeds={"PPO": [1]})
    assert retraining.seed_differences(committed, committed) == []
    other = dict(seeds={"PPO": [0, 1]}, failed_seeds={"PPO": []})
    assert retraining.seed_differences(committed, other) == [
        "PPO seed 1: solved here, failed as committed",
        "PPO: kept seeds [0, 1] here, [0, 2] as committed"]


def pool(params, cpu):
    labels = np.repeat(METHODS, len(params) // 2)
    seeds = {m: list(range(len(params) // 2)) for m in METHODS}
    return Population(params=params, activation=["tanh"] * len(params), labels=labels,
                      objective=np.zeros(len(params)), descriptors=np.empty((len(params), 0)),
                      meta=dict(seeds=seeds, failed_seeds={m: [] for m in METHODS})), cpu


def save_pool(folder, pop, cpu):
    folder.mkdir(parents=True, exist_ok=True)
    pop.save(folder / layout.RL)
    with open(folder / layout.rl_agents(), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "seed", "cpu"])
        w.writerows([m, i, cpu] for i, m in enumerate(pop.labels))


@pytest.fixture
def committed(tmp_path):
    """A profile folder with a committed pool of 8 random agents and its profiles."""
    params = np.random.default_rng(3).normal(0, 1, (8, MLP().n_params))
    pop, cpu = pool(params, "Intel Xeon")
    save_pool(tmp_path, pop, cpu)
    evaluate_and_save({"rl_all": pop}, challenge_grid((4, 5)), tmp_path / layout.RETURN_GRIDS,
                     rollouts=2, progress=False)
    return tmp_path, params


def test_no_retrained_pool_no_check(committed):
    assert retraining.check(committed[0]) is None


def test_identical_weights_pass_bit_for_bit(committed):
    data_dir, params = committed
    save_pool(data_dir / layout.RETRAINED, *pool(params.copy(), "AMD EPYC"))
    out = retraining.check(data_dir)
    assert out.passed and out.identical
    assert out.summary() == ("RL-All's training reproduced bit for bit (retrained on AMD "
                             "EPYC, committed from Intel Xeon)")


def test_other_weights_are_evaluated_as_the_committed_ones_and_tested(committed):
    data_dir, params = committed
    noisy = params + np.random.default_rng(4).normal(0, 1e-9, params.shape)
    save_pool(data_dir / layout.RETRAINED, *pool(noisy, "AMD EPYC"))
    out = retraining.check(data_dir, splits=200)
    assert not out.identical and out.seeds == []
    assert list(out.scores["pool"]) == ["RL-All", *METHODS]
    assert out.passed  # weights 1e-9 apart: the same return grids, within tolerance
    assert "within tolerance" in out.summary()
    assert any("robustness score" in line for line in out.lines())


def test_the_verdict_last_line_needs_both_parts(committed):
    data_dir, params = committed
    save_pool(data_dir / layout.RETRAINED, *pool(params.copy(), "AMD EPYC"))
    passing = retraining.check(data_dir)
    failing = retraining.Retraining("Intel Xeon", "AMD EPYC", seeds=["PPO seed 1: failed here, "
                                                                    "solved as committed"])
    files_ok = dict(identical=["a.npz", "b.csv"])
    ok = verify.Check(**files_ok, training=passing)
    assert ok.reproduced
    assert ok.text().splitlines()[-1].startswith("reproduced: 2 of 2 result files identical")
    assert "committed from Intel Xeon" in ok.text().splitlines()[-1]
    bad_training = verify.Check(**files_ok, training=failing)
    assert not bad_training.reproduced
    assert bad_training.text().splitlines()[-1].startswith("not reproduced: 2 of 2 result "
                                                           "files identical")
    assert "PPO seed 1: failed here" in bad_training.text()
    bad_file = verify.Check(identical=["a.npz"], differ={"b.csv": "1 of 4 cells differ"},
                            training=passing)
    assert not bad_file.reproduced
    assert bad_file.text().splitlines()[-1].startswith("not reproduced: 1 of 2 result files "
                                                       "differ")


def test_verify_keeps_a_committed_pool_and_trains_it_again_beside(tmp_path, monkeypatch):
    """train_and_save(verify=True): the saved pool made with these settings is returned and
    the training goes to runs/retrained/; without one it trains in place (and a stale
    retraining is removed)."""
    config = baselines.TrainConfig(timestep_cap=1000, chunk_timesteps=1000)
    made = baselines.parameters(1, config, ("PPO",))
    pop, _ = pool(np.zeros((2, MLP().n_params)), "x")
    pop.meta.update(seed=0, parameters=made)
    calls = []
    monkeypatch.setattr(baselines, "_train_into",
                        lambda out_dir, *args: calls.append(out_dir) or "trained")
    assert baselines.train_and_save(1, config, tmp_path, methods=("PPO",),
                                    verify=True) == "trained"  # nothing saved: trains here
    assert calls == [tmp_path]
    pop.save(tmp_path / layout.RL)
    kept = baselines.train_and_save(1, config, tmp_path, methods=("PPO",), verify=True)
    assert np.array_equal(kept.params, pop.params)
    assert calls[-1] == tmp_path / layout.RETRAINED
    (tmp_path / layout.RETRAINED).mkdir(parents=True)
    other = baselines.TrainConfig(timestep_cap=2000, chunk_timesteps=1000)
    baselines.train_and_save(1, other, tmp_path, methods=("PPO",), verify=True)
    assert calls[-1] == tmp_path and not (tmp_path / layout.RETRAINED).exists()
