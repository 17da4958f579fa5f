"""Generate a dataset from a scenario spec: plan, render, measure, write.

The frames come from a :class:`~vsreplay.synth.session.RenderSession` driven along the
scenario's trajectory (the servo twin drives the same session with a robot's poses).
Three stages overlap: a planning thread computes each frame's camera and
occluder poses and its ground truth, the calling thread renders (llvmpipe
uses both cores), and a writing thread adds sensor noise, encodes the PNGs and
writes them. Every random draw comes from a seed derived from the scenario's
master seed (per frame for the noise), so the output does not depend on how
the stages interleave.
"""

import platform
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from importlib import metadata

import numpy as np

import vsreplay
from vsreplay.dataset.format import FORMAT, FORMAT_VERSION, truth_units
from vsreplay.dataset.writer import DatasetWriter, check_dataset_destination
from vsreplay.errors import SpecError
from vsreplay.synth.session import RenderSession, camera_from_spec

LOOKAHEAD = 3
_PACKAGES = ("numpy", "scipy", "opencv-python-headless", "trimesh", "pyrender", "PyOpenGL",
             "pyarrow", "pydantic")


def _gl_version(renderer):
    try:
        from OpenGL.GL import GL_RENDERER, GL_VERSION, glGetString

        renderer._r._platform.make_current()
        return f"{glGetString(GL_VERSION).decode()} | {glGetString(GL_RENDERER).decode()}"
    except Exception:  # informative only
        return "unknown"


def generator_packages():
    """Versions of vsreplay, Python and the packages that determine a dataset's bytes."""
    out = {"vsreplay": vsreplay.__version__, "python": platform.python_version()}
    for p in _PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def dataset_manifest(session, reference_truth, first_row, frames, fps=None):
    """The manifest of a dataset rendered by ``session`` (without its file list).

    Parameters
    ----------
    session : RenderSession
    reference_truth : FrameTruth
        Truth of the desired view (no occluders).
    first_row : dict
        The first frame's truth row (its columns give the table's units).
    frames : int
        Frames written.
    fps : float, optional
        Frame rate (default: the spec's).
    """
    seq, spec, cam = session, session.spec, session.camera
    g = seq.geom
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "generator": {"packages": generator_packages(), "gl": _gl_version(session.renderer)},
        "scenario": spec.name,
        "spec": spec.resolved(),
        "inputs": seq.inputs,
        "seed": spec.seed,
        "seed_streams": "numpy SeedSequence(seed, spawn_key=(stream, ...)), see "
                        "vsreplay.synth.world.SEED_STREAMS",
        "frames": int(frames),
        "fps": spec.fps if fps is None else float(fps),
        "camera": {"K": cam.K.tolist(), "width": cam.width, "height": cam.height,
                   "color": spec.camera.color, "convention": "OpenCV; pixel centres at "
                   "integer (u, v), (0, 0) the top-left pixel's centre"},
        "stereo": None if seq.stereo is None else {
            "baseline_m": seq.stereo.baseline, "right2left": seq.stereo.right2left.tolist()},
        "target": {
            "kind": g.kind, "planar": g.planar, "obj2world": np.eye(4).tolist(),
            "plane_obj": {"normal": [0.0, 0.0, 1.0], "offset_m": 0.0} if g.planar else None,
            "contour_samples": len(g.contour_obj),
            "corners_obj_m": None if g.corners_obj is None else g.corners_obj.tolist(),
            "points_obj_m": None if g.points_obj is None else g.points_obj.tolist(),
            "point_radius_m": g.point_radius,
            "symmetry": g.symmetry,
        },
        "reference": {"image": "reference.png", "cam2world": seq.desired.tolist(),
                      "contour": "contours/reference_uv.npy",
                      "truth": {k: v for k, v in reference_truth.row.items()
                                if k not in ("frame", "t_s")}},
        "truth": {"table": "truth.parquet", "units": truth_units(list(first_row)),
                  "contours": {"samples_obj": "contours/samples_obj.npy (N, 3) float64 m",
                               "uv": "contours/uv.npy (T, N, 2) float64 px",
                               "flags": "contours/flags.npy (T, N) uint8: 1 occluded, "
                                        "2 outside the image"},
                  "homography": "desired (reference.png) -> current frame, px, H_22 = 1",
                  "flags": "flag_occluded_half: occluded_fraction > 0.5; "
                           "flag_out_of_view_half: inview_fraction < 0.5"},
    }


