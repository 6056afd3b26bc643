"""RL-All: export of SB3 actors, smoke-sized training, the executors, bad input."""

import numpy as np
import pytest

from sigqd_utils.core.population import Population
from sigqd_utils.methods import baselines, rl_files
from sigqd_utils.methods.baselines import TrainConfig
from sigqd_utils.plumbing import parallel

TINY = TrainConfig(timestep_cap=300, chunk_timesteps=300, solve_episodes=100)


@pytest.mark.parametrize("method", baselines.methods_of("CartPole-v1"))
def test_exported_actor_acts_as_predict(method):
    import torch
    model = baselines.make_model(method, seed=3)
    if method == "ARS":  # ARS starts from zero weights: give it some
        n = len(model.policy.parameters_to_vector())
        model.policy.load_from_vector(np.random.default_rng(0).normal(0, 1, n))
    params, activation = baselines.export_actor(model)
    assert params.shape == (386,) and activation == baselines.ACTIVATION[method]
    assert baselines.export_agreement(model, method, params, activation) == 1.0
    # the layout: first layer W (in, out) row-major, then its bias
    first = [m for m in model.policy.modules() if isinstance(m, torch.nn.Linear)]
    if method != "ARS":
        first = list(model.policy.mlp_extractor.policy_net)
    w = first[0].weight.detach().double().numpy()
    assert np.array_equal(params[:64].reshape(4, 16), w.T)


@pytest.mark.parametrize("env_id, method", [(env, m) for env, pool in baselines.POOLS.items()
                                             if env != "CartPole-v1" for m in pool])
def test_other_pools_export_as_predict(env_id, method):
    """Every other environment's pool (zoo hyperparameters, 16x16 networks): the exported
    actor (through the model's zip, read as any agent file) acts as the model's
    deterministic predict, and a few timesteps train and record."""
    from sigqd_utils.envs import environment
    env = environment(env_id)
    model = baselines.make_model(method, seed=3, env=env_id)
    params, activation = baselines.export_actor(model, env_id)
    mlp_size = (env.obs_dim * 16 + 16) + (16 * 16 + 16) + (16 * env.n_actions + env.n_actions)
    assert params.shape == (mlp_size,) and activation == baselines.ACTIVATION[method]
    assert baselines.export_agreement(model, method, params, activation, n=2000,
                                      env=env_id) == 1.0
    rec = baselines.train_agent(method, 0, TrainConfig(timestep_cap=200, chunk_timesteps=200,
                                                       solve_episodes=5), env_id)
    assert rec["timesteps"] >= 200 and rec["params"].shape == (mlp_size,)


def test_chunks_decay_exploration_over_the_cap():
    """DQN's exploration decays over ``exploration_fraction`` of the cap, as in the zoo's
    single ``learn``, not of each chunk: after a first chunk of 1,000 of 10,000 steps
    the rate is the schedule's at about 10% progress (halfway down MountainCar's 0.2), and
    the chunks of a cap give the weights of one ``learn`` of it."""
    model = baselines.make_model("DQN", 4, "MountainCar-v0")
    baselines.learn_chunk(model, 1000, 10_000)
    progress = 1 - model.num_timesteps / 10_000  # 1,008 steps: whole rollouts of 16
    assert model.exploration_rate == model.exploration_schedule(progress) > 0.5
    chunked = baselines.make_model("DQN", 4, "MountainCar-v0")
    for _ in range(3):  # whole rollouts of 16 steps, past the 1,000 random ones
        baselines.learn_chunk(chunked, 512, 1536)
    single = baselines.make_model("DQN", 4, "MountainCar-v0")  # seeds numpy's global RNG
    single.learn(total_timesteps=1536)
    assert np.array_equal(baselines.export_actor(chunked, "MountainCar-v0")[0],
                          baselines.export_actor(single, "MountainCar-v0")[0])


