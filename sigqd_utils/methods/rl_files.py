"""RL-All's files: each trained agent's record as it finishes (the resumption of a
stopped training), and the pool's training table, run record and summary.

``keep_finished`` / ``load_finished`` keep one agent's record (arrays and JSON, no pickles)
under the run records, keyed by the environment and ``baselines.TrainConfig`` it was
trained with; ``save`` writes a trained pool (``<name>.npz/.json``, ``<name>_agents.csv``,
the SB3 zips, the run record) atomically; ``load_agents``, ``summary`` and ``timings`` read
them back for notebook 04 and the benchmarks; ``copy_from`` reuses another profile's pool.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sigqd_utils.core.population import Population
from sigqd_utils.envs import environment
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import (
    ROOT,
    atomic_write,
    file_hash,
    plain,
    read_run,
    record_run,
    write_bytes,
    write_npz,
)

if TYPE_CHECKING:
    import pandas as pd


def _finished_key(config, env) -> str:
    """What a finished agent's record was trained with (its environment and config; an
    empty ``randomise`` is left out, as records were kept before that setting existed and
    must still match; every other setting is in, at its default or not)."""
    given = {k: v for k, v in asdict(config).items() if not (k == "randomise" and not v)}
    return json.dumps(plain(dict(env=environment(env).id, config=given)), sort_keys=True)


def keep_finished(folder, record: dict, config, env=None) -> Path:
    """Write one finished agent's ``record`` (``train_agent``'s) to
    ``folder/<method>_seed<seed>.npz`` (atomically; no pickles), keyed by ``config`` (a
    ``baselines.TrainConfig``) and ``env``, so that ``train_population`` can resume
    without training it again."""
    scalars = {k: v for k, v in record.items() if k not in ("params", "model_zip")}
    return write_npz(Path(folder) / f"{record['method']}_seed{record['seed']}.npz",
                     params=np.asarray(record["params"], dtype=np.float64),
                     model_zip=np.frombuffer(record["model_zip"], dtype=np.uint8),
                     record=np.array(json.dumps(plain(scalars))),
                     key=np.array(_finished_key(config, env)))


def load_finished(folder, method: str, seed: int, config, env=None) -> dict | None:
    """The record ``keep_finished`` wrote for ``method`` and ``seed`` with this ``config``
    and ``env``, or None (none there, unreadable, or trained with other settings)."""
    path = Path(folder) / f"{method}_seed{seed}.npz"
    try:
        with np.load(path, allow_pickle=False) as f:
            if str(f["key"]) != _finished_key(config, env):
                return None
            return dict(json.loads(str(f["record"])), params=f["params"].copy(),
                        model_zip=f["model_zip"].tobytes())
    except (OSError, KeyError, ValueError):
        return None


RECORD_COLUMNS = ("method", "seed", "solved", "kept", "timesteps", "chunks", "check_return",
                  "validation_solved", "cpu")
TIMINGS = ("train_seconds", "check_seconds")  # per agent, in the run record


def save(pop: Population, records, out_dir, name: str = layout.RL,
         wall_seconds: float | None = None, order=()) -> None:
    """``<name>.npz/.json``, ``<name>_agents.csv`` (one row per trained seed, methods in
    ``order``, default the pool's), the SB3 zips in ``<name>_models/<method>_seed<seed>.zip``
    (provenance only, git-ignored) and the run record (wall time, seconds per agent),
    atomically."""
    out_dir = Path(out_dir)
    kept = {(m, s) for m, seeds in pop.meta["seeds"].items() for s in seeds}
    order = list(order or pop.meta["seeds"])
    rows = sorted(records, key=lambda r: (order.index(r["method"]), r["seed"]))

    def write_csv(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(RECORD_COLUMNS)
            for r in rows:
                w.writerow([r["method"], r["seed"], r["solved"], (r["method"], r["seed"]) in kept,
                            *(r[k] for k in RECORD_COLUMNS[4:])])
    for r in rows:
        write_bytes(out_dir / layout.rl_model(r["method"], r["seed"], name), r["model_zip"])
    atomic_write(out_dir / layout.rl_agents(name), write_csv)
    pop.save(out_dir / name)
    record_run(out_dir, name, wall_seconds=wall_seconds, agents=[
        {k: r[k] for k in ("method", "seed", *TIMINGS)} for r in rows])


def timings(data_dir, name: str = layout.RL):
    """Per trained seed: method, seed, train and check seconds, from the run record
    (None if this checkout has not trained RL-All)."""
    import pandas as pd
    record = read_run(data_dir, name)
    return None if record is None else pd.DataFrame(record["agents"])


def trained_folder(data_dir, name: str = layout.RL) -> Path:
    """Where this checkout's training of ``name`` is: ``layout.RETRAINED`` when step 04 kept
    the committed pool and trained it again there (``baselines.train_and_save(verify=True)``),
    else ``data_dir``."""
    retrained = Path(data_dir) / layout.RETRAINED
    return retrained if (retrained / f"{name}.json").exists() else Path(data_dir)


def load_agents(path) -> "pd.DataFrame":
    """The per-seed training records written by ``save``."""
    import pandas as pd
    return pd.read_csv(path)


def summary(agents) -> "pd.DataFrame":
    """Per method: kept agents, failed seeds, timesteps to solve (median and max over the
    kept agents) and the lowest validation solved fraction of a kept agent."""
    import pandas as pd
    rows = []
    for m, g in agents.groupby("method", sort=False):
        k = g[g["kept"]]
        rows.append({"method": m, "agents": len(k),
                     "failed_seeds": " ".join(map(str, g.loc[~g["solved"], "seed"])) or "-",
                     "timesteps_median_kept": int(k["timesteps"].median()),
                     "timesteps_max_kept": int(k["timesteps"].max()),
                     "validation_solved_min": float(k["validation_solved"].min())})
    return pd.DataFrame(rows).set_index("method")


def copy_from(from_dir, out_dir, name: str = layout.RL) -> Population:
    """Copy RL-All from another profile's ``from_dir`` (RL training does not depend on
    the episode protocol); the copy's meta records where it came from."""
    from_dir, out_dir = Path(from_dir), Path(out_dir)
    pop = Population.load(from_dir / name)
    for src in sorted((from_dir / layout.rl_models(name)).glob("*.zip")):
        write_bytes(out_dir / layout.rl_models(name) / src.name, src.read_bytes())
    write_bytes(out_dir / layout.rl_agents(name), (from_dir / layout.rl_agents(name)).read_bytes())
    pop.meta = dict(pop.meta, copied_from=os.path.relpath(from_dir / name, ROOT),
                    copied_hash=file_hash(from_dir / f"{name}.npz"))
    pop.save(out_dir / name)
    return pop
