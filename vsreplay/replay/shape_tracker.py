"""The seed paper's contour tracker (Li, Chaumette, Tahri, Sec. II), with ERRATA 1-2.

Per frame:

1. **Predict** the affine shape vector ``X`` (Eq. (3)) with AR(2) dynamics, separate
   for translation and deformation (ERRATA 1).
2. **Measure** along the normals of the predicted contour: one 1-D
   derivative-of-Gaussian search per sample (:mod:`vsreplay.replay.edges`), the
   line's half-length three predicted standard deviations along that normal.
   Edges of the wrong polarity are ignored; innovations beyond 3 sigma are gated out.
3. **Update** the Kalman filter (information form; its NIS is reported).
4. **Match** under the full perspective model (Sec. II-C): starting from the
   homography of the updated contour, alternate a short search along the normals
   of the mapped template with a Gauss-Newton step of the eight homography
   parameters on the **normal** residuals (point-to-line, rather than Eq. (10)'s
   point-to-point, which pulls samples along the contour too), in Hartley-normalised
   coordinates (ERRATA 2), with Tukey IRLS weights so that clutter, shadow and
   occluder edges do not drag the fit; each step moves only along the directions the
   image constrains (:func:`robust.constrained_step`: a disc fixes 5 of the 8, a
   polygon with a side hidden 6). Of the others, those that move the curve where it is
   hidden are set so that the contour's motion since the last frame is the most
   similarity-like, against what little the data say about them
   (:func:`robust.similarity_completion`: a hidden side moves with the rest instead of
   lagging), and those that only slide samples along the curve (a disc turning) stay at
   the prediction. The first step uses the edges step 2 found (``match_reuse_edges``);
   it stops when no sample moves by more than
   ``match_tol_px`` or after ``match_iterations``.
5. The filter's state is reset to the affine part of the matched contour, and the
   perspective remainder is carried to the next prediction.

Beyond the paper: corners inside the target (only those stronger than the image's
noise could make: a plain target has none), followed by Lucas-Kanade (an optional
forward-backward check), give a homography (USAC) that is a measurement of the
shape vector between steps 1 and 2 (phase correlation of the target's
surroundings stands in when too few points survive, or when the points' motion leaves
under 60 % of the outline's edges of the last frame in reach and the surroundings'
motion leaves more: points on a shadow's edge slide along it in a jerk; that motion
is only kept where the target's edges agree with it), and they join step 4 as
low-weight point rows, which pin the parameters that the visible edges leave free
when part of the outline is hidden.

A plain target (in colour, of one colour, too few corners inside it in the first image
for points) has a colour model (:mod:`vsreplay.replay.colour`): an edge is the target's
only if the colour just inside it is the target's own there (in the first image) under
at most a shadow's change of light, and a corner is taken as an interior point only amid
the target's colour; so an occluder's print neither gives a hidden side edges nor drags
the card by its corners. On a plain polygon the hidden part's motion is measured from the
last frame seen whole rather than from the last one (its shape is kept instead of
drifting a little each frame); on a conic, whose homography the whole rim never fixes,
from the last one.

The template is the initialisation contour; its smooth normals come from a closed
cubic B-spline fitted to it. The tracker says it has lost the target when too few
normals find an edge or too few samples agree with the fit; while lost it coasts
on the prediction and re-acquires as soon as enough edges line up again.

The settings are in :mod:`~vsreplay.replay.shape_config`; the interior points and the
surroundings' motion in :mod:`~vsreplay.replay.shape_motion`.
"""

import dataclasses
import functools
import time

import numpy as np

from vsreplay.geometry.homography import (
    apply_homography,
    hartley_normalizer,
    homography_from_points,
)
from vsreplay.geometry.polygon import resample_closed
from vsreplay.replay import (
    bspline,
    colour,
    integrity,
    integrity_kernel,
    kalman,
    match_loop,
    measure_kernel,
    robust,
)
from vsreplay.replay.api import LOST, TRACKING, TrackStep, to_gray
from vsreplay.replay.edges import EdgeSearch
from vsreplay.replay.shape_config import ShapeTrackerConfig
from vsreplay.replay.shape_motion import (
    NOISE_MIN_EIG_P999,
    _ImageMotion,
    affine_increment,
    map_points,
    noise_sigma,
    reset_state,
)

