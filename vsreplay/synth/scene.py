"""A renderer-independent description of a scene: meshes, appearance, lights.

The scene is plain data (numpy arrays and poses). :mod:`vsreplay.synth.render`
turns it into pyrender objects, and :mod:`vsreplay.synth.raycast` intersects
rays with exactly the same triangles, so that ground truth and pixels describe
one geometry.
"""

from dataclasses import dataclass, field

import numpy as np

ROLES = ("target", "dot", "support", "distractor", "caster", "occluder")


@dataclass(frozen=True, eq=False)
class Surface:
    """Appearance of a mesh: a texture or a flat colour, matte dielectric by default.

    Attributes
    ----------
    texture : ndarray, shape (H, W, 3), uint8, or None
        sRGB texture sampled with the mesh's ``uv``.
    color : tuple of 3 float in [0, 1]
        Base colour (multiplies the texture when there is one).
    roughness : float
        PBR roughness in [0, 1]; 1 is fully matte.
    """

    texture: np.ndarray | None = None
    color: tuple = (1.0, 1.0, 1.0)
    roughness: float = 1.0


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One rigid triangle mesh.

    Attributes
    ----------
    name : str
        Unique within the scene.
    role : str
        One of :data:`ROLES`.
    vertices : ndarray, shape (V, 3), float64, m
        In the object's own frame.
    faces : ndarray, shape (F, 3), int64
        Counter-clockwise seen from outside.
    uv : ndarray, shape (V, 2), float64, or None
        Texture coordinates (OpenGL: ``v`` up) when ``surface.texture`` is set.
    surface : Surface
    obj2world : ndarray, shape (4, 4)
        Pose of a static object; a dynamic object's pose comes per frame.
    dynamic : bool
        Whether the pose changes from frame to frame (occluders).
    """

    name: str
    role: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None
    surface: Surface
    obj2world: np.ndarray = field(default_factory=lambda: np.eye(4))
    dynamic: bool = False

    def __post_init__(self):
        if self.role not in ROLES:
            raise ValueError(f"SceneObject.role: expected one of {ROLES}, got {self.role!r}")
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"{self.name}.vertices: expected (V, 3), got {self.vertices.shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise ValueError(f"{self.name}.faces: expected (F, 3), got {self.faces.shape}")
        if self.uv is not None and self.uv.shape != (len(self.vertices), 2):
            raise ValueError(f"{self.name}.uv: expected ({len(self.vertices)}, 2), "
                             f"got {self.uv.shape}")

    def world_vertices(self, obj2world=None):
        """Vertices in the world frame, shape (V, 3), m (``obj2world`` overrides the pose)."""
        T = self.obj2world if obj2world is None else obj2world
        return self.vertices @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True)
class Light:
    """A light; it shines along the ``-z`` axis of its pose (as in glTF and pyrender).

    Attributes
    ----------
    kind : {"directional", "spot", "point"}
    light2world : ndarray, shape (4, 4)
    color : tuple of 3 float in [0, 1]
    intensity : float
        W/m^2 (directional) or candela (spot, point), as pyrender takes them.
    inner_cone, outer_cone : float
        Spot light cone half-angles, rad.
    """

    kind: str
    light2world: np.ndarray
    color: tuple = (1.0, 1.0, 1.0)
    intensity: float = 3.0
    inner_cone: float = 0.0
    outer_cone: float = np.pi / 4


@dataclass(frozen=True)
class Scene:
    """All meshes and lights of a scenario, in the world (= target object) frame."""

    objects: tuple
    lights: tuple
    ambient: tuple = (0.3, 0.3, 0.3)
    shadows: bool = False
    background: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise ValueError(f"Scene: object names must be unique, got {names}")

    def by_role(self, *roles):
        """Objects whose role is one of ``roles``, in scene order."""
        return [o for o in self.objects if o.role in roles]

    def get(self, name):
        """The object called ``name``."""
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(name)
