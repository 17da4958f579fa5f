"""The seed tracker's motion measurements beyond the paper: interior points, phase correlation."""

import functools

import cv2
import numba
import numpy as np

from vsreplay.geometry.homography import apply_homography
from vsreplay.replay import colour, kalman
from vsreplay.replay.measure_kernel import affine_of, contour, inv2

#: 99.9th percentile of OpenCV's corner response (cornerMinEigenVal, 3x3 block, 3x3
#: Sobel) on pure Gaussian noise of unit standard deviation (gray levels), measured on
#: 300x300 noise images at sigma 1, 1.5 and 3: 2.8e-5 sigma^2
NOISE_MIN_EIG_P999 = 2.8e-5

_LAPLACE_3x3 = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


def noise_sigma(gray):
    """Robust estimate of an image's noise standard deviation, gray levels: the median
    absolute response of Immerkaer's 3x3 operator (gain 6 on white noise) as a Gaussian's
    sigma, so that edges and texture, which touch few pixels, do not count."""
    r = cv2.filter2D(gray.astype(np.float32), -1, _LAPLACE_3x3)[1:-1, 1:-1]
    return float(1.4826 * np.median(np.abs(r)) / 6.0) if r.size else 0.0


@functools.lru_cache(maxsize=16)
def _hanning(size):
    """OpenCV's Hanning window (h, w) float32 of ``size`` (w, h), made once per size (the
    neighbourhood's size changes slowly: a handful recur); read-only."""
    win = cv2.createHanningWindow(size, cv2.CV_32F)
    win.flags.writeable = False
    return win


# the points' homography measures the whole current shape vector X_k of the state
# [X_k, X_k-1]
_SHAPE_ROWS = np.hstack([np.eye(6), np.zeros((6, 6))])


# --------------------------------------------------------------------------- compiled glue
# The interior points' per-frame arithmetic around OpenCV's flow and homography, each
# step in one call (as NumPy it was ~40 calls on arrays of ~80 points). The products are
# NumPy's ``@`` in compiled code and the element-wise steps keep NumPy's order, so the
# numbers are those of the NumPy forms they replace (tests/test_tracker_core.py).


@numba.njit(cache=True)
def map_points(G, uv):
    """``apply_homography(G, uv)``'s arithmetic, compiled: ``uv`` (N, 2) float64 px mapped
    by ``G`` (3, 3), (N, 2) float64 px (no checks: the tracker's own arrays)."""
    h = uv @ np.ascontiguousarray(G[:, :2].T)
    out = np.empty((len(uv), 2))
    for i in range(len(uv)):
        w = h[i, 2] + G[2, 2]
        out[i, 0] = (h[i, 0] + G[0, 2]) / w
        out[i, 1] = (h[i, 1] + G[1, 2]) / w
    return out


@numba.njit(cache=True)
def affine_increment(X, X_prev, centre):
    """The image map (3, 3) taking the contour of shape vector ``X_prev`` (6,) to that of
    ``X`` about the template centre ``centre`` (2,) px (``ShapeTracker._affine_increment``,
    compiled)."""
    R = affine_of(X) @ inv2(affine_of(X_prev))
    M = np.eye(3)
    M[:2, :2] = R
    c0 = np.empty(2)
    c0[0], c0[1] = centre[0] + X_prev[0], centre[1] + X_prev[1]
    moved = R @ c0
    for k in range(2):
        M[k, 2] = centre[k] + X[k] - moved[k]
    return M


