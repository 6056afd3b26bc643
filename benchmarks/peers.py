"""Against the peers: this project side by side with the tools a user would pick instead.

    make peers                                    # builds .venv-peers, runs the full set
    .venv-peers/bin/python benchmarks/peers.py --quick [--tasks robustness,qd,descriptor]

Five tasks, each contestant in a process of its own (JAX's x64 switch is per process),
pinned to the same 2 cores with every thread pool set to 2 (numba, XLA, OpenMP, torch):

- robustness: the committed CVT-Sig population of ``paper`` through the 20 x 20 grid, 10
  episodes per cell, terminate. sigqd's engine against gymnax's CartPole-v1 under
  ``jit(vmap)`` over agents x cells x episodes (float32; x64; x64 without FMA), and
  gymnasium's vectorised CartPoleVectorEnv (all episodes in one, its attributes per env).
  XLA contracts ``a * b + c`` into one FMA where the CPU has it, so gymnax's x64 CartPole
  is not gymnasium's in the last bit; the lengths say how often that changes an episode.
  Initial states are sigqd's (gymnasium's reset states), ``length`` is half the pole
  and ``polemass_length`` follows it. Every episode length is compared with ours.
- default_cell: the same number of episodes (each agent 4,000) at CartPole-v1's default
  physics, the one cell EnvPool can run (its classic-control environments take no physics
  parameters): EnvPool 1.2.5 (C++, thread-pooled, one batch of every agent x episode, the
  policy batched in numpy between its steps) against the engine on the same episodes: env
  k's start is what EnvPool's std::mt19937 seeded k draws (``envpool_starts``, checked
  against EnvPool's first observations), and every episode length is compared.
- qd: ME-Last at the paper's settings: sigqd (pyribs and the engine) against QDax's
  MAP-Elites with a gymnax scoring function (25 x 25 grid over final (x, theta), batch 30,
  Gaussian mutation sigma 0.1 of uniformly chosen elites, 3 episodes per offspring).
- cvt_sig: CVT-Sig at the paper's settings with each signature backend (sigqd's kernel,
  iisignature, pysiglib): its time, and whether its archive and that archive's robustness
  are sigqd's.
- descriptor: the depth-3 signatures of one CVT-Sig generation's rollouts (30 agents x 3,
  paths of up to 501 points, 5 channels): sigqd's kernel, iisignature, pysiglib (1 and 2
  threads), roughpy and esig, each compared with iisignature in float64.

Compile time (numba with an empty cache, XLA's lower + compile; ``--quick`` shares one
numba cache over the run) is reported apart from run time; every output is checked
before it is timed. Writes
``benchmarks/results/peers.json`` and the table as ``peers.md`` (``--quick``:
``peers_quick.json``, ``peers_quick.md``; BENCHMARKS.md shows both).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

THREADS = 2
ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
POPULATION = ROOT / "data" / "paper" / "cvt_sig.npz"
RETURN_GRIDS = ROOT / "data" / "paper" / "return_grids.npz"
SIZES = {  # what --quick and the full run compute
    "quick": dict(agents=8, generations=200, repeats=21),
    "full": dict(agents=None, generations=3000, repeats=51),
    "test": dict(agents=2, generations=3, repeats=1),  # tests/test_peers.py
}
PACKAGES = ("numpy", "numba", "ribs", "iisignature", "gymnasium", "jax", "gymnax", "qdax",
            "pysiglib", "roughpy", "esig", "envpool")  # versions recorded with the results
REFERENCE = {"robustness": "sigqd", "default_cell": "sigqd", "qd": "sigqd",
             "descriptor": "iisignature", "cvt_sig": "sigqd"}
CENTROIDS = ROOT / "data" / "paper" / "cvt_centroids.npy"


@dataclass(frozen=True)
class Paper:
    """The paper profile's robustness settings (its return grids' JSON), read when first
    asked: rollouts per cell, the starts' seed, the horizon and the grid's number of cells."""

    rollouts: int
    seed: int
    horizon: int
    cells: int


@functools.cache
def paper() -> Paper:
    made = json.loads(RETURN_GRIDS.with_suffix(".json").read_text())
    return Paper(made["rollouts"], made["seed"], made["protocol"]["max_steps"],
                 math.prod(made["grid"]["shape"]))


def limit_threads(no_fma: bool = False) -> None:
    """Every contestant on the same THREADS cores (the process's affinity: XLA sizes its
    pool by the cores it may use), numba's and the BLAS pools THREADS wide. XLA
    contracts a * b + c into one FMA on CPUs that have it (numpy, numba and gymnasium do
    not); ``no_fma`` limits XLA to AVX, which has none."""
    no_fma = " --xla_cpu_max_isa=AVX" if no_fma else ""
    os.environ.update(NUMBA_NUM_THREADS=str(THREADS), OMP_NUM_THREADS=str(THREADS),
                      MKL_NUM_THREADS=str(THREADS), OPENBLAS_NUM_THREADS=str(THREADS),
                      XLA_FLAGS="--xla_cpu_multi_thread_eigen=true" + no_fma)
    cpus = sorted(os.sched_getaffinity(0))[:THREADS]
    os.sched_setaffinity(0, cpus)


class Clock:
    """Wall and CPU seconds of a block (CPU over wall: the cores it kept busy)."""

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.wall
        self.cpu = time.process_time() - self.cpu


# ---------------------------------------------------------------- robustness

def robustness_inputs(size: str):
    """params (P, 386), cells (E, 3) as gymnasium's (gravity, length, polemass_length),
    initial states (E, R, 4) float64, the Physics and the committed mean returns (P, E)."""
    import numpy as np

    from sigqd_utils.core.population import Population
    from sigqd_utils.envs import environment
    from sigqd_utils.envs.base import episode_seeds
    from sigqd_utils.evaluation.robustness import load_return_grids

    pop = Population.load(POPULATION)
    return_grids, grid = load_return_grids(RETURN_GRIDS)
    n = SIZES[size]["agents"] or len(pop)
    physics = grid.physics()
    cells = physics.cells()
    starts = episode_seeds(paper().seed, (len(physics), paper().rollouts))
    init = environment().initial_states(starts)
    committed = return_grids["cvt_sig"].reshape(len(pop), -1)[:n]
    return pop.params[:n], cells, init, physics, np.asarray(committed)


def robustness_sigqd(size):
    from sigqd_utils.core.rollout import rollout
    from sigqd_utils.engine.policy import MLP

    params, cells, init, physics, committed = robustness_inputs(size)
    mlp = MLP()
    with Clock() as compile_clock:
        rollout(mlp, params[:1], physics, rollouts=1, seed=paper().seed)
    with Clock() as clock:
        out = rollout(mlp, params, physics, rollouts=paper().rollouts, seed=paper().seed)
    same = bool((out.returns.mean(axis=2) == committed).all())
    return clock, compile_clock, dict(lengths=out.lengths), dict(
        precision="float64", computed_steps=int(out.lengths.sum()),
        note="mean returns equal the committed return grids" if same else
        "MEAN RETURNS DIFFER FROM THE COMMITTED RETURN GRIDS")


def jax_policy(dtype):
    """An agent's action from gymnax's observation as a JAX user writes it: the float32
    observation gymnasium gives (gymnax's is the state itself), then ``h @ W + b`` and
    ``jnp.tanh`` through the MLP 4-16-16-2, the argmax."""
    import jax.numpy as jnp

    def act(layers, obs):
        h = obs.astype(jnp.float32).astype(dtype)
        for i, (w, b) in enumerate(layers):
            h = h @ w + b
            if i < len(layers) - 1:
                h = jnp.tanh(h)
        return jnp.argmax(h).astype(jnp.int32)
    return act


def gymnax_params(dtype):
    """gymnax's default CartPole-v1 EnvParams as arrays (jit arguments, not constants)."""
    import jax
    import jax.numpy as jnp
    from gymnax.environments.classic_control.cartpole import EnvParams
    return jax.tree_util.tree_map(
        lambda v: jnp.asarray(v, jnp.int32 if isinstance(v, int) else dtype), EnvParams())


def gymnax_episode(act, dtype, horizon: int):
    """One CartPole-v1 episode in gymnax from a given state, at most ``horizon`` steps:
    (return, final state)."""
    import jax
    import jax.numpy as jnp
    from gymnax.environments.classic_control.cartpole import CartPole, EnvState

    env = CartPole()
    key = jax.random.key(0)  # gymnax's CartPole step draws nothing

    def episode(layers, defaults, cell, s0):
        # the parameters are traced arguments (gymnax_params), as in gymnax's own examples
        params = defaults.replace(gravity=cell[0], length=cell[1], polemass_length=cell[2])
        state = EnvState(x=s0[0], x_dot=s0[1], theta=s0[2], theta_dot=s0[3], time=0)

        def running(carry):
            state, done, _ = carry
            return (~done) & (state.time < horizon)

        def step(carry):
            state, _, ret = carry
            _, state, reward, done, _ = env.step_env(
                key, state, act(layers, env.get_obs(state)), params)
            return state, done, ret + reward

        state, _, ret = jax.lax.while_loop(running, step, (state, jnp.array(False),
                                                           jnp.array(0.0, dtype)))
        return ret, jnp.stack([state.x, state.x_dot, state.theta, state.theta_dot])
    return episode


def batched(episode):
    """``episode`` over agents x cells x episodes: layers (P, ...), one EnvParams, cells
    (E, 3), starts (E, R, 4) -> (returns, final states) (P, E, R[, 4])."""
    import jax
    return jax.vmap(jax.vmap(jax.vmap(episode, (None, None, None, 0)), (None, None, 0, 0)),
                    (0, None, None, None))


def jax_setup(x64: bool):
    import jax
    jax.config.update("jax_enable_x64", x64)
    import jax.numpy as jnp
    return jax, jnp, (jnp.float64 if x64 else jnp.float32)


def robustness_gymnax(size, x64: bool):
    import numpy as np
    jax, jnp, dtype = jax_setup(x64)

    from sigqd_utils.engine.policy import MLP
    params, cells, init, _, _ = robustness_inputs(size)
    layers = [(jnp.asarray(w, dtype), jnp.asarray(b, dtype))
              for w, b in MLP().unflatten(params)]
    lengths_of = batched(gymnax_episode(jax_policy(dtype), dtype, paper().horizon))
    args = (layers, gymnax_params(dtype), jnp.asarray(cells, dtype), jnp.asarray(init, dtype))
    with Clock() as compile_clock:
        run = jax.jit(lambda *a: lengths_of(*a)[0]).lower(*args).compile()
    with Clock() as clock:
        ret = np.asarray(run(*args).block_until_ready())
    lengths = ret.astype(np.int64)
    # one while loop over the whole vmapped batch: it steps every lane until the last ends
    return clock, compile_clock, dict(lengths=lengths), dict(
        precision="float64" if x64 else "float32",
        computed_steps=int(lengths.max()) * lengths.size)


def robustness_gymnasium(size):
    """gymnasium's own vectorised CartPole (``CartPoleVectorEnv``, numpy over its envs): one
    vector env holds every agent x cell x episode, its gravity, length and polemass_length
    set to per-env arrays (its step is elementwise); sigqd's MLP.forward picks the actions."""
    import gymnasium as gym
    import numpy as np

    from sigqd_utils.engine.policy import MLP
    params, cells, init, _, _ = robustness_inputs(size)
    mlp, (n_agents, n_cells) = MLP(), (params.shape[0], cells.shape[0])
    n = n_agents * n_cells * paper().rollouts  # env (p, e, r) is number (p * E + e) * R + r
    mlp.forward(params[:1], np.zeros((1, 1, 4), np.float32))  # compile sigqd's MLP
    with Clock() as clock:
        envs = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
        base = envs.unwrapped
        envs.reset(seed=paper().seed)
        per_env = np.tile(np.repeat(cells, paper().rollouts, axis=0), (n_agents, 1))  # (n, 3)
        base.gravity, base.length, base.polemass_length = (per_env[:, i].copy()
                                                           for i in range(3))
        base.state = np.tile(init.reshape(-1, 4), (n_agents, 1)).T.copy()  # (4, n)
        obs = base.state.T.astype(np.float32)
        done = np.zeros(n, dtype=bool)
        lengths = np.zeros(n, dtype=np.int64)
        computed = 0
        while not done.all():
            act = mlp.forward(params, obs.reshape(n_agents, -1, 4)).argmax(-1)
            obs, _, terminated, truncated, _ = envs.step(act.reshape(-1))
            lengths += ~done
            done |= terminated | truncated
            computed += n
        envs.close()
    return clock, None, dict(lengths=lengths.reshape(n_agents, n_cells, paper().rollouts)), dict(
        precision="float64", computed_steps=computed)


# ---------------------------------------------------------------- default physics (EnvPool)

def envpool_starts(env_seeds):
    """The reset states (n, 4) float64 EnvPool's CartPole-v1 draws for envs seeded
    ``env_seeds`` (its ``env_seed``): a std::mt19937 seeded with the env's seed, then four
    draws of libstdc++'s ``uniform_real_distribution<double>(-0.05, 0.05)`` in the order x,
    x_dot, theta, theta_dot, each ``generate_canonical<double, 53>`` of two 32-bit outputs
    ((a + b 2^32) / 2^64, below 1) times (b - a) plus a. numpy's MT19937 with legacy seeding
    is std::mt19937."""
    import numpy as np

    from sigqd_utils.envs.cartpole import INIT_HIGH, INIT_LOW  # EnvPool's range too
    out = np.empty((len(env_seeds), 4))
    below_one = np.nextafter(1.0, 0.0)
    for i, seed in enumerate(env_seeds):
        bits = np.random.MT19937()
        bits._legacy_seeding(int(seed))
        raw = bits.random_raw(8).astype(np.float64)
        canonical = np.minimum((raw[0::2] + raw[1::2] * 2.0 ** 32) / 2.0 ** 64, below_one)
        out[i] = canonical * (INIT_HIGH - INIT_LOW) + INIT_LOW
    return out


def default_cell_inputs(size: str):
    """params (P, 386) of the committed CVT-Sig population, EnvPool's env seeds (E R,) (the
    robustness task's episodes per agent) and their starts (E R, 4) float64."""
    import numpy as np

    from sigqd_utils.core.population import Population
    pop = Population.load(POPULATION)
    n = SIZES[size]["agents"] or len(pop)
    seeds = np.arange(paper().rollouts * paper().cells, dtype=np.int64)  # the grid's episodes
    return pop.params[:n], seeds, envpool_starts(seeds)


def default_cell_sigqd(size):
    """The engine on EnvPool's episodes: one default cell, the starts EnvPool draws."""
    from sigqd_utils.core.rollout import Physics, rollout
    from sigqd_utils.engine.policy import MLP

    params, _, starts = default_cell_inputs(size)
    mlp, physics = MLP(), Physics.default()
    with Clock() as compile_clock:
        rollout(mlp, params[:1], physics, rollouts=1, initial_states=starts[None, :1])
    with Clock() as clock:
        out = rollout(mlp, params, physics, rollouts=len(starts), initial_states=starts[None])
    return clock, compile_clock, dict(lengths=out.lengths), dict(
        precision="float64", computed_steps=int(out.lengths.sum()))


def default_cell_envpool(size):
    """EnvPool's CartPole-v1 (gymnasium API, its own C++ physics and thread pool): one
    batch of every agent x episode (env (p, k) seeded k), stepped until each has ended once,
    sigqd's numpy MLP.forward picking the actions between steps; EnvPool resets an ended env
    on its next step, and those later episodes are not counted."""
    import envpool
    import numpy as np

    from sigqd_utils.engine.policy import MLP
    params, seeds, starts = default_cell_inputs(size)
    mlp, n_agents = MLP(), params.shape[0]
    n = n_agents * len(seeds)
    mlp.forward(params[:1], np.zeros((1, 1, 4), np.float32))
    with Clock() as clock:
        envs = envpool.make("CartPole-v1", env_type="gymnasium", num_envs=n,
                            env_seed=np.tile(seeds, n_agents).tolist(), num_threads=THREADS,
                            max_episode_steps=paper().horizon)
        obs, _ = envs.reset()
        first = obs.copy()
        done = np.zeros(n, dtype=bool)
        lengths = np.zeros(n, dtype=np.int64)
        computed = 0
        while not done.all():
            act = mlp.forward(params, obs.reshape(n_agents, -1, 4)).argmax(-1)
            obs, _, terminated, truncated, _ = envs.step(act.reshape(-1).astype(np.int32))
            lengths += ~done
            done |= terminated | truncated
            computed += n
        envs.close()
    same = bool((first == np.tile(starts, (n_agents, 1)).astype(np.float32)).all())
    return clock, None, dict(lengths=lengths.reshape(n_agents, 1, -1)), dict(
        precision="float64", computed_steps=computed,
        note="its first observations are envpool_starts'" if same else
        "ITS FIRST OBSERVATIONS ARE NOT envpool_starts'")


# ---------------------------------------------------------------- QD (ME-Last)

def evolve(config, centroids=None, backend: str = "sigqd"):
    """``config``'s run in memory, as ``methods.qd.run`` evolves it (without its files and
    checkpoints) -> (its Clock, the compile Clock, the scheduler, the rollouts' and
    descriptors' seconds). Compiling is one generation on a scheduler thrown away: numba
    compiles the engine, pyribs' tell its own."""
    from sigqd_utils.methods import qd

    with Clock() as compile_clock:
        scheduler = qd.make_scheduler(config, centroids)
        solutions = scheduler.ask()
        scheduler.tell(*qd.objectives_and_measures(config, solutions, 0, backend=backend))
    scheduler = qd.make_scheduler(config, centroids)
    timings = dict(rollouts=0.0, descriptors=0.0)
    with Clock() as clock:
        for g in range(config.generations):
            solutions = scheduler.ask()
            scheduler.tell(*qd.objectives_and_measures(
                config, solutions, qd.generation_seed(config.seed, g), timings, backend))
    return clock, compile_clock, scheduler, timings


def qd_sigqd(size):
    from sigqd_utils.methods import qd

    config = qd.QDConfig(kind="me_last", generations=SIZES[size]["generations"])
    clock, compile_clock, scheduler, _ = evolve(config)
    stats = scheduler.result_archive.stats
    return clock, compile_clock, {}, dict(
        precision="float64", qd_score=float(stats.qd_score),
        coverage=float(stats.coverage), generations=config.generations)


def qd_qdax(size, x64: bool):
    import functools

    import numpy as np
    jax, jnp, dtype = jax_setup(x64)
    from qdax.core.containers.mapelites_repertoire import compute_euclidean_centroids
    from qdax.core.emitters.standard_emitters import MixingEmitter
    from qdax.core.map_elites import MAPElites
    from qdax.utils.metrics import default_qd_metrics

    from sigqd_utils.engine.policy import MLP
    from sigqd_utils.methods import qd
    config = qd.QDConfig(kind="me_last", generations=SIZES[size]["generations"])
    mlp = MLP()
    episode = gymnax_episode(jax_policy(dtype), dtype, config.max_steps)

    def unflatten(genotype):
        layers, off = [], 0
        for n_in, n_out in zip(mlp.sizes[:-1], mlp.sizes[1:]):
            w = genotype[off:off + n_in * n_out].reshape(n_in, n_out)
            off += n_in * n_out
            layers.append((w, genotype[off:off + n_out]))
            off += n_out
        return layers

    defaults = gymnax_params(dtype)
    cell = jnp.stack([defaults.gravity, defaults.length, defaults.polemass_length])

    def scoring(genotypes, key):  # (B, 386) -> fitness (B,), final (x, theta) (B, 2)
        starts = jax.random.uniform(key, (genotypes.shape[0], config.evaluations, 4), dtype,
                                    -0.05, 0.05)
        one = jax.vmap(lambda g, s: episode(unflatten(g), defaults, cell, s), (None, 0))
        returns, finals = jax.vmap(one)(genotypes, starts)
        return returns.mean(1), finals[..., jnp.array([0, 2])].mean(1), {}

    emitter = MixingEmitter(
        mutation_fn=lambda x, key: x + config.sigma * jax.random.normal(key, x.shape, dtype),
        variation_fn=None, variation_percentage=0.0, batch_size=config.batch_size)
    (lo_x, hi_x), (lo_t, hi_t) = config.grid_ranges
    centroids = compute_euclidean_centroids(config.grid_dims, [lo_x, lo_t], [hi_x, hi_t])
    algo = MAPElites(scoring, emitter, functools.partial(default_qd_metrics, qd_offset=0.0))
    key = jax.random.key(config.seed)
    k0, k1 = jax.random.split(key)
    x0 = config.sigma * jax.random.normal(k0, (config.batch_size, mlp.n_params), dtype)

    def evolve(x0, key):
        repertoire, state, _ = algo.init(x0, centroids, key)
        (repertoire, _, _), metrics = jax.lax.scan(
            algo.scan_update, (repertoire, state, key), None, length=config.generations - 1)
        return repertoire.fitnesses, metrics["qd_score"][-1], metrics["coverage"][-1]
    with Clock() as compile_clock:
        run = jax.jit(evolve).lower(x0, k1).compile()
    with Clock() as clock:
        fitnesses, qd_score, coverage = jax.block_until_ready(run(x0, k1))
    return clock, compile_clock, {}, dict(
        precision="float64" if x64 else "float32", qd_score=float(qd_score),
        coverage=float(coverage) / 100.0, generations=config.generations,
        elites=int(np.isfinite(np.asarray(fitnesses)).sum()))


# ---------------------------------------------------------------- descriptor

def descriptor_inputs():
    """One CVT-Sig generation's rollouts (30 agents of the committed population x 3, default
    physics, with paths) and their augmented paths trimmed to the longest episode
    (90, N, 5)."""
    import numpy as np

    from sigqd_utils.core.population import Population
    from sigqd_utils.core.rollout import rollout
    from sigqd_utils.core.signature import augment
    from sigqd_utils.engine.policy import MLP

    out = rollout(MLP(), Population.load(POPULATION).params[:30], rollouts=3, seed=1,
                  keep_paths=True)
    paths, lengths = out.paths[:, 0], out.lengths[:, 0]
    x = augment(paths, lengths)[..., :int(lengths.max()) + 1, :]
    # an array of its own (not a view): pysiglib copies a view inside every call, which the
    # full table of session 24 still timed
    return paths, lengths, np.array(x.reshape(-1, *x.shape[-2:]), order="C", copy=True)


def _sig_sigqd(paths, lengths, x):
    from sigqd_utils.core.signature import signature
    return lambda: signature(paths, lengths, 3).reshape(x.shape[0], -1)


def _sig_iisignature(paths, lengths, x):
    import iisignature
    return lambda: iisignature.sig(x, 3)


def _sig_pysiglib(paths, lengths, x, jobs: int):
    import pysiglib
    return lambda: pysiglib.sig(x, 3, n_jobs=jobs)


def _sig_roughpy(paths, lengths, x):
    import numpy as np
    import roughpy as rp
    context = rp.get_context(width=x.shape[-1], depth=3, coeffs=rp.DPReal)
    return lambda: np.array([np.array(rp.LieIncrementStream.from_increments(
        np.diff(p, axis=0), ctx=context).signature())[1:] for p in x])


def _sig_esig(paths, lengths, x):
    import esig
    import numpy as np
    return lambda: np.array([esig.stream2sig(p, 3)[1:] for p in x])


def descriptor(size, signatures):
    """The descriptor batch by one library: ``signatures(paths, lengths, x)`` -> the call
    that computes them, timed (its first call is the compile clock, then the median of
    SIZES[size]["repeats"] calls)."""
    paths, lengths, x = descriptor_inputs()
    compute = signatures(paths, lengths, x)
    with Clock() as compile_clock:
        result = compute()
    clocks = []
    for _ in range(SIZES[size]["repeats"]):
        with Clock() as clock:
            compute()
        clocks.append(clock)
    clock = sorted(clocks, key=lambda c: c.wall)[len(clocks) // 2]  # the median call
    return clock, compile_clock, dict(signatures=result), dict(
        precision="float64", paths=x.shape[0], points=x.shape[1],
        mean_length=float(lengths.mean()))


# ---------------------------------------------------------------- CVT-Sig by backend

def cvt_sig(size, backend):
    """CVT-Sig at the paper's settings (its committed centroids) with the signatures of one
    of core.signature.BACKENDS: the run's time and split, its result archive and that
    archive's robustness on the paper grid (the verdict on a backend that is not exact)."""
    import numpy as np

    from sigqd_utils.engine.policy import MLP
    from sigqd_utils.evaluation.robustness import evaluate, load_return_grids, summarize
    from sigqd_utils.methods import qd

    config = qd.QDConfig(kind="cvt_sig", generations=SIZES[size]["generations"])
    clock, compile_clock, scheduler, timings = evolve(config, np.load(CENTROIDS), backend)
    data = scheduler.result_archive.data()
    order = np.argsort(data["index"])
    _, grid = load_return_grids(RETURN_GRIDS)
    grids = evaluate(MLP(), data["solution"][order], grid, rollouts=paper().rollouts,
                   seed=paper().seed)
    summary = summarize(grids)
    stats = scheduler.result_archive.stats
    return clock, compile_clock, dict(
        index=data["index"][order], objective=data["objective"][order],
        solution=data["solution"][order]), dict(
        precision="float64", generations=config.generations,
        descriptor_seconds=round(timings["descriptors"], 3),
        rollout_seconds=round(timings["rollouts"], 3), qd_score=float(stats.qd_score),
        coverage=float(stats.coverage), elites=int(len(order)),
        robustness_score=summary["robustness_score"],
        contributing=int(len(summary["contributing"])))


# ---------------------------------------------------------------- the run

@dataclass(frozen=True)
class Contestant:
    """One way to do a task: ``run(size)`` -> (clock, compile clock, arrays, extra), and
    whether its process must keep XLA from fused multiply-adds (``limit_threads``)."""

    run: Callable
    no_fma: bool = False


def _register() -> dict:
    """{task: {contestant: Contestant}}: every peer of every task, the reference first."""
    P = functools.partial
    return {
        "robustness": {
            "sigqd": Contestant(robustness_sigqd),
            "gymnax_f32": Contestant(P(robustness_gymnax, x64=False)),
            "gymnax_x64": Contestant(P(robustness_gymnax, x64=True)),
            "gymnax_x64_nofma": Contestant(P(robustness_gymnax, x64=True), no_fma=True),
            "gymnasium_vector": Contestant(robustness_gymnasium)},
        "default_cell": {"sigqd": Contestant(default_cell_sigqd),
                         "envpool": Contestant(default_cell_envpool)},
        "qd": {"sigqd": Contestant(qd_sigqd), "qdax_f32": Contestant(P(qd_qdax, x64=False)),
               "qdax_x64": Contestant(P(qd_qdax, x64=True))},
        "descriptor": {name: Contestant(P(descriptor, signatures=fn)) for name, fn in (
            ("sigqd", _sig_sigqd), ("iisignature", _sig_iisignature),
            ("pysiglib_1", P(_sig_pysiglib, jobs=1)), ("pysiglib_2", P(_sig_pysiglib, jobs=2)),
            ("roughpy", _sig_roughpy), ("esig", _sig_esig))},
        "cvt_sig": {name: Contestant(P(cvt_sig, backend=backend)) for name, backend in (
            ("sigqd", "sigqd"), ("sigqd_iisignature", "iisignature"),
            ("sigqd_pysiglib", "pysiglib"))},
    }


REGISTRY = _register()
CONTESTANTS = {task: tuple(found) for task, found in REGISTRY.items()}  # names, in order


def work(task, contestant, size):
    return REGISTRY[task][contestant].run(size)


def worker(task, contestant, size, out_path):
    """Run one contestant in this process; its arrays to out_path, its row as JSON."""
    import numpy as np
    clock, compile_clock, arrays, extra = work(task, contestant, size)
    np.savez(out_path, **arrays)
    row = dict(task=task, contestant=contestant, seconds=round(clock.wall, 4),
               cores_busy=round(clock.cpu / clock.wall, 2) if clock.wall else None,
               compile_seconds=None if compile_clock is None else round(compile_clock.wall, 3),
               **extra)
    print(json.dumps(row))


def agreement(task, row, mine, ours) -> str:
    """What was compared with the task's reference (REFERENCE), and the result."""
    import numpy as np
    if task in ("robustness", "default_cell"):
        a, b = mine["lengths"], ours["lengths"]
        same = int((a == b).sum())
        cells = int((a != b).any(axis=(0, 2)).sum())
        text = f"episode lengths: {same:,} of {a.size:,} equal"
        if same < a.size:
            text += f" ({a.size - same:,} differ, in {cells} of {a.shape[1]} cells)"
        if task == "default_cell" and "note" in row:
            text += f"; {row['note']}"
        return text
    if task == "qd":
        return f"QD score {row['qd_score']:.0f}, coverage {row['coverage']:.3f}"
    if task == "cvt_sig":
        same = all(np.array_equal(mine[k], ours[k]) for k in ("index", "objective", "solution"))
        return ((f"the archive of sigqd's kernel, bit for bit ({row['elites']} elites)" if same
                 else f"ARCHIVE DIFFERS from sigqd's kernel ({row['elites']} elites against "
                      f"{len(ours['index'])})")
                + f"; QD score {row['qd_score']:.0f}, robustness score "
                  f"{row['robustness_score']:.0f}, {row['contributing']} contributing")
    a, b = mine["signatures"], ours["signatures"]
    if a.shape != b.shape:
        return f"shape {a.shape} against {b.shape}"
    bits = float((a.view(np.uint64) == b.view(np.uint64)).mean())
    scale = float(np.abs(b).max())
    return (f"max |diff| {float(np.abs(a - b).max()):.1e} (coefficients up to {scale:.1f}), "
            f"{bits:.0%} of coefficients bit-identical to iisignature")


def run_contestant(task, contestant, size, scratch):
    """One contestant in a process of its own -> (its row, its arrays), or a row saying
    why it failed. numba's cache starts empty for each contestant of the full run (its
    compile seconds are a first compilation); ``--quick`` shares one cache over the run,
    so only the first contestant to need a function compiles it."""
    out = Path(scratch) / f"{task}_{contestant}.npz"
    cache = Path(scratch) / ("numba" if size == "quick" else f"numba_{task}_{contestant}")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, __file__, "--worker", task, contestant,
                           "--size", size, "--out", str(out)], capture_output=True,
                          text=True, env=env)
    if proc.returncode:
        tail = proc.stderr.strip().splitlines()[-1:] or ["(no output)"]
        print(f"  {task}/{contestant} failed: {tail[0]}", file=sys.stderr)
        return dict(task=task, contestant=contestant, failed=tail[0]), None
    import numpy as np
    with np.load(out) as z:
        return json.loads(proc.stdout.strip().splitlines()[-1]), {k: z[k] for k in z.files}


