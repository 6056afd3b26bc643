"""Issue 22's parts: teams (greedy against the exhaustive optimum), single agents (ranks),
PPO from an agent's weights and under randomised physics, robustness-aware QD, verdicts."""

from itertools import combinations

import numpy as np
import pytest
from scipy import stats as sps

from sigqd_utils.analysis import agents, teams
from sigqd_utils.analysis.robust_populations import verdict
from sigqd_utils.core.population import Population
from sigqd_utils.core.rollout import rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import environment
from sigqd_utils.methods import baselines, qd
from sigqd_utils.plumbing import layout


def random_return_grids(n=12, shape=(4, 5), seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 500, (n, *shape)) * (rng.random((n, *shape)) < 0.4)


def brute_force(grids, k):
    flat = grids.reshape(len(grids), -1)
    return max(flat[list(team)].max(axis=0).sum() for team in combinations(range(len(grids)), k))


@pytest.mark.parametrize("seed", range(5))
def test_exact_is_the_brute_force_optimum_and_greedy_is_within_its_guarantee(seed):
    grids = random_return_grids(seed=seed)
    _, scores = teams.greedy(grids)
    for k in (1, 2, 3):
        team, best = teams.exact(grids, k)
        assert best == pytest.approx(brute_force(grids, k))
        assert teams.score(grids, team) == pytest.approx(best) and len(set(team)) == k
        assert scores[k - 1] <= best + 1e-9
        assert scores[k - 1] >= teams.GUARANTEE * best


def test_greedy_adds_the_largest_gain_and_ends_at_the_joint_return_grid():
    grids = random_return_grids(seed=7)
    order, scores = teams.greedy(grids)
    assert scores[-1] == pytest.approx(grids.max(axis=0).sum())
    assert np.all(np.diff(scores) > 0) and len(set(order)) == len(order)
    flat = grids.reshape(len(grids), -1)
    for k in range(1, len(order)):
        best = flat[order[:k]].max(axis=0)
        gains = np.maximum(flat, best).sum(axis=1)
        assert gains[order[k]] == gains.max()
    assert teams.needed(scores, scores[-1], 1.0) == len(order)
    assert teams.needed(scores, scores[-1], 0.0) == 1


def test_team_search_refuses_what_it_cannot_guarantee():
    with pytest.raises(ValueError, match="returns >= 0"):
        teams.greedy(-random_return_grids())
    with pytest.raises(ValueError, match="exhaustive up to k = 3"):
        teams.exact(random_return_grids(), 4)


def test_rl_team_bootstrap_never_beats_the_whole_pool():
    grids = random_return_grids(n=8, seed=3)
    labels = np.array(["PPO", "A2C"] * 4)
    boot = teams.rl_bootstrap(grids, labels, k_max=5, resamples=50)
    _, scores = teams.greedy(grids, 5)
    assert boot.shape == (50, 5) and (np.diff(boot, axis=1) >= 0).all()
    assert (boot[:, :len(scores)] <= scores + 1e-9).all()


def test_term_names_follow_iisignatures_order_and_rhos_are_spearmans():
    names = agents.term_names("cvt_sig", {"sig_time": "fraction", "depth": 3})
    assert len(names) == 155 and names[:2] == ["(t)", "(x)"] and names[5] == "(t, t)"
    assert names[-1] == "(θ̇, θ̇, θ̇)"
    assert agents.term_names("me_last", {}) == ["x_T", "θ_T"]
    rng = np.random.default_rng(1)
    d = rng.normal(size=(40, 3))
    d[:, 2] = 1.0  # a constant term has no rank correlation
    y = d[:, 0] + rng.normal(size=40)
    rho = agents.term_rhos(d, y)
    assert rho[:2] == pytest.approx([sps.spearmanr(d[:, j], y).statistic for j in range(2)])
    assert np.isnan(rho[2])
    assert agents.spearman(d[:, 0], y) == pytest.approx(sps.spearmanr(d[:, 0], y).statistic)
    assert np.isnan(agents.spearman(d[:, 2], y))  # constant: no rank correlation


def test_verdicts_read_the_interval_against_one():
    assert verdict((1.05, 1.3)) == "supported"
    assert verdict((0.7, 0.95)) == "contradicted"
    assert verdict((0.9, 1.2)) == "inconclusive"
    assert verdict((np.nan, np.nan)) == "inconclusive"
    assert verdict((0.1, 0.4), (0.0, 1.0)) == "supported"


def test_a_qd_record_without_the_robustness_aware_settings_is_the_committed_one():
    pop = Population.load(layout.profile_dir("paper") / "cvt_sig")
    config = qd.QDConfig.from_record(pop.meta["parameters"])
    assert config.record() == pop.meta["parameters"]
    dr = qd.QDConfig(randomise=((0, 100), (0, 10)), max_env_steps=5)
    assert dr.record()["randomise"] == [[0, 100], [0, 10]] and dr.record()["max_env_steps"] == 5
    with pytest.raises(ValueError, match="randomise"):
        qd.QDConfig(randomise=((0, 100),))


