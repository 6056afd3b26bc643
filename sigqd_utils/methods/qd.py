"""ME-Last and CVT-Sig: MAP-Elites on pyribs with annealing (paper, section 5).

One loop serves both populations: a pyribs archive with ``learning_rate`` and
``threshold_min`` (CMA-MAE style annealing), a plain elitist result archive
beside it, one ``GaussianEmitter`` from x0 = 0, and the ``Scheduler``. Every
offspring is rolled out ``evaluations`` times on default CartPole; objective =
mean (or sum) of the returns; descriptor = mean final (x, theta) (ME-Last) or
mean depth-3 signature (CVT-Sig).

Generation g evaluates with the rollout seed ``generation_seed(seed, g)``; the
scheduler (with the emitter's and archives' generators) is pickled every
``checkpoint_every`` generations, so a killed run resumes where it stopped and
ends with the same archive as an uninterrupted one.
"""

from __future__ import annotations

import pickle
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from ribs.archives import GridArchive
from ribs.emitters import GaussianEmitter
from ribs.schedulers import Scheduler
from tqdm.auto import tqdm

from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.core.rollout import Physics, check_episode, rollout
from sigqd_utils.core.signature import channels, check_depth, sig_dim, signature
from sigqd_utils.engine.policy import HIDDEN, MLP
from sigqd_utils.envs import DEFAULT, Environment, environment
from sigqd_utils.methods import cvt
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.checks import (
    check_choice,
    check_counts,
    check_int,
    check_number,
    check_ranges,
)
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.provenance import (
    atomic_write,
    made_here,
    plain,
    record_run,
    versions,
    write_pickle,
)

KINDS = {k: NAMES[k] for k in ("me_last", "cvt_sig")}  # the paper's two
# every archive kind a run can have: the paper's two and CVT-Sig-fit (issue 37), a CVT-Sig on
# centroids fitted to a warm-up's signatures (``methods.cvt_fit``; the caller passes them)
CVT_SIG_FIT = "cvt_sig_fit"
ARCHIVE_KINDS = {**KINDS, CVT_SIG_FIT: "CVT-Sig-fit"}
# recorded only when not their defaults, so that earlier runs keep their records
EXTENSIONS = ("randomise", "max_env_steps", "env", "warm_up")
OBJECTIVES = ("mean", "sum")
HISTORY_COLUMNS = ("generation", "coverage", "num_elites", "qd_score", "objective_max",
                   "objective_mean")


