"""Seed studies: ME-Last and CVT-Sig rerun with other seeds, each with its return grids.

A study is a list of seeds at one profile's settings (those of steps 02, 03 and
05). Each (seed, population) is one independent job on an Executor (local
processes or a Dask cluster, see ``parallel``): build the seed's own CVT
centroids (CVT-Sig; seeded k-means, cached), evolve the population with that
seed (one task), roll its agents out on the robustness grid (tasks of
AGENTS_PER_TASK agents, so that the study's last tasks are short and no worker
waits long for another at the end). A job writes its files atomically into
``<study_dir>/seed_<k>/``:

    me_last.npz/.json, me_last_history.csv       the population (``qd.run``)
    cvt_sig.npz/.json, cvt_sig_history.csv, cvt_centroids.npy
    <kind>_return_grids.npz/.json                (P, n_g, n_l) return grids, the job's settings
    runs/<kind>_return_grids.json                the job's seconds (git-ignored): written
                                                 last, the job's done marker

A killed study resumes: finished jobs are skipped, an interrupted QD run goes on
from its checkpoint, a finished one is reused (its robustness tasks run again). A
fresh clone has the results but no run records, so it recomputes every job and the
pipeline compares them with the committed ones. The profile's own seed is its main
run, read from ``data/<profile>/`` (steps 02, 03, 05), never recomputed. Robustness
episodes use the profile's seed for every study seed (common random numbers, as all
agents meet the same starts), so seeds differ only by their QD run.
"""

from __future__ import annotations

import os
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np
import pandas as pd

from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.envs import DEFAULT, environment
from sigqd_utils.evaluation.robustness import (
    CARTPOLE_RANGES,
    Grid,
    challenge_grid,
    evaluate_population,
    load_return_grids,
)
from sigqd_utils.evaluation.table import table1
from sigqd_utils.methods import cvt, cvt_fit, qd
from sigqd_utils.plumbing import layout, lock
from sigqd_utils.plumbing.checks import check_int
from sigqd_utils.plumbing.parallel import scheduler_address
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.progress import grow
from sigqd_utils.plumbing.provenance import (
    made_here,
    plain,
    read_run,
    record_run,
    versions,
    write_json,
    write_npz_compressed,
)

KINDS = tuple(qd.KINDS)  # ("me_last", "cvt_sig")
FIT = qd.CVT_SIG_FIT  # its jobs are step 10's (issue 37), every seed one
LABELS = qd.ARCHIVE_KINDS  # kind -> label


class StudyError(Exception):
    """Jobs that failed, each with its seed, population and traceback."""


ROBUSTNESS_KEYS = ("rollouts", "grid_shape", "gravity_range", "pole_length_range")


def robustness_settings(robustness) -> dict:
    """Step 05's settings as a params file gives them (``robustness:``), checked: a mapping
    of ROBUSTNESS_KEYS; those missing take StudySettings' defaults."""
    if not isinstance(robustness, dict) or set(robustness) - set(ROBUSTNESS_KEYS):
        raise ValueError(f"robustness must be a mapping of {', '.join(ROBUSTNESS_KEYS)}, "
                         f"got {robustness!r}")
    fields = StudySettings.__dataclass_fields__
    return {k: robustness.get(k, fields[k].default) for k in ROBUSTNESS_KEYS}


