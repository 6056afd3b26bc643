"""MountainCar-v0, Acrobot-v1 and Pendulum-v1 (issue 17): the engine against gymnasium, set up
as a user would (attributes assigned on ``env.unwrapped`` as Python floats), the oracle.

Each test drives gymnasium with the agent's own actions (its outputs by the project's numpy
forward pass on gymnasium's observations, the action as the environment defines it) and
compares every float64 state and the return with the engine's, over many episodes, random
and goal-seeking agents, cells across the challenge's grid, and both episode modes.
"""

import json
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

from sigqd_utils.core.rollout import Physics, rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.envs import environment
from sigqd_utils.envs.base import episode_seeds

IDS = ("MountainCar-v0", "Acrobot-v1", "Pendulum-v1")


def mlp_of(env):
    return MLP(n_inputs=env.obs_dim, n_outputs=env.n_actions)


def goal_seeking(env) -> np.ndarray:
    """An MLP that pushes with the velocity (MountainCar's ẋ, Acrobot's θ̇1, Pendulum's θ̇):
    bang-bang control that reaches MountainCar's flag and Acrobot's height."""
    mlp = mlp_of(env)
    layers = mlp.unflatten(np.zeros((1, mlp.n_params)))
    w1, _ = layers[0]
    velocity = {"MountainCar-v0": 1, "Acrobot-v1": 4, "Pendulum-v1": 2,
                "CartPole-v1": 3}[env.id]
    w1[0, velocity, 0] = 200.0
    layers[1][0][0, 0, 0] = 3.0
    w3 = layers[2][0]
    if env.n_actions == 3:
        w3[0, 0, 0], w3[0, 0, 2] = -1.0, 1.0
    else:
        w3[0, 0, 0] = 3.0
    return mlp.flatten(layers)[0]


def agents(env, n=5, seed=0) -> np.ndarray:
    """A goal-seeking agent and n - 1 random ones (n_params,) each."""
    mlp = mlp_of(env)
    rng = np.random.default_rng(seed)
    return np.vstack([goal_seeking(env)[None], rng.normal(0, 0.6, (n - 1, mlp.n_params))])


def action_of(env, y):
    """The environment's action from the MLP's outputs y: the argmax, or Pendulum's float32
    torque as SB3 unscales a squashed actor's tanh (numpy float32 arithmetic)."""
    if not env.continuous:
        return int(np.argmax(y))
    scaled = np.array([math.tanh(y[0])], dtype=np.float32)
    low, high = np.float32(-2.0), np.float32(2.0)
    return low + (0.5 * (scaled + 1.0) * (high - low))


def user_env(env, values, max_steps):
    """gymnasium's environment set up for one cell as the tests' own code does it."""
    g = gym.make(env.id, max_episode_steps=max_steps)
    u = g.unwrapped
    if env.id == "MountainCar-v0":
        u.force, u.gravity = float(values["force"]), float(values["gravity"])
    elif env.id == "Acrobot-v1":
        length, mass = float(values["link_length"]), float(values["link_mass"])
        u.LINK_LENGTH_1 = u.LINK_LENGTH_2 = length
        u.LINK_COM_POS_1 = u.LINK_COM_POS_2 = length / 2
        u.LINK_MASS_1 = u.LINK_MASS_2 = mass
    else:
        u.m, u.l = float(values["mass"]), float(values["length"])
    return g


def state_of(env, g):
    return np.array(g.unwrapped.state, dtype=np.float64)


def gym_episode(env, params, values, seed, episode, max_steps):
    """One episode in gymnasium -> (return, float64 states (T + 1, S))."""
    g = user_env(env, values, max_steps)
    obs, _ = g.reset(seed=int(seed))
    mlp = mlp_of(env)
    states, total = [state_of(env, g)], 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # stepping past termination (fixed_horizon)
        while True:
            y = mlp.forward(params[None], np.asarray(obs, dtype=np.float32)[None, None])[0, 0]
            obs, reward, terminated, truncated, _ = g.step(action_of(env, y))
            states.append(state_of(env, g))
            total += float(reward)
            if truncated or (terminated and episode == "terminate"):
                break
    g.close()
    return total, np.array(states)


