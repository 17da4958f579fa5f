"""A render session: a scenario's scene built once, rendered at camera poses given one by one.

Dataset generation drives it along the scenario's trajectory (planning ahead in a thread);
the servo twin drives it with the robot's pose of each step. Both go through the same
three calls, so a dataset and a servo run of the same scenario render the same pixels at
the same pose:

1. :meth:`RenderSession.plan` -- the occluders' poses and the frame's ground truth
   (contours, homography, poses, visibility) at a ``cam2world``; the truth may be deferred
   to its first use (the servo computes it after its loop: a render needs the poses only);
2. :meth:`RenderSession.render` -- the colour image(s) of a plan (left and right of a
   stereo rig), averaged over the exposure when the camera has motion blur;
3. :meth:`RenderSession.finish` -- gray conversion and sensor noise, with the noise seed of
   the frame index (``child_rng(seed, "noise", 0, k)``), so a frame's bytes depend on the
   spec, the seed, the index and the pose only (the noise may be drawn beforehand in
   another thread, :meth:`RenderSession.noise_fields`: compiled kernels without the GIL).

The occluders follow their schedule over the scenario's frame count: at frame ``k`` the
schedule's position is ``k / (T - 1)``, held at 1 past the last frame (a servo run longer
than the scenario keeps the occluders where the scenario ends them).
"""

import sys
import threading
from functools import lru_cache, partial
from pathlib import Path

import cv2
import numba
import numpy as np
from scipy.special import ndtri

from vsreplay.errors import SpecError
from vsreplay.fileio import sha256_file
from vsreplay.geometry import se3
from vsreplay.geometry.camera import PinholeCamera, StereoRig
from vsreplay.synth import trajectory
from vsreplay.synth.occlusion import make_controllers
from vsreplay.synth.truth import check_in_front, dot_meshes, frame_truth, scene_occluders
from vsreplay.synth.world import build_world, child_rng


def camera_from_spec(spec):
    """The :class:`PinholeCamera` of a spec (principal point defaults to the centre)."""
    c = spec.camera
    cx = (c.width - 1) / 2.0 if c.cx is None else c.cx
    cy = (c.height - 1) / 2.0 if c.cy is None else c.cy
    return PinholeCamera(c.fx, c.fy, cx, cy, c.width, c.height)


def pose_from_spec(p):
    """The 4x4 ``A2B`` of a spec :class:`~vsreplay.synth.spec.Pose` (``t_m`` and ``thetau_deg``
    or ``look_at_m``): a camera's ``cam2world``, a robot base's ``base2world``."""
    if p.look_at_m is None:
        return se3.pose_from_thetau(np.asarray(p.t_m), np.deg2rad(p.thetau_deg or (0, 0, 0)))
    return se3.look_at(p.t_m, p.look_at_m, np.deg2rad(p.roll_deg))


def spec_file(name, base_dir=None, allow_outside=False, field="file"):
    """The path of a file a spec names in ``field``, relative to the spec's folder
    ``base_dir``; SpecError when it lies outside that folder, unless ``allow_outside``
    (``--allow-outside-files``)."""
    path = Path(name)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if base_dir is not None and not allow_outside:
        root = Path(base_dir).resolve()
        if root not in path.resolve().parents:
            raise SpecError(f"{field} {name!r}: outside the spec's folder {root}; a spec "
                            f"reads files beside it only (pass --allow-outside-files to "
                            f"read it anyway)")
    return path


