"""Issue 36: the challenge's floor and reference controllers against gymnasium itself, the
gap-closed score and the calibration rule on constructed arrays, equivalence, positive
controls and the verdicts on constructed contestants."""

import itertools

import numpy as np
import pandas as pd
import pytest

from sigqd_utils.analysis import contestants, discrimination, stats
from sigqd_utils.envs import environment
from sigqd_utils.envs.base import episode_seeds
from sigqd_utils.evaluation import calibration, references
from sigqd_utils.evaluation.robustness import Grid

ENVS = ("CartPole-v1", "Acrobot-v1", "MountainCar-v0", "Pendulum-v1")


def gymnasium_returns(policy, grid: Grid, rollouts: int, seed: int = 0) -> np.ndarray:
    """The oracle: each episode in its own ``Environment.oracle`` (gym.make, then the cell's
    attributes on env.unwrapped), reset with the engine's seed, stepped one by one."""
    env = grid.env
    seeds = episode_seeds(seed, (int(np.prod(grid.shape)), rollouts))
    cells = list(itertools.product(grid.centres(0), grid.centres(1)))
    out = np.zeros(seeds.shape)
    for e, (a, b) in enumerate(cells):
        for r in range(rollouts):
            g = env.oracle(dict(zip(env.axis_names, (a, b))))
            obs, _ = g.reset(seed=int(seeds[e, r]))
            done, total = False, 0.0
            while not done:
                action = policy.act(obs[None], None)[0]
                obs, reward, terminated, truncated, _ = g.step(action)
                total += reward
                done = terminated or truncated
            out[e, r] = total
    return out.mean(axis=1).reshape(grid.shape)


@pytest.mark.parametrize("env_id", ENVS)
def test_references_and_floors_equal_gymnasium_itself(env_id):
    """Every reference controller, and every do-nothing floor, returns in a few cells what
    gymnasium's own environment set up for that cell returns, episode for episode."""
    env = environment(env_id)
    # cells around the default and one far from it
    grid = Grid((2, 2), env, **{a.name: (0.5 * a.default, 3.0 * a.default) for a in env.axes})
    policies = list(references.reference_policies(env_id))
    if env_id != "CartPole-v1":  # CartPole's floor is random: its own test below
        policies.append(references.floor_policy(env_id))
    for policy in policies:
        ours = references.policy_return_grid(policy, grid, rollouts=2, seed=3)
        assert np.array_equal(ours, gymnasium_returns(policy, grid, 2, seed=3)), policy.name


def test_the_references_solve_the_default_environment():
    for env_id in ENVS:
        env = environment(env_id)
        grid = Grid((1, 1), env, **{a.name: (0.5 * a.default, 1.5 * a.default)
                                    for a in env.axes})
        for policy in references.reference_policies(env_id):
            assert references.policy_return_grid(policy, grid, rollouts=10)[0, 0] >= \
                env.solved_return, (env_id, policy.name)


def test_cartpoles_random_floor_is_random_and_reproducible():
    grid = Grid((2, 2), "CartPole-v1", gravity=(5, 15), pole_length=(0.5, 1.5))
    floor = references.floor_policy("CartPole-v1")
    a = references.policy_return_grid(floor, grid, rollouts=20, seed=0)
    assert np.array_equal(a, references.policy_return_grid(floor, grid, rollouts=20, seed=0))
    assert not np.array_equal(a, references.policy_return_grid(floor, grid, rollouts=20, seed=1))
    assert 10 < a.mean() < 40  # a random CartPole policy lasts about 22 steps


def test_policy_return_grid_refuses_what_is_not_a_policy():
    with pytest.raises(ValueError, match="references.Policy"):
        references.policy_return_grid(lambda obs, rng: obs, Grid((2, 2)))
    with pytest.raises(ValueError, match="no floor policy for LunarLander-v3"):
        references.floor_policy("LunarLander-v3")