def cells(env, n, seed=0):
    """n cells across the challenge's grid: the default, the corners' neighbourhoods, and
    random ones inside the ranges."""
    rng = np.random.default_rng(seed)
    axes = env.axes
    pts = [[a.default for a in axes]]
    pts += [[a.range[0] + f * (a.range[1] - a.range[0]) for a, f in zip(axes, corner)]
            for corner in ((0.02, 0.02), (0.98, 0.98), (0.02, 0.98), (0.98, 0.02))]
    pts += [[rng.uniform(*a.range) for a in axes] for _ in range(n - len(pts))]
    return {a.name: np.array([p[i] for p in pts]) for i, a in enumerate(axes)}


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("episode", ["terminate", "fixed_horizon"])
def test_the_engine_matches_gymnasium_bit_for_bit(env_id, episode):
    env = environment(env_id)
    params = agents(env)
    values = cells(env, 8)
    physics = Physics(env=env, **values)
    rollouts, max_steps = 2, env.horizon
    out = rollout(mlp_of(env), params, physics, rollouts=rollouts, seed=11, keep_paths=True,
                  episode=episode)
    seeds = episode_seeds(11, (len(physics), rollouts))
    ended = 0
    for p in range(len(params)):
        for e in range(len(physics)):
            cell = {k: v[e] for k, v in values.items()}
            for r in range(rollouts):
                total, states = gym_episode(env, params[p], cell, seeds[e, r], episode,
                                            max_steps)
                n = out.lengths[p, e, r]
                assert n == len(states) - 1, (p, e, r)
                assert np.array_equal(out.paths[p, e, r, :n + 1], states), (p, e, r)
                assert out.returns[p, e, r] == total, (p, e, r, out.returns[p, e, r], total)
                ended += n < max_steps
    if episode == "terminate" and env_id != "Pendulum-v1":
        assert ended > 0  # the goal-seeking agent reaches the goal in some cells


@pytest.mark.parametrize("env_id", IDS)
def test_the_interfaces_oracle_sets_what_the_tests_set(env_id):
    env = environment(env_id)
    values = {a.name: 0.7 * a.range[1] for a in env.axes}
    mine, theirs = user_env(env, values, env.horizon).unwrapped, env.oracle(values).unwrapped
    for name in env.attributes:
        assert getattr(mine, name) == getattr(theirs, name), name
        assert type(getattr(theirs, name)) is float  # Python floats, as a user assigns
    default = env.oracle({a.name: a.default for a in env.axes}).unwrapped
    plain = gym.make(env.id).unwrapped
    for name in env.attributes:
        assert getattr(default, name) == getattr(plain, name), name


@pytest.mark.parametrize("env_id", IDS)
def test_reset_states_are_gymnasiums(env_id):
    env = environment(env_id)
    seeds = np.concatenate([episode_seeds(3, (300,)), np.arange(50, dtype=np.uint64)])
    ours = env.initial_states(seeds)
    g = gym.make(env_id)
    for s, state in zip(seeds, ours):
        g.reset(seed=int(s))
        assert np.array_equal(np.array(g.unwrapped.state, dtype=np.float64), state)


