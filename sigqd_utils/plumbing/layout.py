"""Where a profile's results live: one source for every file name.

Paths are relative to a results folder (``data/<profile>/``, or a seed's folder
of the seed study); ``figures/<name>`` stands for the profile's figures folder.
Every step's outputs in ``pipeline.STEPS`` are built from these names, and so is
every path the package and the notebooks write or read.
"""

from __future__ import annotations

from pathlib import Path

from sigqd_utils.plumbing import lock
from sigqd_utils.plumbing.provenance import ROOT, RUNS

SCRATCH = "scratch"  # data/scratch/<notebook>/: where notebooks run by hand write (git-ignored)
FIGURES = "figures"
EXECUTED = "executed"  # papermill's executed notebooks (git-ignored)
STEP_RECORDS = f"{RUNS}/steps"  # the pipeline's stamps (git-ignored)
# a committed RL-All trained again by a checkout that had not run step 04 (its pool, agents
# table, zips and run record), which the verdict checks against the committed pool
RETRAINED = f"{RUNS}/retrained"
CENTROIDS = "cvt_centroids.npy"
FIT_CENTROIDS = "cvt_fit_centroids.npz"  # CVT-Sig-fit's: centroids, warm_up_env_steps, ...
FIG1 = "fig1_signatures.npz"
RETURN_GRIDS = "return_grids"  # .npz (each agent's mean return per cell) and .json (grid, seeds)
GRIDS_KEY = "return_grids"  # the array of (P, n_0, n_1) return grids in a job's .npz
JOINT_KEY = "joint"  # the (n_0, n_1) joint return grid in a joint's .npz (``joint``)
TABLE1_CSV = "table1.csv"
TABLE1_MD = "table1.md"
SEEDS = "seeds"  # the seed study's folder
GENERALISE_CSV = "generalise.csv"  # step 11: the paper's claims on every environment
GENERALISE_MD = "generalise.md"
GENERALISE_GLANCE = "glance.md"  # the verdict at a glance (the README's)
SEED_TABLE = "table1_seeds.csv"  # Table 1 of every seed, in a seed study's folder
PROTOCOLS = "protocols"  # the protocol sweep's folder (issue 11)
RL = "rl_all"
# step 09's folders (issue 22), one per question, and its report
TEAMS = "teams"  # teams.csv, needed.csv, versus.csv
SINGLE_AGENTS = "single_agents"  # agents.csv, best.csv, correlations.csv, terms.csv
STEPPING_STONES = "stepping_stones"  # fine-tuned teams and their return grids, stepping.csv
RANDOMISED = "randomised"  # robustness-aware runs, the PPO-DR pool, randomised.csv
ROBUST_REPORT = "robust_populations.md"
ROBUST_ANSWERS = "robust_answers.csv"  # every question of step 09: estimate, CI, verdict
# step 10's folder (issue 36): floor, references, calibration, ceiling, both scores' claims
CHALLENGE = "challenge"
CHALLENGE_CLAIMS = f"{CHALLENGE}/claims.csv"
CHALLENGE_RECORD = f"{CHALLENGE}/calibration.json"
CHALLENGE_SCORES = f"{CHALLENGE}/scores.csv"
CHALLENGE_ARRAYS = f"{CHALLENGE}/challenge.npz"  # floor, ceiling, deciding, reference_<name>
CHALLENGE_CALIBRATED = f"{CHALLENGE}/calibrated.npz"  # floor, reference_<name> on that grid
CHALLENGE_SEARCH = f"{CHALLENGE}/search.npz"  # the same on the calibration's search grid
CHALLENGE_REPORT = f"{CHALLENGE}/summary.md"
CHALLENGE_CONTROLS = f"{CHALLENGE}/controls"  # step 10's own positive controls, by seed
CHALLENGE_RL_DR = f"{CHALLENGE}/rl_dr"  # step 10's RL positive control: <method>_dr, return grids
PPO_DR = "ppo_dr_return_grids"  # step 09's RL positive control's return grids, in RANDOMISED
PPO_DR_RETURN_GRIDS = f"{RANDOMISED}/{PPO_DR}.npz"
# the calibrated challenge's runs by seed: each plain run's joint return grid on the calibrated
# grid, the robustness-aware runs on its ranges with theirs; RL-All's agents' return grids
CHALLENGE_CALIBRATED_RUNS = f"{CHALLENGE}/calibrated"
# step 10's CVT-Sig-fit (issue 37): seed_<k>/ a folder per seed (its population, centroids,
# return grids), occupancy.csv (CVT-Sig's and CVT-Sig-fit's cells per seed)
CVT_FIT = "cvt_sig_fit"
CVT_FIT_OCCUPANCY = f"{CVT_FIT}/occupancy.csv"


def step_record(step: str) -> str:
    """A pipeline step's stamp."""
    return f"{STEP_RECORDS}/{step}.json"


def pair(name: str) -> tuple[str, str]:
    """Arrays (.npz) and their metadata (.json): a Population, or return grids."""
    return f"{name}.npz", f"{name}.json"


