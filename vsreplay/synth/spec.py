"""Scenario specs: frozen, validated data read from TOML (``datasets/*.toml``).

A spec says everything a dataset is made from: camera, target, clutter,
lights and shadow casters, occluders, trajectory, frame count, fps and the
master seed. Validation rejects unknown keys, wrong types and out-of-range
values with a :class:`~vsreplay.errors.SpecError` naming the file and the
field. Units are in the field names (``_m``, ``_deg``, ``_hz``, ``_px``).

Scripted times (keyframes, occluder paths, coverage profiles) are fractions
``s`` of the sequence in ``[0, 1]`` so that a scenario keeps its shape at any
``--frames``; random motion and shake are in Hz at the dataset's fps.
"""

import copy
import itertools
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vsreplay import limits
from vsreplay.errors import SpecError
from vsreplay.fileio import nesting_depth, read_bounded

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
Color = tuple[Fraction, Fraction, Fraction]
Positive = Annotated[float, Field(gt=0.0)]


def _annotation_allows_bool(annotation):
    if annotation is bool:
        return True
    return any(_annotation_allows_bool(a) for a in getattr(annotation, "__args__", ()))


def _check_scalars(value, allows_bool):
    """Reject booleans where a number is expected and floats beyond
    :data:`vsreplay.limits.MAX_ABS_VALUE` (nested lists and tuples included)."""
    if isinstance(value, bool):
        if not allows_bool:
            raise ValueError(f"expected a number, found the boolean {str(value).lower()}")
    elif isinstance(value, float):  # integers are bounded by their fields' own limits
        if abs(value) > limits.MAX_ABS_VALUE and value == value:
            raise ValueError(f"expected a magnitude at most {limits.MAX_ABS_VALUE:g}, found "
                             f"{value!r}")
    elif isinstance(value, list | tuple):
        for v in value:
            _check_scalars(v, allows_bool)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _scalars(cls, data):
        if isinstance(data, dict):
            for name, value in data.items():
                field = cls.model_fields.get(name)
                if field is None:
                    continue  # an unknown key: reported as such
                try:
                    _check_scalars(value, _annotation_allows_bool(field.annotation))
                except ValueError as e:
                    raise ValueError(f"{name}: {e}") from None
        return data


class Pose(_Model):
    """A camera pose in the object frame: origin ``t_m`` (m) and either its rotation θu
    (deg, ``cam2obj``) or a point ``look_at_m`` on its optical axis and a ``roll_deg``
    about that axis (0: the camera's ``y`` as close to the object's ``+y`` as can be)."""

    t_m: Vec3
    thetau_deg: Vec3 | None = None
    look_at_m: Vec3 | None = None
    roll_deg: float = 0.0

    @model_validator(mode="after")
    def _one_rotation(self):
        if self.thetau_deg is not None and self.look_at_m is not None:
            raise ValueError("give either thetau_deg or look_at_m, not both")
        if self.look_at_m is not None and sum(
                (a - b) ** 2 for a, b in zip(self.look_at_m, self.t_m, strict=True)) < 1e-12:
            raise ValueError("look_at_m must differ from t_m")
        if self.look_at_m is None and self.roll_deg != 0.0:
            raise ValueError("roll_deg applies with look_at_m only")
        return self


class Camera(_Model):
    """Pinhole intrinsics and sensor effects. ``cx``/``cy`` default to the image centre.
    ``gains``: keyframes ``[s, r, g, b]`` (``s`` in [0, 1] of the sequence) of the
    camera's per-channel gains, linear in between (exposure and white balance drift;
    applied to the rendered sRGB levels before gray conversion and noise); none: 1."""

    width: Annotated[int, Field(ge=16, le=limits.MAX_IMAGE_SIDE)] = 640
    height: Annotated[int, Field(ge=16, le=limits.MAX_IMAGE_SIDE)] = 480
    fx: Positive = 600.0
    fy: Positive = 600.0
    cx: float | None = None
    cy: float | None = None
    color: Literal["rgb", "gray"] = "rgb"
    noise_std: Annotated[float, Field(ge=0.0, le=50.0)] = 0.0
    blur_samples: Annotated[int, Field(ge=1, le=16)] = 1
    exposure_s: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    gains: list[tuple[Fraction, Annotated[float, Field(gt=0.0, le=4.0)],
                      Annotated[float, Field(gt=0.0, le=4.0)],
                      Annotated[float, Field(gt=0.0, le=4.0)]]] = []

    @field_validator("gains")
    @classmethod
    def _gain_times(cls, v):
        s = [k[0] for k in v]
        if any(b <= a for a, b in itertools.pairwise(s)):
            raise ValueError(f"keyframe times s must be strictly increasing, got {s}")
        return v


