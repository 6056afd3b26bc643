"""CVT-Sig-fit: CVT centroids fitted to the signatures a search reaches (docs/design.md).

The paper's CVT-Sig places its centroids by k-means on uniform samples of [-1, 1]^d; the
elites' signatures lie far outside the ball those centroids fill, so a few outer centroids
take most of them and most cells are never reached. Here the centroids are k-means on the
signatures of every offspring of a short **warm-up**: ``config.warm_up`` generations of
the paper's CVT-Sig itself (its uniform centroids, emitter and settings), on rollout seeds of
their own (``warm_up_seed``), so the main run's episodes are not replayed. The warm-up's
environment steps are returned and saved with the centroids: a run on the fitted centroids
is charged for them. A run is ``qd.run`` of a ``QDConfig(kind="cvt_sig_fit", warm_up=...)``
on ``fitted_centroids``.

k-means is scikit-learn's (one initialisation, the run's seed) with its threads pinned as
``cvt.cvt_centroids`` pins them, so the centroids are the same on every machine with two or
more cores.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from sklearn.cluster import KMeans
from threadpoolctl import threadpool_limits

from sigqd_utils.methods import cvt, qd
from sigqd_utils.plumbing.provenance import write_npz

WARM_UP = 1  # the warm-up's rollout seeds: SeedSequence([seed, WARM_UP, generation])
# a warm-up that has not found as many distinct signatures as there are centroids goes on,
# a generation at a time, up to this many times its budget (MountainCar's agents often
# share one: a car that never leaves the valley has the same path whatever its weights)
EXTEND = 4


def warm_up_seed(seed: int, generation: int) -> int:
    """The rollout seed of one warm-up generation (never one of the run's own)."""
    return int(np.random.SeedSequence([seed, WARM_UP, generation]).generate_state(
        1, np.uint64)[0])


def paper_config(config: qd.QDConfig) -> qd.QDConfig:
    """The paper's CVT-Sig of a CVT-Sig-fit run's settings (its warm-up runs it)."""
    if config.kind != qd.CVT_SIG_FIT:
        raise ValueError(f"centroids are fitted for CVT-Sig-fit: kind must be cvt_sig_fit, got "
                         f"{config.kind!r}")
    return replace(config, kind="cvt_sig", warm_up=0)


def warm_up_signatures(config: qd.QDConfig,
                       uniform_centroids: np.ndarray) -> tuple[np.ndarray, int]:
    """Every offspring's descriptor over the ``config.warm_up`` generations of the paper's
    CVT-Sig, and further generations (up to EXTEND times as many) while they hold fewer
    distinct signatures than ``config.centroids`` -> ((G x batch_size, measure_dim)
    signatures, environment steps taken). Generation g's episodes are
    ``warm_up_seed(seed, g)``'s whatever the budget, so a longer warm-up extends a shorter."""
    budget, wanted = config.warm_up, config.centroids
    config = paper_config(config)
    scheduler = qd.make_scheduler(config, uniform_centroids)
    timings = dict(rollouts=0.0, descriptors=0.0)
    found = []
    g = 0
    while g < budget or (g < EXTEND * budget
                         and len(np.unique(np.concatenate(found), axis=0)) < wanted):
        solutions = scheduler.ask()
        objective, measures = qd.objectives_and_measures(
            config, solutions, warm_up_seed(config.seed, g), timings)
        scheduler.tell(objective, measures)
        found.append(measures)
        g += 1
    return np.concatenate(found), int(timings["env_steps"])


def fit_centroids(config: qd.QDConfig,
                  uniform_centroids: np.ndarray) -> tuple[np.ndarray, int, int]:
    """CVT-Sig-fit's centroids -> ((config.centroids, measure_dim) k-means centroids of the
    warm-up's signatures, the warm-up's environment steps, its generations)."""
    signatures, steps = warm_up_signatures(config, uniform_centroids)
    distinct = len(np.unique(signatures, axis=0))
    if distinct < config.centroids:
        raise ValueError(f"the warm-up found {distinct} distinct signatures in "
                         f"{len(signatures) // config.batch_size} generations ({EXTEND} times "
                         f"its budget of {config.warm_up}), fewer than the {config.centroids} "
                         f"centroids: give it more generations (warm_up)")
    with threadpool_limits(limits=cvt.KMEANS_THREADS, user_api="openmp"):
        kmeans = KMeans(n_clusters=config.centroids, n_init=1, random_state=config.seed)
        centroids = kmeans.fit(signatures).cluster_centers_
    return (np.ascontiguousarray(centroids, dtype=np.float64), steps,
            len(signatures) // config.batch_size)


def fitted_centroids(config: qd.QDConfig, uniform_centroids: np.ndarray,
                     path) -> tuple[np.ndarray, int]:
    """``fit_centroids``, saved in ``path`` (an npz: ``centroids``, ``warm_up_env_steps``,
    ``warm_up_generations``, the generations the warm-up ran). Computed each time (a job
    fits once; a resumed one fits again, to the same centroids), so the file is only ever
    what this config makes."""
    centroids, steps, generations = fit_centroids(config, uniform_centroids)
    write_npz(Path(path), centroids=centroids, warm_up_env_steps=np.int64(steps),
              warm_up_generations=np.int64(generations))
    return centroids, steps


def saved_warm_up_steps(path) -> int:
    """The warm-up's environment steps that ``fitted_centroids`` saved in ``path``."""
    with np.load(path, allow_pickle=False) as z:
        return int(z["warm_up_env_steps"])


def occupied(pop_descriptors: np.ndarray, centroids: np.ndarray) -> int:
    """How many of ``centroids`` (C, d) hold one of the descriptors (N, d): the cells a
    population occupies (each its nearest centroid, as pyribs' CVTArchive assigns them)."""
    d = np.asarray(pop_descriptors, dtype=np.float64)
    c = np.asarray(centroids, dtype=np.float64)
    nearest = ((d[:, None, :] - c[None]) ** 2).sum(-1).argmin(1) if len(d) else np.empty(0)
    return int(len(np.unique(nearest)))
