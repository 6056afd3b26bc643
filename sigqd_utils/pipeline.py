"""Run the paper's notebooks in order with papermill.

    python -m sigqd_utils.pipeline --profile quick [--only 02_me_last] [--force]
                                   [--scheduler tcp://HOST:8786] [--status]

Each step is a notebook of ``notebooks/``, executed on the project's Jupyter
kernel with the parameters of ``params/<profile>.yaml``; the executed copy goes
to ``data/<profile>/executed/``. A step is skipped when its inputs (notebook,
parameters, the ``sigqd_utils`` modules it imports, environment.txt, the
outputs of the steps it reads) hash to what its stamp in
``data/<profile>/stamps/`` recorded and its outputs are still there.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from tqdm.auto import tqdm

from .parallel import SCHEDULER_ENV, scheduler_address
from .provenance import ROOT, file_hash, write_json

NOTEBOOKS = ROOT / "notebooks"
PARAMS = ROOT / "params"
KERNEL = "sigqd"
SOURCE = ROOT / "sigqd_utils"
ENVIRONMENT = ROOT / "environment.txt"


@dataclass(frozen=True)
class Step:
    name: str
    outputs: tuple[str, ...]  # relative to data_dir, or "figures/<name>" for figures_dir
    reads: tuple[str, ...] = ()  # earlier steps whose outputs this one reads
    compares: tuple[str, ...] = ()  # files of params["compare_profile"] read when present


STEPS = (
    Step("01_signature_demo", ("fig1_signatures.npz", "figures/fig1_signatures.png",
                               "figures/fig1_signatures.pdf")),
    Step("02_me_last", ("me_last.npz", "me_last.json", "me_last_history.csv")),
    Step("03_cvt_sig", ("cvt_sig.npz", "cvt_sig.json", "cvt_sig_history.csv",
                        "cvt_centroids.npy")),
    Step("04_rl_baselines", ("rl_all.npz", "rl_all.json", "rl_all_agents.csv", "rl_all_models",
                             "figures/rl_all_training.png")),
    Step("05_robustness", ("profiles.npz", "profiles.json",
                           *(f"figures/fig2_robustness_{k}.{ext}"
                             for k in ("me_last", "cvt_sig", "rl_all") for ext in ("png", "pdf"))),
         reads=("02_me_last", "03_cvt_sig", "04_rl_baselines")),
    Step("06_table1", ("table1.csv", "table1.md", "figures/table1.md"),
         reads=("02_me_last", "03_cvt_sig", "04_rl_baselines", "05_robustness"),
         compares=("table1.csv",)),
    Step("07_seeds", ("seeds", *(f"figures/seeds_{name}.{ext}"
                                 for name in ("table1", "claims", "robustness")
                                 for ext in ("png", "pdf"))),
         reads=("02_me_last", "03_cvt_sig", "04_rl_baselines", "05_robustness")),
)
STEP_NAMES = tuple(s.name for s in STEPS)


class PipelineError(Exception):
    """A message for the user; printed without a traceback."""


def profiles() -> list[str]:
    return sorted(p.stem for p in PARAMS.glob("*.yaml"))


def load_profile(profile: str) -> dict:
    path = PARAMS / f"{profile}.yaml"
    if not path.exists():
        raise PipelineError(f"unknown profile {profile!r}; valid profiles: "
                            f"{', '.join(profiles())} (files in params/)")
    try:
        with open(path) as f:
            cfg = yaml.safe_load(f) or {}
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(err, "problem", None) or str(err)
        raise PipelineError(f"{path}: {where}{problem} (not valid YAML)") from None
    if not isinstance(cfg, dict) or not all(isinstance(cfg.get(k, {}) or {}, dict)
                                            for k in ("common", "notebooks")):
        raise PipelineError(f"{path}: must be a mapping with 'common' and 'notebooks' "
                            f"mappings (see params/quick.yaml)")
    unknown = set(cfg.get("notebooks", {}) or {}) - set(STEP_NAMES)
    if unknown:
        raise PipelineError(f"{path}: unknown notebooks {sorted(unknown)}; "
                            f"valid: {', '.join(STEP_NAMES)}")
    return cfg


def step_parameters(cfg: dict, step: str, profile: str, data_dir: Path,
                    figures_dir: Path) -> dict:
    """What papermill injects: common settings, then the notebook's own, then paths."""
    params = dict(cfg.get("common", {}))
    params.update((cfg.get("notebooks", {}) or {}).get(step, {}) or {})
    params.update(profile=profile, data_dir=str(data_dir), figures_dir=str(figures_dir))
    return params


def output_path(out: str, data_dir: Path, figures_dir: Path) -> Path:
    return figures_dir / out[len("figures/"):] if out.startswith("figures/") else data_dir / out


