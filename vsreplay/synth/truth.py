"""Per-frame ground truth, computed from geometry (never from the rendered image).

For a camera pose it gives: the poses, the homography desired -> current (px),
the target's dense contour in pixels with per-sample visibility, occlusion and
in-view fractions, corners of quadrilateral targets and projections and depths
of point targets (both cameras for stereo).
"""

from dataclasses import dataclass

import numpy as np

from vsreplay.dataset.format import OCCLUDED, OUTSIDE
from vsreplay.errors import SpecError
from vsreplay.geometry import homography, se3
from vsreplay.synth.raycast import Occluders


@dataclass
class FrameTruth:
    """Ground truth of one frame.

    Attributes
    ----------
    row : dict of str to float, int or bool
        The frame's row of ``truth.parquet`` (see :func:`truth_columns`).
    contour_uv : ndarray, shape (N, 2), float64, px
    contour_flags : ndarray, shape (N,), uint8
        :data:`OCCLUDED` and :data:`OUTSIDE` bits.
    """

    row: dict
    contour_uv: np.ndarray
    contour_flags: np.ndarray


def _in_camera_checked(world2cam, points_world, what, frame):
    """Points (N, 3) world -> camera frame, m; SpecError when one is less than 1 mm in front
    of the camera."""
    p = points_world @ world2cam[:3, :3].T + world2cam[:3, 3]
    if np.any(p[:, 2] <= 1e-3):
        raise SpecError(f"frame {frame}: the {what} is behind the camera (z = "
                        f"{p[:, 2].min():.4f} m); check the trajectory")
    return p


def _project_checked(camera, world2cam, points_world, what, frame):
    p = _in_camera_checked(world2cam, points_world, what, frame)
    return camera.project(p), p[:, 2]


def check_in_front(frame, cam2world, geom, stereo=None):
    """Raise the SpecError that :func:`frame_truth` raises for this pose, if any: the
    target (contour, corners or points; the right camera's too for a stereo rig) less than
    1 mm in front of the camera. The cheap part of the truth, for a caller that computes
    the rest later (:meth:`~vsreplay.synth.session.RenderSession.plan`, ``defer_truth``).

    Parameters
    ----------
    frame : int
        Frame index (for the message).
    cam2world : ndarray, shape (4, 4), float64
    geom : TargetGeometry
    stereo : StereoRig or None

    Raises
    ------
    SpecError
        With :func:`frame_truth`'s message, from the same arithmetic.
    """
    world2cam = se3.invert(cam2world)
    if geom.planar:
        _in_camera_checked(world2cam, geom.contour_obj, "target contour", frame)
    if geom.corners_obj is not None:
        _in_camera_checked(world2cam, geom.corners_obj, "target", frame)
    if geom.points_obj is not None:
        _in_camera_checked(world2cam, geom.points_obj, "point target", frame)
        if stereo is not None:
            _in_camera_checked(se3.invert(cam2world @ stereo.right2left), geom.points_obj,
                               "point target", frame)


def _pose_cols(prefix, T):
    return {f"{prefix}_{i}{j}": float(T[i, j]) for i in range(3) for j in range(4)}