class Stereo(_Model):
    """A parallel stereo rig: a right camera at ``+baseline_m`` on the left camera's x axis."""

    baseline_m: Positive


class Backing(_Model):
    """A box that a planar target is printed on (a box face, a board), centred
    ``offset_m`` from the target's origin: its front face ``gap_m`` behind the target's
    plane, ``depth_m`` deep, one flat ``color``, or printed with a ``texture`` on every
    face (each face the whole texture, at ``texture_contrast``: a printed carton)."""

    size_m: tuple[Positive, Positive]
    depth_m: Positive = 0.05
    gap_m: Annotated[float, Field(ge=0.0001, le=0.01)] = 0.0003
    offset_m: Vec2 = (0.0, 0.0)
    color: Color = (0.1, 0.1, 0.11)
    texture: Literal["stripes", "checker", "solid", "blobs", "text"] | None = None
    texture_contrast: Fraction = 1.0
    texture_px: Annotated[int, Field(ge=32, le=4096)] = 512


class _PlanarTarget(_Model):
    """What every planar target has: outline samples, texture resolution, and optionally
    one flat ``color`` instead of its texture (a textureless target: a painted disc, a
    plain card, a leaf's silhouette) and a ``backing`` box it is printed on."""

    contour_samples: Annotated[int, Field(ge=16, le=limits.MAX_CONTOUR_SAMPLES)] = 1024
    texture_px: Annotated[int, Field(ge=32, le=4096)] = 1024
    color: Color | None = None
    backing: Backing | None = None


class BookTarget(_PlanarTarget):
    """A book cover: a ``width_m x height_m`` rectangle with a printed cover."""

    kind: Literal["book"]
    width_m: Positive = 0.17
    height_m: Positive = 0.24
    title: str | None = None


class LeafTarget(_PlanarTarget):
    """A leaf: a natural closed outline, veined texture. Length along the object's y axis."""

    kind: Literal["leaf"]
    length_m: Positive = 0.16
    width_m: Positive = 0.08
    serration: Annotated[float, Field(ge=0.0, le=0.2)] = 0.0
    bend: Annotated[float, Field(ge=-0.5, le=0.5)] = 0.1
    rotation_deg: float = 0.0


class PolygonTarget(_PlanarTarget):
    """Any simple closed polygon (object-frame x, y in m), textured procedurally."""

    kind: Literal["polygon"]
    vertices_m: Annotated[list[Vec2], Field(min_length=3, max_length=limits.MAX_VERTICES)]
    texture: Literal["stripes", "checker", "solid", "blobs", "text"] = "blobs"


class BSplineTarget(_PlanarTarget):
    """A closed (periodic) cubic B-spline outline from its control points (m)."""

    kind: Literal["bspline"]
    control_points_m: Annotated[list[Vec2], Field(min_length=4,
                                                  max_length=limits.MAX_VERTICES)]
    texture: Literal["stripes", "checker", "solid", "blobs", "text"] = "blobs"


class EllipseTarget(_PlanarTarget):
    """An ellipse (a disc when both semi-axes are equal): semi-axes along the object's x
    and y before a rotation of ``rotation_deg`` about its normal."""

    kind: Literal["ellipse"]
    semi_axes_m: tuple[Positive, Positive] = (0.05, 0.05)
    rotation_deg: float = 0.0
    texture: Literal["stripes", "checker", "solid", "blobs", "text"] = "blobs"


class TetrahedronTarget(_Model):
    """Four dots at the vertices of a tetrahedron (Cervera et al.), centred on the origin."""

    kind: Literal["tetrahedron"]
    points_m: Annotated[list[Vec3], Field(min_length=4, max_length=4)] = [
        (0.04, 0.04, 0.04), (0.04, -0.04, -0.04), (-0.04, 0.04, -0.04), (-0.04, -0.04, 0.04)]
    dot_radius_m: Positive = 0.006
    backdrop_m: Positive = 0.3


class SquareTarget(_Model):
    """Four dots at the corners of a square and one at its centre, on a white card."""

    kind: Literal["square5"]
    side_m: Positive = 0.11
    dot_radius_m: Positive = 0.006
    card_margin_m: Annotated[float, Field(ge=0.0)] = 0.03