@dataclass(frozen=True)
class QDConfig:
    """Settings of one QD run; the defaults are the paper's.

    Args:
        kind: "me_last", "cvt_sig" or "cvt_sig_fit" (``ARCHIVE_KINDS``).
        generations: pyribs' ask/tell rounds; batch_size offspring each.
        sigma: the Gaussian emitter's step size.
        evaluations: episodes per offspring (its objective and descriptor are their mean).
        learning_rate, threshold_min: the annealed main archive's (CMA-MAE's) settings.
        episode: "terminate" or "fixed_horizon"; objective: "mean" or "sum" of returns.
        grid_dims, grid_ranges: ME-Last's grid over the final state's two coordinates.
        centroids, cvt_samples, cvt_range: CVT-Sig's k-means on uniform samples.
        depth, sig_time, sig_basepoint: CVT-Sig's signature and its path.
        max_steps: the training episodes' TimeLimit; hidden: the MLP's widths.
        checkpoint_every: generations between checkpoints; seed: the run's seed.
        randomise: (low, high) per challenge axis for robustness-aware search; () none.
        max_env_steps: stop after the generation that reaches them (0: never).
        env: the gymnasium id.
        warm_up: CVT-Sig-fit's warm-up generations (its centroids' budget).
    """

    kind: str = "me_last"
    generations: int = 3000
    batch_size: int = 30
    sigma: float = 0.1
    evaluations: int = 3
    learning_rate: float = 0.5
    threshold_min: float = 0.0
    episode: str = "terminate"
    objective: str = "mean"
    grid_dims: tuple[int, int] = (25, 25)
    grid_ranges: tuple = environment().descriptor.ranges  # ME-Last's (x_T, θ_T) bounds
    centroids: int = 625
    cvt_samples: int = 100_000
    cvt_range: tuple[float, float] = (-1.0, 1.0)
    depth: int = 3
    sig_time: str = "fraction"  # CVT-Sig's path: signature.TIMES
    sig_basepoint: bool = True  # CVT-Sig's path: s_k - s_0 (True) or s_k
    max_steps: int = environment().horizon  # the episodes' TimeLimit in training
    hidden: tuple[int, ...] = HIDDEN
    checkpoint_every: int = 250
    seed: int = 0
    # robustness-aware search (issue 22): the objective's episodes run on physics drawn
    # uniformly from these ranges, one (low, high) per challenge axis; () = default physics
    randomise: tuple = ()
    max_env_steps: int = 0  # stop after the generation that reaches these steps; 0 = none
    # the environment (issue 17): its gymnasium id; grid_ranges, max_steps and threshold_min
    # left at CartPole's defaults become the environment's own (its descriptor bounds, its
    # horizon, one below its worst objective: the annealed archive takes a solution into an
    # empty cell only above it, and MountainCar's agents mostly score its worst, -200)
    env: str = DEFAULT
    # CVT-Sig-fit (kind cvt_sig_fit): the warm-up generations its centroids are fitted from
    warm_up: int = 0

    def __post_init__(self):
        env = environment(self.env)
        if env.id != DEFAULT:
            fields = QDConfig.__dataclass_fields__
            for name, own in (("grid_ranges", env.descriptor.ranges),
                              ("max_steps", env.horizon),
                              ("threshold_min", self.worst_objective - 1.0)):
                if getattr(self, name) == fields[name].default:
                    object.__setattr__(self, name, own)
        check_choice("archive kind", self.kind, tuple(ARCHIVE_KINDS))
        check_choice("objective", self.objective, OBJECTIVES)
        check_episode(self.episode)
        check_depth(self.depth)
        channels(self.sig_time)  # one clear error for an unknown time channel
        if not isinstance(self.sig_basepoint, (bool, np.bool_)):
            raise ValueError(f"sig_basepoint must be true or false, got {self.sig_basepoint!r}")
        for name in ("generations", "batch_size", "evaluations", "checkpoint_every",
                     "centroids", "cvt_samples", "max_steps"):
            check_int(name, getattr(self, name))
        check_int("seed", self.seed, minimum=0)
        check_number("sigma", self.sigma, 0, low_open=True)
        check_number("learning_rate", self.learning_rate, 0, 1, low_open=True)
        check_number("threshold_min", self.threshold_min)
        check_counts("grid_dims", self.grid_dims, 2)
        check_ranges("grid_ranges", self.grid_ranges, 2)
        check_ranges("cvt_range", (self.cvt_range,), 1)
        check_counts("hidden", self.hidden)
        if self.randomise != ():
            check_ranges("randomise", self.randomise, len(env.axes))
        check_int("max_env_steps", self.max_env_steps, minimum=0)
        check_int("warm_up", self.warm_up, minimum=0)
        if (self.kind == CVT_SIG_FIT) != (self.warm_up > 0):
            raise ValueError(f"warm_up (generations) is CVT-Sig-fit's and needs kind cvt_sig_fit"
                             f", and cvt_sig_fit needs warm_up >= 1; got kind {self.kind!r}, "
                             f"warm_up {self.warm_up}")

    def record(self) -> dict:
        """The settings as a population's metadata records them (``parameters``). The
        robustness-aware search's settings appear only when set, so that the records of
        runs made before they existed stay what they were."""
        record = plain(asdict(self))
        for name in EXTENSIONS:
            if getattr(self, name) == QDConfig.__dataclass_fields__[name].default:
                del record[name]
        return record

    @classmethod
    def from_record(cls, record: dict, **overrides) -> "QDConfig":
        """The settings a population's metadata records (its ``parameters``, where JSON made
        the tuples lists), with ``overrides``; keys that are not settings are ignored."""
        def tuples(v):
            return tuple(tuples(x) for x in v) if isinstance(v, list) else v
        fields = cls.__dataclass_fields__
        return cls(**dict({k: tuples(v) for k, v in record.items() if k in fields},
                          **overrides))

    @property
    def label(self) -> str:
        return ARCHIVE_KINDS[self.kind]

    @property
    def environment(self) -> Environment:
        return environment(self.env)

    @property
    def mlp(self) -> MLP:
        """The agents' MLP: the environment's observation -> hidden -> its actions."""
        env = self.environment
        return MLP(hidden=self.hidden, n_inputs=env.obs_dim, n_outputs=env.n_actions)

    @property
    def objective_bound(self) -> float:
        """The largest objective an agent can reach: the best return (CartPole's 500 per
        500 steps, so 1000 at max_steps 1000; the others' 0), once or summed."""
        env = self.environment
        return float(env.return_bounds[1] * self.max_steps / env.horizon * (
            self.evaluations if self.objective == "sum" else 1))

    @property
    def worst_objective(self) -> float:
        """The smallest objective an agent can get: the worst return, once or summed."""
        return float(self.environment.return_bounds[0] * (
            self.evaluations if self.objective == "sum" else 1))

    @property
    def qd_score_offset(self) -> float:
        """pyribs' QD score offset: the worst objective, so that every elite adds (0 for
        CartPole, whose returns are >= 0; negative returns need it)."""
        return min(self.worst_objective, 0.0)

    @property
    def measure_dim(self) -> int:
        return 2 if self.kind == "me_last" else sig_dim(
            channels(self.sig_time, self.environment), self.depth)