@numba.njit(cache=True)
def flow_window(pt_cur, M, margin, width, height):
    """Where the flow runs: the points ``pt_cur`` (P, 2) px, their guesses through ``M``
    (3, 3), and the window around both ``margin`` px wide, clipped to the image.

    Returns
    -------
    p0, p1 : ndarray, (P, 1, 2), float32, px
        The points and their guesses in the window's coordinates (OpenCV's layout).
    bounds : tuple of int
        ``(x0, y0, x1, y1)``, the window's columns and rows ``[x0, x1) x [y0, y1)``.
    """
    guess = map_points(M, pt_cur)
    lo = np.array([np.inf, np.inf])
    hi = np.array([-np.inf, -np.inf])
    for q in (pt_cur, guess):
        for i in range(len(q)):
            for k in range(2):
                lo[k] = min(lo[k], q[i, k])
                hi[k] = max(hi[k], q[i, k])
    x0 = int(min(max(np.floor(lo[0] - margin), 0.0), width))
    y0 = int(min(max(np.floor(lo[1] - margin), 0.0), height))
    x1 = int(min(max(np.ceil(hi[0] + margin), 0.0), width))
    y1 = int(min(max(np.ceil(hi[1] + margin), 0.0), height))
    p0 = np.empty((len(pt_cur), 1, 2), np.float32)
    p1 = np.empty((len(pt_cur), 1, 2), np.float32)
    for i in range(len(pt_cur)):
        p0[i, 0, 0], p0[i, 0, 1] = pt_cur[i, 0] - x0, pt_cur[i, 1] - y0
        p1[i, 0, 0], p1[i, 0, 1] = guess[i, 0] - x0, guess[i, 1] - y0
    return p0, p1, (x0, y0, x1, y1)


@numba.njit(cache=True)
def flow_kept(p1, ok, x0, y0, pt_template):
    """The points the flow kept (``ok`` (P,) bool): their new positions (K, 2) float64 px
    from ``p1`` (P, 1, 2) float32 in the window at ``(x0, y0)``, and their template
    points (K, 2) px."""
    k = 0
    for i in range(len(ok)):
        k += ok[i]
    cur = np.empty((k, 2))
    tmpl = np.empty((k, 2))
    j = 0
    for i in range(len(ok)):
        if ok[i]:
            cur[j, 0] = np.float64(p1[i, 0, 0]) + x0
            cur[j, 1] = np.float64(p1[i, 0, 1]) + y0
            tmpl[j] = pt_template[i]
            j += 1
    return cur, tmpl


@numba.njit(cache=True)
def shape_of(contour, affine_fit_op, centre):
    """Shape vector (6,) of the least-squares affine fit of the template to ``contour``
    (M, 2) px through its pseudo-inverse ``affine_fit_op`` (3, M) (``ShapeTracker.
    _shape_of``, compiled)."""
    sol = affine_fit_op @ contour  # (3, 2): rows of A^T, then c + t
    X = np.empty(6)
    X[0], X[1] = sol[2, 0] - centre[0], sol[2, 1] - centre[1]
    X[2], X[3] = sol[0, 0] - 1.0, sol[1, 1] - 1.0
    X[4], X[5] = sol[0, 1], sol[1, 0]
    return X


@numba.njit(cache=True)
def reset_state(matched, affine_fit_op, centred, centre):
    """The shape vector (6,) of the affine fit of the template to ``matched`` (M, 2) px and
    the perspective remainder (M, 2) px it leaves (``ShapeTracker._reset_state``,
    compiled)."""
    X = shape_of(matched, affine_fit_op, centre)
    fitted = centred @ np.ascontiguousarray(affine_of(X).T)
    residual = np.empty_like(matched)
    for i in range(len(matched)):
        for k in range(2):
            residual[i, k] = matched[i, k] - (fitted[i, k] + centre[k] + X[k])
    return X, residual


@numba.njit(cache=True)
def points_agree(H, pt_template, pt_cur, drop_px):
    """Which points (P,) bool lie within ``drop_px`` px of where ``H`` (3, 3) puts their
    template points."""
    mapped = map_points(H, pt_template)
    keep = np.empty(len(pt_cur), np.bool_)
    for i in range(len(pt_cur)):
        dx, dy = mapped[i, 0] - pt_cur[i, 0], mapped[i, 1] - pt_cur[i, 1]
        keep[i] = np.sqrt(dx * dx + dy * dy) < drop_px
    return keep


