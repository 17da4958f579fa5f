"""Servo runs: a servo spec in, a run folder out.

A servo run folder::

    run.json        kind "servo", versions, the resolved spec, law, source, robot, the stop
                    reason and every metric as {value, unit}
    steps.parquet   one row per step: time, camera pose, screw, joint positions, features,
                    error, image positions, border and joint-limit margins, events; with a
                    measuring source also the true features (s_true*) and the source's
                    record (src_*: tracking error px, lost, occluded and in-view fractions,
                    render and track times ms)
    frames/         (rendered sources) the rendered steps as a dataset, format v1 with truth
    tracked_contours.npy / tracked_points.npy
                    (rendered sources) (K, N, 2) float64 px: the tracker's output per step
"""

from pathlib import Path

import numpy as np
import pandas as pd

import vsreplay
from vsreplay.errors import InputError
from vsreplay.fileio import folder_kind, read_document, read_parquet
from vsreplay.outputs import AtomicDir, json_text, replace_if
from vsreplay.servo import laws, measure, metrics, twin
from vsreplay.servo import spec as servo_spec
from vsreplay.servo.scene import scene_from_spec


def replay_run_dir(source):
    """The run folder of a ``replay:RUN_DIR`` source (relative to the working folder)."""
    path = source.split(":", 1)[1]
    if not path:
        raise InputError(f"source {source!r}: expected replay:RUN_DIR, a replay run folder")
    return Path(path)


def make_source(spec, scene, synth=None, synth_dir=None, base_dir=None):
    """The feature source a spec names; InputError if unknown.

    Parameters
    ----------
    spec : ServoSpec
    scene : ServoScene
    synth : ScenarioSpec, optional
        The synth scenario (needed by ``rendered``).
    synth_dir : Path, optional
        Its folder.
    base_dir : Path, optional
        The servo spec's folder (its ``trackers_file`` is relative to it).
    """
    if spec.source == "rendered" or spec.source.startswith("rendered:"):
        from vsreplay.servo.rendered import RenderedSource, parse_rendered

        return RenderedSource(scene, synth, parse_rendered(spec.source), spec.control.dt_s,
                              synth_dir,
                              trackers_file=servo_spec.trackers_file(spec, base_dir))
    if spec.source == "truth":
        return twin.TruthSource(scene)
    if spec.source.startswith("replay:"):
        from vsreplay.servo.errormodel import ReplayErrorSource, fit_error_model

        model = fit_error_model(replay_run_dir(spec.source))
        rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(2,)))
        return ReplayErrorSource(scene, model, rng, measure.truth(scene, scene.desired_cam2world),
                                 name=spec.source)
    if spec.source.startswith("noise:"):
        model = measure.noise_model(spec.source.split(":", 1)[1], spec.noise.sigma_px,
                                    spec.noise.dropout)
        rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(1,)))
        return twin.NoisySource(scene, model, rng, measure.truth(scene, scene.desired_cam2world))
    raise InputError(f"source {spec.source!r}: no such feature source; known: truth, "
                     f"noise:NAME with NAME one of {', '.join(measure.NOISE_MODELS)}, "
                     f"rendered[:TRACKER], replay:RUN_DIR")


def config_from_spec(spec):
    """The loop's :class:`~vsreplay.servo.twin.ServoConfig` of a servo spec: its
    ``control`` table field by field (the conversions: the angular speeds in rad/s).
    """
    fields = spec.control.model_dump()
    deg_s = fields.pop("max_angular_speed_deg_s")
    fields["max_angular_speed_rad_s"] = None if deg_s is None else float(np.deg2rad(deg_s))
    fields["stall_speed_rad_s"] = float(np.deg2rad(fields.pop("stall_speed_deg_s")))
    if fields["adaptive_gain"] is not None:
        fields["adaptive_gain"] = tuple(fields["adaptive_gain"])
    return twin.ServoConfig(**fields)


def make_robot(spec):
    """None for the free camera, else the Robot the spec names, placed as it says."""
    if spec.robot == "free":
        return None
    from vsreplay.servo.robots import load_robot

    base = None if spec.base is None else servo_spec.pose_matrix(spec.base)
    hand_eye = None if spec.hand_eye is None else servo_spec.pose_matrix(spec.hand_eye)
    return load_robot(spec.robot, base2world=base, cam2flange=hand_eye)


