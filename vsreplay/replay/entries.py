"""A registered tracker: its capabilities, its entry (name, factory, defaults) and a
session of one sequence."""

import hashlib
import importlib
import inspect
import re
import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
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
                         f"{type(e).__name__}: {first_line(e)}") from None
    for name in attr.split("."):
        try:
            obj = getattr(obj, name)
        except AttributeError:
            raise InputError(f"{where}: module {module!r} has no attribute {attr!r}") from None
    if not callable(obj):
        raise InputError(f"{where}: {target} is a {type(obj).__name__}, not a callable "
                         f"factory")
    return obj


def first_line(e):
    text = str(e).strip().splitlines()
    return text[0][:200] if text else ""