def machine() -> dict:
    model = next((line.split(":", 1)[1].strip() for line in
                  Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor())
    from importlib.metadata import PackageNotFoundError, version

    def installed(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return None
    return dict(cpu=model, cores=os.cpu_count(), threads=THREADS,
                python=platform.python_version(),
                **{name: installed(name) for name in PACKAGES})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help=f"{SIZES['quick']['agents']} agents, {SIZES['quick']['generations']} "
                         "generations (<= 3 min)")
    ap.add_argument("--tasks", default=",".join(CONTESTANTS),
                    help="comma-separated, of " + ", ".join(CONTESTANTS))
    ap.add_argument("--worker", nargs=2, metavar=("TASK", "CONTESTANT"), help=argparse.SUPPRESS)
    ap.add_argument("--size", default="full", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    limit_threads(REGISTRY[args.worker[0]][args.worker[1]].no_fma if args.worker else False)
    if args.worker:
        return worker(*args.worker, args.size, args.out)
    size = "quick" if args.quick else "full"
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    unknown = sorted(set(tasks) - set(CONTESTANTS))
    if unknown:
        ap.error(f"unknown task(s) {', '.join(unknown)}; choose from {', '.join(CONTESTANTS)}")
    rows, started = [], time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="sigqd-peers-") as scratch:
        for task in tasks:
            runs = {}
            for contestant in CONTESTANTS[task]:
                print(f"{task}: {contestant} ...", file=sys.stderr, flush=True)
                runs[contestant] = run_contestant(task, contestant, size, scratch)
            ours_row, ours = runs["sigqd"]
            reference = runs[REFERENCE[task]][1]
            for row, mine in runs.values():
                if mine is not None and reference is not None:
                    row["agrees"] = agreement(task, row, mine, reference)
                if "failed" not in row and "failed" not in ours_row:
                    row["ours_seconds"] = ours_row["seconds"]
                    row["speedup_of_ours"] = round(row["seconds"] / ours_row["seconds"], 2)
                rows.append(row)
    result = dict(size=size, machine=machine(), wall_seconds=round(time.perf_counter() - started),
                  command="python benchmarks/peers.py" + (" --quick" if args.quick else ""),
                  rows=rows)
    path = RESULTS / ("peers_quick.json" if args.quick else "peers.json")
    from sigqd_utils.plumbing.provenance import write_json, write_text
    write_json(path, result)
    m = result["machine"]
    text = (f"`{result['command']}` on {m['cpu']}, {m['threads']} threads, "
            f"{result['wall_seconds']} s in all:\n\n{table(result)}\n")
    write_text(path.with_suffix(".md"), text)
    print(text)
    print(f"wrote {path.relative_to(ROOT)} and its .md")


def table(result) -> str:
    """The rows as a Markdown table."""
    lines = ["| task | contestant | precision | seconds | compile s | cores busy | ours s | "
             "ours faster | agrees |", "|" + " --- |" * 9]
    for r in result["rows"]:
        if "failed" in r:
            lines.append(f"| {r['task']} | {r['contestant']} | | failed: {r['failed']} |"
                         " | | | | |")
            continue
        lines.append(f"| {r['task']} | {r['contestant']} | {r['precision']} | {r['seconds']:.3f}"
                     f" | {'-' if r['compile_seconds'] is None else r['compile_seconds']}"
                     f" | {r['cores_busy']} | {r.get('ours_seconds', '')} | "
                     f"{r.get('speedup_of_ours', '')}× | {r.get('agrees', '')} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