def prepare(spec, base_dir):
    """Everything a run needs: ``(scene, law, source, config, initial state, robot,
    initial cam2world)``; InputError/SpecError on anything that does not fit."""
    synth, synth_path = servo_spec.synth_scenario(spec, base_dir)
    ends = None
    if spec.initial is None or spec.desired is None:
        ends = servo_spec.trajectory_ends(synth)
    initial = servo_spec.pose_matrix(spec.initial) if spec.initial else ends[0]
    desired = servo_spec.pose_matrix(spec.desired) if spec.desired else ends[1]
    scene = scene_from_spec(synth, desired)
    law = laws.get_law(spec.law)
    laws.check_fits(law, scene)
    source = make_source(spec, scene, synth, None if synth_path is None else
                         Path(synth_path).parent, base_dir)
    robot = make_robot(spec)
    state = initial
    if robot is not None:
        state = robot.inverse_kinematics(initial)
        if np.any(robot.limit_margin(state) < 0):
            raise InputError(f"initial pose: outside the joint limits of robot "
                             f"'{robot.name}'")
    return scene, law, source, config_from_spec(spec), state, robot, initial


def run_loop(scene, law, source, cfg, state, robot, frames_dir=None, name="", progress=None):
    """The loop, with a rendered source's session open (and its frames written to a
    dataset at ``frames_dir`` when given)."""
    from vsreplay.servo.rendered import FramesDataset, RenderedSource

    def loop():
        return twin.run_servo(scene, law, source, cfg, state, robot, progress=progress)

    if not isinstance(source, RenderedSource):
        return loop()
    with source:
        if frames_dir is None:
            return loop()
        with FramesDataset(frames_dir, source, cfg.max_steps + 1, name) as frames:
            result = loop()
            frames.finish(1.0 / cfg.dt_s)
        return result


def run_spec(spec, base_dir=".", frames_dir=None, progress=None):
    """Run a servo spec; returns ``(result, summary, info)``.

    Parameters
    ----------
    spec : ServoSpec
    base_dir : path
        Folder of the spec file.
    frames_dir : Path, optional
        Where a ``rendered`` source writes its frames as a dataset (None: not written).
    progress : callable, optional
        Called with 1 after each step.
    """
    scene, law, source, cfg, state, robot, initial = prepare(spec, Path(base_dir))
    result = run_loop(scene, law, source, cfg, state, robot, frames_dir, spec.name, progress)
    summary = metrics.servo_summary(result, scene.desired_cam2world)
    info = {"law": {"name": law.name, "description": law.description,
                    "reference": law.reference, "units": law.units,
                    "features": law.names_for(len(result.s_star)),
                    "interaction": cfg.interaction or law.default_interaction},
            "source": source.name, "pnp": measure.PNP_SOLVERS["coplanar" if
                                                              scene.points_coplanar else "general"],
            "robot": "free camera" if robot is None else robot.name,
            "camera": {"K": scene.camera.K.tolist(), "width": scene.camera.width,
                       "height": scene.camera.height,
                       "stereo_baseline_m": None if scene.stereo is None
                       else scene.stereo.baseline},
            "initial_cam2world": initial.tolist(),
            "desired_cam2world": scene.desired_cam2world.tolist(),
            "frames": "frames" if frames_dir is not None and source.name.startswith(
                "rendered") else None,
            "error_model": source.model.to_json()
            if hasattr(getattr(source, "model", None), "to_json") else None,
            "joint_names": None if robot is None else list(robot.joint_names),
            "joint_limits": None if robot is None else {
                "q_min": robot.q_min.tolist(), "q_max": robot.q_max.tolist(),
                "dq_max": robot.dq_max.tolist()}}
    return result, summary, info


