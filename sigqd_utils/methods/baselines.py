"""RL-All: a pool of stable-baselines3 / sb3-contrib agents per environment (``POOLS``).

CartPole-v1 (the paper's): PPO, A2C, TRPO and ARS with the libraries' default
hyperparameters. Acrobot-v1 and MountainCar-v0: DQN and QR-DQN; Pendulum-v1: SAC, TD3
and TQC; each with rl-baselines3-zoo's hyperparameters for that environment
(``hyperparams/<algo>.yml``). Every network is ``net_arch=[16, 16]``, the agents'
MLP. Agents train in chunks; after every chunk the deterministic actor is exported
to the project's flat layout and checked with the engine on ``solve_episodes`` fresh
episodes: it *solves* when their mean return reaches the environment's
``solved_return`` and at least ``solve_share`` of them each reach it (CartPole: every
one returns 500, as 500 is its best). Training stops when it solves or reaches
``timestep_cap``; a seed that reaches the cap is recorded as unsolved and the next seed
is trained, until ``agents_per_method`` agents of each method solve. Each finished
agent is kept in the run records (``runs/rl_all_agents/``, ``rl_files``) as soon as it
returns, so an interrupted training resumes at the agents still to train.
"""

from __future__ import annotations

import io
import shutil
import time
from concurrent.futures import FIRST_COMPLETED, Executor, wait
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sigqd_utils.core.population import Population
from sigqd_utils.core.rollout import Physics, rollout
from sigqd_utils.engine.policy import HIDDEN, MLP, squashed
from sigqd_utils.envs import environment, randomised
from sigqd_utils.methods import rl_files, sb3_files
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.checks import check_choice, check_counts, check_int, check_ranges
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.provenance import machine_kind, plain, versions

# rl-baselines3-zoo's hyperparameters (hyperparams/dqn.yml, qrdqn.yml, sac.yml, td3.yml,
# tqc.yml) for each environment, less their networks (16x16 here, the agents' MLP)
_ZOO_ACROBOT = dict(learning_rate=6.3e-4, batch_size=128, buffer_size=50_000,
                    learning_starts=0, gamma=0.99, target_update_interval=250, train_freq=4,
                    gradient_steps=-1, exploration_final_eps=0.1)
_ZOO_MOUNTAIN_CAR = dict(learning_rate=4e-3, batch_size=128, buffer_size=10_000,
                         learning_starts=1000, gamma=0.98, target_update_interval=600,
                         train_freq=16, gradient_steps=8, exploration_fraction=0.2,
                         exploration_final_eps=0.07)
# environment -> method -> keyword arguments of the library's class (besides the policy)
POOLS = {
    "CartPole-v1": {"PPO": {}, "A2C": {}, "TRPO": {}, "ARS": {}},
    "Acrobot-v1": {"DQN": dict(_ZOO_ACROBOT, exploration_fraction=0.12),
                   "QR-DQN": dict(_ZOO_ACROBOT, exploration_fraction=0.025,
                                  policy_kwargs=dict(n_quantiles=25))},
    "MountainCar-v0": {"DQN": _ZOO_MOUNTAIN_CAR,
                       "QR-DQN": dict(_ZOO_MOUNTAIN_CAR, policy_kwargs=dict(n_quantiles=25))},
    "Pendulum-v1": {"SAC": dict(learning_rate=1e-3),
                    "TD3": dict(learning_rate=1e-3, gamma=0.98, buffer_size=200_000,
                                learning_starts=10_000, gradient_steps=1, train_freq=1,
                                action_noise=0.1),  # N(0, 0.1) on the action
                    "TQC": dict(learning_rate=1e-3)},
}
METHODS = tuple(dict.fromkeys(m for pool in POOLS.values() for m in pool))  # every one
SAMPLING = ("PPO", "A2C", "TRPO")  # stochastic actors: predict() samples; ARS's acts greedily
ACTIVATION = sb3_files.DEFAULT_ACTIVATION  # tanh for PPO, A2C, TRPO; relu for the others
ENV = environment()  # CartPole-v1, the default
ENV_ID = ENV.id
VALIDATION_EPISODES = 1000  # a last, larger check of every trained agent


def methods_of(env=None) -> tuple[str, ...]:
    """The RL pool's methods on ``env`` (a gymnasium id; None: CartPole-v1)."""
    return tuple(POOLS[environment(env).id])


def check_method(method: str, env=None) -> str:
    return check_choice(f"method on {environment(env).id}", method, methods_of(env))


