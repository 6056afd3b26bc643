"""What a robustness challenge leaves agents to decide (docs/design.md, "A
challenge that can tell populations apart"): floors, ceilings, deciding cells, the
gap-closed score, and grids calibrated from reference controllers.

Per cell of a grid (arrays (n_0, n_1) of mean returns):

- ``floor``: the floor policy's return (``references.FLOORS``: doing nothing, or random);
- ``ceiling``: the best return known there (any agent of any population and seed, the
  reference controllers, the positive controls);
- a cell *decides* when ``ceiling - floor > DECIDING * span`` (span: the environment's
  return bounds' width): elsewhere every agent gets what doing nothing gets;
- a population's **gap closed** = Σ (joint − floor)⁺ / Σ (ceiling − floor) over the
  deciding cells: 0 is the floor everywhere, 1 the best known everywhere.

``calibrate`` chooses a grid's two ranges from the floor and the references alone (never
from the compared populations): over a search grid reaching ``SEARCH_FACTOR`` times each
axis's default, the largest rectangle of its cells that holds the default's cell with at
most ``DEAD_MAX`` of its cells *dead* (every reference within ``DECIDING * span`` of the
floor) and at most ``FREE_MAX`` *free* (the floor solves); ties go to more deciding cells,
then to the rectangle nearest the axes' origin.
"""

from __future__ import annotations

import numpy as np

from sigqd_utils.envs import Environment, environment
from sigqd_utils.evaluation.robustness import Grid

DECIDING = 0.05  # of the return span: a cell decides when the ceiling clears the floor by more
DEAD_MAX = 0.10  # a calibrated grid's largest share of cells every reference leaves at the floor
FREE_MAX = 0.10  # its largest share of cells the floor policy solves
SEARCH_FACTOR = 10.0  # the search grid reaches from 0 to this many times each axis's default
SEARCH_SHAPE = (15, 15)  # its cells (15 along an axis: the default is the second's centre)


def span(env: str | Environment) -> float:
    """The width of one episode's returns, best minus worst."""
    worst, best = environment(env).return_bounds
    return float(best - worst)


def deciding(floor, ceiling, env: str | Environment) -> np.ndarray:
    """Cells where the ceiling clears the floor by more than ``DECIDING`` of the span -> bool."""
    return np.asarray(ceiling) - np.asarray(floor) > DECIDING * span(env)


def gap_closed(joint, floor, ceiling, env: str | Environment) -> np.ndarray:
    """Joint return grids (..., n_0, n_1) -> (...,) their share of the gap between floor and
    ceiling over the deciding cells (NaN where no cell decides)."""
    joint, floor, ceiling = (np.asarray(a, dtype=np.float64) for a in (joint, floor, ceiling))
    if joint.shape[-2:] != floor.shape or floor.shape != ceiling.shape:
        raise ValueError(f"joint return grids {joint.shape}, floor {floor.shape} and ceiling "
                         f"{ceiling.shape} must share the grid's shape")
    cells = deciding(floor, ceiling, env)
    room = float((ceiling - floor)[cells].sum())
    closed = np.clip(joint - floor, 0.0, None)[..., cells].sum(axis=-1)
    return closed / room if room > 0 else np.full(closed.shape, np.nan)


def closed_cells(return_grids, floor, ceiling, env: str | Environment) -> np.ndarray:
    """Return grids (..., n_0, n_1) -> each cell's part of the gap they close (same shape): the
    return above the floor in the deciding cells, 0 elsewhere and below the floor."""
    return_grids = np.asarray(return_grids, dtype=np.float64)
    return np.where(deciding(floor, ceiling, env), np.clip(return_grids - floor, 0.0, None), 0.0)


def search_grid(env: str | Environment, shape=SEARCH_SHAPE) -> Grid:
    """The grid ``calibrate`` chooses within: each axis from 0 to ``SEARCH_FACTOR`` times
    its default."""
    env = environment(env)
    return Grid(shape, env, **{a.name: (0.0, SEARCH_FACTOR * a.default) for a in env.axes})


