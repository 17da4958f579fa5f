"""What the servo twin looks at: the camera, the target's geometry and the desired view."""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from vsreplay.geometry import se3
from vsreplay.geometry.camera import PinholeCamera, StereoRig
from vsreplay.geometry.homography import plane_in_camera


@dataclass(frozen=True)
class ServoScene:
    """The target and camera of a servo task; the world frame is the target's (object) frame.

    Attributes
    ----------
    kind : str
        Target kind of the synth scenario (``book``, ``leaf``, ``tetrahedron``, ...).
    camera : PinholeCamera
        The (left) camera's intrinsics and image size.
    stereo : StereoRig or None
        The parallel rig, the servoed frame being the left camera's.
    points_obj : ndarray, shape (N, 3), float64, m, or None
        The point features: the dots of a point target, or the corners of a quadrilateral
        planar target.
    contour_obj : ndarray, shape (M, 3), float64, m, or None
        Outline samples of a planar target (plane z = 0 of the object frame).
    desired_cam2world : ndarray, shape (4, 4), float64
        The desired camera pose.
    """

    kind: str
    camera: PinholeCamera
    stereo: StereoRig | None
    points_obj: np.ndarray | None
    contour_obj: np.ndarray | None
    desired_cam2world: np.ndarray

    @property
    def planar(self):
        """Whether the target has a planar outline (moments and homography features)."""
        return self.contour_obj is not None and len(self.contour_obj) >= 3

    @property
    def has_points(self):
        return self.points_obj is not None and len(self.points_obj) >= 3

    @property
    def target_centroid(self):
        """The mean of the point features (else of the outline samples), (3,) m in the
        world: the centroid the twin projects each step."""
        return (self.points_obj if self.has_points else self.contour_obj).mean(axis=0)

    @cached_property
    def desired_plane(self):
        """``(n, d)``: unit normal (3,) and distance (m) of the target plane ``z = 0`` in
        the desired camera frame, ``n^T X = d`` (computed once)."""
        n, d = plane_in_camera(se3.invert(self.desired_cam2world))
        n.flags.writeable = False
        return n, d

    @cached_property
    def K(self):
        """The camera's intrinsic matrix (3, 3), px (computed once)."""
        K = self.camera.K
        K.flags.writeable = False
        return K

    @property
    def points_coplanar(self):
        """Whether the point features lie in the target plane z = 0 (IPPE applies)."""
        return self.has_points and bool(np.all(np.abs(self.points_obj[:, 2]) < 1e-12))


CONTOUR_SAMPLES = 256


def contour_step(n_samples, contour_samples=CONTOUR_SAMPLES):
    """Every how many samples of an outline of ``n_samples`` the servo keeps (about
    ``contour_samples`` of them; see :func:`scene_from_spec`)."""
    return max(1, n_samples // contour_samples)


def scene_from_spec(spec, desired_cam2world, contour_samples=CONTOUR_SAMPLES):
    """The :class:`ServoScene` of a synth :class:`~vsreplay.synth.spec.ScenarioSpec`.

    Parameters
    ----------
    spec : ScenarioSpec
    desired_cam2world : array_like, shape (4, 4), float
    contour_samples : int
        The outline is resampled (every k-th sample) to about this many points: the
        moments of a 256-gon of a smooth outline differ from those of the 1024-gon by
        < 1e-4 relative, and are 4x cheaper per servo step.
    """
    from vsreplay.synth.session import camera_from_spec
    from vsreplay.synth.world import target_geometry

    geom = target_geometry(spec)
    camera = camera_from_spec(spec)
    stereo = StereoRig(camera, spec.stereo.baseline_m) if spec.stereo else None
    points = geom.points_obj if geom.points_obj is not None else geom.corners_obj
    contour = None
    if geom.kind not in ("tetrahedron", "square5") and len(geom.contour_obj) >= 3:
        step = contour_step(len(geom.contour_obj), contour_samples)
        contour = np.ascontiguousarray(geom.contour_obj[::step])
    return ServoScene(geom.kind, camera, stereo,
                      None if points is None else np.asarray(points, dtype=np.float64),
                      contour, np.asarray(desired_cam2world, dtype=np.float64))
