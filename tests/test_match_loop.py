"""The compiled matching loop (:mod:`vsreplay.replay.match_loop`) against the seed
tracker's Python loop (``ShapeTracker._match``), frame by frame on the same state, and
its compiled constrained step and homography helpers against their NumPy references."""

import numpy as np
import pytest
from helpers import KERNEL_FRAMES, KERNEL_SCENARIOS

from vsreplay.geometry.homography import apply_homography, hartley_normalizer
from vsreplay.replay import match_loop as ml
from vsreplay.replay import robust
from vsreplay.replay.shape_tracker import seed_tracker

SCENARIOS, FRAMES = KERNEL_SCENARIOS, KERNEL_FRAMES
REL = 1e-9  # relative tolerance of matrices (H0, Hn, A, b)
PX = 1e-9  # px, of the mapped template


@pytest.fixture(scope="module")
def datasets(kernel_datasets):
    """The three scenarios at 320x240, FRAMES frames each: name -> Dataset (conftest's)."""
    return kernel_datasets


class _Recorder:
    """Wraps ``robust.matching_system`` and ``robust.constrained_step`` (what ``_match``
    calls) and ``tracker._complete_free``, keeping what the last ``_match`` gave them."""

    def __init__(self, monkeypatch, tracker):
        self.reset()
        ms, cs, complete = robust.matching_system, robust.constrained_step, \
            tracker._complete_free

        def matching_system(*args):
            out = ms(*args)
            self.systems += 1
            self.inliers = out[2]
            return out

        def constrained_step(A, b, metric, scale_px, max_std_px):
            out = cs(A, b, metric, scale_px, max_std_px)
            self.A, self.b, self.free = A.copy(), b.copy(), out[2]
            return out

        def complete_free(Hn, *args):
            self.Hn = Hn.copy()
            return complete(Hn, *args)

        monkeypatch.setattr(robust, "matching_system", matching_system)
        monkeypatch.setattr(robust, "constrained_step", constrained_step)
        monkeypatch.setattr(tracker, "_complete_free", complete_free)

    def reset(self):
        self.systems, self.inliers, self.A, self.b, self.free, self.Hn = 0, 0.0, None, None, \
            None, None


def _rel(a, b):
    """Largest difference of ``a`` and ``b`` relative to ``b``'s largest entry."""
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


def _projector(F):
    """Orthogonal projector (8, 8) onto the column space of ``F`` (8, K)."""
    return F @ np.linalg.pinv(F) if F.shape[1] else np.zeros((F.shape[0],) * 2)


def _reference(tracker, orig, rec, gray, H0, edges, H_prev):
    """``_match``'s loop results, from the recorder and its return value."""
    rec.reset()
    out = orig(gray, H0, edges, H_prev)
    H, it, inliers, pts, constrained = out
    early = rec.systems == it - 1
    Td = hartley_normalizer(apply_homography(H0, tracker.template))
    if rec.Hn is not None:  # completed: the loop's homography is what was completed
        Hn = rec.Hn
        H = np.linalg.inv(Td) @ Hn @ tracker._Ts
        H /= H[2, 2]
        pts = apply_homography(H, tracker.template)
    else:
        Hn = Td @ H @ tracker._Ts_inv
        Hn /= Hn[2, 2]
    return dict(H0=H, Hn=Hn, it=it, inliers=inliers, pts=pts, constrained=constrained,
                early=early, support=tracker._support, A=rec.A, b=rec.b, free=rec.free,
                out=out)


def _compare(tracker, orig, rec, gray, H0, edges, H_prev):
    """The compiled loop and drop-in ``match`` against ``_match`` on the same state;
    returns the Python results (``_match``'s own, last, so that its side effects
    stand) and the loop's."""
    got = ml.match_loop(tracker, gray, H0.copy(), None if edges is None else edges.copy())
    full = ml.match(tracker, gray, H0.copy(), None if edges is None else edges.copy(),
                    H_prev)
    ref = _reference(tracker, orig, rec, gray, H0, edges, H_prev)
    assert got.it == ref["it"] and got.early == ref["early"]
    assert got.support == ref["support"]
    assert got.constrained == ref["constrained"]
    assert got.inliers == pytest.approx(ref["inliers"], abs=1e-12)
    assert np.max(np.abs(got.pts - ref["pts"])) <= PX
    assert _rel(got.H0, ref["H0"]) <= REL
    assert _rel(got.Hn, ref["Hn"]) <= REL
    assert _rel(got.Td, hartley_normalizer(apply_homography(H0, tracker.template))) <= 1e-13
    if ref["A"] is not None:
        assert _rel(got.A, ref["A"]) <= REL
        assert np.max(np.abs(got.b - ref["b"])) <= REL * max(np.max(np.abs(ref["b"])),
                                                             np.max(np.abs(ref["A"])) * 1e-6)
        assert got.n_free == ref["free"].shape[1] == 8 - got.constrained
        assert np.all(got.free[:, got.n_free:] == 0.0)
        assert np.max(np.abs(_projector(got.free[:, :got.n_free])
                             - _projector(ref["free"]))) <= 1e-8
    # the drop-in: the loop, then the completion in Python
    full_ref = ref["out"]
    assert full[1] == full_ref[1] and full[4] == full_ref[4]
    assert full[2] == pytest.approx(full_ref[2], abs=1e-12)
    assert np.max(np.abs(full[3] - full_ref[3])) <= PX
    assert _rel(full[0], full_ref[0]) <= REL
    return ref, got


