"""Regression gate: check run summaries against thresholds from a TOML file.

A gate configuration::

    [metrics.contour_error_mean_px]
    max = 0.5            # absolute: value <= 0.5
    [metrics.failures_per_100_frames]
    max = 0.0
    [metrics."precision_at_2px"]
    min = 0.99           # value >= 0.99
    [metrics.time_median_ms]
    max_relative = 1.5   # value <= 1.5 x the baseline run's value

Every metric is a summary metric of :data:`vsreplay.replay.metrics.UNITS`; the keys
are ``max``, ``min``, ``max_relative`` and ``min_relative`` (numbers).

Sweep folders are gated by a ``[sweep]`` part, on the statistics over sequences::

    [sweep]
    trackers = ["seed"]            # the trackers the metric thresholds apply to (default all)
    [sweep.metrics.contour_error_mean_px]
    max_mean = 1.5                 # the tracker's mean over sequences
    max_upper = 2.0                # the upper end of its 95 % interval
    [sweep.metrics.precision_at_2px]
    min_lower = 0.5                # the lower end of its 95 % interval
    [[sweep.not_worse]]            # tracker a not worse than b by more than the margin
    a = "seed"                     # (one-sided paired bootstrap bound of mean(a - b))
    b = "ecc"
    metric = "failures_per_100_frames"
    margin = 5.0

A sampled servo sweep (``samples``) is gated by ``[sweep.servo]`` on each law's trials
(the counted ones: valid starts)::

    [sweep.servo]
    laws = ["pose-fp"]             # the laws the rates apply to (default all)
    min_success_rate = 0.9         # converged / counted trials
    min_success_lower = 0.85       # the lower end of its exact 95 % interval
    max_out_of_view_rate = 0.05    # a feature left the image
    max_out_of_view_upper = 0.1    # the upper end of its exact 95 % interval
    [[sweep.servo.not_worse]]      # law a's success rate not below b's by more than the
    a = "pose-fp"                  # margin (one-sided 95 % bound on the same initial poses)
    b = "pbvs"
    margin = 0.02

A metric whose
value is missing or None (not computable on that run) fails its checks. Results are
written as Markdown or JUnit XML (one testcase per check) by
:mod:`vsreplay.reports.gate_output`. The CLI maps a passed gate to exit status 0, a failed one to 1
and bad input (an :class:`~vsreplay.errors.InputError`) to 2.
"""

import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from vsreplay.errors import InputError
from vsreplay.fileio import read_document
from vsreplay.replay import metrics
from vsreplay.replay.runfolder import read_run as _read_tracking_run
from vsreplay.servo import metrics as servo_metrics
from vsreplay.servo.runs import is_servo_run, read_servo_run

#: Every metric a gate may name: the tracking scorecard's and the servo runs'.
KNOWN = {**metrics.UNITS, **servo_metrics.UNITS}


def read_run(path):
    """A tracking or a servo run folder: ``(run dict, per-frame or per-step table)``."""
    return read_servo_run(path) if is_servo_run(path) else _read_tracking_run(path)

__all__ = ["KINDS", "Check", "GateConfig", "GateResult", "Threshold", "load_gate_config",
           "parse_gate_config", "run_gate"]

#: Threshold kinds: name -> (comparison, relative to the baseline).
KINDS = {"max": ("<=", False), "min": (">=", False),
         "max_relative": ("<=", True), "min_relative": (">=", True)}
#: Sweep threshold kinds: name -> (comparison, the statistic compared).
SWEEP_KINDS = {"max_mean": ("<=", "mean"), "min_mean": (">=", "mean"),
               "max_upper": ("<=", "high"), "min_lower": (">=", "low")}


@dataclass(frozen=True)
class Threshold:
    """One threshold of the configuration: ``metric`` ``kind`` ``limit``."""

    metric: str
    kind: str
    limit: float

    @property
    def relative(self):
        return KINDS[self.kind][1]

    @property
    def op(self):
        return KINDS[self.kind][0]


@dataclass(frozen=True)
class NotWorse:
    """``[[sweep.not_worse]]``: tracker ``a`` not worse than ``b`` on ``metric`` by more
    than ``margin`` (the metric's unit)."""

    a: str
    b: str
    metric: str
    margin: float