Target = Annotated[
    BookTarget | LeafTarget | PolygonTarget | BSplineTarget | EllipseTarget | TetrahedronTarget
    | SquareTarget,
    Field(discriminator="kind"),
]


class Clutter(_Model):
    """A textured support plane and random distractors beside (and behind) the target.
    ``support_color``: a plain support of that one flat colour (a painted wall) instead of
    the palette's (``support_texture = "plain"`` only)."""

    support: bool = True
    support_size_m: tuple[Positive, Positive] = (1.2, 0.9)
    support_depth_m: Annotated[float, Field(ge=0.0005, le=2.0)] = 0.001
    support_texture: Literal["wood", "cloth", "paper", "plain"] = "wood"
    support_contrast: Fraction = 0.5
    support_color: Color | None = None
    density_per_m2: Annotated[float, Field(ge=0.0, le=200.0)] = 0.0
    contrast: Fraction = 0.8
    kinds: Annotated[list[Literal["box", "cylinder", "patch"]], Field(min_length=1)] = [
        "box", "cylinder", "patch"]
    radius_m: Positive = 0.4
    keep_out_m: Annotated[float, Field(ge=0.0)] = 0.01
    behind_fraction: Fraction = 0.0

    @model_validator(mode="after")
    def _colour_is_plain(self):
        if self.support_color is not None and self.support_texture != "plain":
            raise ValueError(f"support_color applies to a plain support only (support_texture "
                             f"= 'plain'), got support_texture = '{self.support_texture}'")
        return self


class LightSpec(_Model):
    """A light. ``direction`` is where the light travels (object frame)."""

    kind: Literal["directional", "spot", "point"] = "directional"
    direction: Vec3 = (0.3, 0.2, 1.0)
    position_m: Vec3 | None = None
    intensity: Positive = 3.0
    color: Color = (1.0, 1.0, 1.0)
    cone_deg: Annotated[float, Field(gt=0.0, lt=90.0)] = 30.0

    @model_validator(mode="after")
    def _spot_has_position(self):
        if self.kind in ("spot", "point") and self.position_m is None:
            raise ValueError(f"a {self.kind} light needs position_m")
        return self


class Lighting(_Model):
    """Lights, ambient level and whether directional/spot lights cast shadows."""

    ambient: Fraction = 0.35
    shadows: bool = False
    lights: list[LightSpec] = [LightSpec()]


class Caster(_Model):
    """A shadow caster placed between light ``light`` and the target point ``over_m``.

    Its centre is at ``over_m`` (on the target plane) moved ``distance_m``
    towards the light, so its shadow falls across that point.
    """

    shape: Literal["box", "cylinder", "sphere"] = "box"
    size_m: Vec3 = (0.02, 0.3, 0.02)
    light: Annotated[int, Field(ge=0)] = 0
    over_m: Vec2 = (0.0, 0.0)
    distance_m: Positive = 0.2
    rotation_deg: Vec3 = (0.0, 0.0, 0.0)


class Occluder(_Model):
    """An occluder between camera and target.

    ``mode = "path"``: it moves through ``path`` keyframes ``[s, x, y, z]``
    (object frame, m), ``s`` in [0, 1]. ``mode = "coverage"``: it slides in
    from ``side`` of the image, at ``depth_fraction`` of the way from the
    camera to the target centre, placed each frame so that it hides the
    fraction of the target contour given by the ``coverage`` keyframes
    ``[s, fraction]``.
    """

    shape: Literal["plate", "box", "cylinder"] = "plate"
    size_m: Vec3 = (0.3, 0.3, 0.005)
    color: Color = (0.25, 0.22, 0.2)
    texture: Literal["stripes", "checker", "solid", "blobs", "text"] = "solid"
    mode: Literal["path", "coverage"] = "coverage"
    path: list[tuple[Fraction, float, float, float]] = []
    coverage: list[tuple[Fraction, Fraction]] = []
    side: Literal["left", "right", "top", "bottom"] = "left"
    depth_fraction: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.5

    @model_validator(mode="after")
    def _has_script(self):
        keys = self.path if self.mode == "path" else self.coverage
        if len(keys) < 1:
            raise ValueError(f"mode '{self.mode}' needs at least one keyframe in "
                             f"'{'path' if self.mode == 'path' else 'coverage'}'")
        times = [k[0] for k in keys]
        if times != sorted(times):
            raise ValueError("keyframe times s must be increasing")
        return self