def dirs_for(profile: str, cfg: dict) -> tuple[Path, Path]:
    data_dir = ROOT / "data" / profile
    figures_dir = ROOT / cfg.get("figures_dir", f"data/{profile}/figures")
    return data_dir, figures_dir


def _imports(tree: ast.AST, package: str | None) -> set[str]:
    """Names of sigqd_utils modules that ``tree`` imports (``package``: for relative ones)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package if node.level else node.module
            base = f"{base}.{node.module}" if node.level and node.module else base
            names = [base or ""] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        found |= {n.split(".")[1] for n in names if n.startswith(f"{SOURCE.name}.")}
    return found


def source_files(notebook: Path) -> list[Path]:
    """The sigqd_utils modules a notebook imports, directly or through each other."""
    cells = json.loads(notebook.read_text())["cells"]
    code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    try:
        todo = _imports(ast.parse(code), None)
    except SyntaxError:  # IPython magics: be safe, depend on everything
        todo = {f.stem for f in SOURCE.glob("*.py")}
    todo.add("__init__")
    seen = set()
    while todo:
        name = todo.pop()
        f = SOURCE / f"{name}.py"
        if name in seen or not f.exists():
            continue
        seen.add(name)
        todo |= _imports(ast.parse(f.read_text()), SOURCE.name)
    return sorted(SOURCE / f"{n}.py" for n in seen)


def input_hash(step: Step, params: dict, stamps_dir: Path) -> str:
    """Hash of what the step's outputs depend on: its notebook, the sigqd_utils modules
    it imports, the pinned environment, its parameters, the outputs of the steps it reads."""
    notebook = NOTEBOOKS / f"{step.name}.ipynb"
    h = hashlib.sha256()
    h.update(file_hash(notebook, *source_files(notebook), ENVIRONMENT).encode())
    # paths relative to the checkout: a fresh clone elsewhere has the same hashes
    where = {k: os.path.relpath(params[k], ROOT) for k in ("data_dir", "figures_dir")
             if k in params}
    h.update(json.dumps({**params, **where}, sort_keys=True, default=str).encode())
    by_name = {s.name: s for s in STEPS}
    for upstream in step.reads:
        stamp = read_stamp(stamps_dir / f"{upstream}.json")
        if stamp is None:
            raise PipelineError(f"step {step.name} reads the outputs of {upstream}, which has "
                                f"not run for this profile: run it first (drop --only)")
        outputs = [output_path(o, Path(params["data_dir"]), Path(params["figures_dir"]))
                   for o in by_name[upstream].outputs]
        if not all(p.exists() for p in outputs) or file_hash(*outputs) != stamp["output_hash"]:
            raise PipelineError(f"step {step.name} reads the outputs of {upstream}, which "
                                f"changed or went missing since {upstream} ran: rerun "
                                f"{upstream} first (drop --only, or --only {upstream})")
        h.update(stamp["output_hash"].encode())
    if params.get("reuse_profile"):  # this step copies its outputs from another profile
        other = params["reuse_profile"]
        stamp = read_stamp(ROOT / "data" / other / "stamps" / f"{step.name}.json")
        if stamp is None:
            raise PipelineError(f"step {step.name} reuses the outputs of profile {other!r}, "
                                f"which has not run it: run `make reproduce PROFILE={other}` first")
        h.update(stamp["output_hash"].encode())
    if params.get("compare_profile"):
        for name in step.compares:
            f = ROOT / "data" / params["compare_profile"] / name
            h.update((file_hash(f) if f.exists() else f"{name} absent").encode())
    return h.hexdigest()


def step_state(step: Step, cfg: dict, profile: str, data_dir: Path,
               figures_dir: Path) -> tuple[dict, list[Path], dict | None]:
    """A step's injected parameters, its output paths, and its stamp (None if never run)."""
    params = step_parameters(cfg, step.name, profile, data_dir, figures_dir)
    outputs = [output_path(o, data_dir, figures_dir) for o in step.outputs]
    return params, outputs, read_stamp(data_dir / "stamps" / f"{step.name}.json")


def read_stamp(path: Path) -> dict | None:
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError):
        return None


def execute(step: Step, params: dict, executed: Path, cwd: Path) -> None:
    import papermill as pm
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
    try:
        KernelSpecManager().get_kernel_spec(KERNEL)
    except NoSuchKernel:
        raise PipelineError(f"Jupyter kernel {KERNEL!r} is not installed: run `make venv` "
                            f"(it registers the kernel of .venv)") from None
    try:
        pm.execute_notebook(str(NOTEBOOKS / f"{step.name}.ipynb"), str(executed),
                            parameters=params, kernel_name=KERNEL, cwd=str(cwd),
                            progress_bar=False, log_output=False)
    except pm.PapermillExecutionError as err:
        raise PipelineError(
            f"step {step.name} failed: notebooks/{step.name}.ipynb, cell {err.exec_count} "
            f"raised {err.ename}: {err.evalue}\n  the executed copy with the traceback: "
            f"{executed}\n  outputs of earlier steps are untouched") from None