#: ``[sweep.servo]`` rate checks: (comparison, outcome, statistic of its rate).
SERVO_KINDS = {"min_success_rate": (">=", "converged", "rate"),
               "min_success_lower": (">=", "converged", "low"),
               "max_out_of_view_rate": ("<=", "out_of_view", "rate"),
               "max_out_of_view_upper": ("<=", "out_of_view", "high")}


@dataclass(frozen=True)
class ServoGate:
    """The ``[sweep.servo]`` part: rate checks per law, ``not_worse`` between laws (their
    ``metric`` is "success_rate", ``margin`` a fraction)."""

    checks: tuple[tuple[str, float], ...] = ()
    not_worse: tuple[NotWorse, ...] = ()
    laws: tuple[str, ...] | None = None


@dataclass(frozen=True)
class SweepGate:
    """The ``[sweep]`` part of a configuration."""

    thresholds: tuple[Threshold, ...] = ()
    not_worse: tuple[NotWorse, ...] = ()
    trackers: tuple[str, ...] | None = None
    servo: ServoGate | None = None


@dataclass(frozen=True)
class GateConfig:
    """A loaded gate configuration: its file and its thresholds in file order."""

    path: Path | None
    thresholds: tuple[Threshold, ...]
    not_computable: str = "fail"
    sweep: SweepGate | None = None

    @property
    def needs_baseline(self):
        return any(t.relative for t in self.thresholds)


@dataclass(frozen=True)
class Check:
    """The outcome of one threshold on one run.

    Attributes
    ----------
    metric, kind : str
    limit : float
        The number in the configuration (a factor for a relative kind).
    threshold : float or None
        The bound the value was compared with (``limit`` x the baseline's value for a
        relative kind; None when the baseline has no value).
    value : float or None
        The run's value (None when missing or not computable).
    unit : str
    passed : bool
    message : str
        One line saying what was compared and the outcome.
    run : str
        The run folder; ``tracker`` and ``dataset`` (scenario) name it.
    baseline_value : float or None
    """

    metric: str
    kind: str
    limit: float
    threshold: float | None
    value: float | None
    unit: str
    passed: bool
    message: str
    run: str
    tracker: str
    dataset: str
    baseline: str | None = None
    baseline_value: float | None = None
    computable: bool = True

    @property
    def mark(self):
        """``PASS``, ``FAIL`` or ``N/A`` (not computable: passed or failed as configured)."""
        return "N/A" if not self.computable else ("PASS" if self.passed else "FAIL")

    @property
    def name(self):
        """The check's name: ``metric kind limit`` (e.g. ``time_median_ms max_relative 1.5``)."""
        return f"{self.metric} {self.kind} {_num(self.limit)}"

    @property
    def threshold_text(self):
        """The requirement, e.g. ``<= 0.5`` or ``<= 5.85 (1.5 x baseline)``."""
        if self.kind == "not_worse":
            return f"mean(a - b) within {_num(self.limit)} (one-sided 95 % bound)"
        op, relative = KINDS.get(self.kind) or ((SWEEP_KINDS.get(self.kind)
                                                 or SERVO_KINDS[self.kind])[0], False)
        op = _SHOWN[op][0]
        if not relative:
            return f"{op} {_num(self.threshold)}"
        if self.threshold is None:
            return f"{op} {_num(self.limit)} x baseline (no value)"
        return f"{op} {_num(self.threshold)} ({_num(self.limit)} x baseline)"


@dataclass(frozen=True)
class GateResult:
    """All checks of a gate; ``passed`` when every check passed."""

    checks: tuple[Check, ...]
    config: Path | None = None
    runs: tuple[str, ...] = field(default=())

    @property
    def passed(self):
        return all(c.passed for c in self.checks)

    @property
    def failed(self):
        return tuple(c for c in self.checks if not c.passed)

    @property
    def exit_code(self):
        """The CLI's exit status: 0 passed, 1 failed."""
        return 0 if self.passed else 1


# --------------------------------------------------------------------------- config


def _is_number(x):
    return isinstance(x, int | float) and not isinstance(x, bool)


