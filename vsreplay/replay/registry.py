"""The tracker registry: every tracker, built in or brought in, under one name.

A tracker is named on the command line, in sweep specs and in servo sources by one string:

- a built-in name (:data:`BUILTINS`): ``seed``, ``ecc``, ``klt``, ``orb``, ``sift``,
  ``dots``;
- the name of an entry point in group ``vsreplay.trackers`` of an installed package;
- ``package.module:Factory``: a Python factory (imported from the working folder too);
- ``trax:NAME``: a tracker process speaking TraX, defined in a trackers file
  (:mod:`vsreplay.replay.trax_client`).

Any of them may carry options, ``NAME?key=value&key=value``: each value is read as a TOML
value (a word that is not one is a string) and passed to the factory as a keyword argument
over the entry's defaults. A factory that has a parameter named ``fps`` or ``camera`` gets
the sequence's frame rate (Hz) and its :class:`~vsreplay.geometry.camera.PinholeCamera`
(K and image size; None for an image folder).
"""

import hashlib
import importlib
import inspect
import re
import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from vsreplay.errors import InputError

#: What a tracker's ``contour_px`` holds.
OUTPUTS = {
    "contour": "the contour's samples, sample i following sample i of the initial contour",
    "polygon": "a polygon of any vertex count, resampled to the contour's samples "
               "(one of exactly as many vertices as samples is taken sample for sample)",
    "points": "the dots of a point target (servo: rendered point targets)",
}

#: The trackers file read by default: this name in the working folder.
TRACKERS_FILE = "trackers.toml"
#: Entry-point group of installed tracker plug-ins.
ENTRY_POINT_GROUP = "vsreplay.trackers"
#: Per-frame time limit of a brought-in tracker (plug-in or TraX process) unless it says, s.
DEFAULT_TIMEOUT_S = 30.0
_LABEL_CHARS = re.compile(r"[^A-Za-z0-9._=+-]+")
_MAX_LABEL = 80


@dataclass(frozen=True)
class Capabilities:
    """What a tracker reports and needs.

    Attributes
    ----------
    output : {"contour", "polygon", "points"}
        See :data:`OUTPUTS`.
    colour : bool
        It needs colour frames (refused on a gray dataset).
    covariance : bool
        It reports a filter covariance and has ``shape_error(true_contour_px, step) ->
        (nees, dof)`` (the scorer then records NEES).
    homography : bool
        It reports a homography (initial image -> current).
    timed : bool
        Its step time is its own (False for results played back from a file).
    """

    output: str = "contour"
    colour: bool = False
    covariance: bool = False
    homography: bool = False
    timed: bool = True

    @classmethod
    def of(cls, data, where):
        """Capabilities from a dict or a Capabilities (None: the defaults); InputError
        naming ``where`` on an unknown key or value."""
        if data is None or isinstance(data, cls):
            return data or cls()
        if not isinstance(data, Mapping):
            raise InputError(f"{where}: capabilities: expected a table, found "
                             f"{type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"{where}: capabilities: unknown key {unknown[0]!r}; known: "
                             f"{', '.join(sorted(known))}")
        out = cls(**data)
        if out.output not in OUTPUTS:
            raise InputError(f"{where}: capabilities.output: expected one of "
                             f"{', '.join(OUTPUTS)}, found {out.output!r}")
        for f in ("colour", "covariance", "homography", "timed"):
            if not isinstance(getattr(out, f), bool):
                raise InputError(f"{where}: capabilities.{f}: expected true or false, found "
                                 f"{getattr(out, f)!r}")
        return out

    def summary(self):
        """A few words for listings: ``contour, homography, covariance``."""
        extra = [n for n in ("homography", "covariance", "colour") if getattr(self, n)]
        return ", ".join([self.output, *extra]) + ("" if self.timed else ", untimed")


