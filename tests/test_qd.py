"""ME-Last and CVT-Sig on smoke settings: shapes, bounds, resume, determinism, bad input."""

import dataclasses

import numpy as np
import pytest

from sigqd_utils.core.population import Population
from sigqd_utils.core.rollout import rollout
from sigqd_utils.engine.policy import MLP
from sigqd_utils.methods import cvt, qd
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import read_run

ME = qd.QDConfig(kind="me_last", generations=8, checkpoint_every=3, seed=3)
CVT = qd.QDConfig(kind="cvt_sig", generations=6, checkpoint_every=2, seed=3, cvt_samples=2000)


@pytest.fixture(scope="module")
def centroids(tmp_path_factory):
    path = tmp_path_factory.mktemp("cvt") / "cvt_centroids.npy"
    c = cvt.cvt_centroids(CVT, path, progress=False)
    assert path.exists() and np.array_equal(np.load(path), c)  # built once, then reused
    assert np.array_equal(cvt.cvt_centroids(CVT, path), c)
    return c


def same_population(a: Population, b: Population):
    order_a, order_b = np.lexsort(a.descriptors.T), np.lexsort(b.descriptors.T)
    assert np.array_equal(a.params[order_a], b.params[order_b])
    assert np.array_equal(a.objective[order_a], b.objective[order_b])


def test_me_last_population(tmp_path):
    pop = qd.run(ME, tmp_path, progress=False)
    assert 0 < len(pop) <= 625 and pop.params.shape == (len(pop), 386)
    assert pop.descriptors.shape == (len(pop), 2)
    assert (np.abs(pop.descriptors[:, 0]) <= 2.4 + 0.1).all()  # terminate: ends near bounds
    assert (np.abs(pop.descriptors[:, 1]) <= 0.21 + 0.05).all()
    assert ((pop.objective >= 1) & (pop.objective <= 500)).all()
    assert set(pop.labels) == {"ME-Last"} and pop.meta["seed"] == 3
    loaded = Population.load(tmp_path / "me_last")
    same_population(pop, loaded)
    hist = qd.load_history(tmp_path / "me_last_history.csv")
    assert len(hist["generation"]) == 8 and hist["num_elites"][-1] == len(pop)
    assert not (tmp_path / "me_last_checkpoint.pkl").exists()
    # run facts are in the run record, not in the results
    record = read_run(tmp_path, "me_last")
    assert record["wall_seconds"] > 0 and set(record["seconds_split"]) == {
        "rollouts", "descriptors", "archive"}
    assert "seconds" not in hist and "wall_seconds" not in pop.meta
    assert "git_revision" not in (tmp_path / "me_last.json").read_text()


def test_the_annealed_main_archive_is_kept_beside_the_result(tmp_path):
    """The result archive is elitist over everything the main one accepted: in every cell
    its elite is at least as good; the main archive is what ``scheduler.archive`` holds."""
    from ribs.archives import GridArchive
    pop = qd.run(ME, tmp_path, progress=False)
    main = Population.load(tmp_path / layout.main_archive("me_last"))
    assert main.meta["archive"] == "main" and "archive" not in pop.meta
    grid = GridArchive(solution_dim=386, dims=ME.grid_dims, ranges=ME.grid_ranges)
    best = dict(zip(grid.index_of(pop.descriptors).tolist(), pop.objective))
    for cell, obj in zip(grid.index_of(main.descriptors).tolist(), main.objective):
        assert best[cell] >= obj
    assert len(main) <= len(pop)
    assert qd.run(ME, tmp_path / "no_main", progress=False, keep_main=False) is not None
    assert not (tmp_path / "no_main" / "me_last_main.npz").exists()


def test_max_steps_and_signature_paths_in_training():
    from test_engine import balancer
    config = qd.QDConfig(kind="cvt_sig", max_steps=1000)
    assert config.objective_bound == 1000.0
    objective, _ = qd.objectives_and_measures(config, balancer(), seed=0)
    assert objective[0] == 1000.0  # the balancer lasts to the longer limit
    for time, dim in (("fraction", 155), ("seconds", 155), ("none", 84)):
        c = qd.QDConfig(kind="cvt_sig", sig_time=time, sig_basepoint=time != "none")
        assert c.measure_dim == dim
        _, measures = qd.objectives_and_measures(c, balancer(), seed=0)
        assert measures.shape == (1, dim)