def load_gate_config(path):
    """Read a gate configuration TOML file.

    Returns
    -------
    GateConfig

    Raises
    ------
    InputError
        Naming the file and the field: unreadable or invalid TOML, a key other than
        ``[metrics]`` at the top, an unknown metric, an unknown threshold key, a value
        that is not a finite number, a negative relative factor, ``min`` above ``max``,
        no threshold at all.
    """
    path = Path(path)
    data = read_document(path, "the gate configuration", kind="toml")
    return parse_gate_config(data, path)


def parse_gate_config(data, path=None):
    """Check an already parsed configuration (a dict); see :func:`load_gate_config`."""
    where = str(path) if path is not None else "gate configuration"
    extra = sorted(set(data) - {"metrics", "gate", "sweep"})
    if extra:
        raise InputError(f"{where}: unknown top-level field {extra[0]!r}; expected "
                         f"[metrics.NAME] tables, an optional [gate] table and an optional "
                         f"[sweep] part")
    sweep = _parse_sweep_gate(data["sweep"], where) if "sweep" in data else None
    options = data.get("gate", {})
    if not isinstance(options, dict) or set(options) - {"not_computable"}:
        raise InputError(f"{where}: field 'gate': expected a table with only "
                         f"'not_computable', found {options!r}")
    not_computable = options.get("not_computable", "fail")
    if not_computable not in ("fail", "pass"):
        raise InputError(f"{where}: field 'gate.not_computable': expected \"fail\" or "
                         f"\"pass\", found {not_computable!r}")
    table = data.get("metrics")
    if table is None and sweep is not None:
        return GateConfig(path if path is None else Path(path), (), not_computable, sweep)
    if table is None:
        raise InputError(f"{where}: field 'metrics' missing; expected [metrics.NAME] tables "
                         f"with max, min, max_relative or min_relative")
    if not isinstance(table, dict):
        raise InputError(f"{where}: field 'metrics': expected a table, found "
                         f"{_type(table)}")
    thresholds = []
    for metric, spec in table.items():
        field_ = f"metrics.{_key(metric)}"
        if metric not in KNOWN:
            near = _closest(metric, KNOWN)
            hint = f"; did you mean {near!r}?" if near else ""
            raise InputError(f"{where}: field '{field_}': unknown metric {metric!r}{hint} "
                             "(the metrics are listed in docs/metrics.md, "
                             "'The metrics a gate may name')")
        if not isinstance(spec, dict):
            raise InputError(f"{where}: field '{field_}': expected a table of thresholds "
                             f"(max, min, max_relative, min_relative), found {_type(spec)}")
        if not spec:
            raise InputError(f"{where}: field '{field_}': expected at least one of "
                             f"{', '.join(KINDS)}, found an empty table")
        for kind, limit in spec.items():
            f = f"{field_}.{_key(kind)}"
            if kind not in KINDS:
                raise InputError(f"{where}: field '{f}': unknown key {kind!r}; expected "
                                 f"one of {', '.join(KINDS)}")
            if not _is_number(limit) or not math.isfinite(limit):
                raise InputError(f"{where}: field '{f}': expected a finite number, found "
                                 f"{_type(limit)} {limit!r}")
            if KINDS[kind][1] and limit < 0:
                raise InputError(f"{where}: field '{f}': expected a factor >= 0 (of the "
                                 f"baseline's value), found {limit!r}")
            thresholds.append(Threshold(metric, kind, float(limit)))
        if "min" in spec and "max" in spec and spec["min"] > spec["max"]:
            raise InputError(f"{where}: field '{field_}': min {spec['min']!r} is above max "
                             f"{spec['max']!r}; no value can pass")
    if not thresholds:
        raise InputError(f"{where}: field 'metrics': expected at least one "
                         f"[metrics.NAME] table, found none")
    return GateConfig(path if path is None else Path(path), tuple(thresholds), not_computable,
                      sweep)