def _track(ds, monkeypatch, extra=None):
    """Run a seed tracker over ``ds``; at every match compare the loops (with the
    measurement's edges, and with a first search instead of them), and call ``extra(
    tracker, orig, rec, gray, H0, edges, H_prev)`` if given. Returns the per-frame
    ``(ref, got)`` pairs and the tracker."""
    uv, _ = ds.contours()
    tracker = seed_tracker(ds.fps)
    orig = tracker._match
    rec = _Recorder(monkeypatch, tracker)
    pairs = []

    def wrapped(gray, H0, edges=None, H_prev=None):
        if extra is not None:
            extra(tracker, orig, rec, gray, H0, edges, H_prev)
        _compare(tracker, orig, rec, gray, H0, None, H_prev)  # the first step searches
        pairs.append(_compare(tracker, orig, rec, gray, H0, edges, H_prev))
        return orig(gray, H0, edges, H_prev)

    monkeypatch.setattr(tracker, "_match_compiled", wrapped)
    for frame in ds.frames():
        if frame.index == 0:
            tracker.init(frame.image, uv[0])
        else:
            tracker.track(frame.image)
    return pairs, tracker


# --------------------------------------------------------------------------- the loop


def test_a_textured_book_matches_the_python_loop(datasets, monkeypatch):
    pairs, tracker = _track(datasets["book-clean"], monkeypatch)
    assert len(pairs) == FRAMES - 1
    assert not tracker._colour_active() and len(tracker.pt_cur) >= 8  # interior points
    assert all(ref["constrained"] == 8 for ref, _ in pairs)


def test_a_plain_card_under_occlusion_matches_the_python_loop(datasets, monkeypatch):
    pairs, tracker = _track(datasets["card-plain-occlusion"], monkeypatch)
    assert len(pairs) == FRAMES - 1
    assert tracker._colour_active()  # the colour check ran in both loops
    constrained = [ref["constrained"] for ref, _ in pairs]
    assert min(constrained) < 8 == max(constrained)  # a side hidden, then seen again
    assert max(ref["it"] for ref, _ in pairs) > 2


def test_a_disc_matches_the_python_loop(datasets, monkeypatch):
    pairs, _ = _track(datasets["disc-on-box"], monkeypatch)
    assert len(pairs) == FRAMES - 1
    assert all(ref["constrained"] == 5 and got.n_free == 3 for ref, got in pairs)


def test_too_few_edges_return_early_like_the_python_loop(datasets, monkeypatch):
    """A start 40 px off the card: too few normals find an edge, both loops return at
    the first iteration with the starting homography."""
    seen = []

    def far_off(tracker, orig, rec, gray, H0, edges, H_prev):
        shift = np.array([[1.0, 0.0, 40.0], [0.0, 1.0, -30.0], [0.0, 0.0, 1.0]])
        ref, got = _compare(tracker, orig, rec, gray, shift @ H0, None, H_prev)
        seen.append((ref, got))

    _track(datasets["card-plain-occlusion"], monkeypatch, far_off)
    assert len(seen) == FRAMES - 1
    early = [(ref, got) for ref, got in seen if ref["early"]]
    assert len(early) >= FRAMES // 2
    for ref, got in early:
        assert got.early and got.it == ref["it"] and got.inliers == 0.0
        assert got.support == ref["support"] < 0.25 * 128


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_tracker_on_the_compiled_loop_gives_the_python_loop_s_contours(datasets, name,
                                                                          monkeypatch):
    """Whole runs: the tracker as it runs (compiled loop) and the same tracker on the
    Python reference loop report the same contours within 1e-6 px and the same status
    on every frame (the issue's bound is 0.005 px)."""
    ds = datasets[name]
    uv, _ = ds.contours()

    def run(reference):
        tracker = seed_tracker(ds.fps)
        if reference:
            monkeypatch.setattr(tracker, "_match_compiled", tracker._match)
        out = []
        for frame in ds.frames():
            if frame.index == 0:
                tracker.init(frame.image, uv[0])
            else:
                step = tracker.track(frame.image)
                out.append((step.contour_px, step.status))
        return out

    fast, slow = run(False), run(True)
    assert len(fast) == FRAMES - 1
    assert max(np.max(np.abs(a[0] - b[0])) for a, b in zip(fast, slow, strict=True)) < 1e-6
    assert [a[1] for a in fast] == [b[1] for b in slow]


