"""Trackers in other processes, over TraX (``vot-trax``): the trackers file and the client.

A trackers file (``trackers.toml``) defines each ``trax:NAME``::

    [trax.mine]
    command = ["{python}", "my_tracker.py"]  # or one string, split like a shell does;
                               # {python}: the interpreter running vsreplay
    cwd = "."                  # the process's working folder, relative to this file
    env = { OMP_NUM_THREADS = "1" }
    region = "polygon"         # or "rectangle": the contour's bounding box
    image = "path"             # a BMP file per frame, or "memory": the pixels in the message
    timeout_s = 30             # per frame, s
    start_timeout_s = 60       # start, handshake and initialisation, s

The process is started once per sequence (or servo run) with its TraX streams on two pipes
(``TRAX_IN``, ``TRAX_OUT``: its stdin and stdout stay free, and go with stderr to a log),
sent the first frame and the initial contour as a polygon, then each frame. A process that
crashes, hangs past its time-out or speaks garbage: its frame is a failure with the reason,
the process is killed (its whole process group) and reaped, and the next initialisation
starts a new one.

Regions cross the protocol in the VOT toolkit's pixel convention (:mod:`vsreplay.dataset.vot`:
pixel centres at integers, as here) and as text of 4 decimals (libtrax's ``%.4f``): a
contour comes back within 5e-5 px of what the tracker computed.
"""

import os
import shlex
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, ValidationError

from vsreplay.dataset.vot import bounding_rectangle, from_vot_px, rectangle_corners, to_vot_px
from vsreplay.errors import InputError
from vsreplay.fileio import read_document
from vsreplay.geometry.polygon import resample_closed
from vsreplay.replay.api import LOST, TRACKING, TrackStep
from vsreplay.replay.entries import TRACKERS_FILE, Capabilities, TrackerEntry, TrackerSession
from vsreplay.synth.spec import _format_error, _Model

#: In a command, the Python interpreter running vsreplay (one with vot-trax installed).
PYTHON = "{python}"
Seconds = Annotated[float, Field(gt=0.0, le=86400.0, allow_inf_nan=False)]


class TraxDefinition(_Model):
    """One ``[trax.NAME]`` table of a trackers file (see the module docstring)."""

    command: list[Annotated[str, Field(min_length=1)]] | Annotated[str, Field(min_length=1)]
    cwd: str = "."
    env: dict[str, str] = Field(default_factory=dict)
    region: Literal["polygon", "rectangle"] = "polygon"
    image: Literal["path", "memory"] = "path"
    timeout_s: Seconds = 30.0
    start_timeout_s: Seconds = 60.0
    description: str = ""


class TraxError(RuntimeError):
    """A tracker process that failed a call: its frame is a failure. ``fatal``: the process
    is gone (killed or exited), the next initialisation starts another."""

    def __init__(self, message, fatal=True):
        super().__init__(message)
        self.fatal = fatal


def default_trackers_file():
    """``trackers.toml`` in the working folder, where there is one."""
    p = Path(TRACKERS_FILE)
    return p if p.is_file() else None


def load_trackers_file(path):
    """``{"trax:NAME": definition data}`` of a trackers file, each definition checked and
    resolved (``command`` a list, ``cwd`` absolute). InputError naming the file and field."""
    path = Path(path)
    doc = read_document(path, "trackers file", kind="toml")
    unknown = sorted(set(doc) - {"trax"})
    if unknown:
        raise InputError(f"{path}: unknown table {unknown[0]!r}; expected [trax.NAME] tables")
    tables = doc.get("trax", {})
    if not isinstance(tables, dict):
        raise InputError(f"{path}: field 'trax': expected tables [trax.NAME]")
    out = {}
    for name, table in tables.items():
        try:
            d = TraxDefinition.model_validate(table)
        except ValidationError as err:
            raise InputError(_format_error(err, f"{path} [trax.{name}]")) from None
        command = shlex.split(d.command) if isinstance(d.command, str) else list(d.command)
        command = [sys.executable if a == PYTHON else a for a in command]
        if not command:
            raise InputError(f"{path} [trax.{name}]: field 'command': expected a program")
        cwd = Path(d.cwd) if Path(d.cwd).is_absolute() else path.resolve().parent / d.cwd
        out[f"trax:{name}"] = {**d.model_dump(), "command": command, "cwd": str(cwd),
                               "file": str(path.resolve())}
    return out