def _parse_sweep_gate(part, where):
    """The ``[sweep]`` part (see the module docstring)."""
    from vsreplay.sweeps.summary import HEADLINE

    if not isinstance(part, dict):
        raise InputError(f"{where}: field 'sweep': expected a table, found {_type(part)}")
    if set(part) - {"metrics", "not_worse", "trackers", "servo"}:
        extra = sorted(set(part) - {"metrics", "not_worse", "trackers", "servo"})
        raise InputError(f"{where}: field 'sweep': unknown key {extra[0]!r}; expected "
                         f"metrics, not_worse, trackers and servo")
    if not isinstance(part.get("metrics", {}), dict):
        raise InputError(f"{where}: field 'sweep.metrics': expected a table of "
                         f"[sweep.metrics.NAME] tables, found {_type(part['metrics'])}")
    if not isinstance(part.get("not_worse", []), list):
        raise InputError(f"{where}: field 'sweep.not_worse': expected [[sweep.not_worse]] "
                         f"entries, found {_type(part['not_worse'])}")
    trackers = _name_list(part, "trackers", where, "sweep.trackers", "tracker")
    thresholds = []
    for metric, spec in (part.get("metrics") or {}).items():
        f = f"sweep.metrics.{_key(metric)}"
        if metric not in HEADLINE:
            raise InputError(f"{where}: field '{f}': a sweep gates the statistics of "
                             f"{', '.join(HEADLINE)}; found {metric!r}")
        if not isinstance(spec, dict) or not spec:
            raise InputError(f"{where}: field '{f}': expected a table of {', '.join(SWEEP_KINDS)}")
        for kind, limit in spec.items():
            if kind not in SWEEP_KINDS:
                raise InputError(f"{where}: field '{f}.{_key(kind)}': unknown key {kind!r}; "
                                 f"expected one of {', '.join(SWEEP_KINDS)}")
            if not _is_number(limit) or not math.isfinite(limit):
                raise InputError(f"{where}: field '{f}.{_key(kind)}': expected a finite "
                                 f"number, found {_type(limit)} {limit!r}")
            thresholds.append(Threshold(metric, kind, float(limit)))
        if "min_mean" in spec and "max_mean" in spec and spec["min_mean"] > spec["max_mean"]:
            raise InputError(f"{where}: field '{f}': min_mean {spec['min_mean']!r} is above "
                             f"max_mean {spec['max_mean']!r}; no value can pass")
    nw = []
    for i, entry in enumerate(part.get("not_worse") or []):
        f = f"sweep.not_worse.{i}"
        if not isinstance(entry, dict) or set(entry) != {"a", "b", "metric", "margin"}:
            raise InputError(f"{where}: field '{f}': expected a, b, metric and margin, found "
                             f"{sorted(entry) if isinstance(entry, dict) else _type(entry)}")
        if not isinstance(entry["metric"], str) or entry["metric"] not in HEADLINE:
            raise InputError(f"{where}: field '{f}.metric': expected one of "
                             f"{', '.join(HEADLINE)}, found {entry['metric']!r}")
        m = entry["margin"]
        if not _is_number(m) or not math.isfinite(m) or m < 0:
            raise InputError(f"{where}: field '{f}.margin': expected a number >= 0, found "
                             f"{m!r}")
        nw.append(NotWorse(str(entry["a"]), str(entry["b"]), entry["metric"], float(m)))
    servo = _parse_servo_gate(part["servo"], where) if "servo" in part else None
    if not thresholds and not nw and servo is None:
        raise InputError(f"{where}: field 'sweep': expected [sweep.metrics.NAME] tables, "
                         f"[[sweep.not_worse]] entries or a [sweep.servo] part, found none")
    return SweepGate(tuple(thresholds), tuple(nw),
                     None if trackers is None else tuple(trackers), servo)


def _name_list(part, key, where, field, what):
    """``part[key]``: None or a list of names; InputError naming ``field`` otherwise."""
    names = part.get(key)
    if names is not None and (not isinstance(names, list) or not all(
            isinstance(x, str) for x in names)):
        raise InputError(f"{where}: field '{field}': expected a list of {what} names, found "
                         f"{names!r}")
    return names