def run(profile: str, only: str | None = None, force: bool = False,
        scheduler: str | None = None) -> list[dict]:
    """Run the steps of ``profile`` (or only one); ``scheduler``: a Dask address for 04."""
    cfg = load_profile(profile)
    os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))  # kernels inherit it
    if scheduler:  # the kernels inherit it; results do not depend on it, so not hashed
        os.environ[SCHEDULER_ENV] = scheduler_address(scheduler)
    if only is not None and only not in STEP_NAMES:
        raise PipelineError(f"unknown step {only!r}; valid steps: {', '.join(STEP_NAMES)}")
    data_dir, figures_dir = dirs_for(profile, cfg)
    stamps_dir, executed_dir = data_dir / "stamps", data_dir / "executed"
    for d in (data_dir, figures_dir, stamps_dir, executed_dir):
        d.mkdir(parents=True, exist_ok=True)
    steps = [s for s in STEPS if only in (None, s.name)]
    report = []
    bar = tqdm(steps, desc=f"sigqd {profile}", unit="step")
    for step in bar:
        bar.set_postfix_str(step.name)
        params, outputs, stamp = step_state(step, cfg, profile, data_dir, figures_dir)
        digest = input_hash(step, params, stamps_dir)
        if not force and is_current(stamp, digest, outputs):
            tqdm.write(f"  {step.name:20s} unchanged, skipped (ran in {stamp['seconds']:.1f} s)")
            report.append(dict(step=step.name, skipped=True, seconds=stamp["seconds"]))
            continue
        t0 = time.perf_counter()
        execute(step, params, executed_dir / f"{step.name}.ipynb", NOTEBOOKS)
        seconds = time.perf_counter() - t0
        missing = [str(p) for p in outputs if not p.exists()]
        if missing:
            raise PipelineError(f"step {step.name} ran but did not write {missing}")
        write_json(stamps_dir / f"{step.name}.json",
                   dict(step=step.name, input_hash=digest, output_hash=file_hash(*outputs),
                        seconds=seconds, finished=time.strftime("%Y-%m-%d %H:%M:%S"),
                        parameters=params))
        tqdm.write(f"  {step.name:20s} done in {seconds:.1f} s")
        report.append(dict(step=step.name, skipped=False, seconds=seconds))
    return report


def is_current(stamp: dict | None, digest: str, outputs: list[Path]) -> bool:
    """True if the stamp records these inputs and the outputs it hashed are still there."""
    return bool(stamp and stamp.get("input_hash") == digest and all(p.exists() for p in outputs)
                and file_hash(*outputs) == stamp.get("output_hash"))


def status(profile: str) -> list[dict]:
    """Per step of ``profile``: "current", "stale" or "not run", and its last wall time."""
    cfg = load_profile(profile)
    data_dir, figures_dir = dirs_for(profile, cfg)
    rows = []
    for step in STEPS:
        params, outputs, stamp = step_state(step, cfg, profile, data_dir, figures_dir)
        try:
            digest = input_hash(step, params, data_dir / "stamps")
        except PipelineError:
            digest = None  # an upstream step has not run
        state = "not run" if stamp is None else (
            "current" if digest and is_current(stamp, digest, outputs) else "stale")
        rows.append(dict(step=step.name, state=state,
                         seconds=stamp["seconds"] if stamp else None,
                         finished=stamp.get("finished") if stamp else None))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sigqd_utils.pipeline",
                                 description="Run the sigqd notebooks in order with papermill.")
    ap.add_argument("--profile", default="quick", help=f"one of {', '.join(profiles())}")
    ap.add_argument("--only", help=f"run one step: {', '.join(STEP_NAMES)}")
    ap.add_argument("--force", action="store_true", help="rerun even if inputs are unchanged")
    ap.add_argument("--status", action="store_true",
                    help="print each step's state (current, stale, not run) and wall time")
    ap.add_argument("--scheduler", help="train RL-All on the Dask cluster at this address "
                    f"(tcp://HOST:8786; default ${SCHEDULER_ENV}, else local processes)")
    args = ap.parse_args(argv)
    try:
        if args.status:
            for row in status(args.profile):
                secs = f"{row['seconds']:8.1f} s" if row["seconds"] is not None else ""
                print(f"{row['step']:20s} {row['state']:8s} {secs}  {row['finished'] or ''}")
            return 0
        t0 = time.perf_counter()
        run(args.profile, args.only, args.force, args.scheduler)
        print(f"profile {args.profile}: finished in {time.perf_counter() - t0:.1f} s")
    except (PipelineError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