def test_gap_closed_counts_only_what_agents_can_change():
    env = "CartPole-v1"  # span 500: a cell decides when the ceiling clears the floor by > 25
    floor = np.array([[20.0, 20.0], [0.0, 100.0]])
    ceiling = np.array([[520.0, 40.0], [400.0, 100.0]])  # cells 0,1 and 1,1 decide nothing
    deciding = calibration.deciding(floor, ceiling, env)
    assert deciding.tolist() == [[True, False], [True, False]]
    joints = np.array([[[270.0, 500.0], [400.0, 0.0]],   # half of 500, all of 400
                       [[0.0, 0.0], [0.0, 500.0]]])       # below the floor: 0, not negative
    gap = calibration.gap_closed(joints, floor, ceiling, env)
    assert np.allclose(gap, [(250 + 400) / 900, 0.0])
    assert np.isnan(calibration.gap_closed(floor, floor, floor, env))  # nothing decides
    with pytest.raises(ValueError, match="share the grid's shape"):
        calibration.gap_closed(joints, floor[:1], ceiling, env)


def brute_force(floor, refs, grid):
    """Every rectangle holding the default's cell, judged by the rule written out plainly."""
    kinds = calibration.cell_kinds(floor, refs, grid.env)
    di, dj = calibration.default_cell(grid)
    (n0, n1), best = grid.shape, None
    for i0, i1, j0, j1 in itertools.product(range(n0), range(n0), range(n1), range(n1)):
        if not (i0 <= di <= i1 and j0 <= dj <= j1):
            continue
        box = (slice(i0, i1 + 1), slice(j0, j1 + 1))
        n = (i1 - i0 + 1) * (j1 - j0 + 1)
        dead, free = kinds["dead"][box].sum(), kinds["free"][box].sum()
        ok = dead <= calibration.DEAD_MAX * n and free <= calibration.FREE_MAX * n
        live = n - (kinds["dead"][box] | kinds["free"][box]).sum()
        key = (not ok, -n, -live, i0, j0)
        if ok and (best is None or key < best[0]):
            best = (key, [i0, i1, j0, j1])
    return best[1]


def test_calibration_takes_the_largest_rectangle_the_rule_allows():
    env = environment("MountainCar-v0")  # worst -200, solved -110
    grid = calibration.search_grid(env, (6, 6))
    assert calibration.default_cell(grid) == (0, 0)  # 6 cells over 10 defaults: the first
    floor = np.full(grid.shape, -200.0)
    ref = np.full(grid.shape, -100.0)
    ref[:, 4:] = -200.0  # the last two columns: every reference at the floor (dead)
    ref[5, 3] = -200.0   # and one more cell
    floor[0, 2] = -100.0  # one cell the floor solves (free)
    record = calibration.calibrate(floor, {"pump": ref}, grid)
    assert record["rectangle"] == brute_force(floor, {"pump": ref}, grid)
    assert record["dead_share"] <= 0.1 and record["free_share"] <= 0.1
    assert record["targets_met"] and record["default_solved"]
    lo = grid.ranges["force"][0]
    i0, i1 = record["rectangle"][:2]
    assert record["ranges"]["force"] == [lo + i0 * grid.cell_size(0),
                                         lo + (i1 + 1) * grid.cell_size(0)]
    cal = calibration.calibrated_grid(record, (20, 20))
    assert cal.shape == (20, 20) and cal.ranges["gravity"] == tuple(record["ranges"]["gravity"])


def test_calibration_says_when_the_targets_are_missed():
    env = environment("Pendulum-v1")
    grid = calibration.search_grid(env, (3, 3))
    floor = np.full(grid.shape, -1000.0)
    record = calibration.calibrate(floor, {"swing_up": floor + 10.0}, grid)  # all dead
    assert not record["targets_met"] and not record["default_solved"]
    assert record["dead_share"] == 1.0


def test_equivalence_is_the_90_percent_interval_inside_the_margin():
    assert stats.equivalent((0.95, 1.08)) and not stats.equivalent((0.85, 1.0))
    assert not stats.equivalent((np.nan, 1.0)) and not stats.equivalent((1.0, np.inf))
    assert stats.equivalent((1.2, 1.3), margin=(1.1, 1.4))


def constructed(shift_control: float, noise: float = 5.0, seeds: int = 8):
    """Contestants on a 4 x 5 CartPole grid: CVT-Sig like ME-Last, a control above it."""
    rng = np.random.default_rng(0)
    base = np.linspace(50, 450, 20).reshape(4, 5)

    def joints(shift):
        return np.clip(base + shift + rng.normal(0, noise, (seeds, 4, 5)), 0, 500)
    rl = np.clip(base[None] + rng.normal(0, noise, (6, 4, 5)), 0, 500)
    return contestants.Contestants(
        "CartPole-v1", list(range(seeds)), {"ME-Last": joints(0.0), "CVT-Sig": joints(0.0)},
        rl, np.array(["PPO"] * 3 + ["A2C"] * 3),
        {"ME-Last-DR": ("ME-Last", list(range(seeds)), joints(shift_control))})


