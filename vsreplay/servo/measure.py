"""What the camera sees at a pose, and what is estimated from it.

A :class:`Measurement` holds image measurements (dot centroids in one or two cameras, the
target's outline, the homography desired -> current) and the geometry estimated from
them (the object's pose by PnP, the points in the camera frame from that pose or by
stereo triangulation). The ``truth`` source gives them exactly; a noise model perturbs the
image measurements first and then estimates the geometry from the perturbed ones, as a
real camera would (:func:`estimate`).
"""

from dataclasses import dataclass, replace

import cv2
import numba
import numpy as np

from vsreplay.geometry import se3
from vsreplay.geometry.homography import plane_homography_px
from vsreplay.servo.catalogue import NOISE_MODELS

PNP_SOLVERS = {"coplanar": "IPPE (cv2.SOLVEPNP_IPPE)", "general": "SQPnP (cv2.SOLVEPNP_SQPNP)"}


@dataclass(frozen=True)
class Measurement:
    """Image measurements at one camera pose and the geometry estimated from them.

    Attributes
    ----------
    points_px : ndarray, shape (N, 2), float64, px, or None
        Point features in the (left) image; a NaN row is a point not measured.
    points_right_px : ndarray, shape (N, 2), float64, px, or None
        The same points in the right image of a stereo rig.
    contour_px : ndarray, shape (M, 2), float64, px, or None
        Outline samples of a planar target (NaN rows: not measured).
    G : ndarray, shape (3, 3), float64, or None
        Homography desired -> current view, px, ``G[2, 2] = 1``.
    obj2cam : ndarray, shape (4, 4), float64, or None
        The object's pose in the current camera frame (exact, or estimated by PnP).
    points_cam : ndarray, shape (N, 3), float64, m, or None
        The point features in the current camera frame (exact, or estimated).
    """

    points_px: np.ndarray | None = None
    points_right_px: np.ndarray | None = None
    contour_px: np.ndarray | None = None
    G: np.ndarray | None = None
    obj2cam: np.ndarray | None = None
    points_cam: np.ndarray | None = None


def project(camera, points_cam):
    """Pixels of points in the camera frame (no checks: the twin's hot path).

    Parameters
    ----------
    camera : PinholeCamera
    points_cam : ndarray, shape (N, 3), float64, m

    Returns
    -------
    uv : ndarray, shape (N, 2), float64, px (``Z = 0`` gives infinities or NaN)
    """
    return project_px(np.asarray(points_cam, dtype=np.float64), camera.fx, camera.fy,
                      camera.cx, camera.cy)


@numba.njit(cache=True, error_model="numpy")
def project_px(points_cam, fx, fy, cx, cy):
    """:func:`project` with the intrinsics given (px), compiled: ``u = X / Z f_x + c_x``,
    ``v = Y / Z f_y + c_y`` of points (N, 3), m; returns (N, 2) px."""
    uv = np.empty((points_cam.shape[0], 2))
    for i in range(points_cam.shape[0]):
        uv[i, 0] = points_cam[i, 0] / points_cam[i, 2] * fx + cx
        uv[i, 1] = points_cam[i, 1] / points_cam[i, 2] * fy + cy
    return uv


@numba.njit(cache=True)
def to_camera(obj2cam, points_obj):
    """Points of the object frame in the camera frame, ``R p + t``, compiled (no checks).

    Parameters
    ----------
    obj2cam : ndarray, shape (4, 4), float64
    points_obj : ndarray, shape (N, 3), float64, m

    Returns
    -------
    points_cam : ndarray, shape (N, 3), float64, m
    """
    out = np.empty((points_obj.shape[0], 3))
    for i in range(points_obj.shape[0]):
        for r in range(3):
            out[i, r] = (points_obj[i, 0] * obj2cam[r, 0] + points_obj[i, 1] * obj2cam[r, 1]
                         + points_obj[i, 2] * obj2cam[r, 2]) + obj2cam[r, 3]
    return out


