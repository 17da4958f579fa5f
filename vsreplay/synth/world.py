"""Build the world of a scenario: the scene (meshes, lights) and the target's geometry.

:func:`build_world` turns a validated :class:`~vsreplay.synth.spec.ScenarioSpec`
and a seed into plain data: a :class:`~vsreplay.synth.scene.Scene` for the
renderer and a :class:`TargetGeometry` for the ground truth. The world frame
is the target object's frame; planar targets lie in its ``z = 0`` plane and
the support plane lies behind them at ``z = support_depth_m``.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from vsreplay.errors import SpecError
from vsreplay.geometry.polygon import signed_area
from vsreplay.synth import shapes, textures
from vsreplay.synth.scene import Light, Scene, SceneObject, Surface

#: Purposes of the child seeds spawned from a scenario's master seed.
SEED_STREAMS = {"target": 0, "clutter": 1, "trajectory": 2, "noise": 3, "occluders": 4}


def child_rng(seed, stream, *index):
    """The ``numpy.random.Generator`` of one purpose (and frame) of a master seed.

    Parameters
    ----------
    seed : int
        Master seed of the scenario.
    stream : str
        A key of :data:`SEED_STREAMS`.
    *index : int
        Further spawn keys (the frame index for per-frame noise).
    """
    ss = np.random.SeedSequence(seed, spawn_key=(SEED_STREAMS[stream], *index))
    return np.random.default_rng(ss)


@dataclass(frozen=True)
class TargetGeometry:
    """The target in the object (= world) frame, m.

    Attributes
    ----------
    kind : str
    contour_obj : ndarray, shape (N, 3)
        Dense samples of the outline (uniform in arc length); empty for the
        tetrahedron.
    corners_obj : ndarray, shape (4, 3) or None
        Corners of quadrilateral targets (book, square card, 4-gon).
    points_obj : ndarray, shape (P, 3) or None
        Centres of the dots of point targets.
    point_radius : float
        Dot radius, m (0 without dots).
    symmetry : {"rotation"} or None
        ``"rotation"``: the outline is a circle, the same turned by any angle about its
        centre (its rotation in its plane is unobservable in any image).
    """

    kind: str
    contour_obj: np.ndarray
    corners_obj: np.ndarray | None
    points_obj: np.ndarray | None
    point_radius: float = 0.0
    symmetry: str | None = None

    @property
    def planar(self):
        return len(self.contour_obj) > 0


def _lift(xy, z=0.0):
    xy = np.asarray(xy, dtype=np.float64)
    return np.column_stack([xy, np.full(len(xy), z)])


def _pose(t=(0.0, 0.0, 0.0), rotvec=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def _texture_size(extent_xy, longest_px):
    w, h = extent_xy
    if w >= h:
        return longest_px, max(8, round(longest_px * h / w))
    return max(8, round(longest_px * w / h)), longest_px


# --------------------------------------------------------------------------- target


def _planar_target(spec, rng, textured=True):
    t = spec.target
    textured = textured and t.color is None  # a flat colour replaces the texture
    rotation = 0.0
    corners = None
    if t.kind == "book":
        outline = shapes.rectangle_outline(t.width_m, t.height_m)
        corners = outline
        tw, th = _texture_size((t.width_m, t.height_m), t.texture_px)
        texture = textures.book_cover(rng, tw, th, title=t.title) if textured else None
    elif t.kind == "leaf":
        outline = shapes.leaf_outline(t.length_m, t.width_m, t.serration, t.bend, 0.0,
                                      n=max(400, t.contour_samples))
        rotation = np.deg2rad(t.rotation_deg)
        ext = outline.max(axis=0) - outline.min(axis=0)
        texture = textures.leaf_texture(rng, *_texture_size(ext, t.texture_px)) \
            if textured else None
    elif t.kind == "ellipse":
        outline = shapes.ellipse_outline(*t.semi_axes_m, n=max(720, t.contour_samples))
        rotation = np.deg2rad(t.rotation_deg)
        texture = textures.pattern_texture(rng, t.texture, *_texture_size(
            2 * np.asarray(t.semi_axes_m), t.texture_px)) if textured else None
    else:
        if t.kind == "polygon":
            outline = np.asarray(t.vertices_m, dtype=np.float64)
            if len(outline) == 4:
                corners = outline
        else:
            outline = shapes.bspline_outline(t.control_points_m, n=max(400, t.contour_samples))
        if not shapes.is_simple(outline):
            raise SpecError(f"target.{'vertices_m' if t.kind == 'polygon' else 'control_points_m'}"
                            ": the outline crosses itself; expected a simple closed curve")
        if abs(signed_area(outline)) < 1e-8:
            raise SpecError("target: the outline encloses no area")
        ext = outline.max(axis=0) - outline.min(axis=0)
        texture = textures.pattern_texture(rng, t.texture, *_texture_size(ext, t.texture_px)) \
            if textured else None
    V, F, uv = shapes.planar_mesh(outline)
    c, s = np.cos(rotation), np.sin(rotation)
    R2 = np.array([[c, -s], [s, c]])
    V[:, :2] = V[:, :2] @ R2.T
    surface = Surface(texture=texture) if t.color is None else Surface(color=tuple(t.color))
    objs = [SceneObject("target", "target", V, F, uv if t.color is None else None, surface)]
    if t.backing is not None:
        objs.append(_backing(t.backing, rng))
    contour = _lift(shapes.sample_closed_polygon(V[:, :2], t.contour_samples))
    circle = t.kind == "ellipse" and t.semi_axes_m[0] == t.semi_axes_m[1]
    geom = TargetGeometry(t.kind, contour, None if corners is None else _lift(corners @ R2.T),
                          None, symmetry="rotation" if circle else None)
    return objs, geom


def _backing(b, rng):
    """The box a target is printed on: front face ``gap_m`` behind the target plane
    (role "support": it lies behind the target and never hides it); printed with its
    texture (drawn from ``rng``, after the target's) when it has one and ``rng`` is given
    (the servo twin's geometry needs no texture)."""
    V, F, uv = shapes.box_mesh((*b.size_m, b.depth_m))
    centre = (*b.offset_m, b.gap_m + b.depth_m / 2.0)
    if b.texture is None or rng is None:
        return SceneObject("backing", "support", V, F, None, Surface(color=tuple(b.color)),
                           _pose(centre))
    tex = textures.pattern_texture(rng, b.texture, *_texture_size(b.size_m, b.texture_px),
                                   contrast=b.texture_contrast)
    return SceneObject("backing", "support", V, F, uv, Surface(texture=tex), _pose(centre))


def _point_target(spec):
    t = spec.target
    objs = []
    if t.kind == "tetrahedron":
        points = np.asarray(t.points_m, dtype=np.float64)
        V, F = shapes.sphere_mesh(t.dot_radius_m)
        contour = np.zeros((0, 3))
        corners = None
    else:
        a = t.side_m / 2.0
        points = np.array([[-a, -a, 0.0], [a, -a, 0.0], [a, a, 0.0], [-a, a, 0.0], [0, 0, 0.0]])
        card = shapes.rectangle_outline(t.side_m + 2 * t.card_margin_m,
                                        t.side_m + 2 * t.card_margin_m)
        CV, CF, _cuv = shapes.planar_mesh(card)
        objs.append(SceneObject("target", "target", CV, CF, None,
                                Surface(color=(0.92, 0.92, 0.9))))
        contour = _lift(shapes.sample_closed_polygon(card, 1024))
        corners = _lift(card)
        V, F = shapes.disc_mesh(t.dot_radius_m)
        V = V + np.array([0.0, 0.0, -0.0003])  # printed dots just in front of the card
    for i, p in enumerate(points):
        objs.append(SceneObject(f"dot{i}", "dot", V, F, None, Surface(color=(0.03, 0.03, 0.03)),
                                _pose(p)))
    return objs, TargetGeometry(t.kind, contour, corners, points, t.dot_radius_m)


# --------------------------------------------------------------------------- clutter


def _random_color(rng, contrast, mean=0.5):
    return tuple(float(np.clip(mean + contrast * (x - 0.5), 0.0, 1.0))
                 for x in rng.uniform(0.0, 1.0, 3))


def _support(spec, rng):
    c = spec.clutter
    w, h = c.support_size_m
    outline = shapes.rectangle_outline(w, h)
    V, F, uv = shapes.planar_mesh(outline)
    # about 1.7 px/mm (a 1.2 m table in 2048 px), at most 4096 px on the long side
    longest = int(min(4096, max(512, round(1700 * max(w, h)))))
    if c.support_color is not None:  # a painted wall: one flat colour
        return SceneObject("support", "support", V, F, None,
                           Surface(color=tuple(c.support_color)),
                           _pose((0.0, 0.0, c.support_depth_m)))
    tex = textures.surface_texture(rng, c.support_texture, *_texture_size((w, h), longest),
                                   contrast=c.support_contrast)
    return SceneObject("support", "support", V, F, uv, Surface(texture=tex),
                       _pose((0.0, 0.0, c.support_depth_m)))


def _target_radius(geom):
    pts = geom.contour_obj if geom.planar else geom.points_obj
    return float(np.max(np.linalg.norm(pts[:, :2], axis=1))) + geom.point_radius


def _distractors(spec, rng, geom):
    c = spec.clutter
    area = np.pi * c.radius_m**2
    n = round(c.density_per_m2 * area)
    r_target = _target_radius(geom)
    objs, tries = [], 0
    z_support = c.support_depth_m if c.support else 0.0
    while len(objs) < n and tries < 50 * max(n, 1):
        tries += 1
        kind = c.kinds[int(rng.integers(len(c.kinds)))]
        behind = kind == "patch" and rng.uniform() < c.behind_fraction
        obj = _one_distractor(rng, kind, len(objs), c, z_support, behind, n, r_target)
        xy = obj.obj2world[:2, 3]
        footprint = float(np.max(np.linalg.norm(obj.vertices[:, :2], axis=1)))
        d = np.linalg.norm(xy)
        if d + footprint > c.radius_m:
            continue
        if not behind and d - footprint < r_target + c.keep_out_m:
            continue
        if behind and not (d - footprint < r_target < d + footprint):
            continue  # a patch behind the target must peek out from under it
        objs.append(obj)
    return objs


def _one_distractor(rng, kind, i, clutter, z_support, behind, n, r_target):
    name = f"distractor{i:02d}"
    contrast = clutter.contrast
    rot = (0.0, 0.0, rng.uniform(0, 2 * np.pi))
    xy = rng.uniform(-1.0, 1.0, 2) * (1.5 * r_target if behind else clutter.radius_m)
    tex = textures.pattern_texture(rng, textures.PATTERN_KINDS[int(rng.integers(
        len(textures.PATTERN_KINDS)))], 256, 256, contrast=contrast)
    if kind == "box":
        size = (rng.uniform(0.03, 0.12), rng.uniform(0.03, 0.12), rng.uniform(0.01, 0.06))
        V, F, uv = shapes.box_mesh(size)
        z = z_support - size[2] / 2
        return SceneObject(name, "distractor", V, F, uv, Surface(texture=tex),
                           _pose((*xy, z), rot))
    if kind == "cylinder":
        r, h = rng.uniform(0.015, 0.045), rng.uniform(0.02, 0.1)
        V, F = shapes.cylinder_mesh(r, h)
        return SceneObject(name, "distractor", V, F, None,
                           Surface(color=_random_color(rng, contrast)),
                           _pose((*xy, z_support - h / 2), rot))
    w, h = rng.uniform(0.04, 0.15), rng.uniform(0.04, 0.15)
    V, F, uv = shapes.planar_mesh(shapes.rectangle_outline(w, h))
    # patches lie on the support; those behind the target sit between it and the support
    z = z_support * (0.25 + 0.5 * (i + 1) / (n + 1)) if behind else z_support - 0.0004
    return SceneObject(name, "distractor", V, F, uv, Surface(texture=tex), _pose((*xy, z), rot))


# --------------------------------------------------------------------------- lights, casters


def _unit(v, what):
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise SpecError(f"{what}: expected a non-zero direction, got {tuple(v)}")
    return v / n


def _frame_looking_along(direction):
    """A rotation whose -z axis is ``direction`` (pyrender lights shine along -z)."""
    z = -direction
    up = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _lights(spec):
    out = []
    for i, ls in enumerate(spec.lighting.lights):
        T = np.eye(4)
        if ls.kind == "directional":
            T[:3, :3] = _frame_looking_along(_unit(ls.direction, f"lighting.lights.{i}.direction"))
        else:
            T[:3, 3] = ls.position_m
            T[:3, :3] = _frame_looking_along(_unit(ls.direction, f"lighting.lights.{i}.direction"))
        cone = np.deg2rad(ls.cone_deg)
        out.append(Light(ls.kind, T, tuple(ls.color), ls.intensity, 0.6 * cone, cone))
    return out


def _light_direction_at(spec, light_index, point):
    ls = spec.lighting.lights[light_index]
    if ls.kind == "directional":
        return _unit(ls.direction, f"lighting.lights.{light_index}.direction")
    return _unit(np.asarray(point) - ls.position_m, f"casters: light {light_index} direction")


def _casters(spec):
    objs = []
    for i, c in enumerate(spec.casters):
        over = np.array([*c.over_m, 0.0])
        centre = over - c.distance_m * _light_direction_at(spec, c.light, over)
        V, F, uv = _shape_mesh(c.shape, c.size_m)
        objs.append(SceneObject(f"caster{i}", "caster", V, F, uv,
                                Surface(color=(0.35, 0.33, 0.3)),
                                _pose(centre, np.deg2rad(c.rotation_deg))))
    return objs


def _shape_mesh(shape, size):
    if shape == "box" or shape == "plate":
        return shapes.box_mesh(size)
    if shape == "cylinder":
        V, F = shapes.cylinder_mesh(size[0] / 2.0, size[2])
        return V, F, None
    V, F = shapes.sphere_mesh(size[0] / 2.0)
    return V, F, None


def _occluders(spec, rng):
    objs = []
    for i, o in enumerate(spec.occluders):
        V, F, uv = _shape_mesh(o.shape, o.size_m)
        tex = None
        if uv is not None and o.texture != "solid":
            tex = textures.pattern_texture(rng, o.texture, 256, 256, contrast=0.8)
        objs.append(SceneObject(f"occluder{i}", "occluder", V, F, uv if tex is not None else None,
                                Surface(texture=tex, color=tuple(o.color)), dynamic=True))
    return objs


# --------------------------------------------------------------------------- world


def target_geometry(spec):
    """The target geometry of a scenario alone (no textures, no scene): for the servo twin.

    Returns
    -------
    TargetGeometry
        The same as :func:`build_world` gives for ``spec``.
    """
    if spec.is_planar:
        return _planar_target(spec, None, textured=False)[1]
    return _point_target(spec)[1]


def build_world(spec):
    """Build the scene and the target geometry of a scenario.

    Parameters
    ----------
    spec : ScenarioSpec

    Returns
    -------
    scene : Scene
    target : TargetGeometry
    """
    if spec.is_planar:
        objs, geom = _planar_target(spec, child_rng(spec.seed, "target"))
    else:
        objs, geom = _point_target(spec)
    crng = child_rng(spec.seed, "clutter")
    if spec.clutter.support:
        z_front = geom.points_obj[:, 2].max() + geom.point_radius if geom.points_obj is not None \
            else 0.0
        backing = getattr(spec.target, "backing", None)
        if backing is not None:
            z_front = backing.gap_m + backing.depth_m
        if spec.clutter.support_depth_m <= z_front:
            what = "the target and its backing" if backing is not None else "the target"
            raise SpecError(f"clutter.support_depth_m = {spec.clutter.support_depth_m}: the "
                            f"support must lie behind {what} (z > {z_front:.4f} m)")
        objs.append(_support(spec, crng))
    objs += _distractors(spec, crng, geom)
    objs += _casters(spec)
    objs += _occluders(spec, child_rng(spec.seed, "occluders"))
    a = spec.lighting.ambient
    scene = Scene(tuple(objs), tuple(_lights(spec)), ambient=(a, a, a),
                  shadows=spec.lighting.shadows)
    return scene, geom