def test_a_control_that_is_better_makes_the_challenge_discriminate():
    c = constructed(shift_control=40.0)
    floor = np.zeros((4, 5))
    ceiling = c.best()
    claims = pd.concat([discrimination.claim_rows(c, s, floor, ceiling, resamples=200)
                        for s in discrimination.SCORES], ignore_index=True)
    control = claims[claims["claim"].str.startswith("positive control")]
    assert (control["verdict"] == "supported").all() and (control["ci_low"] > 1).all()
    assert discrimination.discriminates(claims) == "yes"
    first = claims[claims["claim"] == discrimination.table.CLAIMS[0].text]
    # CVT-Sig like ME-Last: "almost double" contradicted, and the two equivalent
    assert (first["verdict"] == "contradicted").all() and first["equivalent"].all()
    second = claims[claims["claim"] == discrimination.table.CLAIMS[1].text]
    assert set(second["verdict"]) <= {"equivalent", "inconclusive"}


def test_a_control_that_is_worse_reads_reversed():
    c = constructed(shift_control=-60.0)
    claims = discrimination.claim_rows(c, "gap_closed", np.zeros((4, 5)), c.best(),
                                       resamples=200)
    assert discrimination.discriminates(claims) == "reversed"
    assert discrimination.discriminates(claims.iloc[:0]) == "no control"


def test_a_control_no_better_leaves_the_challenge_blind():
    c = constructed(shift_control=0.0)
    claims = discrimination.claim_rows(c, "gap_closed", np.zeros((4, 5)), c.best(),
                                       resamples=200)
    assert discrimination.discriminates(claims) == "no"
    c.controls = {}
    claims = discrimination.claim_rows(c, "gap_closed", np.zeros((4, 5)), c.best(),
                                       resamples=200)
    assert discrimination.discriminates(claims) == "no control"


def test_controls_of_some_seeds_are_paired_with_those_seeds():
    c = constructed(shift_control=40.0)
    _, _, joints = c.controls["ME-Last-DR"]
    c.controls["ME-Last-DR"] = ("ME-Last", [1, 3, 4], joints[[1, 3, 4]])
    control, base = c.baseline("ME-Last-DR")
    assert np.array_equal(base, c.joints["ME-Last"][[1, 3, 4]])
    rows = discrimination.claim_rows(c, "paper", np.zeros((4, 5)), c.best(), resamples=200)
    assert rows.iloc[-1]["basis"] == "3 paired seeds"


@pytest.mark.parametrize("shift, reading", [(60.0, "supported"), (0.0, "inconclusive")])
def test_an_rl_pool_trained_randomised_is_a_control_against_its_method(shift, reading):
    """An RL positive control (step 09's PPO-DR, step 10's SAC-DR, ...) against RL-All's
    agents of its method only, each pool resampled over its agents: one that is more robust
    is read so; one like them is not (the test could have said either)."""
    c = constructed(shift_control=0.0)
    c.controls = {}
    rng = np.random.default_rng(3)
    ppo = c.rl_method("PPO")
    c.pools = {"PPO-DR": ("PPO", np.clip(ppo + shift + rng.normal(0, 5, ppo.shape), 0, 500))}
    claims = pd.concat([discrimination.claim_rows(c, s, np.zeros((4, 5)), c.best(),
                                                  resamples=300)
                        for s in discrimination.SCORES], ignore_index=True)
    control = claims[discrimination.is_control(claims)]
    assert control["claim"].tolist() == ["positive control: PPO-DR / RL-All's PPO "
                                         "robustness > 1"] * 2
    assert (control["verdict"] == reading).all()
    assert control["basis"].iloc[0] == "3 of 3 PPO-DR x 3 of 3 RL-All PPO agents, 300 resamples"
    assert discrimination.discriminates(claims) == ("yes" if shift else "no")
    s = discrimination.scores(c, "paper", np.zeros((4, 5)), c.best(), resamples=300)
    assert s["population"].tolist()[-1] == "PPO-DR"
    assert np.array_equal(c.best(), np.maximum(c.best(), c.pools["PPO-DR"][1].max(axis=0)))
    # at equal size: a pool of one agent against RL-All's three like it is no better
    c.pools = {"PPO-DR": ("PPO", ppo[:1])}
    one = discrimination.rl_control_claim(c, "PPO-DR", discrimination.scorer(
        "paper", None, None, "CartPole-v1"), resamples=300)
    assert one["basis"].startswith("1 of 1 PPO-DR x 1 of 3 RL-All PPO")
    assert one["verdict"] != "supported"
    c.pools = {"SAC-DR": ("SAC", ppo)}
    with pytest.raises(ValueError, match="RL-All has no SAC agents"):
        discrimination.claim_rows(c, "paper", np.zeros((4, 5)), c.best(), resamples=10)