def generation_seed(seed: int, generation: int) -> int:
    """The rollout seed of one generation, derived from the run's seed."""
    return int(np.random.SeedSequence([seed, generation]).generate_state(1, np.uint64)[0])


def make_scheduler(config: QDConfig, centroids=None) -> Scheduler:
    mlp = config.mlp
    rng = np.random.SeedSequence(config.seed).generate_state(3)
    common = dict(solution_dim=mlp.n_params)
    if config.qd_score_offset:  # pyribs' default, 0, otherwise: CartPole's archives unchanged
        common["qd_score_offset"] = config.qd_score_offset
    if config.kind == "me_last":
        def archive(**kw):
            return GridArchive(dims=config.grid_dims, ranges=config.grid_ranges, **common, **kw)
    else:
        if centroids is None:
            raise ValueError("a CVT-Sig run needs centroids (see cvt.cvt_centroids)")
        centroids = np.asarray(centroids)
        if centroids.shape != (config.centroids, config.measure_dim):
            raise ValueError(f"centroids must have shape {(config.centroids, config.measure_dim)}"
                             f", got {centroids.shape}")

        lookup = cvt.LastLookup()

        def archive(**kw):
            return cvt.SharedLookupCVTArchive(
                centroids=centroids, ranges=[config.cvt_range] * config.measure_dim,
                lookup=lookup, **common, **kw)
    main = archive(learning_rate=config.learning_rate, threshold_min=config.threshold_min,
                   seed=int(rng[0]))
    result = archive(seed=int(rng[1]))
    emitter = GaussianEmitter(main, sigma=config.sigma, x0=np.zeros(mlp.n_params),
                              batch_size=config.batch_size, seed=int(rng[2]))
    return Scheduler(main, [emitter], result_archive=result)


def objectives_and_measures(config: QDConfig, solutions: np.ndarray, seed: int,
                            timings: dict | None = None, backend: str = "sigqd"):
    """solutions (B, n_params) -> objective (B,), measures (B, measure_dim).

    ``timings``, if given, accumulates the seconds spent in "rollouts" and "descriptors"
    and, under "env_steps", the environment steps taken; ``backend`` computes CVT-Sig's
    signatures (``core.signature.BACKENDS``). With ``config.randomise`` the objective is
    the mean return over ``evaluations`` episodes on ``randomised_physics(config, seed)``
    (one cell per episode), the descriptors still those of default CartPole.
    """
    t0 = time.perf_counter()
    mlp, env = config.mlp, config.environment
    out = rollout(mlp, solutions, Physics.default(env), rollouts=config.evaluations, seed=seed,
                  keep_paths=True, episode=config.episode, max_steps=config.max_steps)
    steps = int(out.lengths.sum())
    if config.randomise:
        drawn = rollout(mlp, solutions, randomised_physics(config, seed), rollouts=1,
                        seed=seed, episode=config.episode, max_steps=config.max_steps)
        objective, steps = aggregate(drawn.returns[:, :, 0], config.objective), \
            steps + int(drawn.lengths.sum())
    else:
        objective = aggregate(out.returns[:, 0], config.objective)
    t1 = time.perf_counter()
    measures = descriptors(config, out, backend)
    if timings is not None:
        timings["rollouts"] += t1 - t0
        timings["descriptors"] += time.perf_counter() - t1
        timings["env_steps"] = timings.get("env_steps", 0) + steps
    return objective, measures


def randomised_physics(config: QDConfig, seed: int) -> Physics:
    """The ``evaluations`` physics cells of one generation of a robustness-aware run: each
    axis uniform on its ``config.randomise`` range, drawn from the generation's ``seed``
    (every offspring meets the same cells)."""
    env = config.environment
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(2,)))
    return Physics(env=env, **{axis.name: rng.uniform(lo, hi, config.evaluations)
                               for axis, (lo, hi) in zip(env.axes, config.randomise)})