@numba.njit(cache=True)
def coarse_window(X_prev, centred, centre, residual, margin, width, height):
    """The neighbourhood the phase correlation compares: the last contour (shape vector
    ``X_prev`` (6,) with the remainder ``residual`` (M, 2) px) ``margin`` px wider,
    clipped to the image; ``(x0, y0, x1, y1)`` px, columns and rows ``[x0, x1) x
    [y0, y1)``."""
    pts, _ = contour(X_prev, X_prev, centred, centre, residual)
    lo = np.array([np.inf, np.inf])
    hi = np.array([-np.inf, -np.inf])
    for i in range(len(pts)):
        for k in range(2):
            lo[k] = min(lo[k], pts[i, k])
            hi[k] = max(hi[k], pts[i, k])
    return (int(max(lo[0] - margin, 0.0)), int(max(lo[1] - margin, 0.0)),
            int(min(hi[0] + margin, width)), int(min(hi[1] + margin, height)))


class _ImageMotion:
    """Methods of :class:`~vsreplay.replay.shape_tracker.ShapeTracker` (a mixin: they read
    and set its state) that measure the target's image motion between the prediction and
    the edge search: interior points (corners, Lucas-Kanade, USAC) and the phase
    correlation of the target's surroundings."""

    def _detect_points(self, gray, H):
        """Add corners inside the current contour (eroded); their template coordinates
        come through ``H^-1`` (beyond the paper: texture pins what edges leave free)."""
        c = self.cfg
        need = c.max_points - len(self.pt_cur)
        if need < 8:
            return
        contour = apply_homography(H, self.template)
        h, w = gray.shape
        x0, y0 = np.clip(np.floor(contour.min(axis=0)).astype(int), 0, [w - 1, h - 1])
        x1, y1 = np.clip(np.ceil(contour.max(axis=0)).astype(int) + 1, 1, [w, h])
        if x1 - x0 < 16 or y1 - y0 < 16:
            return
        # corners of the target's bounding box only: the corner response costs in
        # proportion to the area it is computed on
        g8 = self._g8[y0:y1, x0:x1]
        mask = np.zeros(g8.shape, np.uint8)
        cv2.fillPoly(mask, [np.round(contour - [x0, y0]).astype(np.int32)], 255)
        k = 2 * c.point_erode_px + 1
        mask = cv2.erode(mask, np.ones((k, k), np.uint8))
        for q in self.pt_cur - [x0, y0]:  # keep away from the points already tracked
            cv2.circle(mask, (round(q[0]), round(q[1])), round(c.point_min_distance_px), 0, -1)
        # corners that sensor noise alone could make are not texture (a plain disc has
        # only those): the weakest corner kept is point_min_noise_ratio times the 99.9th
        # percentile of what noise gives (goodFeaturesToTrack's quality is only relative)
        response = cv2.cornerMinEigenVal(g8, 3, 3)
        strongest = float(response[mask > 0].max()) if mask.any() else 0.0
        if self._noise_sigma is None:  # the sensor's: measured once, on the first search
            self._noise_sigma = noise_sigma(g8)
        floor = c.point_min_noise_ratio * NOISE_MIN_EIG_P999 * self._noise_sigma ** 2
        if strongest <= floor:
            return
        found = cv2.goodFeaturesToTrack(g8, need, max(0.01, floor / strongest),
                                        c.point_min_distance_px, mask=mask)
        if found is None:
            return
        found = found + np.array([x0, y0], np.float32)
        q = found.reshape(-1, 2).astype(np.float64)
        if self._colour_active() and c.colour_points:
            q = q[self._colour_around(q)]
            if len(q) == 0:
                return
        p = apply_homography(np.linalg.inv(H), q)
        self.pt_cur = np.vstack([self.pt_cur, q])
        self.pt_template = np.vstack([self.pt_template, p])

    def _colour_around(self, q):
        """Which image points ``q`` (P, 2) px have the plain target's colour (the median of
        the first image's just inside its outline) in the 5x5 px around them."""
        c = self.cfg
        return colour.colour_match(colour.box_colour(self._rgb, q, 2),
                                   np.median(self._colour_ref, axis=0) * self._gain,
                                   c.colour_chroma_tol,
                                   c.colour_ratio_min, c.colour_ratio_max)

    def _flow_points(self, x_prev):
        """Lucas-Kanade flow of the interior points (an optional forward-backward check);
        True when at least 8 survive.

        The flow starts from where the predicted shape vector puts each point and runs on
        the part of the images around the points only: the image pyramids LK builds cost
        in proportion to their area (on a whole frame, most of the flow's time)."""
        c = self.cfg
        if len(self.pt_cur) < 8:
            return False
        h, w = self._g8.shape
        M = affine_increment(self.kf.x[:6], x_prev, self.centre)
        p0, p1, (x0, y0, x1, y1) = flow_window(self.pt_cur, M, float(c.flow_margin_px), w, h)
        if x1 - x0 < 16 or y1 - y0 < 16:
            return False
        a = self._prev_g8[y0:y1, x0:x1]
        b = self._g8[y0:y1, x0:x1]
        lk = {"winSize": (c.flow_window_px, c.flow_window_px), "maxLevel": c.flow_levels,
              "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT,
                           c.flow_iterations, c.flow_eps_px)}
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, p1, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
                                              **lk)
        ok = st1.ravel() == 1
        if c.point_fb_px > 0:  # forward-backward check
            p0b, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, p1, None, **lk)
            fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1)
            ok &= (st2.ravel() == 1) & (fb < c.point_fb_px)
        self.pt_cur, self.pt_template = flow_kept(p1, ok, x0, y0, self.pt_template)
        return len(self.pt_cur) >= 8

    def _points_update(self):
        """The points' homography from the template (USAC) as a measurement of the
        whole shape vector: the affine fit of the template contour it maps. (Template to
        image, not frame to frame: an increment would carry the last frame's error on,
        and under occlusion that drifts -- occlusion-sweep failed 0.9 times per 100
        frames with a robust affine increment, never with this.)"""
        H, inl = cv2.findHomography(self.pt_template, self.pt_cur, cv2.USAC_FAST, 2.0)
        if H is None or inl is None or inl.sum() < 8:
            return
        z = shape_of(map_points(H, self.template), self._affine_fit_op, self.centre)
        c = self.cfg
        var = np.array([c.point_sigma_px ** 2] * 2 + [c.point_deformation_sigma ** 2] * 4)
        self.kf.x, self.kf.P, _, _ = kalman._update_information(
            self.kf.x, self.kf.P, z, _SHAPE_ROWS, var)

    def _prune_and_refill_points(self, gray, H):
        """Drop points that disagree with the matched homography (on an occluder, or
        drifted), and top the set up when it has thinned to ``point_refill_fraction``."""
        if len(self.pt_cur):
            keep = points_agree(H, self.pt_template, self.pt_cur, float(self.cfg.point_drop_px))
            # the kept points go on from where the flow put them: moving them onto the
            # homography would let it drift, unpinned, where edges leave it free
            # (occlusion-sweep, mean error: 0.27 px as is, 1.46 px when moved)
            self.pt_cur, self.pt_template = self.pt_cur[keep], self.pt_template[keep]
        if len(self.pt_cur) < self.cfg.point_refill_fraction * self.cfg.max_points:
            if self._plain and self._idle_searches % self.cfg.plain_detect_every:
                self._idle_searches += 1
                return
            before = len(self.pt_cur)
            self._detect_points(gray, H)
            self._idle_searches = int(self._plain and len(self.pt_cur) == before)

    def _coarse_update(self, gray, x_prev, baseline=None, check_px=None):
        """Image motion of the target's neighbourhood since the last frame, by phase
        correlation at ``coarse_scale``, as a measurement of the translation (beyond
        the paper: it keeps erratic hand-held and fast motion inside the search lines).
        Where it moves the contour more than ``check_px`` (default
        ``coarse_check_px``) from the prediction, it is applied only when at least
        ``baseline`` normals (default: as many as at the prediction) find an edge at
        the moved contour; returns whether it was applied."""
        c = self.cfg
        h, w = gray.shape
        x0, y0, x1, y1 = coarse_window(np.ascontiguousarray(x_prev, np.float64), self.centred,
                                       self.centre, self.residual, float(c.coarse_margin_px),
                                       w, h)
        if x1 - x0 < 32 or y1 - y0 < 32:
            return False
        a, b = (cv2.resize(g[y0:y1, x0:x1].astype(np.float32), None, fx=c.coarse_scale,
                           fy=c.coarse_scale, interpolation=cv2.INTER_AREA)
                for g in (self._prev_g8, gray))
        (dx, dy), response = cv2.phaseCorrelate(a, b, _hanning(a.shape[::-1]))
        if response < c.coarse_min_response:
            return False
        z = x_prev[:2] + np.array([dx, dy]) / c.coarse_scale
        # the neighbourhood's motion is not always the target's (a moving shadow across a
        # plain card, clutter moving on its own): kept only if the target's own edges
        # agree with it at least as well
        moved = self.kf.x[:6].copy()
        moved[:2] = z
        check_px = c.coarse_check_px if check_px is None else check_px
        if np.max(np.abs(z - self.kf.x[:2])) > check_px:
            (at_moved,) = self._edge_support_compiled(gray, x_prev, moved)
            # a moved contour with an edge on every normal wins whatever the prediction
            # has: its search is needed only below that (most frames of a moving disc)
            if baseline is None and at_moved < len(self.centred):
                (baseline,) = self._edge_support_compiled(gray, x_prev, self.kf.x[:6])
            if baseline is not None and at_moved < baseline:
                return False
        H = np.zeros((2, 12))
        H[0, 0] = H[1, 1] = 1.0
        self.kf.x, self.kf.P, _, _ = kalman.update_information(
            self.kf.x, self.kf.P, z, H, np.full(2, c.coarse_sigma_px ** 2))
        return True

    def _recheck_motion(self, gray, x_prev, predicted, measured):
        """Called when the interior points' motion left fewer of the outline's normals on
        an edge (``measured``, the edge measurement at it) than
        ``coarse_recheck_fraction`` of the last match had (points on a shadow's edge slide
        along it in a jerk of the camera): the neighbourhood's motion is tried instead,
        from the filter's prediction ``predicted`` ``(x, P)``, and kept if more normals
        find an edge at its contour. Returns the edge measurement of the motion kept."""
        points_state = self.kf.x, self.kf.P
        self.kf.x, self.kf.P = (a.copy() for a in predicted)
        if self._coarse_update(gray, x_prev, int(measured[2].sum()) + 1, check_px=0.0):
            return self._measure_compiled(gray, x_prev)
        self.kf.x, self.kf.P = points_state
        return measured

    def _edge_support(self, gray, x_prev, *shapes):
        """For each shape vector in ``shapes`` (6,), the number of its contour's normals
        (the last remainder carried) that find an edge of the target's polarity and
        profile within ``match_half_length_px`` (one search over all their lines; on a
        plain target, only edges with its colour inside count, as in the measurement).
        The reference of ``_edge_support_compiled``, which the tracker runs."""
        pts = [self._contour(X, x_prev)[0] for X in shapes]
        n = len(shapes)
        points = np.vstack(pts)
        normals = np.vstack([self._normals(p) for p in pts])
        offset, _ = self.edges.search(
            gray, points, normals, self.cfg.match_half_length_px, np.tile(self.polarity, n),
            templates=np.tile(self.profiles, (n, 1)), log_ratios=np.tile(self.log_ratios, n))
        found = np.isfinite(offset) & self._colour_ok(points, normals, offset)
        return [int(np.count_nonzero(f)) for f in found.reshape(n, -1)]
