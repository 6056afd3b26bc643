"""Where a profile's results live: one source for every file name.

Paths are relative to a results folder (``data/<profile>/``, or a seed's folder
of the seed study); ``figures/<name>`` stands for the profile's figures folder.
Every step's outputs in ``pipeline.STEPS`` are built from these names, and so is
every path the package and the notebooks write or read.
"""

from __future__ import annotations

from .provenance import RUNS

RUNS_DIR = RUNS  # run records: wall times, revision, host, stamps (git-ignored)
FIGURES = "figures"
EXECUTED = "executed"  # papermill's executed notebooks (git-ignored)
STEP_RECORDS = f"{RUNS}/steps"  # the pipeline's stamps (git-ignored)
CENTROIDS = "cvt_centroids.npy"
FIG1 = "fig1_signatures.npz"
PROFILES = "profiles"  # .npz (arrays) and .json (grid, seeds)
TABLE1_CSV = "table1.csv"
TABLE1_MD = "table1.md"
SEEDS = "seeds"  # the seed study's folder
RL = "rl_all"


def pair(name: str) -> tuple[str, str]:
    """Arrays (.npz) and their metadata (.json): a Population, or robustness profiles."""
    return f"{name}.npz", f"{name}.json"


def history(name: str) -> str:
    """A QD run's per-generation history."""
    return f"{name}_history.csv"


def checkpoint(name: str) -> str:
    return f"{name}_checkpoint.pkl"


def rl_agents(name: str = RL) -> str:
    """One row per trained RL seed."""
    return f"{name}_agents.csv"


def rl_summary(name: str = RL) -> str:
    """Per method: kept agents, failed seeds, timesteps to solve (Markdown)."""
    return f"{name}_summary.md"


def rl_models(name: str = RL) -> str:
    """The SB3 model zips' folder (git-ignored: SB3 stamps each zip with its save time)."""
    return f"{name}_models"


def rl_model(method: str, seed: int, name: str = RL) -> str:
    return f"{rl_models(name)}/{method}_seed{seed}.zip"


def job_profiles(kind: str) -> str:
    """A seed-study job's robustness profiles (.npz and .json)."""
    return f"{kind}_profiles"


def figure(name: str) -> tuple[str, str]:
    """A figure as PNG (for the page) and PDF (for print)."""
    return f"{FIGURES}/{name}.png", f"{FIGURES}/{name}.pdf"