def _parse_servo_gate(part, where):
    """The ``[sweep.servo]`` part (see the module docstring)."""
    f = "sweep.servo"
    if not isinstance(part, dict):
        raise InputError(f"{where}: field '{f}': expected a table, found {_type(part)}")
    known = {*SERVO_KINDS, "laws", "not_worse"}
    if set(part) - known:
        raise InputError(f"{where}: field '{f}': unknown key {sorted(set(part) - known)[0]!r}"
                         f"; expected {', '.join(sorted(known))}")
    laws = _name_list(part, "laws", where, f"{f}.laws", "law")
    checks = []
    for kind in SERVO_KINDS:
        if kind in part:
            v = part[kind]
            if not _is_number(v) or not 0.0 <= v <= 1.0:
                raise InputError(f"{where}: field '{f}.{kind}': expected a fraction in "
                                 f"[0, 1], found {_type(v)} {v!r}")
            checks.append((kind, float(v)))
    nw = []
    entries = part.get("not_worse", [])
    if not isinstance(entries, list):
        raise InputError(f"{where}: field '{f}.not_worse': expected [[{f}.not_worse]] "
                         f"entries, found {_type(entries)}")
    for i, e in enumerate(entries):
        g = f"{f}.not_worse.{i}"
        if not isinstance(e, dict) or set(e) != {"a", "b", "margin"}:
            raise InputError(f"{where}: field '{g}': expected a, b and margin, found "
                             f"{sorted(e) if isinstance(e, dict) else _type(e)}")
        m = e["margin"]
        if not _is_number(m) or not 0.0 <= m <= 1.0:
            raise InputError(f"{where}: field '{g}.margin': expected a fraction in [0, 1], "
                             f"found {m!r}")
        nw.append(NotWorse(str(e["a"]), str(e["b"]), "success_rate", float(m)))
    if not checks and not nw:
        raise InputError(f"{where}: field '{f}': expected one of {', '.join(SERVO_KINDS)} "
                         f"or [[{f}.not_worse]] entries, found none")
    return ServoGate(tuple(checks), tuple(nw), None if laws is None else tuple(laws))


def _key(k):
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else '"' + k.replace('"', '\\"') + '"'


def _type(x):
    return {bool: "a boolean", str: "a string", int: "an integer", float: "a number",
            list: "an array", dict: "a table"}.get(type(x), type(x).__name__)


def _closest(name, names):
    import difflib

    m = difflib.get_close_matches(name, list(names), n=1, cutoff=0.6)
    return m[0] if m else None


# --------------------------------------------------------------------------- gate


def _num(x):
    return "None" if x is None else f"{x:.6g}"


def _nums(value, bound):
    """Both numbers with 6 significant digits, or as many as tell them apart."""
    for digits in (6, 9, 12, 17):
        a, b = f"{value:.{digits}g}", f"{bound:.{digits}g}"
        if a != b or value == bound:
            return a, b
    return a, b


def _summary_value(run, path, metric):
    summary = run.get("summary")
    if not isinstance(summary, dict):
        raise InputError(f"{path / 'run.json'}: field 'summary': expected an object, found "
                         f"{_type(summary)}")
    entry = summary.get(metric)
    if entry is None:
        return None, KNOWN.get(metric, ""), "missing from the run's summary"
    if not isinstance(entry, dict) or "value" not in entry:
        raise InputError(f"{path / 'run.json'}: field 'summary.{metric}': expected an "
                         f"object with 'value' and 'unit', found {entry!r}")
    v = entry["value"]
    unit = entry.get("unit") or KNOWN.get(metric, "")
    if isinstance(v, bool) and KNOWN.get(metric) == "bool":
        v = float(v)  # converged: 1 or 0
    if v is None:
        return None, unit, "None (not computable on this run)"
    if not _is_number(v):
        raise InputError(f"{path / 'run.json'}: field 'summary.{metric}.value': expected a "
                         f"number or null, found {_type(v)} {v!r}")
    if not math.isfinite(v):
        return None, unit, f"{v} (not a finite number)"
    return float(v), unit, None


def _names(run):
    if run.get("kind") == "servo":
        law = run.get("law")
        return (str(law.get("name", "?")) if isinstance(law, dict) else "?",
                str(run.get("name", "?")))
    t = run.get("tracker")
    d = run.get("dataset")
    tracker = str(t.get("name", "?")) if isinstance(t, dict) else "?"
    dataset = str(d.get("scenario", "?")) if isinstance(d, dict) else "?"
    return tracker, dataset