def _definitions(trackers_file, where):
    path = Path(trackers_file) if trackers_file is not None else default_trackers_file()
    if path is None:
        raise InputError(f"{where}: no trackers file; give --trackers-file FILE (or put a "
                         f"{TRACKERS_FILE} in the working folder) with a [trax.NAME] table")
    return load_trackers_file(path), path


def _identity(definition):
    """The sha256 of each argument of the command that is a file (the tracker's script):
    a changed script is another tracker (a sweep recomputes its units)."""
    from vsreplay.fileio import sha256_file

    out = {}
    for arg in definition["command"]:
        p = Path(arg) if Path(arg).is_absolute() else Path(definition["cwd"]) / arg
        if p.is_file() and p.stat().st_size < (256 << 20):
            out[arg] = sha256_file(p)
    return out


def check_command(name, definition, where):
    """InputError if the definition's program cannot be found or its folder is missing."""
    import shutil

    cwd = Path(definition["cwd"])
    if not cwd.is_dir():
        raise InputError(f"{where}: [trax.{name[5:]}] cwd {cwd}: no such folder")
    program = definition["command"][0]
    found = shutil.which(program, path=os.environ.get("PATH")) if os.sep not in program \
        else (program if os.access(cwd / program, os.X_OK) else None)
    if found is None:
        raise InputError(f"{where}: [trax.{name[5:]}] command {program!r}: not found (not "
                         f"an executable on PATH or relative to {cwd})")


def make_entry(name, definition):
    """The registry entry of a ``trax:NAME`` definition (as :func:`load_trackers_file`
    gives it)."""
    return TrackerEntry(name, None, definition.get("description") or
                        f"TraX process: {shlex.join(definition['command'])}",
                        Capabilities(output="polygon"),
                        origin=f"trackers file {definition['file']}",
                        timeout_s=definition["timeout_s"], identity=_identity(definition),
                        opener=TraxSession, config=definition)


def entry(name, trackers_file=None, where=None, definitions=None):
    """The registry entry of ``trax:NAME``; InputError if no trackers file defines it."""
    where = where or f"--tracker {name!r}"
    if definitions is not None and name in definitions:
        return make_entry(name, definitions[name])
    defs, path = _definitions(trackers_file, where)
    if name not in defs:
        known = ", ".join(defs) or "none"
        raise InputError(f"{where}: {path} defines no [trax.{name[5:]}]; it defines {known}")
    return make_entry(name, defs[name])


def entries(trackers_file=None):
    """Every tracker of a trackers file (the default one if any; [] without)."""
    path = Path(trackers_file) if trackers_file is not None else default_trackers_file()
    if path is None:
        return []
    return [make_entry(n, d) for n, d in load_trackers_file(path).items()]


# --------------------------------------------------------------------------- the process


def _trax():
    """The ``trax`` package, with vot-trax 4.0.2's client fixed to log nowhere: its
    ``Client(log=False)`` hands ``None`` to ``trax_logger_setup`` (a ctypes
    ``ArgumentError``), and any Python logger is called once per character of every message
    (``bench/bench_trax.py`` shows the cost) and, when the client is collected without
    ``quit()``, from the finaliser (a crash). A NULL logger, as the server side uses, has
    none of this."""
    import trax
    import trax._ctypes
    import trax.client

    setup = trax._ctypes.trax_logger_setup
    if getattr(trax.client.trax_logger_setup, "__wrapped__", None) is not setup:
        def null_if_none(callback, flags, user):
            return setup(trax._ctypes.trax_logger() if callback is None else callback,
                         flags, user)

        null_if_none.__wrapped__ = setup
        trax.client.trax_logger_setup = null_if_none
    return trax


_FAST = {}