def test_agents_train_on_one_torch_thread_after_the_solve_checks():
    """numba's OpenMP layer, first launched by a solve check, resets OpenMP's thread count,
    which torch reads: ``train_agent`` sets one torch thread before every chunk (a fresh
    process, as a pool's worker is; after two chunks, torch's count is still one)."""
    import subprocess
    import sys

    import numba
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one numba thread: nothing resets torch's count")
    code = ("import torch; from sigqd_utils.methods import baselines as b; "
            "b.train_agent('PPO', 0, b.TrainConfig(timestep_cap=4096, chunk_timesteps=2048, "
            "solve_episodes=2)); print(torch.get_num_threads())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.split()[-1] == "1"


def test_wider_networks_train_export_and_are_recorded():
    """``TrainConfig.hidden``: the SB3 networks, the exported actor and the population have
    those widths; the metadata records them only when they are not the paper's 16x16."""
    cfg = TrainConfig(timestep_cap=200, chunk_timesteps=200, solve_episodes=2, hidden=(8, 4))
    pop, _ = baselines.train_population(1, cfg, methods=("DQN",), require_solved=False,
                                        progress=False, env="MountainCar-v0")
    assert pop.hidden == (8, 4) and pop.params.shape == (1, (2 * 8 + 8) + (8 * 4 + 4) + (4 * 3 + 3))
    assert pop.meta["parameters"]["hidden"] == [8, 4]
    mlp = pop.mlp(pop.activation[0])
    assert mlp.forward(pop.params, np.zeros((1, 5, 2), np.float32)).shape == (1, 5, 3)
    assert "hidden" not in baselines.parameters(1, TINY)


def test_smoke_training_record_and_zip(tmp_path):
    rec = baselines.train_agent("A2C", 0, TINY)
    assert rec["solved"] is False and rec["timesteps"] >= 300 and rec["chunks"] == 1
    assert rec["params"].shape == (386,) and rec["activation"] == "tanh"
    zip_path = tmp_path / "a2c.zip"
    zip_path.write_bytes(rec["model_zip"])
    model = baselines.algorithm("A2C").load(zip_path, device="cpu")
    assert np.array_equal(baselines.export_actor(model)[0], rec["params"])


def test_population_keeps_first_seeds_without_require_solved(tmp_path):
    pop, records = baselines.train_population(1, TINY, methods=("TRPO", "ARS"), seed=4,
                                              require_solved=False, progress=False)
    assert pop.labels.tolist() == ["TRPO", "ARS"]
    assert pop.activation.tolist() == ["tanh", "relu"]
    assert pop.descriptors.shape == (2, 0)
    assert pop.meta["failed_seeds"] == {"TRPO": [4], "ARS": [4]}
    rl_files.save(pop, records, tmp_path)
    agents = rl_files.load_agents(tmp_path / "rl_all_agents.csv")
    assert agents["kept"].all() and (~agents["solved"]).all()
    assert sorted(p.name for p in (tmp_path / "rl_all_models").iterdir()) == [
        "ARS_seed4.zip", "TRPO_seed4.zip"]
    assert rl_files.summary(agents).loc["ARS", "failed_seeds"] == "4"
    # timings live in the run record, apart from the results
    assert "seconds" not in (tmp_path / "rl_all_agents.csv").read_text()
    assert "seconds" not in (tmp_path / "rl_all.json").read_text()
    timings = rl_files.timings(tmp_path)
    assert timings["method"].tolist() == ["TRPO", "ARS"] and (timings["train_seconds"] > 0).all()
    assert rl_files.timings(tmp_path / "elsewhere") is None


def test_solved_needs_the_mean_and_the_share_of_episodes():
    """The solve test: the mean return reaches the threshold and, with ``solve_share``, at
    least that share of the episodes each reach it (Acrobot solves at -100)."""
    returns = np.array([-60.0, -70.0, -80.0, -150.0])  # mean -90: 3 of 4 episodes solved
    assert TrainConfig().solves(returns, "Acrobot-v1")
    assert TrainConfig(solve_share=0.75).solves(returns, "Acrobot-v1")
    assert not TrainConfig(solve_share=0.8).solves(returns, "Acrobot-v1")
    assert not TrainConfig(solve_share=0.5).solves(returns - 20, "Acrobot-v1")  # mean -110
    # the share is recorded only when set, so older pools keep their parameters
    assert "solve_share" not in baselines.parameters(1, TrainConfig())
    assert baselines.parameters(1, TrainConfig(solve_share=0.5))["solve_share"] == 0.5


def test_an_interrupted_pool_resumes_at_the_agents_still_to_train(tmp_path, monkeypatch):
    """Each finished agent is kept (no pickles) and read back instead of trained again when
    the settings match; other settings train anew; the pool is the same either way."""
    cfg = TrainConfig(timestep_cap=256, chunk_timesteps=256, solve_episodes=5)
    first, records = baselines.train_population(2, cfg, methods=("PPO",), require_solved=False,
                                                progress=False, finished=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["PPO_seed0.npz", "PPO_seed1.npz"]
    (tmp_path / "PPO_seed1.npz").unlink()  # as if stopped while training seed 1
    trained = []
    real = baselines.train_agent
    monkeypatch.setattr(baselines, "train_agent",
                        lambda *a, **k: trained.append(a[:2]) or real(*a, **k))
    again, _ = baselines.train_population(2, cfg, methods=("PPO",), require_solved=False,
                                          progress=False, finished=tmp_path)
    assert trained == [("PPO", 1)]  # seed 0 read back
    assert np.array_equal(again.params, first.params)
    assert again.meta["agents"] == first.meta["agents"]
    assert records[0]["cpu"] == baselines.machine_kind()
    other = TrainConfig(timestep_cap=256, chunk_timesteps=256, solve_episodes=6)
    assert rl_files.load_finished(tmp_path, "PPO", 0, other) is None
    assert rl_files.load_finished(tmp_path, "PPO", 0, cfg, "Acrobot-v1") is None
    assert rl_files.load_finished(tmp_path, "PPO", 0, cfg)["timesteps"] == records[0]["timesteps"]


def test_a_resumed_replacement_is_kept_on_an_executor(tmp_path, monkeypatch):
    """On an executor, an unsolved seed's replacement that is read back (not trained)
    joins the pool as a trained one would."""
    from concurrent.futures import ThreadPoolExecutor
    cfg = TrainConfig(timestep_cap=256, chunk_timesteps=256, solve_episodes=5)

    def fake(method, seed, config, env):
        return dict(method=method, seed=seed, solved=seed > 0, timesteps=256, chunks=1,
                    cpu="test", train_seconds=0.0, check_seconds=0.0, check_return=0.0,
                    validation_solved=0.0, params=np.full(386, float(seed)),
                    activation="tanh", model_zip=b"zip")
    rl_files.keep_finished(tmp_path, fake("PPO", 1, cfg, None), cfg)
    monkeypatch.setattr(baselines, "train_agent", fake)
    with ThreadPoolExecutor(1) as pool:
        pop, records = baselines.train_population(1, cfg, methods=("PPO",), executor=pool,
                                                  progress=False, finished=tmp_path)
    assert [r["seed"] for r in records] == [0, 1] and pop.meta["seeds"] == {"PPO": [1]}
    assert np.array_equal(pop.params, np.ones((1, 386)))


def test_unsolved_seeds_are_replaced_then_a_clear_error():
    with pytest.raises(ValueError, match="ARS: only 0 of 2 seeds solved.*raise timestep_cap"):
        baselines.train_population(1, TINY, methods=("ARS",), max_seeds=2, progress=False)


@pytest.mark.parametrize("call, match", [
    (lambda: baselines.train_agent("DQN", 0, TINY), "method on CartPole-v1 must be one of"),
    (lambda: TrainConfig(timestep_cap=0), "timestep_cap must be an integer >= 1"),
    (lambda: TrainConfig(chunk_timesteps=-5), "chunk_timesteps"),
    (lambda: TrainConfig(hidden=(16, 0)), "hidden must be integers >= 1"),
    (lambda: TrainConfig(solve_share=1.5), r"solve_share must be a number in \[0, 1\]"),
    (lambda: baselines.train_population(0, TINY), "agents_per_method"),
    (lambda: baselines.train_population(1, TINY, methods=("PPO", "SAC")), "method on CartPole-v1"),
    (lambda: baselines.train_population(2, TINY, max_seeds=1), "max_seeds"),
    (lambda: parallel.scheduler_address("localhost:8786"), "tcp://HOST:8786"),
])
def test_bad_input_gives_one_clear_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_dask_cluster_and_local_processes_give_identical_weights():
    from distributed import LocalCluster
    jobs = [("PPO", 1), ("ARS", 2)]
    cfg = TrainConfig(timestep_cap=2048, chunk_timesteps=2048)
    with parallel.executor(workers=2) as pool:
        local = parallel.run_jobs(pool, baselines.train_agent, [(*j, cfg) for j in jobs])
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        with parallel.executor(scheduler=cluster.scheduler_address) as pool:
            dask = parallel.run_jobs(pool, baselines.train_agent, [(*j, cfg) for j in jobs])
    for a, b in zip(local, dask):
        assert (a["method"], a["seed"], a["timesteps"]) == (b["method"], b["seed"], b["timesteps"])
        assert np.array_equal(a["params"], b["params"])
    assert not np.array_equal(local[0]["params"][:10], np.zeros(10))


def test_unreachable_scheduler_is_one_clear_error():
    with pytest.raises(ValueError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:1"):
        with parallel.executor("tcp://127.0.0.1:1"):
            pass


def test_reuse_copies_rl_all_and_records_its_source(tmp_path):
    src, dst = tmp_path / "a", tmp_path / "b"
    pop = Population(params=np.ones((2, 386)), activation=["tanh", "relu"],
                     labels=["PPO", "ARS"], objective=[500, 500], descriptors=np.zeros((2, 0)),
                     meta={"seed": 0})
    pop.save(src / "rl_all")
    (src / "rl_all_models").mkdir()
    (src / "rl_all_models" / "PPO_seed0.zip").write_bytes(b"zip")
    (src / "rl_all_agents.csv").write_text("method,seed\nPPO,0\n")
    copied = rl_files.copy_from(src, dst)
    again = Population.load(dst / "rl_all")
    assert np.array_equal(again.params, pop.params) and again.labels.tolist() == ["PPO", "ARS"]
    assert again.meta["copied_hash"] == copied.meta["copied_hash"] and "copied_from" in again.meta
    assert (dst / "rl_all_models" / "PPO_seed0.zip").read_bytes() == b"zip"
    assert (dst / "rl_all_agents.csv").read_text() == "method,seed\nPPO,0\n"


@pytest.mark.parametrize("method", ["PPO", "A2C", "TRPO"])
def test_sampled_actions_have_sb3s_predict_frequencies(method):
    """On fixed observations, the engine's sampled actions (softmax of the exported actor's
    logits, its own seeded stream) are taken as often as SB3's
    ``predict(deterministic=False)`` takes them: 20,000 draws each, 5-sigma tolerance."""
    import torch

    from sigqd_utils.engine.episode import sample, uniform
    from sigqd_utils.engine.policy import MLP
    model = baselines.make_model(method, seed=5)
    with torch.no_grad():  # spread the logits so that both actions are likely, unequally
        model.policy.action_net.weight.mul_(100.0)
    params, activation = baselines.export_actor(model)
    obs = np.array([[0.01, 0.2, -0.03, 0.1], [-0.5, -1.0, 0.1, 0.8], [1.0, 0.5, 0.15, -1.2]],
                   dtype=np.float32)
    n = 20_000
    logits = MLP(activation=activation).forward(params[None], obs[None])[0]
    u = np.array([uniform(np.uint64(99), t) for t in range(n)])
    spread = []
    for o, z in zip(obs, logits):
        theirs = model.predict(np.repeat(o[None], n, axis=0), deterministic=False)[0].mean()
        ours = np.mean([sample(z, 2, int(z[1] > z[0]), x) for x in u])
        p = 1 / (1 + np.exp(z[0] - z[1]))
        probs = model.policy.get_distribution(torch.as_tensor(o[None])).distribution.probs
        assert abs(float(probs[0, 1]) - p) < 1e-6  # the exported logits are SB3's
        assert abs(ours - theirs) < 5 * np.sqrt(2 * p * (1 - p) / n) + 1e-9, (ours, theirs, p)
        spread.append(p)
    assert max(spread) - min(spread) > 0.2  # the observations test different probabilities