def truth(scene, cam2world):
    """The exact :class:`Measurement` of ``scene`` seen from ``cam2world`` (4, 4)."""
    obj2cam = se3.invert(cam2world)
    cam = scene.camera
    pts_cam = pts_px = right_px = contour_px = G = None
    if scene.has_points:
        pts_cam = to_camera(obj2cam, scene.points_obj)
        pts_px = project_px(pts_cam, cam.fx, cam.fy, cam.cx, cam.cy)
        if scene.stereo is not None:
            right_px = project(cam, pts_cam - (scene.stereo.baseline, 0.0, 0.0))
    if scene.planar:
        contour_px = project_px(to_camera(obj2cam, scene.contour_obj), cam.fx, cam.fy, cam.cx,
                                cam.cy)
        n_d, d_d = scene.desired_plane
        K = scene.K
        G = plane_homography_px(K, K, obj2cam @ scene.desired_cam2world, n_d, d_d)
    return Measurement(pts_px, right_px, contour_px, G, obj2cam, pts_cam)


# --------------------------------------------------------------------------- estimation


def _reprojection_rms(obj, img, K, rvec, tvec):
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, None)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))


def estimate_pose(scene, points_px, guess=None):
    """The object's pose from measured point features by PnP; None if it cannot be had.

    IPPE for coplanar points (4 or more), SQPnP otherwise (4 or more; OpenCV needs 3 for
    SQPnP but its solution is then one of several), followed by Levenberg-Marquardt
    refinement. NaN rows are left out. With ``guess`` (the previous frame's pose, as a
    tracking system has), Levenberg-Marquardt from it is tried too and the solution of
    the smaller reprojection error kept: with 4 points and image noise, SQPnP's global
    solution can jump to another local minimum from one frame to the next (seen on the
    rendered tetrahedron: a 60 deg flip at 0.1 px of noise).

    Returns
    -------
    obj2cam : ndarray, shape (4, 4), float64, or None
    """
    ok = np.all(np.isfinite(points_px), axis=1)
    if ok.sum() < 4:
        return None
    obj = np.ascontiguousarray(scene.points_obj[ok])
    img = np.ascontiguousarray(points_px[ok])
    K = scene.camera.K
    flag = cv2.SOLVEPNP_IPPE if scene.points_coplanar else cv2.SOLVEPNP_SQPNP
    found, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=flag)
    candidates = []
    if found:
        candidates.append(cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec))
    if guess is not None:
        r0 = cv2.Rodrigues(np.ascontiguousarray(guess[:3, :3]))[0]
        t0 = np.ascontiguousarray(guess[:3, 3]).reshape(3, 1).copy()
        candidates.append(cv2.solvePnPRefineLM(obj, img, K, None, r0, t0))
    if not candidates:
        return None
    rvec, tvec = min(candidates, key=lambda c: _reprojection_rms(obj, img, K, *c))
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T


def triangulate(scene, left_px, right_px):
    """Points of a parallel rig in the left camera frame from both images: ``Z = f b / d``.

    Parameters
    ----------
    left_px, right_px : ndarray, shape (N, 2), float64, px

    Returns
    -------
    points_cam : ndarray, shape (N, 3), float64, m (NaN rows where the disparity is not
        positive or a point is missing)
    """
    cam, b = scene.camera, scene.stereo.baseline
    d = left_px[:, 0] - right_px[:, 0]
    Z = np.where(d > 0, cam.fx * b / np.where(d > 0, d, 1.0), np.nan)
    x = (left_px[:, 0] - cam.cx) / cam.fx
    y = (0.5 * (left_px[:, 1] + right_px[:, 1]) - cam.cy) / cam.fy
    return np.column_stack([x * Z, y * Z, Z])


