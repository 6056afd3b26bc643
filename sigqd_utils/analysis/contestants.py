"""Who competes in step 10's challenge (docs/design.md, "A challenge that can tell
populations apart"): a profile's populations on a grid, loaded from its results or made
here.

``Contestants`` holds, per grid, the seed study's ME-Last and CVT-Sig joint return grids (seed
0 from step 05, the others from step 07; CVT-Sig-fit's where step 10 ran it), RL-All's
agents (trained once), the **positive controls** (the robustness-aware ME-Last-DR and
CVT-Sig-DR of step 09 or of step 10's own runs, paired by seed with their plain
populations) and the **RL positive controls** (an RL pool trained on randomised physics:
step 09's PPO-DR or step 10's ``robustness_aware.rl_dr_pool``). ``analysis.discrimination``
scores them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sigqd_utils.analysis import equal_standing, study
from sigqd_utils.analysis.robustness_aware import RANDOMISED as DR_LABEL
from sigqd_utils.analysis.robustness_aware import (
    RL_DR,
    cached_return_grids,
    load_pool_return_grids,
    randomised_name,
    randomised_population,
)
from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.evaluation.robustness import Grid, load_return_grids
from sigqd_utils.plumbing import layout, parallel
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.provenance import read_json


@dataclass
class Contestants:
    """A profile's populations on its challenge grid: per-seed joint return grids {name: (S,
    n_0, n_1)} of the QD populations (``seeds`` in order), RL-All's agents' return grids (P,
    n_0, n_1) with their method labels, the positive controls {name: (baseline, their
    seeds (some of ``seeds``), (S_c, n_0, n_1))}, the RL positive controls {name: (the
    RL-All method they are trained as, their agents' return grids (P_c, n_0, n_1))}, and where
    the claims are also made at equal team size, the QD populations' agents' return grids
    {name: [(P, n_0, n_1) per seed]}."""

    env: str
    seeds: list
    joints: dict
    rl_grids: np.ndarray
    rl_labels: np.ndarray
    controls: dict = field(default_factory=dict)
    return_grids: dict = field(default_factory=dict)
    pools: dict = field(default_factory=dict)

    def best(self) -> np.ndarray:
        """The best return of any of their agents in every cell (n_0, n_1)."""
        parts = [j.max(axis=0) for j in self.joints.values()] + [self.rl_grids.max(axis=0)]
        parts += [j.max(axis=0) for _, _, j in self.controls.values()]
        parts += [grids.max(axis=0) for _, grids in self.pools.values()]
        return np.max(parts, axis=0)

    def rl_method(self, method: str) -> np.ndarray:
        """RL-All's agents of ``method``: their return grids (P_m, n_0, n_1)."""
        return self.rl_grids[self.rl_labels == method]

    def baseline(self, control: str) -> tuple[np.ndarray, np.ndarray]:
        """A control's joints and its baseline's, paired by seed: ((S_c, ...), (S_c, ...))."""
        name, seeds, joints = self.controls[control]
        return joints, self.joints[name][[self.seeds.index(s) for s in seeds]]


def load_contestants(data_dir, seeds, controls_dir=None) -> tuple[Contestants, object]:
    """A profile's contestants from its results folder (steps 05 and 07; the positive
    controls of step 09's ``randomised/``, or else of step 10's ``challenge/controls/`` in
    ``controls_dir``, default ``data_dir``; the RL positive controls, ``rl_dr_return_grids``;
    CVT-Sig-fit where step 10 ran it for every seed, in ``controls_dir``) -> (Contestants,
    the challenge's Grid)."""
    data_dir = Path(data_dir)
    main, grid = load_return_grids(data_dir / layout.RETURN_GRIDS)  # step 05's, seed 0
    seeds = study.check_seeds(seeds)
    study_dir = data_dir / layout.SEEDS
    return_grids = {}
    for kind in study.KINDS:
        per_seed = []
        for s in seeds:
            if s == seeds[0]:
                per_seed.append(main[kind])
                continue
            path = study.return_grids_path(study_dir, s, kind).with_suffix(".npz")
            if not path.exists():
                raise ValueError(f"{path} is missing: run step 07 (the seed study) first")
            with np.load(path, allow_pickle=False) as z:
                per_seed.append(z[layout.GRIDS_KEY])
        return_grids[NAMES[kind]] = per_seed
    fitted = equal_standing.fit_return_grids(controls_dir or data_dir, seeds)
    if fitted is not None:
        return_grids[equal_standing.FIT_LABEL] = fitted
    joints = {name: np.stack([f.max(axis=0) for f in per_seed])
              for name, per_seed in return_grids.items()}
    controls = {}
    for kind in study.KINDS:
        found = control_return_grids(data_dir, controls_dir or data_dir, kind, seeds)
        if found is not None:
            controls[DR_LABEL[False].format(label=NAMES[kind])] = (NAMES[kind], *found)
    rl = Population.load(data_dir / layout.RL)
    rl_dr = rl_dr_return_grids(data_dir, controls_dir or data_dir)
    return Contestants(grid.env.id, seeds, joints, main[layout.RL], np.asarray(rl.labels),
                       controls, return_grids, rl_dr), grid


def rl_dr_return_grids(data_dir, controls_dir) -> dict:
    """The RL positive controls there are: step 09's PPO-DR (``data_dir/randomised/``) and
    step 10's ``robustness_aware.rl_dr_pool`` (``controls_dir/challenge/rl_dr/``) ->
    {"PPO-DR": ("PPO", (P_c, n_0, n_1)), ...}."""
    found = {}
    if (Path(data_dir) / layout.PPO_DR_RETURN_GRIDS).exists():
        found[RL_DR.format(method="PPO")] = ("PPO", load_pool_return_grids(
            Path(data_dir) / layout.RANDOMISED))
    for meta in sorted((Path(controls_dir) / layout.CHALLENGE_RL_DR).glob("*_dr.json")):
        method = read_json(meta)["parameters"]["methods"][0]
        with np.load(meta.with_name(f"{meta.stem}_return_grids.npz"), allow_pickle=False) as z:
            found[RL_DR.format(method=method)] = (method, z[layout.GRIDS_KEY])
    return found


def control_return_grids(data_dir, controls_dir, kind: str, seeds):
    """A positive control's (seeds, (S_c, n_0, n_1) joints), or None: step 09's
    robustness-aware runs of every study seed (``data_dir/randomised/``) where they exist,
    else step 10's own (``controls_dir/challenge/controls/``, ``run_controls``) for the
    seeds it ran (``controls_dir`` None: step 09's only)."""
    name = randomised_name(kind)
    places = [(Path(data_dir) / layout.RANDOMISED, seeds, layout.job_return_grids(name), False)]
    if controls_dir is not None:  # step 10's own keep only the joints (control_joint)
        places.append((Path(controls_dir) / layout.CHALLENGE_CONTROLS, None, layout.joint(name),
                       True))
    for folder, wanted, file, is_joint in places:
        paths = {s: folder / f"seed_{s}" / f"{file}.npz" for s in seeds}
        have = [s for s, p in paths.items() if p.exists()]
        if have and (wanted is None or have == list(wanted)):
            joints = []
            for s in have:
                with np.load(paths[s], allow_pickle=False) as z:
                    joints.append(z[layout.JOINT_KEY] if is_joint
                                  else z[layout.GRIDS_KEY].max(axis=0))
            return have, np.stack(joints)
    return None


def control_joint(settings: study.StudySettings, kind: str, seed: int, data_dir, folder,
                  grid: Grid | None = None, threads: int | None = None) -> np.ndarray:
    """A positive control of step 10: the robustness-aware run of ``kind`` and ``seed``
    drawing its physics from ``grid``'s ranges (default the study's), and its joint return
    grid (n_0, n_1) on that grid (``joint_return_grid``: only the joint is read, so the
    episodes of agents that cannot be a cell's best are skipped), both saved in ``folder``
    and reused. ``threads``: numba's."""
    study.set_threads(threads)
    dr = randomised_population(settings, kind, seed, data_dir, folder, grid=grid)
    return cached_return_grids(dr, Path(folder) / layout.joint(randomised_name(kind)), settings,
                               grid, joint=True)


def run_controls(settings: study.StudySettings, seeds, data_dir, out_dir,
                 workers: int | None = None, progress: bool = True) -> None:
    """Step 10's own positive controls (where step 09 did not run): the robustness-aware
    ME-Last-DR and CVT-Sig-DR of each of ``seeds`` (``control_joint``: the study's settings
    with physics drawn from its grid's ranges, each seed's own CVT centroids) with their
    joint return grids, in ``out_dir/challenge/controls/seed_<s>/`` on local processes
    (finished runs reused, an interrupted one resumed)."""
    seeds = study.check_seeds(seeds)
    threads = study.local_threads(None, workers)
    folder = Path(out_dir) / layout.CHALLENGE_CONTROLS
    jobs = [(settings, kind, s, data_dir, folder / f"seed_{s}", None, threads)
            for s in seeds for kind in study.KINDS]
    with parallel.executor(workers=workers) as pool, \
            progress_bar(total=len(jobs), desc="positive controls", unit="run",
                         disable=not progress) as bar:
        parallel.run_jobs(pool, control_joint, jobs, bar)


def calibrated_job(settings: study.StudySettings, kind: str, seed: int, data_dir, folder,
                   grid: Grid, threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One seed and kind of the calibrated challenge -> the joint return grids (n_0, n_1) on
    ``grid`` of the plain run and of a robustness-aware run drawing its physics from
    ``grid``'s ranges (made in ``folder``; all three saved there and reused)."""
    study.set_threads(threads)
    plain_run = Population.load(study.seed_folder(settings, seed, data_dir) / kind)
    joint = cached_return_grids(plain_run, Path(folder) / layout.joint(kind), settings, grid,
                                joint=True)
    return joint, control_joint(settings, kind, seed, data_dir, folder, grid)


def calibrated_contestants(settings: study.StudySettings, seeds, data_dir, out_dir,
                           grid: Grid, workers: int | None = None,
                           progress: bool = True) -> Contestants:
    """The contestants on the calibrated ``grid`` (the second challenge): ME-Last's and
    CVT-Sig's joint return grids of ``seeds``, RL-All's agents, and as positive controls the
    robustness-aware runs of the same seeds on ``grid``'s own ranges (``calibrated_job``
    on local processes, in ``out_dir/challenge/calibrated/``; finished work reused)."""
    seeds = study.check_seeds(seeds)
    folder = Path(out_dir) / layout.CHALLENGE_CALIBRATED_RUNS
    threads = study.local_threads(None, workers)
    jobs = {(kind, s): (settings, kind, s, data_dir, folder / f"seed_{s}", grid, threads)
            for s in seeds for kind in study.KINDS}
    with parallel.executor(workers=workers) as pool, \
            progress_bar(total=len(jobs), desc="calibrated challenge", unit="run",
                         disable=not progress) as bar:
        done = dict(zip(jobs, parallel.run_jobs(pool, calibrated_job, jobs.values(), bar)))
    rl = Population.load(Path(data_dir) / layout.RL)
    rl_grids = cached_return_grids(rl, folder / f"{layout.RL}_return_grids", settings, grid)
    joints = {NAMES[k]: np.stack([done[k, s][0] for s in seeds]) for k in study.KINDS}
    controls = {DR_LABEL[False].format(label=NAMES[k]):
                (NAMES[k], seeds, np.stack([done[k, s][1] for s in seeds]))
                for k in study.KINDS}
    return Contestants(grid.env.id, seeds, joints, rl_grids, np.asarray(rl.labels), controls)