def test_libm_pow_is_what_numpy_squares_with():
    """Why the kernels call libm's pow: numpy's float64 ``x**2`` is pow(x, 2.0), which
    differs from x * x on some inputs; the engine's ``square`` is numpy's everywhere,
    its x * x fast path included (engine.libm: it must decline every input where the
    two differ, and take most others)."""
    import numba

    from sigqd_utils.engine.libm import NEAR, is_pows_square, pow64, square

    @numba.njit
    def squares(x):
        out, fast = np.empty_like(x), np.empty(x.size, np.bool_)
        for i in range(x.size):
            out[i] = square(x[i])
            fast[i] = is_pows_square(x[i], x[i] * x[i])
        return out, fast

    @numba.njit
    def pows(x):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = pow64(x[i], 2.0)
        return out

    rng = np.random.default_rng(0)
    x = rng.normal(0, 5, 100_000)
    theirs = np.array([np.float64(v) ** 2 for v in x])
    assert np.array_equal(squares(x)[0], theirs)
    assert (theirs != x * x).sum() > 0
    # libm's pow is numpy's (above); over many more inputs: every magnitude, next to the
    # powers of two and their square roots, the edge values
    sign = rng.choice([-1.0, 1.0], 400_000)
    x = np.concatenate([rng.normal(0, 10, 2_000_000), sign * np.exp(rng.uniform(-330, 330,
                        400_000)), np.nextafter(2.0 ** (rng.integers(-40, 40, 400_000) / 2),
                        sign * np.inf), [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 1e-160,
                        1e160, 1e300]])
    ours, fast = squares(x)
    libm = pows(x)
    assert np.array_equal(ours, libm, equal_nan=True)
    with np.errstate(over="ignore"):
        differs = (libm != x * x) & np.isfinite(libm)
    assert differs.sum() > 1000 and not (differs & fast).any()
    near = (np.abs(x) >= NEAR[0]) & (np.abs(x) <= NEAR[1])
    assert fast[near].mean() > 0.96 and fast[~near & np.isfinite(x)].mean() > 0.85


def test_a_sampled_continuous_action_is_one_clear_error():
    env = environment("Pendulum-v1")
    with pytest.raises(ValueError, match="continuous"):
        rollout(mlp_of(env), agents(env, 1), Physics.default(env), rollouts=1,
                actions="sampled")


OFF_POLICY = [("DQN", "stable_baselines3", "MountainCar-v0"),
              ("QRDQN", "sb3_contrib", "Acrobot-v1"),
              ("SAC", "stable_baselines3", "Pendulum-v1"),
              ("TD3", "stable_baselines3", "Pendulum-v1"),
              ("TQC", "sb3_contrib", "Pendulum-v1")]


@pytest.mark.parametrize("name, library, env_id", OFF_POLICY)
def test_off_policy_zips_read_as_plain_weights_act_as_the_model(name, library, env_id,
                                                                tmp_path):
    """Each algorithm's zip, read without unpickling (``sb3_files.read_zip``), gives the
    engine's MLP whose action is the model's deterministic ``predict``."""
    import importlib

    from sigqd_utils.envs.pendulum import torque
    from sigqd_utils.methods.sb3_files import AgentFileError, read_zip
    cls = getattr(importlib.import_module(library), name)
    env = environment(env_id)
    model = cls("MlpPolicy", env_id, policy_kwargs=dict(net_arch=[16, 16]), learning_starts=0,
                seed=0, device="cpu", verbose=0)
    model.learn(64)
    path = tmp_path / f"{name}.zip"
    model.save(path)
    agent = read_zip(path, env.obs_dim, env.n_actions, env.continuous)
    assert agent["activation"] == "relu" and agent["hidden"] == (16, 16)
    mlp = MLP(hidden=agent["hidden"], activation=agent["activation"], n_inputs=env.obs_dim,
              n_outputs=env.n_actions)
    obs = env.probe_observations(2000)
    theirs, _ = model.predict(obs, deterministic=True)
    y = mlp.forward(agent["params"][None], obs[None])[0]
    if env.continuous:
        ours = np.array([torque(row, 1, False, np.uint64(0), 0) for row in y])
        assert np.allclose(ours, theirs[:, 0], atol=2e-5)  # float64 MLP vs torch's float32
    else:
        assert (y.argmax(-1) == theirs).mean() >= 0.995  # QR-DQN: quantile means folded
    with pytest.raises(AgentFileError, match="actions are"):
        read_zip(path, env.obs_dim, env.n_actions, not env.continuous)