def trajectory_from_spec(spec, base_dir=None, allow_outside=False):
    """The camera trajectory and desired pose of a spec.

    Parameters
    ----------
    spec : ScenarioSpec
    base_dir : Path, optional
        Folder relative to which a TUM ``path`` is read (the spec file's).
    allow_outside : bool
        Read a TUM file outside ``base_dir`` (refused by default: a spec names only
        files beside it, unless the user says otherwise).

    Returns
    -------
    traj : object with ``pose(t)`` (see :mod:`vsreplay.synth.trajectory`)
    desired : ndarray, shape (4, 4)
        The desired (reference) ``cam2world``.
    inputs : dict
        sha256 of files the trajectory was read from, by spec field.
    input_paths : list of Path
        Those files.
    """
    tr = spec.trajectory
    duration = max(spec.frames - 1, 1) / spec.fps
    inputs, input_paths = {}, []
    if tr.kind == "geodesic":
        traj = trajectory.geodesic(pose_from_spec(tr.initial), pose_from_spec(tr.desired),
                                   duration, tr.profile, tr.interpolation)
        desired = pose_from_spec(tr.desired)
    elif tr.kind == "keyframes":
        traj = trajectory.Keyframes(np.array([k.s for k in tr.keyframes]) * duration,
                                    np.stack([pose_from_spec(k.pose) for k in tr.keyframes]),
                                    tr.profile, tr.interpolation)
        desired = pose_from_spec(tr.desired or tr.keyframes[-1].pose)
    elif tr.kind == "random":
        center = pose_from_spec(tr.center)
        traj = trajectory.SmoothRandom(center, tr.amplitude_m, np.deg2rad(tr.amplitude_deg),
                                       tr.bandwidth_hz, child_rng(spec.seed, "trajectory"))
        desired = pose_from_spec(tr.desired) if tr.desired else center
    else:
        path = spec_file(tr.path, base_dir, allow_outside, "trajectory.path")
        times, poses = trajectory.read_tum(path)
        traj = trajectory.Sampled(times - times[0], poses)
        desired = pose_from_spec(tr.desired) if tr.desired else poses[0]
        inputs["trajectory.path"] = sha256_file(path)
        input_paths.append(path)
    if tr.shake is not None:
        sh = tr.shake
        traj = trajectory.Shake(traj, sh.amplitude_m, np.deg2rad(sh.amplitude_deg),
                                sh.frequency_hz, sh.drift_m, child_rng(spec.seed, "trajectory", 1))
    return traj, desired, inputs, input_paths


class FramePlan:
    """What is known of a frame before it is rendered.

    Attributes
    ----------
    index : int
        Frame (or servo step) index: the noise seed's.
    time_s : float
    cam2world : ndarray, shape (4, 4), float64
    occluder_poses : dict of str to ndarray (4, 4)
        ``obj2world`` of each moving occluder.
    truth : FrameTruth
        Given, or computed by ``make_truth`` on first access (once, in whichever thread
        asks first; the others wait for it).
    """

    def __init__(self, index, time_s, cam2world, occluder_poses, truth=None, make_truth=None):
        if (truth is None) == (make_truth is None):
            raise ValueError("FramePlan: expected truth or make_truth, not both or neither")
        self.index, self.time_s, self.cam2world = index, time_s, cam2world
        self.occluder_poses = occluder_poses
        self._truth, self._make_truth = truth, make_truth
        self._lock = None if make_truth is None else threading.Lock()

    @property
    def truth(self):
        """The frame's :class:`~vsreplay.synth.truth.FrameTruth`."""
        if self._truth is None:
            with self._lock:
                if self._truth is None:
                    self._truth = self._make_truth()
                    self._make_truth = None
        return self._truth

    def __repr__(self):
        return (f"FramePlan(index={self.index}, time_s={self.time_s}, "
                f"occluders={sorted(self.occluder_poses)}, truth "
                f"{'computed' if self._truth is not None else 'deferred'})")


@lru_cache(maxsize=8)
def _noise_levels(std):
    """Gray-level steps of Gaussian noise by inverse CDF: ``rint(std * Phi^-1(u))`` for the
    65536 16-bit uniform values ``u`` (so the tails are cut at 4.3 sigma), int16."""
    z = ndtri((np.arange(65536) + 0.5) / 65536.0)
    return np.rint(std * z).astype(np.int16)


def noise_field(shape, std, rng):
    """Gaussian sensor noise of ``std`` gray levels, rounded: int16 of ``shape``.

    Because the image is integer, ``rint(image + n) = image + rint(n)``: the noise
    is drawn as 16-bit uniform integers mapped through :func:`_noise_levels`,
    faster than drawing normal floats (:func:`uniform16`, then the compiled
    :func:`_lookup`, against ``rng.integers`` and NumPy's fancy index; the servo draws the
    next step's noise in a thread on the core that its tracker leaves, so this is the CPU
    time taken from the tracker).
    """
    u = uniform16(rng, shape)
    return _lookup(_noise_levels(float(std)), u.reshape(-1)).reshape(u.shape)


