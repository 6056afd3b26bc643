"""Can the challenge tell populations apart? Both scores over seeds, positive controls,
equivalence (issue 36; docs/design.md, "A challenge that can tell populations apart").

A profile's contestants (``analysis.contestants``) are its seed study's ME-Last and CVT-Sig
joint return grids, RL-All's agents (trained once: a stratified bootstrap over them, as step
07), and the **positive controls**, populations that should come out more robust than their
plain counterparts (robustness-aware QD runs, paired by seed; RL pools trained on
randomised physics, resampled over their agents). Each is scored two ways
(``SCORES``): the paper's robustness score (the joint return grid's sum above the worst
return) and the gap closed (``evaluation.calibration``). Every ratio gets its 95% interval
and its 90% one: the verdicts read the first as step 07 does; *equivalent* (TOST at 5%)
means the 90% interval lies inside ``stats.EQUIVALENCE_MARGIN``. The challenge
*discriminates* when a positive control's 95% interval on gap closed lies above 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sigqd_utils.analysis import equal_standing, stats, study
from sigqd_utils.analysis.contestants import (
    Contestants,
    calibrated_contestants,
    control_return_grids,
    load_contestants,
    run_controls,
)
from sigqd_utils.analysis.robust_populations import seed_ratio, verdict
from sigqd_utils.analysis.robustness_aware import rl_dr_pool
from sigqd_utils.envs import environment
from sigqd_utils.evaluation import calibration, table
from sigqd_utils.evaluation.calibration import calibrate, calibrated_grid, search_grid
from sigqd_utils.evaluation.references import floor_policy, named_return_grid, reference_policies
from sigqd_utils.evaluation.robustness import Grid, ReturnGridSettings, load_return_grids
from sigqd_utils.plumbing import layout, parallel
from sigqd_utils.plumbing.progress import bar as progress_bar
from sigqd_utils.plumbing.provenance import read_json, write_json, write_npz, write_text

SCORES = ("paper", "gap_closed")
CONTROL_REGION = (1.0, np.inf)  # a positive control should be more robust: ratio > 1
CONTROL = "positive control: "  # how a control's claim begins (``control_claim``)
RL_BASELINE = "RL-All's {method}"  # what an RL positive control is compared with


def scorer(score: str, floor, ceiling, env):
    """Joint return grids (..., n_0, n_1) -> (...,) under ``score`` (one of SCORES)."""
    if score == "paper":
        worst = environment(env).return_bounds[0]
        return lambda joint: (np.asarray(joint, dtype=np.float64) - worst).sum(axis=(-2, -1))
    if score == "gap_closed":
        return lambda joint: calibration.gap_closed(joint, floor, ceiling, env)
    raise ValueError(f"score must be one of {', '.join(SCORES)}, got {score!r}")


def _intervals(samples) -> dict:
    lo, hi = stats.percentile_ci(samples, stats.CONFIDENCE)
    lo90, hi90 = stats.percentile_ci(samples, stats.EQUIVALENCE_CONFIDENCE)
    return dict(ci_low=lo, ci_high=hi, ci90_low=lo90, ci90_high=hi90)


def paired_ratio(x, y) -> dict:
    """mean(x) / mean(y) of seeds paired by index, its 95% and 90% paired-bootstrap CIs."""
    ours, (lo, hi) = seed_ratio(x, y, stats.CONFIDENCE)
    _, (lo90, hi90) = seed_ratio(x, y, stats.EQUIVALENCE_CONFIDENCE)
    return dict(ours=ours, ci_low=lo, ci_high=hi, ci90_low=lo90, ci90_high=hi90,
                basis=f"{len(x)} paired seeds")


def pool_scores(grids, score_of, resamples: int = stats.RL_RESAMPLES, seed: int = 0,
                size: int | None = None) -> tuple[float, np.ndarray]:
    """A pool's score (its agents' joint return grid) and its bootstrap (resamples,): each
    resample ``size`` agents (default: as many as it has) drawn with replacement."""
    grids = np.asarray(grids)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(grids), size=(resamples, size or len(grids)))
    boot = np.stack([grids[idx].max(axis=0) for idx in draws])
    return float(score_of(grids.max(axis=0))), np.asarray(score_of(boot), dtype=np.float64)


def rl_control_claim(c: Contestants, name: str, score_of,
                     resamples: int = stats.RL_RESAMPLES) -> dict:
    """An RL positive control at equal size: pool ``name`` against RL-All's agents of the
    method it was trained as, as many agents drawn from each (with replacement) as the
    smaller has, in every resample (a joint return grid is a maximum over agents, so a larger
    pool would win by its size) -> the ratio of their mean scores over the resamples, its
    95% and 90% percentile CIs, the verdict against ``CONTROL_REGION``."""
    method, grids = c.pools[name]
    base = c.rl_method(method)
    if not len(base):
        raise ValueError(f"{name}: RL-All has no {method} agents to compare it with")
    n = min(len(grids), len(base))
    (_, xb), (_, yb) = (pool_scores(f, score_of, resamples, seed, n)
                        for f, seed in ((grids, 1), (base, 2)))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = dict(ours=float(xb.mean() / yb.mean()), **_intervals(xb / yb),
                 basis=f"{n} of {len(grids)} {name} x {n} of {len(base)} RL-All {method} "
                       f"agents, {resamples} resamples")
    return dict(claim=control_claim(name, RL_BASELINE.format(method=method)), **r,
                verdict=verdict((r["ci_low"], r["ci_high"]), CONTROL_REGION))


def rl_scores(c: Contestants, score_of, resamples: int = stats.RL_RESAMPLES,
              seed: int = 0) -> tuple[float, np.ndarray]:
    """RL-All's score and its stratified bootstrap (resamples,), as step 07's."""
    boot = [score_of(c.rl_grids[idx].max(axis=0))
            for idx in stats.stratified_resamples(c.rl_labels, resamples, seed)]
    return float(score_of(c.rl_grids.max(axis=0))), np.asarray(boot, dtype=np.float64)


def scores(c: Contestants, score: str, floor, ceiling,
           resamples: int = stats.RL_RESAMPLES) -> pd.DataFrame:
    """Every population's score with its 95% CI (over seeds; RL-All by stratified
    bootstrap) -> rows: score, population, estimate, ci_low, ci_high, basis."""
    score_of = scorer(score, floor, ceiling, c.env)
    rows = []
    for name, joints in {**c.joints, **{k: j for k, (_, _, j) in c.controls.items()}}.items():
        x = score_of(joints)
        lo, hi = stats.mean_ci(x)
        rows.append((score, name, float(x.mean()), lo, hi, f"{len(x)} seeds"))
    point, boot = rl_scores(c, score_of, resamples)
    rows.append((score, "RL-All", point, *stats.percentile_ci(boot),
                 f"{len(boot)} stratified resamples of {len(c.rl_labels)} agents"))
    for name, (_, grids) in c.pools.items():
        point, boot = pool_scores(grids, score_of, resamples, seed=1)
        rows.append((score, name, point, *stats.percentile_ci(boot),
                     f"{len(boot)} resamples of {len(grids)} agents"))
    return pd.DataFrame(rows, columns=["score", "population", "estimate", "ci_low", "ci_high",
                                       "basis"])


def paper_claims(seed_scores: dict, rl: tuple[float, np.ndarray]) -> list[dict]:
    """The paper's two robustness claims of CVT-Sig and, where it ran, of CVT-Sig-fit, from
    per-seed scores {population: (S,)} (ME-Last's among them) and RL-All's (score, its
    bootstrap) -> rows: claim, ours, ci_low, ci_high, ci90_low, ci90_high, basis, verdict."""
    me, (point, boot) = seed_scores["ME-Last"], rl
    rows = []
    for name in ("CVT-Sig", equal_standing.FIT_LABEL):
        if name not in seed_scores:
            continue
        x = seed_scores[name]
        first, second = (equal_standing.claim_for(c, name) for c in table.CLAIMS[:2])
        r = paired_ratio(x, me)
        rows.append(dict(claim=first.text, **r, verdict=table.verdict(first, (r["ci_low"],
                                                                             r["ci_high"]))))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = stats.bootstrap_means(x, len(boot)) / boot
        r = dict(ours=float(x.mean() / point), **_intervals(ratio),
                 basis=f"{len(x)} seeds x {len(boot)} RL-All resamples")
        rows.append(dict(claim=second.text, **r, verdict=on_par(second, r)))
    return rows


def claim_rows(c: Contestants, score: str, floor, ceiling,
               resamples: int = stats.RL_RESAMPLES) -> pd.DataFrame:
    """The paper's two robustness claims (``paper_claims``) and the positive controls under
    ``score``, and where ``c`` has its agents' return grids the paper's claims at equal team size
    (``equal_standing.KS``) -> rows: score, claim, k (the team size; empty: whole
    populations), ours, ci_low, ci_high, ci90_low, ci90_high, basis, verdict, equivalent
    (the 90% CI inside the margin: "no difference")."""
    score_of = scorer(score, floor, ceiling, c.env)
    rows = paper_claims({name: score_of(j) for name, j in c.joints.items()},
                        rl_scores(c, score_of, resamples))
    for name, (baseline, _, _) in c.controls.items():
        joints, base = c.baseline(name)
        r = paired_ratio(score_of(joints), score_of(base))
        rows.append(dict(claim=control_claim(name, baseline), **r,
                         verdict=verdict((r["ci_low"], r["ci_high"]), CONTROL_REGION)))
    rows += [rl_control_claim(c, name, score_of, resamples) for name in c.pools]
    out = pd.DataFrame(rows)
    if c.return_grids:
        out = pd.concat([out, equal_standing.equal_size_claims(
            c.return_grids, c.rl_grids, c.rl_labels, equal_standing.cell_values(
                score, floor, ceiling, c.env), score_of, paper_claims,
            resamples=resamples)], ignore_index=True)
    else:
        out["k"] = np.nan
    out["equivalent"] = [stats.equivalent((lo, hi)) for lo, hi in
                         zip(out["ci90_low"], out["ci90_high"])]
    out.insert(0, "score", score)
    out.insert(2, "k", out.pop("k").astype("Int64"))
    return out


def control_claim(name: str, baseline: str) -> str:
    return f"{CONTROL}{name} / {baseline} robustness > 1"


def is_rl_control(claim: str) -> bool:
    """Whether a claim's text is an RL positive control's (``rl_control_claim``)."""
    return claim.startswith(CONTROL) and f" / {RL_BASELINE.format(method='')}" in claim


def is_control(claims: pd.DataFrame) -> pd.Series:
    """Which rows of a claims table are positive controls (bool, by row)."""
    return claims["claim"].astype(str).str.startswith(CONTROL)


def on_par(claim: table.Claim, r: dict) -> str:
    """An "on par" claim: *equivalent* when the 90% CI lies in the claim's region (TOST),
    else step 07's reading of the 95% CI (contradicted or inconclusive)."""
    if stats.equivalent((r["ci90_low"], r["ci90_high"]), (claim.low, claim.high)):
        return "equivalent"
    return table.verdict(claim, (r["ci_low"], r["ci_high"]))


def discriminates(claims: pd.DataFrame) -> str:
    """Whether the challenge tells populations apart, from the positive controls on gap
    closed: "yes" (a control's 95% CI above 1), "reversed" (every control's CI below 1: the
    challenge resolves a difference, but the robustness-aware populations are the less
    robust, so they do not control it), "no" (the CIs reach 1), or "no control" (none ran:
    the profile's verdicts are untested)."""
    rows = claims[(claims["score"] == "gap_closed") & is_control(claims)]
    if rows.empty:
        return "no control"
    if (rows["verdict"] == "supported").any():
        return "yes"
    return "reversed" if (rows["verdict"] == "contradicted").all() else "no"


def challenge(data_dir, out_dir, seeds, search_shape=calibration.SEARCH_SHAPE,
              search_rollouts: int = 5, controls: tuple = (), calibrated_seeds=(),
              settings: study.StudySettings | None = None, rl_dr: dict | None = None,
              progress: bool = True) -> dict:
    """Step 10: the floor and the references on the profile's challenge grid (step 05's),
    the calibration (search grid, rule, calibrated grid with the floor and references on
    it), the ceiling over every contestant and reference, and both scores with their
    claims -> dict(record, grid, arrays, calibrated, search, scores, claims), written into
    ``out_dir`` (the results folder: ``layout.CHALLENGE_*``). First ``run_contestants``
    runs what ``controls`` ((StudySettings, seeds) of step 10's own positive controls),
    ``rl_dr`` (the RL positive control) and ``settings`` (CVT-Sig-fit where they have
    ``cvt_sig_fit``) ask for. ``calibrated_seeds`` (with the study's ``settings``): the
    second challenge, on the calibrated grid (``calibrated_contestants``); its rows in
    ``scores`` and ``claims`` have ``grid`` "calibrated", the others "challenge"."""
    fit_record, cells = run_contestants(data_dir, out_dir, seeds, controls, settings, rl_dr,
                                        progress)
    contestants, grid = load_contestants(data_dir, seeds, controls_dir=out_dir)
    record = read_json(Path(data_dir) / f"{layout.RETURN_GRIDS}.json") or {}
    made = ReturnGridSettings.of(record, grid)
    env = grid.env.id

    policies = (floor_policy(env), *reference_policies(env))
    search = search_grid(env, search_shape)
    on_grid, on_search, record, calibrated, on_calibrated = calibration_run(
        grid, search, [p.name for p in policies], made, search_rollouts, progress)
    references = {k: v for k, v in on_grid.items() if k != "floor"}
    ceiling = np.max([contestants.best(), *references.values()], axis=0)
    floor = on_grid["floor"]
    arrays = dict(floor=floor, ceiling=ceiling, deciding=calibration.deciding(floor, ceiling, env),
                  **{f"reference_{k}": v for k, v in references.items()})
    cal_arrays = {("floor" if k == "floor" else f"reference_{k}"): v
                  for k, v in on_calibrated.items()}
    cal_refs = {k: v for k, v in on_calibrated.items() if k != "floor"}
    record.update(
        policies={p.name: p.description for p in policies},
        challenge_grid=dict(grid.record(), **calibration.grid_numbers(
            floor, references, ceiling, grid)),
        calibrated_grid=dict(calibrated.record(), **calibration.grid_numbers(
            on_calibrated["floor"], cal_refs, np.max(list(cal_refs.values()), axis=0),
            calibrated)),
        rollouts=made.rollouts, search_rollouts=search_rollouts, seeds=contestants.seeds,
        controls=sorted([*contestants.controls, *contestants.pools]),
        team_sizes=list(equal_standing.KS), **fit_record)
    scored, claims = both_scores(contestants, floor, ceiling, "challenge")
    record["discriminates"] = discriminates(claims)
    if calibrated_seeds:
        if settings is None:
            raise ValueError("calibrated_seeds need the seed study's settings (settings=)")
        cal_scored, cal_claims, record["calibrated_challenge"] = calibrated_challenge(
            settings, calibrated_seeds, data_dir, out_dir, calibrated, cal_arrays, progress)
        scored = pd.concat([scored, cal_scored], ignore_index=True)
        claims = pd.concat([claims, cal_claims], ignore_index=True)
    result = dict(record=record, grid=grid, arrays=arrays, calibrated=(calibrated, on_calibrated),
                  calibrated_arrays=cal_arrays, search=(search, on_search), scores=scored,
                  claims=claims, occupancy=cells)
    write_challenge(out_dir, result)
    return result


def run_contestants(data_dir, out_dir, seeds, controls: tuple = (),
                    settings: study.StudySettings | None = None, rl_dr: dict | None = None,
                    progress: bool = True) -> tuple[dict, object]:
    """What step 10 computes before it loads its contestants (each reused when made): its
    own positive controls (``run_controls``, unless step 09 made them), the RL positive
    control (``robustness_aware.rl_dr_pool``, in ``layout.CHALLENGE_RL_DR``) and CVT-Sig-fit's
    runs for every seed (``equal_standing.cvt_fit_contestant``; its cells beside CVT-Sig's
    in ``layout.CVT_FIT_OCCUPANCY``) -> (CVT-Sig-fit's record {"cvt_sig_fit": ...} or {},
    its occupancy or None)."""
    if controls and not all(control_return_grids(data_dir, None, k, seeds) for k in study.KINDS):
        run_controls(*controls, data_dir, out_dir, progress=progress)
    if rl_dr:
        if settings is None:
            raise ValueError("rl_dr needs the seed study's settings (settings=)")
        rl_dr_pool(settings, rl_dr, data_dir, Path(out_dir) / layout.CHALLENGE_RL_DR,
                   progress=progress)
    if settings is None or not settings.cvt_sig_fit:
        return {}, None
    fitted, cells = equal_standing.cvt_fit_contestant(settings, seeds, data_dir, out_dir,
                                                      progress)
    return dict(cvt_sig_fit=fitted), cells


def write_challenge(out_dir, result: dict) -> None:
    """Step 10's files (``layout.CHALLENGE_*``) from ``challenge``'s result, each atomically."""
    out, grid = Path(out_dir), result["grid"]
    (calibrated, _), (search, on_search) = result["calibrated"], result["search"]
    write_npz(out / layout.CHALLENGE_ARRAYS, **result["arrays"], **grid.arrays())
    write_npz(out / layout.CHALLENGE_CALIBRATED, **result["calibrated_arrays"],
              **calibrated.arrays())
    write_npz(out / layout.CHALLENGE_SEARCH, floor=on_search["floor"],
              **{f"reference_{k}": v for k, v in on_search.items() if k != "floor"},
              **search.arrays())
    for path, table_ in ((layout.CHALLENGE_SCORES, result["scores"]),
                         (layout.CHALLENGE_CLAIMS, result["claims"])):
        write_text(out / path, table_.to_csv(index=False, float_format="%.6g"))
    write_json(out / layout.CHALLENGE_RECORD, result["record"])


def calibration_run(grid: Grid, search: Grid, names, made: ReturnGridSettings,
                    search_rollouts: int, progress: bool = True):
    """The floor and references (``names``) on the challenge ``grid`` and the ``search``
    grid, the calibration from the search, and the floor and references again on the
    calibrated grid -> (on grid, on search, calibration record, calibrated Grid, on it)."""
    env = grid.env.id
    on_grid, on_search = reference_return_grids(
        env, names, [(grid, made.rollouts), (search, search_rollouts)], made, progress)
    record = calibrate(on_search["floor"], {k: v for k, v in on_search.items() if k != "floor"},
                       search)
    calibrated = calibrated_grid(record, grid.shape)
    on_calibrated, = reference_return_grids(env, names, [(calibrated, made.rollouts)], made,
                                        progress)
    return on_grid, on_search, record, calibrated, on_calibrated


def calibrated_challenge(settings: study.StudySettings, seeds, data_dir, out_dir,
                         calibrated: Grid, arrays: dict, progress: bool = True):
    """The second challenge, on the ``calibrated`` grid whose floor and references are in
    ``arrays`` (its ceiling and deciding cells added there) -> (scores, claims, record)."""
    cal = calibrated_contestants(settings, seeds, data_dir, out_dir, calibrated,
                                 progress=progress)
    references = [v for k, v in arrays.items() if k.startswith("reference_")]
    ceiling = np.max([cal.best(), *references], axis=0)
    arrays.update(ceiling=ceiling, deciding=calibration.deciding(arrays["floor"], ceiling,
                                                                 cal.env))
    scored, claims = both_scores(cal, arrays["floor"], ceiling, "calibrated")
    return scored, claims, dict(
        seeds=cal.seeds, controls=sorted(cal.controls), discriminates=discriminates(claims),
        deciding=int(arrays["deciding"].sum()), cells=int(arrays["deciding"].size))


def read_occupancy(out_dir) -> pd.DataFrame | None:
    """CVT-Sig's and CVT-Sig-fit's cells per seed (``equal_standing.occupancy``), or None
    where CVT-Sig-fit did not run."""
    path = Path(out_dir) / layout.CVT_FIT_OCCUPANCY
    return pd.read_csv(path) if path.exists() else None


def reference_return_grids(env: str, names, grids, made: ReturnGridSettings,
                       progress: bool = True) -> list[dict]:
    """The floor's and references' return grids (``names``) on each of ``grids`` [(Grid,
    rollouts)] in gymnasium, one return grid per task on local processes (gymnasium steps in
    Python, one core each) -> [{name: (n_0, n_1)} per grid]."""
    jobs = [(env, name, on, rollouts, made.seed, made.protocol)
            for on, rollouts in grids for name in names]
    with parallel.executor() as pool, \
            progress_bar(total=len(jobs), desc=f"{env} floor and references", unit="grid",
                         disable=not progress) as bar:
        found = iter(parallel.run_jobs(pool, named_return_grid, jobs, bar))
    return [{name: next(found) for name in names} for _ in grids]


def both_scores(c: Contestants, floor, ceiling, grid: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``scores`` and ``claim_rows`` of every score in SCORES, each row marked with ``grid``
    (which challenge: "challenge" or "calibrated")."""
    scored = pd.concat([scores(c, s, floor, ceiling) for s in SCORES], ignore_index=True)
    claims = pd.concat([claim_rows(c, s, floor, ceiling) for s in SCORES], ignore_index=True)
    return scored.assign(grid=grid), claims.assign(grid=grid)


def on_grid(table_: pd.DataFrame, grid: str = "challenge") -> pd.DataFrame:
    """The rows of a step 10 scores or claims table on ``grid`` ("challenge": step 05's)."""
    return table_[table_["grid"] == grid].reset_index(drop=True)


def read_grid(path, grid: str | None = "challenge") -> pd.DataFrame:
    """A step 10 scores or claims CSV (``layout.CHALLENGE_SCORES``, ``CHALLENGE_CLAIMS``),
    its rows on ``grid`` only (None: every row, for ``on_grid`` to split)."""
    found = pd.read_csv(path)
    if "grid" not in found:
        raise ValueError(f"{path} has no grid column: it was written before the calibrated "
                         f"challenge; rerun that profile's step 10")
    return found if grid is None else on_grid(found, grid)


def load_challenge(out_dir) -> dict:
    """What ``challenge`` wrote into ``out_dir``, read back as it returned it (a redraw)."""
    out = Path(out_dir)
    record = read_json(out / layout.CHALLENGE_RECORD)
    if record is None:
        raise ValueError(f"{out / layout.CHALLENGE_RECORD} is missing: run step 10 first")
    # arrays beside their grid, as return grids are saved
    main, grid = load_return_grids(out / layout.CHALLENGE_ARRAYS)
    calibrated, cal_grid = load_return_grids(out / layout.CHALLENGE_CALIBRATED)
    search, search_grid_ = load_return_grids(out / layout.CHALLENGE_SEARCH)

    def by_policy(found):  # {"floor": ..., "reference_<name>": ...} -> {"floor", "<name>"}
        return {k.removeprefix("reference_"): v for k, v in found.items()
                if k == "floor" or k.startswith("reference_")}
    return dict(record=record, grid=grid, arrays=main,
                calibrated=(cal_grid, by_policy(calibrated)), calibrated_arrays=calibrated,
                search=(search_grid_, by_policy(search)),
                scores=pd.read_csv(out / layout.CHALLENGE_SCORES),
                claims=pd.read_csv(out / layout.CHALLENGE_CLAIMS),
                occupancy=read_occupancy(out))
