"""The engine against gymnasium's CartPole-v1: identical returns, bit-identical paths."""

import gymnasium as gym
import numpy as np
import pytest
from oracle import gym_episode, numpy_mlp_actions

from sigqd_utils.core.rollout import Physics, rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import cartpole

MLP_TANH = MLP()
MLP_RELU = MLP(activation="relu")


def balancer(mlp=MLP_TANH, gain=(0.05, 0.3, 3.0, 0.8)):
    """An MLP that balances the default pole: action 1 iff gain . obs > 0."""
    layers = mlp.unflatten(np.zeros((1, mlp.n_params)))
    (w1, _), (w2, _), (w3, _) = layers
    w1[0, :, 0] = gain
    w2[0, 0, 0] = 1.0
    w3[0, 0, 1], w3[0, 0, 0] = 1.0, -1.0
    return mlp.flatten(layers)


def agents(mlp, n_random, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([balancer(mlp), rng.normal(0, 1, (n_random, mlp.n_params)),
                           rng.normal(0, 0.3, (n_random, mlp.n_params))])


PHYSICS = Physics(gravity=[9.8, 0.5, 100.0, 100.0, 0.5, 30.0],
                  pole_length=[1.0, 0.1, 10.0, 0.1, 10.0, 2.5])


def assert_matches_gymnasium(mlp, params, physics, episode, rollouts=2, seed=7, max_steps=500):
    out = rollout(mlp, params, physics, rollouts=rollouts, seed=seed, keep_paths=True,
                  episode=episode, max_steps=max_steps)
    long_episodes = 0
    for p in range(params.shape[0]):
        for e in range(len(physics)):
            for r in range(rollouts):
                ret, states = gym_episode(mlp, params[p], physics.gravity[e],
                                          physics.pole_length[e], out.seeds[e, r], episode,
                                          physics.pole_length_mode, max_steps)
                t = len(states) - 1
                assert out.returns[p, e, r] == ret, (p, e, r)
                assert out.lengths[p, e, r] == t, (p, e, r)
                path = out.paths[p, e, r]
                assert np.array_equal(path[:t + 1], states), (p, e, r)  # bit for bit
                assert (path[t + 1:] == states[-1]).all()  # padded with s_T
                long_episodes += t >= min(100, max_steps)
    assert long_episodes > 0  # the comparison covered long, balancing episodes


@pytest.mark.parametrize("episode", ["terminate", "fixed_horizon"])
def test_tanh_agents_match_gymnasium(episode):
    assert_matches_gymnasium(MLP_TANH, agents(MLP_TANH, 3), PHYSICS, episode)


@pytest.mark.parametrize("episode", ["terminate", "fixed_horizon"])
def test_relu_agents_match_gymnasium(episode):
    assert_matches_gymnasium(MLP_RELU, agents(MLP_RELU, 2, seed=1), PHYSICS, episode)


@pytest.mark.parametrize("mode", cartpole.POLE_LENGTH_MODES)
@pytest.mark.parametrize("episode", ["terminate", "fixed_horizon"])
def test_every_pole_length_mode_matches_gymnasium_set_up_that_way(mode, episode):
    """length = l / 2 or l on env.unwrapped, polemass_length recomputed or left at 0.05."""
    physics = Physics(PHYSICS.gravity, PHYSICS.pole_length, pole_length_mode=mode)
    assert_matches_gymnasium(MLP_TANH, agents(MLP_TANH, 2, seed=3), physics, episode)


@pytest.mark.parametrize("max_steps", [1000, 37])
def test_max_steps_matches_a_gymnasium_time_limit_of_that_length(max_steps):
    out = rollout(MLP_TANH, balancer(), rollouts=2, max_steps=max_steps)
    assert (out.returns == max_steps).all()  # the balancer lasts to the limit
    assert_matches_gymnasium(MLP_TANH, agents(MLP_TANH, 1, seed=4), PHYSICS, "fixed_horizon",
                             max_steps=max_steps)


def test_the_modes_are_different_physics():
    params = agents(MLP_TANH, 3, seed=5)
    returns = [rollout(MLP_TANH, params, Physics(PHYSICS.gravity, PHYSICS.pole_length, m),
                       rollouts=2).returns for m in cartpole.POLE_LENGTH_MODES]
    for a in range(4):
        for b in range(a):
            assert not np.array_equal(returns[a], returns[b])


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_other_widths_match_gymnasium(activation):
    """Hidden sizes other than (16, 16) take the general kernel: just as exact."""
    mlp = MLP(hidden=(16, 8), activation=activation)
    assert_matches_gymnasium(mlp, agents(mlp, 2, seed=2), PHYSICS, "terminate")


def test_balancer_solves_default_cartpole():
    out = rollout(MLP_TANH, balancer(), rollouts=20, seed=0)
    assert (out.returns == 500).all() and (out.lengths == 500).all()


def test_fixed_horizon_rewards():
    """A falling agent: fixed_horizon steps 500 times, and gets 0 after the first fall."""
    params = np.zeros((1, MLP_TANH.n_params))  # always action 0
    term = rollout(MLP_TANH, params, rollouts=5, seed=0)
    fixed = rollout(MLP_TANH, params, rollouts=5, seed=0, episode="fixed_horizon",
                    keep_paths=True)
    assert (fixed.lengths == 500).all()
    assert (term.lengths < 500).all()
    assert (fixed.returns >= term.returns).all() and (fixed.returns < 500).all()


def test_initial_state_recipe_equals_gymnasium_reset():
    env = gym.make("CartPole-v1")
    for seed in [0, 1, 42, 2**32 + 5, 2**63 - 1]:
        obs, _ = env.reset(seed=seed)
        state = cartpole.initial_state(seed)
        assert np.array_equal(env.unwrapped.state, state)
        assert np.array_equal(obs, state.astype(np.float32))


def test_same_seed_same_rollouts():
    params = agents(MLP_TANH, 4)
    a = rollout(MLP_TANH, params, PHYSICS, rollouts=3, seed=11, keep_paths=True)
    b = rollout(MLP_TANH, params, PHYSICS, rollouts=3, seed=11, keep_paths=True)
    c = rollout(MLP_TANH, params, PHYSICS, rollouts=3, seed=12, keep_paths=True)
    assert np.array_equal(a.paths, b.paths) and np.array_equal(a.returns, b.returns)
    assert not np.array_equal(a.paths[:, :, :, 0], c.paths[:, :, :, 0])


def test_results_do_not_depend_on_batch_composition():
    params = agents(MLP_TANH, 4)
    whole = rollout(MLP_TANH, params, PHYSICS, rollouts=3, seed=5)
    alone = rollout(MLP_TANH, params[2:3], PHYSICS, rollouts=3, seed=5)
    assert np.array_equal(whole.returns[2:3], alone.returns)


def test_given_initial_states():
    params = agents(MLP_TANH, 1)
    init = np.random.default_rng(0).uniform(-0.05, 0.05, (params.shape[0], 1, 2, 4))
    out = rollout(MLP_TANH, params, rollouts=2, initial_states=init, keep_paths=True)
    assert np.array_equal(out.paths[:, :, :, 0], init)
    assert out.seeds is None


def test_fast_tanh_leaves_actions_unchanged():
    rng = np.random.default_rng(3)
    params = rng.normal(0, 1.0, (20, MLP_TANH.n_params))
    obs = rng.normal(0, 1.0, (20, 5000, 4)).astype(np.float32)
    engine = MLP_TANH.act(params, obs)
    for p in range(20):
        assert np.array_equal(engine[p], numpy_mlp_actions(MLP_TANH, params[p], obs[p]))
    h = obs[0].astype(np.float64)
    for i, (w, b) in enumerate(MLP_TANH.unflatten(params[:1])):
        h = h @ w[0] + b[0]
        h = np.tanh(h) if i < 2 else h
    assert np.allclose(MLP_TANH.forward(params[:1], obs[:1])[0], h, rtol=0, atol=1e-12)


def cephes_tanh(x):
    """fast_tanh's algorithm in numpy, operation for operation (its power of two by
    np.ldexp): the definition the agents' hidden units are held to."""
    from sigqd_utils.engine import policy as p
    with np.errstate(over="ignore"):
        small = np.abs(x) < 0.625
        z = x * x
        y = np.minimum(2.0 * np.abs(x), 40.0)
        k = np.floor(y * p._LOG2E + 0.5)
        r = (y - k * p._LN2_HI) - k * p._LN2_LO
        rr = r * r
        px = r * ((p._EXP_P[0] * rr + p._EXP_P[1]) * rr + p._EXP_P[2])
        qx = ((p._EXP_Q[0] * rr + p._EXP_Q[1]) * rr + p._EXP_Q[2]) * rr + p._EXP_Q[3]
        num = np.where(small, x * z * ((p._TANH_P[0] * z + p._TANH_P[1]) * z + p._TANH_P[2]), px)
        den = np.where(small, (((z + p._TANH_Q[0]) * z + p._TANH_Q[1]) * z + p._TANH_Q[2]),
                       qx - px)
        q = num / den
        large = 1.0 - 2.0 / ((1.0 + 2.0 * q) * np.ldexp(1.0, k.astype(np.int64)) + 1.0)
        return np.where(small, x + q, np.where(x >= 0.0, large, -large))


def test_fast_tanh_is_cephes_tanh_bit_for_bit():
    """Every hidden unit of every committed agent went through fast_tanh: its bits are
    fixed. 6.4M inputs (3.2M magnitudes, both signs): every magnitude, both sides of the
    0.625 switch and of the exp reduction's steps, the saturation near 20."""
    import numba

    from sigqd_utils.engine.policy import fast_tanh
    rng = np.random.default_rng(17)
    mags = np.concatenate([rng.normal(0, 2, 1_000_000), rng.uniform(-25, 25, 1_000_000),
                           np.exp(rng.uniform(-745, 6, 1_000_000)),
                           np.nextafter(0.625, [[0.0], [1.0]]).ravel(),
                           np.linspace(0.6, 0.65, 100_000), np.linspace(19.9, 20.1, 100_000),
                           np.log(2.0) / 2 * np.arange(1, 60) + rng.uniform(-1e-9, 1e-9, 59),
                           [0.0, 5e-324, 1.0, 40.0, 1e300, np.inf]])
    x = np.concatenate([mags, -mags])
    engine = numba.njit(lambda v: np.array([fast_tanh(e) for e in v]))(x)
    assert np.array_equal(engine.view(np.int64), cephes_tanh(x).view(np.int64))
    assert np.max(np.abs(engine - np.tanh(x))) < 4e-16


def test_flatten_roundtrip_and_size():
    assert MLP_TANH.n_params == 386
    params = np.random.default_rng(0).normal(size=(3, 386))
    assert np.array_equal(MLP_TANH.flatten(MLP_TANH.unflatten(params)), params)


@pytest.mark.parametrize("call, match", [
    (lambda: rollout(MLP_TANH, np.zeros(386)), "params"),
    (lambda: rollout(MLP_TANH, np.zeros((2, 385))), "params"),
    (lambda: rollout(MLP_TANH, np.full((1, 386), np.nan)), "NaN"),
    (lambda: rollout(MLP_TANH, np.zeros((1, 386)), episode="forever"), "episode"),
    (lambda: rollout(MLP_TANH, np.zeros((1, 386)), rollouts=0), "rollouts"),
    (lambda: rollout(MLP_TANH, np.zeros((1, 386)), seed=-1), "seed"),
    (lambda: rollout(MLP_TANH, np.zeros((1, 386)), initial_states=np.zeros((1, 1, 3, 4))),
     "initial_states"),
    (lambda: Physics(gravity=[9.8], pole_length=[0.0]), "pole_length"),
    (lambda: Physics(gravity=[-1.0], pole_length=[1.0]), "gravity"),
    (lambda: Physics(gravity=[9.8, 1.0], pole_length=[1.0]), "gravity and pole_length"),
    (lambda: MLP(activation="sigmoid"), "activation"),
    (lambda: MLP(hidden=(16, 0)), "hidden"),
    (lambda: Physics([9.8], [1.0], pole_length_mode="quarter"), "pole_length_mode must be one"),
    (lambda: rollout(MLP_TANH, np.zeros((1, 386)), actions="greedy"), "actions must be one"),
    (lambda: rollout(MLP_TANH, np.zeros((1, 386)), max_steps=0), "max_steps"),
])
def test_bad_input_raises_one_clear_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_sampled_actions_follow_the_softmax_of_the_outputs():
    """With all agents sharing one stream per episode, an agent whose two logits differ by
    d takes action 1 with probability 1 / (1 + e^-d) (here checked through the first step
    of many episodes: 4,000 starts, a 5-sigma tolerance)."""
    from sigqd_utils.engine.episode import sample, uniform
    n = 200_000
    u = np.array([uniform(np.uint64(12345), t) for t in range(n)])
    assert 0 <= u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 5 * np.sqrt(1 / 12 / n)
    for d in (-2.0, 0.0, 0.7, 3.0):
        logits = np.array([0.0, d])
        ones = np.mean([sample(logits, 2, int(d > 0), x) for x in u[:20_000]])
        p = 1 / (1 + np.exp(-d))
        assert abs(ones - p) < 5 * np.sqrt(p * (1 - p) / 20_000), (d, ones, p)


def test_sampled_rollouts_are_seeded_per_episode():
    params = agents(MLP_TANH, 3, seed=6)
    a = rollout(MLP_TANH, params, PHYSICS, rollouts=3, seed=2, actions="sampled")
    b = rollout(MLP_TANH, params, PHYSICS, rollouts=3, seed=2, actions="sampled")
    alone = rollout(MLP_TANH, params[1:2], PHYSICS, rollouts=3, seed=2, actions="sampled")
    det = rollout(MLP_TANH, params, PHYSICS, rollouts=3, seed=2)
    assert np.array_equal(a.returns, b.returns)  # same seed, same episodes
    assert np.array_equal(a.returns[1:2], alone.returns)  # independent of the batch
    assert not np.array_equal(a.returns, det.returns)


def test_kernel_cache_is_keyed_by_every_kernel_source(tmp_path):
    """numba checks only a kernel's own file: an edit of a module it inlines (policy.py
    into every environment's kernel) must move the cache to a new folder."""
    import shutil
    from pathlib import Path

    import numba

    from sigqd_utils import engine
    assert Path(numba.config.CACHE_DIR).name == f"sigqd-{engine.kernel_source_hash()}"
    copy = tmp_path / "sigqd_utils"
    for sub in engine.KERNEL_PACKAGES:
        shutil.copytree(engine.PACKAGE / sub, copy / sub)
    assert engine.kernel_source_hash(copy) == engine.kernel_source_hash()
    policy = copy / "engine" / "policy.py"
    policy.write_text(policy.read_text() + "\n# edited\n")
    assert engine.kernel_source_hash(copy) != engine.kernel_source_hash()