@dataclass(frozen=True)
class TrainConfig:
    """How one agent is trained: timesteps per chunk, the cap, the solve check, the
    hidden widths of its networks (the paper's 16x16 unless a pool needs wider ones) and,
    for domain randomisation, one (low, high) range per challenge axis from which every
    training episode draws its physics (``envs.randomised``; empty: the default physics)."""

    timestep_cap: int = 500_000
    chunk_timesteps: int = 10_000
    solve_episodes: int = 100
    hidden: tuple[int, ...] = HIDDEN
    solve_share: float = 0.0  # and at least this share of the episodes each solved
    randomise: tuple = ()

    def __post_init__(self):
        for name in ("timestep_cap", "chunk_timesteps", "solve_episodes"):
            check_int(name, getattr(self, name))
        object.__setattr__(self, "hidden", tuple(check_counts("hidden", self.hidden)))
        if self.randomise:
            object.__setattr__(self, "randomise", check_ranges(
                "randomise", tuple(tuple(r) for r in self.randomise), len(self.randomise)))
        share = self.solve_share
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0 <= share <= 1:
            raise ValueError(f"solve_share must be a number in [0, 1], got {share!r}")
        object.__setattr__(self, "solve_share", float(share))

    def solves(self, returns: np.ndarray, env) -> bool:
        """Whether the check's ``returns`` (episodes,) solve ``env``: their mean reaches its
        ``solved_return`` and at least ``solve_share`` of them each reach it."""
        returns, solved = np.asarray(returns), environment(env).solved_return
        return bool(returns.mean() >= solved and (returns >= solved).mean() >= self.solve_share)


def make_model(method: str, seed: int, env=None, hidden=HIDDEN, randomise=()):
    """A fresh SB3 / sb3-contrib model of ``POOLS``: networks of ``hidden`` widths (the
    paper's 16x16), CPU, silent; with ``randomise`` (one (low, high) per axis) on physics
    drawn anew at every reset (``envs.randomised.RandomisedPhysics``, seeded by ``seed``)."""
    env = environment(env)
    if len(randomise) not in (0, len(env.axes)):
        raise ValueError(f"randomise needs one (low, high) range per axis of {env.id} "
                         f"({', '.join(env.axis_names)}), got {len(randomise)}")
    trains_on = randomised.make_env(env.id, randomise, seed) if randomise else env.id
    kwargs = dict(POOLS[env.id][check_method(method, env)])
    policy_kwargs = dict(kwargs.pop("policy_kwargs", {}), net_arch=list(hidden))
    if "action_noise" in kwargs:
        from stable_baselines3.common.noise import NormalActionNoise
        sigma = kwargs.pop("action_noise")
        kwargs["action_noise"] = NormalActionNoise(np.zeros(env.n_actions),
                                                   sigma * np.ones(env.n_actions))
    return algorithm(method)("MlpPolicy", trains_on, seed=int(seed), device="cpu", verbose=0,
                             policy_kwargs=policy_kwargs, **kwargs)


def export_actor(model, env=None) -> tuple[np.ndarray, str]:
    """The deterministic actor of a live SB3 / sb3-contrib ``model`` as (params (n_params,)
    float64, activation): the model saved to memory and read as any agent file is
    (``sb3_files.read_zip``, which knows every method's layout), so a live model and its
    zip give the same agent. A policy that is not such an MLP gets one ValueError saying
    what it is."""
    env = environment(env)
    buf = io.BytesIO()
    model.save(buf)
    agent = sb3_files.read_zip(buf.getvalue(), env.obs_dim, env.n_actions, env.continuous)
    return agent["params"], agent["activation"]


def algorithm(method: str):
    """The SB3 / sb3-contrib class of ``method``."""
    check_choice("method", method, METHODS)
    if method in ("PPO", "A2C", "DQN", "SAC", "TD3"):
        import stable_baselines3 as lib
    else:
        import sb3_contrib as lib
    return getattr(lib, method.replace("-", ""))


def random_observations(n: int, seed: int = 0, env=None) -> np.ndarray:
    """(n, obs_dim) float32 observations spread over and beyond the environment's bounds."""
    return environment(env).probe_observations(n, seed)