def frame_truth(frame, time_s, camera, cam2world, desired_cam2world, geom, occluders,
                stereo=None, dot_meshes=()):
    """Ground truth of one frame.

    Parameters
    ----------
    frame : int
        Frame index (for messages and the row).
    time_s : float
    camera : PinholeCamera
    cam2world, desired_cam2world : ndarray, shape (4, 4)
        Current and desired (reference) camera poses; world = object frame.
    geom : TargetGeometry
    occluders : Occluders
        Every object that may hide the target, at this frame's poses, except
        the dots of a point target.
    stereo : StereoRig or None
    dot_meshes : sequence of (vertices (V, 3) m, faces (F, 3))
        World-frame meshes of the dots, in point order: a dot may hide another
        dot's centre (and the contour), never its own.

    Returns
    -------
    FrameTruth
    """
    world2cam = se3.invert(cam2world)
    eye = cam2world[:3, 3]
    if dot_meshes:
        occluders = occluders.with_meshes(dot_meshes)
    row = {"frame": int(frame), "t_s": float(time_s)}
    row.update(_pose_cols("cam2world", cam2world))
    row.update(_pose_cols("obj2cam", world2cam))
    uv = np.zeros((0, 2))
    flags = np.zeros(0, np.uint8)
    if geom.planar:
        n, d = homography.plane_in_camera(se3.invert(desired_cam2world))
        G = homography.plane_homography_px(camera.K, camera.K,
                                           world2cam @ desired_cam2world, n, d)
        row.update({f"H_{i}{j}": float(G[i, j]) for i in range(3) for j in range(3)})
        uv, _ = _project_checked(camera, world2cam, geom.contour_obj, "target contour", frame)
        outside = ~camera.in_image(uv)
        hidden = occluders.occluded(eye, geom.contour_obj)
        flags = (hidden * OCCLUDED | outside * OUTSIDE).astype(np.uint8)
    if geom.corners_obj is not None:
        cuv, _ = _project_checked(camera, world2cam, geom.corners_obj, "target", frame)
        for i, (u, v) in enumerate(cuv):
            row[f"corner{i}_u"], row[f"corner{i}_v"] = float(u), float(v)
    if geom.points_obj is not None:
        hide = _point_hiders(occluders, dot_meshes, len(geom.points_obj))
        cols, inside, pt_hidden = _point_cols("", camera, world2cam, eye, geom, hide, frame)
        row.update(cols)
        if stereo is not None:
            right2world = cam2world @ stereo.right2left
            row.update(_point_cols("_r", camera, se3.invert(right2world), right2world[:3, 3],
                                   geom, hide, frame)[0])
        if not geom.planar:  # the fractions count the points
            outside, hidden = ~inside, pt_hidden
    row["occluded_fraction"] = float(hidden.mean())
    row["inview_fraction"] = float((~outside).mean())
    row["visible_fraction"] = float(np.mean(~hidden & ~outside))
    row["flag_occluded_half"] = bool(row["occluded_fraction"] > 0.5)
    row["flag_out_of_view_half"] = bool(row["inview_fraction"] < 0.5)
    return FrameTruth(row, uv, flags)


def _point_hiders(occluders, dot_meshes, n_points):
    """Per point, the occluders that may hide it: all but its own dot."""
    if not dot_meshes:
        return [occluders] * n_points
    base = occluders.without_last(len(dot_meshes))
    return [base.with_meshes([m for j, m in enumerate(dot_meshes) if j != i])
            for i in range(n_points)]


def _point_cols(suffix, camera, world2cam, eye, geom, hiders, frame):
    uv, z = _project_checked(camera, world2cam, geom.points_obj, "point target", frame)
    inside = camera.in_image(uv)
    hidden = np.array([h.occluded(eye, p[None])[0] for h, p in zip(hiders, geom.points_obj,
                                                                    strict=True)])
    visible = inside & ~hidden
    out = {}
    for i in range(len(uv)):
        out[f"point{i}_u{suffix}"] = float(uv[i, 0])
        out[f"point{i}_v{suffix}"] = float(uv[i, 1])
        out[f"point{i}_z{suffix}"] = float(z[i])
        out[f"point{i}_visible{suffix}"] = bool(visible[i])
    return out, inside, hidden




def scene_occluders(scene, dynamic_poses, exclude_roles=("target", "support", "dot")):
    """An :class:`Occluders` of every object but the target, support and dots at this frame.

    Dynamic objects without a pose in ``dynamic_poses`` are left out (parked).
    """
    meshes = []
    for obj in scene.objects:
        if obj.role in exclude_roles:
            continue
        pose = dynamic_poses.get(obj.name, obj.obj2world) if obj.dynamic else obj.obj2world
        if obj.dynamic and obj.name not in dynamic_poses:
            continue
        meshes.append((obj.world_vertices(pose), obj.faces))
    return Occluders(meshes)


def dot_meshes(scene):
    """World-frame meshes ``(vertices, faces)`` of a point target's dots, in point order."""
    return [(o.world_vertices(), o.faces) for o in scene.by_role("dot")]
