"""sigqd_utils: the package behind the sigqd notebooks, in layers (docs/design.md).

Bottom to top, each importing only from its own layer and those below it
(tests/test_layers.py checks it): ``plumbing`` (files, provenance, progress,
executor, checks) -> ``engine`` (the exact batched MLP and episode kernel) ->
``envs`` (environments and their dynamics) -> ``core`` (rollouts, signatures,
populations) -> ``methods`` (QD, RL baselines) -> ``evaluation`` (robustness,
Table 1) -> ``analysis`` (seed study, statistics, protocol sweep) ->
``presentation`` (figures, explorer, your own agent, docs) -> ``workflow`` (steps,
pipeline, verify, site, the ``sigqd`` command).

The public API is importable from here whatever the layout, e.g.
``from sigqd_utils import MLP, Physics, rollout, signature, Grid, Population``;
names are imported on first use, so ``import sigqd_utils`` costs nothing.
"""

from __future__ import annotations

import importlib
import warnings

# public name: the module that defines it
API = {
    "Environment": "sigqd_utils.envs.base",
    "environment": "sigqd_utils.envs",
    "ENVIRONMENTS": "sigqd_utils.envs",
    "MLP": "sigqd_utils.engine.policy",
    "Physics": "sigqd_utils.core.rollout",
    "Rollouts": "sigqd_utils.core.rollout",
    "rollout": "sigqd_utils.core.rollout",
    "signature": "sigqd_utils.core.signature",
    "expected_signature": "sigqd_utils.core.signature",
    "Population": "sigqd_utils.core.population",
    "QDConfig": "sigqd_utils.methods.qd",
    "Grid": "sigqd_utils.evaluation.robustness",
    "Protocol": "sigqd_utils.evaluation.robustness",
    "evaluate": "sigqd_utils.evaluation.robustness",
    "evaluate_population": "sigqd_utils.evaluation.robustness",
    "load_return_grids": "sigqd_utils.evaluation.robustness",
    "summarize": "sigqd_utils.evaluation.robustness",
    "table1": "sigqd_utils.evaluation.table",
}
__all__ = sorted(API)
# names before "profile" came to mean a run profile only (docs/design.md, "One meaning per
# word"): still importable, with a DeprecationWarning naming the new one
RENAMED = {"profiles": "evaluate", "population_profiles": "evaluate_population",
           "load_profiles": "load_return_grids"}


def __getattr__(name: str):
    if name in RENAMED:
        warnings.warn(f"sigqd_utils.{name} is now sigqd_utils.{RENAMED[name]}",
                      DeprecationWarning, stacklevel=2)
        return __getattr__(RENAMED[name])
    if name in API:
        value = getattr(importlib.import_module(API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sigqd_utils' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(API))