class Shake(_Model):
    """Hand-held shake added to any trajectory: tremor plus slow drift."""

    amplitude_m: Annotated[float, Field(ge=0.0)] = 0.002
    amplitude_deg: Annotated[float, Field(ge=0.0)] = 0.3
    frequency_hz: Positive = 8.0
    drift_m: Annotated[float, Field(ge=0.0)] = 0.005


class _TrajectoryBase(_Model):
    interpolation: Literal["se3", "decoupled"] = "decoupled"
    shake: Shake | None = None


class GeodesicTrajectory(_TrajectoryBase):
    """From ``initial`` to ``desired`` along the geodesic; ``profile`` shapes time."""

    kind: Literal["geodesic"]
    initial: Pose
    desired: Pose
    profile: Literal["linear", "smooth"] = "smooth"


class Keyframe(_Model):
    s: Fraction
    pose: Pose


class KeyframeTrajectory(_TrajectoryBase):
    """Through keyframe poses at fractions ``s`` of the sequence (piecewise geodesic)."""

    kind: Literal["keyframes"]
    keyframes: Annotated[list[Keyframe], Field(min_length=2)]
    desired: Pose | None = None
    profile: Literal["linear", "smooth"] = "smooth"

    @field_validator("keyframes")
    @classmethod
    def _increasing(cls, v):
        s = [k.s for k in v]
        if any(b <= a for a, b in itertools.pairwise(s)):
            raise ValueError(f"keyframe s must be strictly increasing, got {s}")
        return v


class RandomTrajectory(_TrajectoryBase):
    """Seeded smooth random motion about ``center`` (band-limited, zero mean)."""

    kind: Literal["random"]
    center: Pose
    amplitude_m: Vec3 = (0.03, 0.03, 0.03)
    amplitude_deg: Vec3 = (5.0, 5.0, 5.0)
    bandwidth_hz: Positive = 0.5
    desired: Pose | None = None


class TumTrajectory(_TrajectoryBase):
    """Read from a TUM file (``t tx ty tz qx qy qz qw``, cam2obj, quaternion xyzw)."""

    kind: Literal["tum"]
    path: str
    desired: Pose | None = None


Trajectory = Annotated[
    GeodesicTrajectory | KeyframeTrajectory | RandomTrajectory | TumTrajectory,
    Field(discriminator="kind"),
]


class Output(_Model):
    """What the dataset stores besides frames and truth."""

    masks: bool = False
    png_compression: Annotated[int, Field(ge=0, le=9)] = 1
    png_strategy: Literal["huffman", "default", "rle"] = "huffman"