@dataclass(frozen=True)
class StudySettings:
    """What every seed shares: the environment, the QD settings of steps 02/03
    (``QDConfig`` fields other than kind, seed and env), the protocol, and the robustness
    grid of step 05 (CartPole's ranges as the paper's names give them; every other
    environment's grid has its own axes' ranges, ``envs``)."""

    seed: int = 0  # the profile's own seed: its main run is this seed's result
    env: str = DEFAULT
    episode: str = "terminate"
    objective: str = "mean"
    me_last: dict = field(default_factory=dict)  # e.g. {"generations": 3000}
    cvt_sig: dict = field(default_factory=dict)  # e.g. {"generations": 3000, "cvt_samples": ...}
    # CVT-Sig-fit's (issue 37; step 10 runs it): cvt_sig's settings and ``warm_up``; {}: none
    cvt_sig_fit: dict = field(default_factory=dict)
    rollouts: int = 10
    grid_shape: tuple[int, int] = (20, 20)
    gravity_range: tuple[float, float] = CARTPOLE_RANGES["gravity_range"]
    pole_length_range: tuple[float, float] = CARTPOLE_RANGES["pole_length_range"]

    def __post_init__(self):
        check_int("seed", self.seed, minimum=0)
        environment(self.env)  # one clear error for an unknown environment
        check_int("rollouts", self.rollouts)
        if isinstance(self.grid_shape, list):
            object.__setattr__(self, "grid_shape", tuple(self.grid_shape))
        for kind in (*KINDS, FIT):
            if not isinstance(getattr(self, kind), dict):
                raise ValueError(f"study settings for {kind} must be a mapping of QD "
                                 f"settings, got {getattr(self, kind)!r}")
            if kind in KINDS or self.cvt_sig_fit:
                self.config(kind, self.seed)  # one clear error for a bad QD setting
        _ = self.grid  # and for a bad grid

    @classmethod
    def from_parameters(cls, params: dict) -> "StudySettings":
        """The settings of step 07's parameters (as the pipeline injects them)."""
        return cls(seed=params["seed"], env=params.get("env", DEFAULT),
                   episode=params["episode"], objective=params["objective"],
                   me_last=params["me_last"], cvt_sig=params["cvt_sig"],
                   cvt_sig_fit=params.get("cvt_sig_fit", {}),
                   **robustness_settings(params["robustness"]))

    @property
    def grid(self) -> Grid:
        return challenge_grid(self.grid_shape, self.env, self.gravity_range,
                              self.pole_length_range)

    def config(self, kind: str, seed: int) -> qd.QDConfig:
        """The ``QDConfig`` of ``kind`` for study seed ``seed`` (CVT-Sig-fit's: CVT-Sig's
        settings and its own)."""
        extra = dict(getattr(self, kind)) if kind != FIT else {**self.cvt_sig, **self.cvt_sig_fit}
        unknown = (set(extra) - set(qd.QDConfig.__dataclass_fields__)) | (
            set(extra) & {"kind", "seed", "env"})
        if unknown:
            raise ValueError(f"study settings for {kind}: unknown or reserved QD settings "
                             f"{sorted(unknown)}")
        return qd.QDConfig(kind=kind, seed=seed, episode=self.episode, objective=self.objective,
                           env=self.env, **extra)

    def job_record(self, kind: str, seed: int) -> dict:
        """What a job's result depends on (stored with it; a mismatch reruns the job)."""
        return dict(qd=self.config(kind, seed).record(), rollouts=self.rollouts,
                    grid=self.grid.record(), robustness_seed=self.seed,
                    episode=self.episode)


def check_seeds(seeds) -> list[int]:
    """A non-empty list of distinct non-negative integers, or one ValueError naming the problem."""
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
        raise ValueError(f"seeds must be a list of integers, e.g. [0, 1, 2], got {seeds!r}")
    seeds = list(seeds)
    if not seeds:
        raise ValueError("seeds is empty: give at least one seed, e.g. [0, 1, 2]")
    out = [check_int(f"seeds[{i}]", s, minimum=0) for i, s in enumerate(seeds)]
    dup = sorted({s for s in out if out.count(s) > 1})
    if dup:
        raise ValueError(f"seeds must be distinct; repeated: {dup}")
    return out


def seed_dir(study_dir, seed: int) -> Path:
    return Path(study_dir) / f"seed_{seed}"


def return_grids_path(study_dir, seed: int, kind: str) -> Path:
    return seed_dir(study_dir, seed) / layout.job_return_grids(kind)


def is_done(settings: StudySettings, study_dir, seed: int, kind: str) -> bool:
    """True if this checkout ran the job with these settings and its return grids are there."""
    path = return_grids_path(study_dir, seed, kind)
    record = read_run(path.parent, path.name) or {}
    return record.get("job") == settings.job_record(kind, seed) and all(
        path.with_suffix(ext).exists() for ext in (".npz", ".json"))


AGENTS_PER_TASK = 32  # a job's robustness runs as tasks of this many agents (load balance)


def run_job(settings: StudySettings, kind: str, seed: int, study_dir,
            threads: int | None = None, data_dir=None) -> dict:
    """One (seed, population), here: centroids, QD run, return grids -> timings (s).

    ``threads``: numba threads for this job (local pools run one job per core).
    """
    evolved = evolve(settings, kind, seed, study_dir, threads, data_dir)
    grids, seconds = evaluate_agents(settings, kind, seed, study_dir, 0, evolved["agents"], threads)
    return save_job(settings, kind, seed, study_dir, evolved, [grids], seconds, threads)