def test_the_randomised_objective_is_the_mean_return_on_the_drawn_cells():
    config = qd.QDConfig(randomise=((0, 100), (0.1, 10)), evaluations=4)
    sols = np.random.default_rng(0).normal(0, 0.5, (6, MLP().n_params))
    timings = dict(rollouts=0.0, descriptors=0.0)
    objective, measures = qd.objectives_and_measures(config, sols, seed=5, timings=timings)
    physics = qd.randomised_physics(config, 5)
    assert len(physics) == 4 and (0 <= physics.gravity).all() and (physics.gravity <= 100).all()
    drawn = rollout(MLP(), sols, physics, rollouts=1, seed=5)
    assert np.array_equal(objective, drawn.returns[:, :, 0].mean(axis=1))
    plain = qd.QDConfig(evaluations=4)
    _, plain_measures = qd.objectives_and_measures(plain, sols, seed=5)
    assert np.array_equal(measures, plain_measures)  # descriptors: default CartPole's
    default = rollout(MLP(), sols, rollouts=4, seed=5)
    assert timings["env_steps"] == default.lengths.sum() + drawn.lengths.sum()


def test_max_env_steps_stops_the_run_after_the_generation_reaching_them(tmp_path):
    config = qd.QDConfig(generations=50, randomise=((0, 100), (0.1, 10)), max_env_steps=20_000,
                         checkpoint_every=10)
    pop = qd.run(config, tmp_path, progress=False)
    assert pop.meta["env_steps"] >= 20_000 and pop.meta["generations"] < 50
    assert qd.run(config, tmp_path, progress=False, reuse=True).meta == pop.meta


def test_saved_work_is_reused_only_where_this_checkout_made_it(tmp_path):
    """A fresh clone has the committed results but no run records (git-ignored): its QD runs
    and return grids are computed again, so that the verdict compares them; a rerun in the
    checkout that made them reuses them."""
    import shutil

    from sigqd_utils.analysis import study
    from sigqd_utils.analysis.robustness_aware import cached_return_grids
    from sigqd_utils.evaluation.robustness import evaluate_population
    config = qd.QDConfig(generations=6, checkpoint_every=3)
    pop = qd.run(config, tmp_path, progress=False)
    settings = study.StudySettings.from_parameters(dict(
        seed=0, episode="terminate", objective="mean", me_last={}, cvt_sig={},
        robustness=dict(rollouts=2, grid_shape=[3, 4])))
    path = tmp_path / "grids"
    joint = cached_return_grids(pop, path, settings, joint=True)
    assert np.array_equal(joint, evaluate_population(pop, settings.grid, 2).max(axis=0))
    files = sorted(tmp_path.glob("*.npz"))
    made = {f: f.stat().st_mtime_ns for f in files}
    assert qd.run(config, tmp_path, progress=False, reuse=True).meta == pop.meta
    assert np.array_equal(cached_return_grids(pop, path, settings, joint=True), joint)
    assert {f: f.stat().st_mtime_ns for f in files} == made  # reused: nothing written
    shutil.rmtree(tmp_path / layout.RUNS)  # as a fresh clone has them: no run records
    again = qd.run(config, tmp_path, progress=False, reuse=True)
    assert np.array_equal(cached_return_grids(again, path, settings, joint=True), joint)
    assert all(f.stat().st_mtime_ns != made[f] for f in files)  # both computed again
    assert np.array_equal(again.params, pop.params)


def test_an_agent_becomes_ppos_actor_and_comes_back():
    from sigqd_utils.methods import baselines, ppo
    pop = Population.load(layout.profile_dir("paper") / "cvt_sig")
    params = pop.params[int(np.argmax(pop.objective))]
    model = ppo.ppo_model(0)
    ppo.import_actor(model, params)
    back, activation = baselines.export_actor(model)
    assert activation == "tanh"
    assert np.array_equal(back, params.astype(np.float32).astype(np.float64))
    assert baselines.export_agreement(model, "PPO", params, "tanh", n=2000) == 1.0


def test_randomised_physics_sets_what_the_grid_sets_on_gymnasium():
    from sigqd_utils.methods import ppo
    env = ppo.make_env(((0, 100), (0.1, 10)), seed=3)
    spec = environment()
    for episode in range(3):
        env.reset(seed=episode)
        u = env.unwrapped
        assert 0 <= u.gravity <= 100 and 0.05 <= u.length <= 5
        cell = spec.cell_attributes(spec.check_values({"gravity": [u.gravity],
                                                       "pole_length": [2 * u.length]}),
                                    spec.check_options())
        assert u.polemass_length == pytest.approx(cell["polemass_length"][0])
    plain = ppo.make_env()
    assert np.array_equal(env.reset(seed=11)[0], plain.reset(seed=11)[0])  # same starts


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "Acrobot-v1", "MountainCar-v0"])
def test_randomised_physics_on_every_environment_sets_a_grid_cell(env_id):
    """Every environment's training under randomised physics: each reset draws a cell of
    the axes' ranges and sets what the grid sets for it, from its own seeded draws."""
    from sigqd_utils.envs import randomised
    spec = environment(env_id)
    ranges = [(a.default * 0.5, a.default * 2.0) for a in spec.axes]
    env, again = (randomised.make_env(env_id, ranges, seed=4) for _ in range(2))
    seen = []
    for episode in range(3):
        env.reset(seed=episode)
        again.reset(seed=episode)
        attrs = {k: getattr(env.unwrapped, k) for k in spec.cell_attributes(
            spec.check_values({a.name: [a.default] for a in spec.axes}),
            spec.check_options())}
        assert attrs == {k: getattr(again.unwrapped, k) for k in attrs}  # same draws
        seen.append(attrs)
    assert seen[0] != seen[1]  # a new cell every episode
    model = baselines.make_model(baselines.methods_of(env_id)[0], 0, env_id, randomise=ranges)
    assert isinstance(model.env.envs[0].env, randomised.RandomisedPhysics)
    with pytest.raises(ValueError, match="randomise needs one"):
        baselines.make_model(baselines.methods_of(env_id)[0], 0, env_id, randomise=ranges[:1])
