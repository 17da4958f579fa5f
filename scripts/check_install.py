"""Set-up check: every compiled dependency loads and computes one small thing.

Run by ``scripts/setup.sh`` at its end, with the virtual environment's Python
(``.venv/bin/python scripts/check_install.py``). A system library that a wheel
needs and the machine lacks becomes one line per module, naming the module, the
missing library and the Debian package that carries it, and exit status 1:

    setup: pinocchio: missing system library libgomp.so.1 (apt-get install libgomp1)

rather than an import error in the middle of the test suite. Nothing is printed
when everything works. The checks are deliberately tiny (a few seconds in all,
most of it imports); ``tests/test_smoke.py`` holds the real, numeric checks.
"""

import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: Shared objects that wheels of vsreplay's dependencies load from the system,
#: and the Debian 12 packages that carry them.
DEBIAN_PACKAGES = {
    "libgomp.so.1": "libgomp1",  # pinocchio (pin) wheels: OpenMP
    "libEGL.so.1": "libegl1",  # PyOpenGL's EGL platform (glvnd loader)
    "libEGL_mesa.so.0": "libegl-mesa0",
    "libGL.so.1": "libgl1",
    "libOpenGL.so.0": "libopengl0",
    "libGLX.so.0": "libglx0",
    "libGLdispatch.so.0": "libglvnd0",
    "libXrender.so.1": "libxrender1",  # pyglet without PYGLET_HEADLESS
    "libX11.so.6": "libx11-6",
    "libstdc++.so.6": "libstdc++6",
    "libgcc_s.so.1": "libgcc-s1",
    "libz.so.1": "zlib1g",
}

#: Errors of an incomplete EGL set-up and what is missing, each seen in a fresh Debian 12
#: root with that one package removed (see also shared/docs/RENDERING-NOTES.md).
EGL_HINTS = [
    ("Unable to load EGL library", "libEGL.so.1", "libegl1"),
    ("Invalid device ID", "Mesa's EGL driver libEGL_mesa.so.0", "libegl-mesa0"),
    ("'NoneType' object has no attribute 'glGetError'", "libGL.so.1", "libgl1"),
    ("GLError", "Mesa's llvmpipe driver swrast_dri.so", "libgl1-mesa-dri"),
    ("XRenderFindVisualFormat", "libXrender.so.1", "libxrender1"),
]

_MISSING = re.compile(r"([\w.+-]+\.so[\w.]*): cannot open shared object file")


def _fail_line(name, exc):
    """One line saying why ``name`` failed, with the Debian package when it is known."""
    text = f"{type(exc).__name__}: {exc}"
    m = _MISSING.search(text)
    if m:
        lib = m.group(1)
        pkg = DEBIAN_PACKAGES.get(lib)
        how = f"apt-get install {pkg}" if pkg else f"find its Debian package: apt-file search {lib}"
        return f"{name}: missing system library {lib} ({how})"
    first = text.splitlines()[0][:160]
    for needle, lib, pkg in EGL_HINTS:
        if needle in text:
            return f"{name}: missing system library {lib} ({needle}; apt-get install {pkg})"
    return f"{name}: {first}"


def _expect(ok, what):
    if not ok:
        raise RuntimeError(f"wrong result: {what}")


def check_pinocchio():
    import pinocchio as pin

    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])),
                       "j")
    data = model.createData()
    pin.forwardKinematics(model, data, np.array([np.pi / 2]))
    x = data.oMi[j].act(np.array([1.0, 0.0, 0.0]))  # Rz(90 deg) x + (0, 0, 0.1)
    _expect(np.allclose(x, [0.0, 1.0, 0.1], atol=1e-12), f"forward kinematics {x}")


def check_cv2():
    import cv2

    src = np.float32([[0, 0], [1, 0], [1, 1], [0, 1]])
    H = cv2.getPerspectiveTransform(src, 2 * src + 3)
    _expect(np.allclose(H, [[2, 0, 3], [0, 2, 3], [0, 0, 1]], atol=1e-9), f"homography {H}")


