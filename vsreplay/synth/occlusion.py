"""Occluders on scripted paths, or placed frame by frame to hide a given fraction of
the target's contour.

Both give ``occluder2world`` poses for a frame from the camera pose; the
ground truth then measures the occlusion they cause by ray casting.
"""

import numpy as np

from vsreplay.synth.raycast import Occluders

_SIDE_AXIS = {"left": (0, 1.0), "right": (0, -1.0), "top": (1, 1.0), "bottom": (1, -1.0)}


def keyframe_value(keys, s):
    """Piecewise-linear value of keyframes ``[(s_i, *values)]`` at fraction ``s`` (clamped)."""
    keys = np.asarray(keys, dtype=np.float64)
    if len(keys) == 1:
        return keys[0, 1:].copy()
    return np.array([np.interp(s, keys[:, 0], keys[:, j]) for j in range(1, keys.shape[1])])


class PathOccluder:
    """An occluder moving through ``[s, x, y, z]`` keyframes (object frame, m), unrotated."""

    def __init__(self, spec_occluder):
        self.keys = spec_occluder.path

    def pose(self, s, cam2world, contour_world):
        T = np.eye(4)
        T[:3, 3] = keyframe_value(self.keys, s)
        return T


class CoverageOccluder:
    """An occluder that slides in from one side of the image to hide a set fraction.

    Each frame it sits parallel to the image plane at ``depth_fraction`` of the
    way from the camera to the target's centre; its leading edge is placed by
    bisection so that the fraction of contour samples it hides (ray cast against
    its own triangles) is the smallest achievable value >= the ``coverage``
    keyframe value. It is monotone in the edge position up to the point where
    its trailing edge would reach the target, so an occluder narrower than the
    target's image saturates at what it can cover.
    """

    def __init__(self, spec_occluder, vertices, faces, iterations=40):
        self.keys = spec_occluder.coverage
        self.side = spec_occluder.side
        self.depth_fraction = spec_occluder.depth_fraction
        self.vertices = np.asarray(vertices)
        self.faces = np.asarray(faces)
        self.iterations = iterations
        axis, _ = _SIDE_AXIS[self.side]
        self.width = float(np.ptp(self.vertices[:, axis]))

    def _pose_at(self, cam2world, centre_cam, offset):
        axis, sign = _SIDE_AXIS[self.side]
        p = centre_cam.copy()
        # leading edge at `offset` along the sliding axis (camera frame, at that depth)
        p[axis] += sign * (offset - self.width / 2.0)
        T = np.eye(4)
        T[:3, :3] = cam2world[:3, :3]
        T[:3, 3] = cam2world[:3, :3] @ p + cam2world[:3, 3]
        return T

    def fraction(self, pose, cam2world, contour_world):
        """Fraction of ``contour_world`` (N, 3) hidden by the occluder at ``pose``."""
        V = self.vertices @ pose[:3, :3].T + pose[:3, 3]
        return float(np.mean(Occluders([(V, self.faces)]).occluded(cam2world[:3, 3],
                                                                    contour_world)))

    def pose(self, s, cam2world, contour_world):
        want = float(keyframe_value(self.keys, s)[0])
        world2cam = np.linalg.inv(cam2world)
        target_cam = world2cam[:3, 3]  # the object origin in the camera frame
        centre = self.depth_fraction * target_cam
        pts = contour_world @ world2cam[:3, :3].T + world2cam[:3, 3]
        axis, sign = _SIDE_AXIS[self.side]
        along = sign * pts[:, axis] * centre[2] / pts[:, 2]  # at the occluder's depth
        lo = float(along.min()) - 1e-3
        if want <= 0.0:
            return self._pose_at(cam2world, centre, lo - 0.05 * self.width)
        hi = float(along.min()) + self.width
        if self.fraction(self._pose_at(cam2world, centre, hi), cam2world, contour_world) < want:
            return self._pose_at(cam2world, centre, hi)
        for _ in range(self.iterations):
            mid = 0.5 * (lo + hi)
            if self.fraction(self._pose_at(cam2world, centre, mid), cam2world,
                             contour_world) >= want:
                hi = mid
            else:
                lo = mid
        return self._pose_at(cam2world, centre, hi)


def make_controllers(spec, scene):
    """One controller per ``spec.occluders`` entry, for the scene's ``occluder{i}`` meshes."""
    out = []
    for i, o in enumerate(spec.occluders):
        obj = scene.get(f"occluder{i}")
        if o.mode == "path":
            out.append(PathOccluder(o))
        else:
            out.append(CoverageOccluder(o, obj.vertices, obj.faces))
    return out