def _polygon_layout(trax):
    """ctypes views of libtrax's ``region_container`` (src/region.h: the region's type,
    then a union whose polygon is ``int count; float *x, *y``), checked once against the
    official getter; None where they disagree (the slow, official path is used then)."""
    if "ok" in _FAST:
        return _FAST["layout"]
    import ctypes as C

    class Polygon(C.Structure):
        _fields_ = [("count", C.c_int), ("x", C.POINTER(C.c_float)),
                    ("y", C.POINTER(C.c_float))]

    class Rectangle(C.Structure):
        _fields_ = [("x", C.c_float), ("y", C.c_float), ("width", C.c_float),
                    ("height", C.c_float)]

    class Mask(C.Structure):
        _fields_ = [("x", C.c_int), ("y", C.c_int), ("width", C.c_int), ("height", C.c_int),
                    ("data", C.c_char_p)]

    class Data(C.Union):
        _fields_ = [("rectangle", Rectangle), ("polygon", Polygon), ("mask", Mask),
                    ("special", C.c_int)]

    class Container(C.Structure):
        _fields_ = [("type", C.c_int), ("data", Data)]

    probe = trax.Polygon.create([(1.5, 2.25), (640.125, 3.0), (7.0, 479.75)])
    view = C.cast(probe.reference, C.POINTER(Container)).contents
    try:
        ok = view.data.polygon.count == probe.size() and all(
            (view.data.polygon.x[i], view.data.polygon.y[i]) == probe.get(i) for i in range(3))
    except ValueError:  # a NULL pointer: not this layout
        ok = False
    _FAST.update(ok=ok, layout=Container if ok else None)
    return _FAST["layout"]


def polygon_region(trax, points):
    """A TraX polygon of ``points`` (n, 2): created by libtrax, its coordinate arrays
    filled at once (a vertex at a time through the binding costs 2-4 us each)."""
    import ctypes as C

    pts = np.asarray(points, dtype=np.float64)
    layout = _polygon_layout(trax)
    if layout is None:
        return trax.Polygon.create([(float(u), float(v)) for u, v in pts])
    ptr = trax._ctypes.trax_region_create_polygon(len(pts))
    view = C.cast(ptr, C.POINTER(layout)).contents.data.polygon
    for dst, column in ((view.x, pts[:, 0]), (view.y, pts[:, 1])):
        src = np.ascontiguousarray(column, dtype=np.float32)
        C.memmove(dst, src.ctypes.data, src.nbytes)
    return trax.Region.wrap(C.c_void_p(ptr) if isinstance(ptr, int) else ptr)


def region_vertices(trax, region):
    """The vertices (n, 2), VOT convention, of a TraX polygon or rectangle region; None for
    any other (a special code, a mask)."""
    import ctypes as C

    kind = region.type() if callable(region.type) else region.type
    if kind == trax.Region.RECTANGLE:
        return rectangle_corners(*region.bounds())
    if kind != trax.Region.POLYGON:
        return None
    layout = _polygon_layout(trax)
    if layout is None:
        return np.array([region.get(i) for i in range(region.size())], dtype=np.float64)
    view = C.cast(region.reference, C.POINTER(layout)).contents.data.polygon
    n = view.count
    if n <= 0:
        return np.zeros((0, 2))
    return np.column_stack([np.ctypeslib.as_array(view.x, shape=(n,)),
                            np.ctypeslib.as_array(view.y, shape=(n,))]).astype(np.float64)