def estimate_homography(scene, contour_px, desired_contour_px):
    """Homography desired -> current from corresponding outline samples (least squares on
    all measured samples, OpenCV's normalised DLT); None with fewer than 8."""
    ok = np.all(np.isfinite(contour_px), axis=1)
    if ok.sum() < 8:
        return None
    G, _ = cv2.findHomography(desired_contour_px[ok], contour_px[ok], 0)
    if G is None or not np.all(np.isfinite(G)) or abs(G[2, 2]) < 1e-12:
        return None
    return G / G[2, 2]


def estimate(scene, image, desired, pose_guess=None):
    """Replace the geometry of ``image`` (a Measurement whose image parts were perturbed)
    by what is estimated from its image parts; ``desired`` is the exact desired view;
    ``pose_guess`` a previous pose for PnP (see :func:`estimate_pose`)."""
    obj2cam = points_cam = G = None
    if image.points_px is not None:
        if image.points_right_px is not None:
            points_cam = triangulate(scene, image.points_px, image.points_right_px)
        obj2cam = estimate_pose(scene, image.points_px, pose_guess)
        if points_cam is None and obj2cam is not None:
            points_cam = scene.points_obj @ obj2cam[:3, :3].T + obj2cam[:3, 3]
    if image.contour_px is not None:
        G = estimate_homography(scene, image.contour_px, desired.contour_px)
    return replace(image, G=G, obj2cam=obj2cam, points_cam=points_cam)


# --------------------------------------------------------------------------- noise models


@dataclass(frozen=True)
class NoiseModel:
    """A named perturbation of the image measurements.

    Attributes
    ----------
    name : str
    sigma_u_px, sigma_v_px : float
        Gaussian standard deviations (px) or, for ``uniform``, half-widths (px).
    distribution : {"gaussian", "uniform", "none"}
    quantize : bool
        Round image positions to whole pixels (pixel-centre convention).
    dropout : float
        Probability that a point or outline sample is not measured at a step.
    """

    name: str
    distribution: str = "gaussian"
    sigma_u_px: float = 1.0
    sigma_v_px: float = 1.0
    quantize: bool = False
    dropout: float = 0.0

    def perturb(self, uv, rng):
        """``uv`` (N, 2) px perturbed (a new array); NaN rows for dropped samples."""
        out = np.array(uv, dtype=np.float64)
        scale = np.array([self.sigma_u_px, self.sigma_v_px])
        if self.distribution == "gaussian":
            out += rng.standard_normal(out.shape) * scale
        elif self.distribution == "uniform":
            out += rng.uniform(-1.0, 1.0, out.shape) * scale
        if self.quantize:
            out = np.round(out)
        if self.dropout > 0:
            out[rng.random(len(out)) < self.dropout] = np.nan
        return out

    def apply(self, meas, rng):
        """A Measurement whose image parts are perturbed (the geometry is not yet
        re-estimated: see :func:`estimate`)."""
        def p(a):
            return None if a is None else self.perturb(a, rng)
        return replace(meas, points_px=p(meas.points_px), points_right_px=p(meas.points_right_px),
                       contour_px=p(meas.contour_px))


def noise_model(name, sigma_px=1.0, dropout=0.0):
    """The named noise model: ``cervera`` (Cervera et al.'s: uniform ±1 px on u, ±2 px on
    v, positions rounded to whole pixels; ERRATA 9), ``gaussian`` (``sigma_px`` on both
    axes, optional ``dropout``), ``dropout`` (no position noise, samples missing with
    probability ``dropout``)."""
    from vsreplay.errors import InputError

    if name == "cervera":
        return NoiseModel("cervera", "uniform", 1.0, 2.0, quantize=True, dropout=dropout)
    if name == "gaussian":
        return NoiseModel("gaussian", "gaussian", sigma_px, sigma_px, dropout=dropout)
    if name == "dropout":
        return NoiseModel("dropout", "none", 0.0, 0.0, dropout=dropout or 0.1)
    raise InputError(f"noise model {name!r}: no such model; known: {', '.join(NOISE_MODELS)}")


