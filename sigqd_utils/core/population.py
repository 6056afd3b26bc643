"""Population: agents' parameters with their objective, descriptors and provenance.

Saved as two files side by side, ``<path>.npz`` (arrays, written with
allow_pickle=False) and ``<path>.json`` (metadata), both atomically.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sigqd_utils.engine.policy import HIDDEN, MLP, check_activation
from sigqd_utils.envs import DEFAULT, environment
from sigqd_utils.plumbing.provenance import write_json, write_npz

NAMES = {"me_last": "ME-Last", "cvt_sig": "CVT-Sig", "rl_all": "RL-All"}  # key: label


@dataclass
class Population:
    """P agents of one population, as saved in ``<name>.npz`` and ``<name>.json``.

    Args:
        params: (P, n_params) float64 MLP parameters (``MLP``'s layout).
        activation: (P,) str, "tanh" or "relu" per agent.
        labels: (P,) str, what made each agent ("ME-Last", "PPO", ...).
        objective: (P,) float64, the QD objective (RL agents: their mean return).
        descriptors: (P, k) float64 (k = 0 when there are none).
        meta: seed, the run's parameters, versions, ...
        hidden: the hidden widths.
        env: the gymnasium id they act in (None: CartPole-v1, which a saved population's
            metadata then does not name).
    """

    params: np.ndarray
    activation: np.ndarray
    labels: np.ndarray
    objective: np.ndarray
    descriptors: np.ndarray
    meta: dict = field(default_factory=dict)
    hidden: tuple[int, ...] = HIDDEN
    env: str | None = None

    def __post_init__(self):
        self.params = np.asarray(self.params, dtype=np.float64)
        n = self.params.shape[0] if self.params.ndim == 2 else -1
        self.activation = np.asarray(self.activation, dtype=str).reshape(-1)
        self.labels = np.asarray(self.labels, dtype=str).reshape(-1)
        self.objective = np.asarray(self.objective, dtype=np.float64).reshape(-1)
        self.descriptors = np.asarray(self.descriptors, dtype=np.float64)
        if self.descriptors.size == 0:
            self.descriptors = self.descriptors.reshape(max(n, 0), 0)
        self.hidden = tuple(int(h) for h in self.hidden)
        self.env = None if self.env in (None, DEFAULT) else environment(self.env).id
        for a in set(self.activation.tolist()):
            check_activation(a)
        if n > 0:
            self.mlp().check_params(self.params)
        for name in ("activation", "labels", "objective"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"Population.{name} must have shape ({n},), "
                                 f"got {getattr(self, name).shape}")
        if self.descriptors.ndim != 2 or self.descriptors.shape[0] != n:
            raise ValueError(f"Population.descriptors must have shape ({n}, k), "
                             f"got {self.descriptors.shape}")

    def __len__(self) -> int:
        return self.params.shape[0]

    def mlp(self, activation: str = "tanh") -> MLP:
        """The agents' MLP: the environment's observation -> hidden -> its actions."""
        env = environment(self.env)
        return MLP(hidden=self.hidden, activation=activation, n_inputs=env.obs_dim,
                   n_outputs=env.n_actions)

    def subset(self, index) -> "Population":
        """The agents at ``index`` (a slice or integer indices), the same metadata."""
        return Population(self.params[index], self.activation[index], self.labels[index],
                          self.objective[index], self.descriptors[index], meta=self.meta,
                          hidden=self.hidden, env=self.env)

    def groups(self):
        """Yield (MLP, indices) per activation, to evaluate a mixed population."""
        for act in sorted(set(self.activation.tolist())):
            yield self.mlp(act), np.flatnonzero(self.activation == act)

    def save(self, path) -> None:
        path = Path(path)
        write_npz(path.with_suffix(".npz"), params=self.params, activation=self.activation,
                  labels=self.labels, objective=self.objective, descriptors=self.descriptors,
                  hidden=np.array(self.hidden, dtype=np.int64))
        write_json(path.with_suffix(".json"), self.meta if self.env is None else
                   dict(self.meta, env=self.env))

    @classmethod
    def saved(cls, path, **meta) -> "Population | None":
        """The Population saved at ``path`` if its metadata has these values (e.g. the
        parameters it was made with), else None: the ``reuse`` of the pipeline's steps."""
        try:
            pop = cls.load(path)
        except ValueError:
            return None
        return pop if all(pop.meta.get(k) == v for k, v in meta.items()) else None

    @classmethod
    def load(cls, path) -> "Population":
        path = Path(path)
        npz, meta = path.with_suffix(".npz"), path.with_suffix(".json")
        for f in (npz, meta):
            if not f.exists():
                raise ValueError(f"population file {f} is missing: run the step that makes it")
        try:
            with np.load(npz, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            with open(meta) as f:
                info = json.load(f)
            hidden = tuple(arrays.pop("hidden").tolist())
            return cls(**arrays, meta=info, hidden=hidden, env=info.get("env"))
        except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile,
                json.JSONDecodeError) as err:
            raise ValueError(f"population {path} is corrupt ({err}); rerun the step that "
                             f"makes it (with --force)") from None
