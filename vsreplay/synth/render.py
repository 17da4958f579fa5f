"""The renderer: the only module that imports pyrender (headless EGL on the CPU).

Everything specific to pyrender 0.1.45 on these machines lives here:

- ``PYOPENGL_PLATFORM=egl`` (Mesa's llvmpipe) and ``PYGLET_HEADLESS=true`` are
  set before pyrender or OpenGL is imported (OSMesa leaks memory per frame);
- the NumPy 2 shim: pyrender's ``mesh.py`` uses ``np.infty``, removed in NumPy 2;
- the OpenCV <-> OpenGL camera conversion :data:`CV2GL` and the principal point
  shift of :func:`gl_intrinsics` (pyrender measures it from pixel edges);
- texture rows are tightly packed: pyrender uploads ``(H, W, 3)`` textures
  with OpenGL's default 4-byte row alignment, which shears any texture whose
  ``3 W`` is not a multiple of 4 and reads past the end of the buffer
  (garbage, different from run to run); :class:`Renderer` sets
  ``GL_UNPACK_ALIGNMENT`` to 1 in its context;
- a colour-only readback: pyrender always reads back and linearises the
  depth buffer; :meth:`Renderer.render` with ``depth=False`` skips that;
- a shader change: pyrender's soft-shadow filter (9 bilinear taps of 4
  lookups) is replaced by one bilinear tap (:func:`fast_shader_dir`),
  which roughly halves the cost of a shadowed light.
"""

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("PYGLET_HEADLESS", "true")

import numpy as np

if not hasattr(np, "infty"):  # NumPy 2 removed the alias pyrender 0.1.45 still uses
    setattr(np, "infty", np.inf)  # noqa: B010 (a literal np.infty = ... is "fixed" by ruff)

import pyrender
import trimesh

#: Right-multiplying an OpenCV ``cam2world`` gives pyrender's camera node pose
#: (pyrender looks down ``-z`` with ``y`` up; OpenCV down ``+z`` with ``y`` down).
CV2GL = np.diag([1.0, -1.0, -1.0, 1.0])

_PCF_ORIGINAL = """float PCF(sampler2D depths, vec2 size, vec2 uv, float compare){
    float result = 0.0;
    for(int x=-1; x<=1; x++){
        for(int y=-1; y<=1; y++){
            vec2 off = vec2(x,y)/size;
            result += texture2DShadowLerp(depths, size, uv+off, compare);
        }
    }
    return result/9.0;
}"""
_PCF_FAST = """float PCF(sampler2D depths, vec2 size, vec2 uv, float compare){
    return texture2DShadowLerp(depths, size, uv, compare);  // vsreplay: 1 tap, not 9
}"""

_shader_dir_holder = {}


def fast_shader_dir():
    """A directory with pyrender's shaders, the shadow filter cut to one bilinear tap.

    Made once per process in a temporary directory. Raises ``RuntimeError`` if
    the installed pyrender's ``mesh.frag`` does not contain the expected code
    (a different pyrender version), rather than silently rendering differently.
    """
    if "dir" not in _shader_dir_holder:
        src = Path(pyrender.__file__).parent / "shaders"
        tmp = tempfile.TemporaryDirectory(prefix="vsreplay-shaders-")
        dst = Path(tmp.name)
        for f in src.iterdir():
            shutil.copy(f, dst / f.name)
        frag = (src / "mesh.frag").read_text()
        if _PCF_ORIGINAL not in frag:
            raise RuntimeError(f"{src / 'mesh.frag'}: shadow filter not found; "
                               f"pyrender {pyrender.__version__} is not the pinned 0.1.45")
        (dst / "mesh.frag").write_text(frag.replace(_PCF_ORIGINAL, _PCF_FAST))
        _shader_dir_holder["tmp"] = tmp
        _shader_dir_holder["dir"] = str(dst)
    return _shader_dir_holder["dir"]


def gl_intrinsics(camera):
    """pyrender ``IntrinsicsCamera`` arguments for an OpenCV :class:`PinholeCamera`.

    pyrender measures the principal point from the top-left image corner (a
    pixel edge); OpenCV puts pixel centres at integer coordinates. Returns
    ``(fx, fy, cx + 0.5, cy + 0.5)`` px.
    """
    return (camera.fx, camera.fy, camera.cx + 0.5, camera.cy + 0.5)