@dataclass(frozen=True)
class TrackerEntry:
    """One registered tracker.

    Attributes
    ----------
    name : str
        How it is named (without options): ``seed``, ``trax:NAME``, ``pkg.mod:Factory``.
    factory : str or callable
        ``"module:attribute"`` (imported on first use) or the factory itself; called with
        the options as keyword arguments (and ``fps``, ``camera`` where it takes them).
    description : str
    capabilities : Capabilities
    defaults : mapping
        Options the factory gets unless the name's options override them.
    options : mapping
        The options given with the name (``NAME?key=value``).
    origin : str
        Where it comes from: "built-in", an entry point, a module, a trackers file, a
        results file.
    timeout_s : float or None
        Per-frame time limit, s (None: none).
    identity : mapping
        What besides name and options decides its outputs (a module file's sha256, a
        distribution's version): part of a sweep unit's key.
    opener : callable or None
        For a tracker process: ``opener(entry, fps, camera) -> session`` (see
        :class:`TrackerSession`); None for an in-process factory.
    config : mapping or None
        The configuration a run records (None: read off the first tracker made).
    """

    name: str
    factory: object
    description: str = ""
    capabilities: Capabilities = field(default_factory=Capabilities)
    defaults: Mapping = field(default_factory=dict)
    options: Mapping = field(default_factory=dict)
    origin: str = "a Python factory"
    timeout_s: float | None = None
    identity: Mapping = field(default_factory=dict)
    opener: Callable | None = None
    config: Mapping | None = None

    @property
    def spec(self):
        """The full name, options included (canonical: keys sorted)."""
        if not self.options:
            return self.name
        return self.name + "?" + "&".join(f"{k}={_option_text(v)}"
                                          for k, v in sorted(self.options.items()))

    @property
    def label(self):
        """A file-name-safe form of :attr:`spec`: the run folder's name."""
        text = _LABEL_CHARS.sub("-", self.spec.replace(":", "-")).strip("-.") or "tracker"
        if len(text) > _MAX_LABEL:
            digest = hashlib.sha256(self.spec.encode()).hexdigest()[:8]
            text = f"{text[:_MAX_LABEL - 9]}-{digest}"
        return text

    def keyed(self):
        """What names this tracker's outputs in a sweep's unit key."""
        return {"spec": self.spec, "identity": dict(self.identity)}

    def load(self):
        """The factory callable (imported if given by name); InputError if it cannot be."""
        if callable(self.factory):
            return self.factory
        return load_attribute(self.factory, f"tracker {self.name!r}")

    def make(self, fps=25.0, camera=None):
        """A new tracker: the factory called with the defaults, the options, and ``fps`` and
        ``camera`` where it takes them."""
        factory = self.load()
        kwargs = {**self.defaults, **self.options}
        kwargs.update(_context(factory, fps=fps, camera=camera))
        return factory(**kwargs)

    def session(self, fps=25.0, camera=None):
        """A :class:`TrackerSession` for one sequence or servo run."""
        if self.opener is not None:
            return self.opener(self, fps, camera)
        return TrackerSession(self, fps, camera)


class TrackerSession:
    """The trackers of one sequence: :meth:`new` makes one for each (re-)initialisation;
    :meth:`close` ends whatever they hold (a context manager too).

    Parameters
    ----------
    entry : TrackerEntry
    fps : float
        Frame rate of the sequence, Hz.
    camera : PinholeCamera or None
    """

    def __init__(self, entry, fps=25.0, camera=None):
        self.entry, self.fps, self.camera = entry, fps, camera
        self._last = None
        self._config = None if entry.config is None else dict(entry.config)

    @property
    def capabilities(self):
        return self.entry.capabilities

    @property
    def timeout_s(self):
        return self.entry.timeout_s

    def new(self):
        """A fresh tracker; the previous one of this session is closed."""
        self._close_last()
        self._last = self.entry.make(self.fps, self.camera)
        if self._config is None:
            self._config = tracker_config(self._last)
        return self._last

    def config(self):
        """The configuration of the first tracker made (its ``cfg`` dataclass, else its
        plain attributes), before it was started; {} if none was made."""
        return dict(self._config or {})

    def _close_last(self):
        close = getattr(self._last, "close", None)
        self._last = None
        if callable(close):
            close()

    def close(self):
        self._close_last()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def tracker_config(tracker):
    """A tracker's settings as JSON-ready data: its ``cfg`` dataclass, else its attributes
    that are numbers, strings or booleans."""
    from dataclasses import asdict, is_dataclass

    cfg = getattr(tracker, "cfg", None)
    if cfg is not None and is_dataclass(cfg):
        return asdict(cfg)
    return {k: v for k, v in getattr(tracker, "__dict__", {}).items()
            if isinstance(v, int | float | str | bool)}


def _context(factory, **context):
    """The members of ``context`` that ``factory`` names as parameters."""
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):  # a builtin without a signature: nothing to give
        return {}
    return {k: v for k, v in context.items() if k in params}


def _option_text(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str) and _toml_value(value) != value:
        return f'"{value}"'
    if isinstance(value, list | tuple):
        return "[" + ",".join(_option_text(v) for v in value) + "]"
    return str(value)