@pytest.mark.parametrize("name, library, env_id", [OFF_POLICY[0], OFF_POLICY[2]])
def test_your_own_agent_on_another_environment_and_its_cells_replay_in_gymnasium(
        name, library, env_id, tmp_path, capsys):
    """``sigqd robustness MODEL.zip --env ...``: the profile file names every cell's
    gymnasium attributes and reset seeds, and replaying a cell from the file alone in
    gymnasium gives the cell's mean return."""
    import importlib

    from sigqd_utils.methods.sb3_files import read_zip
    from sigqd_utils.presentation import challenge
    env = environment(env_id)
    cls = getattr(importlib.import_module(library), name)
    model = cls("MlpPolicy", env_id, policy_kwargs=dict(net_arch=[16, 16]), learning_starts=0,
                seed=1, device="cpu", verbose=0)
    model.learn(64)
    model.save(tmp_path / "mine.zip")
    assert challenge.main([str(tmp_path / "mine.zip"), "--env", env_id, "--grid", "3x4",
                           "--rollouts", "2", "--out", str(tmp_path)]) == 0
    assert f"on {env_id}" in capsys.readouterr().out
    with np.load(tmp_path / "mine_return_grid.npz", allow_pickle=False) as z:
        saved = {k: z[k] for k in z.files}
    assert str(saved["env_id"]) == env_id and saved["return_grid"].shape == (3, 4)
    assert list(saved["attribute_names"]) == list(env.attributes)
    assert saved["attribute_values"].shape == (12, len(env.attributes))
    assert saved["reset_seeds"].shape == (12, 2)
    score = json.loads((tmp_path / "mine_score.json").read_text())["robustness_score"]
    # the score counts the returns above the worst
    assert score == pytest.approx((saved["return_grid"] - env.return_bounds[0]).sum())
    agent = read_zip(tmp_path / "mine.zip", env.obs_dim, env.n_actions, env.continuous)
    mlp = MLP(hidden=agent["hidden"], activation=agent["activation"], n_inputs=env.obs_dim,
              n_outputs=env.n_actions)
    for cell in (0, 7):  # replayed from the file alone
        g = gym.make(env_id)
        for attr, value in zip(saved["attribute_names"], saved["attribute_values"][cell]):
            setattr(g.unwrapped, str(attr), float(value))
        total = 0.0
        for seed in saved["reset_seeds"][cell]:
            obs, _ = g.reset(seed=int(seed))
            done = False
            while not done:
                y = mlp.forward(agent["params"][None],
                                np.asarray(obs, dtype=np.float32)[None, None])[0, 0]
                obs, reward, term, trunc, _ = g.step(action_of(env, y))
                total += float(reward)
                done = term or trunc
        assert saved["return_grid"].ravel()[cell] == pytest.approx(total / 2, rel=1e-12, abs=1e-9)


def test_any_gymnasium_environment_the_generic_way_gives_the_engines_return_grids():
    """The generic path (gymnasium's vector env, any registered id, two attributes) on
    environments the engine also runs: the same mean return in every cell."""
    from sigqd_utils.evaluation import generic
    from sigqd_utils.evaluation.robustness import Grid, Protocol, evaluate
    for env_id, axes, grid_axes in [
            ("MountainCar-v0", {"force": (0.0, 0.003), "gravity": (0.0, 0.0075)},
             {"force": (0.0, 0.003), "gravity": (0.0, 0.0075)}),
            # CartPole's gymnasium `length` is half the pole and leaves polemass_length:
            # the engine's pole mode "half_stale", over twice the range
            ("CartPole-v1", {"gravity": (0.0, 100.0), "length": (0.0, 5.0)},
             {"gravity": (0.0, 100.0), "pole_length": (0.0, 10.0)})]:
        env = environment(env_id)
        mlp = mlp_of(env)
        params = agents(env, 2, seed=4)[int(env_id == "CartPole-v1")]
        theirs = generic.evaluate(generic.mlp_policy(mlp, params, env_id), env_id, axes,
                                 shape=(3, 4), rollouts=3, seed=5, batch=16)
        ours = evaluate(mlp, params[None], Grid((3, 4), env, **grid_axes), rollouts=3, seed=5,
                        protocol=Protocol(pole_length_mode="half_stale", max_steps=env.horizon))
        assert np.array_equal(theirs["return_grid"], ours[0]), env_id
        assert theirs["reset_seeds"].shape == (12, 3)