def export_agreement(model, method: str, params, activation: str, n: int = 10_000,
                     seed: int = 0, env=None, hidden=HIDDEN) -> float:
    """Fraction of ``n`` random observations on which the exported MLP's action equals
    ``model.predict(obs, deterministic=True)`` (discrete: the same action; continuous:
    within 1e-5 of its torque, as torch computes in float32 and the engine in float64);
    ``model`` may be a saved zip's path (our own files: SB3's ``load`` unpickles)."""
    env = environment(env)
    if not hasattr(model, "predict"):
        model = algorithm(method).load(model, device="cpu")
    obs = random_observations(n, seed, env)
    theirs, _ = model.predict(obs, deterministic=True)
    mlp = agent_mlp(activation, env, hidden)
    if env.continuous:
        space = model.action_space
        y = mlp.forward(np.asarray(params)[None], obs[None])[0]
        ours = squashed(y, space.low, space.high)
        return float((np.abs(ours - np.asarray(theirs).reshape(ours.shape)) <= 1e-5).mean())
    ours = mlp.act(np.asarray(params)[None], obs[None])[0]
    return float((ours == theirs).mean())


def agent_mlp(activation: str, env=None, hidden=HIDDEN) -> MLP:
    """The pool's agents' MLP on ``env``: its observation -> hidden (16 -> 16) -> its
    actions."""
    env = environment(env)
    return MLP(hidden=hidden, activation=activation, n_inputs=env.obs_dim,
               n_outputs=env.n_actions)


def solve_check(params, activation: str, episodes: int, seed: int, env=None,
                hidden=HIDDEN) -> np.ndarray:
    """Returns (episodes,) of the agent on the environment (default CartPole-v1) from
    ``episodes`` seeded starts."""
    env = environment(env)
    mlp = agent_mlp(activation, env, hidden)
    return rollout(mlp, np.asarray(params)[None], Physics.default(env), rollouts=episodes,
                   seed=seed).returns[0, 0]


def check_seed(seed: int, chunk: int) -> int:
    """The seed of the solve check after ``chunk``: fresh starts every time."""
    return int(np.random.SeedSequence([int(seed), int(chunk), 7]).generate_state(1)[0])


def train_agent(method: str, seed: int, config: TrainConfig = TrainConfig(),
                env: str | None = None) -> dict:
    """Train one agent on ``env`` (default CartPole-v1) until it solves or reaches the cap
    (one torch thread).

    Returns a record: method, seed, solved, timesteps, chunks, the CPU kind that
    trained it (``provenance.machine_kind``), train/check seconds, the exported params
    (n_params,) and activation, the last check's mean return, the solved fraction on
    VALIDATION_EPISODES further episodes, and the SB3 model as zip bytes (``model_zip``).
    """
    env = environment(env)
    check_method(method, env)
    if not isinstance(config, TrainConfig):
        raise ValueError(f"config must be a TrainConfig, got {type(config).__name__}")
    import torch

    t0 = time.perf_counter()
    model = make_model(method, seed, env, config.hidden, config.randomise)
    train_s = time.perf_counter() - t0
    check_s, chunk, solved = 0.0, 0, False
    while not solved and model.num_timesteps < config.timestep_cap:
        t0 = time.perf_counter()
        # one torch thread per agent, set before every chunk: the solve check's numba
        # kernels (OpenMP threading layer) reset OpenMP's thread count, which torch reads
        torch.set_num_threads(1)
        learn_chunk(model, min(config.chunk_timesteps, config.timestep_cap - model.num_timesteps),
                    config.timestep_cap)
        chunk += 1
        t1 = time.perf_counter()
        params, activation = export_actor(model, env)
        returns = solve_check(params, activation, config.solve_episodes, check_seed(seed, chunk),
                              env, config.hidden)
        solved = config.solves(returns, env)  # CartPole: every one is 500
        train_s += t1 - t0
        check_s += time.perf_counter() - t1
    validation = solve_check(params, activation, VALIDATION_EPISODES, check_seed(seed, 0), env,
                             config.hidden)
    buf = io.BytesIO()
    model.save(buf)
    return dict(method=method, seed=int(seed), solved=solved, timesteps=int(model.num_timesteps),
                chunks=chunk, cpu=machine_kind(), train_seconds=train_s, check_seconds=check_s,
                check_return=float(returns.mean()),
                validation_solved=float((validation >= env.solved_return).mean()),
                params=params, activation=activation, model_zip=buf.getvalue())


