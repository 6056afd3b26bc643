"""Teams: the joint robustness of k agents of a population.

A team's joint robustness is the sum over the grid's cells of its best member's mean
return there (``robustness.summarize`` of the team). Choosing the best team of k is
maximum coverage with values, a facility-location problem: the set function is
monotone and submodular for returns >= 0 (CartPole's are), so the greedy team (each
step adds the agent that raises the sum most, the lowest index on ties) is within
(1 - 1/e) of the optimum for every k (Nemhauser, Wolsey and Fisher, 1978). ``exact``
finds the optimum by exhausting all teams of k <= 3, to show how far greedy is from it.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd

from sigqd_utils.analysis.stats import RL_RESAMPLES, stratified_resamples
from sigqd_utils.plumbing.checks import check_int

GUARANTEE = 1 - 1 / np.e  # greedy's share of the optimum, at least, for every k
EXACT_MAX_K = 3  # exhaustive search up to this team size
SHARES = (0.9, 0.99)  # "agents needed for this share of the joint robustness"


def _flat(grids) -> np.ndarray:
    grids = np.asarray(grids, dtype=np.float64)
    if grids.ndim != 3 or grids.shape[0] == 0:
        raise ValueError(f"return grids must have shape (P >= 1, n_g, n_l), got {grids.shape}")
    if (grids < 0).any():
        raise ValueError("team search needs returns >= 0 (its guarantee does); shift them")
    return grids.reshape(grids.shape[0], -1)


def score(grids, team) -> float:
    """Joint robustness of the agents ``team`` (indices) of return grids (P, n_g, n_l)."""
    return float(_flat(grids)[np.asarray(team, dtype=np.int64)].max(axis=0).sum())


def greedy(grids, k_max: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The greedy teams of return grids (P, n_g, n_l): (order (k,), scores (k,)), the team of
    k being ``order[:k]`` with joint robustness ``scores[k - 1]``. Stops at ``k_max``
    agents or when the team's joint return grid is the population's (no agent adds)."""
    flat = _flat(grids)
    k_max = flat.shape[0] if k_max is None else min(check_int("k_max", k_max), flat.shape[0])
    full = flat.max(axis=0).sum()
    best = np.full(flat.shape[1], -np.inf)
    order, scores = [], []
    while len(order) < k_max and (not scores or scores[-1] < full):
        gains = np.maximum(flat, best).sum(axis=1)
        agent = int(np.argmax(gains))
        order.append(agent)
        best = np.maximum(best, flat[agent])
        scores.append(float(best.sum()))
    return np.array(order, dtype=np.int64), np.array(scores)


def exact(grids, k: int, chunk: int = 4096) -> tuple[np.ndarray, float]:
    """The best team of ``k`` <= EXACT_MAX_K agents by exhausting all C(P, k) teams ->
    (team (k,), joint robustness); ties go to the lexicographically first team."""
    flat = _flat(grids)
    k = check_int("k", k)
    if k > EXACT_MAX_K:
        raise ValueError(f"exact team search is exhaustive up to k = {EXACT_MAX_K}, got {k}")
    n = flat.shape[0]
    if k >= n:
        return np.arange(n), float(flat.max(axis=0).sum())
    best_team, best_score = None, -np.inf
    for head in combinations(range(n), k - 1):  # every team: a head of k - 1, then one more
        base = flat[list(head)].max(axis=0) if head else np.full(flat.shape[1], -np.inf)
        start = head[-1] + 1 if head else 0
        for lo in range(start, n, chunk):
            sums = np.maximum(flat[lo:lo + chunk], base).sum(axis=1)
            i = int(np.argmax(sums))
            if sums[i] > best_score:
                best_team, best_score = (*head, lo + i), float(sums[i])
    return np.array(best_team, dtype=np.int64), best_score


def curve(grids, k_max: int) -> pd.DataFrame:
    """Rows k = 1 .. ``k_max``: greedy's score (a team that covers the population's joint
    return grid keeps its score for larger k) and, for k <= EXACT_MAX_K, the exact optimum ->
    columns ``k, robustness_score, method, team`` (members' indices, space-separated)."""
    order, scores = greedy(grids, k_max)
    rows = []
    for k in range(1, check_int("k_max", k_max) + 1):
        i = min(k, len(order)) - 1
        rows.append((k, scores[i], "greedy", " ".join(map(str, order[:i + 1]))))
        if k <= EXACT_MAX_K:
            team, best = exact(grids, k)
            rows.append((k, best, "exact", " ".join(map(str, team))))
    return pd.DataFrame(rows, columns=["k", "robustness_score", "method", "team"])


def needed(scores, full: float, share: float) -> int:
    """The fewest agents whose greedy team reaches ``share`` of ``full`` joint robustness
    (scores: greedy's, k = 1, 2, ...)."""
    scores = np.asarray(scores, dtype=np.float64)
    reached = np.flatnonzero(scores >= share * full - 1e-9 * abs(full))
    return int(reached[0]) + 1 if reached.size else len(scores)


def rl_bootstrap(grids, labels, k_max: int, resamples: int = RL_RESAMPLES,
                 seed: int = 0) -> np.ndarray:
    """Greedy team scores of RL pools resampled per method with replacement, as
    ``stats.rl_bootstrap`` resamples them -> (resamples, k_max); a resample's repeated
    agents count once (a team of k holds k distinct agents, fewer when it covers all)."""
    grids = np.asarray(grids, dtype=np.float64)
    out = np.empty((resamples, check_int("k_max", k_max)))
    for b, idx in enumerate(stratified_resamples(labels, resamples, seed)):
        _, scores = greedy(grids[np.unique(idx)], k_max)
        out[b] = np.concatenate([scores, np.full(k_max - len(scores), scores[-1])])
    return out
