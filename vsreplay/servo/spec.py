"""Servo scenarios: frozen, validated TOML (``datasets/servo/*.toml``), like the synth specs.

A servo scenario names a synth scenario for the target, the camera and the stereo rig
(``scenario``, with optional ``--set`` overrides in ``scenario_set``), and says the law, the
feature source, the robot and its placement, the initial and desired camera poses (in the
target's frame; default: the synth scenario's trajectory ends) and the loop's parameters.
"""

import os
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, ValidationError

from vsreplay.errors import SpecError
from vsreplay.servo.catalogue import servo_catalogue_dir
from vsreplay.synth.spec import Pose, _format_error, _Model, apply_overrides, parse_override
from vsreplay.synth.spec import read_spec_data as _read_toml

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]


class Control(_Model):
    """The loop's parameters (see :class:`vsreplay.servo.twin.ServoConfig`)."""

    gain: Annotated[float, Field(gt=0.0, le=100.0, allow_inf_nan=False)] = 0.5
    interaction: Literal["current", "desired", "mean"] | None = None
    adaptive_gain: tuple[Positive, Positive, Positive] | None = None
    dt_s: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] = 0.04
    max_steps: Annotated[int, Field(ge=1, le=1_000_000)] = 2000
    tolerance: Positive = 1e-4
    converge_steps: Annotated[int, Field(ge=1, le=10_000)] = 5
    diverge_factor: Annotated[float, Field(gt=1.0, allow_inf_nan=False)] = 1e3
    max_linear_speed_m_s: Positive | None = None
    max_angular_speed_deg_s: Positive | None = None
    joint_limits: Literal["stop", "clamp"] = "stop"
    min_manipulability: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 1e-9
    damping: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 1e-3
    stop_out_of_view: bool = True
    on_lost: Literal["stop", "hold"] = "stop"
    stall_time_s: Positive | None = None
    stall_decrease: Annotated[float, Field(gt=0.0, lt=1.0, allow_inf_nan=False)] = 0.01
    stall_speed_m_s: Positive = 1e-3
    stall_speed_deg_s: Positive = 0.1


class Noise(_Model):
    """Parameters of the noise models (``source = "noise:NAME"``)."""

    sigma_px: Annotated[float, Field(ge=0.0, le=100.0, allow_inf_nan=False)] = 1.0
    dropout: Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)] = 0.0


class ServoSpec(_Model):
    """One servo task."""

    name: str
    description: str = ""
    scenario: str
    scenario_set: tuple[str, ...] = ()
    law: str
    source: str = "truth"
    noise: Noise = Noise()
    robot: str = "free"
    base: Pose | None = None
    hand_eye: Pose | None = None
    initial: Pose | None = None
    desired: Pose | None = None
    control: Control = Control()
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    trackers_file: str | None = None

    def resolved(self):
        """Every field, defaults filled in, as JSON-ready data (``trackers_file`` only where
        it is given)."""
        data = self.model_dump(mode="json")
        if data["trackers_file"] is None:
            del data["trackers_file"]
        return data


def parse_servo_spec(data, source="<servo spec>"):
    """Validate a servo spec given as a dict; SpecError naming ``source`` and the field."""
    try:
        return ServoSpec.model_validate(data)
    except ValidationError as err:
        raise SpecError(_format_error(err, source)) from None




def load_servo_spec(name_or_path, overrides=(), law=None, fields=()):
    """A servo spec from a servo catalogue name, a servo TOML file, or a synth scenario
    (name or file) with ``law`` given; ``overrides`` are ``--set KEY=VALUE`` texts,
    ``fields`` typed ``(key path, value)`` pairs (the command line's flags), applied after.

    Returns
    -------
    spec : ServoSpec
    base_dir : Path
        The folder the spec's relative paths are read from.
    """
    p = Path(name_or_path)
    servo_file = servo_catalogue_dir() / f"{name_or_path}.toml"
    if p.suffix == ".toml" or os.sep in str(name_or_path):
        data = _read_toml(p)
        if "law" not in data and "target" in data:  # a synth scenario file
            data = {"name": data.get("name", p.stem), "scenario": str(p.resolve())}
        base, source = p.resolve().parent, str(p)
    elif servo_file.is_file():
        data, base, source = _read_toml(servo_file), servo_file.parent, str(servo_file)
    else:
        data, base, source = {"name": str(name_or_path), "scenario": str(name_or_path)}, \
            Path.cwd(), f"scenario '{name_or_path}'"
    if law is not None:
        if "law" not in data:  # a synth scenario: the run is named after both
            data = dict(data, name=f"{data['name']}-{law}")
        data = dict(data, law=law)
    elif "law" not in data:
        raise SpecError(f"{source}: no law; give --law NAME (see 'vsreplay servo list')")
    data = apply_overrides(data, [parse_override(o) for o in overrides])
    data = apply_overrides(data, [(list(path), value) for path, value in fields])
    return parse_servo_spec(data, source), base


def synth_scenario(spec, base_dir):
    """The synth ScenarioSpec and its file of a servo spec's ``scenario``."""
    from vsreplay.synth.scenarios import load_scenario

    name = spec.scenario
    p = Path(name)
    if (p.suffix == ".toml" or os.sep in name) and not p.is_absolute():
        name = str(Path(base_dir) / p)
    return load_scenario(name, list(spec.scenario_set))


def trackers_file(spec, base_dir):
    """The trackers file of a spec (``trax:`` trackers of a rendered source), relative to
    the spec's folder ``base_dir``; None when the spec names none."""
    if spec.trackers_file is None:
        return None
    p = Path(spec.trackers_file)
    return p if p.is_absolute() or base_dir is None else Path(base_dir) / p


def pose_matrix(pose):
    """The 4x4 ``A2B`` of a spec Pose (``t_m``, ``thetau_deg`` or ``look_at_m``)."""
    from vsreplay.synth.session import pose_from_spec

    return pose_from_spec(pose)


def trajectory_ends(synth_spec):
    """Initial and desired ``cam2world`` of a synth scenario's trajectory (geodesic or
    keyframes); SpecError for other kinds."""
    from vsreplay.synth.session import trajectory_from_spec

    tr = synth_spec.trajectory
    if tr.kind not in ("geodesic", "keyframes"):
        raise SpecError(f"scenario '{synth_spec.name}': its trajectory is '{tr.kind}'; give "
                        f"[initial] and [desired] poses in the servo spec")
    traj, desired, _, _ = trajectory_from_spec(synth_spec)
    return np.asarray(traj.pose(np.array([0.0]))[0]), np.asarray(desired)