class _Process:
    """One tracker process and the TraX client talking to it."""

    def __init__(self, definition, workdir):
        trax = _trax()

        self.definition, self.workdir = definition, workdir
        self.log_path = Path(workdir) / "tracker.log"
        to_tracker = os.pipe()
        from_tracker = os.pipe()
        env = {**os.environ, **definition["env"], "TRAX_IN": str(to_tracker[0]),
               "TRAX_OUT": str(from_tracker[1])}
        with open(self.log_path, "ab") as log:
            try:
                self.proc = subprocess.Popen(
                    definition["command"], cwd=definition["cwd"], env=env,
                    stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                    pass_fds=(to_tracker[0], from_tracker[1]), start_new_session=True)
            except OSError as e:
                for fd in (*to_tracker, *from_tracker):
                    os.close(fd)
                raise TraxError(f"cannot start {definition['command'][0]!r}: "
                                f"{e.strerror or e}") from None
        os.close(to_tracker[0])
        os.close(from_tracker[1])
        self._fds = (to_tracker[1], from_tracker[0])
        self.trax = trax
        try:
            self.client = self._call(
                lambda: trax.client.Client(stream=self._fds,
                                           timeout=definition["start_timeout_s"], log=False),
                definition["start_timeout_s"], "start")
        except BaseException:
            _close_fds(self._fds)
            raise

    def alive(self):
        return self.proc is not None and self.proc.poll() is None

    def _call(self, fn, timeout_s, what):
        """``fn()``; the process killed (TraxError) if it takes longer than ``timeout_s`` or
        if the process fails it."""
        self._expired = False
        timer = threading.Timer(timeout_s, self._expire)
        timer.daemon = True
        timer.start()
        try:
            return fn()
        except Exception as e:  # the protocol's error, or the process gone
            timer.cancel()
            self.kill()
            raise TraxError(self._reason(what, e, timeout_s)) from None
        finally:
            timer.cancel()

    def _expire(self):
        """The watchdog: the call ran out of time."""
        self._expired = True
        self.kill()

    def _reason(self, what, e, timeout_s):
        code = self.proc.returncode
        if self._expired:
            return f"TraX {what}: no answer within {timeout_s:g} s; the process was killed"
        tail = self.log_tail()
        tail = f"; its last output: {tail!r}" if tail else ""
        if code is not None and code != -signal.SIGKILL:
            return f"TraX {what}: the process exited with status {code}{tail}"
        return f"TraX {what}: {type(e).__name__}: {str(e)[:120]}{tail}"

    def log_tail(self, n_chars=160):
        try:
            text = self.log_path.read_bytes()[-4096:].decode("utf-8", "replace")
        except OSError:
            return ""
        lines = [ln for ln in text.splitlines() if ln.strip()]
        return lines[-1][-n_chars:] if lines else ""

    def kill(self):
        """End the process group now and reap the process (no zombie)."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.wait()

    def close(self, quit_timeout_s=2.0):
        """Ask the tracker to quit, then end its process group, reap it, close the pipes."""
        if self.proc is None:
            return
        client, self.client = getattr(self, "client", None), None
        if client is not None and self.alive():
            timer = threading.Timer(quit_timeout_s, self.kill)
            timer.start()
            try:
                client.quit()
            except Exception:  # a tracker that cannot hear it is killed anyway
                pass
            finally:
                timer.cancel()
        del client
        try:
            self.proc.wait(timeout=quit_timeout_s)
        except subprocess.TimeoutExpired:
            pass
        self.kill()
        self.proc = None
        _close_fds(self._fds)


def _close_fds(fds):
    for fd in fds:
        try:
            os.close(fd)
        except OSError:  # already closed by the client's cleanup
            pass


class TraxSession(TrackerSession):
    """The tracker process of one sequence: started at the first initialisation, used by
    every tracker of the session, started anew after it failed (see the module
    docstring)."""

    def __init__(self, entry, fps=25.0, camera=None):
        super().__init__(entry, fps, camera)
        self.definition = dict(entry.config, timeout_s=entry.timeout_s or
                               entry.config["timeout_s"])
        shm = Path("/dev/shm")  # the frames of image = "path" are written and read in memory
        self._workdir = tempfile.mkdtemp(prefix="vsreplay-trax-",
                                         dir=shm if shm.is_dir() and os.access(shm, os.W_OK)
                                         else None)
        self.process = None

    @property
    def timeout_s(self):
        """None: the process's calls have their own time-outs (it is killed), no signal."""
        return None

    def new(self):
        self._close_last()
        self._last = TraxTracker(self)
        return self._last

    def connect(self):
        """The live process (a new one if there is none or it died)."""
        if self.process is not None and not self.process.alive():
            self.process.close()
            self.process = None
        if self.process is None:
            self.process = _Process(self.definition, self._workdir)
        return self.process

    def close(self):
        super().close()
        if self.process is not None:
            self.process.close()
            self.process = None
        if self._workdir is not None:
            import shutil

            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None


