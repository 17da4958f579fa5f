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

import inspect
import sys
from dataclasses import replace
from pathlib import Path

from vsreplay.errors import InputError
from vsreplay.replay.entries import (
    DEFAULT_TIMEOUT_S,
    ENTRY_POINT_GROUP,
    OUTPUTS,
    TRACKERS_FILE,
    Capabilities,
    TrackerEntry,
    TrackerSession,
    first_line,
    load_attribute,
    parse_options,
    tracker_config,
)

#: The registry's names: its own, and the entry types of :mod:`vsreplay.replay.entries`.
__all__ = ["BUILTINS", "DEFAULT_FOR", "DEFAULT_TIMEOUT_S", "ENTRY_POINT_GROUP", "OUTPUTS",
           "TRACKERS_FILE", "Capabilities", "TrackerEntry", "TrackerSession", "known_names",
           "list_trackers", "make_tracker_factory", "parse_options", "plugin_entries",
           "resolve", "split_spec", "tracker_config"]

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
                         f"{first_line(e)}") from None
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