# --------------------------------------------------------------------------- kernels


def _system(rng, cond_decades):
    """A symmetric PSD ``A`` (8, 8) with eigenvalues spread over ``cond_decades``
    decades, ``b`` (8,), and an SPD displacement metric (8, 8)."""
    Q, _ = np.linalg.qr(rng.standard_normal((8, 8)))
    lam = 10.0 ** rng.uniform(4.0 - cond_decades, 4.0, 8)
    A = (Q * lam) @ Q.T
    B = rng.standard_normal((8, 8))
    metric = B @ B.T + 0.1 * np.eye(8)
    return A, rng.standard_normal(8) * 10.0 ** rng.uniform(-3, 3), metric


@pytest.mark.parametrize("cond_decades", [2.0, 8.0, 14.0])
def test_the_compiled_constrained_step_is_the_python_one(cond_decades):
    rng = np.random.default_rng(20240611)
    kept = set()
    for _ in range(200):
        A, b, metric = _system(rng, cond_decades)
        scale_px = 1.0
        max_std_px = 10.0 ** rng.uniform(-2.0, 1.0)
        step_py, constrained_py, free_py = robust.constrained_step(A, b, metric, scale_px,
                                                                   max_std_px)
        step, constrained, free, n_free = ml.constrained_step(A, b, metric, scale_px,
                                                              max_std_px)
        kept.add(constrained)
        assert constrained == constrained_py and n_free == 8 - constrained
        assert np.max(np.abs(step - step_py)) <= 1e-10 * max(np.max(np.abs(step_py)), 1e-300)
        np.testing.assert_array_equal(free[:, :n_free], free_py)  # same eigenvectors
        assert np.all(free[:, n_free:] == 0.0)
    assert len(kept) >= 3  # the cut fell in several places


def test_the_constrained_step_does_not_depend_on_eigenvector_signs():
    """Flipping eigenvectors leaves the step: the step formula on a sign-flipped
    decomposition gives the compiled step to 1e-10."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        A, b, metric = _system(rng, 10.0)
        lam, V = robust.generalised_eigh(A, metric)
        V = V * rng.choice([-1.0, 1.0], 8)
        keep = lam > 1.0
        flipped = V[:, keep] @ ((V[:, keep].T @ b) / lam[keep])
        step, constrained, _, _ = ml.constrained_step(A, b, metric, 1.0, 1.0)
        assert constrained == keep.sum()
        assert np.max(np.abs(step - flipped)) <= 1e-10 * max(np.max(np.abs(flipped)), 1e-300)


def test_the_compiled_homography_helpers_are_numpys():
    rng = np.random.default_rng(3)
    for _ in range(50):
        G = np.eye(3) + 0.1 * rng.standard_normal((3, 3))
        G[:2, 2] = rng.uniform(-50, 50, 2)
        G[2, :2] *= 1e-4  # a camera's perspective on a 640 px image, far from its horizon
        uv = rng.uniform(0, 640, (int(rng.integers(1, 300)), 2))
        assert np.max(np.abs(ml.apply_homography(G, uv) - apply_homography(G, uv))) <= 1e-9
        assert _rel(ml.hartley_normalizer(uv), hartley_normalizer(uv)) <= 1e-13


@pytest.mark.parametrize("f", [1, 3, 5])
def test_the_compiled_similarity_completion_is_the_python_one(f):
    """Random contours, free rows and a weak system: the compiled completion's
    coefficients equal robust.similarity_completion's within 1e-9 of their size."""
    rng = np.random.default_rng(f)
    for _ in range(50):
        k = int(rng.integers(8, 130))
        previous = rng.uniform(-1.5, 1.5, (k, 2))
        moved = previous + rng.normal(0.0, 0.01, (k, 2))
        free_rows = rng.normal(size=(2 * k, f))
        B = rng.normal(size=(f, f)) * 1e-3
        info, gradient = B @ B.T, rng.normal(size=f) * 1e-4
        want = robust.similarity_completion(moved, previous, free_rows, info, gradient, 0.04)
        got = ml.similarity_completion(moved, previous, free_rows, info, gradient, 0.04)
        assert np.max(np.abs(got - want)) <= 1e-9 * max(np.max(np.abs(want)), 1e-12)