def evolve(settings: StudySettings, kind: str, seed: int, study_dir,
           threads: int | None = None, data_dir=None) -> dict:
    """A job's first task: its CVT centroids (CVT-Sig: uniform; CVT-Sig-fit: fitted to a
    warm-up on the uniform ones of the seed's CVT-Sig in ``data_dir``) and QD run, saved in
    its seed's folder -> its seconds and agents. A population this checkout's QD run made
    with these settings (it has its run record) is reused: a study killed during robustness
    tasks does not evolve again."""
    set_threads(threads)
    out = seed_dir(study_dir, seed)
    config = settings.config(kind, seed)
    t0 = time.perf_counter()
    pop = Population.saved(out / kind, parameters=config.record()) \
        if made_here(out, kind) else None
    centroids = None
    if kind == "cvt_sig" and pop is None:
        centroids = cvt.cvt_centroids(config, out / layout.CENTROIDS, progress=False)
    if kind == FIT and pop is None:
        centroids, warm_up_steps = fitted(settings, seed, out, data_dir)
    elif kind == FIT:  # its run is reused: the warm-up it was charged, as its job saved it
        warm_up_steps = cvt_fit.saved_warm_up_steps(out / layout.FIT_CENTROIDS)
    t1 = time.perf_counter()
    # the main archive is kept by the main steps only (issue 11's population switch)
    pop = pop or qd.run(config, out, name=kind, centroids=centroids, progress=False,
                        keep_main=False)
    t2 = time.perf_counter()
    run = read_run(out, kind)
    split = run["seconds_split"]
    steps = dict(env_steps=dict(warm_up=warm_up_steps, run=run["env_steps"])) \
        if kind == FIT else {}
    return dict(agents=len(pop), centroids=t1 - t0, evolution=t2 - t1,
                evolution_rollouts=split["rollouts"],
                evolution_descriptors=split["descriptors"], evolution_pyribs=split["archive"],
                **steps)


def fitted(settings: StudySettings, seed: int, out, data_dir) -> tuple[np.ndarray, int]:
    """CVT-Sig-fit's centroids of one seed (``cvt_fit.fitted_centroids``, saved in ``out``),
    fitted on the uniform centroids of the seed's CVT-Sig run (its file in ``data_dir``, or
    built as it built them) -> (centroids, the warm-up's environment steps)."""
    uniform_file = seed_folder(settings, seed, data_dir) / layout.CENTROIDS
    paper = settings.config("cvt_sig", seed)
    uniform = cvt.cvt_centroids(paper, uniform_file if uniform_file.exists() else None,
                               progress=False)
    return cvt_fit.fitted_centroids(settings.config(FIT, seed), uniform,
                                    Path(out) / layout.FIT_CENTROIDS)


def evaluate_agents(settings: StudySettings, kind: str, seed: int, study_dir, start: int,
                   stop: int, threads: int | None = None) -> tuple[np.ndarray, float]:
    """A robustness task: agents start:stop of an evolved job on the grid ->
    ((stop - start, n_g, n_l) return grids, seconds). Every agent meets the same starts, so
    the tasks' return grids, concatenated, are the whole population's."""
    set_threads(threads)
    t0 = time.perf_counter()
    pop = Population.load(seed_dir(study_dir, seed) / kind).subset(slice(start, stop))
    grids = evaluate_population(pop, settings.grid, settings.rollouts, seed=settings.seed,
                              episode=settings.episode)
    return grids, time.perf_counter() - t0


def save_job(settings: StudySettings, kind: str, seed: int, study_dir, evolved: dict, return_grids,
             robustness: float, threads: int | None) -> dict:
    """A job's return grids (its tasks', in agent order) and records -> its timings."""
    seconds = {k: v for k, v in evolved.items() if k not in ("agents", "env_steps")}
    seconds["robustness"] = robustness
    path = return_grids_path(study_dir, seed, kind)
    job = settings.job_record(kind, seed)
    steps = {k: evolved[k] for k in ("env_steps",) if k in evolved}  # CVT-Sig-fit's
    arrays = {layout.GRIDS_KEY: np.concatenate(return_grids)}
    write_npz_compressed(path.with_suffix(".npz"), **arrays)
    write_json(path.with_suffix(".json"), dict(job=job, agents=evolved["agents"],
                                               versions=versions(), **steps))
    record_run(path.parent, path.name, job=job, seconds=seconds, threads=threads)  # done marker
    return dict(seed=seed, kind=kind, **seconds)