def test_reuse_loads_the_saved_result_made_with_the_same_settings(tmp_path):
    qd.run(ME, tmp_path, progress=False)
    stamp = (tmp_path / "me_last.npz").stat().st_mtime_ns
    again = qd.run(ME, tmp_path, progress=False, reuse=True)
    assert (tmp_path / "me_last.npz").stat().st_mtime_ns == stamp  # loaded, not recomputed
    same_population(again, Population.load(tmp_path / "me_last"))
    other = dataclasses.replace(ME, generations=3)
    assert qd.run(other, tmp_path, progress=False, reuse=True).meta["generations"] == 3


def test_a_checkpoint_with_other_settings_is_reported_then_discarded(tmp_path, capsys):
    assert qd.run(ME, tmp_path, progress=False, stop_after=3) is None
    other = dataclasses.replace(ME, sigma=0.2)
    pop = qd.run(other, tmp_path, progress=False)
    out = capsys.readouterr()
    assert "other settings (differ: sigma): discarded" in out.out + out.err
    assert pop.meta["generations"] == ME.generations


def test_cvt_sig_population(tmp_path, centroids):
    pop = qd.run(CVT, tmp_path, centroids=centroids, progress=False)
    assert pop.descriptors.shape == (len(pop), 155)
    assert np.allclose(pop.descriptors[:, 0], 1) and np.allclose(pop.descriptors[:, 5], 0.5)
    assert np.allclose(pop.descriptors[:, 30], 1 / 6)
    assert pop.meta["qd_score"] == pytest.approx(pop.objective.sum())


def test_k_means_runs_on_two_threads_whatever_the_callers_limit(centroids):
    from ribs.archives import k_means_centroids
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1):  # a caller's limit, or a machine's other core count
        again = cvt.cvt_centroids(CVT, progress=False)
        one, _ = k_means_centroids(centroids=CVT.centroids, samples=CVT.cvt_samples,
                                   ranges=[CVT.cvt_range] * CVT.measure_dim, seed=CVT.seed)
    assert np.array_equal(again, centroids)
    assert not np.array_equal(one, centroids)  # one thread's sums: other centroids


class PlainCVTArchive(cvt.CVTArchive):
    """pyribs' own CVTArchive, taking (and ignoring) the shared lookup."""

    def __init__(self, *, lookup, **kwargs):
        super().__init__(**kwargs)


def test_the_cvt_archives_shared_lookup_gives_pyribs_own_archives(tmp_path, centroids,
                                                                  monkeypatch):
    """One kd-tree query a generation for the main and result archives: the same runs, the
    same main and result archives, as with pyribs' CVTArchive asked twice."""
    queries = []
    pyribs_index_of = cvt.CVTArchive.index_of

    def counted(self, measures):
        queries.append(len(measures))
        return pyribs_index_of(self, measures)
    monkeypatch.setattr(cvt.CVTArchive, "index_of", counted)
    shared = qd.run(CVT, tmp_path / "shared", centroids=centroids, progress=False)
    n_shared = len(queries)
    monkeypatch.setattr(cvt, "SharedLookupCVTArchive", PlainCVTArchive)
    plain = qd.run(CVT, tmp_path / "plain", centroids=centroids, progress=False)
    assert n_shared == CVT.generations and len(queries) - n_shared == 2 * CVT.generations
    same_population(shared, plain)
    for f in (layout.main_archive("cvt_sig") + ".npz", layout.history("cvt_sig")):
        assert (tmp_path / "shared" / f).read_bytes() == (tmp_path / "plain" / f).read_bytes()
    with pytest.raises(ValueError, match="measures"):  # pyribs' own check, still first
        qd.make_scheduler(CVT, centroids).archive.index_of(np.full((2, 155), np.nan))


@pytest.mark.parametrize("config", [ME, CVT], ids=["me_last", "cvt_sig"])
def test_resume_after_kill_equals_uninterrupted(tmp_path, centroids, config):
    whole = qd.run(config, tmp_path / "whole", centroids=centroids, progress=False)
    killed = tmp_path / "killed"
    stop = config.checkpoint_every + 1  # killed after a checkpoint, with work lost
    qd.run(config, killed, centroids=centroids, progress=False, stop_after=stop)
    assert (killed / f"{config.kind}_checkpoint.pkl").exists()
    resumed = qd.run(config, killed, centroids=centroids, progress=False)
    same_population(whole, resumed)