def aggregate(returns: np.ndarray, objective: str) -> np.ndarray:
    """(B, R) returns of B agents -> (B,) objective: their mean or sum over the R rollouts."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    return returns.mean(1) if objective == "mean" else returns.sum(1)


def descriptors(config: QDConfig, out, backend: str = "sigqd") -> np.ndarray:
    """Rollouts of B agents on one cell (with paths) -> (B, measure_dim) descriptors:
    mean final (x, theta) for ME-Last, mean signature for CVT-Sig (by ``backend``)."""
    if config.kind == "me_last":  # paths are padded with s_T: the last point is s_T
        # CartPole: x and theta
        return config.environment.descriptor.of(out.paths[:, 0, :, -1]).mean(axis=1)
    return signature(out.paths[:, 0], out.lengths[:, 0], config.depth, config.sig_time,
                     config.sig_basepoint, config.environment, backend=backend).mean(axis=1)


@dataclass
class RunState:
    scheduler: Scheduler
    generation: int = 0
    history: list = field(default_factory=list)
    seconds: float = 0.0
    # seconds per part of a generation: engine, descriptors (signatures), pyribs ask + tell
    timings: dict = field(default_factory=lambda: dict(rollouts=0.0, descriptors=0.0,
                                                       archive=0.0))


def resumed(ckpt: Path, config: QDConfig) -> RunState | None:
    """The run state of this checkout's own checkpoint ``ckpt`` if it was made with
    ``config``, else None (none there, or other settings: said and discarded); a corrupt
    one is one ValueError saying to delete it."""
    if not ckpt.exists():
        return None
    try:
        with open(ckpt, "rb") as f:
            saved_config, state = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError) as err:
        raise ValueError(f"checkpoint {ckpt} is corrupt ({err}); delete it to start "
                         f"over") from None
    if saved_config == config:
        return state
    changed = sorted(k for k, v in asdict(config).items() if asdict(saved_config).get(k) != v)
    tqdm.write(f"checkpoint {ckpt} was made with other settings (differ: "
               f"{', '.join(changed)}): discarded, starting from generation 0")
    return None


def evolve_one(config: QDConfig, state: RunState):
    """One generation of ``state``'s scheduler: ask, evaluate (the generation's own seed),
    tell, its timings and history row -> the result archive's stats after it."""
    t_ask = time.perf_counter()
    sols = state.scheduler.ask()
    t_eval = time.perf_counter()
    objective, measures = objectives_and_measures(
        config, sols, generation_seed(config.seed, state.generation), state.timings)
    t_tell = time.perf_counter()
    state.scheduler.tell(objective, measures)
    state.timings["archive"] += (t_eval - t_ask) + (time.perf_counter() - t_tell)
    state.generation += 1
    stats = state.scheduler.result_archive.stats
    state.history.append((state.generation, stats.coverage, stats.num_elites,
                          stats.qd_score, stats.obj_max, stats.obj_mean))
    return stats


def run(config: QDConfig, out_dir, name: str | None = None, centroids=None,
        progress: bool = True, stop_after: int | None = None,
        reuse: bool = False, keep_main: bool = True) -> Population | None:
    """Evolve one population; checkpoints, history and result go to ``out_dir``.

    Files: ``<name>.npz/.json`` (the elitist result archive as a Population),
    ``<name>_main.npz/.json`` (with ``keep_main``: the annealed main archive, whose elites
    are the last accepted solutions; ``layout.main_archive``), ``<name>_history.csv``,
    ``<name>_checkpoint.pkl`` (removed at the end), and the run record
    ``runs/<name>.json`` (wall time and its split; git-ignored).
    ``stop_after`` ends early after that many generations (to test resuming) and
    returns None. ``reuse``: load the saved result if this checkout made it with ``config``
    (``made_here``; the pipeline sets it when only figure code changed).
    """
    out_dir = Path(out_dir)
    name = name or config.kind
    if reuse and made_here(out_dir, name):
        pop = Population.saved(out_dir / name, parameters=config.record())
        if pop is not None:
            return pop
    ckpt = out_dir / layout.checkpoint(name)
    state = resumed(ckpt, config) or RunState(make_scheduler(config, centroids))
    bar = progress_bar(total=config.generations, initial=state.generation, desc=config.label,
                       disable=not progress, mininterval=1.0)
    t0 = time.perf_counter() - state.seconds
    while state.generation < config.generations and not (
            config.max_env_steps and state.timings.get("env_steps", 0) >= config.max_env_steps):
        stats = evolve_one(config, state)
        state.seconds = time.perf_counter() - t0
        bar.update(1)
        bar.set_postfix(coverage=f"{stats.coverage:.3f}", qd=f"{stats.qd_score:.0f}",
                        best=f"{stats.obj_max:.0f}", refresh=False)
        if (state.generation % config.checkpoint_every == 0
                or state.generation == config.generations):
            write_pickle(ckpt, (config, state))
        if stop_after is not None and state.generation >= stop_after:
            bar.close()
            return None
    bar.close()
    pop = result_population(config, state)
    pop.save(out_dir / name)
    if keep_main:
        result_population(config, state, "main").save(out_dir / layout.main_archive(name))
    write_history(out_dir / layout.history(name), state.history)
    split = {k: v for k, v in state.timings.items() if k != "env_steps"}
    record_run(out_dir, name, wall_seconds=state.seconds, seconds_split=split,
               env_steps=int(state.timings.get("env_steps", 0)))
    ckpt.unlink(missing_ok=True)
    return pop