def steps_table(result):
    """One row a step (see the module docstring)."""
    r = result
    cols = {"step": np.arange(len(r.t_s)), "t_s": r.t_s}
    for i in range(3):
        for j in range(4):
            cols[f"cam2world_{i}{j}"] = r.cam2world[:, i, j]
    for i, n in enumerate(("vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s")):
        cols[n] = r.screw[:, i]
    if r.q is not None:
        for i in range(r.q.shape[1]):
            cols[f"q{i}"] = r.q[:, i]
    for i in range(r.s.shape[1]):
        cols[f"s{i}"] = r.s[:, i]
        cols[f"e{i}"] = r.error[:, i]
    if r.s_true is not None:
        for i in range(r.s_true.shape[1]):
            cols[f"s_true{i}"] = r.s_true[:, i]
    for k, v in sorted((r.source_info or {}).items()):
        cols[f"src_{k}"] = v
    cols["error_norm"] = r.error_norm
    for i in range(r.image_px.shape[1]):
        cols[f"p{i}_u"] = r.image_px[:, i, 0]
        cols[f"p{i}_v"] = r.image_px[:, i, 1]
    cols["centroid_u"], cols["centroid_v"] = r.centroid_px[:, 0], r.centroid_px[:, 1]
    cols["border_margin_px"] = r.border_margin_px
    cols["joint_margin"] = r.joint_margin
    cols["manipulability"] = r.manipulability
    cols["event"] = r.events
    return pd.DataFrame(cols)


def _run_document(spec, result, summary, info):
    return {"kind": "servo", "servo_metric_version": metrics.SERVO_METRIC_VERSION,
           "vsreplay_version": vsreplay.__version__, "name": spec.name,
           "spec": spec.resolved(), **info, "stop_reason": result.stop_reason,
           "s_star": result.s_star.tolist(),
           "summary": {k: {"value": v, "unit": metrics.UNITS.get(k, "")}
                       for k, v in summary.items()}}


def _servo_dir(out_dir, replace, inputs):
    return AtomicDir(out_dir, inputs=inputs, replace=replace_if(replace, is_servo_run,
                                                                "servo run folder"),
                     what="servo run folder",
                     exists_hint="use --force to replace it, or another --out")


def _write_into(folder, spec, result, summary, info):
    run = _run_document(spec, result, summary, info)
    steps_table(result).to_parquet(folder / "steps.parquet", index=False)
    for name, array in sorted((result.source_arrays or {}).items()):
        np.save(folder / f"{name}.npy", np.ascontiguousarray(array), allow_pickle=False)
    (folder / "run.json").write_text(json_text(run))
    return run


def write_servo_run(out_dir, spec, result, summary, info, *, replace=False, inputs=()):
    """Write a servo run folder atomically; returns the run.json content."""
    with _servo_dir(out_dir, replace, inputs) as out:
        run = _write_into(out.tmp, spec, result, summary, info)
        out.commit()
    return run


def run_to_folder(spec, base_dir, out_dir, *, replace=False, inputs=(), progress=None,
                  before_commit=None):
    """Run a servo spec and write its run folder (with the rendered frames as a dataset in
    ``frames/`` for a ``rendered`` source), atomically: nothing is left looking complete
    if the run fails. ``before_commit(folder)`` is called with the complete partial folder
    before it is moved into place (e.g. to add a recording).

    Returns
    -------
    result : ServoResult
    summary : dict
    run : dict
        The run.json content.
    """
    with _servo_dir(out_dir, replace, inputs) as out:
        result, summary, info = run_spec(spec, base_dir, frames_dir=out.tmp / "frames",
                                         progress=progress)
        run = _write_into(out.tmp, spec, result, summary, info)
        if before_commit is not None:
            before_commit(out.tmp)
        out.commit()
    return result, summary, run


def is_servo_run(path):
    """Whether ``path`` is a servo run folder (run.json of kind "servo", steps.parquet)."""
    return folder_kind(path) == "servo run"


def read_servo_run(path):
    """``(run dict, steps DataFrame)`` of a servo run folder; InputError if it is not one."""
    path = Path(path)
    if not is_servo_run(path):
        raise InputError(f"{path}: not a vsreplay servo run folder (run.json of kind 'servo', "
                         f"steps.parquet)")
    run = read_document(path / "run.json", "run.json")
    return run, read_parquet(path / "steps.parquet", "the per-step table")