def test_scores_give_every_population_both_scores_with_intervals():
    c = constructed(shift_control=40.0)
    s = discrimination.scores(c, "gap_closed", np.zeros((4, 5)), c.best(), resamples=200)
    assert s["population"].tolist() == ["ME-Last", "CVT-Sig", "ME-Last-DR", "RL-All"]
    assert ((s["ci_low"] <= s["estimate"] + 1e-12) & (s["estimate"] <= 1)).all()
    with pytest.raises(ValueError, match="score must be one of"):
        discrimination.scorer("median", None, None, "CartPole-v1")


def specialists(cells: int = 20, seeds: int = 6) -> list[np.ndarray]:
    """Per seed, ``cells`` agents each solving one cell of a 4 x 5 CartPole grid (500 there,
    0 elsewhere): a team needs all of them for the joint return grid."""
    rng = np.random.default_rng(1)
    out = []
    for _ in range(seeds):
        fit = np.zeros((cells, 4, 5))
        fit.reshape(cells, -1)[np.arange(cells), rng.permutation(20)[:cells]] = 500.0
        out.append(fit)
    return out


def test_claims_at_equal_team_size_see_what_whole_populations_hide():
    """A positive control for the equal-size claims: CVT-Sig's agents each solve every cell
    (one is as good as all), ME-Last's each one cell (its joint return grid needs all 20).
    Whole, the two are equal; at k = 1 CVT-Sig is 20 times ME-Last, at k = 5 four times,
    at k = 10 twice, and a team of k from a population of fewer agents is all of it."""
    from sigqd_utils.analysis import equal_standing
    me = specialists()
    cvt = [np.full((3, 4, 5), 500.0) for _ in me]
    joints = {"ME-Last": np.stack([f.max(0) for f in me]),
              "CVT-Sig": np.stack([f.max(0) for f in cvt])}
    rl = np.full((4, 4, 5), 500.0)
    c = contestants.Contestants("CartPole-v1", list(range(len(me))), joints, rl,
                                   np.array(["PPO"] * 2 + ["A2C"] * 2),
                                   return_grids={"ME-Last": me, "CVT-Sig": cvt})
    claims = discrimination.claim_rows(c, "paper", np.zeros((4, 5)), c.best(), resamples=100)
    first = claims[claims["claim"] == discrimination.table.CLAIMS[0].text].set_index("k")
    whole = first[first.index.isna()].iloc[0]
    assert whole["ours"] == pytest.approx(1.0) and whole["verdict"] == "contradicted"
    teams = first[first.index.notna()]
    assert list(teams.index) == [1, 5, 10]
    assert teams["ours"].tolist() == pytest.approx([20.0, 4.0, 2.0])
    assert (teams["verdict"] == "supported").all()
    # against RL-All, whose every agent solves every cell: on par at every k
    second = claims[claims["claim"] == discrimination.table.CLAIMS[1].text]
    assert second["ours"].tolist() == pytest.approx([1.0] * 4)
    assert (second["verdict"] == "equivalent").all()
    # one agent of three is the team of 10: the whole population
    assert np.array_equal(equal_standing.team_joints(cvt[0], cvt[0], (10,))[0], cvt[0].max(0))
    # the gap-closed score chooses its own team: the cells that decide, above the floor
    floor = np.full((4, 5), 100.0)
    values = equal_standing.cell_values("gap_closed", floor, c.best(), "CartPole-v1")(me[0])
    assert values.max() == 400.0 and values.min() == 0.0
    # CVT-Sig-fit's claims read as CVT-Sig's, of CVT-Sig-fit
    fit = equal_standing.claim_for(discrimination.table.CLAIMS[0], "CVT-Sig-fit")
    assert fit.text.startswith("CVT-Sig-fit's robustness is almost double") and \
        fit.numerator == "CVT-Sig-fit"