ARCHIVES = ("result", "main")  # the elitist result archive (Table 1's), the annealed one


def result_population(config: QDConfig, state: RunState, archive: str = "result") -> Population:
    """The run's ``archive`` ("result": elitist, as Table 1 uses; "main": the annealed
    archive pyribs' ``scheduler.archive`` holds) as a Population."""
    check_choice("archive", archive, ARCHIVES)
    arch = state.scheduler.result_archive if archive == "result" else state.scheduler.archive
    data = arch.data()
    n = len(data["objective"])
    return Population(
        params=data["solution"], activation=np.full(n, "tanh"),
        labels=np.full(n, config.label), objective=data["objective"],
        descriptors=data["measures"],
        meta=dict(kind=config.kind, seed=config.seed, parameters=config.record(),
                  versions=versions(), generations=state.generation,
                  qd_score=float(arch.stats.qd_score), coverage=float(arch.stats.coverage),
                  **({} if archive == "result" else dict(archive=archive)),
                  **({} if not config.randomise and not config.max_env_steps else
                     dict(env_steps=int(state.timings.get("env_steps", 0))))),
        hidden=config.hidden, env=config.env)


def write_history(path, history) -> None:
    def write(tmp):
        np.savetxt(tmp, np.array(history, dtype=np.float64), delimiter=",",
                   header=",".join(HISTORY_COLUMNS), comments="", fmt="%.10g")
    atomic_write(path, write)


def load_history(path) -> dict:
    arr = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {c: arr[:, i] for i, c in enumerate(HISTORY_COLUMNS)}


def train_one(generations: int, snapshots=(), seed: int = 0, sigma: float = 0.1,
              batch_size: int = 30, evaluations: int = 3, episode: str = "terminate",
              objective: str = "mean", progress: bool = True) -> dict:
    """Improve one agent by the same Gaussian search: a one-cell pyribs archive, rollouts
    with the profile's ``episode`` protocol, scored by its ``objective``.

    Returns {generation: params (n_params,)} of the elite at each of
    ``snapshots`` (generation 0 is x0 = 0, the untrained agent).
    """
    check_int("generations", generations)
    check_episode(episode)
    aggregate(np.zeros((1, 1)), objective)  # one clear error for an unknown objective
    mlp = MLP()
    rng = np.random.SeedSequence(seed).generate_state(2)
    archive = GridArchive(solution_dim=mlp.n_params, dims=(1,), ranges=[(0.0, 1.0)],
                          seed=int(rng[0]))
    emitter = GaussianEmitter(archive, sigma=sigma, x0=np.zeros(mlp.n_params),
                              batch_size=batch_size, seed=int(rng[1]))
    scheduler = Scheduler(archive, [emitter])
    kept = {0: np.zeros(mlp.n_params)} if 0 in snapshots else {}
    for g in progress_bar(range(1, generations + 1), desc="training one agent",
                          disable=not progress):
        sols = scheduler.ask()
        out = rollout(mlp, sols, rollouts=evaluations, seed=generation_seed(seed, g),
                      episode=episode)
        scheduler.tell(aggregate(out.returns[:, 0], objective), np.zeros((len(sols), 1)))
        if g in snapshots:
            kept[g] = archive.data("solution")[0].copy()
    return kept
