"""Each notebook through papermill on the smoke profile: the pipeline's run of it
(``smoke_run``, shared with the site's test), each step's outputs checked here."""

import json

import numpy as np
import papermill as pm
import pytest
import yaml

from sigqd_utils.core.population import NAMES, Population
from sigqd_utils.methods.qd import load_history
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import read_json
from sigqd_utils.workflow import pipeline
from sigqd_utils.workflow.steps import CHECKOUT

SMOKE = yaml.safe_load(open(CHECKOUT.params / "smoke.yaml"))


@pytest.fixture(scope="module")
def out(smoke_run):
    return smoke_run


def ran(step, out):
    """The parameters the pipeline ran ``step`` of the smoke profile with into ``out``, from
    its run record (written once the step's declared outputs exist)."""
    stamp = read_json(out / layout.step_record(step))
    assert stamp is not None, f"{step} has no run record in {out}"
    return stamp["parameters"]


def test_01_signature_demo(out):
    ran("01_signature_demo", out)
    for ext in ("pdf", "png"):
        assert (out / "figures" / f"fig1_signatures.{ext}").stat().st_size > 10_000
    with np.load(out / "fig1_signatures.npz") as z:
        sig = z["expected_signature"]
        assert sig.shape == (3, 3905) and z["params"].shape == (3, 386)
        assert np.allclose(sig[:, 0], 1) and np.allclose(sig[:, 5], 0.5)
        assert ((z["returns"] >= 1) & (z["returns"] <= 500)).all()


def test_02_me_last(out):
    params = ran("02_me_last", out)
    pop = Population.load(out / "me_last")
    assert pop.descriptors.shape == (len(pop), 2) and len(pop) > 0
    assert pop.meta["generations"] == params["generations"]
    assert len(load_history(out / "me_last_history.csv")["generation"]) == params["generations"]
    assert (out / "figures" / "me_last_archive.png").exists()


def test_03_cvt_sig(out):
    ran("03_cvt_sig", out)
    pop = Population.load(out / "cvt_sig")
    assert pop.descriptors.shape == (len(pop), 155)
    assert np.load(out / "cvt_centroids.npy").shape == (625, 155)
    assert (out / "figures" / "cvt_sig_descriptors.png").exists()


def test_04_rl_baselines(out):
    params = ran("04_rl_baselines", out)
    pop = Population.load(out / "rl_all")
    n = params["agents_per_method"]
    assert pop.labels.tolist() == [m for m in ("PPO", "A2C", "TRPO", "ARS") for _ in range(n)]
    assert pop.activation.tolist() == ["tanh"] * 3 * n + ["relu"] * n
    assert pop.descriptors.shape == (4 * n, 0)
    assert len(list((out / "rl_all_models").glob("*.zip"))) == 4 * n
    assert (out / "figures" / "rl_all_training.png").exists()


def test_05_robustness(out):
    params = ran("05_robustness", out)
    shape = tuple(params["grid_shape"])
    with np.load(out / "return_grids.npz") as z:
        for key in ("me_last", "cvt_sig", "rl_all"):
            grids = z[key]
            assert grids.shape == (len(Population.load(out / key)), *shape)
            assert ((grids >= 0) & (grids <= 500)).all()
            for ext in ("pdf", "png"):
                assert (out / "figures" / f"fig2_robustness_{key}.{ext}").stat().st_size > 5_000


def test_06_table1(out):
    ran("06_table1", out)
    import pandas as pd
    t = pd.read_csv(out / "table1.csv")
    assert list(t.columns) == ["population", "number_of_solutions", "contributing_solutions",
                               "qd_score", "robustness_score", "average_reward"]
    assert t["population"].tolist() == ["ME-Last", "CVT-Sig", "RL-All"]
    assert np.allclose(t["average_reward"] * np.prod(SMOKE["notebooks"]["05_robustness"][
        "grid_shape"]), t["robustness_score"])
    # the table is Table 1 recomputed from the saved populations and return grids
    from sigqd_utils.evaluation import robustness, table
    return_grids, _ = robustness.load_return_grids(out / "return_grids")
    again = table.table1({k: Population.load(out / k) for k in NAMES}, return_grids)
    ours = table.read_csv(out / "table1.csv")
    assert np.allclose(again.to_numpy(float), ours.to_numpy(float), rtol=1e-6, equal_nan=True)
    text = (out / "table1.md").read_text()
    published = table.PAPER.loc["ME-Last", "number_of_solutions"]
    assert "## Summary" in text and f"| ME-Last | {published}" in text