def default_cell(grid: Grid) -> tuple[int, int]:
    """The indices of the cell holding each axis's default value."""
    cell = []
    for i, axis in enumerate(grid.env.axes):
        lo, _ = grid.ranges[axis.name]
        cell.append(int(np.clip((axis.default - lo) // grid.cell_size(i), 0, grid.shape[i] - 1)))
    return tuple(cell)


def cell_kinds(floor, references: dict, env: str | Environment) -> dict:
    """Per cell (bool (n_0, n_1) each): ``dead`` (every reference within DECIDING of the
    span of the floor), ``free`` (the floor solves), ``solved`` (some reference solves)."""
    env = environment(env)
    floor = np.asarray(floor, dtype=np.float64)
    best = np.max([np.asarray(r, dtype=np.float64) for r in references.values()], axis=0)
    return dict(dead=best - floor <= DECIDING * span(env), free=floor >= env.solved_return,
                solved=best >= env.solved_return)


def _box_sums(a: np.ndarray) -> np.ndarray:
    """(n_0, n_0, n_1, n_1): entry [i0, i1, j0, j1] is the sum of a[i0:i1 + 1, j0:j1 + 1]
    (meaningful where i0 <= i1 and j0 <= j1)."""
    c = np.zeros((a.shape[0] + 1, a.shape[1] + 1))
    c[1:, 1:] = np.cumsum(np.cumsum(a, axis=0), axis=1)
    i0, i1 = np.arange(a.shape[0])[:, None, None, None], np.arange(1, a.shape[0] + 1)[:, None, None]
    j0, j1 = np.arange(a.shape[1])[:, None], np.arange(1, a.shape[1] + 1)
    return c[i1, j1] - c[i0, j1] - c[i1, j0] + c[i0, j0]


def calibrate(floor, references: dict, grid: Grid) -> dict:
    """Ranges for the challenge from the floor's and the references' return grids on the
    search ``grid`` (the module docstring's rule) -> a record: the ranges by axis name,
    the chosen rectangle of search cells, its dead, free and deciding shares, whether the
    targets were met, and the rule's constants."""
    env = grid.env
    kinds = cell_kinds(floor, references, env)
    dead, free = (kinds[k].astype(np.float64) for k in ("dead", "free"))
    live = (~kinds["dead"] & ~kinds["free"]).astype(np.float64)
    n_dead, n_free, n_live = (_box_sums(a) for a in (dead, free, live))
    n0, n1 = grid.shape
    i0, i1, j0, j1 = np.meshgrid(np.arange(n0), np.arange(n0), np.arange(n1), np.arange(n1),
                                 indexing="ij")
    cells = (i1 - i0 + 1) * (j1 - j0 + 1)
    di, dj = default_cell(grid)
    valid = (i0 <= di) & (di <= i1) & (j0 <= dj) & (dj <= j1)
    with np.errstate(invalid="ignore", divide="ignore"):
        excess = (np.clip(n_dead / cells - DEAD_MAX, 0, None)
                  + np.clip(n_free / cells - FREE_MAX, 0, None))
    # the rule as one lexicographic order: least excess, most cells, most deciding, origin
    keys = np.lexsort(tuple(k[valid] for k in (j0, i0, -n_live, -cells, np.round(excess, 12))))
    best = tuple(int(k[valid][keys[0]]) for k in (i0, i1, j0, j1))
    a, b, c, d = best
    ranges = {}
    for axis, (lo, hi) in zip(env.axes, ((a, b), (c, d))):
        width = grid.cell_size(axis.name)
        base = grid.ranges[axis.name][0]
        ranges[axis.name] = [base + lo * width, base + (hi + 1) * width]
    chosen = int(cells[best])
    shares = {k: float(v[best] / chosen) for k, v in (("dead", n_dead), ("free", n_free),
                                                      ("deciding", n_live))}
    return dict(env=env.id, ranges=ranges, search=grid.record(), rectangle=list(best),
                default_cell=[di, dj], cells=chosen, **{f"{k}_share": v for k, v in shares.items()},
                default_solved=bool(kinds["solved"][di, dj]),
                targets_met=bool(excess[best] == 0 and kinds["solved"][di, dj]),
                rule=dict(deciding=DECIDING, dead_max=DEAD_MAX, free_max=FREE_MAX,
                          search_factor=SEARCH_FACTOR))


def calibrated_grid(record: dict, shape=(20, 20)) -> Grid:
    """The grid a ``calibrate`` record chose, with ``shape`` cells."""
    return Grid(shape, record["env"], **{k: tuple(v) for k, v in record["ranges"].items()})


def grid_numbers(floor, references: dict, ceiling, grid: Grid) -> dict:
    """How ``grid`` splits under the references: shares of dead, free and reference-solved
    cells, the count of deciding cells (the ceiling's), whether a reference solves the
    default's cell, and whether the rule's targets hold on it."""
    kinds = cell_kinds(floor, references, grid.env)
    shares = {f"{k}_share": float(np.mean(v)) for k, v in kinds.items()}
    solved = bool(kinds["solved"][default_cell(grid)])
    return dict(cells=int(np.size(floor)), **shares,
                deciding=int(deciding(floor, ceiling, grid.env).sum()), default_solved=solved,
                targets_met=bool(solved and shares["dead_share"] <= DEAD_MAX
                                 and shares["free_share"] <= FREE_MAX))
