"""The compiled edge measurement and edge support (:mod:`vsreplay.replay.measure_kernel`)
against the seed tracker's Python steps (``ShapeTracker._measure``,
``_ImageMotion._edge_support``), call by call on the same state, over whole runs, and
its small kernels (contour, colour match, median) against their NumPy references."""

import numpy as np
import pytest
from helpers import KERNEL_FRAMES, KERNEL_SCENARIOS

from vsreplay.replay import colour
from vsreplay.replay import measure_kernel as mk
from vsreplay.replay.shape_tracker import seed_tracker

SCENARIOS, FRAMES = KERNEL_SCENARIOS, KERNEL_FRAMES
PX = 1e-9  # px, of z and the edge points (and of H's entries)
GAIN = 1e-12  # of the re-estimated gains


@pytest.fixture(scope="module")
def datasets(kernel_datasets):
    """The three scenarios at 320x240, FRAMES frames each: name -> Dataset (conftest's)."""
    return kernel_datasets


def _max_abs(a, b):
    """Largest |a - b| over the entries finite in both (0 when none)."""
    both = np.isfinite(a) & np.isfinite(b)
    return float(np.max(np.abs(a[both] - b[both]))) if both.any() else 0.0


def _compare_measure(tracker, orig, gray, x_prev):
    """``measure`` and ``_measure`` on the same state (the drop-in first, the gains put
    back before the reference runs); returns the reference's result (its side effects
    stand) and a record of the call."""
    before = tracker._gain
    kept = before.copy()
    got = mk.measure(tracker, gray, x_prev)
    got_gain = tracker._gain
    tracker._gain = before
    ref = orig(gray, x_prev)
    assert np.array_equal(before, kept)  # neither changed the old gains in place
    z, H, valid, edges = ref
    assert got[0].shape == z.shape and got[1].shape == H.shape
    assert got[2].dtype == valid.dtype == np.bool_ and got[3].shape == edges.shape
    assert np.max(np.abs(got[0] - z)) <= PX
    assert np.max(np.abs(got[1] - H)) <= PX
    np.testing.assert_array_equal(got[2], valid)
    np.testing.assert_array_equal(np.isnan(got[3]), np.isnan(edges))
    assert _max_abs(got[3], edges) <= PX
    updated = tracker._gain is not before
    assert (got_gain is not before) == updated  # the min_valid_fraction condition
    assert np.max(np.abs(got_gain - tracker._gain)) <= GAIN
    return ref, dict(valid=int(valid.sum()), updated=updated, gain=tracker._gain.copy())


def _track(ds, monkeypatch, extra=None):
    """Run a seed tracker over ``ds``, comparing the drop-ins with the Python steps at
    every measurement and edge support the tracker makes (and calling ``extra(tracker, orig,
    gray, x_prev)`` at each measurement if given); the run follows the Python steps.
    Returns the measurement records, the edge support records ``(shapes, counts)`` and
    the tracker."""
    uv, _ = ds.contours()
    tracker = seed_tracker(ds.fps)
    measure, support = tracker._measure, tracker._edge_support
    measured, supported = [], []

    def wrapped_measure(gray, x_prev):
        if extra is not None:
            extra(tracker, measure, gray, x_prev)
        ref, record = _compare_measure(tracker, measure, gray, x_prev)
        measured.append(record)
        return ref

    def wrapped_support(gray, x_prev, *shapes):
        got = mk.edge_support(tracker, gray, x_prev, *shapes)
        ref = support(gray, x_prev, *shapes)
        assert got == ref and all(type(k) is int for k in got)
        supported.append((len(shapes), ref))
        return ref

    monkeypatch.setattr(tracker, "_measure_compiled", wrapped_measure)
    monkeypatch.setattr(tracker, "_edge_support_compiled", wrapped_support)
    for frame in ds.frames():
        if frame.index == 0:
            tracker.init(frame.image, uv[0])
        else:
            tracker.track(frame.image)
    return measured, supported, tracker