def test_notebooks_are_committed_without_outputs():
    for nb in CHECKOUT.notebooks.glob("*.ipynb"):
        cells = json.loads(nb.read_text())["cells"]
        assert all(not c.get("outputs") for c in cells if c["cell_type"] == "code"), nb.name
        assert any("parameters" in c.get("metadata", {}).get("tags", []) for c in cells), nb.name


@pytest.mark.parametrize("step", [s.name for s in CHECKOUT.steps])
def test_a_parameters_cell_holds_the_profile_it_names(step):
    """Each step's parameters cell says whose values it holds (the quick profile's, or the
    paper's for a step quick does not run); every setting it declares equals that
    profile's (common settings included), so a notebook run by hand is that profile."""
    cells = json.loads(CHECKOUT.notebook(step).read_text())["cells"]
    cell = next(c for c in cells if "parameters" in c.get("metadata", {}).get("tags", []))
    source = "".join(cell["source"])
    declared = {}
    exec(source, declared)  # the project's own notebook: assignments of literals
    profile = declared["profile"]
    assert f"the {profile} profile's" in source.splitlines()[0], source.splitlines()[0]
    cfg = CHECKOUT.load_profile(profile)
    wanted = {**(cfg.get("common") or {}), **(cfg["notebooks"][step] or {})}
    differ = {k: (declared[k], v) for k, v in wanted.items()
              if k in declared and declared[k] != v}
    assert not differ, f"{step}'s parameters cell differs from params/{profile}.yaml: {differ}"


def test_07_seeds(out, tmp_path):
    params = ran("07_seeds", out)
    import pandas as pd

    from sigqd_utils.analysis import study
    from sigqd_utils.evaluation import table
    seeds = pd.read_csv(out / "seeds" / "table1_seeds.csv")
    assert seeds["seed"].tolist() == [s for s in params["seeds"] for _ in range(2)]
    main = pd.read_csv(out / "table1.csv").set_index("population")
    for _, row in seeds[seeds["seed"] == params["seed"]].iterrows():  # seed 0 is the main run
        assert row["number_of_solutions"] == main.loc[row["population"], "number_of_solutions"]
        assert row["robustness_score"] == main.loc[row["population"], "robustness_score"]
    claims = pd.read_csv(out / "seeds" / "claims.csv")
    assert set(claims["verdict"]) <= set(table.VERDICTS)
    assert "Probability of improvement" in (out / "seeds" / "summary.md").read_text()
    for name in ("table1", "claims", "robustness"):
        assert (out / "figures" / f"seeds_{name}.png").stat().st_size > 10_000
    # a seed job recomputing the main run's seed gives the main steps' population
    settings = study.StudySettings.from_parameters(params)
    return_grids = np.load(out / "return_grids.npz")
    for kind in study.KINDS:
        study.run_job(settings, kind, params["seed"], tmp_path)
        again = Population.load(study.seed_dir(tmp_path, params["seed"]) / kind)
        main_pop = Population.load(out / kind)
        assert np.array_equal(again.params, main_pop.params)
        assert np.array_equal(again.descriptors, main_pop.descriptors)
        with np.load(study.return_grids_path(tmp_path, params["seed"], kind)
                     .with_suffix(".npz")) as z:
            assert np.array_equal(z[layout.GRIDS_KEY], return_grids[kind])