def uniform16(rng, shape):
    """``rng.integers(0, 65536, size=shape, dtype=np.uint16)``, the same values and the same
    generator state after, at twice the speed where that holds.

    Parameters
    ----------
    rng : numpy.random.Generator
    shape : tuple of int

    Returns
    -------
    ndarray, ``shape``, uint16

    Notes
    -----
    NumPy draws full-range 16-bit integers two from each 32-bit draw and PCG64 its 32-bit
    draws two from each 64-bit one, low halves first: the 16-bit values are the raw 64-bit
    stream in little-endian order. So for a PCG64 without a buffered 32-bit half and a
    multiple of 4 values, they are ``random_raw`` viewed as uint16 (no conversion pass), on
    a little-endian machine, and if a first call finds NumPy doing it so
    (:func:`_raw16_is_integers`); anything else goes to ``rng.integers``.
    """
    n = int(np.prod(shape))
    bg = rng.bit_generator
    if (n % 4 == 0 and type(bg) is np.random.PCG64 and sys.byteorder == "little"
            and not bg.state["has_uint32"] and _raw16_is_integers()):
        return bg.random_raw(n // 4).view(np.uint16).reshape(shape)
    return rng.integers(0, 65536, size=shape, dtype=np.uint16)


@lru_cache(maxsize=1)
def _raw16_is_integers():
    """Whether this NumPy's ``integers(0, 65536, dtype=uint16)`` is PCG64's raw stream viewed
    as uint16 (see :func:`uniform16`), checked once on a few draws and the state after."""
    for n in (4, 64, 4096):
        a, b = np.random.default_rng(n), np.random.default_rng(n)
        x = a.integers(0, 65536, size=n, dtype=np.uint16)
        y = b.bit_generator.random_raw(n // 4).view(np.uint16)
        sa, sb = a.bit_generator.state, b.bit_generator.state
        # (``uinteger``, a spent 32-bit half, is never read while ``has_uint32`` is 0)
        if not (np.array_equal(x, y) and sa["state"] == sb["state"]
                and sa["has_uint32"] == sb["has_uint32"] == 0):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _lookup(table, u):
    """``table[u]`` of an int16 table (65536,) at uint16 indices ``u`` (N,), compiled,
    without the GIL: int16 (N,), gray levels (the same values as NumPy's fancy index,
    which holds the GIL)."""
    out = np.empty(u.size, dtype=np.int16)
    for i in range(u.size):
        out[i] = table[u[i]]
    return out


def add_noise(image, std, rng, field=None):
    """Add Gaussian sensor noise of ``std`` gray levels to a uint8 image, rounding and
    clipping (``field``: the :func:`noise_field` drawn beforehand from ``rng``).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
    std : float
        Noise standard deviation, gray levels (unused when ``field`` is given).
    rng : numpy.random.Generator
        Draws the noise when ``field`` is None.
    field : ndarray, shape of ``image``, int16, optional
        The noise in gray levels.

    Returns
    -------
    ndarray, shape of ``image``, uint8
        ``clip(image + field, 0, 255)``, the sum in int16 (:func:`_add_clip`).
    """
    field = noise_field(image.shape, std, rng) if field is None else field
    if field.shape != image.shape or field.dtype != np.int16 or image.dtype != np.uint8:
        raise ValueError(f"add_noise: expected a uint8 image and an int16 field of its shape, "
                         f"got {image.dtype} {image.shape} and {field.dtype} {field.shape}")
    flat = _add_clip(np.ascontiguousarray(image).reshape(-1),
                     np.ascontiguousarray(field).reshape(-1))
    return flat.reshape(image.shape)


@numba.njit(cache=True, nogil=True)
def _add_clip(image, field):
    """``clip(field + image, 0, 255)`` as uint8 of a uint8 image (N,) and an int16 noise
    field (N,) (gray levels), in one pass without the GIL.

    The sum wraps in int16 as NumPy's ``field.copy() += image`` did (the form this
    replaces: it never wraps for a spec's noise, ``|field| <= 4.3 * 50`` levels), then is
    clipped to [0, 255]: the same bytes, in one pass instead of NumPy's four (copy, add,
    clip and cast).
    """
    out = np.empty(image.size, dtype=np.uint8)
    for i in range(image.size):
        v = np.int16(np.int32(field[i]) + np.int32(image[i]))
        out[i] = 0 if v < 0 else (255 if v > 255 else v)
    return out


def camera_gains(spec, k):
    """The camera's per-channel gains (3,) at frame ``k``: ``camera.gains`` interpolated
    linearly at ``s = k / (frames - 1)`` (held beyond the first and last keyframes), or
    None without keyframes."""
    keys = spec.camera.gains
    if not keys:
        return None
    s = k / max(spec.frames - 1, 1)
    t = np.array([g[0] for g in keys])
    return np.array([np.interp(s, t, [g[c] for g in keys]) for c in (1, 2, 3)])


def _apply_gains(image, gains):
    """``image`` (H, W, 3) uint8 with each channel times its gain, rounded and clipped."""
    out = image.astype(np.float32) * gains.astype(np.float32)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def finish_image(spec, image, rng, field=None, gains=None):
    """Gains, gray conversion and sensor noise of a rendered colour image (uint8 in, uint8
    out); ``field``: the noise, drawn beforehand (see :meth:`RenderSession.noise_fields`);
    ``gains`` (3,): the camera's per-channel gains (:func:`camera_gains`), None: 1."""
    if gains is not None:
        image = _apply_gains(image, gains)
    if spec.camera.color == "gray":
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if spec.camera.noise_std > 0:
        image = add_noise(image, spec.camera.noise_std, rng, field)
    return image


class RenderSession:
    """The scene of one scenario spec, rendered at any camera pose.

    Parameters
    ----------
    spec : ScenarioSpec
    base_dir : Path, optional
        Folder of the spec file (for a TUM trajectory named in it).
    allow_outside : bool
        Let the spec read files outside its folder.

    Attributes
    ----------
    camera : PinholeCamera
    stereo : StereoRig or None
    scene : Scene
        The synthesizer's scene (objects, lights).
    geom : TargetGeometry
    traj : trajectory with ``pose(t)``
        The scenario's own camera trajectory (dataset generation).
    desired : ndarray, shape (4, 4)
        The desired (reference) ``cam2world``.
    frames : int
        The scenario's frame count T (the occluders' schedule).

    Notes
    -----
    Use as a context manager (or call :meth:`close`): the renderer holds an EGL context.
    Planning (:meth:`plan`) needs no renderer and may run in another thread.
    """

    def __init__(self, spec, base_dir=None, allow_outside=False):
        self.spec = spec
        self.camera = camera_from_spec(spec)
        self.stereo = StereoRig(self.camera, spec.stereo.baseline_m) if spec.stereo else None
        self.scene, self.geom = build_world(spec)
        self.traj, self.desired, self.inputs, self.input_paths = trajectory_from_spec(
            spec, base_dir, allow_outside)
        self.controllers = make_controllers(spec, self.scene)
        self.dots = dot_meshes(self.scene)
        self.frames = spec.frames
        self._renderer = None

    @property
    def renderer(self):
        """The :class:`~vsreplay.synth.render.Renderer`, opened on first use."""
        if self._renderer is None:
            from vsreplay.synth.render import Renderer

            self._renderer = Renderer(self.scene, self.camera)
        return self._renderer

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def frame_time(self, k):
        """Time of frame ``k`` in the scenario, s."""
        return k / self.spec.fps

    def trajectory_pose(self, k):
        """The scenario trajectory's ``cam2world`` at frame ``k``, shape (4, 4)."""
        return self.traj.pose(np.array([self.frame_time(k)]))[0]

    def plan(self, k, cam2world, time_s=None, occluders=True, defer_truth=False):
        """The occluders' poses and the ground truth of frame ``k`` seen from ``cam2world``.

        Parameters
        ----------
        k : int
            Frame or servo step index.
        cam2world : ndarray, shape (4, 4), float64
        time_s : float, optional
            The frame's time, s (default ``k / fps``).
        occluders : bool
            Place the moving occluders (False: the reference view, none).
        defer_truth : bool
            Compute the truth when first asked for (``plan.truth``; the rendered servo
            asks after its loop) rather than now: a render needs the occluders' poses only.
            Whether the target is behind the camera is still checked now
            (:func:`~vsreplay.synth.truth.check_in_front`).

        Returns
        -------
        FramePlan

        Raises
        ------
        SpecError
            When the target is behind the camera.
        """
        time_s = self.frame_time(k) if time_s is None else float(time_s)
        s = min(k / (self.frames - 1), 1.0) if self.frames > 1 else 0.0
        poses = {}
        if occluders:
            for i, ctl in enumerate(self.controllers):
                poses[f"occluder{i}"] = ctl.pose(s, cam2world, self.geom.contour_obj)
        truth = partial(self._truth, k, time_s, cam2world, self.desired, poses)
        if not defer_truth:
            return FramePlan(k, time_s, cam2world, poses, truth())
        check_in_front(k, cam2world, self.geom, self.stereo)
        return FramePlan(k, time_s, cam2world, poses, make_truth=truth)

    def _truth(self, k, time_s, cam2world, desired, poses):
        """:func:`frame_truth` of frame ``k`` with the occluders at ``poses``."""
        occ = scene_occluders(self.scene, poses)
        return frame_truth(k, time_s, self.camera, cam2world, desired, self.geom, occ,
                           self.stereo, self.dots)

    def exposure_offsets(self):
        """Sub-frame times of the exposure relative to the frame's time, s, shape (S,)
        (one zero without motion blur)."""
        c = self.spec.camera
        if c.blur_samples == 1 or c.exposure_s == 0:
            return np.zeros(1)
        return (np.arange(c.blur_samples) / (c.blur_samples - 1) - 0.5) * c.exposure_s

    def render(self, plan, exposure_poses=None):
        """Colour image(s) of a plan: ``[left]`` or ``[left, right]``, uint8 (H, W, 3).

        Parameters
        ----------
        plan : FramePlan
        exposure_poses : ndarray, shape (S, 4, 4), optional
            ``cam2world`` at each of :meth:`exposure_offsets` (motion blur: the images are
            averaged over them); None: the plan's pose only.
        """
        poses = [plan.cam2world] if exposure_poses is None or len(exposure_poses) == 1 \
            else exposure_poses
        views = [np.eye(4)] if self.stereo is None else [np.eye(4), self.stereo.right2left]
        images = []
        for view in views:
            acc = None
            for P in poses:
                img = self.renderer.render(P @ view, plan.occluder_poses, depth=False).color
                acc = img.astype(np.float32) if acc is None else acc + img
            images.append(img if len(poses) == 1
                          else np.round(acc / len(poses)).astype(np.uint8))
        return images

    def finish(self, k, images, fields=None):
        """The camera's output of frame ``k``: gray conversion and sensor noise (the noise
        stream of frame ``k``), uint8; ``fields``: :meth:`noise_fields` of ``k``, drawn
        beforehand (e.g. in another thread while the frame renders)."""
        rng = child_rng(self.spec.seed, "noise", 0, k)
        fields = fields or [None] * len(images)
        gains = camera_gains(self.spec, k)
        return [finish_image(self.spec, im, rng, f, gains)
                for im, f in zip(images, fields, strict=True)]

    def noise_fields(self, k):
        """The sensor noise of frame ``k``'s image(s) (int16, one per camera), or None
        without noise: :meth:`finish` gives the same bytes with them as without."""
        c = self.spec.camera
        if c.noise_std <= 0:
            return None
        rng = child_rng(self.spec.seed, "noise", 0, k)
        shape = (c.height, c.width) if c.color == "gray" else (c.height, c.width, 3)
        return [noise_field(shape, c.noise_std, rng) for _ in range(1 if self.stereo is None
                                                                    else 2)]

    def reference_image(self):
        """The desired view without occluders, as the camera gives it (uint8)."""
        img = self.renderer.render(self.desired, {}, depth=False).color
        return finish_image(self.spec, img, child_rng(self.spec.seed, "noise", 1, 0))

    def target_mask(self, plan):
        """uint8 (H, W): 255 where the target (or a dot) is the visible surface."""
        ids = self.renderer.render_ids(plan.cam2world, plan.occluder_poses)
        target = [i + 1 for i, o in enumerate(self.scene.objects) if o.role in ("target", "dot")]
        return (np.isin(ids, target) * 255).astype(np.uint8)
