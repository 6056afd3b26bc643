"""Robustness profiles and scores (paper, section 4; DESIGN.md, Table 1).

An agent's robustness profile is its mean return on every cell of a grid of
modified environments, gravity x pole length (full length). A population's
joint profile is the cell-wise best over its agents; the robustness score is
its sum over cells and the average reward its mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .policy import MLP
from .rollout import Physics, check_episode, rollout


@dataclass(frozen=True)
class Grid:
    """Cell centres of a regular grid over gravity (m/s^2) x full pole length (m)."""

    gravity: tuple[float, float] = (0.0, 100.0)
    pole_length: tuple[float, float] = (0.0, 10.0)
    shape: tuple[int, int] = (20, 20)

    def __post_init__(self):
        shape = tuple(int(n) for n in self.shape)
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"grid shape must be two integers >= 1, got {self.shape}")
        for name in ("gravity", "pole_length"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"grid {name} range must have low < high, got {(lo, hi)}")
        object.__setattr__(self, "shape", shape)

    @property
    def gravity_centres(self) -> np.ndarray:
        lo, hi = self.gravity
        return lo + (np.arange(self.shape[0]) + 0.5) * (hi - lo) / self.shape[0]

    @property
    def pole_length_centres(self) -> np.ndarray:
        lo, hi = self.pole_length
        return lo + (np.arange(self.shape[1]) + 0.5) * (hi - lo) / self.shape[1]

    def physics(self) -> Physics:
        """All cells, gravity-major: cell (i, j) is entry i * shape[1] + j."""
        g, length = np.meshgrid(self.gravity_centres, self.pole_length_centres, indexing="ij")
        return Physics(gravity=g.ravel(), pole_length=length.ravel())


def profiles(mlp: MLP, params, grid: Grid, rollouts: int = 10, seed: int = 0,
             episode: str = "terminate") -> np.ndarray:
    """Mean return of every agent on every cell: params (P, n_params) -> (P, *grid.shape)."""
    check_episode(episode)
    params = np.asarray(params)
    if params.ndim == 2 and params.shape[0] == 0:
        raise ValueError("the population is empty: profiles need at least one agent")
    out = rollout(mlp, params, grid.physics(), rollouts=rollouts, seed=seed, episode=episode)
    return out.returns.mean(axis=2).reshape(-1, *grid.shape)


def contributing(fit: np.ndarray) -> np.ndarray:
    """Indices of a smallest-by-greedy set of agents whose cell-wise max is the joint profile.

    Repeatedly takes the agent attaining the joint maximum in most uncovered
    cells (the lowest index on ties) until every cell is covered.
    """
    flat = fit.reshape(fit.shape[0], -1)
    best = flat == flat.max(axis=0)
    uncovered = np.ones(flat.shape[1], dtype=bool)
    chosen = []
    while uncovered.any():
        gains = (best & uncovered).sum(axis=1)
        agent = int(np.argmax(gains))
        chosen.append(agent)
        uncovered &= ~best[agent]
    return np.array(chosen, dtype=np.int64)


def summarize(fit) -> dict:
    """fit (P, n_g, n_l) -> joint profile, robustness score, average reward, contributors."""
    fit = np.asarray(fit, dtype=np.float64)
    if fit.ndim != 3 or fit.shape[0] == 0 or fit.shape[1] * fit.shape[2] == 0:
        raise ValueError(f"fit must have shape (P >= 1, n_g >= 1, n_l >= 1), got {fit.shape}")
    joint = fit.max(axis=0)
    return {"joint": joint, "robustness_score": float(joint.sum()),
            "average_reward": float(joint.mean()), "contributing": contributing(fit)}