class TraxTracker:
    """A :class:`~vsreplay.replay.api.Tracker` whose work is done by the session's process.

    Its step time (the runner's) is the round trip; ``timings_ms`` says how much of it was
    spent preparing the image (``image``), waiting for the answer (``roundtrip``) and, where
    the tracker reports it in property ``time_ms``, its own step (``tracker``). Properties
    ``homography`` (9 numbers), ``status`` (``lost``), ``nis`` and ``dof``, ``iterations``
    and ``constrained`` are read into the step (see
    :func:`vsreplay.replay.trax_server.step_properties`).
    """

    def __init__(self, session):
        self.session = session
        self.name = session.entry.name
        self.n = None

    def init(self, image, contour_px):
        contour = np.asarray(contour_px, dtype=np.float64)
        self.n = len(contour)
        proc = self.session.connect()
        d = self.session.definition
        region = self._region(contour)
        t_img = self._image(image, proc)
        # the contour at full precision too (a vsreplay server starts from it; the polygon
        # has 4 decimals)
        props = {"vsreplay.contour": ",".join(repr(float(x)) for x in contour.ravel())}
        proc._call(lambda: proc.client.initialize({"color": t_img}, [(region, props)], {}),
                   d["start_timeout_s"], "initialize")

    def track(self, image):
        proc = self.session.process
        if proc is None or not proc.alive():
            raise TraxError("TraX frame: the process is gone")
        d = self.session.definition
        t0 = time.perf_counter()
        t_img = self._image(image, proc)
        t1 = time.perf_counter()
        objects, _ = proc._call(lambda: proc.client.frame({"color": t_img}, {}, []),
                                d["timeout_s"], "frame")
        t2 = time.perf_counter()
        timings = {"image": 1e3 * (t1 - t0), "roundtrip": 1e3 * (t2 - t1)}
        if not objects:
            return TrackStep(None, None, LOST, timings_ms=timings)
        region, props = objects[0]
        props = props if hasattr(props, "get") else {}
        own = _float(props.get("time_ms"))
        if own is not None:
            timings["tracker"] = own
        contour = self._contour(region)
        lost = contour is None or props.get("status") == LOST
        nis, dof = _float(props.get("nis")), _int(props.get("dof"))
        return TrackStep(contour, _homography(props.get("homography")),
                         LOST if lost else TRACKING, iterations=_int(props.get("iterations")) or 0,
                         nis=nis, dof=dof if nis is not None else None,
                         constrained=_int(props.get("constrained")), timings_ms=timings,
                         lost_reason=_reason_text(props.get("lost_reason")) if lost else None)

    # ------------------------------------------------------------------ conversions
    def _region(self, contour):
        trax = self.session.process.trax
        vot = to_vot_px(contour)
        if self.session.definition["region"] == "rectangle":
            return trax.Rectangle.create(*bounding_rectangle(vot))
        return polygon_region(trax, vot)

    def _contour(self, region):
        """The contour (n, 2) px of a returned region, or None (an empty or special one)."""
        pts = region_vertices(self.session.process.trax, region)
        if pts is None or len(pts) < 3 or not np.all(np.isfinite(pts)):
            return None
        pts = from_vot_px(pts)
        return pts if len(pts) == self.n else resample_closed(pts, self.n)

    def _image(self, image, proc):
        trax = proc.trax
        img = np.ascontiguousarray(image)
        if self.session.definition["image"] == "memory":
            return trax.MemoryImage.create(img)
        import cv2

        # BMP: lossless, uncompressed (a PNG costs 5-10x more to write), read by every image
        # library; one file, rewritten each frame (the tracker has read it when it answers)
        path = Path(proc.workdir) / "frame.bmp"
        bgr = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        if not cv2.imwrite(str(path), bgr):
            raise TraxError(f"TraX frame: cannot write {path}", fatal=False)
        return trax.FileImage.create(str(path))


def _homography(text):
    """A ``homography`` property (9 numbers, row-major) as (3, 3), or None."""
    if not text:
        return None
    try:
        H = np.array([float(x) for x in str(text).split(",")], dtype=np.float64)
    except ValueError:
        return None
    return H.reshape(3, 3) if H.shape == (9,) and np.all(np.isfinite(H)) else None


def _int(text):
    try:
        return int(text)
    except (TypeError, ValueError):
        return None


def _float(text):
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def _reason_text(text, limit=40):
    """A TraX tracker's ``lost_reason`` property as one line of at most ``limit``
    printable characters, or None."""
    lines = str(text).splitlines() if text is not None else []
    line = "".join(ch for ch in lines[0] if ch.isprintable()) if lines else ""
    return line[:limit] or None