def set_threads(threads: int | None) -> None:
    """numba's threads in this process (None: leave them)."""
    if threads is not None:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def local_threads(scheduler: str | None, workers: int | None) -> int | None:
    """Numba threads per job: one core's share on a local pool; a Dask worker's own default."""
    if scheduler_address(scheduler):
        return None
    return max(1, (os.cpu_count() or 1) // (workers or os.cpu_count() or 1))


def check_main_run(settings: StudySettings, data_dir) -> None:
    """The profile's own run (seed ``settings.seed``) must exist and match the settings."""
    data_dir = Path(data_dir)
    for kind in KINDS:
        pop = Population.load(data_dir / kind)  # a clear error when missing or corrupt
        made = plain(pop.meta.get("parameters", {}))
        want = settings.config(kind, settings.seed).record()
        diff = sorted(k for k in set(made) | set(want) if made.get(k) != want.get(k))
        if diff:
            raise ValueError(f"{data_dir / kind}.json was made with other settings than the "
                             f"study's (differ: {', '.join(diff)}): rerun its step "
                             f"(make reproduce) or fix the study's settings")
    _, grid = load_return_grids(data_dir / layout.RETURN_GRIDS)
    if grid != settings.grid:
        raise ValueError(f"{data_dir / layout.RETURN_GRIDS}.npz uses grid {grid}, the study "
                         f"{settings.grid}: rerun 05_robustness")


def run(settings: StudySettings, seeds, study_dir, data_dir, executor=None,
        threads: int | None = None, progress: bool = True, kinds=KINDS) -> list[dict]:
    """Compute every (seed, population) job not yet done; returns the timings of those run.

    The profile's own seed of ME-Last and CVT-Sig comes from ``data_dir`` (checked, not
    recomputed); ``kinds`` may name CVT-Sig-fit (``FIT``), whose every seed is a job.
    ``executor``: a concurrent.futures Executor (None: here, one job after another).
    Failed jobs are collected and reported together (StudyError) after the others
    finish, so a rerun only redoes those. Holds the profile's lock (``plumbing.lock``).
    """
    seeds = check_seeds(seeds)  # bad input: one error, and nothing written, not even a lock
    if settings.seed in seeds:
        check_main_run(settings, data_dir)
    with lock.holding(layout.lock_folder(study_dir), "seed study"):
        return _run(settings, seeds, study_dir, data_dir, executor, threads, progress, kinds)


def _run(settings, seeds, study_dir, data_dir, executor, threads, progress,
         kinds) -> list[dict]:
    """Each job's ``evolve`` task, then (when it has finished) its ``evaluate_agents`` tasks
    of AGENTS_PER_TASK agents, all on ``executor``; a job is saved when its last task is in.
    Short last tasks keep every worker busy to the end."""
    jobs = [(s, k) for s in seeds for k in kinds if s != settings.seed or k not in KINDS]
    todo = [(s, k) for s, k in jobs if not is_done(settings, study_dir, s, k)]
    done, failures = [], {}
    # tasks: the QD runs first, each run's robustness tasks counted once it has finished
    bar = progress_bar(total=len(todo), desc="seed study", unit="task", disable=not progress)
    saved = len(jobs) - len(todo)
    submit = executor.submit if executor is not None else _run_here
    evolved, return_grids, robustness = {}, {}, {}
    pending = {submit(evolve, settings, k, s, study_dir, threads, data_dir): (s, k, None)
               for s, k in todo}
    while pending:
        finished, _ = wait(pending, return_when=FIRST_COMPLETED)
        for fut in finished:
            s, k, start = pending.pop(fut)
            bar.update(1)
            if (s, k) in failures:
                continue
            try:
                res = fut.result()
            except Exception as err:  # noqa: BLE001 (reported with its seed and traceback)
                failures[s, k] = (f"seed {s} {LABELS[k]}: {type(err).__name__}: {err}\n"
                                  + "".join(traceback.format_exception(err)))
                continue
            if start is None:  # evolved: its robustness tasks
                evolved[s, k], return_grids[s, k], robustness[s, k] = res, {}, 0.0
                starts = range(0, max(res["agents"], 1), AGENTS_PER_TASK)  # 0 agents: its error
                grow(bar, len(starts))
                for a in starts:
                    b = min(a + AGENTS_PER_TASK, res["agents"])
                    pending[submit(evaluate_agents, settings, k, s, study_dir, a, b,
                                   threads)] = (s, k, a)
                continue
            return_grids[s, k][start], robustness[s, k] = res[0], robustness[s, k] + res[1]
            if sum(len(f) for f in return_grids[s, k].values()) < evolved[s, k]["agents"]:
                continue
            parts = return_grids[s, k]
            res = save_job(settings, k, s, study_dir, evolved[s, k],
                           [parts[a] for a in sorted(parts)], robustness[s, k], threads)
            done.append(res)
            bar.set_postfix_str(f"{saved + len(done)} of {len(jobs)} jobs; seed {s} {LABELS[k]} "
                                f"in {res['evolution'] + res['robustness']:.0f} s", refresh=False)
    bar.close()
    if failures:
        raise StudyError(f"{len(failures)} of {len(todo)} seed-study jobs failed (the others "
                         f"are saved; rerun to retry these):\n" + "\n".join(failures.values()))
    return done


def _run_here(fn, *args) -> Future:
    """fn(*args) in this process, as a finished Future (result or exception)."""
    future = Future()
    try:
        future.set_result(fn(*args))
    except Exception as err:  # noqa: BLE001 (the caller reports it)
        future.set_exception(err)
    return future


def seed_folder(settings: StudySettings, seed: int, data_dir) -> Path:
    """Where seed ``seed``'s plain runs are: the profile's folder for its own seed, else the
    seed study's folder of that seed."""
    data_dir = Path(data_dir)
    return data_dir if seed == settings.seed else seed_dir(data_dir / layout.SEEDS, seed)


def load_seed(settings: StudySettings, seed: int, study_dir, data_dir) -> dict:
    """{kind: (Population, (P, n_g, n_l) return grids)} of one study seed."""
    if seed == settings.seed:
        return_grids, _ = load_return_grids(Path(data_dir) / layout.RETURN_GRIDS)
        return {k: (Population.load(Path(data_dir) / k), return_grids[k]) for k in KINDS}
    out = {}
    for kind in KINDS:
        if not is_done(settings, study_dir, seed, kind):
            raise ValueError(f"seed {seed} of the study has no finished {NAMES[kind]} job "
                             f"in {seed_dir(study_dir, seed)}: run the study first")
        with np.load(return_grids_path(study_dir, seed, kind).with_suffix(".npz")) as z:
            out[kind] = (Population.load(seed_dir(study_dir, seed) / kind), z[layout.GRIDS_KEY])
    return out


def seed_table(settings: StudySettings, seeds, study_dir, data_dir):
    """Table 1 of every seed -> (DataFrame with columns seed, population, Table 1 columns;
    {kind: (n_seeds, n_g, n_l) joint return grids})."""
    rows, joints = [], {k: [] for k in KINDS}
    for s in check_seeds(seeds):
        runs = load_seed(settings, s, study_dir, data_dir)
        t = table1({k: p for k, (p, _) in runs.items()}, {k: f for k, (_, f) in runs.items()})
        rows.append(t.reset_index().assign(seed=s))
        for k, (_, grids) in runs.items():
            joints[k].append(grids.max(axis=0))
    table = pd.concat(rows, ignore_index=True)
    table = table[["seed"] + [c for c in table.columns if c != "seed"]]
    return table, {k: np.stack(v) for k, v in joints.items()}


def timings(settings: StudySettings, seeds, study_dir) -> pd.DataFrame:
    """Seconds per job this checkout ran (centroids, evolution and its split, robustness),
    from the jobs' run records; the profile's own seed is not a job."""
    rows = []
    for s in check_seeds(seeds):
        for kind in KINDS:
            path = return_grids_path(study_dir, s, kind)
            info = read_run(path.parent, path.name)
            if s != settings.seed and info is not None:
                agents = Population.load(seed_dir(study_dir, s) / kind).params.shape[0]
                rows.append(dict(seed=s, population=NAMES[kind], agents=agents,
                                 threads=info["threads"], **info["seconds"]))
    return pd.DataFrame(rows)