def _toml_value(text):
    """``text`` as a TOML value; the text itself when it is not one (a bare word)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_options(text, where):
    """``key=value&key=value`` -> dict (values read as TOML; bare words as strings)."""
    out = {}
    for part in filter(None, text.split("&")):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise InputError(f"{where}: option {part!r}: expected key=value with a Python "
                             f"name as the key")
        if key in out:
            raise InputError(f"{where}: option {key!r} given twice")
        out[key] = _toml_value(value.strip())
    return out


def load_attribute(target, where, app_dir=None):
    """The object ``module:attr`` names (``attr`` may be dotted); the working folder (or
    ``app_dir``) is searched first, as ``python -m`` does. InputError on any failure."""
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise InputError(f"{where}: expected package.module:Factory, found {target!r}")
    folder = str(Path(app_dir or ".").resolve())
    if folder not in sys.path:
        sys.path.insert(0, folder)
    try:
        obj = importlib.import_module(module)
    except Exception as e:  # an import error, or anything the module raises
        raise InputError(f"{where}: cannot import module {module!r}: "
                         f"{type(e).__name__}: {_first_line(e)}") from None
    for name in attr.split("."):
        try:
            obj = getattr(obj, name)
        except AttributeError:
            raise InputError(f"{where}: module {module!r} has no attribute {attr!r}") from None
    if not callable(obj):
        raise InputError(f"{where}: {target} is a {type(obj).__name__}, not a callable "
                         f"factory")
    return obj


def _first_line(e):
    text = str(e).strip().splitlines()
    return text[0][:200] if text else ""


# --------------------------------------------------------------------------- built in

BUILTINS = {e.name: e for e in (
    TrackerEntry("seed", "vsreplay.replay.shape_tracker:seed_tracker",
                 "the seed paper's contour tracker: Kalman filter in affine shape space, "
                 "edge search along the normals, perspective matching (a homography)",
                 Capabilities(covariance=True, homography=True), origin="built-in"),
    TrackerEntry("ecc", "vsreplay.replay.baselines:EccTracker",
                 "OpenCV's ECC: the target's pixels aligned by a homography (pyramid)",
                 Capabilities(homography=True), origin="built-in"),
    TrackerEntry("klt", "vsreplay.replay.baselines:KltTracker",
                 "Lucas-Kanade corners inside the target, a RANSAC homography",
                 Capabilities(homography=True), origin="built-in"),
    TrackerEntry("orb", "vsreplay.replay.baselines:FeatureTracker",
                 "ORB features matched to the first frame, a RANSAC homography",
                 Capabilities(homography=True), origin="built-in"),
    TrackerEntry("sift", "vsreplay.replay.baselines:SiftTracker",
                 "SIFT features matched to the first frame, a RANSAC homography",
                 Capabilities(homography=True), origin="built-in"),
    TrackerEntry("dots", "vsreplay.replay.dots:DotTracker",
                 "dark dots of a point target, each followed in a window (like ViSP's vpDot)",
                 Capabilities(output="points"), origin="built-in"),
)}
#: The tracker a rendered servo source uses on a target of each kind.
DEFAULT_FOR = {"contour": "seed", "points": "dots"}


# --------------------------------------------------------------------------- plug-ins


def _entry_points():
    from importlib.metadata import entry_points

    return list(entry_points(group=ENTRY_POINT_GROUP))


def plugin_entries():
    """The trackers of installed packages (entry points of :data:`ENTRY_POINT_GROUP`),
    each with ``origin`` naming its distribution; names of built-ins are skipped."""
    out = {}
    for ep in _entry_points():
        if ep.name in BUILTINS or ep.name in out:
            continue
        dist = getattr(ep, "dist", None)
        version = getattr(dist, "version", None)
        origin = f"entry point of {dist.name} {version}" if dist is not None else \
            "entry point"
        out[ep.name] = TrackerEntry(ep.name, ep.value, "", origin=origin,
                                    timeout_s=DEFAULT_TIMEOUT_S,
                                    identity={"entry_point": ep.value,
                                              "distribution": None if dist is None
                                              else dist.name, "version": version})
    return out


def _described(entry, where):
    """``entry`` with the description and capabilities its factory declares (attributes
    ``capabilities`` (a table) and ``description``, else the docstring's first line)."""
    factory = entry.load()
    caps = Capabilities.of(getattr(factory, "capabilities", None), where)
    desc = getattr(factory, "description", None) or (inspect.getdoc(factory) or "")
    desc = desc.strip().splitlines()[0] if desc.strip() else ""
    return replace(entry, capabilities=caps, description=entry.description or desc)


def _module_entry(target, where, app_dir=None):
    module = target.partition(":")[0]
    factory = load_attribute(target, where, app_dir)
    mod = sys.modules.get(module)
    source = getattr(mod, "__file__", None)
    identity = {"module": module}
    if source and Path(source).is_file():
        from vsreplay.fileio import sha256_file

        identity["sha256"] = sha256_file(source)
        identity["path"] = str(Path(source).resolve())
    return TrackerEntry(target, factory, "", origin=f"module {module} ({source or 'built in'})",
                        timeout_s=DEFAULT_TIMEOUT_S, identity=identity)


def split_spec(text):
    """``(name, options text)`` of ``NAME?key=value...``."""
    name, _, options = text.partition("?")
    return name.strip(), options


def resolve(text, trackers_file=None, check=True, definitions=None, app_dir=None,
            timeout_s=None, where=None):
    """The :class:`TrackerEntry` a tracker name stands for.

    Parameters
    ----------
    text : str
        ``NAME[?key=value&...]`` (see the module docstring).
    trackers_file : path, optional
        The file defining ``trax:`` trackers (default: ``trackers.toml`` in the working
        folder, where one exists).
    check : bool
        Build one tracker now, so that bad options fail before any work (for a TraX
        tracker: check its definition; its process starts per sequence).
    definitions : mapping, optional
        ``trax:`` definitions given as data (``{"trax:NAME": table}``: a sweep's worker),
        instead of a trackers file.
    app_dir : path, optional
        Where ``module:Factory`` is imported from first (default: the working folder).
    timeout_s : float, optional
        The per-frame time limit instead of the entry's (s).
    where : str, optional
        How messages name it (default ``--tracker 'TEXT'``).

    Raises
    ------
    InputError
        An unknown name, a module that cannot be imported, a bad option.
    """
    name, opts = split_spec(text)
    where = where or f"--tracker {text!r}"
    if not name:
        raise InputError(f"{where}: expected a tracker name")
    options = parse_options(opts, where)
    if name.startswith("trax:"):
        from vsreplay.replay import trax_client

        entry = trax_client.entry(name, trackers_file, where, definitions)
    elif name in BUILTINS:
        entry = BUILTINS[name]
    elif ":" in name:
        entry = _described(_module_entry(name, where, app_dir), where)
    else:
        plugins = plugin_entries()
        if name not in plugins:
            raise InputError(f"{where}: no such tracker; known: {', '.join(known_names())} "
                             f"(or package.module:Factory, or trax:NAME from a trackers "
                             f"file)")
        entry = _described(plugins[name], where)
    entry = replace(entry, options=options)
    if timeout_s is not None:
        entry = replace(entry, timeout_s=float(timeout_s))
    if check:
        _check_builds(entry, where)
    return entry


def _check_builds(entry, where):
    """Build one tracker of ``entry`` (not a TraX process: its program must exist): its
    options must fit."""
    if entry.opener is not None:
        from vsreplay.replay import trax_client

        trax_client.check_command(entry.name, entry.config, where)
        return
    try:
        tracker = entry.make()
    except InputError:
        raise
    except Exception as e:  # the factory refused the options, or failed
        raise InputError(f"{where}: the factory raised {type(e).__name__}: "
                         f"{_first_line(e)}") from None
    close = getattr(tracker, "close", None)
    if callable(close):
        close()
    if entry.capabilities.output != "points":
        for method in ("init", "track"):
            if not callable(getattr(tracker, method, None)):
                raise InputError(f"{where}: the factory returned a {type(tracker).__name__} "
                                 f"without a {method}() method (see docs/trackers.md)")


def known_names():
    """The names of the built-in and installed trackers."""
    return [*BUILTINS, *sorted(plugin_entries())]


def list_trackers(trackers_file=None):
    """Every tracker that can be named without a module path: built-ins, installed
    plug-ins and the trackers file's TraX trackers (its entries described, unstarted)."""
    out = list(BUILTINS.values())
    for entry in plugin_entries().values():
        try:
            out.append(_described(entry, f"entry point {entry.name!r}"))
        except InputError as e:  # listed with the reason it cannot be used
            out.append(replace(entry, description=f"(cannot be loaded: {e})"))
    if trackers_file is not None or Path(TRACKERS_FILE).is_file():
        from vsreplay.replay import trax_client

        out += trax_client.entries(trackers_file)
    return out


def make_tracker_factory(name, fps=25.0, camera=None):
    """A zero-argument factory of the tracker called ``name`` (tests and benchmarks)."""
    entry = resolve(name, check=False)
    return lambda: entry.make(fps, camera)