@dataclass
class RenderOutput:
    """One rendered view.

    Attributes
    ----------
    color : ndarray, shape (H, W, 3), uint8
        sRGB image.
    depth : ndarray, shape (H, W), float32, m, or None
        Depth along the optical axis; 0 where nothing was hit.
    """

    color: np.ndarray
    depth: np.ndarray | None


def _install_color_only_readback(gl_renderer):
    """Let ``gl_renderer`` (a ``pyrender.Renderer``) skip the depth readback on request.

    While ``gl_renderer._vsreplay_skip_depth`` is true, a colour pass returns
    ``(color, None)``: the same multisample resolve and ``glReadPixels`` of the
    colour buffer as pyrender's own ``_read_main_framebuffer``, without the
    depth buffer's blit, readback and linearisation.
    """
    from OpenGL import GL

    original = gl_renderer._read_main_framebuffer

    def read(scene, flags):
        if not getattr(gl_renderer, "_vsreplay_skip_depth", False) or \
                flags & (pyrender.RenderFlags.DEPTH_ONLY | pyrender.RenderFlags.SEG):
            return original(scene, flags)
        w, h = gl_renderer._main_fb_dims
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, gl_renderer._main_fb_ms)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, gl_renderer._main_fb)
        GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_LINEAR)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, gl_renderer._main_fb)
        buf = GL.glReadPixels(0, 0, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        return np.flip(np.frombuffer(buf, np.uint8).reshape(h, w, 3), axis=0), None

    gl_renderer._read_main_framebuffer = read


class _StaticBoundsScene(pyrender.Scene):
    """A pyrender scene whose bounds are those of its static objects.

    pyrender places and sizes the directional shadow maps from
    ``Scene.centroid`` and ``Scene.scale``; with the bounds fixed, a moving or
    parked occluder does not shift every shadow from frame to frame (and the
    bounds are not recomputed over all nodes at every pose change).
    """

    def fix_bounds(self, lo, hi):
        self._fixed = (0.5 * (np.asarray(lo) + np.asarray(hi)),
                       float(np.linalg.norm(np.asarray(hi) - np.asarray(lo))))

    @property
    def centroid(self):
        return self._fixed[0]

    @property
    def scale(self):
        return self._fixed[1]


def _to_pyrender_mesh(obj):
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    normals = np.asarray(mesh.vertex_normals, dtype=np.float32)
    s = obj.surface
    texture = None
    if s.texture is not None:
        texture = pyrender.Texture(source=np.ascontiguousarray(s.texture),
                                   source_channels="RGB")
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[*s.color, 1.0],
        baseColorTexture=texture,
        metallicFactor=0.0,
        roughnessFactor=s.roughness,
        doubleSided=True,
    )
    prim = pyrender.Primitive(
        positions=obj.vertices.astype(np.float32),
        normals=normals,
        texcoord_0=None if obj.uv is None else obj.uv.astype(np.float32),
        indices=obj.faces.astype(np.uint32),
        material=material,
    )
    return pyrender.Mesh([prim], name=obj.name)


def _to_pyrender_light(light):
    if light.kind == "directional":
        return pyrender.DirectionalLight(color=light.color, intensity=light.intensity)
    if light.kind == "spot":
        return pyrender.SpotLight(color=light.color, intensity=light.intensity,
                                  innerConeAngle=light.inner_cone,
                                  outerConeAngle=light.outer_cone)
    if light.kind == "point":
        return pyrender.PointLight(color=light.color, intensity=light.intensity)
    raise ValueError(f"Light.kind: expected directional, spot or point, got {light.kind!r}")


