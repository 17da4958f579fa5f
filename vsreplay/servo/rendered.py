"""The feature source ``rendered[:TRACKER]``: the servo loop closed through the renderer and
a tracker.

Each step renders the view from the twin's current camera pose with the synthesizer's
scene (:class:`~vsreplay.synth.session.RenderSession`: clutter, shadows, occluders, sensor
noise, motion blur from the camera's screw), and measures it:

- a **planar contour target** (book, leaf, card): the tracker (``seed`` by default, or any
  tracker of :mod:`vsreplay.replay.registry`: built in, a plug-in, a TraX process) is
  initialised on the first view with the true contour and tracks
  the following views; the features come from its output: the contour (moments) and the
  homography desired -> current, ``G = H_track G_0`` with ``H_track`` the tracker's
  (first view -> current) and ``G_0`` the true homography desired -> first view (the
  tracker starts from the true contour, so its start is exact);
- a **point target** (dots): the dot tracker of :mod:`vsreplay.replay.dots` finds each
  dot's centroid near its last position (both images of a stereo rig); the pose comes
  from PnP and the 3-D points from the pose or by stereo triangulation
  (:func:`vsreplay.servo.measure.estimate`).

A tracker that reports "lost" (or raises, or finds fewer dots than PnP needs) gives a
Measurement without features: the twin stops with "lost", or holds still when asked to.
Every step's true frame truth is kept beside the measurement: the tracking error in px (the
scorer's alignment error: mean distance of the visible tracked samples to their true
positions), the occluded and in-view fractions. A step needs only the occluders' poses to
render and nothing of the truth to track (but the first, where the tracker starts from the
true contour): the truth, and the records made from it, are computed after the loop (the
plan's truth deferred, :meth:`~vsreplay.synth.session.RenderSession.plan`). The rendered
frames and their truth go to a dataset (format v1) written by the caller.
"""

import time
from functools import partial

import numpy as np

from vsreplay.errors import InputError, SpecError
from vsreplay.geometry import se3
from vsreplay.geometry.homography import normalize
from vsreplay.replay import registry
from vsreplay.replay.deadline import TrackerTimeout, deadline
from vsreplay.servo import measure
from vsreplay.servo.scene import contour_step

#: Columns of the per-step source record (``src_*`` in steps.parquet) and their units.
INFO_UNITS = {"tracking_error_px": "px", "tracker_lost": "bool", "occluded_fraction": "1",
              "inview_fraction": "1", "render_ms": "ms", "track_ms": "ms", "step_ms": "ms"}


def parse_rendered(source):
    """The tracker name of a ``rendered:TRACKER`` source string; None for a bare
    ``rendered`` (the default tracker of the target: :data:`registry.DEFAULT_FOR`)."""
    if ":" not in source:
        return None
    name = source.split(":", 1)[1]
    if not name:
        raise InputError(f"source {source!r}: expected rendered or rendered:TRACKER")
    return name


def tracker_entry(name, scene, trackers_file=None):
    """The registry entry of ``name`` (None: the target's default tracker); InputError when
    it does not exist or cannot follow the scene's target (a contour tracker on dots, the
    dot tracker on an outline)."""
    kind = "points" if scene.has_points and not scene.planar else "contour"
    entry = registry.resolve(name or registry.DEFAULT_FOR[kind], trackers_file,
                             where=f"source rendered:{name or ''}".rstrip(":"))
    follows_points = entry.capabilities.output == "points"
    if kind == "points" and not follows_points:
        raise InputError(f"source rendered:{name}: the target '{scene.kind}' is a set of "
                         f"dots, which a contour tracker cannot follow; use rendered:dots "
                         f"(or a tracker of output 'points')")
    if kind == "contour" and follows_points:
        raise InputError(f"source rendered:{name}: the target '{scene.kind}' has no dots; "
                         f"give a contour tracker ({', '.join(_contour_trackers())})")
    return entry


def _contour_trackers():
    return [n for n, e in registry.BUILTINS.items() if e.capabilities.output != "points"]


def _truth_value(plan, name):
    """Column ``name`` of a plan's truth row (a record evaluated after the loop: the truth
    of a step is computed off its critical path)."""
    return plan.truth.row[name]


def _tracking_error(contour, plan, symmetric=False):
    """The scorer's alignment error of a tracked contour (px, see
    :func:`vsreplay.replay.runner.visible_error`) against the truth of ``plan``; NaN, not a
    failure, when fewer than 2 samples are visible: with nothing to see there is no error
    to state. ``symmetric``: a disc, whose images do not say which point of its rim is
    which (the distance to the true curve, as the scorer measures it)."""
    from vsreplay.replay.runner import visible_error

    truth = plan.truth
    if np.count_nonzero(truth.contour_flags == 0) < 2:
        return float("nan")
    return visible_error(contour, truth.contour_uv, truth.contour_flags, symmetric)