def test_same_seed_same_archive(tmp_path):
    a = qd.run(ME, tmp_path / "a", progress=False)
    b = qd.run(ME, tmp_path / "b", progress=False)
    same_population(a, b)
    c = qd.run(qd.QDConfig(kind="me_last", generations=8, seed=4), tmp_path / "c", progress=False)
    assert not np.array_equal(np.sort(a.objective), np.sort(c.objective)) or \
        not np.array_equal(np.sort(a.descriptors, 0), np.sort(c.descriptors, 0))


def test_fixed_horizon_and_sum_objective(tmp_path):
    config = qd.QDConfig(kind="me_last", generations=4, episode="fixed_horizon", objective="sum")
    pop = qd.run(config, tmp_path, progress=False)
    assert (pop.objective <= 1500).all() and pop.meta["parameters"]["episode"] == "fixed_horizon"
    # fixed horizon: a cart that leaves the track keeps going, so final states pass |x| = 2.4
    assert (np.abs(pop.descriptors[:, 0]) > 2.4 + 0.1).any()
    # sum: the objective is the sum of the three evaluations, three times their mean
    sols = pop.params[:5]
    total, _ = qd.objectives_and_measures(config, sols, seed=11)
    fh = qd.QDConfig(kind="me_last", episode="fixed_horizon")
    mean, _ = qd.objectives_and_measures(fh, sols, seed=11)
    returns = rollout(MLP(), sols, rollouts=3, seed=11, episode="fixed_horizon").returns[:, 0]
    assert np.array_equal(total, returns.sum(1)) and np.allclose(total, 3 * mean)


def test_train_one_improves():
    kept = qd.train_one(6, snapshots=(0, 6), seed=0, progress=False)
    assert set(kept) == {0, 6}
    # on fresh episodes (not the ones it was selected on) the trained agent does better
    returns = rollout(MLP(), np.stack([kept[0], kept[6]]), rollouts=50, seed=12345).returns
    before, after = returns[:, 0].mean(axis=1)
    assert after > before + 10, (before, after)


def test_train_one_honours_the_protocol_and_objective(monkeypatch):
    seen, told = [], []
    real_rollout, real_aggregate = qd.rollout, qd.aggregate
    monkeypatch.setattr(qd, "rollout", lambda *a, **kw: seen.append(kw["episode"]) or
                        real_rollout(*a, **kw))
    monkeypatch.setattr(qd, "aggregate", lambda r, o: told.append(o) or real_aggregate(r, o))
    qd.train_one(2, seed=1, episode="fixed_horizon", objective="sum", progress=False)
    assert seen == ["fixed_horizon"] * 2 and told[-2:] == ["sum", "sum"]
    with pytest.raises(ValueError, match="objective must be one of"):
        qd.train_one(3, objective="median", progress=False)
    with pytest.raises(ValueError, match="episode"):
        qd.train_one(3, episode="forever", progress=False)


@pytest.mark.parametrize("kwargs, match", [
    (dict(kind="grid"), "archive kind"),
    (dict(generations=0), "generations"),
    (dict(objective="median"), "objective"),
    (dict(episode="forever"), "episode"),
    (dict(sigma=0), "sigma"),
    (dict(sig_time="hours"), "signature time"),
    (dict(sig_basepoint="yes"), "sig_basepoint"),
    (dict(max_steps=0), "max_steps"),
])
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        qd.QDConfig(**kwargs)


def test_bad_centroid_file(tmp_path):
    path = tmp_path / "cvt_centroids.npy"
    np.save(path, np.zeros((10, 3)))
    with pytest.raises(ValueError, match="shape"):
        cvt.cvt_centroids(CVT, path)
    with pytest.raises(ValueError, match="centroids"):
        qd.make_scheduler(CVT, np.zeros((10, 3)))


def test_corrupt_population(tmp_path):
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(ValueError, match="corrupt"):
        Population.load(tmp_path / "x")
    with pytest.raises(ValueError, match="missing"):
        Population.load(tmp_path / "y")