def check_pyrender_egl():
    # vsreplay's renderer sets PYOPENGL_PLATFORM=egl and PYGLET_HEADLESS before pyrender;
    # Mesa's own warnings would only repeat the one line this check prints
    import os

    os.environ.setdefault("EGL_LOG_LEVEL", "fatal")
    from vsreplay.geometry.camera import PinholeCamera
    from vsreplay.synth import render, shapes
    from vsreplay.synth.scene import Scene, SceneObject, Surface

    V, F, _ = shapes.planar_mesh(shapes.rectangle_outline(0.1, 0.1))
    pose = np.eye(4)
    pose[2, 3] = 0.5
    scene = Scene((SceneObject("q", "target", V, F, None, Surface(), pose),), (),
                  ambient=(1.0, 1.0, 1.0))
    with render.Renderer(scene, PinholeCamera(100.0, 100.0, 31.5, 23.5, 64, 48)) as r:
        img = r.render(np.eye(4), depth=False, flat=True).color
    area = img[..., 0].sum() / 255.0  # a 20 x 20 px square (100 px * 0.1 m / 0.5 m)
    _expect(abs(area - 400.0) < 8.0, f"rendered quad area {area:.1f} px^2, expected 400")


def check_numba():
    import numba

    @numba.njit(cache=False)
    def total(x):
        s = 0
        for v in x:
            s += v * v
        return s

    x = np.arange(10, dtype=np.int64)
    _expect(total(x) == 285, f"compiled kernel gave {total(x)}")


def check_rerun():
    import rerun as rr
    from rerun.chunk import RrdReader

    with tempfile.TemporaryDirectory(prefix="vsreplay-check-") as tmp:
        path = Path(tmp) / "check.rrd"
        rec = rr.RecordingStream(application_id="vsreplay-check", recording_id="check")
        rec.save(path)
        rec.log("x", rr.Scalars([2.5]))
        rec.flush()
        rec.disconnect()
        reader = RrdReader(path)
        (entry,) = reader.recordings()
        found = [c.entity_path for c in reader.store().stream()]
    _expect(entry.application_id == "vsreplay-check" and "/x" in found,
            f"read back {entry.application_id}, {found}")


def check_distributed():
    import distributed  # noqa: F401  (pure Python over psutil, msgpack, tornado)
    from distributed.protocol import deserialize, serialize

    a = np.arange(5.0)
    _expect(np.array_equal(deserialize(*serialize(a)), a), "serialise round trip")


def check_imports():
    """The other compiled dependencies: an import each (those in OPTIONAL if installed)."""
    import importlib
    import importlib.util

    import matplotlib

    matplotlib.use("Agg")
    for name in ("matplotlib.backends.backend_agg", "mapbox_earcut", "markupsafe", "pandas",
                 "pyarrow.parquet", "pydantic_core", "scipy.linalg", "scipy.spatial"):
        importlib.import_module(name)
    for name in OPTIONAL:
        if importlib.util.find_spec(name.partition(".")[0]) is not None:
            importlib.import_module(name)


#: Compiled modules checked when their distribution is installed: vot-trax's ctypes
#: wrapper loads its bundled libtrax.so (which needs libstdc++6, in every Debian).
OPTIONAL = ("trax",)


CHECKS = [
    ("pinocchio", check_pinocchio),
    ("cv2", check_cv2),
    ("pyrender (EGL)", check_pyrender_egl),
    ("numba", check_numba),
    ("rerun", check_rerun),
    ("distributed", check_distributed),
    ("scipy/pandas/pyarrow/matplotlib/...", check_imports),
]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    verbose = "-v" in argv
    failed = []
    for name, check in CHECKS:
        t0 = time.perf_counter()
        try:
            check()
        except Exception as e:  # one line per module, whatever went wrong
            failed.append(_fail_line(name, e))
        if verbose:
            print(f"check: {name}: {time.perf_counter() - t0:.2f} s", file=sys.stderr)
    for line in failed:
        print(f"setup: {line}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