def main_archive(name: str) -> str:
    """A QD run's annealed main archive as a Population (.npz and .json, with ``pair``)."""
    return f"{name}_main"


def history(name: str) -> str:
    """A QD run's per-generation history."""
    return f"{name}_history.csv"


def checkpoint(name: str) -> str:
    return f"{name}_checkpoint.pkl"


def rl_agents(name: str = RL) -> str:
    """One row per trained RL seed."""
    return f"{name}_agents.csv"


# what step 11 reads of every environment's profile: its seed study, its return grids (grid and
# returns), RL-All's training records (how many of its agents solved) and step 10's challenge
GENERALISE_STUDY = (f"{SEEDS}/claims.csv", f"{SEEDS}/summary.csv", f"{RETURN_GRIDS}.npz",
                    rl_agents())
GENERALISE_CHALLENGE = (CHALLENGE_CLAIMS, CHALLENGE_SCORES, CHALLENGE_RECORD)
GENERALISE_READS = (*GENERALISE_STUDY, *GENERALISE_CHALLENGE)
# what step 10 reads of its own profile (glob patterns), hashed as the files are: steps 05's
# return grids, RL-All, step 07's seeds and step 09's robustness-aware runs and PPO-DR where they
# exist; the calibrated challenge's populations and CVT centroids of every seed
CHALLENGE_USES = (*pair(RETURN_GRIDS), *pair(RL), f"{SEEDS}/seed_*/*_return_grids.npz",
                  f"{RANDOMISED}/seed_*/*_dr_return_grids.npz", PPO_DR_RETURN_GRIDS, "me_last.npz",
                  "cvt_sig.npz", CENTROIDS, f"{SEEDS}/seed_*/me_last.npz",
                  f"{SEEDS}/seed_*/cvt_sig.npz", f"{SEEDS}/seed_*/{CENTROIDS}")


def rl_summary(name: str = RL) -> str:
    """Per method: kept agents, failed seeds, timesteps to solve (Markdown)."""
    return f"{name}_summary.md"


def rl_finished(name: str = RL) -> str:
    """Each trained agent's record as it finished, for resuming (a run record: git-ignored)."""
    return f"{RUNS}/{name}_agents"


def rl_models(name: str = RL) -> str:
    """The SB3 model zips' folder (git-ignored: SB3 stamps each zip with its save time)."""
    return f"{name}_models"


def rl_model(method: str, seed: int, name: str = RL) -> str:
    return f"{rl_models(name)}/{method}_seed{seed}.zip"


def joint(name: str) -> str:
    """The joint return grid alone (.npz and .json) of the population ``name``."""
    return f"{name}_joint"


def job_return_grids(kind: str) -> str:
    """The return grids of every agent (.npz and .json) of a seed-study job or of a
    robustness-aware run (``kind``: its file name)."""
    return f"{kind}_return_grids"


def figure(name: str) -> tuple[str, str]:
    """A figure as PNG (for the page) and PDF (for print)."""
    return f"{FIGURES}/{name}.png", f"{FIGURES}/{name}.pdf"


def profile_dir(profile: str):
    """A profile's results folder, ``data/<profile>/`` of this checkout."""
    return ROOT / "data" / profile


def lock_folder(folder) -> Path:
    """The folder whose lock guards ``folder`` (``lock``: one run at a time): the profile's
    ``data/<profile>/`` for anything inside it, ``data/scratch/<notebook>/`` for a notebook
    run by hand, else ``folder`` itself."""
    folder, data = Path(folder).resolve(), (ROOT / "data").resolve()
    if not folder.is_relative_to(data) or folder == data:
        return folder
    parts = folder.relative_to(data).parts
    return data.joinpath(*parts[:2 if parts[0] == SCRATCH else 1])


def folders(notebook: str, profile: str, data_dir=None, figures_dir=None):
    """A notebook's (inputs, data_dir, figures_dir). The pipeline passes both folders:
    the notebook reads and writes there. Run by hand (both None), it reads the profile's
    results and writes to the git-ignored ``data/scratch/<notebook>/``, and says so. The
    kernel holds the lock of the folder it writes to (unless the pipeline holds it): a
    second run into the same profile says which process has it and stops."""
    if data_dir is None:
        inputs, data_dir = profile_dir(profile), ROOT / "data" / SCRATCH / notebook
        print(f"run by hand: reading {inputs.relative_to(ROOT)}/, writing to "
              f"{data_dir.relative_to(ROOT)}/ (git-ignored); set data_dir to write elsewhere")
    else:
        inputs = data_dir = Path(data_dir)
    figures_dir = Path(figures_dir) if figures_dir is not None else Path(data_dir) / FIGURES
    Path(data_dir).mkdir(parents=True, exist_ok=True)
    lock.hold(lock_folder(data_dir), f"notebook {notebook} (profile {profile})")
    return Path(inputs), Path(data_dir), figures_dir
