"""Your own agent through the robustness challenge: its return grid, heat map, score and rank.

    sigqd robustness MODEL [--env CartPole-v1] [--grid 20x20] [--rollouts 10] [--seed 0]
                           [--episode terminate] [--against PROFILE] [--out DIR]

MODEL is an SB3 / sb3-contrib model zip (PPO, A2C, TRPO, ARS, DQN, QR-DQN, SAC, TD3 or
TQC with an MLP policy of any widths, tanh or ReLU; read as plain weights, nothing in it
runs) or a flat parameter vector in the project's MLP layout (``.npy``, or ``.npz``
with an array ``params``; give ``--hidden`` and ``--activation``). ``--env`` is one of
the engine's environments (``sigqd_utils.envs``). Writes ``<name>_return_grid.npz`` (the
(n_0, n_1) mean returns, the grid, and what replays any cell in gymnasium: the
attributes set on ``env.unwrapped`` per cell and the episodes' reset seeds),
``<name>_robustness.png/.pdf`` (the heat map of Figure 2) and ``<name>_score.json``,
and prints how the agent's robustness score ranks among the agents of the committed
populations of ``--against`` (default: the environment's own profile,
``generalise.ENVIRONMENT_PROFILES``; when that profile's environment, grid, rollouts and
protocol are the same).

A presentation module (it draws), so the robustness step does not depend on it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from sigqd_utils.analysis.generalise import ENVIRONMENT_PROFILES
from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.engine.policy import HIDDEN
from sigqd_utils.envs import DEFAULT, ENVIRONMENTS, environment
from sigqd_utils.envs.base import episode_seeds
from sigqd_utils.evaluation.robustness import (
    Grid,
    Protocol,
    ReturnGridSettings,
    evaluate_population,
    load_return_grids,
    robustness_scores,
)
from sigqd_utils.methods.sb3_files import read_zip
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.checks import shown
from sigqd_utils.plumbing.provenance import ROOT, write_json, write_npz


def load_agent(source, activation: str = "tanh", hidden=HIDDEN,
               env: str | None = None) -> Population:
    """One agent of environment ``env`` (None: CartPole-v1) as a Population: an SB3 zip's
    exported actor, or a flat (n_params,) array (or a .npy / .npz file holding one) with
    ``activation`` and ``hidden``."""
    spec = environment(env)
    label = "own agent"
    if isinstance(source, (str, Path)):
        path = Path(source)
        if not path.exists():
            raise ValueError(f"{shown(path)} does not exist")
        label = path.stem
        if path.suffix == ".zip":  # read as plain values: nothing in the file runs
            agent = read_zip(path, spec.obs_dim, spec.n_actions, spec.continuous)
            return Population(agent["params"][None], [agent["activation"]],
                              [f"{agent['method']} ({label})"], [np.nan], np.empty((1, 0)),
                              meta=dict(source=str(path), method=agent["method"]),
                              hidden=agent["hidden"], env=spec.id)
        params = read_params(path)
    else:
        params = source
    params = np.asarray(params, dtype=np.float64).reshape(1, -1)
    return Population(params, [activation], [label], [np.nan], np.empty((1, 0)),
                      meta=dict(source=label), hidden=tuple(hidden), env=spec.id)


def read_params(path: Path) -> np.ndarray:
    """A flat parameter vector from a .npy file or an .npz holding ``params`` (never
    unpickled), or one ValueError naming the file."""
    try:
        loaded = np.load(path, allow_pickle=False)
        return loaded["params"] if isinstance(loaded, np.lib.npyio.NpzFile) else loaded
    except (OSError, KeyError, ValueError) as err:
        raise ValueError(f"{shown(path)}: expected an SB3 .zip, a .npy array or an .npz with "
                         f"'params' ({err})") from None


def parse_grid(text: str, env: str | None = None) -> tuple[int, int]:
    """"20x20" -> (20, 20)."""
    try:
        first, second = (int(v) for v in text.lower().split("x"))
    except ValueError:
        names = " x ".join(environment(env).axis_names)
        raise ValueError(f"--grid must look like 20x20 ({names} cells), got {text!r}") from None
    return first, second


def ranks(score: float, against: Path, grid: Grid, rollouts: int, seed: int,
          episode: str) -> dict | None:
    """{population label: (rank of ``score`` among its agents' scores, agents)}, or None
    when ``against``'s return grids were made with another grid (environment), rollouts,
    seed or protocol."""
    path = against / layout.RETURN_GRIDS
    if not ReturnGridSettings(grid, rollouts, seed, episode, Protocol.of(grid.env)).made(
            path) or load_return_grids(path)[1] != grid:
        return None
    return_grids, _ = load_return_grids(path)
    out = {}
    for key, grids in return_grids.items():
        scores = robustness_scores(grids, grid.env)
        out[NAMES.get(key, key)] = (int(np.sum(scores > score)) + 1, len(scores))
    return out


def replay(grid: Grid, rollouts: int, seed: int) -> dict:
    """What replays every cell in gymnasium: the names of the attributes a cell sets on
    ``env.unwrapped``, their values per cell (n_0 * n_1, n_attributes; cell (i, j) is row
    i * n_1 + j) and the episodes' reset seeds (n_0 * n_1, rollouts)."""
    physics = grid.physics(**Protocol.of(grid.env).options(grid.env))
    attrs = physics.attributes()
    return dict(env_id=np.array(grid.env.id), attribute_names=np.array(grid.env.attributes),
                attribute_values=np.stack([attrs[a] for a in grid.env.attributes], axis=1),
                reset_seeds=episode_seeds(seed, (len(physics), rollouts)))


def write_outputs(files, grids, grid, pop, score: float, rank, args) -> None:
    """The return grid (.npz), heat map (.png, .pdf) and score (.json), each atomically."""
    from sigqd_utils.presentation import plots
    write_npz(files[0], return_grid=grids, **grid.arrays(),
              **replay(grid, args.rollouts, args.seed))
    fig = plots.robustness_heatmap(grids, grid, f"{pop.labels[0]}: robustness {score:,.0f} "
                                              f"(average {grids.mean():.1f})")
    plots.save(fig, files[1].with_suffix(""))
    write_json(files[3], dict(
        agent=pop.labels[0], robustness_score=score, average_reward=float(grids.mean()),
        env=grid.env.id, grid=grid.record(), rollouts=args.rollouts, seed=args.seed,
        episode=args.episode,
        hidden=list(pop.hidden), activation=str(pop.activation[0]),
        ranks={k: dict(rank=r, agents=n) for k, (r, n) in (rank or {}).items()},
        against=args.against))


def parse_axes(texts) -> dict:
    """["gravity=-12:-1", "wind_power=0:20"] -> {"gravity": (-12.0, -1.0), ...}."""
    axes = {}
    for text in texts or []:
        try:
            name, span = text.split("=", 1)
            lo, hi = (float(v) for v in span.split(":"))
        except ValueError:
            raise ValueError(f"--axis must look like NAME=LOW:HIGH, got {text!r}") from None
        axes[name] = (lo, hi)
    if len(axes) != 2:
        raise ValueError(f"--gym needs two --axis NAME=LOW:HIGH, got {len(axes)}")
    return axes


def generic_main(args) -> int:
    """``--gym``: the challenge on gymnasium's own vector env (``evaluation.generic``)."""
    import matplotlib.pyplot as plt

    from sigqd_utils.engine.policy import MLP
    from sigqd_utils.evaluation import generic
    from sigqd_utils.presentation import plots
    try:
        axes = parse_axes(args.axis)
        n_obs, n_out, bounds = generic.spaces_of(args.gym)
        path = Path(args.model)
        if path.suffix == ".zip":
            agent = read_zip(path, n_obs, n_out, bounds is not None)
            hidden, activation, params = agent["hidden"], agent["activation"], agent["params"]
        else:  # a flat parameter vector, as load_agent reads one
            params = read_params(path)
            hidden = tuple(int(h) for h in args.hidden.split(",") if h)
            activation = args.activation
        mlp = MLP(hidden=hidden, activation=activation, n_inputs=n_obs, n_outputs=n_out)
        out = generic.evaluate(generic.mlp_policy(mlp, params, args.gym), args.gym, axes,
                              parse_grid(args.grid), args.rollouts, args.seed, progress=True)
    except (ValueError, OSError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    name, folder = path.stem, Path(args.out)
    write_npz(folder / f"{name}_return_grid.npz", return_grid=out["return_grid"],
              env_id=np.array(args.gym),
              attribute_names=out["attribute_names"], attribute_values=out["attribute_values"],
              reset_seeds=out["reset_seeds"], **{f"centres_{k}": c for k, c in
                                                 zip(axes, out["centres"])})
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    (a0, (lo0, hi0)), (a1, (lo1, hi1)) = axes.items()
    im = ax.imshow(out["return_grid"], extent=(lo1, hi1, hi0, lo0), aspect="auto", cmap="viridis")
    fig.colorbar(im, ax=ax, label="mean return")
    ax.set_xlabel(a1)
    ax.set_ylabel(a0)
    ax.set_title(f"{name} on {args.gym} (gymnasium): robustness {out['return_grid'].sum():,.0f}")
    plots.save(fig, folder / f"{name}_robustness")
    print(f"{name} on {args.gym} (gymnasium's vector env): robustness score "
          f"{out['return_grid'].sum():,.0f} (average return {out['return_grid'].mean():.1f}) over "
          f"{a0} x {a1}; wrote {folder / (name + '_return_grid.npz')} and _robustness.png/.pdf")
    return 0


def parser() -> argparse.ArgumentParser:
    """``sigqd robustness``'s arguments."""
    ap = argparse.ArgumentParser(prog="sigqd robustness",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("model", help="an SB3 model .zip, or a flat parameter .npy / .npz")
    ap.add_argument("--env", default=DEFAULT, help=f"one of {', '.join(ENVIRONMENTS)} "
                    f"({DEFAULT})")
    ap.add_argument("--grid", default="20x20", help="cells along the environment's two "
                    "axes (20x20; CartPole: gravity x pole length)")
    ap.add_argument("--rollouts", type=int, default=10, help="episodes per cell (10)")
    ap.add_argument("--seed", type=int, default=0, help="episode seed (0, as the paper runs)")
    ap.add_argument("--episode", default="terminate", help="terminate or fixed_horizon")
    ap.add_argument("--against", help="rank against this profile's agents (default: the "
                    "environment's own profile, paper for CartPole-v1)")
    ap.add_argument("--hidden", default="16,16", help="hidden widths of a flat vector")
    ap.add_argument("--activation", default="tanh", help="tanh or relu (flat vector)")
    ap.add_argument("--out", default=".", help="folder for the return grid, heat map and score")
    ap.add_argument("--gym", metavar="ID", help="any registered gymnasium environment, run by "
                    "gymnasium's own vector env (slower; exact by construction), with two --axis")
    ap.add_argument("--axis", action="append", metavar="NAME=LOW:HIGH",
                    help="with --gym: an attribute of env.unwrapped and its range (twice)")
    return ap


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if args.gym:
        return generic_main(args)
    try:
        hidden = tuple(int(h) for h in args.hidden.split(",") if h)
        env = environment(args.env)
        pop = load_agent(args.model, args.activation, hidden, env.id)
        grid = Grid(shape=parse_grid(args.grid, env.id), env=env)
        grids = evaluate_population(pop, grid, rollouts=args.rollouts, seed=args.seed,
                                  episode=args.episode, protocol=Protocol.of(env))[0]
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    name, out = Path(args.model).stem, Path(args.out)
    args.against = args.against or ENVIRONMENT_PROFILES.get(env.id, "paper")
    score = float(robustness_scores(grids[None], env)[0])  # returns above the worst, summed
    against = ROOT / "data" / args.against
    rank = ranks(score, against, grid, args.rollouts, args.seed, args.episode)
    files = [out / f"{name}{end}" for end in ("_return_grid.npz", "_robustness.png",
                                              "_robustness.pdf", "_score.json")]
    def stamp(f):
        return f.stat().st_mtime_ns if f.exists() else None
    before = {f: stamp(f) for f in files}
    try:
        write_outputs(files, grids, grid, pop, score, rank, args)
    except OSError as err:  # a full disk, a folder that cannot be written: no partial set
        for f in files:
            if stamp(f) != before[f]:  # written by this run: taken back
                f.unlink()
        print(f"error: {err}", file=sys.stderr)
        return 2
    print_summary(pop, grid, grids, score, rank, args)
    print(f"wrote {out / (name + '_return_grid.npz')}, "
          f"{out / (name + '_robustness.png')} (and .pdf),"
          f" {out / (name + '_score.json')}")
    return 0


def print_summary(pop, grid: Grid, grids: np.ndarray, score: float, rank, args) -> None:
    """The agent's score in words and its ranks among ``args.against``'s populations."""
    worst, best = grid.env.return_bounds
    top = grid.shape[0] * grid.shape[1] * (best - worst)
    print(f"{pop.labels[0]} on {grid.env.id}: robustness score {score:,.0f} (returns above the "
          f"worst, {worst:g}, summed: from 0 to {top:,.0f}, normalised {score / top:.2f}; "
          f"average return {grids.mean():.1f}) on a "
          f"{grid.shape[0]}x{grid.shape[1]} grid of {' x '.join(grid.env.axis_names)}, "
          f"{args.rollouts} rollouts per cell, episode={args.episode}")
    if rank is None:
        print(f"no ranking: profile {args.against!r} has no return grids with this grid, "
              f"rollouts, seed and protocol")
    else:
        for label, (r, n) in rank.items():
            print(f"  rank {r} of {n + 1} among {label}'s agents of profile {args.against}")