class RenderedSource:
    """Measurements from rendered views through a tracker (see the module docstring).

    Parameters
    ----------
    scene : ServoScene
    synth_spec : ScenarioSpec
        The scenario whose scene is rendered (target, clutter, lights, occluders, camera).
    tracker : str or None
        A tracker's name (:mod:`vsreplay.replay.registry`); None: the target's default
        (``seed``, ``dots`` for point targets).
    dt_s : float
        Control period: the frame interval of the rendered sequence, s.
    base_dir : Path, optional
        Folder of the synth spec.
    sink : callable, optional
        ``sink(plan, images)`` receives every rendered step (the run's dataset writer).
    trackers_file : path, optional
        Where ``trax:`` trackers are defined.
    """

    def __init__(self, scene, synth_spec, tracker, dt_s, base_dir=None, sink=None,
                 trackers_file=None):
        self.entry = tracker_entry(tracker, scene, trackers_file)
        self.scene, self.spec = scene, synth_spec
        self.name = f"rendered:{self.entry.spec}"
        self._session = None
        self.dt_s, self.base_dir, self.sink = dt_s, base_dir, sink
        self.drain = None  # called before each render: wait for the sink's writes
        self.session = None
        self.last_info = {}
        self._tracker = None
        self._G0 = None
        self._contours = []  # per step: the tracked contour at full resolution, or None
        self._t_prev = None
        self._noise = None  # (step, future of its noise fields): drawn while a step renders

    # ------------------------------------------------------------------ lifecycle
    def open(self):
        """Build the scene and the renderer (once)."""
        from vsreplay.synth.session import RenderSession

        if self.session is None:
            self.session = RenderSession(self.spec, self.base_dir)
            self.session.desired = np.array(self.scene.desired_cam2world)
            self._session = self.entry.session(1.0 / self.dt_s, self.session.camera)
        return self.session

    def close(self):
        if self._session is not None:
            self._session.close()  # a tracker process ends with the run
            self._session = None
        if hasattr(self, "_pool"):
            if self._noise is not None:
                self._noise[1].cancel()
            self._pool.shutdown(wait=True)
            del self._pool
            self._noise = None
        if self.session is not None:
            self.session.close()
            self.session = None

    def _fields(self, k):
        """The noise of step ``k``: drawn beforehand (see :meth:`_prefetch`) when it was
        asked for, else now."""
        if self._noise is not None:
            kk, fut = self._noise
            self._noise = None
            if kk == k:
                return fut.result()
        return self.session.noise_fields(k)

    def _prefetch(self, k):
        """Start drawing the noise of step ``k`` in a thread, while this step is tracked
        and the law computes (one core is idle then; during the render llvmpipe uses
        both)."""
        from concurrent.futures import ThreadPoolExecutor

        if not hasattr(self, "_pool"):
            self._pool = ThreadPoolExecutor(1, "vsreplay-servo-noise")
        self._noise = (k, self._pool.submit(self.session.noise_fields, k))

    def _symmetric(self):
        """Whether the target looks the same turned about its centre (a disc)."""
        return self.session.geom.symmetry == "rotation"

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ one step
    def _exposure(self, cam2world, screw):
        offsets = self.session.exposure_offsets()
        if len(offsets) == 1:
            return None
        return np.stack([cam2world @ se3.exp(screw * tau) for tau in offsets])

    def measure(self, true, step):
        """The Measurement of the rendered view at ``step.cam2world`` (see the module
        docstring); ``true`` (the exact one) is not used but for the record."""
        session = self.open()
        now = time.perf_counter()  # the wall time of the whole previous step
        step_ms = np.nan if self._t_prev is None else (now - self._t_prev) * 1e3
        self._t_prev = now
        fps = 1.0 / self.dt_s
        try:
            # the truth is not needed to render or to track (but at the tracker's start):
            # computed after the loop, for the records and the frames' truth table
            plan = session.plan(step.k, step.cam2world, time_s=step.k / fps,
                                defer_truth=step.k > 0)
        except SpecError:  # the target is behind the camera: nothing to see
            self.last_info = {"tracking_error_px": np.inf, "tracker_lost": True,
                              "occluded_fraction": np.nan, "inview_fraction": 0.0,
                              "render_ms": 0.0, "track_ms": 0.0, "step_ms": step_ms}
            self._contours.append(None)
            return measure.Measurement()
        if self.drain is not None:
            self.drain()  # the last step's frame written: the render gets both cores
        t0 = time.perf_counter()
        fields = self._fields(step.k)
        images = session.finish(step.k, session.render(plan, self._exposure(step.cam2world,
                                                                            step.screw)), fields)
        t1 = time.perf_counter()
        self._prefetch(step.k + 1)
        if self.sink is not None:
            self.sink(plan, images)
        meas = self._track(step.k, plan, images)
        t2 = time.perf_counter()
        self._contours.append(self._last_contour)
        self.last_info.update({"occluded_fraction": partial(_truth_value, plan,
                                                            "occluded_fraction"),
                               "inview_fraction": partial(_truth_value, plan, "inview_fraction"),
                               "render_ms": (t1 - t0) * 1e3, "track_ms": (t2 - t1) * 1e3,
                               "step_ms": step_ms})
        return meas

    def arrays(self):
        """Per-step arrays for the run folder: ``tracked_contours`` (K, N, 2) float64 px,
        the tracker's contour at every step (NaN where it had none), for a contour
        target; ``tracked_points`` (K, P, 2) px, the dot centroids, for a point target."""
        rows = [c for c in self._contours if c is not None]
        if not rows:
            return {}
        blank = np.full_like(rows[0], np.nan)
        name = "tracked_contours" if self.scene.planar else "tracked_points"
        return {name: np.stack([blank if c is None else c for c in self._contours])}

    def _track(self, k, plan, images):
        self._last_contour = None
        if self.scene.planar:
            return self._track_contour(k, plan, images[0])
        return self._track_dots(k, plan, images)

    def _track_contour(self, k, plan, image):
        from vsreplay.replay.api import LOST

        timeout = self.entry.timeout_s
        if k == 0 or self._tracker is None:
            truth = plan.truth
            self._G0 = np.array([[truth.row[f"H_{i}{j}"] for j in range(3)] for i in range(3)])
            try:
                self._tracker = self._session.new()
                with deadline(timeout, "init"):
                    self._tracker.init(image, truth.contour_uv)
            except (Exception, TrackerTimeout):  # a tracker that cannot start is lost
                self._tracker = None
                return self._lost(np.inf)
            contour, H = truth.contour_uv, np.eye(3)
            self._n_samples = len(contour)
        else:
            try:
                with deadline(timeout, "track"):
                    out = self._tracker.track(image)
            except (Exception, TrackerTimeout):  # a tracker that raises is lost, never a
                return self._lost(np.inf)  # crash of the run
            contour = out.contour_px
            if np.shape(contour) != (self._n_samples, 2) or not np.all(np.isfinite(contour)):
                contour = None  # a contour of another shape, or NaN: nothing measured
            if out.status == LOST or contour is None:
                seen = None if contour is None else np.array(contour)
                return self._lost(partial(_tracking_error, seen, plan, self._symmetric()))
            H = out.homography
        self._last_contour = np.array(contour, dtype=np.float64)
        # the error against the truth is a record, not a measurement: evaluated after the
        # loop (see run_servo), off the step's critical path
        self.last_info = {"tracking_error_px": partial(
            _tracking_error, self._last_contour, plan, self._symmetric()),
            "tracker_lost": False}
        step = contour_step(len(contour))
        G = None
        if H is not None and np.all(np.isfinite(H)):
            G = normalize(H @ self._G0)
        return measure.Measurement(contour_px=np.ascontiguousarray(contour[::step]), G=G)

    def _lost(self, err):
        self.last_info = {"tracking_error_px": err, "tracker_lost": True}
        return measure.Measurement()

    def _track_dots(self, k, plan, images):
        n = len(self.scene.points_obj)
        if k == 0 or self._tracker is None:
            row = plan.truth.row
            truth_px = np.array([[row[f"point{i}_u"], row[f"point{i}_v"]] for i in range(n)])
            right = None
            if self.scene.stereo is not None:
                right = np.array([[row[f"point{i}_u_r"], row[f"point{i}_v_r"]]
                                  for i in range(n)])
            self._tracker = self._session.new()
            self._tracker.init(truth_px, right)
            self._pose = None
        left, right = self._tracker.track(images)
        self._last_contour = np.array(left, dtype=np.float64)
        lost = int(np.all(np.isfinite(left), axis=1).sum()) < 4
        # a record, evaluated after the loop (the truth is computed off the critical path)
        self.last_info = {"tracking_error_px": partial(_dot_error, self._last_contour, plan),
                          "tracker_lost": lost}
        if lost:
            return measure.Measurement()
        image = measure.Measurement(points_px=left, points_right_px=right)
        meas = measure.estimate(self.scene, image, None, self._pose)
        self._pose = meas.obj2cam if meas.obj2cam is not None else self._pose
        return meas