def learn_chunk(model, steps: int, cap: int):
    """Continue ``model``'s training for ``steps`` timesteps, its progress measured against
    the timestep ``cap`` as one ``learn(cap)`` would measure it (the zoo's single run).

    ``learn(steps, reset_num_timesteps=False)`` alone sets the progress' total to the end
    of the chunk, so DQN's and QR-DQN's exploration would decay over the first chunk's
    ``exploration_fraction`` (2,000 steps for MountainCar's 0.2 of 10,000) and stay at
    its end value from the second chunk on, where the zoo's decays over 24,000 of
    120,000. A callback sets ``model._total_timesteps``, which the off-policy methods'
    schedules read, to the cap; on-policy methods read ``learn``'s own total, so
    CartPole's PPO, A2C, TRPO and ARS train as before (their schedules are constant).
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class ProgressOverCap(BaseCallback):
        def _on_training_start(self) -> None:
            self.model._total_timesteps = cap

        def _on_step(self) -> bool:
            return True

    return model.learn(total_timesteps=steps, reset_num_timesteps=False,
                       callback=ProgressOverCap())


def _schedule(submit, accept, pending: dict, order) -> None:
    """Submit a seed of each method in ``order`` (interleaved, so the slow methods start
    early) and accept each record as it comes (an unsolved seed's replacement is submitted
    then: into ``pending`` on an executor, or returned at once when trained here or
    resumed) until ``pending`` is empty."""
    def settle(record):  # a replacement may come back at once: resumed, or trained here
        while record is not None:
            record = accept(record)

    for method in order:
        settle(submit(method))
    while pending:
        done, _ = wait(pending, return_when=FIRST_COMPLETED)
        for fut in done:
            del pending[fut]
            settle(fut.result())


def _pool_settings(agents_per_method, env, methods, max_seeds, seed) -> tuple:
    """``train_population``'s arguments checked, its defaults filled in -> (agents per
    method, Environment, methods, max seeds per method, first seed)."""
    agents_per_method = check_int("agents_per_method", agents_per_method)
    env = environment(env)
    methods = tuple(check_method(m, env) for m in (methods or methods_of(env)))
    max_seeds = check_int("max_seeds", max_seeds or 3 * agents_per_method)
    if max_seeds < agents_per_method:
        raise ValueError(f"max_seeds ({max_seeds}) must be >= agents_per_method "
                         f"({agents_per_method})")
    return agents_per_method, env, methods, max_seeds, check_int("seed", seed, minimum=0)


def train_population(agents_per_method: int = 12, config: TrainConfig = TrainConfig(),
                     methods=None, seed: int = 0, require_solved: bool = True,
                     max_seeds: int | None = None, executor: Executor | None = None,
                     progress: bool = True, env: str | None = None, finished=None,
                     desc: str = "RL-All") -> tuple[Population, list[dict]]:
    """RL-All: ``agents_per_method`` agents of each method (default: the environment's
    pool), trained on ``executor``.

    Seeds ``seed, seed + 1, ...`` are tried per method in order; with ``require_solved``
    an unsolved seed is replaced by the next one (at most ``max_seeds`` per method,
    default 3 x agents_per_method, else ValueError), without it the first seeds are kept.
    Returns the Population (methods in order, seeds ascending) and every record, failed
    ones included. Without an executor the agents train one after another here.
    ``finished``: a folder where each agent's record is kept as it finishes and read back
    instead of training it again (``rl_files.keep_finished``: the pipeline's resumption);
    ``desc`` names the progress bar."""
    agents_per_method, env, methods, max_seeds, seed = _pool_settings(
        agents_per_method, env, methods, max_seeds, seed)
    tried = {m: 0 for m in methods}
    records, pending, resumed = [], {}, set()
    bar = progress_bar(total=agents_per_method * len(methods), desc=desc, disable=not progress)

    def submit(method):
        if tried[method] >= max_seeds:
            solved = sum(r["solved"] for r in records if r["method"] == method)
            raise ValueError(f"{method}: only {solved} of {max_seeds} seeds solved within "
                             f"{config.timestep_cap} timesteps; raise timestep_cap or max_seeds")
        s = seed + tried[method]
        tried[method] += 1
        record = finished and rl_files.load_finished(finished, method, s, config, env)
        if record:
            resumed.add((method, s))
            return record
        if executor is None:
            return train_agent(method, s, config, env.id)
        pending[executor.submit(train_agent, method, s, config, env.id)] = method

    def accept(record):
        records.append(record)
        if finished is not None and (record["method"], record["seed"]) not in resumed:
            rl_files.keep_finished(finished, record, config, env)
        ok = record["solved"] or not require_solved
        bar.update(ok)
        state = "solved" if record["solved"] else "unsolved"
        bar.set_postfix_str(f"{record['method']} seed {record['seed']}: {state} at "
                            f"{record['timesteps']} steps")
        if not ok:
            return submit(record["method"])

    _schedule(submit, accept, pending, [m for _ in range(agents_per_method) for m in methods])
    bar.close()
    made = parameters(agents_per_method, config, methods, require_solved, max_seeds)
    return rl_population(records, agents_per_method, methods, require_solved,
                         dict(seed=seed, parameters=made), env, config.hidden), records


def parameters(agents_per_method: int, config: TrainConfig, methods=None,
               require_solved: bool = True, max_seeds: int | None = None) -> dict:
    """What RL-All's agents depend on, as its metadata records it (its environment is the
    Population's own; the hidden widths only when they are not the paper's and the solve
    share only when it is set, so that the populations trained before they were settings
    keep their record)."""
    given = asdict(config)
    if config.hidden == HIDDEN:
        del given["hidden"]
    for name in ("solve_share", "randomise"):
        if not given[name]:
            del given[name]
    return plain(dict(given, agents_per_method=agents_per_method,
                      methods=list(methods or methods_of()), require_solved=require_solved,
                      max_seeds=max_seeds or 3 * agents_per_method))


def train_and_save(agents_per_method: int, config: TrainConfig, out_dir, seed: int = 0,
                   require_solved: bool = True, workers: int | None = None,
                   reuse: bool = False, name: str = layout.RL,
                   env: str | None = None, methods=None, verify: bool = False) -> Population:
    """Step 04: train RL-All (``methods``, default the environment's pool) on local
    processes or Dask (``parallel.executor``) and ``save`` it with its wall time;
    ``reuse``: load the saved RL-All instead when it was made with these settings (the
    pipeline sets it when only figure code changed). ``verify`` (the pipeline sets it where
    this checkout has not run step 04, e.g. a fresh clone): a saved RL-All made with these
    settings (the committed one) is kept for the steps after this one, and the pool is
    trained again into ``layout.RETRAINED`` for the verdict's training check
    (``analysis.retraining``: PyTorch's training depends on the CPU kind, the engine's
    results do not). Each agent is kept as it finishes (``layout.rl_finished``), so a run
    stopped midway resumes at the agents still to train."""
    methods = tuple(check_method(m, env) for m in (methods or methods_of(env)))
    out_dir = Path(out_dir)
    if reuse or verify:
        pop = Population.saved(out_dir / name, seed=seed, parameters=parameters(
            agents_per_method, config, methods, require_solved=require_solved))
        if pop is not None and environment(pop.env).id == environment(env).id:
            if verify and not reuse:
                _train_into(out_dir / layout.RETRAINED, agents_per_method, config, methods,
                            seed, require_solved, workers, name, env)
            return pop
    shutil.rmtree(out_dir / layout.RETRAINED, ignore_errors=True)  # it checked another pool
    return _train_into(out_dir, agents_per_method, config, methods, seed, require_solved,
                       workers, name, env)


def _train_into(out_dir: Path, agents_per_method, config, methods, seed, require_solved,
                workers, name, env) -> Population:
    """``train_population`` on a local pool (or Dask), saved in ``out_dir`` with its
    wall time."""
    from sigqd_utils.plumbing import parallel
    t0 = time.perf_counter()
    with parallel.executor(workers=workers) as pool:
        pop, records = train_population(agents_per_method, config, methods, seed=seed,
                                        require_solved=require_solved, executor=pool, env=env,
                                        finished=out_dir / layout.rl_finished(name))
    rl_files.save(pop, records, out_dir, name, wall_seconds=time.perf_counter() - t0,
                  order=METHODS)
    return pop


def rl_population(records, agents_per_method, methods, require_solved, meta,
                  env=None, hidden=HIDDEN) -> Population:
    """The kept agents of ``records`` as a Population; meta gets the summary per agent."""
    kept = []
    for m in methods:
        mine = sorted((r for r in records if r["method"] == m), key=lambda r: r["seed"])
        kept += [r for r in mine if r["solved"] or not require_solved][:agents_per_method]
    summary = [{k: v for k, v in r.items()
                if k not in ("params", "model_zip", *rl_files.TIMINGS)}
               for r in records]
    summary.sort(key=lambda r: (methods.index(r["method"]), r["seed"]))
    failed = {m: [r["seed"] for r in summary if r["method"] == m and not r["solved"]]
              for m in methods}
    return Population(
        params=np.stack([r["params"] for r in kept]),
        activation=[r["activation"] for r in kept], labels=[r["method"] for r in kept],
        objective=[r["check_return"] for r in kept], descriptors=np.empty((len(kept), 0)),
        meta=dict(meta, kind="rl_all", agents=summary, failed_seeds=failed,
                  seeds={m: [r["seed"] for r in kept if r["method"] == m] for m in methods},
                  versions=versions()),
        hidden=hidden, env=environment(env).id)


