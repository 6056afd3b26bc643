"""The pipeline's steps and profiles: which notebook writes what, with which modules.

A ``Step`` is a notebook of ``notebooks/``, the files it writes (relative to the
profile's results folder; ``figures/...`` for its figures folder), the package's
modules it computes and draws with ("methods.qd"; their imports follow), and the
earlier steps whose outputs it reads. A profile is ``params/<profile>.yaml``.
``Project`` says where all of these live: the checkout, or a test's sandbox.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.layout import figure, pair
from sigqd_utils.plumbing.modules import SOURCE
from sigqd_utils.plumbing.provenance import ROOT


class PipelineError(Exception):
    """A message for the user; printed without a traceback."""


@dataclass(frozen=True)
class Step:
    """A notebook, what it writes, the modules it computes and draws with, what it reads."""

    name: str
    outputs: tuple[str, ...]
    computes: tuple[str, ...] = ()  # modules its results depend on ("methods.qd")
    draws: tuple[str, ...] = ()  # modules that only make figures and tables
    reads: tuple[str, ...] = ()  # earlier steps whose outputs this one reads
    # files of params["compare_profile"] (or of every profile params["compare_profiles"]
    # names) read when present
    compares: tuple[str, ...] = ()
    # files of this profile's results (glob patterns) read as they are, without the stamps
    # of the steps that wrote them: the step runs on results committed by another checkout
    uses: tuple[str, ...] = ()
    # what it may write that is no result (run artefacts git ignores, e.g. RL-All's SB3 zips,
    # absent where it kept a committed pool): declared, neither required nor hashed
    optional: tuple[str, ...] = ()


QD = ("02_me_last", "03_cvt_sig")
POPULATION_STEPS = (*QD, "04_rl_baselines")
CONTRIBUTORS = ("me_last", "cvt_sig", "rl_all")
STEPS = (
    Step("01_signature_demo", (layout.FIG1, *figure("fig1_signatures")),
         computes=("methods.qd", "core.rollout", "core.signature"),
         draws=("presentation.plots",)),
    Step("02_me_last", (*pair("me_last"), *pair(layout.main_archive("me_last")),
                        layout.history("me_last"),
                        *figure("me_last_archive"), *figure("me_last_history")),
         computes=("methods.qd",), draws=("presentation.plots", "evaluation.table")),
    Step("03_cvt_sig", (*pair("cvt_sig"), *pair(layout.main_archive("cvt_sig")),
                        layout.history("cvt_sig"), layout.CENTROIDS,
                        *figure("cvt_sig_descriptors"), *figure("cvt_sig_history")),
         computes=("methods.qd", "core.signature"),
         draws=("presentation.plots", "evaluation.table")),
    Step("04_rl_baselines", (*pair(layout.RL), layout.rl_agents(), layout.rl_summary(),
                             *figure("rl_all_training")),
         computes=("methods.baselines",), draws=("presentation.plots", "evaluation.table"),
         optional=(layout.rl_models(),)),
    Step("05_robustness", (*pair(layout.RETURN_GRIDS),
                           *(f for k in CONTRIBUTORS
                             for f in (*figure(f"fig2_robustness_{k}"),
                                       *figure(f"robustness_contributors_{k}")))),
         computes=("evaluation.robustness", "core.population"),
         draws=("presentation.plots",), reads=POPULATION_STEPS),
    Step("06_table1", (layout.TABLE1_CSV, layout.TABLE1_MD,
                       f"{layout.FIGURES}/{layout.TABLE1_MD}"),
         computes=("evaluation.table", "evaluation.robustness"),
         reads=(*POPULATION_STEPS, "05_robustness"), compares=(layout.TABLE1_CSV,)),
    Step("07_seeds", (layout.SEEDS, *(f for name in ("table1", "claims", "robustness")
                                      for f in figure(f"seeds_{name}"))),
         computes=("analysis.study", "analysis.stats", "evaluation.table"),
         draws=("presentation.plots", "presentation.study_plots"),
         reads=(*POPULATION_STEPS, "05_robustness")),
    Step("08_protocols", (layout.PROTOCOLS, *figure("protocols")),
         computes=("analysis.protocols", "evaluation.robustness", "methods.qd",
                   "evaluation.table", "analysis.stats", "analysis.study"),
         draws=("presentation.plots",), reads=(*POPULATION_STEPS, "05_robustness", "07_seeds")),
    Step("09_populations", (layout.TEAMS, layout.SINGLE_AGENTS, layout.STEPPING_STONES,
                            layout.RANDOMISED, layout.ROBUST_REPORT, layout.ROBUST_ANSWERS,
                            *(f for name in ("teams", "single_agents", "descriptor_terms",
                                             "stepping_stones", "randomised",
                                             "randomised_answers")
                              for f in figure(name))),
         computes=("analysis.robust_populations", "analysis.robustness_aware",
                   "analysis.stepping_stones"),
         draws=("presentation.population_plots",),
         reads=(*POPULATION_STEPS, "05_robustness", "07_seeds")),
    # issue 36: floors, reference controllers, calibrated grids, the gap-closed score and the
    # positive controls of the profile's challenge; issue 37: CVT-Sig-fit's runs, the claims
    # at equal team size
    Step("10_challenge", (layout.CHALLENGE, layout.CVT_FIT, *figure("challenge")),
         computes=("analysis.discrimination",),
         draws=("presentation.study_plots", "analysis.challenge_report"),
         uses=layout.CHALLENGE_USES),
    # issue 17: the claims on every environment, from each environment's profile (its own
    # among them: their seed studies' files are hashed as they are, so it runs on results
    # committed by another checkout)
    Step("11_generalise", (layout.GENERALISE_CSV, layout.GENERALISE_MD, layout.GENERALISE_GLANCE,
                           *figure("generalise")),
         computes=("analysis.generalise",),
         draws=("presentation.study_plots", "analysis.generalise_report"),
         compares=layout.GENERALISE_READS),
)


@dataclass(frozen=True)
class Project:
    """Where the pipeline finds its notebooks, profiles and source, and writes results:
    the checkout by default; tests pass a sandbox ``root`` and their own ``steps``."""

    root: Path = ROOT
    steps: tuple[Step, ...] = STEPS
    source: Path = SOURCE  # the package whose modules the stamps hash
    environment: Path = ROOT / "environment.txt"  # the pinned environment, in every stamp
    notebooks: Path = field(default=None)
    params: Path = field(default=None)

    def __post_init__(self):
        object.__setattr__(self, "root", Path(self.root))
        for name in ("notebooks", "params"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, self.root / name)

    @property
    def step_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.steps)

    def step(self, name: str) -> Step:
        for s in self.steps:
            if s.name == name:
                return s
        raise PipelineError(f"unknown step {name!r}; valid steps: {', '.join(self.step_names)}")

    def notebook(self, step: str) -> Path:
        return self.notebooks / f"{step}.ipynb"

    def profile_steps(self, cfg: dict) -> tuple[Step, ...]:
        """The steps a profile runs: those its ``notebooks`` mapping names (the CartPole
        profiles every one; another environment's the steps that apply to it)."""
        listed = set(cfg.get("notebooks", {}) or {})
        return tuple(s for s in self.steps if s.name in listed)

    def profiles(self) -> list[str]:
        return sorted(p.stem for p in self.params.glob("*.yaml"))

    def load_profile(self, profile: str) -> dict:
        """``params/<profile>.yaml`` as a mapping, or one PipelineError naming the problem."""
        path = self.params / f"{profile}.yaml"
        if not path.exists():
            raise PipelineError(f"unknown profile {profile!r}; valid profiles: "
                                f"{', '.join(self.profiles())} (files in params/)")
        try:
            with open(path) as f:
                cfg = yaml.safe_load(f) or {}
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
            problem = " ".join(str(getattr(err, "problem", None) or err).split())  # one line
            raise PipelineError(f"{path}: {where}{problem} (not valid YAML)") from None
        if not isinstance(cfg, dict) or not all(isinstance(cfg.get(k, {}) or {}, dict)
                                                for k in ("common", "notebooks")):
            raise PipelineError(f"{path}: must be a mapping with 'common' and 'notebooks' "
                                f"mappings (see params/quick.yaml)")
        unknown = set(cfg.get("notebooks", {}) or {}) - set(self.step_names)
        if unknown:
            raise PipelineError(f"{path}: unknown notebooks {sorted(unknown)}; "
                                f"valid: {', '.join(self.step_names)}")
        return cfg

    def dirs_for(self, profile: str, cfg: dict) -> tuple[Path, Path]:
        """A profile's (results folder, figures folder)."""
        data_dir = self.root / "data" / profile
        figures_dir = self.root / cfg.get("figures_dir", f"data/{profile}/figures")
        return data_dir, figures_dir

    def result_files(self, profile: str) -> list[Path]:
        """Every output file of the profile's steps (folders expanded)."""
        cfg = self.load_profile(profile)
        data_dir, figures_dir = self.dirs_for(profile, cfg)
        return expand(output_path(o, data_dir, figures_dir)
                      for s in self.profile_steps(cfg) for o in s.outputs)


def output_path(out: str, data_dir: Path, figures_dir: Path) -> Path:
    """Where a step's output ``out`` (``figures/...`` or a results-folder name) lives."""
    prefix = f"{layout.FIGURES}/"
    return figures_dir / out[len(prefix):] if out.startswith(prefix) else data_dir / out


def result_paths(step: Step, data_dir: Path, figures_dir: Path) -> list[Path]:
    """A step's outputs other than figures: what the steps that read it depend on, so a
    redrawn figure does not rerun its readers."""
    return [output_path(o, data_dir, figures_dir) for o in step.outputs
            if not o.startswith(f"{layout.FIGURES}/")]


def expand(paths) -> list[Path]:
    """Files of ``paths``, folders expanded (hidden files and temporaries skipped)."""
    files = []
    for p in map(Path, paths):
        found = sorted(p.rglob("*")) if p.is_dir() else [p]
        files += [f for f in found if (f.is_file() or not f.exists()) and
                  not any(part.startswith(".") for part in f.relative_to(p.parent).parts)]
    return files


CHECKOUT = Project()
