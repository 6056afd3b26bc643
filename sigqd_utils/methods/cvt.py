"""The paper's CVT: centroids by k-means on uniform samples of the signatures' range
(``cvt_centroids``, pinned to two threads), and the CVT archive a run's two archives
share their nearest-centroid lookups through (``SharedLookupCVTArchive``). CVT-Sig-fit's
centroids, fitted to signatures, are ``methods.cvt_fit``'s.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from ribs.archives import CVTArchive, k_means_centroids
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from sigqd_utils.plumbing.provenance import write_npy

# sklearn's k-means adds its threads' partial sums in the order they finish: two threads'
# sum is the same either way, one thread's or three's is another: the centroids are two's
KMEANS_THREADS = 2


def cvt_centroids(config, path=None, progress: bool = True) -> np.ndarray:
    """(centroids, measure_dim) k-means centroids of a ``qd.QDConfig``'s uniform samples of
    its CVT range, loaded from ``path`` or built and saved."""
    shape = (config.centroids, config.measure_dim)
    if path is not None and Path(path).exists():
        try:
            c = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise ValueError(f"centroid file {path} is unreadable ({err}); delete it to "
                             f"rebuild") from None
        if c.shape != shape:
            raise ValueError(f"centroid file {path} has shape {c.shape}, expected {shape} "
                             f"for {config.centroids} centroids of depth-{config.depth} "
                             f"signatures; delete it to rebuild")
        return c
    if progress:
        tqdm.write(f"k-means: {config.centroids} centroids from {config.cvt_samples} uniform "
                   f"samples in [-1, 1]^{config.measure_dim} (once per profile)...")
    with threadpool_limits(limits=KMEANS_THREADS, user_api="openmp"):
        c, _ = k_means_centroids(centroids=config.centroids,
                                 ranges=[config.cvt_range] * shape[1],
                                 samples=config.cvt_samples, seed=config.seed)
    if path is not None:
        write_npy(path, c)
    return c


@dataclass
class LastLookup:
    """The last batch of measures a run's CVT archives looked up, and its centroid indices."""

    measures: np.ndarray | None = None
    indices: np.ndarray | None = None


class SharedLookupCVTArchive(CVTArchive):
    """pyribs' ``CVTArchive`` whose ``index_of`` reuses the answer for the batch of
    measures it was last asked (by it or by the archive it shares ``lookup`` with): a run's
    main and result archives have the same centroids and are told the same batch each
    generation, and a kd-tree query among 625 centroids in 399 dimensions (Acrobot's) takes
    about 3 ms, most of pyribs' time in a CVT-Sig run. The same query, the same indices."""

    def __init__(self, *, lookup: LastLookup, **kwargs):
        super().__init__(**kwargs)
        self._lookup = lookup

    def index_of(self, measures) -> np.ndarray:
        measures = np.asarray(measures, dtype=self.dtypes["measures"])
        last = self._lookup
        if last.measures is None or not np.array_equal(last.measures, measures):
            last.indices = super().index_of(measures)  # checks shape and finiteness first
            last.measures = measures.copy()
        return last.indices.copy()
