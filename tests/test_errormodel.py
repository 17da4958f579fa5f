"""The replay error model: projection, fit against known parameters, the feature source,
and fits of real replay run folders."""

import json
import shutil

import numpy as np
import pytest
from helpers import make_dataset

from vsreplay.dataset import open_dataset
from vsreplay.errors import InputError
from vsreplay.geometry import se3
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.replay.scoring import score_external
from vsreplay.servo import laws, measure, twin
from vsreplay.servo.errormodel import (
    ErrorModel,
    ReplayErrorSource,
    check_compatible,
    error_field,
    fit_error_model,
    fit_from_errors,
    project_frame,
    simulate,
)
from vsreplay.servo.scene import ServoScene

# --------------------------------------------------------------------------- projection


def _blob(n=50, seed=0):
    """A closed, non-convex outline of ``n`` samples (px) at an arbitrary place."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 60 + 12 * np.cos(3 * t) + 5 * np.sin(5 * t + seed)
    return np.c_[310 + 1.4 * r * np.cos(t), 250 + r * np.sin(t)]


def test_projection_of_an_exact_affine_field_is_exact():
    p = _blob()
    c = p.mean(axis=0)
    radius = np.sqrt(np.mean(np.sum((p - c) ** 2, axis=1)))
    t, A = np.array([0.7, -1.3]), np.array([[0.4, -0.25], [0.9, 0.15]])  # px, px/radius
    e = t + (p - c) / radius @ A.T  # written out, not through error_field
    want = np.r_[t, A.ravel()]
    for basis in ("affine", "projective"):
        x, res_sq, dof, _, rad, _ = project_frame(p, e, basis)
        np.testing.assert_allclose(x[:6], want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x[6:], 0.0, atol=1e-12)  # no perspective part
        assert res_sq < 1e-20 and dof == 2 * len(p) - len(x) and rad == pytest.approx(radius)
        np.testing.assert_allclose(error_field(x, p, basis), e, rtol=0, atol=1e-9)  # px


def test_projection_of_a_first_order_homography_field():
    p = _blob(seed=1)
    c = p.mean(axis=0)
    radius = np.sqrt(np.mean(np.sum((p - c) ** 2, axis=1)))
    q = (p - c) / radius
    g = np.array([0.3, -0.6])  # px/radius²
    e = -(q @ g)[:, None] * q
    x, res_sq, *_ = project_frame(p, e, "projective")
    np.testing.assert_allclose(x, np.r_[np.zeros(6), g], atol=1e-12)
    assert res_sq < 1e-20
    # scaling the target scales the linear part's px with it: the field is per radius
    np.testing.assert_allclose(error_field(x, c + 2.0 * (p - c)), e, atol=1e-12)


# --------------------------------------------------------------------------- the fit

K = 8
MU = np.array([0.3, -0.2, 0.5, 0.1, -0.1, 0.4, 0.2, -0.3])
PHI = np.array([0.2, 0.5, 0.8, 0.3, 0.6, 0.0, 0.4, 0.7])
SIGMA, P_LOSE, P_RECOVER = 0.1, 0.02, 0.25


def _known_model():
    m = np.random.default_rng(123).normal(size=(K, K)) * 0.1
    Q = 0.5 * m @ m.T + 0.01 * np.eye(K)  # correlated innovations
    P = Q / (1 - np.outer(PHI, PHI))  # the stationary covariance of a diagonal Phi
    return ErrorModel("projective", MU, PHI, Q, P, SIGMA, P_LOSE, P_RECOVER)


def _moving_contours(T, n=64):
    """A contour (n samples) whose size (radius 40 to 120 px) and place change over time."""
    s = np.arange(T)[:, None, None]
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    base = np.c_[1.5 * np.cos(t), np.sin(t) + 0.3 * np.cos(3 * t)][None]
    return base * (80 + 40 * np.sin(s / 300)) + np.c_[320 + 20 * np.sin(s[:, 0] / 50),
                                                      240 + 0 * s[:, 0]][:, None, :]


def test_fit_recovers_known_parameters():
    """Simulate 6000 frames of a known model and fit them.

    Tolerances are 4 standard errors from the sample size (n tracked frames, n_p pairs, n_l
    lost frames; 91 scalars are checked, so 4 rather than 3 SE keeps the chance of any
    miss of an unbiased estimator below 1 %). AR(1) large-sample formulas, checked over 40
    seeds (standardised errors of standard deviation 0.7 to 1.2): mean
    ``sqrt(P_ii (1 + phi) / ((1 - phi) n))``; lag-1 correlation ``sqrt((1 - phi²) / n_p)``;
    covariance (Bartlett) ``sqrt((P_ii P_jj + P_ij²)(1 + phi_i phi_j) /
    ((1 - phi_i phi_j) n))``; ``Q = P - Phi P Phi`` at most ``SE(P_ij) + |P_ij| (|phi_j|
    SE(phi_i) + |phi_i| SE(phi_j))``; residual ``sigma / sqrt(2 dof)``; the chain's
    binomial ``sqrt(p (1 - p) / n)``, ``1/p`` by the delta method.
    """
    T, model = 6000, _known_model()
    C = _moving_contours(T)
    sim = simulate(model, T, C, np.random.default_rng(0))
    fit = fit_from_errors(C, sim.errors, sim.lost, sim.init)
    n, n_p, n_l = (fit.counts[k] for k in ("tracked_frames", "pairs", "lost_frames"))
    assert n > 5000 and n_p > 5000 and n_l > 300 and fit.counts["lost_spells"] > 80
    P = model.stationary_cov
    d, pp = np.diag(P), np.outer(PHI, PHI)
    se_mu = np.sqrt(d * (1 + PHI) / ((1 - PHI) * n))  # 0.003 to 0.018
    se_phi = np.sqrt((1 - PHI**2) / n_p)  # 0.008 to 0.014
    se_P = np.sqrt((np.outer(d, d) + P**2) * (1 + pp) / ((1 - pp) * n))
    se_Q = se_P + np.abs(P) * (np.abs(PHI)[None] * se_phi[:, None]
                               + np.abs(PHI)[:, None] * se_phi[None])
    dof = n * (2 * C.shape[1] - K)
    assert np.all(np.abs(fit.mean - MU) < 4 * se_mu)  # components' units
    assert np.all(np.abs(fit.phi - PHI) < 4 * se_phi)  # unitless
    assert np.all(np.abs(fit.stationary_cov - P) < 4 * se_P)
    assert np.all(np.abs(fit.innovation_cov - model.innovation_cov) < 4 * se_Q)
    assert abs(fit.residual_sigma_px - SIGMA) < 4 * SIGMA / np.sqrt(2 * dof)  # 3.5e-4 px
    assert abs(fit.p_lose - P_LOSE) < 4 * np.sqrt(P_LOSE * (1 - P_LOSE) / (n + fit.counts[
        "init_frames"]))  # 0.0075 per frame
    se_spell = np.sqrt(P_RECOVER * (1 - P_RECOVER) / n_l) / P_RECOVER**2
    assert abs(fit.lost_mean_frames - 1 / P_RECOVER) < 4 * se_spell  # 1.3 frames
    # every frame of the simulation is one of the three modes, lost ones without a contour
    assert np.all(np.isnan(sim.errors[sim.lost])) and np.all(sim.errors[sim.init] == 0)
    assert sim.init[0] and fit.explained_fraction > 0.9


def test_too_few_tracked_frames_is_bad_input():
    C = _moving_contours(12)
    lost = np.zeros(12, dtype=bool)
    lost[5:] = True
    with pytest.raises(InputError, match=r"4 tracked frames .* needs at least 10"):
        fit_from_errors(C, np.zeros_like(C), lost, np.arange(12) == 0, where="mine")


def test_json_round_trip():
    model = _known_model()
    d = json.loads(json.dumps(model.to_json(), allow_nan=False))
    assert d["mean"]["unit"] == ["px", "px"] + ["px/radius"] * 4 + ["px/radius^2"] * 2
    assert d["residual_sigma"] == {"value": SIGMA, "unit": "px"}
    assert d["lost_mean_frames"]["value"] == 4.0
    again = ErrorModel.from_json(d)
    assert again.to_json() == d
    d["phi"]["value"][0] = 1.5
    with pytest.raises(InputError, match="phi: expected"):
        ErrorModel.from_json(d)


# --------------------------------------------------------------------------- the source

CAM = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
CORNERS = np.array([[-0.1, -0.07, 0], [0.1, -0.07, 0], [0.1, 0.07, 0], [-0.1, 0.07, 0]])


def _book_scene(kind="book"):
    s = np.linspace(0, 1, 40, endpoint=False)[:, None]
    edges = [a + s * (b - a) for a, b in zip(CORNERS, np.roll(CORNERS, -1, axis=0),
                                              strict=True)]
    desired = se3.invert(se3.pose_from_thetau([0.0, 0.0, 0.6], [0.0, 0.0, 0.0]))
    return ServoScene(kind, CAM, None, CORNERS, np.vstack(edges), desired)


START = se3.invert(se3.pose_from_thetau([0.03, -0.02, 0.7], np.deg2rad([5.0, -4.0, 20.0])))


def _source(scene, model, seed=0):
    desired = measure.truth(scene, scene.desired_cam2world)
    return ReplayErrorSource(scene, model, np.random.default_rng(seed), desired)


def test_a_zero_error_model_returns_the_truth_itself():
    scene = _book_scene()
    model = ErrorModel.zero(target_kind="book", source="/runs/perfect")
    src = _source(scene, model)
    assert src.name == "replay:/runs/perfect" and model.is_zero
    true = measure.truth(scene, START)
    assert all(src.measure(true) is true for _ in range(20))
    # a servo run through it is the truth run, bit for bit
    cfg = twin.ServoConfig(max_steps=300, tolerance=1e-6)
    law = laws.get_law("hybrid")
    a = twin.run_servo(scene, law, twin.TruthSource(scene), cfg, START)
    b = twin.run_servo(scene, law, _source(scene, model), cfg, START)
    assert a.stop_reason == b.stop_reason and a.steps == b.steps
    assert np.array_equal(a.cam2world, b.cam2world) and np.array_equal(a.screw, b.screw)


def test_the_source_applies_the_field_to_contour_and_points():
    scene = _book_scene()
    mu = np.array([1.5, -0.5, 0.8, 0.0, 0.0, -0.6, 0.2, 0.0])
    k = len(mu)
    model = ErrorModel("projective", mu, np.zeros(k), np.zeros((k, k)), np.zeros((k, k)),
                       0.0, 0.0, 1.0, target_kind="book")
    src = _source(scene, model)
    true = measure.truth(scene, START)
    assert src.measure(true) is true  # the first frame: the tracker's initialisation
    meas = src.measure(true)
    geom_c = true.contour_px.mean(axis=0)
    rad = np.sqrt(np.mean(np.sum((true.contour_px - geom_c) ** 2, axis=1)))
    np.testing.assert_allclose(meas.contour_px - true.contour_px,
                               error_field(mu, true.contour_px), atol=1e-12)
    # the corners move by the same field, about the outline's centroid and radius
    np.testing.assert_allclose(meas.points_px - true.points_px,
                               error_field(mu, true.points_px, geometry=(geom_c, rad)),
                               atol=1e-12)
    assert meas.G is not None and not np.allclose(meas.G, true.G)  # re-estimated
    assert meas.obj2cam is not None and not np.allclose(meas.obj2cam, true.obj2cam)


def test_the_source_is_deterministic_in_its_generator():
    from dataclasses import replace

    scene, model = _book_scene(), replace(_known_model(), target_kind="book")
    true = measure.truth(scene, START)
    sources = [_source(scene, model, seed) for seed in (7, 7, 8)]
    runs = [[src.measure(true) for _ in range(30)] for src in sources]
    same = [np.array_equal(a.contour_px, b.contour_px, equal_nan=True)
            for a, b in zip(runs[0], runs[1], strict=True)]
    other = [np.array_equal(a.contour_px, b.contour_px, equal_nan=True)
             for a, b in zip(runs[0], runs[2], strict=True)]
    assert all(same) and not all(other[1:])


def test_lost_frames_have_no_measurement():
    scene = _book_scene()
    k = 8
    model = ErrorModel("projective", np.zeros(k), np.zeros(k), np.zeros((k, k)),
                       np.zeros((k, k)), 0.0, p_lose=1.0, p_recover=0.0, target_kind="book")
    src = _source(scene, model)
    true = measure.truth(scene, START)
    assert src.measure(true) is true
    for _ in range(3):
        meas = src.measure(true)
        assert np.all(np.isnan(meas.contour_px)) and np.all(np.isnan(meas.points_px))
        assert meas.G is None and meas.obj2cam is None and meas.points_cam is None
    assert model.lost_mean_frames == np.inf
    # and the twin stops: nothing to servo on
    r = twin.run_servo(scene, laws.get_law("hybrid"), _source(scene, model),
                       twin.ServoConfig(max_steps=50), START)
    assert r.stop_reason == "lost" and r.steps == 1


def test_the_target_kinds_must_match():
    model = ErrorModel.zero(target_kind="book", source="/runs/x")
    msg = "replay run /runs/x tracked a 'book' target; the servo scenario's target is 'leaf'"
    with pytest.raises(InputError, match=msg):
        check_compatible(model, _book_scene("leaf"))
    with pytest.raises(InputError, match=msg):
        _source(_book_scene("leaf"), model)


# --------------------------------------------------------------------------- run folders


@pytest.fixture(scope="module")
def book12(tmp_path_factory):
    root = tmp_path_factory.mktemp("errormodel")
    return open_dataset(make_dataset(root, "book-clean", [
        "frames=12", "camera.width=320", "camera.height=240", "camera.fx=300.0",
        "camera.fy=300.0"]))


def _external_run(ds, contours, out):
    res = out.parent / f"{out.name}.npy"
    np.save(res, contours, allow_pickle=False)
    score_external(ds, res, out.name, out)
    return out


def test_a_run_that_returns_the_truth_gives_a_zero_model(book12, tmp_path):
    uv, _ = book12.contours()
    run = _external_run(book12, np.array(uv), tmp_path / "truth")
    model = fit_error_model(run)
    assert model.is_zero and model.residual_sigma_px == 0 and model.target_kind == "book"
    assert model.counts == {"frames": 12, "tracked_frames": 11, "pairs": 10, "init_frames": 1,
                            "lost_frames": 0, "lost_spells": 0}
    assert model.source == str(run.resolve()) and model.reinit is False  # imported results


def test_a_run_with_a_known_field_and_a_lost_frame(book12, tmp_path):
    uv, _ = book12.contours()
    uv = np.array(uv)
    rng = np.random.default_rng(5)
    X = rng.normal(0.0, 0.3, (12, 8))  # px, px/radius, px/radius²: well below fail_px
    tracked = np.array([c + error_field(x, c) for x, c in zip(X, uv, strict=True)])
    tracked[6] = np.nan  # no estimate in frame 6: a failure, lost
    model = fit_error_model(_external_run(book12, tracked, tmp_path / "known"))
    frames = [1, 2, 3, 4, 5, 7, 8, 9, 10, 11]  # frame 0: the initialisation on the truth
    np.testing.assert_allclose(model.mean, X[frames].mean(axis=0), atol=1e-9)
    assert model.residual_sigma_px < 1e-9  # the field is in the basis exactly
    assert model.counts["pairs"] == 8 and model.counts["lost_spells"] == 1
    assert model.p_lose == pytest.approx(0.1) and model.lost_mean_frames == 1.0


def test_run_folder_errors_name_the_folder(small_book, book12, tmp_path):
    with pytest.raises(InputError, match=f"{tmp_path}: not a vsreplay replay run folder"):
        fit_error_model(tmp_path)
    with pytest.raises(InputError, match="not a vsreplay replay run folder"):
        fit_error_model(book12.path)  # a dataset is not a run
    ds = open_dataset(small_book)
    uv, _ = ds.contours()
    short = _external_run(ds, np.array(uv), tmp_path / "short")  # 5 frames
    with pytest.raises(InputError, match=rf"replay run {short}: 4 tracked frames \(neither an "
                                         r"initialisation nor lost\); fitting an error model "
                                         r"needs at least 10"):
        fit_error_model(short)
    moved = tmp_path / "moved"
    shutil.copytree(short, moved)
    doc = json.loads((moved / "run.json").read_text())
    doc["dataset"]["path"] = str(tmp_path / "gone")
    (moved / "run.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=f"replay run {moved}: its dataset {tmp_path / 'gone'} "
                                         f"is missing"):
        fit_error_model(moved)
