"""The environment interface (envs.base.Environment) on CartPole-v1: its oracle is gymnasium
set up as the tests' own oracle sets it up, the engine matches it, and bad cells and options
get one clear error each."""

import numpy as np
import pytest
from oracle import gym_episode, numpy_mlp_actions

from sigqd_utils import Grid, Physics, environment, rollout
from sigqd_utils.analysis.study import StudySettings
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import ENVIRONMENTS, cartpole
from sigqd_utils.evaluation.robustness import challenge_grid

ENV = environment("CartPole-v1")
CELLS = [(9.8, 1.0), (0.5, 0.1), (100.0, 10.0), (30.0, 2.5)]


@pytest.mark.parametrize("mode", cartpole.POLE_LENGTH_MODES)
def test_the_oracle_sets_what_a_user_would(mode):
    for g, length in CELLS:
        env = ENV.oracle(dict(gravity=g, pole_length=length), pole_length_mode=mode)
        cp = env.unwrapped
        half = 0.5 * length if mode.startswith("half") else length
        assert cp.gravity == g and cp.length == half
        assert cp.polemass_length == (0.05 if mode.endswith("_stale") else cp.masspole * half)
        assert env.spec.max_episode_steps == ENV.horizon
        env.close()


def test_the_engine_matches_an_episode_in_the_oracle():
    mlp = MLP()
    params = np.random.default_rng(3).normal(0, 0.5, (4, mlp.n_params))
    g, length = 30.0, 2.5
    out = rollout(mlp, params, Physics(gravity=[g], pole_length=[length]), rollouts=2, seed=5,
                  keep_paths=True)
    for p in range(4):
        for r in range(2):
            env = ENV.oracle(dict(gravity=g, pole_length=length))
            obs, _ = env.reset(seed=int(out.seeds[0, r]))
            states, total, done = [env.unwrapped.state.copy()], 0.0, False
            while not done:
                action = int(numpy_mlp_actions(mlp, params[p], obs[None])[0])
                obs, reward, terminated, truncated, _ = env.step(action)
                states.append(env.unwrapped.state.copy())
                total += reward
                done = terminated or truncated
            t = len(states) - 1
            assert out.returns[p, 0, r] == total and out.lengths[p, 0, r] == t
            assert np.array_equal(out.paths[p, 0, r, :t + 1], np.array(states))
            # and the tests' own oracle, set up independently, agrees
            ret, ref = gym_episode(mlp, params[p], g, length, out.seeds[0, r])
            assert ret == total and np.array_equal(ref, np.array(states))


def test_the_interface_describes_cartpole():
    assert ENVIRONMENTS["CartPole-v1"] is ENV and set(ENVIRONMENTS) == {
        "CartPole-v1", "MountainCar-v0", "Acrobot-v1", "Pendulum-v1"}
    assert (ENV.obs_dim, ENV.n_actions, ENV.state_dim, ENV.horizon) == (4, 2, 4, 500)
    assert ENV.return_bounds == (0.0, 500.0) and ENV.solved_return == 500.0
    assert ENV.axis_names == ("gravity", "pole_length") and ENV.dt == 0.02
    assert ENV.descriptor.indices == (0, 2)
    seeds = np.array([0, 7, 123], dtype=np.uint64)
    for s, state in zip(seeds, ENV.initial_states(seeds)):
        env = ENV.oracle(dict(gravity=9.8, pole_length=1.0))
        env.reset(seed=int(s))
        assert np.array_equal(env.unwrapped.state, state)
    cart, pole = ENV.sketch(np.array([0.5, 0, 0.1, 0]), dict(gravity=9.8, pole_length=2.0))
    assert np.isclose(np.hypot(pole[0][1] - pole[0][0], pole[1][1] - pole[1][0]), 2.0)


def test_physics_and_grid_take_the_axes_by_name():
    ph = Physics(gravity=[1.0, 2.0], pole_length=[0.5, 3.0], pole_length_mode="full")
    assert len(ph) == 2 and ph.pole_length_mode == "full"
    assert np.array_equal(ph.cells(), [[1.0, 0.5, 0.05], [2.0, 3.0, 0.30000000000000004]])
    assert np.array_equal(Physics([1.0], [0.5]).cells(), [[1.0, 0.25, 0.025]])
    grid = Grid(gravity=(0, 40), shape=(2, 4))
    assert grid.pole_length == (0.0, 10.0) and np.array_equal(grid.gravity_centres, [10, 30])
    assert Grid.from_arrays(grid.arrays()) == grid


@pytest.mark.parametrize("make, message", [
    (lambda: Physics(gravity=[1.0]), "need exactly the axes gravity and pole_length"),
    (lambda: Physics(gravity=[1.0], pole_length=[1.0], mass=[1.0]), "no option 'mass'"),
    (lambda: Physics([1.0], [1.0], "half", "x"), "at most 3 values"),
    (lambda: Physics([1.0], [1.0], gravity=[2.0]), "got gravity twice"),
    (lambda: Grid(mass=(0, 1)), "has the axes gravity and pole_length, not 'mass'"),
    (lambda: environment("Pong-v5"), "unknown environment 'Pong-v5'; one of CartPole-v1"),
    (lambda: rollout(MLP(hidden=(4,), n_inputs=3), np.zeros((1, MLP(hidden=(4,), n_inputs=3)
                                                             .n_params))),
     "CartPole-v1 needs an MLP 4 -> ... -> 2"),
    (lambda: challenge_grid(env="Acrobot-v1", gravity_range=[0, 50]),
     r"gravity_range set CartPole's axes; Acrobot-v1's grid has its own axes and ranges "
     r"\(link_length, link_mass"),
    (lambda: StudySettings(env="Pendulum-v1", pole_length_range=(1, 2)),
     "pole_length_range set CartPole's axes; Pendulum-v1's grid"),
])
def test_bad_cells_and_options_are_one_clear_error(make, message):
    with pytest.raises(ValueError, match=message):
        make()