# --------------------------------------------------------------------------- call by call


def test_a_textured_book_measures_like_the_python_step(datasets, monkeypatch):
    measured, _, tracker = _track(datasets["book-clean"], monkeypatch)
    assert len(measured) >= FRAMES - 1
    assert not tracker._colour_active() and len(tracker.pt_cur) >= 8
    assert all(not r["updated"] for r in measured)
    assert np.array_equal(tracker._gain, np.ones(3))
    assert min(r["valid"] for r in measured) > 0.5 * len(tracker.template)


def test_a_plain_card_under_occlusion_measures_and_adapts_its_gains_like_python(
        datasets, monkeypatch):
    measured, supported, tracker = _track(datasets["card-plain-occlusion"], monkeypatch)
    assert len(measured) >= FRAMES - 1
    assert tracker._colour_active()  # the colour check, with the gains' re-estimate, ran
    assert sum(r["updated"] for r in measured) >= FRAMES // 2
    gains = np.array([r["gain"] for r in measured])
    assert np.max(np.abs(gains - 1.0)) > 1e-3  # the gains moved away from 1
    assert len(set(map(tuple, gains))) > FRAMES // 2  # ... and kept moving
    assert supported  # the surroundings' motion was checked against the edges too


def test_a_disc_measures_and_counts_edge_support_like_python(datasets, monkeypatch):
    measured, supported, tracker = _track(datasets["disc-on-box"], monkeypatch)
    assert len(measured) >= FRAMES - 1
    assert tracker._colour_active()
    assert len(supported) >= FRAMES // 2  # _coarse_update asked most frames
    # the neighbourhood's motion put an edge on every normal each time, so the
    # prediction's support (which could not beat it) was never searched
    assert all(n == len(counts) == 1 for n, counts in supported)
    assert all(counts[0] == len(tracker.template) for _, counts in supported)


def test_a_prediction_far_off_leaves_the_gains_like_python(datasets, monkeypatch):
    """The predicted shape 40 px off the card: too few edges with its colour to
    re-estimate the gains (the ``min_valid_fraction`` condition); both leave them, and
    give the same measurement there."""
    records = []

    def far_off(tracker, orig, gray, x_prev):
        x = tracker.kf.x.copy()
        tracker.kf.x[:2] += [40.0, -30.0]
        try:
            records.append(_compare_measure(tracker, orig, gray, x_prev)[1])
        finally:
            tracker.kf.x = x

    _track(datasets["card-plain-occlusion"], monkeypatch, far_off)
    assert len(records) >= FRAMES - 1
    stale = [r for r in records if not r["updated"]]
    assert len(stale) >= FRAMES // 2
    assert all(r["valid"] < 0.25 * 128 for r in stale)


def test_the_three_sigma_gate_is_python_s(datasets, monkeypatch):
    """A confident filter (covariance 1e-6 of its own: sigma ~1 px, lines 4 px long)
    whose prediction is 3.4 px off the book: edges found between 3 sigma and the lines'
    ends are gated out (the book has no colour check, so a found edge that is not valid
    was gated) -- by both alike."""
    gated = []

    def confident(tracker, orig, gray, x_prev):
        x, P = tracker.kf.x.copy(), tracker.kf.P.copy()
        tracker.kf.x[:2] += [3.4, -3.4]
        tracker.kf.P = P * 1e-6
        try:
            predicted, carried = tracker._contour(tracker.kf.x[:6], x_prev)
            normals = tracker._normals(predicted)
            z0 = np.sum(normals * (predicted - carried - tracker.template), axis=1)
            ref, _ = _compare_measure(tracker, orig, gray, x_prev)
            found = np.abs(ref[0] - z0) > 1e-9  # z holds the offset of every edge found
            gated.append(int(np.count_nonzero(found & ~ref[2])))
        finally:
            tracker.kf.x, tracker.kf.P = x, P

    _track(datasets["book-clean"], monkeypatch, confident)
    assert len(gated) >= FRAMES - 1
    assert min(gated) > 0 and sum(gated) > 10 * len(gated)