def generate(spec, out_dir, *, base_dir=None, force=False, progress=None, inputs=(),
             allow_outside=False):
    """Render a scenario into a dataset folder.

    Parameters
    ----------
    spec : ScenarioSpec
    out_dir : str or Path
        The dataset folder to create (must not exist unless ``force``).
    base_dir : Path, optional
        Folder of the spec file (for relative file references in it).
    force : bool
        Replace an existing dataset once the new one is complete.
    progress : callable, optional
        Called with the number of frames done after each frame.
    inputs : iterable of Path
        Files the command read (the spec file): ``out_dir`` may not hold or replace them.
    allow_outside : bool
        Let the spec read files outside its folder (see :func:`trajectory_from_spec`).

    Returns
    -------
    Path
        The dataset folder.
    """
    check_dataset_destination(out_dir, force, inputs)
    with RenderSession(spec, base_dir, allow_outside) as session:
        return _generate(session, out_dir, force, progress, [*inputs, *session.input_paths])


def _generate(session, out_dir, force, progress, inputs):
    spec, T = session.spec, session.frames
    poses = session.traj.pose(np.arange(T) / spec.fps)
    reference = session.plan(0, session.desired, occluders=False)
    first = session.plan(0, poses[0])
    offsets = session.exposure_offsets()

    def exposure(plan):
        return session.traj.pose(plan.time_s + offsets) if len(offsets) > 1 else None

    with DatasetWriter(out_dir, T, len(session.geom.contour_obj),
                       stereo=session.stereo is not None, force=force,
                       png_compression=spec.output.png_compression,
                       png_strategy=spec.output.png_strategy,
                       masks=spec.output.masks, inputs=inputs) as writer:
        writer.write_image("reference.png", session.reference_image())
        writer.write_array("contours/samples_obj.npy", session.geom.contour_obj)
        writer.write_array("contours/reference_uv.npy", reference.truth.contour_uv)

        def write(plan, images, mask):
            writer.write_frame(plan.index, session.finish(plan.index, images), plan.truth, mask)

        with ThreadPoolExecutor(1, "vsreplay-plan") as planner, \
                ThreadPoolExecutor(1, "vsreplay-write") as out:
            plans = deque([planner.submit(lambda: first)]
                          + [planner.submit(session.plan, k, poses[k])
                             for k in range(1, min(LOOKAHEAD, T))])
            writes = deque()
            for k in range(T):
                plan = plans.popleft().result()
                if k + LOOKAHEAD < T:
                    plans.append(planner.submit(session.plan, k + LOOKAHEAD, poses[k + LOOKAHEAD]))
                images = session.render(plan, exposure(plan))
                mask = session.target_mask(plan) if spec.output.masks else None
                writes.append(out.submit(write, plan, images, mask))
                while len(writes) > LOOKAHEAD:
                    writes.popleft().result()
                if progress is not None:
                    progress(k + 1)
            for w in writes:
                w.result()
        return writer.finish(dataset_manifest(session, reference.truth, first.truth.row, T))


#: most sub-frame renders of one motion-blurred frame (the spec's own limit)
MAX_BLUR_SAMPLES = 16


def with_image_size(spec, width, height):
    """The spec with another image size, the intrinsics scaled to match (see
    :meth:`PinholeCamera.scaled`). A motion-blurred spec gets more sub-frame samples in
    proportion to a larger width (up to 16): the blur is their average, and the same
    motion spans twice the px at twice the width, so with the same count the ghosts of
    a 1280x960 frame stand twice as far apart as at 640x480 and read as edges. Smaller
    images keep the spec's count."""
    from vsreplay.synth.spec import parse_spec

    if width < 16 or height < 16:
        raise SpecError(f"--size {width}x{height}: expected at least 16x16")
    cam0 = camera_from_spec(spec)
    cam = cam0.scaled(width, height)
    data = spec.resolved()
    data["camera"].update(width=width, height=height, fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy)
    n = data["camera"].get("blur_samples", 1)
    if n > 1 and width > cam0.width:
        data["camera"]["blur_samples"] = min(MAX_BLUR_SAMPLES, round(n * width / cam0.width))
    return parse_spec(data, source=f"--size {width}x{height}")