def test_a_notebook_run_by_hand_reads_the_profile_and_writes_to_scratch():
    """No data_dir (as in JupyterLab): 06 reads the committed quick results and writes its
    Table 1 to the git-ignored data/scratch/06_table1/, leaving data/quick as it was."""
    quick = layout.profile_dir("quick")
    before = {p: p.stat().st_mtime_ns for p in quick.glob("*") if p.is_file()}
    scratch = CHECKOUT.root / "data" / layout.SCRATCH / "06_table1"
    scratch.mkdir(parents=True, exist_ok=True)
    out = pm.execute_notebook(str(CHECKOUT.notebooks / "06_table1.ipynb"),
                              str(scratch / "executed.ipynb"), kernel_name=pipeline.KERNEL,
                              cwd=str(CHECKOUT.notebooks), progress_bar=False)
    said = "".join(o.get("text", "") for c in out["cells"] for o in c.get("outputs", []))
    assert "run by hand: reading data/quick/, writing to data/scratch/06_table1/" in said
    assert (scratch / layout.TABLE1_CSV).read_bytes() == (quick / layout.TABLE1_CSV).read_bytes()
    assert {p: p.stat().st_mtime_ns for p in quick.glob("*") if p.is_file()} == before


def test_08_protocols(out):
    ran("08_protocols", out)
    import pandas as pd

    from sigqd_utils.analysis import protocols
    from sigqd_utils.evaluation import table
    ranked = pd.read_csv(out / "protocols" / "variants.csv")
    assert ranked["rank"].tolist() == list(range(1, len(ranked) + 1))
    assert (ranked["distance"].diff().dropna() >= 0).all()
    # every pole_length_mode x rl_actions, plus the training side under today's protocol
    names = set(ranked["variant"])
    assert {v.name for v in protocols.robustness_variants()} <= names
    assert "half,deterministic,main" in names and "half,deterministic,result,sig_time=none" \
        in names
    today = protocols.table_of(ranked[ranked["variant"] == "half,deterministic,result"].iloc[0])
    ours = table.read_csv(out / "table1.csv")
    assert np.allclose(today.to_numpy(float), ours[today.columns].to_numpy(float), rtol=1e-6,
                       equal_nan=True)
    assert (out / "figures" / "protocols.png").exists()
    assert "| paper |" in (out / "protocols" / "ranking.md").read_text()


