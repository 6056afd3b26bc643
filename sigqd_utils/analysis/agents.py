"""Single agents: who is robust, and what goes with it.

An agent's robustness score is the sum of its own return grid (P, n_g, n_l) over the grid,
as a team of one. ``spearman`` and ``term_rhos`` are Spearman's rho between per-agent
quantities (``scipy.stats``): does the training objective predict robustness, does a
descriptor term go with it; step 09 puts intervals over seeds on them.
"""

from __future__ import annotations

import numpy as np
from scipy import stats as sps

from sigqd_utils.core.signature import channel_labels, labels
from sigqd_utils.envs import environment


def robustness_scores(grids) -> np.ndarray:
    """(P, n_g, n_l) return grids -> (P,) each agent's own robustness score."""
    grids = np.asarray(grids, dtype=np.float64)
    return grids.reshape(grids.shape[0], -1).sum(axis=1)


def spearman(x, y) -> float:
    """Spearman's rho of (x_i, y_i); NaN when either is constant or fewer than 3 agents."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return np.nan
    return float(sps.spearmanr(x, y).statistic)


def term_names(kind: str, parameters: dict) -> list[str]:
    """Names of a population's descriptor terms: ME-Last's final-state entries ("x_T"),
    CVT-Sig's signature words ("(θ̇, θ, t)", ``core.signature.labels``)."""
    env = environment(parameters.get("env"))
    if kind == "me_last":
        return list(env.descriptor.labels)
    return labels(int(parameters.get("depth", 3)),
                  channel_labels(env, parameters.get("sig_time", "fraction")))


def term_rhos(descriptors, scores) -> np.ndarray:
    """Spearman's rho of every descriptor term (P, d) with the agents' robustness scores
    (P,) -> (d,); NaN for a constant term."""
    ranks = sps.rankdata(np.asarray(descriptors, dtype=np.float64), axis=0)
    target = sps.rankdata(np.asarray(scores, dtype=np.float64))
    ranks, target = ranks - ranks.mean(axis=0), target - target.mean()
    den = np.sqrt((ranks ** 2).sum(axis=0) * (target ** 2).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, ranks.T @ target / np.where(den > 0, den, 1), np.nan)
