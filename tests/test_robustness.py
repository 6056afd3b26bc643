"""Return grids and Table 1 arithmetic on constructed and engine-made return grids."""

import dataclasses

import numpy as np
import pytest

from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.core.rollout import Physics, best_and_kept, best_returns, rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import ENVIRONMENTS, cartpole
from sigqd_utils.evaluation import robustness, table
from sigqd_utils.evaluation.robustness import Grid, evaluate, evaluate_population, summarize

MLP_TANH = MLP()


def random_params(n, seed=0, scale=0.5):
    return np.random.default_rng(seed).normal(0, scale, (n, MLP_TANH.n_params))


def test_grid_centres_and_cell_order():
    grid = Grid()
    assert np.allclose(grid.gravity_centres, np.arange(2.5, 100, 5))
    assert np.allclose(grid.pole_length_centres, np.arange(0.25, 10, 0.5))
    phys = grid.physics()
    assert len(phys) == 400
    assert phys.gravity[21] == grid.gravity_centres[1]           # gravity-major
    assert phys.pole_length[21] == grid.pole_length_centres[1]


def test_one_agent_best_everywhere_is_the_only_contributor():
    grids = np.random.default_rng(0).uniform(0, 400, (5, 3, 4))
    grids[2] = 500
    s = summarize(grids)
    assert s["contributing"].tolist() == [2]
    assert s["robustness_score"] == 500 * 12 and s["average_reward"] == 500


def test_duplicate_agents_count_once():
    grids = np.zeros((4, 2, 2))
    grids[0] = grids[3] = [[500, 0], [0, 500]]   # the same agent twice
    grids[1] = [[0, 500], [0, 0]]
    grids[2] = [[0, 0], [500, 0]]
    s = summarize(grids)
    assert sorted(s["contributing"].tolist()) == [0, 1, 2]
    assert np.array_equal(s["joint"], np.full((2, 2), 500.0))


def test_greedy_takes_the_widest_agent_first():
    grids = np.zeros((3, 1, 4))
    grids[0, 0] = [10, 10, 10, 0]
    grids[1, 0] = [0, 0, 0, 10]
    grids[2, 0] = [10, 0, 0, 0]
    s = summarize(grids)
    assert s["contributing"].tolist() == [0, 1]
    assert s["robustness_score"] == 40 and s["average_reward"] == 10


def test_return_grids_are_the_mean_of_the_engine_returns():
    params = random_params(6, seed=1)
    grid = Grid(gravity=(0, 40), pole_length=(0, 3), shape=(3, 4))
    grids = evaluate(MLP_TANH, params, grid, rollouts=3, seed=5)
    out = rollout(MLP_TANH, params, grid.physics(), rollouts=3, seed=5)
    assert grids.shape == (6, 3, 4)
    assert np.array_equal(grids, out.returns.mean(axis=2).reshape(6, 3, 4))
    # batching does not change anything: every agent meets the same starts
    assert np.array_equal(grids, evaluate(MLP_TANH, params, grid, rollouts=3, seed=5, batch=4))
    assert np.array_equal(grids[4:5], evaluate(MLP_TANH, params[4:5], grid, rollouts=3, seed=5))


def test_mixed_population_is_evaluated_per_activation():
    params = random_params(4, seed=2)
    act = np.array(["tanh", "relu", "tanh", "relu"])
    pop = Population(params=params, activation=act, labels=["x"] * 4, objective=np.zeros(4),
                     descriptors=np.empty((4, 0)))
    grid = Grid(shape=(2, 3))
    grids = evaluate_population(pop, grid, rollouts=2, seed=0, episode="fixed_horizon")
    for a in ("tanh", "relu"):
        idx = np.flatnonzero(act == a)
        assert np.array_equal(grids[idx], evaluate(MLP(activation=a), params[idx], grid, 2, 0,
                                                 "fixed_horizon"))