def _dot_error(left, plan):
    """Mean distance (px) of the found dots ``left`` (N, 2) px (NaN rows: not found) to
    their true positions in the plan's truth; inf when none was found."""
    row = plan.truth.row
    truth_px = np.array([[row[f"point{i}_u"], row[f"point{i}_v"]] for i in range(len(left))])
    return float(np.nanmean(np.linalg.norm(left - truth_px, axis=1))) \
        if np.isfinite(left).any() else np.inf


class FramesDataset:
    """The rendered steps of a servo run written as a dataset (format v1, with truth).

    Parameters
    ----------
    out_dir : Path
        The dataset folder to create (inside the servo run's partial folder).
    source : RenderedSource
        Its session renders the frames; this object becomes its sink.
    max_frames : int
        The most steps the run may take (the step cap + 1): the writer's capacity.
    run_name : str
        The servo run's name, for the manifest.

    Notes
    -----
    A context manager: PNG encoding runs in a thread beside the loop; the steps' truth
    (deferred by the source) is computed and kept by :meth:`finish`; leaving without
    :meth:`finish` deletes the partial dataset.
    """

    PENDING = 3

    def __init__(self, out_dir, source, max_frames, run_name):
        self.out_dir, self.source, self.max_frames = out_dir, source, max_frames
        self.run_name = run_name
        self._pending, self._first_row = [], None
        self._plans = {}  # step -> its FramePlan (written; its truth is kept at the end)

    def __enter__(self):
        from concurrent.futures import ThreadPoolExecutor

        from vsreplay.dataset.writer import DatasetWriter

        session = self.source.open()
        spec = session.spec
        # deflate level 0: a rendered frame with sensor noise barely compresses (a
        # seventh smaller at level 1) and level 1 costs several times level 0's encoding:
        # stored, the encoding hides behind the tracker's step
        self.writer = DatasetWriter(self.out_dir, self.max_frames, len(session.geom.contour_obj),
                                    stereo=session.stereo is not None, png_compression=0,
                                    png_strategy=spec.output.png_strategy)
        self.writer.__enter__()
        self.reference = session.plan(0, session.desired, occluders=False)
        self.writer.write_image("reference.png", session.reference_image())
        self.writer.write_array("contours/samples_obj.npy", session.geom.contour_obj)
        self.writer.write_array("contours/reference_uv.npy", self.reference.truth.contour_uv)
        self._pool = ThreadPoolExecutor(1, "vsreplay-servo-write")
        self.source.sink, self.source.drain = self.add, self.drain
        return self

    def add(self, plan, images):
        """Queue one rendered step for writing (blocks while too many are pending)."""
        if self._first_row is None:
            self._first_row = plan.truth.row
        # the images now, the truth (deferred by the source) at the end, off the loop: a
        # thread computing it would hold the GIL while the loop's thread tracks
        self._plans[plan.index] = plan
        self._pending.append(self._pool.submit(self.writer.write_frame, plan.index, images,
                                               None))
        while len(self._pending) > self.PENDING:
            self._pending.pop(0).result()

    def drain(self):
        """Wait for the frames queued so far: the PNG encoding runs while a step is tracked
        and controlled (one core free), not while the next one renders."""
        for f in self._pending:
            f.result()
        self._pending = []

    def finish(self, fps):
        """Write the truth table and the manifest of the steps rendered (those before the
        first step that could not be rendered: a target behind the camera).

        Returns
        -------
        Path
            The dataset folder.
        """
        from vsreplay.synth.generate import dataset_manifest

        n_frames = next(i for i in range(len(self._plans) + 1) if i not in self._plans)
        if n_frames == 0:
            raise InputError("servo run: not one step could be rendered (the target is "
                             "behind the camera at the initial pose)")
        for f in self._pending:
            f.result()
        self._pending = []
        for index, plan in sorted(self._plans.items()):
            self.writer.write_truth(index, plan.truth)
        manifest = dataset_manifest(self.source.session, self.reference.truth, self._first_row,
                                    n_frames, fps)
        manifest["servo"] = {"run": self.run_name, "note": "frames rendered at the camera "
                             "poses of a servo run (one per step); the scenario's trajectory "
                             "in 'spec' was not used: truth.parquet has the poses"}
        return self.writer.finish(manifest, n_frames=n_frames)

    def __exit__(self, *exc):
        self._pool.shutdown(wait=True)
        self.source.sink = self.source.drain = None
        return self.writer.__exit__(*exc)