def test_the_generic_way_says_what_is_wrong_in_one_line():
    from sigqd_utils.evaluation import generic
    with pytest.raises(ValueError, match="no environment"):
        generic.spaces_of("NoSuchEnv-v9")
    with pytest.raises(ValueError, match="no attribute 'gravty'"):
        generic.evaluate(lambda obs: np.zeros(len(obs), dtype=int), "CartPole-v1",
                        {"gravty": (0, 1), "length": (0.1, 1)}, shape=(2, 2), rollouts=1)
    with pytest.raises(ValueError, match="two attributes"):
        generic.evaluate(lambda obs: obs, "CartPole-v1", {"gravity": (0, 1)})


def test_the_generic_way_from_the_command_line(tmp_path, capsys):
    from sigqd_utils.presentation import challenge
    env = environment("MountainCar-v0")
    np.save(tmp_path / "car.npy", goal_seeking(env))
    assert challenge.main([str(tmp_path / "car.npy"), "--gym", "MountainCar-v0", "--axis",
                           "force=0:0.003", "--axis", "gravity=0:0.0075", "--grid", "2x3",
                           "--rollouts", "2", "--out", str(tmp_path)]) == 0
    assert "gymnasium's vector env" in capsys.readouterr().out
    with np.load(tmp_path / "car_return_grid.npz") as z:
        assert z["return_grid"].shape == (2, 3)
        assert list(z["attribute_names"]) == ["force", "gravity"]
    assert (tmp_path / "car_robustness.png").stat().st_size > 5_000
    assert challenge.main([str(tmp_path / "car.npy"), "--gym", "MountainCar-v0", "--axis",
                           "force=0:1"]) == 2
    assert "two --axis" in capsys.readouterr().err


@pytest.mark.parametrize("env_id", IDS)
def test_me_last_and_cvt_sig_run_on_every_environment(env_id, tmp_path):
    """QDConfig(env=...): the environment's MLP, descriptor bounds, horizon and worst
    objective (the annealed archive's threshold, the QD score's offset), named in the
    population's record; a run of a few generations fills both archives."""
    from sigqd_utils.core.population import Population
    from sigqd_utils.core.signature import channels, sig_dim
    from sigqd_utils.methods import cvt, qd
    env = environment(env_id)
    for kind in ("me_last", "cvt_sig"):
        config = qd.QDConfig(kind=kind, env=env_id, generations=4, checkpoint_every=2,
                             cvt_samples=2000)
        assert config.max_steps == env.horizon and config.grid_ranges == env.descriptor.ranges
        assert config.threshold_min + 1 == env.return_bounds[0] == config.qd_score_offset \
            or (env.return_bounds[0] == 0 and config.qd_score_offset == 0)
        assert config.record()["env"] == env_id
        centroids = cvt.cvt_centroids(config, progress=False) if kind == "cvt_sig" else None
        pop = qd.run(config, tmp_path, name=kind, centroids=centroids, progress=False)
        again = Population.load(tmp_path / kind)
        assert again.env == env_id and len(again) == len(pop) > 0
        dim = 2 if kind == "me_last" else sig_dim(channels("fraction", env), 3)
        assert pop.descriptors.shape == (len(pop), dim)
        assert pop.meta["qd_score"] >= 0  # the offset makes every elite add