def test_the_protocol_samples_only_stochastic_rl_agents_and_sets_the_physics(tmp_path):
    """rl_actions="sampled" changes PPO, A2C and TRPO agents, never ARS or QD agents; the
    pole mode and horizon reach the engine; the protocol is in the saved metadata."""
    from sigqd_utils.core.rollout import Physics
    from sigqd_utils.evaluation.robustness import Protocol
    params = random_params(4, seed=3)
    labels = ["PPO", "ARS", "ME-Last", "TRPO"]
    pop = Population(params=params, activation=["tanh"] * 4, labels=labels,
                     objective=np.zeros(4), descriptors=np.empty((4, 0)))
    grid = Grid(shape=(2, 3))
    greedy = evaluate_population(pop, grid, rollouts=3, seed=1)
    sampled = evaluate_population(pop, grid, rollouts=3, seed=1,
                                  protocol=Protocol(rl_actions="sampled"))
    assert np.array_equal(greedy[[1, 2]], sampled[[1, 2]])
    assert not np.array_equal(greedy[[0, 3]], sampled[[0, 3]])
    full = evaluate_population(pop, grid, rollouts=3, seed=1,
                               protocol=Protocol("full_stale", max_steps=50))
    cells = grid.physics()
    out = rollout(MLP_TANH, params, Physics(cells.gravity, cells.pole_length, "full_stale"),
                  rollouts=3, seed=1, max_steps=50)
    assert np.array_equal(full, out.returns.mean(axis=2).reshape(4, 2, 3))
    import json
    robustness.evaluate_and_save({"x": pop}, grid, tmp_path / "return_grids", rollouts=1,
                                progress=False, protocol=Protocol("full", "sampled", 300))
    meta = json.loads((tmp_path / "return_grids.json").read_text())
    assert meta["protocol"] == dict(pole_length_mode="full", rl_actions="sampled",
                                    max_steps=300)


@pytest.mark.parametrize("call, match", [
    (lambda: robustness.Protocol(rl_actions="greedy"), "rl_actions must be one of"),
    (lambda: robustness.Protocol(pole_length_mode="x"), "pole_length_mode must be one of"),
    (lambda: robustness.Protocol(max_steps=0), "max_steps"),
    (lambda: evaluate(MLP_TANH, np.empty((0, 386)), Grid(), 10), "population is empty"),
    (lambda: Grid(shape=(0, 20)), "grid shape"),
    (lambda: Grid(gravity=(5, 5)), "gravity range"),
    (lambda: evaluate(MLP_TANH, random_params(1), Grid(shape=(2, 2)), rollouts=0), "rollouts"),
    (lambda: evaluate(MLP_TANH, random_params(1), (20, 20), 10), "grid must be"),
    (lambda: evaluate(MLP_TANH, random_params(1), Grid(), 10, episode="x"), "episode"),
    (lambda: summarize(np.empty((0, 20, 20))), "grids must have shape"),
    (lambda: robustness.joint_return_grid(_population("CartPole-v1", 3, 0), (2, 2)),
     "grid must be"),
    (lambda: robustness.joint_return_grid(_population("CartPole-v1", 3, 0), Grid((2, 2)),
                                          episode="x"), "episode"),
    (lambda: robustness.joint_return_grid(_population("CartPole-v1", 3, 0), Grid((2, 2)),
                                          rollouts=0), "rollouts"),
])
def test_bad_input_gives_one_clear_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_return_grids_round_trip(tmp_path):
    grid = Grid(shape=(2, 3))
    return_grids = {"me_last": np.arange(12.0).reshape(2, 2, 3), "rl_all": np.ones((1, 2, 3))}
    robustness.save_return_grids(tmp_path / "return_grids", return_grids, grid, dict(seed=0))
    back, g = robustness.load_return_grids(tmp_path / "return_grids")
    assert g == grid and set(back) == set(return_grids)
    assert all(np.array_equal(back[k], return_grids[k]) for k in return_grids)
    with pytest.raises(ValueError, match="missing"):
        robustness.load_return_grids(tmp_path / "nope")


def test_table1_rows_follow_the_definitions():
    grids = np.zeros((3, 2, 2))
    grids[0] = 500
    pops = {k: Population(params=random_params(3), activation=["tanh"] * 3, labels=["x"] * 3,
                          objective=np.zeros(3), descriptors=np.empty((3, 0)),
                          meta={"qd_score": 123.0} if k != "rl_all" else {})
            for k in NAMES}
    t = table.table1(pops, {k: grids for k in pops})
    assert list(t.index) == ["ME-Last", "CVT-Sig", "RL-All"]
    row = t.loc["ME-Last"]
    assert (row["number_of_solutions"], row["contributing_solutions"], row["qd_score"],
            row["robustness_score"], row["average_reward"]) == (3, 1, 123.0, 2000.0, 500.0)
    assert np.isnan(t.loc["RL-All", "qd_score"])
    claims = table.claims(table.PAPER)
    assert claims["reproduces"].all()   # the paper agrees with itself
    with pytest.raises(ValueError, match="rerun the robustness step"):
        table.table1(pops, {k: grids[:2] for k in pops})


