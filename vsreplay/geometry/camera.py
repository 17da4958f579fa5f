"""Pinhole camera and parallel stereo rig (OpenCV conventions).

Camera frame: ``x`` right, ``y`` down, ``z`` forward. Pixel coordinates
``(u, v)`` are (column, row) with the centre of the top-left pixel at
``(0, 0)``; normalised coordinates are ``x = (u - c_x) / f_x``,
``y = (v - c_y) / f_y``.
"""

from dataclasses import dataclass

import numpy as np

from vsreplay.geometry import _check


@dataclass(frozen=True)
class PinholeCamera:
    """A distortion-free pinhole camera.

    Attributes
    ----------
    fx, fy : float
        Focal lengths in px (> 0).
    cx, cy : float
        Principal point in px, pixel-centre convention.
    width, height : int
        Image size in px.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise ValueError(f"PinholeCamera.{name}: expected a finite number, got {value}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"PinholeCamera: expected fx, fy > 0, got {self.fx}, {self.fy}")
        if self.width < 1 or self.height < 1:
            raise ValueError(
                f"PinholeCamera: expected width, height >= 1, got {self.width}x{self.height}"
            )

    @classmethod
    def from_K(cls, K, width, height):
        """Build from a 3x3 intrinsic matrix ``K`` (px) and the image size (px)."""
        K = _check.matrix(K, (3, 3), "K")
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                   int(width), int(height))

    @property
    def K(self):
        """Intrinsic matrix, shape (3, 3), float64, px."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self):
        """Image size ``(width, height)`` in px."""
        return (self.width, self.height)

    def scaled(self, width, height):
        """The same camera for an image resampled to ``width x height`` px.

        Pixel centres map as ``u' = (u + 0.5) * width / self.width - 0.5``.
        """
        sx, sy = width / self.width, height / self.height
        return PinholeCamera(self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                             (self.cy + 0.5) * sy - 0.5, int(width), int(height))

    def project(self, points_cam):
        """Project points in the camera frame to pixels.

        Parameters
        ----------
        points_cam : array_like, shape (N, 3), float, m
            Points in the camera frame. Points with ``z <= 0`` give NaN.

        Returns
        -------
        uv : ndarray, shape (N, 2), float64, px
        """
        p = _check.points(points_cam, 3, "points_cam")
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z_safe = np.where(z > 0, z, np.nan)
            u = self.fx * p[:, 0] / z_safe + self.cx
            v = self.fy * p[:, 1] / z_safe + self.cy
        return np.stack([u, v], axis=1)

    def backproject(self, uv, depth):
        """Back-project pixels at given depths into the camera frame.

        Parameters
        ----------
        uv : array_like, shape (N, 2), float, px
        depth : array_like, shape (N,) or scalar, float, m
            Depth along the optical axis (``z``), not range.

        Returns
        -------
        points_cam : ndarray, shape (N, 3), float64, m
        """
        xy = self.pixel_to_normalized(uv)
        z = np.broadcast_to(np.asarray(depth, dtype=np.float64), (xy.shape[0],))
        return np.column_stack([xy * z[:, None], z])

    def pixel_to_normalized(self, uv):
        """Pixels (N, 2) px -> normalised image coordinates (N, 2), unitless."""
        return (_check.points(uv, 2, "uv") - (self.cx, self.cy)) / (self.fx, self.fy)

    def normalized_to_pixel(self, xy):
        """Normalised image coordinates (N, 2) -> pixels (N, 2) px."""
        xy = _check.points(xy, 2, "xy")
        return np.column_stack([xy[:, 0] * self.fx + self.cx, xy[:, 1] * self.fy + self.cy])

    def in_image(self, uv):
        """Which pixel positions fall on the image, shape (N,) bool.

        A position is on the image when it lies inside the outer edges of the
        border pixels: ``-0.5 <= u < width - 0.5`` and likewise for ``v``.
        NaN (behind the camera) is outside.
        """
        uv = _check.points(uv, 2, "uv")
        u, v = uv[:, 0], uv[:, 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)


@dataclass(frozen=True)
class StereoRig:
    """A parallel stereo rig: two identical cameras, the right one at ``+baseline`` on ``x``.

    Attributes
    ----------
    camera : PinholeCamera
        Intrinsics shared by both cameras.
    baseline : float
        Distance between the optical centres, m (> 0).
    """

    camera: PinholeCamera
    baseline: float

    def __post_init__(self):
        if not (np.isfinite(self.baseline) and self.baseline > 0):
            raise ValueError(f"StereoRig.baseline: expected > 0 m, got {self.baseline}")

    @property
    def right2left(self):
        """Pose of the right camera in the left camera frame, shape (4, 4)."""
        T = np.eye(4)
        T[0, 3] = self.baseline
        return T

    def disparity(self, depth):
        """Disparity ``u_left - u_right`` in px of points at ``depth`` m (array or scalar)."""
        return self.camera.fx * self.baseline / np.asarray(depth, dtype=np.float64)