def _dataset_identity(run):
    """The sha256 of the manifest of the dataset a replay run was scored on, or None."""
    d = run.get("dataset")
    sha = d.get("manifest_sha256") if isinstance(d, dict) else None
    return sha if isinstance(sha, str) else None


_SHOWN = {"<=": ("≤", ">"), ">=": ("≥", "<")}  # (passed, failed)


def _with_unit(unit):
    """``(after the value, after the bound)``: "px" after both, "per 100 frames" once."""
    if not unit or unit == "1":
        return "", ""
    return ("", f" {unit}") if " " in unit else (f" {unit}", f" {unit}")


def _check(th, run, path, baseline):
    value, unit, why = _summary_value(run, path, th.metric)
    tracker, dataset = _names(run)
    uv, ub = _with_unit(unit)
    common = {"metric": th.metric, "kind": th.kind, "limit": th.limit, "unit": unit,
              "run": str(path), "tracker": tracker, "dataset": dataset}
    bound, base_value, base_path = th.limit, None, None
    if th.relative:
        base_run, base_path = baseline
        base_value, _, base_why = _summary_value(base_run, Path(base_path), th.metric)
        common.update(baseline=str(base_path))
        if base_value is None:
            return Check(**common, threshold=None, value=value, passed=False,
                         message=f"{th.metric}: the baseline {base_path} has no value "
                                 f"({base_why}); {th.kind} {_num(th.limit)} needs one",
                         computable=False)
        common.update(baseline_value=base_value)
        bound = th.limit * base_value
        how = f" ({_num(th.limit)} x baseline {_num(base_value)})"
    else:
        how = f" ({th.kind})"
    ok_op, bad_op = _SHOWN[th.op]
    if value is None:
        return Check(**common, threshold=bound, value=None, passed=False,
                     message=f"{th.metric} is {why}; required {ok_op} {_num(bound)}{ub}{how}",
                     computable=False)
    passed = value <= bound if th.op == "<=" else value >= bound
    v, b = _nums(value, bound)
    return Check(**common, threshold=bound, value=value, passed=passed,
                 message=f"{th.metric} = {v}{uv} {ok_op if passed else bad_op} "
                         f"{b}{ub}{how}")


def run_gate(run_dir, config, baseline_dir=None, any_baseline=False):
    """Check one or several run folders against a gate configuration.

    Parameters
    ----------
    run_dir : path or sequence of paths
        Run folders written by :func:`vsreplay.replay.scoring.score_dataset`; every
        threshold is checked on each.
    config : GateConfig or path
        A configuration (a path is read with :func:`load_gate_config`).
    baseline_dir : path or sequence of paths, optional
        The run folder the relative thresholds compare with: one for all runs, or one
        per run (same order as ``run_dir``).
    any_baseline : bool
        Compare with a baseline of another tracker (law) or dataset (servo task); by
        default that is an error, since the relative thresholds would compare unlike runs.

    Returns
    -------
    GateResult
        Checks in order run, then threshold (file order).

    Raises
    ------
    InputError
        A folder that is not a run folder, a malformed summary, a relative threshold
        without a baseline, a baseline count that matches neither 1 nor the runs.
    """
    if not isinstance(config, GateConfig):
        config = load_gate_config(config)
    runs = [run_dir] if isinstance(run_dir, str | os.PathLike) else list(run_dir)
    if not runs:
        raise InputError("gate: no run folder given; expected one or more run folders")
    if baseline_dir is None:
        bases = []
    elif isinstance(baseline_dir, str | os.PathLike):
        bases = [baseline_dir]
    else:
        bases = list(baseline_dir)
    if config.needs_baseline and not bases:
        rel = next(t for t in config.thresholds if t.relative)
        raise InputError(f"{config.path or 'gate configuration'}: field "
                         f"'metrics.{_key(rel.metric)}.{rel.kind}' is relative to a "
                         f"baseline run; expected --baseline RUN_DIR, found none")
    if len(bases) not in (0, 1, len(runs)):
        raise InputError(f"--baseline: expected one baseline run folder or one per run "
                         f"({len(runs)}), found {len(bases)}")
    from vsreplay.sweeps.run import is_sweep

    loaded_bases = [(read_run(Path(b))[0], Path(b)) for b in bases]
    checks = []
    for i, rd in enumerate(runs):
        path = Path(rd)
        if is_sweep(path):
            checks += _sweep_checks(path, config)
            continue
        if not config.thresholds:
            raise InputError(f"{config.path or 'gate configuration'}: no [metrics.NAME] "
                             f"thresholds for the run folder {path} (only a [sweep] part)")
        run, _ = read_run(path)
        if not isinstance(run, dict):
            raise InputError(f"{path / 'run.json'}: expected a JSON object, found "
                             f"{_type(run)}")
        base = None
        if loaded_bases:
            base = loaded_bases[0] if len(loaded_bases) == 1 else loaded_bases[i]
            if not any_baseline and _names(base[0]) != _names(run):
                raise InputError(f"--baseline {base[1]}: is {'/'.join(_names(base[0]))} "
                                 f"(tracker or law / dataset or task) but the run {path} is "
                                 f"{'/'.join(_names(run))}; give the baseline of the same "
                                 f"tracker and dataset, or --any-baseline to compare anyway")
            a, b = _dataset_identity(base[0]), _dataset_identity(run)
            if not any_baseline and a is not None and b is not None and a != b:
                raise InputError(f"--baseline {base[1]}: scored on another dataset than the "
                                 f"run {path} (of the same scenario, but its manifest's "
                                 f"sha256 {a[:12]}... is not {b[:12]}...: another seed, size "
                                 f"or generation); give a baseline scored on the same "
                                 f"dataset, or --any-baseline to compare anyway")
        for th in config.thresholds:
            c = _check(th, run, path, base)
            if not c.computable and config.not_computable == "pass":
                c = replace(c, passed=True)
            checks.append(c)
    return GateResult(tuple(checks), config.path, tuple(str(r) for r in runs))