def test_report_checks_the_claims_and_names_the_closest_table():
    paper_like = table.PAPER.copy()
    far = table.PAPER.copy()
    far["robustness_score"] = far["robustness_score"] * [1.0, 0.5, 2.0]  # ratio 1.74 -> 0.44
    text = table.report({"paper_like": paper_like, "far": far}, "T")
    assert text.startswith("# T") and "## The paper's claims, paper_like" in text
    assert "paper_like: 4 of 4 claims reproduce" in text
    assert "far: 2 of 4 claims reproduce" in text and "closest: paper_like" in text


def test_contributor_figure_is_drawn_as_panel_by_panel(tmp_path):
    """The small multiples hide their panels while seaborn redraws the figure after each
    heatmap (the speed fix): the saved figure has the same bytes as one drawn panel by
    panel with every panel visible."""
    import matplotlib.pyplot as plt

    from sigqd_utils.presentation import plots

    grid = Grid((4, 5))
    grids = np.random.default_rng(0).uniform(0, 500, (11, 4, 5))
    agents = [0, 3, 4, 7, 8, 10]
    fast = plots.contributor_return_grids(grids, agents, grid, "ME-Last")
    plots.save(fast, tmp_path / "fast")
    slow, axes = plt.subplots(1, 8, figsize=(1.6 * 8, 1.5 + 0.6), squeeze=False)
    for ax in axes.flat[len(agents):]:
        ax.axis("off")
    for ax, i in zip(axes.flat, agents):
        plots.robustness_heatmap(grids[i], grid, f"#{i}: {grids[i].sum():,.0f}", ax=ax, cbar=False,
                                 ticks=False)
    slow.suptitle(fast.get_suptitle(), fontsize=10)
    slow.tight_layout()
    plots.save(slow, tmp_path / "slow")
    plt.close("all")
    for ext in ("png", "pdf"):
        assert (tmp_path / f"fast.{ext}").read_bytes() == (tmp_path / f"slow.{ext}").read_bytes()


def _population(env_id, n, seed, scale=1.0):
    env = ENVIRONMENTS[env_id]
    mlp = MLP(n_inputs=env.obs_dim, n_outputs=env.n_actions)
    params = np.random.default_rng(seed).normal(0, scale, (n, mlp.n_params))
    params[n // 2] = params[1]  # two agents alike: a tie for the best
    act = np.where(np.arange(n) % 3 == 0, "relu", "tanh")  # two engine groups
    return Population(params=params, activation=act, labels=["x"] * n, objective=np.zeros(n),
                      descriptors=np.empty((n, 0)), env=env_id)


@pytest.mark.parametrize("episode", ["terminate", "fixed_horizon"])
@pytest.mark.parametrize("env_id", sorted(ENVIRONMENTS))
def test_joint_return_grid_is_the_best_agent_bit_for_bit(env_id, episode):
    pop, grid = _population(env_id, 10, seed=3), Grid((3, 4), env_id)
    full = evaluate_population(pop, grid, rollouts=4, seed=2, episode=episode).max(axis=0)
    joint = robustness.joint_return_grid(pop, grid, rollouts=4, seed=2, episode=episode)
    assert joint.shape == grid.shape
    assert np.array_equal(joint.view(np.int64), full.view(np.int64))


def test_joint_return_grid_skips_agents_that_cannot_be_the_best():
    # Pendulum: random agents' returns differ widely, so some stop before their last rollout
    pop, grid = _population("Pendulum-v1", 16, seed=4), Grid((4, 4), "Pendulum-v1")
    mlp, idx = next(iter(pop.groups()))
    best, kept = best_and_kept(mlp, pop.params[idx], grid.physics(), rollouts=10, seed=0)
    out = rollout(mlp, pop.params[idx], grid.physics(), rollouts=10, seed=0)
    assert np.array_equal(best, out.returns.mean(axis=2).max(axis=0))
    assert 0 < kept.sum() < kept.size  # some agents stopped early, the best never
    assert kept[out.returns.mean(axis=2).argmax(axis=0), np.arange(kept.shape[1])].all()


def test_best_returns_with_sampled_actions_and_without_a_reward_bound():
    params = random_params(6, seed=7)
    physics = Grid(shape=(2, 3)).physics()
    out = rollout(MLP_TANH, params, physics, rollouts=3, seed=1, actions="sampled")
    want = out.returns.mean(axis=2).max(axis=0)
    assert np.array_equal(best_returns(MLP_TANH, params, physics, 3, 1, actions="sampled"), want)
    unbounded = dataclasses.replace(cartpole.CARTPOLE, most_reward=None)  # every episode runs
    physics = Physics(**physics.values, **physics.options, env=unbounded)
    best, kept = best_and_kept(MLP_TANH, params, physics, 3, 1, actions="sampled")
    assert kept.all() and np.array_equal(best, want)