def test_09_populations(out):
    params = ran("09_populations", out)
    import pandas as pd

    from sigqd_utils.analysis import robust_populations as rp
    from sigqd_utils.analysis import study, teams
    teams_csv = pd.read_csv(out / "teams" / "teams.csv")
    assert {"population", "seed", "k", "robustness_score", "method"} <= set(teams_csv.columns)
    assert set(teams_csv["method"]) == {"greedy", "exact"}
    # teams.csv recomputes from the return grids it was made from
    settings = rp.Settings.from_parameters(params)
    runs = {s: study.load_seed(settings.study, s, out / "seeds", out) for s in params["seeds"]}
    for s, r in runs.items():
        _, grids = r["cvt_sig"]
        got = teams_csv[(teams_csv.population == "CVT-Sig") & (teams_csv.seed == s)
                        & (teams_csv.method == "greedy")].sort_values("k")
        _, scores = teams.greedy(grids)
        assert np.allclose(got["robustness_score"].to_numpy()[:len(scores)], scores)
        exact = teams_csv[(teams_csv.population == "CVT-Sig") & (teams_csv.seed == s)
                          & (teams_csv.method == "exact")].set_index("k")["robustness_score"]
        for k, v in exact.items():  # exact is the optimum: at least greedy's team of k
            assert v >= got.set_index("k").loc[k, "robustness_score"] - 1e-9
    stepping = pd.read_csv(out / "stepping_stones" / "stepping.csv")
    assert set(stepping["team"]) == {"contributors", "random", "PPO"}
    assert (stepping["agents"] <= params["stepping"]["team_limit"]).all()
    randomised = pd.read_csv(out / "randomised" / "randomised.csv")
    assert {"CVT-Sig-DR", "ME-Last-DR", "PPO-DR", "CVT-Sig"} <= set(randomised["population"])
    eq = randomised[randomised.population.str.contains("PPO's steps")]
    ppo_steps = randomised.loc[randomised.population == "PPO-DR", "env_steps"].iloc[0]
    assert (eq["env_steps"] >= ppo_steps).all()  # stopped after the generation reaching it
    answers = pd.read_csv(out / "robust_answers.csv")
    assert set(answers["verdict"]) <= {"supported", "contradicted", "inconclusive"}
    assert set(answers["part"]) == {"Teams", "Single agents", "Stepping stones",
                                    "Robustness-aware search"}
    report = (out / "robust_populations.md").read_text()
    assert "In plain words" in report and "## Stepping stones" in report
    assert all(v in report for v in ("supported", "inconclusive")) or "contradicted" in report
    for name in ("teams", "single_agents", "descriptor_terms", "stepping_stones",
                 "randomised", "randomised_answers"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000


def test_steps_02_to_07_on_another_environment(tmp_path):
    """The smoke_envs profile (Pendulum-v1, the continuous one): steps 02-07 through
    papermill, each population in Pendulum's sizes and named by it, its RL pool SAC, TD3,
    TQC, Table 1 without the paper's (CartPole) column, robustness counted above the worst
    return, and the seed study's claims with verdicts."""
    import pandas as pd

    from sigqd_utils.envs import environment
    from sigqd_utils.evaluation.robustness import evaluate_population, load_return_grids
    cfg = yaml.safe_load(open(CHECKOUT.params / "smoke_envs.yaml"))
    env = environment(cfg["common"]["env"])
    steps = [s.name for s in CHECKOUT.profile_steps(cfg)]
    assert steps == ["02_me_last", "03_cvt_sig", "04_rl_baselines", "05_robustness",
                     "06_table1", "07_seeds", "10_challenge"]
    for step in steps:
        params = pipeline.Pipeline().step_parameters(cfg, step, "smoke_envs", tmp_path,
                                                     tmp_path / "figures")
        assert params.get("env", env.id) == env.id  # where the notebook declares it
        pm.execute_notebook(str(CHECKOUT.notebooks / f"{step}.ipynb"),
                            str(tmp_path / f"{step}.ipynb"), parameters=params,
                            kernel_name=pipeline.KERNEL, cwd=str(CHECKOUT.notebooks),
                            progress_bar=False)
    pops = {k: Population.load(tmp_path / k) for k in NAMES}
    assert all(p.env == env.id for p in pops.values())
    assert pops["me_last"].descriptors.shape[1] == 2
    assert (np.abs(pops["me_last"].descriptors[:, 0]) <= np.pi).all()  # θ wrapped
    assert pops["cvt_sig"].descriptors.shape[1] == 84  # (t, cos θ, sin θ, θ̇/8), depth 3
    assert pops["rl_all"].labels.tolist() == ["SAC", "TD3", "TQC"]
    return_grids, grid = load_return_grids(tmp_path / "return_grids")
    assert grid.env is env and return_grids["me_last"].shape == (len(pops["me_last"]), 4, 5)
    table = pd.read_csv(tmp_path / "table1.csv").set_index("population")
    joint = return_grids["cvt_sig"].max(axis=0)
    assert np.isclose(table.loc["CVT-Sig", "robustness_score"],
                      (joint - env.return_bounds[0]).sum())
    assert "published" not in (tmp_path / "table1.md").read_text()
    claims = pd.read_csv(tmp_path / "seeds" / "claims.csv")
    assert len(claims) == 4 and claims["verdict"].isin(
        ["supported", "contradicted", "inconclusive"]).all()
    # step 10 with its own positive controls (no step 09 on this profile)
    record = read_json(tmp_path / layout.CHALLENGE_RECORD)
    assert record["env"] == env.id and record["discriminates"] in ("yes", "reversed", "no")
    assert record["controls"] == ["CVT-Sig-DR", "ME-Last-DR", "SAC-DR"]
    sac_dr = Population.load(tmp_path / layout.CHALLENGE_RL_DR / "sac_dr")  # the RL control
    assert sac_dr.labels.tolist() == ["SAC-DR"] * 2 and sac_dr.hidden == pops["rl_all"].hidden
    assert sac_dr.meta["parameters"]["randomise"] == [list(grid.ranges[a])
                                                      for a in env.axis_names]
    claims = pd.read_csv(tmp_path / layout.CHALLENGE_CLAIMS)
    assert (claims["claim"] == "positive control: SAC-DR / RL-All's SAC robustness > 1").sum() == 2
    for kind in NAMES.keys() - {"rl_all"}:
        for s in cfg["notebooks"]["10_challenge"]["control_seeds"]:
            folder = tmp_path / layout.CHALLENGE_CONTROLS / f"seed_{s}"
            dr = Population.load(folder / f"{kind}_dr")
            assert dr.meta["parameters"]["randomise"] == [list(grid.ranges[a])
                                                          for a in env.axis_names]
            with np.load(folder / f"{kind}_dr_joint.npz") as z:  # only its joint is kept
                assert np.array_equal(z["joint"], evaluate_population(
                    dr, grid, cfg["notebooks"]["05_robustness"]["rollouts"]).max(axis=0))
    with np.load(tmp_path / layout.CHALLENGE_ARRAYS) as z:
        assert z["floor"].shape == (4, 5) and "reference_swing_up" in z.files
    # the calibrated challenge's controls draw their physics from the calibrated grid's ranges
    cal = record["calibrated_grid"]
    for s in cfg["notebooks"]["10_challenge"]["calibrated_seeds"]:
        dr = Population.load(tmp_path / layout.CHALLENGE_CALIBRATED_RUNS / f"seed_{s}"
                             / "me_last_dr")
        assert dr.meta["parameters"]["randomise"] == [cal[a] for a in env.axis_names]
    assert record["calibrated_challenge"]["discriminates"] in ("yes", "reversed", "no")


def test_10_challenge(out):
    """Step 10 on the smoke profile: floor, reference and ceiling arrays on step 05's grid
    (the ceiling at least every population's joint and every reference), the calibration
    record with its search and calibrated grids, both scores for every population, and the
    claims with the positive controls of step 09's robustness-aware runs."""
    import pandas as pd

    from sigqd_utils.analysis import discrimination
    from sigqd_utils.evaluation import calibration
    from sigqd_utils.evaluation.robustness import evaluate_population, load_return_grids
    params = ran("10_challenge", out)
    return_grids, grid = load_return_grids(out / "return_grids")
    with np.load(out / layout.CHALLENGE_ARRAYS) as z:
        arrays = {k: z[k] for k in z.files}
    assert {"floor", "ceiling", "deciding", "reference_lqr"} <= set(arrays)
    assert arrays["floor"].shape == grid.shape
    for grids in [*return_grids.values()]:
        assert (arrays["ceiling"] >= grids.max(axis=0)).all()
    assert (arrays["ceiling"] >= arrays["reference_lqr"]).all()
    record = read_json(out / layout.CHALLENGE_RECORD)
    assert record["search"]["shape"] == params["search_shape"]
    assert record["calibrated_grid"]["shape"] == list(grid.shape)
    assert record["controls"] == ["CVT-Sig-DR", "ME-Last-DR", "PPO-DR"]  # step 09's three
    assert record["discriminates"] in ("yes", "reversed", "no")
    everything = pd.read_csv(out / layout.CHALLENGE_SCORES)
    assert set(everything["grid"]) == {"challenge", "calibrated"}
    scores = discrimination.on_grid(everything)
    assert set(scores["score"]) == {"paper", "gap_closed"}
    assert set(scores["population"]) == {"ME-Last", "CVT-Sig", "CVT-Sig-fit", "RL-All",
                                         "ME-Last-DR", "CVT-Sig-DR", "PPO-DR"}
    gap = scores[scores["score"] == "gap_closed"]["estimate"]
    assert ((gap >= 0) & (gap <= 1)).all()
    all_claims = pd.read_csv(out / layout.CHALLENGE_CLAIMS)
    claims = discrimination.on_grid(all_claims)
    whole, teams = claims[claims["k"].isna()], claims[claims["k"].notna()]
    # on each score: two claims of CVT-Sig, two of CVT-Sig-fit, three controls; and the four
    # claims again at each team size
    assert len(whole) == 2 * 7 and len(teams) == 2 * 3 * 4
    assert sorted(set(teams["k"])) == [1, 5, 10]
    assert whole["claim"].str.contains("CVT-Sig-fit").sum() == 2 * 2
    check_cvt_sig_fit(out, params, record, scores, teams)
    claims = whole
    assert claims["verdict"].isin(["supported", "contradicted", "inconclusive",
                                   "equivalent"]).all()
    own = pd.read_csv(out / "seeds" / "claims.csv")  # the paper's score: step 07's ratios
    paper = claims[claims["score"] == "paper"].set_index("claim")
    for c in own.itertuples():
        if c.claim in paper.index:
            # step 07 writes three decimals
            assert abs(paper.loc[c.claim, "ours"] - c.ours) <= 5e-4
            assert abs(paper.loc[c.claim, "ci_low"] - c.ci_low) <= 5e-4
    assert "Discriminates" in (out / layout.CHALLENGE_REPORT).read_text()
    assert (out / "figures" / "challenge.png").stat().st_size > 10_000
    # the calibrated challenge: every population of its seeds on the calibrated grid, its
    # controls' runs on that grid's ranges, the ceiling above them all and the references
    contest = record["calibrated_challenge"]
    assert contest["seeds"] == params["calibrated_seeds"]
    assert contest["discriminates"] in ("yes", "reversed", "no")
    cal_claims = discrimination.on_grid(all_claims, "calibrated")
    assert len(cal_claims) == 2 * 4 and cal_claims["k"].isna().all()
    assert set(discrimination.on_grid(everything, "calibrated")["population"]) == set(
        scores["population"]) - {"CVT-Sig-fit", "PPO-DR"}
    cal_grid = calibration.calibrated_grid(record, grid.shape)
    with np.load(out / layout.CHALLENGE_CALIBRATED) as z:
        cal = {k: z[k] for k in z.files}
    me_last = Population.load(out / "me_last")  # seed 0's run, evaluated here on that grid
    joint = evaluate_population(me_last, cal_grid, params["robustness"]["rollouts"]).max(axis=0)
    runs = out / layout.CHALLENGE_CALIBRATED_RUNS / "seed_0"
    with np.load(runs / "me_last_joint.npz") as z:
        assert np.array_equal(z["joint"], joint)
    assert (cal["ceiling"] >= joint).all() and (cal["ceiling"] >= cal["reference_lqr"]).all()
    dr = Population.load(runs / "cvt_sig_dr")
    assert dr.meta["parameters"]["randomise"] == [record["calibrated_grid"][a]
                                                  for a in grid.env.axis_names]
    # a redraw reads it all back (reuse=True)
    loaded = discrimination.load_challenge(out)
    assert loaded["record"] == record and loaded["grid"] == grid
    assert np.array_equal(loaded["arrays"]["ceiling"], arrays["ceiling"])
    assert set(loaded["search"][1]) == {"floor", "lqr"}
    assert loaded["claims"].equals(all_claims)


def check_cvt_sig_fit(out, params, record, scores, teams):
    """Step 10's CVT-Sig-fit on the smoke profile: every seed's run on centroids fitted to
    its warm-up (the stated budget, reproducible from the seed, its steps counted), the
    cells beside CVT-Sig's, and the claims at k = 1 from each population's best agent."""
    import dataclasses

    import pandas as pd

    from sigqd_utils.analysis import study
    from sigqd_utils.methods import cvt_fit, qd
    folder = out / layout.CVT_FIT
    settings = study.StudySettings.from_parameters(params)
    assert record["cvt_sig_fit"]["warm_up"] == params["cvt_sig_fit"]["warm_up"] == 40
    cells = pd.read_csv(out / layout.CVT_FIT_OCCUPANCY)
    assert len(cells) == 2 * len(params["seeds"])
    for s in params["seeds"]:
        pop = Population.load(folder / f"seed_{s}" / "cvt_sig_fit")
        config = settings.config("cvt_sig_fit", s)
        assert pop.meta["parameters"] == config.record() and config.warm_up == 40
        with np.load(folder / f"seed_{s}" / layout.FIT_CENTROIDS) as z:
            fitted, steps = z["centroids"], int(z["warm_up_env_steps"])
        uniform_dir = out if s == params["seed"] else out / "seeds" / f"seed_{s}"
        again, again_steps, _ = cvt_fit.fit_centroids(config,
                                                      np.load(uniform_dir / layout.CENTROIDS))
        assert np.array_equal(again, fitted) and again_steps == steps > 0
        job = read_json(folder / f"seed_{s}" / "cvt_sig_fit_return_grids.json")
        assert job["env_steps"]["warm_up"] == steps and job["env_steps"]["run"] > 0
        row = cells[(cells["seed"] == s) & (cells["population"] == "CVT-Sig-fit")].iloc[0]
        assert row["occupied"] == len(pop) and row["warm_up_env_steps"] == steps
        assert row["offspring"] == config.generations * config.batch_size
        plain = cells[(cells["seed"] == s) & (cells["population"] == "CVT-Sig")].iloc[0]
        assert plain["warm_up_env_steps"] == 0
        assert dataclasses.replace(config, kind="cvt_sig", warm_up=0) == settings.config(
            "cvt_sig", s)  # CVT-Sig's settings but the centroids
    assert qd.ARCHIVE_KINDS["cvt_sig_fit"] in set(scores["population"])
    # k = 1: each population's best agent per seed (greedy's first pick), on the paper's score
    from sigqd_utils.envs import environment
    worst = environment(settings.env).return_bounds[0]

    def best_agent(grids):
        return (grids - worst).sum(axis=(1, 2)).max()
    with np.load(out / "return_grids.npz") as z:
        main = {k: z[k] for k in ("me_last", "cvt_sig")}
    per_seed = {k: [best_agent(main[k])] for k in main}
    for s in params["seeds"][1:]:
        for k in main:
            with np.load(out / "seeds" / f"seed_{s}" / f"{k}_return_grids.npz") as z:
                per_seed[k].append(best_agent(z[layout.GRIDS_KEY]))
    first = teams[(teams["k"] == 1) & (teams["score"] == "paper")].iloc[0]
    assert first["claim"].startswith("CVT-Sig's robustness is almost double")
    assert abs(first["ours"] - np.mean(per_seed["cvt_sig"]) / np.mean(per_seed["me_last"])) \
        <= 1e-5 * first["ours"]


def test_11_generalise(out):
    """Step 10 on the smoke profile: its own seed study (CartPole) beside smoke_envs'
    (Pendulum; "not run" when this checkout has not run that profile), one row per
    environment and claim, the report's plain words and the figure."""
    import pandas as pd
    ran("11_generalise", out)
    claims = pd.read_csv(out / "generalise.csv")
    assert claims["environment"].drop_duplicates().tolist() == ["CartPole-v1", "Pendulum-v1"]
    cart = claims[claims["environment"] == "CartPole-v1"]
    teams = cart[cart["k"].notna()]  # four robustness claims at k = 1, 5, 10, both scores
    assert len(teams) == 4 * 3 * 2 and sorted(set(teams["k"])) == [1, 5, 10]
    cart = cart[cart["k"].isna()]
    paper = cart[cart["score"] == "paper"]
    # + the three positive controls (step 09's PPO-DR among them) and CVT-Sig-fit's two
    # robustness claims
    assert len(paper) == 4 + 3 + 2 and paper["verdict"].isin(
        ["supported", "contradicted", "inconclusive", "equivalent"]).all()
    assert paper["claim"].str.startswith("CVT-Sig-fit /").sum() == 2
    own = pd.read_csv(out / "seeds" / "claims.csv")
    assert np.allclose(paper["ours"][:4], own["ours"])
    gap = cart[(cart["score"] == "gap_closed") & (cart["grid"] == "challenge")]
    assert len(gap) == 4 + 3 and gap["ci90_low"].notna().all()  # 2 claims, 3 controls, fit's 2
    rl_control = gap[gap["claim"] == "control: RL-DR / RL-All's same method robustness > 1"]
    assert rl_control["basis"].str.startswith("1 of 2 PPO-DR x 1 of 1 RL-All PPO agents").all()
    calibrated = cart[cart["grid"] == "calibrated"]  # the same on the calibrated grid
    assert len(calibrated) == 4 and set(calibrated["score"]) == {"gap_closed"}
    text = (out / "generalise.md").read_text()
    assert "CVT-Sig is more robust than ME-Last" in text and "| CartPole-v1 |" in text
    assert "## At equal team size, gap closed" in text and "| k = 10 |" in text
    assert (out / "figures" / "generalise.png").stat().st_size > 10_000