def _sweep_checks(path, config):
    """The ``[sweep]`` checks of a sweep folder."""
    from vsreplay.sweeps import stats
    from vsreplay.sweeps.run import read_sweep
    from vsreplay.sweeps.summary import HEADLINE, SEED, paired_values

    if config.sweep is None:
        raise InputError(f"{config.path or 'gate configuration'}: no [sweep] part for the "
                         f"sweep folder {path}")
    doc, res = read_sweep(path)
    name = str(doc.get("name", "?"))
    trackers = list(doc.get("spec", {}).get("trackers", []))
    wanted = config.sweep.trackers or tuple(trackers)
    unknown = [t for t in wanted if t not in trackers]
    if unknown:
        raise InputError(f"{config.path}: field 'sweep.trackers': {unknown[0]!r} is not a "
                         f"tracker of the sweep {path} ({', '.join(trackers)})")
    stats_doc = doc.get("statistics") or {}  # None: no score unit of the sweep succeeded
    rows = {(r["tracker"], r["metric"]): r for r in stats_doc.get("metrics", [])}
    out = []
    for t in wanted:
        for th in config.sweep.thresholds:
            op, stat = SWEEP_KINDS[th.kind]
            value = rows.get((t, th.metric), {}).get(stat)
            common = {"metric": th.metric, "kind": th.kind, "limit": th.limit,
                      "threshold": th.limit, "unit": KNOWN.get(th.metric, ""),
                      "run": str(path), "tracker": t, "dataset": name}
            what = {"mean": "mean", "high": "upper 95 % bound", "low": "lower 95 % bound"}[stat]
            if value is None:
                out.append(Check(**common, value=None, passed=config.not_computable == "pass",
                                 message=f"{th.metric} {what} not computable (no scored "
                                         f"sequence, or fewer than 2)", computable=False))
                continue
            passed = value <= th.limit if op == "<=" else value >= th.limit
            shown = _SHOWN[op][0 if passed else 1]
            out.append(Check(**common, value=value, passed=passed,
                             message=f"{th.metric} {what} over sequences = "
                                     f"{_num(value)} {shown} {_num(th.limit)} ({th.kind})"))
    for nw in config.sweep.not_worse:
        for t in (nw.a, nw.b):
            if t not in trackers:
                raise InputError(f"{config.path}: field 'sweep.not_worse': {t!r} is not a "
                                 f"tracker of the sweep {path} ({', '.join(trackers)})")
        a, b = paired_values(res, nw.a, nw.b, nw.metric) if nw.metric in res.columns \
            else (np.array([]), np.array([]))
        r = stats.not_worse(a, b, nw.margin, HEADLINE[nw.metric],
                            rng=np.random.default_rng(SEED))
        common = {"metric": nw.metric, "kind": "not_worse", "limit": nw.margin,
                  "threshold": nw.margin, "unit": KNOWN.get(nw.metric, ""), "run": str(path),
                  "tracker": f"{nw.a} vs {nw.b}", "dataset": name}
        msg = (f"{nw.a} not worse than {nw.b} on {nw.metric} by more than {_num(nw.margin)}: "
               f"{r['rule']}; bound {_num(r['bound']) if r['bound'] is not None else 'none'} "
               f"over {r['n']} paired sequences")
        out.append(Check(**common, value=r["bound"], passed=r["passed"], message=msg,
                         computable=r["bound"] is not None))
    if config.sweep.servo is not None:
        out += _servo_checks(path, doc, config)
    return out