__all__ = ["NOISE_MIN_EIG_P999", "ShapeTracker", "ShapeTrackerConfig", "noise_sigma",
           "seed_tracker"]


def _inv2(A):
    """Inverse of a 2x2 matrix in closed form (``np.linalg.inv``'s checks cost more than
    the arithmetic; the tracker inverts a shape's affine part several times a frame)."""
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    return np.array([[A[1, 1], -A[0, 1]], [-A[1, 0], A[0, 0]]]) / det


def seed_tracker(fps=25.0, **options):
    """The seed tracker at the sequence's frame rate ``fps`` (Hz), with any
    :class:`ShapeTrackerConfig` field given as an option (``seed?edge_threshold=8``)."""
    import difflib

    names = {f.name for f in dataclasses.fields(ShapeTrackerConfig)} - {"fps"}
    unknown = sorted(set(options) - names)
    if unknown:
        close = difflib.get_close_matches(unknown[0], sorted(names), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise TypeError(f"no setting {unknown[0]!r} (a ShapeTrackerConfig field){hint}")
    return ShapeTracker(ShapeTrackerConfig(fps=fps, **options))


seed_tracker.capabilities = {"covariance": True, "homography": True}


class ShapeTracker(_ImageMotion):
    """Kalman filter in affine shape space + perspective image matching (see module doc).

    Parameters
    ----------
    config : ShapeTrackerConfig, optional
    """

    name = "seed"

    def __init__(self, config=None):
        self.base_cfg = config or ShapeTrackerConfig()
        self._configure(self.base_cfg)

    def _configure(self, c):
        """Use configuration ``c`` (edge search, AR(2) model)."""
        self.cfg = c
        self.edges = EdgeSearch(sigma=c.edge_sigma_px, step=c.edge_step_px,
                                threshold=c.edge_threshold, ratio_sigma=c.edge_ratio_sigma)
        self.match_edges = self.edges
        self.F, self.Q = kalman.ar2_model(
            [(2, c.translation_beta, c.translation_omega, c.translation_rms_px),
             (4, c.deformation_beta, c.deformation_omega, c.deformation_rms)], 1.0 / c.fps)

    # ------------------------------------------------------------------ set-up

    def init(self, image, contour_px):
        """Start on ``image`` with the target contour ``contour_px`` (N, 2) px."""
        contour = np.asarray(contour_px, dtype=np.float64)
        if contour.ndim != 2 or contour.shape[1] != 2 or len(contour) < 4:
            raise ValueError(f"contour_px: expected shape (N >= 4, 2), got {contour.shape}")
        self.contour0 = np.ascontiguousarray(contour)
        scaled = self.base_cfg.for_width(np.shape(image)[1])
        if scaled is not self.cfg:
            self._configure(scaled)
        # the tracker's own samples, evenly in arc length along the given outline (a sparse
        # polygon's sides are sampled, not its vertices repeated)
        self.template, self._tmpl_i, self._tmpl_w = resample_closed(
            contour, self.cfg.n_samples, weights=True)
        # the shape space is centred on the template's centroid: a small rotation or scale
        # must not move the target by its distance from the image origin
        self.centre = self.template.mean(axis=0)
        self.centred = self.template - self.centre
        self.spline = bspline.ClosedBSpline(min(self.cfg.n_control, len(self.template) // 2),
                                            len(self.template))
        # tangents of the least-squares B-spline through any point set, in one product
        self._tangent_op = self.spline.dB @ np.linalg.pinv(self.spline.B)
        self.J = bspline.point_jacobian(self.centred)  # (M, 2, 6)
        # Hartley normalisation of the template, for the matching (ERRATA 2)
        self._Ts = hartley_normalizer(self.template)
        self._Ts_inv = np.linalg.inv(self._Ts)
        self._ps = apply_homography(self._Ts, self.template)
        self._affine_fit_op = np.linalg.pinv(np.column_stack([self.centred,
                                                              np.ones(len(self.centred))]))
        gray = self._gray(image)
        normals = self._normals(self.template)
        self.polarity = self._polarity(gray, self.template, normals)
        self.profiles = self.edges.profiles(gray, self.template, normals)
        self.log_ratios = self.edges.log_ratios(gray, self.template, normals)
        self.H = np.eye(3)
        self._H_seen = np.eye(3)  # the last homography with nothing left to complete
        self._seen_all = False  # ... and whether the edges fixed all of it then
        self._completed = False
        self.residual = np.zeros_like(self.template)  # perspective remainder of the contour
        self._rgb = image if np.ndim(image) == 3 else None
        self._colour_ref = None
        self._gain = np.ones(3)  # the camera's colour gains since the first image
        if self._rgb is not None:
            self._colour_ref = colour.inside_colour(self._rgb, self.template, normals,
                                                    self.cfg.colour_depths_px)
        c = self.cfg
        P0 = np.diag(([c.init_translation_std_px ** 2] * 2 + [c.init_deformation_std ** 2] * 4)
                     * 2)
        self.kf = kalman.KalmanFilter(np.zeros(12), P0, self.F, self.Q)
        self.lost = False
        self._support = len(self.template)  # normals that found an edge in the last match
        self._prev_g8 = self._g8
        self.pt_template = np.zeros((0, 2))
        self.pt_cur = np.zeros((0, 2))
        self._noise_sigma = None
        self._plain = False
        self._idle_searches = 0
        if self.cfg.points:
            self._detect_points(gray, np.eye(3))
        self._plain = self._is_plain()
        self._appearance = self._find_cells = None
        if c.integrity:
            sigma = self._noise_sigma if self._noise_sigma is not None else noise_sigma(gray)
            self._appearance = integrity.appearance_template(gray, self.template, sigma)
        if self._appearance is not None:  # the cells' search, compiled (its constant part)
            self._find_cells = functools.partial(
                integrity_kernel.shift, integrity_kernel.prepare(self._appearance))
        self._nis_window = integrity.NisWindow(c.integrity_nis_window,
                                               2 * c.integrity_nis_window,
                                               c.integrity_nis_alpha)

    def _is_plain(self):
        """Whether the target is plain: in colour, too few corners inside it in the first
        image for the points to be used (8), and of one colour (chromaticity spread
        within half ``colour_chroma_tol``). On a plain target, an edge with another
        surface's colour just inside it is not the target's, nor is a corner amid
        another surface's colour (an occluder's print)."""
        c = self.cfg
        return bool(c.colour_check and self._colour_ref is not None and len(self.pt_cur) < 8
                    and colour.chroma_spread(self._rgb, self.template, c.point_erode_px)
                    <= 0.5 * c.colour_chroma_tol)

    def _colour_active(self):
        """Whether the colour model applies to this frame: a plain target, seen in
        colour (a grey frame after a colour start is taken without it)."""
        return self._plain and self._rgb is not None

    def _colour_ok(self, points, normals, offset, adapt=False):
        """Which edges ``points + offset * normals`` (K M,: the samples of K contours,
        one after the other) have the target's own colour just inside them
        (:func:`colour.edges_match`, against the first image's colour at that sample
        times the camera's gains); all True but on a plain target.

        ``adapt``: first re-estimate the gains (white balance and exposure drift), per
        channel the median ratio of the colour to the reference over the edges that
        match with the last gains (an occluder's never do), when at least
        ``min_valid_fraction`` of the samples do."""
        if not self._colour_active():
            return np.ones(len(points), dtype=bool)
        c = self.cfg
        if adapt:
            at = points + np.where(np.isfinite(offset), offset, 0.0)[:, None] * normals
            col = colour.inside_colour(self._rgb, at, normals, c.colour_depths_px)
            ok = np.isfinite(offset) & colour.colour_match(
                col, self._colour_ref * self._gain, c.colour_chroma_tol, c.colour_ratio_min,
                c.colour_ratio_max)
            if ok.sum() >= c.min_valid_fraction * len(ok):
                self._gain = np.median((col[ok] + 1.0) / (self._colour_ref[ok] + 1.0), axis=0)
        ref = self._colour_ref * self._gain
        return colour.edges_match(self._rgb, points, normals, offset, c.colour_depths_px,
                                  np.tile(ref, (len(points) // len(ref), 1)),
                                  c.colour_chroma_tol, c.colour_ratio_min, c.colour_ratio_max)

    def _gray(self, image):
        """The image as uint8 gray (the edge search reads it as is), also kept in
        ``self._g8`` for the point tracker."""
        self._g8 = to_gray(image)
        self._rgb = image if np.ndim(image) == 3 else None
        return self._g8

    def _normals(self, points):
        """Unit normals (M, 2) of the closed curve through ``points`` (its B-spline fit),
        oriented outwards."""
        return robust.curve_normals(self._tangent_op, np.ascontiguousarray(points))

    def _polarity(self, gray, points, normals):
        """Sign of the intensity gradient along each outward normal at the template."""
        t, g, _ = self.edges.gradient(gray, points, normals, 2.0)
        centre = np.abs(t) <= 2.0
        k = np.argmax(np.abs(g[:, centre]), axis=1)
        pol = np.sign(g[:, centre][np.arange(len(points)), k])
        pol[pol == 0] = 1.0
        return pol

    # ------------------------------------------------------------------ per frame

    def track(self, image):
        """Track the target in the next image; returns a :class:`TrackStep`."""
        timings = {}
        t0 = time.perf_counter()
        gray = self._gray(image)
        x_prev = self.kf.x[:6].copy()
        self.kf.predict()
        by_prediction = None
        if self.cfg.points and self._flow_points(x_prev):
            by_prediction = self.kf.x.copy(), self.kf.P.copy()
            self._points_update()
        elif self.cfg.coarse_motion:
            self._coarse_update(gray, x_prev)
        t1 = time.perf_counter()
        timings["predict_ms"] = 1e3 * (t1 - t0)
        z, H, valid, edges = self._measure_compiled(gray, x_prev)
        if by_prediction is not None and self.cfg.coarse_motion \
                and valid.sum() < self.cfg.coarse_recheck_fraction * self._support:
            z, H, valid, edges = self._recheck_motion(gray, x_prev, by_prediction,
                                                      (z, H, valid, edges))
        self._prev_g8 = self._g8
        t2 = time.perf_counter()
        timings["measure_ms"] = 1e3 * (t2 - t1)
        nis, dof = None, 0
        enough = valid.mean() >= self.cfg.min_valid_fraction
        if enough:
            nis, dof = self._robust_update(z[valid], H[valid])
        t3 = time.perf_counter()
        timings["update_ms"] = 1e3 * (t3 - t2)
        iterations, inliers, constrained = 0, 0.0, 0
        if enough:
            H_img, iterations, inliers, matched, constrained = self._match_compiled(
                gray, affine_increment(self.kf.x[:6], x_prev, self.centre) @ self.H,
                edges if self.cfg.match_reuse_edges else None,
                self._completion_reference())
            self.kf.x[:6], self.residual = reset_state(matched, self._affine_fit_op,
                                                       self.centred, self.centre)
            self.H = H_img
            if not self._completed and inliers >= self.cfg.min_inlier_fraction:
                self._H_seen, self._seen_all = H_img, constrained == 8
            if self.cfg.points:
                self._prune_and_refill_points(gray, H_img)
        t4 = time.perf_counter()
        timings["match_ms"] = 1e3 * (t4 - t3)
        reason = "edges" if not enough else (
            "inliers" if inliers < self.cfg.min_inlier_fraction else None)
        if reason is None and self.cfg.integrity:
            reason = self._integrity(gray, nis, dof)
        self.lost = reason is not None
        if self.lost and reason in ("edges", "inliers"):
            self.H = homography_from_points(self.template,
                                            self._contour(self.kf.x[:6], x_prev)[0])
        t5 = time.perf_counter()
        timings["integrity_ms"] = 1e3 * (t5 - t4)
        timings["total_ms"] = 1e3 * (t5 - t0)
        return TrackStep(
            contour_px=map_points(self.H, self.contour0), homography=self.H.copy(),
            status=LOST if self.lost else TRACKING, iterations=iterations,
            constrained=constrained,
            covariance=self.kf.P[:6, :6].copy(), nis=nis, dof=dof, timings_ms=timings,
            lost_reason=reason)

    def _integrity(self, gray, nis, dof):
        """The integrity tests of a frame the edges said was tracked
        (:mod:`~vsreplay.replay.integrity`): "appearance" when the template's texture
        puts the outline more than ``integrity_fire_px`` (RMS) from the matched one (the
        tracker then moves there: the filter's shape and the interior points start again
        from that homography), "nis" when the windowed NIS test fires (if enabled);
        None when both pass or abstain."""
        c = self.cfg
        nis_fired = c.integrity_nis and self._nis_window.add(nis, dof)
        if self._appearance is not None:
            H_true, rms_px, _ = integrity.appearance_check(
                self._appearance, gray, self.H, c.integrity_min_ncc, c.integrity_min_cells,
                c.integrity_fire_px, self._find_cells)
            if H_true is not None and rms_px > c.integrity_fire_px:
                if c.integrity_relocate:
                    self._relocate(gray, H_true)
                return "appearance"
        return "nis" if nis_fired else None

    def _relocate(self, gray, H):
        """Start again from homography ``H`` (3, 3): the filter's shape vector and the
        perspective remainder from its contour, and new interior points found through it
        (the old ones' template coordinates came through the wrong homographies; without
        points the edges that drew the contour away would draw it back). The filter's
        last shape moves by the same jump: its velocity is kept, not made of the jump
        (the AR(2) prediction would repeat it next frame)."""
        self.H = H
        before = self.kf.x[:6].copy()
        self._reset_state(apply_homography(H, self.template))
        self.kf.x[6:] += self.kf.x[:6] - before
        self._H_seen, self._seen_all = H, False
        self.pt_cur, self.pt_template = np.zeros((0, 2)), np.zeros((0, 2))
        if self.cfg.points:
            self._detect_points(gray, H)

    def _completion_reference(self):
        """The homography (3, 3) whose contour the hidden part's motion is measured from
        (:meth:`_complete_free`): the last frame's; on a plain target, the last frame
        seen whole, if its edges fixed the whole homography then (a polygon; a conic's
        three sliding directions were at the prediction, and measured from such a frame
        their drift would count as the hidden part's motion)."""
        if self.cfg.match_anchor and self._plain and self._seen_all:
            return self._H_seen
        return self.H

    def shape_error(self, true_contour_px, step):
        """NEES of the filter's shape vector against the truth: ``(nees, dof = 6)``.

        The true shape vector is the affine fit of the true contour, sampled where the
        template was, to the centred template; the covariance is the step's."""
        true = np.asarray(true_contour_px, dtype=np.float64)
        i, w = self._tmpl_i, self._tmpl_w[:, None]
        at_template = (1 - w) * true[i] + w * true[(i + 1) % len(true)]
        e = self.kf.x[:6] - self._shape_of(at_template)
        P = step.covariance
        return float(e @ np.linalg.solve(P, e)), 6

    def _affine_increment(self, X, X_prev):
        """The image map (3, 3) that takes the contour of ``X_prev`` to that of ``X``:
        ``p -> A A_prev^-1 (p - c - t_prev) + c + t`` with ``c`` the template centre.

        The matching starts from it composed with the last homography: the updated
        contour (the carried remainder included) is exactly that homography's image of
        the template, with no point fit."""
        A, t = bspline.affine_of(X)
        A0, t0 = bspline.affine_of(X_prev)
        R = A @ _inv2(A0)
        M = np.eye(3)
        M[:2, :2] = R
        M[:2, 2] = self.centre + t - R @ (self.centre + t0)
        return M

    def _contour(self, X, X_prev):
        """Contour points (M, 2) for shape vector ``X`` and the perspective remainder they
        include: the last frame's remainder carried by the affine increment."""
        A, t = bspline.affine_of(X)
        A0, _ = bspline.affine_of(X_prev)
        carried = self.residual @ (A @ _inv2(A0)).T
        return self.centred @ A.T + self.centre + t + carried, carried

    def _measure_compiled(self, gray, x_prev):
        """:meth:`_measure` in one compiled call (:func:`measure_kernel.measure`; the same
        numbers): what the tracker runs."""
        return measure_kernel.measure(self, gray, x_prev)

    def _edge_support_compiled(self, gray, x_prev, *shapes):
        """:meth:`_edge_support` in one compiled call (:func:`measure_kernel.edge_support`;
        the same counts): what the tracker runs."""
        return measure_kernel.edge_support(self, gray, x_prev, *shapes)

    def _measure(self, gray, x_prev):
        """Edge measurements along the normals of the predicted contour: ``(z (M,),
        H (M, 12), valid (M,), edges (M, 2) px)``, ``edges`` the found edge points (NaN
        where none is valid). The reference of :meth:`_measure_compiled`, which the
        tracker runs."""
        c = self.cfg
        predicted, carried = self._contour(self.kf.x[:6], x_prev)
        normals = self._normals(predicted)
        Pxx = self.kf.P[:6, :6]
        Hn = normals[:, 0:1] * self.J[:, 0] + normals[:, 1:2] * self.J[:, 1]  # n^T dr/dX (M, 6)
        var = np.sum((Hn @ Pxx) * Hn, axis=1)
        sigma = np.sqrt(var + c.measurement_sigma_px ** 2)
        half = np.clip(3.0 * sigma, c.min_half_length_px, c.max_half_length_px)
        offset, _ = self.edges.search(gray, predicted, normals, half, self.polarity,
                                      sigma_prior=sigma, templates=self.profiles,
                                      log_ratios=self.log_ratios)
        valid = np.isfinite(offset) & (np.abs(offset) <= 3.0 * sigma)
        valid &= self._colour_ok(predicted, normals, offset, adapt=self.cfg.colour_adapt)
        # a linear measurement of X: n^T (detected - remainder - r*) = n^T (dr/dX) X,
        # the remainder held at its predicted value
        detected = predicted + np.where(np.isfinite(offset), offset, 0.0)[:, None] * normals
        z = np.sum(normals * (detected - carried - self.template), axis=1)  # r* = c + r*_c
        H = np.zeros((len(z), 12))
        H[:, :6] = Hn
        edges = np.where(valid[:, None], detected, np.nan)
        return z, H, valid, edges

    def _robust_update(self, z, H):
        """Kalman update with Tukey IRLS (:func:`kalman.update_robust`): outlying edges get
        their variance inflated, to infinity beyond the Tukey cut. Returns (NIS, dof) of
        the final update, counting the measurements that kept a weight."""
        c = self.cfg
        self.kf.x, self.kf.P, nis, dof = kalman.update_robust(
            self.kf.x, self.kf.P, z, H, c.measurement_sigma_px, c.tukey_c)
        self.kf.nis = nis
        return nis, dof

    def _match_compiled(self, gray, H0, edges=None, H_prev=None):
        """:meth:`_match` with its iterations in one compiled call
        (:func:`match_loop.match`; equal to 1e-9 px): what :meth:`track` runs."""
        return match_loop.match(self, gray, H0, edges, H_prev)

    def _match(self, gray, H0, edges=None, H_prev=None):
        """Perspective refinement (module doc, step 4; the reference of
        :meth:`_match_compiled`, which the tracker runs): returns ``(H, iterations, inliers,
        matched, constrained)``, ``matched`` (M, 2) px the template mapped by ``H``,
        ``constrained`` the number of the homography's 8 directions the last step could
        see (:func:`robust.constrained_step`); of the others, those that move the curve
        where it is hidden are set by :meth:`_complete_free`, the rest stay at the
        prediction. ``H_prev`` (3, 3) is the last frame's homography.

        ``edges`` (M, 2) px, the edge points the measurement step found (NaN: none),
        stand in for the first iteration's search: their offsets along the new normals,
        where within ``match_half_length_px``."""
        c = self.cfg
        pts = apply_homography(H0, self.template)
        Td = hartley_normalizer(pts)
        Td_inv = np.linalg.inv(Td)
        Hn = Td @ H0 @ self._Ts_inv
        Hn = Hn / Hn[2, 2]
        use_points = c.points and len(self.pt_cur) >= 8
        pp = apply_homography(self._Ts, self.pt_template) if use_points else np.zeros((0, 2))
        res = np.zeros((0, 2))
        inliers = 0.0
        it = 0
        constrained = 0
        free = np.zeros((8, 0))
        self._completed = False
        for it in range(1, c.match_iterations + 1):
            normals = self._normals(pts)
            if it == 1 and edges is not None:
                offset = np.sum(normals * (edges - pts), axis=1)
                offset[~(np.abs(offset) <= c.match_half_length_px)] = np.nan
            else:
                offset, _ = self.match_edges.search(gray, pts, normals, c.match_half_length_px,
                                                    self.polarity, templates=self.profiles,
                                                    log_ratios=self.log_ratios)
            if self._colour_active():
                offset = np.where(self._colour_ok(pts, normals, offset), offset, np.nan)
            self._support = np.count_nonzero(np.isfinite(offset))
            if self._support < c.min_valid_fraction * len(offset):
                return H0, it, 0.0, pts, constrained
            if use_points:
                res = self.pt_cur - apply_homography(H0, self.pt_template)
            # edge rows with Tukey weights (MAD scale, >= 0.3 px); interior points as two
            # rows each, their scale from the median distance to where H0 puts them
            A, b, inliers = robust.matching_system(
                Hn, self._ps, normals, offset, Td[0, 0], c.tukey_c, 0.3, pp, res,
                c.point_weight, 0.5)
            # the edges' own noise decides what they constrain (the residuals' spread
            # would count the misalignment being removed as noise)
            step, constrained, free = robust.constrained_step(
                A, b, robust.displacement_metric(Hn, self._ps), c.measurement_sigma_px,
                c.match_max_std_px)
            Hn.flat[:8] += step
            Hn /= Hn[2, 2]
            H0 = Td_inv @ Hn @ self._Ts
            H0 /= H0[2, 2]
            moved_pts = apply_homography(H0, self.template)
            moved = np.max(np.abs(moved_pts - pts))
            pts = moved_pts
            if moved < c.match_tol_px:
                break
        if free.shape[1] and H_prev is not None:
            Hn = self._complete_free(Hn, free, self._normals(pts),
                                     apply_homography(Td @ H_prev, self.template), A, b)
            H0 = Td_inv @ Hn @ self._Ts
            H0 /= H0[2, 2]
            pts = apply_homography(H0, self.template)
        return H0, it, inliers, pts, constrained

    def _complete_free(self, Hn, free, normals, previous, A, b):
        """``Hn`` moved along those of the free directions ``free`` (8, F) that change the
        curve where it is not seen (a hidden side; not a disc's turning or bunching, which
        slide samples along the curve and stay at the prediction) so that the contour's
        motion since ``previous`` (K, 2, normalised image coordinates) is the most
        similarity-like, against what the matching system ``A`` (8, 8), ``b`` (8,) still
        says along them (:func:`robust.similarity_completion`, the prior weighted like
        the information at which a direction counts as constrained); ``normals`` (K, 2)
        at the current contour."""
        k = len(self._ps)
        rows = np.vstack([robust.homography_rows(Hn, self._ps, np.tile([1.0, 0.0], (k, 1))),
                          robust.homography_rows(Hn, self._ps, np.tile([0.0, 1.0], (k, 1)))])
        across = robust.homography_rows(Hn, self._ps, normals) @ free  # (K, F)
        along = rows @ free
        # the share of each direction's displacement that crosses the curve
        w, U = robust.generalised_eigh(across.T @ across, along.T @ along)
        moving = free @ U[:, w > self.cfg.match_free_normal_share]
        if moving.shape[1] == 0:
            return Hn
        self._completed = True
        c = self.cfg
        coef = robust.similarity_completion(
            apply_homography(Hn, self._ps), previous, rows @ moving, moving.T @ A @ moving,
            moving.T @ b, (c.measurement_sigma_px / c.match_max_std_px) ** 2)
        out = Hn.copy()
        out.flat[:8] += moving @ coef
        return out / out[2, 2]

    def _shape_of(self, contour):
        """Shape vector (6,) of the least-squares affine fit of the template to ``contour``
        (M, 2) px (one product with the fit's precomputed pseudo-inverse)."""
        sol = self._affine_fit_op @ contour  # (3, 2): rows of A^T, then c + t
        return bspline.shape_vector(sol[:2].T, sol[2] - self.centre)

    def _reset_state(self, matched):
        """Set the filter's shape vector to the affine part of the matched contour and keep
        the perspective remainder."""
        self.kf.x[:6] = self._shape_of(matched)
        A, t = bspline.affine_of(self.kf.x[:6])
        self.residual = matched - (self.centred @ A.T + self.centre + t)