def test_edge_support_of_one_and_of_several_shapes_is_python_s(datasets, monkeypatch):
    """One shape, three shapes (shifted by up to 3 px) and the same shape twice: the
    drop-in's counts are ``_edge_support``'s, on every frame of the plain card."""
    seen = []

    def shapes(tracker, orig, gray, x_prev):
        x = tracker.kf.x[:6]
        shift = np.array([3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        skew = np.array([0.0, -2.0, 0.01, 0.0, 0.0, 0.0])
        variants = [(x,), (x, x + shift, x + skew), (x_prev, x_prev)]
        for vs in variants:
            ref = type(tracker)._edge_support(tracker, gray, x_prev, *vs)
            assert mk.edge_support(tracker, gray, x_prev, *vs) == ref
            seen.append(ref)

    _track(datasets["card-plain-occlusion"], monkeypatch, shapes)
    assert len(seen) >= 3 * (FRAMES - 1)
    assert all(a == b for _, _, (a, b) in zip(seen[::3], seen[1::3], seen[2::3],
                                              strict=True))
    assert len({tuple(s) for s in seen[1::3]}) > 1


# --------------------------------------------------------------------------- whole runs


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_tracker_on_the_drop_ins_gives_the_python_steps_contours(datasets, name,
                                                                    monkeypatch):
    """Whole runs: the tracker as it runs (the drop-ins) reports the contours of the same
    tracker on the Python steps ``_measure`` and ``_edge_support`` within 1e-6 px, their
    statuses and final gains."""
    ds = datasets[name]
    uv, _ = ds.contours()

    def run(compiled):
        tracker = seed_tracker(ds.fps)
        if not compiled:  # the tracker runs the drop-ins; the reference, the Python steps
            monkeypatch.setattr(tracker, "_measure_compiled", tracker._measure)
            monkeypatch.setattr(tracker, "_edge_support_compiled", tracker._edge_support)
        out = []
        for frame in ds.frames():
            if frame.index == 0:
                tracker.init(frame.image, uv[0])
            else:
                step = tracker.track(frame.image)
                out.append((step.contour_px, step.status))
        return out, tracker._gain

    (fast, fast_gain), (slow, slow_gain) = run(True), run(False)
    assert len(fast) == len(slow) == FRAMES - 1
    assert max(np.max(np.abs(a[0] - b[0])) for a, b in zip(fast, slow, strict=True)) < 1e-6
    assert [a[1] for a in fast] == [b[1] for b in slow]
    assert np.max(np.abs(fast_gain - slow_gain)) <= GAIN


# --------------------------------------------------------------------------- kernels


def test_the_compiled_contour_is_the_tracker_s(datasets):
    """``contour`` against ``ShapeTracker._contour`` for random shape vectors and
    remainders on an initialised tracker."""
    ds = datasets["book-clean"]
    uv, _ = ds.contours()
    tracker = seed_tracker(ds.fps)
    tracker.init(next(iter(ds.frames())).image, uv[0])
    rng = np.random.default_rng(11)
    for _ in range(50):
        X = np.concatenate([rng.uniform(-30, 30, 2), rng.uniform(-0.2, 0.2, 4)])
        X_prev = np.concatenate([rng.uniform(-30, 30, 2), rng.uniform(-0.2, 0.2, 4)])
        tracker.residual = rng.normal(0.0, 2.0, tracker.template.shape)
        ref, ref_carried = tracker._contour(X, X_prev)
        got, carried = mk.contour(X, X_prev, *mk._shape_state(tracker)[:3])
        assert np.max(np.abs(got - ref)) <= PX
        assert np.max(np.abs(carried - ref_carried)) <= PX


def test_the_compiled_colour_match_is_colour_colour_match():
    rng = np.random.default_rng(5)
    ref = rng.uniform(0, 255, (4000, 3))
    # colours near the reference (shaded, tinted) and far from it
    col = np.clip(ref * rng.uniform(0.3, 2.5, (4000, 1)) + rng.normal(0, 8, (4000, 3)), 0, 255)
    col[::7] = rng.uniform(0, 255, (len(col[::7]), 3))
    got = mk.colour_match(col, ref, 0.08, 0.45, 2.2)
    want = colour.colour_match(col, ref, 0.08, 0.45, 2.2)
    np.testing.assert_array_equal(got, want)
    assert 0.1 < want.mean() < 0.9  # both outcomes are tested


@pytest.mark.parametrize("k", [1, 2, 3, 32, 33, 128])
def test_the_compiled_median_is_numpy_s(k):
    rng = np.random.default_rng(k)
    for _ in range(20):
        x = rng.normal(1.0, 0.05, k)
        x[rng.integers(0, k, k // 3)] = x[0]  # ties
        assert mk.median(x) == np.median(x)
    assert np.isnan(mk.median(np.array([1.0, np.nan, 2.0])))
    assert np.isnan(mk.median(np.zeros(0)))


def test_the_compiled_gain_median_is_numpy_s():
    rng = np.random.default_rng(9)
    for m in (31, 64, 128):
        col = rng.uniform(0, 255, (m, 3))
        ref = rng.uniform(0, 255, (m, 3))
        ok = rng.random(m) < 0.6
        want = np.median((col[ok] + 1.0) / (ref[ok] + 1.0), axis=0)
        np.testing.assert_array_equal(mk.gain_ratio_median(col, ref, ok), want)


def test_the_compiled_line_offsets_are_the_edge_search_s():
    """``line_offsets`` against ``EdgeSearch.offsets`` at the half lengths the
    measurement gives (3 sigma clipped to [4, 25] px, plus the profile's half width)."""
    from vsreplay.replay.edges import EdgeSearch

    rng = np.random.default_rng(2)
    for search in (EdgeSearch(sigma=1.2, step=0.5), EdgeSearch(sigma=0.8, step=0.25,
                                                               profile_half_px=3.0)):
        taps, (_, _, step, _, profile_half), _ = mk._search_state(search)
        for half in np.concatenate([[4.0, 25.0, 4.5, 7.25], rng.uniform(4.0, 25.0, 200)]):
            want = search.offsets(float(half) + profile_half)
            got = mk.line_offsets(half + profile_half, step, len(taps) // 2)
            np.testing.assert_array_equal(got, want)


def test_a_new_start_is_measured_with_its_own_template(datasets):
    """The kernels' per-start arguments are gathered once per start: after a second init
    on the first contour shifted by 5 px, the measurement is the Python step's for the
    new template and the gathered templates are the new one (5 px from the first's)."""
    from vsreplay.replay import match_loop as ml

    ds = datasets["book-clean"]
    uv, _ = ds.contours()
    frames = list(ds.frames())
    tracker = seed_tracker(ds.fps)
    gathered = []
    for start in (uv[0], uv[0] + 5.0):  # px
        tracker.init(frames[0].image, start)
        tracker.kf.predict()
        gray = tracker._gray(frames[1].image)
        got = mk.measure(tracker, gray, tracker.kf.x[:6].copy())
        ref = tracker._measure(gray, tracker.kf.x[:6].copy())
        assert _max_abs(got[0], ref[0]) <= PX and np.array_equal(got[2], ref[2])
        np.testing.assert_array_equal(ml._fixed(tracker)[0][0], tracker.template)
        np.testing.assert_array_equal(mk._fixed(tracker)[0][3], tracker.template)
        gathered.append(mk._fixed(tracker)[0][3].copy())
    np.testing.assert_allclose(gathered[1] - gathered[0], 5.0, atol=1e-9)  # px