def _servo_checks(path, doc, config):
    """The ``[sweep.servo]`` checks of a sampled sweep folder."""
    from vsreplay.fileio import read_parquet
    from vsreplay.sweeps.domainstats import paired_success, paired_trials
    from vsreplay.sweeps.proportions import paired_difference_lower_bound

    gate, stats = config.sweep.servo, doc.get("domain_statistics")
    if not stats:
        raise InputError(f"{config.path}: field 'sweep.servo': the sweep {path} has no "
                         f"sampled servo trials (no 'samples' in its spec)")
    laws = list(stats["laws"])
    for law in [*(gate.laws or ()), *(x for nw in gate.not_worse for x in (nw.a, nw.b))]:
        if law not in laws:
            raise InputError(f"{config.path}: field 'sweep.servo': {law!r} is not a law of "
                             f"the sweep {path} ({', '.join(laws)})")
    name, out = str(doc.get("name", "?")), []
    for law in gate.laws or laws:
        s = stats["laws"][law]
        for kind, limit in gate.checks:
            op, outcome, stat = SERVO_KINDS[kind]
            rate = s["success"] if outcome == "converged" else s["rates"][outcome]
            value = rate[stat]
            common = {"metric": f"{outcome}_rate", "kind": kind, "limit": limit,
                      "threshold": limit, "unit": "fraction", "run": str(path),
                      "tracker": law, "dataset": name}
            if value is None:
                out.append(Check(**common, value=None, passed=config.not_computable == "pass",
                                 message=f"{law}: no counted trial", computable=False))
                continue
            passed = value <= limit if op == "<=" else value >= limit
            what = {"rate": "rate", "low": "lower 95 % bound", "high": "upper 95 % bound"}
            out.append(Check(**common, value=value, passed=passed, message=(
                f"{law}: {outcome} {what[stat]} = {_num(value)} "
                f"{_SHOWN[op][0 if passed else 1]} {_num(limit)} ({kind}; "
                f"{rate['successes']} of {rate['n']} trials)")))
    if gate.not_worse:
        df = read_parquet(Path(path) / "domain_results.parquet", "the sweep's domain results")
        for nw in gate.not_worse:
            r = paired_difference_lower_bound(*paired_success(paired_trials(df, nw.a, nw.b)))
            passed = r["bound"] is not None and r["bound"] >= -nw.margin
            out.append(Check(
                metric="success_rate", kind="not_worse", limit=nw.margin, threshold=nw.margin,
                unit="fraction", run=str(path), tracker=f"{nw.a} vs {nw.b}", dataset=name,
                value=r["bound"], passed=passed, computable=r["bound"] is not None,
                message=(f"{nw.a} not worse than {nw.b} on success rate by more than "
                         f"{_num(nw.margin)}: lower 95 % bound of the difference "
                         f"{_num(r['bound']) if r['bound'] is not None else 'none'} over "
                         f"{r['n']} paired trials ({r['a_only']} only {nw.a}, {r['b_only']} "
                         f"only {nw.b})")))
    return out


# --------------------------------------------------------------------------- output