class Renderer:
    """Offscreen renderer of a :class:`~vsreplay.synth.scene.Scene` for one camera model.

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
        OpenCV intrinsics; the image size is the camera's.
    fast_shadows : bool
        Use the one-tap shadow filter (:func:`fast_shader_dir`).

    Notes
    -----
    Keep one renderer per process and reuse it: creating the EGL context and
    uploading textures costs far more than a frame.
    """

    def __init__(self, scene, camera, *, fast_shadows=True):
        self.camera = camera
        self._scene = _StaticBoundsScene(ambient_light=np.asarray(scene.ambient),
                                         bg_color=[*scene.background, 1.0])
        self._nodes = {}
        self._dynamic = []
        static = [o.world_vertices() for o in scene.objects if not o.dynamic]
        lo = np.min([v.min(axis=0) for v in static], axis=0)
        hi = np.max([v.max(axis=0) for v in static], axis=0)
        self._scene.fix_bounds(lo, hi)
        for obj in scene.objects:
            self._nodes[obj.name] = self._scene.add(_to_pyrender_mesh(obj), name=obj.name,
                                                    pose=obj.obj2world)
            if obj.dynamic:
                self._dynamic.append(obj.name)
        for i, light in enumerate(scene.lights):
            self._scene.add(_to_pyrender_light(light), name=f"light{i}", pose=light.light2world)
        fx, fy, cx, cy = gl_intrinsics(camera)
        self._cam_node = self._scene.add(
            pyrender.IntrinsicsCamera(fx, fy, cx, cy, znear=0.01, zfar=50.0), pose=CV2GL)
        self._flags = pyrender.RenderFlags.NONE
        if scene.shadows:
            self._flags |= pyrender.RenderFlags.SHADOWS_DIRECTIONAL
            self._flags |= pyrender.RenderFlags.SHADOWS_SPOT
        self._r = pyrender.OffscreenRenderer(camera.width, camera.height)
        from OpenGL.GL import GL_UNPACK_ALIGNMENT, glPixelStorei

        self._r._platform.make_current()
        glPixelStorei(GL_UNPACK_ALIGNMENT, 1)  # textures upload at the first render
        _install_color_only_readback(self._r._renderer)
        if fast_shadows:
            self._r._renderer._program_cache = pyrender.shader_program.ShaderProgramCache(
                shader_dir=fast_shader_dir())
        self._seg_colors = None

    def _place(self, cam2world, object_poses):
        object_poses = object_poses or {}
        self._scene.set_pose(self._cam_node, np.asarray(cam2world) @ CV2GL)
        for name in self._dynamic:  # a dynamic object without a pose is not drawn
            self._nodes[name].mesh.is_visible = name in object_poses
        for name, pose in object_poses.items():
            self._scene.set_pose(self._nodes[name], pose)

    def render(self, cam2world, object_poses=None, *, depth=True, flat=False):
        """Render the colour image (and depth) seen from ``cam2world``.

        Parameters
        ----------
        cam2world : array_like, shape (4, 4)
            OpenCV camera pose in the world frame.
        object_poses : dict of str to ndarray (4, 4), optional
            Poses of dynamic objects for this frame, ``obj2world``; dynamic
            objects left out are not drawn.
        depth : bool
            Also return the depth map (float32, m, along the optical axis).
        flat : bool
            Unlit: each pixel shows the base colour (texture) of its surface,
            anti-aliased like the lit render (for geometry checks).

        Returns
        -------
        RenderOutput
        """
        self._place(cam2world, object_poses)
        flags = pyrender.RenderFlags.FLAT if flat else self._flags
        self._r._renderer._vsreplay_skip_depth = not depth
        color, z = self._r.render(self._scene, flags=flags)
        return RenderOutput(np.ascontiguousarray(color), z)

    def render_ids(self, cam2world, object_poses=None):
        """Per-pixel index of the visible object, shape (H, W), int32.

        ``0`` is background, ``i + 1`` is the ``i``-th object of the scene.
        Every mesh is drawn (a mesh missing from pyrender's segmentation map
        would not occlude). Unlike :meth:`render`, no anti-aliasing.
        """
        self._place(cam2world, object_poses)
        if self._seg_colors is None:
            self._seg_colors = {}
            for i, node in enumerate(self._nodes.values()):
                k = i + 1
                self._seg_colors[node] = np.array([k & 255, (k >> 8) & 255, 0], np.uint8)
        seg, _ = self._r.render(self._scene, flags=pyrender.RenderFlags.SEG,
                                seg_node_map=self._seg_colors)
        return seg[..., 0].astype(np.int32) + (seg[..., 1].astype(np.int32) << 8)

    def close(self):
        """Release the EGL context."""
        if self._r is not None:
            self._r.delete()
            self._r = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