class ScenarioSpec(_Model):
    """A whole scenario; see the module docstring."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")]
    description: str = ""
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    frames: Annotated[int, Field(ge=1, le=limits.MAX_FRAMES)] = 100
    fps: Annotated[float, Field(gt=0.0, le=1000.0)] = 25.0
    camera: Camera = Camera()
    stereo: Stereo | None = None
    target: Target
    clutter: Clutter = Clutter(support=True, density_per_m2=0.0)
    lighting: Lighting = Lighting()
    casters: list[Caster] = []
    occluders: list[Occluder] = []
    trajectory: Trajectory
    output: Output = Output()

    @model_validator(mode="after")
    def _contour_values(self):
        n = getattr(self.target, "contour_samples", 1024)
        if self.frames * n > limits.MAX_CONTOUR_VALUES:
            raise ValueError(f"frames x target.contour_samples = {self.frames} x {n}: above "
                             f"the limit of {limits.MAX_CONTOUR_VALUES:,} contour values")
        return self

    @model_validator(mode="after")
    def _casters_name_lights(self):
        for i, c in enumerate(self.casters):
            if c.light >= len(self.lighting.lights):
                raise ValueError(f"casters[{i}].light = {c.light}: only "
                                 f"{len(self.lighting.lights)} light(s) in lighting.lights")
        return self

    @property
    def is_planar(self):
        """Whether the target is a planar outline (book, leaf, polygon, B-spline, ellipse)."""
        return self.target.kind in ("book", "leaf", "polygon", "bspline", "ellipse")

    def resolved(self):
        """The spec as plain data with every default filled in (JSON-serialisable)."""
        return self.model_dump(mode="json")


# --------------------------------------------------------------------------- loading


def _format_error(err, source):
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"] if not str(p).startswith("function-after"))
    loc = ".".join(p for p in loc.split(".") if p not in (
        "book", "leaf", "polygon", "bspline", "ellipse", "tetrahedron", "square5",
        "geodesic", "keyframes", "random", "tum")) or "(top level)"
    kind = first["type"]
    last = first["loc"][-1] if first["loc"] else None
    if kind == "extra_forbidden":
        what = "unknown key"
    elif kind == "missing" and isinstance(last, int):
        loc = loc.rsplit(".", 1)[0]
        what = f"too few values: item {last} is missing"
    elif kind == "missing":
        what = "missing required key"
    else:
        what = first["msg"]
    found = first.get("input")
    found_txt = "" if kind == "missing" else f" (found {found!r})"
    if len(found_txt) > 120:
        found_txt = found_txt[:117] + "...)"
    extra = f"; and {len(err.errors()) - 1} more error(s)" if len(err.errors()) > 1 else ""
    return f"{source}: field '{loc}': {what}{found_txt}{extra}"


def parse_spec(data, source="<spec>"):
    """Validate a spec given as a dict; raises :class:`SpecError` naming ``source``."""
    try:
        return ScenarioSpec.model_validate(data)
    except ValidationError as err:
        raise SpecError(_format_error(err, source)) from None


def read_spec_data(path):
    """Read a TOML spec file into a dict; raises :class:`SpecError` on a missing or bad file."""
    path = Path(path)
    text = read_bounded(path, "spec", limits.MAX_DOCUMENT_BYTES, error=SpecError)
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SpecError(f"{path}: not valid TOML: {e}") from None
    except RecursionError:
        raise SpecError(f"{path}: not valid TOML: nested deeper than Python can parse") from None
    if nesting_depth(data) > limits.MAX_NESTING:
        raise SpecError(f"{path}: nested deeper than {limits.MAX_NESTING} levels")
    return data


def parse_override(text):
    """Parse one ``--set key.path=value`` override; ``value`` is a TOML value.

    A value that is not valid TOML is taken as a bare string (``--set
    clutter.support_texture=cloth``). Returns ``(["key", "path"], value)``.
    """
    key, sep, value = text.partition("=")
    key = key.strip()
    shown = text if len(text) <= 80 else text[:77] + "..."
    if not sep or not key or any(not p for p in key.split(".")):
        raise SpecError(f"--set {shown!r}: expected KEY.PATH=VALUE")
    if key.count(".") >= limits.MAX_NESTING:
        raise SpecError(f"--set {shown!r}: a key path of {key.count('.') + 1} parts; the "
                        f"limit is {limits.MAX_NESTING}")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    except RecursionError:
        raise SpecError(f"--set {shown!r}: a value nested deeper than Python can parse") \
            from None
    if nesting_depth(parsed) > limits.MAX_NESTING:
        raise SpecError(f"--set {shown!r}: a value nested deeper than {limits.MAX_NESTING} "
                        f"levels")
    return key.split("."), parsed


def apply_overrides(data, overrides):
    """Return a deep copy of spec ``data`` with ``(path, value)`` overrides applied.

    ``path`` items index tables by key and arrays by integer position
    (``lighting.lights.0.intensity``).
    """
    data = copy.deepcopy(data)
    for path, value in overrides:
        node = data
        for i, part in enumerate(path[:-1]):
            node = _child(node, part, path[: i + 1], create=True)
        last = path[-1]
        if isinstance(node, list):
            node[_index(node, last, path)] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise SpecError(f"--set {'.'.join(path)}: '{path[-2]}' is a value "
                            f"({node!r}), not a table")
    return data


def _index(node, part, path):
    try:
        i = int(part)
        node[i]
        return i
    except (ValueError, IndexError):
        raise SpecError(f"--set {'.'.join(path)}: '{part}' is not an index of a list of "
                        f"{len(node)}") from None


def _child(node, part, path, create):
    if isinstance(node, list):
        return node[_index(node, part, path)]
    if not isinstance(node, dict):
        raise SpecError(f"--set {'.'.join(path)}: '{path[-2]}' is not a table")
    if part not in node:
        if not create:
            raise SpecError(f"--set {'.'.join(path)}: no such key")
        node[part] = {}
    return node[part]


def load_spec(path, overrides=()):
    """Read, override and validate a spec file.

    Parameters
    ----------
    path : str or Path
        A TOML file.
    overrides : sequence of str
        ``KEY.PATH=VALUE`` strings as given to ``--set``.

    Returns
    -------
    ScenarioSpec
    """
    data = read_spec_data(path)
    data = apply_overrides(data, [parse_override(o) for o in overrides])
    return parse_spec(data, source=str(path))