def test_cvt_sig_fit_centroids_come_from_the_warm_ups_signatures(centroids, tmp_path):
    """CVT-Sig-fit: k-means on every offspring's signature of a short run of the paper's
    CVT-Sig (its own rollout seeds), reproducible from the seed, its steps counted."""
    from sigqd_utils.methods import cvt_fit
    paper = dataclasses.replace(CVT, centroids=20)
    config = dataclasses.replace(paper, kind="cvt_sig_fit", warm_up=2)
    small = centroids[:20]
    fitted, steps, generations = cvt_fit.fit_centroids(config, small)
    again, steps_again, _ = cvt_fit.fit_centroids(config, small)
    assert fitted.shape == (20, 155) and np.array_equal(fitted, again) and steps == steps_again
    assert generations == 2  # 60 offspring, more than 20 distinct: the budget alone
    # saved with the warm-up's steps and generations
    saved, saved_steps = cvt_fit.fitted_centroids(config, small, tmp_path / "fit.npz")
    with np.load(tmp_path / "fit.npz") as z:
        assert int(z["warm_up_env_steps"]) == steps and int(z["warm_up_generations"]) == 2
    assert np.array_equal(saved, fitted) and saved_steps == steps
    # a warm-up short of distinct signatures goes on, a generation at a time, the same
    # generations a longer budget runs first (up to EXTEND times its budget)
    wide = dataclasses.replace(config, centroids=45, warm_up=1)
    more, more_steps, more_gens = cvt_fit.fit_centroids(wide, centroids[:45])
    sigs_more, _ = cvt_fit.warm_up_signatures(wide, centroids[:45])
    longer, _ = cvt_fit.warm_up_signatures(dataclasses.replace(wide, warm_up=more_gens),
                                           centroids[:45])
    assert 1 < more_gens <= cvt_fit.EXTEND and np.array_equal(sigs_more, longer)
    before = sigs_more[:-config.batch_size]  # it stopped at the first generation with enough
    assert len(np.unique(sigs_more, axis=0)) >= 45 > len(np.unique(before, axis=0))
    assert more.shape == (45, 155) and more_steps > steps / 2
    # the warm-up is the paper's search itself: its offspring's signatures, every step counted
    sigs, counted = cvt_fit.warm_up_signatures(config, small)
    scheduler = qd.make_scheduler(paper, small)
    timings = dict(rollouts=0.0, descriptors=0.0)
    for g in range(2):
        sols = scheduler.ask()
        obj, meas = qd.objectives_and_measures(paper, sols, cvt_fit.warm_up_seed(3, g), timings)
        scheduler.tell(obj, meas)
        assert np.array_equal(meas, sigs[g * config.batch_size:(g + 1) * config.batch_size])
    assert counted == steps == timings["env_steps"] > 0
    assert cvt_fit.warm_up_seed(3, 0) != qd.generation_seed(3, 0)  # not the run's episodes
    # every centroid is a mean of signatures: inside their bounding box
    assert (fitted >= sigs.min(0) - 1e-12).all() and (fitted <= sigs.max(0) + 1e-12).all()
    # the signatures sit nearer the fitted centroids than the uniform ones
    def spread(c):
        return ((sigs[:, None] - c[None]) ** 2).sum(-1).min(1).mean()
    assert spread(fitted) < spread(small)
    # occupancy as pyribs' archive assigns cells
    archive = qd.make_scheduler(config, fitted).archive
    assert cvt_fit.occupied(sigs, fitted) == len(np.unique(archive.index_of(sigs)))
    with pytest.raises(ValueError, match="4 times its budget of 1\\), fewer than the 625"):
        cvt_fit.fit_centroids(dataclasses.replace(CVT, kind="cvt_sig_fit", warm_up=1), centroids)
    with pytest.raises(ValueError, match="kind must be cvt_sig_fit"):
        cvt_fit.warm_up_signatures(CVT, centroids)
    with pytest.raises(ValueError, match="warm_up"):
        dataclasses.replace(CVT, kind="cvt_sig_fit")
    with pytest.raises(ValueError, match="warm_up"):
        dataclasses.replace(CVT, warm_up=5)
